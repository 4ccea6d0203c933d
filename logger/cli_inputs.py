"""``tlog gnss import``, ``tlog can import`` and ``tlog sources``: real
tractor inputs from capture files, and the sources this machine can use."""

from __future__ import annotations

import json
import math
import time
from pathlib import Path
from typing import Annotated, Any, Optional

import typer

from logger.cli import app

gnss_app = typer.Typer(help="GNSS receivers: NMEA 0183 captures.", no_args_is_help=True)
app.add_typer(gnss_app, name="gnss")


def _iso(t_ns: int) -> str:
    s, ns = divmod(t_ns, 1_000_000_000)
    return time.strftime("%Y-%m-%dT%H:%M:%S", time.gmtime(s)) + f".{ns // 1_000_000:03d}Z"


def fix_record(fix: Any) -> dict[str, Any]:
    """One decoded fix as a JSON object: only what the sentences gave."""
    d: dict[str, Any] = {}
    if fix.time_utc_ns:
        d["time_utc"] = _iso(fix.time_utc_ns)
    if fix.has_position:
        d["lat_deg"], d["lon_deg"] = fix.lat_deg, fix.lon_deg
    if fix.mode >= 3 and math.isfinite(fix.alt_m):
        d["alt_m"] = fix.alt_m
    d["fix_quality"] = fix.fix_quality if fix.has_position else 0
    d["mode"] = fix.mode
    if fix.satellites:
        d["satellites"] = fix.satellites
    for k in ("hdop", "speed_m_s", "track_deg"):
        v = getattr(fix, k)
        if math.isfinite(v):
            d[k] = v
    return d


@gnss_app.command("import")
def gnss_import(
    file: Annotated[Path, typer.Argument(help="A capture of NMEA 0183 lines.")],
    out: Annotated[Optional[Path], typer.Option(help="Write the fixes as a tlog recording (MCAP).")] = None,
    fmt: Annotated[str, typer.Option("--format", help="jsonl: one JSON object per fix on stdout.")] = "jsonl",
    tractor: Annotated[str, typer.Option(help="Tractor id for the MCAP key expressions.")] = "mf8480",
) -> None:
    """Decode a capture the way the serial source does; rejected lines are
    reported on stderr with their line numbers."""
    from logger.sources.nmea import GNSS_PERIOD_NS, fix_to_gnss
    from processing.nmea import NmeaDecoder

    if fmt != "jsonl":
        typer.echo(f"unknown format {fmt!r}: use jsonl", err=True)
        raise typer.Exit(2)
    try:
        lines = file.read_bytes().decode("ascii", errors="replace").splitlines()
    except OSError as exc:
        typer.echo(f"{file}: {exc}", err=True)
        raise typer.Exit(1) from None
    dec = NmeaDecoder()
    writer = None
    if out is not None:
        from logger import bus
        from logger.messages import block_to_msg
        from processing.blocks import ChainBlock
        from schemas import encode
        from storage.mcap_io import McapWriter

        writer = McapWriter(out)
        key = bus.chain_key(tractor, "gnss")
    n = 0
    try:
        for i, line in enumerate(lines, 1):
            fix = dec.feed(line, i)
            if fix is None:
                continue
            if writer is not None:
                t = fix.time_utc_ns or i
                b = ChainBlock("gnss", n, t, GNSS_PERIOD_NS, 1, "nmea-import", tractor, gnss=fix_to_gnss(fix))
                writer.write(key, "tlog.v1.GnssFix", encode(block_to_msg(b)), t, t, n)
            else:
                typer.echo(json.dumps(fix_record(fix)))
            n += 1
    finally:
        if writer is not None:
            writer.close()
    for line_no, why in dec.rejected:
        typer.echo(f"{file}:{line_no}: rejected: {why}", err=True)
    counts = ", ".join(f"{k} {v}" for k, v in sorted(dec.counts.items()))
    typer.echo(f"{file}: {n} fixes from {len(lines)} lines ({counts})" + (f" -> {out}" if out else ""), err=True)


@app.command("sources")
def sources_cmd() -> None:
    """The registered sources and whether each is usable on this machine."""
    from logger.sources import list_sources

    for s in list_sources():
        typer.echo(f"{s.name:8s} {'usable' if s.usable else 'NOT usable'}  {s.target}  {s.reason}".rstrip())


can_app = typer.Typer(help="ISOBUS / J1939 on CAN: captures and buses.", no_args_is_help=True)
app.add_typer(can_app, name="can")


