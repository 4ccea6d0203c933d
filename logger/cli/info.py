"""``tlog info`` and ``tlog recover``: what a recording holds, and a cut-off file made whole."""

from __future__ import annotations

import json
import time
from pathlib import Path
from typing import Annotated, Any, Optional

import typer
from rich.console import Console
from rich.table import Table

from logger.cli.common import EXIT_FAILED
from storage.mcap_io import META_ACCOUNTING

app = typer.Typer()


def _fmt_time(t_ns: int) -> str:
    s, ns = divmod(t_ns, 1_000_000_000)
    return time.strftime("%Y-%m-%d %H:%M:%S", time.gmtime(s)) + f".{ns // 1_000_000:03d} UTC"


def print_info(console: Console, path: Path) -> None:
    from storage.mcap_scan import describe

    i = describe(path)
    state = "finalised" if i.finalised else f"NOT finalised ({i.problem}); `tlog recover` makes it whole"
    console.print(f"[bold]{i.path}[/bold]", highlight=False)
    console.print(
        f"  size {i.size_bytes / 2**20:.2f} MiB, {state}\n"
        f"  duration {i.duration_s:.3f} s: {_fmt_time(i.start_ns)} … {_fmt_time(i.end_ns)}\n"
        f"  messages {i.messages} in {i.chunks} chunks"
        + (f" ({i.compression})" if i.compression else "")
        + (f", written by {i.library}" if i.library else ""),
        highlight=False,
    )
    t = Table(show_edge=False, pad_edge=False)
    width = max((len(c.topic) for c in i.channels), default=7)
    # the key expression is never cut: it is what a user greps for
    t.add_column("channel", no_wrap=True, min_width=width)
    t.add_column("schema", no_wrap=True)  # tlog.v1.* shown without the package
    for col in ("msgs", "Hz", "gaps", "rejected"):
        t.add_column(col, justify="right")
    for c in i.channels:
        t.add_row(
            c.topic,
            c.schema.removeprefix("tlog.v1."),
            str(c.messages),
            f"{c.rate_hz:.1f}",
            "?" if c.gaps is None else str(c.gaps),
            "?" if c.rejected is None else str(c.rejected),
        )
    console.print(t)
    for name, values in i.metadata.items():
        if name == META_ACCOUNTING:
            continue
        shown = {k: v for k, v in values.items() if v}
        console.print(f"  metadata {name}: " + ", ".join(f"{k}={v}" for k, v in shown.items()), highlight=False)
    for name, media, size in i.attachments:
        console.print(f"  attachment {name} ({media}, {size} bytes)", highlight=False)
    from logger.fleet.office import describe_copy

    copy = describe_copy(path, i.metadata)
    if copy:
        console.print(f"  fleet copy: {copy}", highlight=False)


def info_json(path: Path) -> dict[str, Any]:
    import dataclasses

    from storage.mcap_scan import describe

    i = describe(path)
    d = dataclasses.asdict(i)
    d["duration_s"] = i.duration_s
    from logger.fleet.office import describe_copy

    d["fleet_copy"] = describe_copy(path, i.metadata)
    return d


@app.command("info")
def info_cmd(
    files: Annotated[list[Path], typer.Argument(help="MCAP files.")],
    fmt: Annotated[str, typer.Option("--format", help="text or json")] = "text",
) -> None:
    """Like `ros2 bag info`: duration, start/end, channels with message counts,
    rates and schemas, gaps, metadata, and whether each file was finalised."""
    from storage.mcap_scan import NotMcapError

    console = Console()
    bad = 0
    out = []
    for f in files:
        try:
            if fmt == "json":
                out.append(info_json(f))
            else:
                print_info(console, f)
        except (NotMcapError, OSError) as exc:
            typer.echo(f"{f}: {exc}", err=True)
            bad += 1
    if fmt == "json":
        typer.echo(json.dumps(out, indent=1, default=str))
    if bad:
        raise typer.Exit(EXIT_FAILED)


@app.command("recover")
def recover_cmd(
    file: Annotated[Path, typer.Argument(help="A recording cut off mid-write.")],
    out: Annotated[Optional[Path], typer.Option(help="Where to write (default: <file>.recovered.mcap).")] = None,
) -> None:
    """Turn a file cut off mid-write into a complete one with everything before
    the damage; say how much it kept and what it could not. The original is
    never changed."""
    from storage.mcap_scan import NotMcapError, recover

    dst = out or file.with_name(file.stem + ".recovered.mcap")
    if dst.resolve() == file.resolve():
        typer.echo("--out must differ from the file recovered", err=True)
        raise typer.Exit(2)
    try:
        res = recover(file, dst)
    except (NotMcapError, OSError) as exc:
        typer.echo(f"{file}: {exc}", err=True)
        raise typer.Exit(EXIT_FAILED) from None
    rep = res.source
    typer.echo(f"recovered {file} -> {dst}")
    typer.echo(
        f"  kept {res.kept_messages} messages from {rep.chunks} complete chunks, "
        f"{len(rep.channels)} channels, {len(rep.attachments)} attachments, {len(rep.metadata)} metadata records"
    )
    if rep.finalised and not rep.damaged_chunks:
        typer.echo("  the file was finalised already: nothing was lost")
    else:
        typer.echo(f"  lost: {rep.lost_bytes} bytes at the end ({rep.stopped or 'none'})")
    for d in rep.damaged_chunks:
        typer.echo(f"  skipped damaged {d}")
    if res.skipped_messages:
        typer.echo(f"  {res.skipped_messages} messages on channels the file never declared were not kept")
