"""``tlog replay``: recordings back onto the bus."""

from __future__ import annotations

import threading
import time
from pathlib import Path
from typing import Annotated, Optional

import typer

from logger.cli.common import ConnectOption, ListenOption, stop_on_signals

app = typer.Typer()


@app.command("replay")
def replay_cmd(
    files: Annotated[list[Path], typer.Argument(help="MCAP recordings, played one after the other.")],
    rate: Annotated[float, typer.Option(help="Recorded time per wall-clock time.")] = 1.0,
    max_: Annotated[bool, typer.Option("--max", help="As fast as possible.")] = False,
    loop: Annotated[bool, typer.Option(help="Start again at the end.")] = False,
    start_offset: Annotated[float, typer.Option(help="Skip the first S seconds.")] = 0.0,
    until: Annotated[Optional[float], typer.Option(help="Stop S seconds into the recording.")] = None,
    topics: Annotated[
        Optional[str], typer.Option(help="Only keys matching this regex (default: sensor chains, CAN).")
    ] = None,
    exclude: Annotated[Optional[str], typer.Option(help="Not the keys matching this regex.")] = None,
    remap: Annotated[Optional[str], typer.Option(help="Publish as this tractor id.")] = None,
    listen: ListenOption = None,
    connect: ConnectOption = None,
    keys: Annotated[
        bool, typer.Option(help="Space pauses/resumes, s steps one message, q stops (in a terminal).")
    ] = True,
) -> None:
    """Publish a recording's sensor messages on Zenoh under their original key
    expressions with the original timing scaled by --rate."""
    from logger.offline.replay import SENSOR_TOPICS, ReplayControl, Replayer, ReplayOptions
    from logger.runtime.bus import BusConfig, open_session
    from logger.runtime.clock import WallClock
    from logger.runtime.display import KeyReader
    from storage.mcap_scan import NotMcapError

    if rate <= 0 and not max_:
        raise typer.BadParameter("--rate must be above 0 (or use --max)")
    for f in files:
        if not f.exists():
            typer.echo(f"{f}: no such file", err=True)
            raise typer.Exit(1)
    opts = ReplayOptions(0.0 if max_ else rate, loop, start_offset, until, topics or SENSOR_TOPICS, exclude, remap)
    stop = threading.Event()
    restore = stop_on_signals(stop)
    ctl = ReplayControl()

    def on_key(k: str) -> None:
        if k == " ":
            ctl.toggle()
            typer.echo("paused" if not ctl.running.is_set() else "resumed", err=True)
        elif k in ("s", "."):
            ctl.step()
        elif k in ("q", "Q"):
            stop.set()

    reader = KeyReader(on_key).start() if keys and KeyReader.available() else None
    session = open_session(BusConfig(tuple(listen or ()), tuple(connect or ())))
    t = time.monotonic()
    try:
        summary = Replayer(session, list(files), opts, WallClock(), ctl).run(stop)
    except NotMcapError as exc:
        typer.echo(str(exc), err=True)
        raise typer.Exit(1) from None
    finally:
        if reader is not None:
            reader.close()
        session.close()
        restore()
    wall = time.monotonic() - t
    for p in dict.fromkeys(summary.problems):
        typer.echo(f"warning: {p}", err=True)
    if not summary.messages:
        typer.echo("no messages matched: is it a tlog recording? (--topics selects the keys)", err=True)
        raise typer.Exit(1)
    typer.echo(
        f"replayed {summary.messages} messages ({summary.span_s:.1f} s of recording, {summary.loops} pass(es))"
        f" in {wall:.1f} s: {summary.messages / max(wall, 1e-9):.0f} msg/s"
    )
    for k, n in sorted(summary.published.items()):
        typer.echo(f"  {k}: {n}")
