"""``tlog can``: ISOBUS / J1939 on CAN, captures turned into recordings."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Annotated, Optional

import typer

from logger.cli.common import EXIT_FAILED, EXIT_USAGE

app = typer.Typer(help="ISOBUS / J1939 on CAN: captures and buses.", no_args_is_help=True)


@app.command("import")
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
    from logger.offline.can_capture import FORMATS, CaptureReport, read_capture
    from schemas.codec import can_keys, decoded_msg, frame_msg, j1939_decoder

    if fmt not in FORMATS:
        typer.echo(f"unknown format {fmt!r}: use {', '.join(FORMATS)}", err=True)
        raise typer.Exit(EXIT_USAGE)
    dec = j1939_decoder(frozenset(source_address) if source_address else None)
    rep = CaptureReport()
    frames_key, prefix = can_keys(tractor)
    writer = None
    if out is not None:
        from storage.mcap_io import McapWriter

        writer = McapWriter(out, schema_for=schemas.schema_for)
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
        raise typer.Exit(EXIT_FAILED) from None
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