def j1939_decoder(sources: frozenset[int] | None = None) -> Any:
    """A decoder for tlog's DBC (``schemas/can/j1939_tractor.dbc``)."""
    import cantools

    import schemas
    from processing.j1939 import J1939Decoder

    return J1939Decoder(cantools.database.load_file(schemas.j1939_dbc_path()), sources)


def frame_msg(t_ns: int, can_id: int, extended: bool, data: bytes, origin: str) -> Any:
    from processing.j1939 import parse_id
    from schemas import pb

    m = pb.CanFrame(t_ns=t_ns, can_id=can_id, extended=extended, data=bytes(data), origin=origin)
    if extended:
        j = parse_id(can_id)
        m.priority, m.pgn, m.source_address, m.destination_address = j.priority, j.pgn, j.source, j.destination
    return m


def decoded_msg(d: Any) -> Any:
    from schemas import pb

    m = pb.J1939Message(t_ns=d.t_ns, pgn=d.id.pgn, name=d.name, source_address=d.id.source, priority=d.id.priority)
    for s in d.signals.values():
        m.signals.add(name=s.name, value=s.value, raw=s.raw, unit=s.unit, flag_bits=s.flags)
    return m


def can_keys(tractor: str) -> tuple[str, str]:
    """(raw frames key, decoded prefix) of a tractor's CAN traffic."""
    return f"tlog/{tractor}/can/frames", f"tlog/{tractor}/can/"


@can_app.command("import")
def can_import(
    file: Annotated[Path, typer.Argument(help="A CAN capture.")],
    fmt: Annotated[str, typer.Option("--format", help="keysight, polycan or candump.")] = "candump",
    out: Annotated[Optional[Path], typer.Option(help="Write frames and decoded groups as MCAP.")] = None,
    tractor: Annotated[str, typer.Option(help="Tractor id for the key expressions.")] = "mf8480",
    source_address: Annotated[
        Optional[list[int]], typer.Option("--source-address", help="Only these J1939 source addresses.")
    ] = None,
) -> None:
    """Turn a capture into a recording: raw frames on `tlog/<t>/can/frames`,
    each decoded parameter group on `tlog/<t>/can/<NAME>`. Damaged rows are
    reported with their line numbers; the rest is kept."""
    import schemas
    from logger.can_capture import FORMATS, CaptureReport, read_capture

    if fmt not in FORMATS:
        typer.echo(f"unknown format {fmt!r}: use {', '.join(FORMATS)}", err=True)
        raise typer.Exit(2)
    dec = j1939_decoder(frozenset(source_address) if source_address else None)
    rep = CaptureReport()
    frames_key, prefix = can_keys(tractor)
    writer = None
    if out is not None:
        from storage.mcap_io import McapWriter

        writer = McapWriter(out)
    seen: dict[str, list[float]] = {}
    try:
        with open(file, encoding="utf-8", errors="replace", newline="") as fh:
            for fr in read_capture(fh, fmt, rep):
                d = dec.decode(fr.t_ns, fr.can_id, fr.data, fr.extended)
                if writer is not None:
                    m = frame_msg(fr.t_ns, fr.can_id, fr.extended, fr.data, f"{file.name}:{fr.line}")
                    writer.write(frames_key, "tlog.v1.CanFrame", schemas.encode(m), fr.t_ns, fr.t_ns, rep.frames)
                    if d is not None:
                        writer.write(
                            prefix + d.name, "tlog.v1.J1939Message", schemas.encode(decoded_msg(d)), fr.t_ns, fr.t_ns
                        )
                if d is not None:
                    for s in d.signals.values():
                        seen.setdefault(f"{d.name}.{s.name} {s.unit}".rstrip(), []).append(s.value)
    except OSError as exc:
        typer.echo(f"{file}: {exc}", err=True)
        raise typer.Exit(1) from None
    finally:
        if writer is not None:
            writer.close()
    for line, why in rep.rejected:
        typer.echo(f"{file}:{line}: rejected: {why}", err=True)
    counts = ", ".join(f"{k} {v}" for k, v in sorted(dec.counts.items()))
    typer.echo(
        f"{file}: {rep.rows} rows, {rep.frames} frames, {len(rep.rejected)} rejected; J1939: {counts}"
        + (f" -> {out}" if out else "")
    )
    for name, vals in sorted(seen.items()):
        good = [v for v in vals if math.isfinite(v)]
        if good:
            typer.echo(
                f"  {name}: {len(vals)} values, min {min(good):g} mean {sum(good) / len(good):.4g} "
                f"max {max(good):g}"
                + (f", {len(vals) - len(good)} not available/error" if len(good) < len(vals) else "")
            )
        else:
            typer.echo(f"  {name}: {len(vals)} values, all flagged not available or error")
