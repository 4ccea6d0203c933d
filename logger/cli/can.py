"""``tlog can``: ISOBUS / J1939 on CAN, captures turned into recordings."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Annotated, Any, Optional

import typer

from logger.cli.common import EXIT_FAILED, EXIT_USAGE, StartOption, start_ns_of

app = typer.Typer(help="ISOBUS / J1939 on CAN: captures and buses.", no_args_is_help=True)

class _Stats:
    """Running figures of one decoded signal (count, finite count, min, sum, max): nothing kept per frame."""

    __slots__ = ("finite", "hi", "lo", "n", "total")

    def __init__(self) -> None:
        self.n = self.finite = 0
        self.lo, self.hi, self.total = math.inf, -math.inf, 0.0

    def add(self, v: float) -> None:
        self.n += 1
        if math.isfinite(v):
            self.finite += 1
            self.total += v
            self.lo, self.hi = min(self.lo, v), max(self.hi, v)


@app.command("import")
def can_import(
    file: Annotated[Path, typer.Argument(help="A CAN capture.")],
    fmt: Annotated[str, typer.Option("--format", help="keysight, polycan or candump.")] = "candump",
    out: Annotated[Optional[Path], typer.Option(help="Write frames and decoded groups as MCAP.")] = None,
    tractor: Annotated[str, typer.Option(help="Tractor id for the key expressions.")] = "mf8480",
    source_address: Annotated[
        Optional[list[int]], typer.Option("--source-address", help="Only these J1939 source addresses.")
    ] = None,
    start: StartOption = None,
) -> None:
    """Turn a capture into a recording: raw frames on `tlog/<t>/can/frames`,
    each decoded parameter group on `tlog/<t>/can/<NAME>`. Damaged rows are
    reported with their line numbers; the rest is kept. Negative times (before
    an oscilloscope's trigger) are shifted, or anchored with --start, and
    times that go backwards or repeat are counted: the command says what it did.
    A file that is not the format is one line naming it and the row, exit 2."""
    from logger.offline.can_capture import FORMATS, CaptureError, CaptureReport, bounded_lines, read_capture
    from logger.offline.timeline import Timeline

    if fmt not in FORMATS:
        typer.echo(f"unknown format {fmt!r}: use {', '.join(FORMATS)}", err=True)
        raise typer.Exit(EXIT_USAGE)
    tl = Timeline(start_ns_of(start))
    rep = CaptureReport()
    try:
        fh = open(file, encoding="utf-8-sig", errors="replace", newline="")  # noqa: SIM115 - closed below
    except OSError as exc:
        typer.echo(f"{file}: {exc}", err=True)
        raise typer.Exit(EXIT_FAILED) from None
    stats: dict[str, _Stats] = {}
    try:
        with fh:
            dec_counts = _import(fh, fmt, rep, tl, out, tractor, source_address, stats, bounded_lines, read_capture)
    except CaptureError as exc:
        typer.echo(f"{file}:{rep.line}: {exc}", err=True)
        raise typer.Exit(EXIT_USAGE) from None
    except OSError as exc:
        typer.echo(f"{file}:{rep.line}: {exc}", err=True)
        raise typer.Exit(EXIT_FAILED) from None
    except Exception as exc:  # whatever else a file can hold: one line, never a traceback
        typer.echo(f"{file}:{rep.line}: cannot import: {exc}", err=True)
        raise typer.Exit(EXIT_USAGE) from None
    for line, why in rep.rejected:
        typer.echo(f"{file}:{line}: rejected: {why}", err=True)
    if rep.rejected_total > len(rep.rejected):
        typer.echo(f"{file}: ... and {rep.rejected_total - len(rep.rejected)} more rejected rows", err=True)
    if not rep.rows:
        typer.echo(f"{file}: empty: no rows, nothing imported" + (f" ({out} not written)" if out else ""))
        return
    counts = ", ".join(f"{k} {v}" for k, v in sorted(dec_counts.items()))
    written = out if out is not None and rep.frames else None
    typer.echo(
        f"{file}: {rep.rows} rows, {rep.frames} frames, {rep.rejected_total} rejected; J1939: {counts}"
        + (f" -> {written}" if written else (f" ({out} not written: no frames)" if out else ""))
    )
    for note in tl.notes("frames"):
        typer.echo(f"  {note}")
    for name, s in sorted(stats.items()):
        if s.finite:
            typer.echo(
                f"  {name}: {s.n} values, min {s.lo:g} mean {s.total / s.finite:.4g} max {s.hi:g}"
                + (f", {s.n - s.finite} not available/error" if s.finite < s.n else "")
            )
        else:
            typer.echo(f"  {name}: {s.n} values, all flagged not available or error")


def _import(
    fh: Any,
    fmt: str,
    rep: Any,
    tl: Any,
    out: Path | None,
    tractor: str,
    source_address: list[int] | None,
    stats: dict[str, _Stats],
    bounded_lines: Any,
    read_capture: Any,
) -> dict[str, int]:
    """Stream the capture into ``out`` (opened at the first frame) and ``stats``; the decoder's counts."""
    import schemas
    from schemas.codec import can_keys, decoded_msg, frame_msg, j1939_decoder
    from storage.mcap_io import McapWriter

    dec = j1939_decoder(frozenset(source_address) if source_address else None)
    frames_key, prefix = can_keys(tractor)
    writer = None
    origin = Path(fh.name).name
    try:
        for fr in read_capture(bounded_lines(fh, rep), fmt, rep):
            t = tl.place(fr.t_ns)
            d = dec.decode(t, fr.can_id, fr.data, fr.extended)
            if out is not None:
                if writer is None:
                    writer = McapWriter(out, schema_for=schemas.schema_for)
                m = frame_msg(t, fr.can_id, fr.extended, fr.data, f"{origin}:{fr.line}")
                writer.write(frames_key, "tlog.v1.CanFrame", schemas.encode(m), t, t, rep.frames)
                if d is not None:
                    writer.write(prefix + d.name, "tlog.v1.J1939Message", schemas.encode(decoded_msg(d)), t, t)
            if d is not None:
                for s in d.signals.values():
                    key = f"{d.name}.{s.name} {s.unit}".rstrip()
                    st = stats.get(key)
                    if st is None:
                        st = stats[key] = _Stats()
                    st.add(s.value)
    finally:
        if writer is not None:
            writer.close()
    return dict(dec.counts)


@app.command("hitch-map")
def can_hitch_map(
    points: Annotated[Path, typer.Argument(help="CSV of the calibration drive: position_pct,alpha_deg per stop.")],
    out: Annotated[Path, typer.Option(help="The fitted map (JSON), for --hitch-map.")],
    degree: Annotated[int, typer.Option(help="The polynomial's degree.")] = 2,
) -> None:
    """Fit the position-to-alpha map of the tractor's hitch (65093's position,
    %, to tlog's lower-link angle, deg) from a calibration drive's stops (see
    docs/technician/isobus.md); judged on the stops it leaves out, then
    refitted on all. Rows that are not two numbers are reported by line and
    left out."""
    import csv
    import json

    import numpy as np

    from processing.hitchmap import HitchMapError, fit_hitch_map

    if not points.exists():
        typer.echo(f"{points}: no such file", err=True)
        raise typer.Exit(EXIT_USAGE)
    pct: list[float] = []
    alpha: list[float] = []
    bad: list[int] = []
    with points.open(newline="", encoding="utf-8") as fh:
        for n, row in enumerate(csv.reader(fh), start=1):
            if not row or row[0].strip().startswith("#"):
                continue
            try:
                p, a = float(row[0]), float(row[1])
            except (ValueError, IndexError):
                if n > 1:  # a first line that is not numbers is the header
                    bad.append(n)
                continue
            if not (math.isfinite(p) and math.isfinite(a) and 0.0 <= p <= 100.0):
                bad.append(n)
                continue
            pct.append(p)
            alpha.append(a)
    if bad:
        typer.echo(f"{points}: {len(bad)} row(s) left out (lines {', '.join(map(str, bad[:20]))})", err=True)
    try:
        hm = fit_hitch_map(np.asarray(pct), np.asarray(alpha), degree)
    except HitchMapError as exc:
        typer.echo(f"{points}: {exc}", err=True)
        raise typer.Exit(EXIT_FAILED) from None
    out.write_text(json.dumps(hm.as_plain(), indent=2) + "\n", encoding="utf-8")
    typer.echo(
        f"wrote {out}: {hm.points} stops, {hm.pct_min:.1f}-{hm.pct_max:.1f} %, held-out error "
        f"RMS {hm.holdout_rms_deg:.3f} deg, largest {hm.holdout_max_deg:.3f} deg"
    )


@app.command("depth-check")
def can_depth_check(
    recording: Annotated[Path, typer.Argument(help="The recording (an .mcap file or a folder of them).")],
    checks: Annotated[Path, typer.Argument(help="CSV of the depth check: t_ns or utc, and depth_mm, per reading.")],
    model: Annotated[
        str, typer.Option(help="zero: IID - depth = c Fx (the maps' model); offset: IID - depth = d0 + c Fx.")
    ] = "zero",
    window_s: Annotated[float, typer.Option(help="Each reading matched to the recording within +- this, s.")] = 0.5,
    min_readings: Annotated[int, typer.Option(help="Fewest usable readings to fit on.")] = 5,
    as_json: Annotated[
        bool, typer.Option("--json", help="One JSON object: the fit, the readings, the rows left out.")
    ] = False,
) -> None:
    """Fit the tine's compliance (mm/kN) from a depth check: the tine's depth
    measured with a probe or a rule at a few spots of a pass, against the
    recording's predicted depth IID (on the isobus profile, from the hitch
    map) and draught at those moments (see docs/technician/isobus.md). Prints
    the value with its standard error and the line for [implement]
    tine_compliance_mm_kn. Rows that cannot be used are reported by line and
    left out; too few readings, or no spread of draught, is refused saying why."""
    import json

    import numpy as np

    from logger.offline.depthcheck import DepthCheckFileError, match
    from processing.depthcheck import DepthCheckError, fit_compliance

    for p in (recording, checks):
        if not p.exists():
            typer.echo(f"{p}: no such file", err=True)
            raise typer.Exit(EXIT_USAGE)
    try:
        got = match(recording, checks, window_s)
    except DepthCheckFileError as exc:
        typer.echo(f"{checks}: {exc}", err=True)
        raise typer.Exit(EXIT_USAGE) from None
    except (OSError, ValueError) as exc:
        typer.echo(f"{recording}: cannot read: {exc}", err=True)
        raise typer.Exit(EXIT_FAILED) from None
    for line, why in got.rejected:
        typer.echo(f"{checks}:{line}: left out: {why}", err=True)
    rd = got.readings
    try:
        fit = fit_compliance(
            np.array([r.iid_mm for r in rd]), np.array([r.fx_kn for r in rd]), np.array([r.depth_mm for r in rd]),
            model, min_readings,
        )  # fmt: skip
    except DepthCheckError as exc:
        typer.echo(f"{checks}: cannot fit the compliance: {exc}", err=True)
        raise typer.Exit(EXIT_FAILED) from None
    toml = f"tine_compliance_mm_kn = {fit.compliance_mm_kn:.3f}"
    if as_json:
        typer.echo(json.dumps({
            **fit.as_plain(), "toml": toml, "rejected": [{"line": n, "why": w} for n, w in got.rejected],
            "readings_detail": [{"line": r.line, "t_ns": r.t_ns, "depth_mm": r.depth_mm, "iid_mm": r.iid_mm,
                                 "fx_kn": r.fx_kn, "samples": r.samples} for r in rd],
        }))  # fmt: skip
        return
    typer.echo(f"{checks}: {fit.readings} readings used, {len(got.rejected)} left out")
    typer.echo("  line  depth mm  IID mm  draught kN  IID - depth mm")
    for r in rd:
        typer.echo(f"  {r.line:4d}  {r.depth_mm:8.0f}  {r.iid_mm:6.1f}  {r.fx_kn:10.1f}  {r.iid_mm - r.depth_mm:14.1f}")
    off = "" if model == "zero" else f", offset {fit.offset_mm:.1f} +- {fit.offset_se_mm:.1f} mm"
    typer.echo(
        f"tine compliance {fit.compliance_mm_kn:.3f} +- {fit.se_mm_kn:.3f} mm/kN (standard error; "
        f"{'through zero' if model == 'zero' else 'with an offset'}{off}; draught {fit.draught_min_kn:.1f}-"
        f"{fit.draught_max_kn:.1f} kN, residual RMS {fit.residual_rms_mm:.1f} mm)"
    )
    typer.echo("in the configuration's [implement] table:")
    typer.echo(f"    {toml}")
    typer.echo("(the maps read it; the tracking law's depth estimator starts from pin_compliance_mm_kn, "
               "which only a depth wheel teaches)")  # fmt: skip
