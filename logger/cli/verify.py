"""``tlog verify``: recordings fed back through the controller code."""

from __future__ import annotations

import time
from pathlib import Path
from typing import Annotated, Optional

import typer

app = typer.Typer()


@app.command("verify")
def verify_cmd(
    files: Annotated[
        list[Path], typer.Argument(help="tlog recordings, or folders of them: a split recording's files together.")
    ],
    set_: Annotated[
        Optional[list[str]],
        typer.Option("--set", help="What-if: KEY=VALUE of the control settings (work_mode, set_depth_mm, ...)."),
    ] = None,
    config: Annotated[
        Optional[Path], typer.Option(help="Verify against this configuration instead of the file's own.")
    ] = None,
) -> None:
    """Feed the recorded sensor messages into the controller code with the
    configuration attached to the file and compare its valve commands and
    derived state with those recorded: exit 0 when they agree, 1 with the
    first divergence when they do not. The files of one session (a split
    recording) go through one controller in their order, its state carried
    from file to file. With --set: what the controller would have done with
    other settings, and the pass figures the models predict."""
    from logger.offline.verify import (
        ABS_TOL,
        REL_TOL,
        VerifyError,
        file_session,
        recorded_version,
        sessions,
        verify,
        what_if,
    )  # fmt: skip
    from logger.runtime.configfile import load_config_file
    from processing import __version__
    from processing.config import ConfigError

    for f in files:
        if not f.exists():
            typer.echo(f"{f}: no such file", err=True)
            raise typer.Exit(2)
    failed = False
    try:
        groups = sessions(files)
        if not groups:
            raise VerifyError(f"no .mcap file in {', '.join(map(str, files))}")
        if set_:
            settings = {}
            for item in set_:
                k, eq, v = item.partition("=")
                if not eq:
                    raise VerifyError(f"--set {item!r}: use KEY=VALUE")
                settings[k.strip()] = v.strip()
            for g in groups:
                _what_if(g, settings, what_if)
            return
        cfg = load_config_file(config) if config is not None else None
        for group in groups:
            _sid, index = file_session(group[0])
            t = time.perf_counter()
            rep = verify(group, cfg)
            wall = time.perf_counter() - t
            run = rep.run
            span = run.span_ns / 1e9
            name = group[0] if len(group) == 1 else f"{group[0]} + {len(group) - 1} file(s) of its session"
            typer.echo(
                f"{name}: {run.sensor_messages} sensor messages, {run.requests} control requests"
                + (f", {run.engine_messages} engine (EEC1) messages" if run.engine_messages else "")
                + f" ({span:.1f} s) through the controller in {wall:.1f} s ({span / max(wall, 1e-9):.0f}x real time)"
            )
            if index > 0:
                typer.echo(
                    f"  warning: {group[0]} is file {index} of its session, without the files before it: "
                    "the controller starts mid-way (give the whole session, or its folder)",
                    err=True,
                )
            typer.echo(
                f"  valve commands: {len(run.recorded_command_data)} recorded, {len(run.command_data)} recomputed; "
                f"derived states: {len(run.recorded_derived_data)} recorded, {len(run.derived_data)} recomputed"
            )
            if run.problem:
                typer.echo(f"  warning: {run.problem}", err=True)
            tol = f"|difference| <= {ABS_TOL:g} + {REL_TOL:g} x |recorded|, times and flags exact"
            if rep.ok:
                typer.echo(f"  verified: all {rep.compared} agree ({tol})")
                continue
            typer.echo(f"  DIVERGES: {rep.diverging} of {max(rep.compared, 1)} messages differ ({tol})")
            typer.echo(f"  first: {rep.first}")
            made_by = recorded_version(group[0])
            if made_by and made_by != __version__:
                typer.echo(
                    f"  note: recorded by tlog {made_by}, verified by tlog {__version__}: a change to the controller "
                    "between them shows as a difference (CHANGELOG.md); verify with the release that recorded it",
                    err=True,
                )
            failed = True
    except (VerifyError, ConfigError) as exc:
        typer.echo(str(exc), err=True)
        raise typer.Exit(2) from None
    if failed:
        raise typer.Exit(1)


def _what_if(files: list[str], settings: dict[str, str], what_if) -> None:  # type: ignore[no-untyped-def]
    base, new, rec, pred = what_if(files, settings)
    file = files[0] if len(files) == 1 else f"{files[0]} + {len(files) - 1} file(s)"
    changed = sum(1 for a, b in zip(base.commands, new.commands, strict=False) if a.command_v != b.command_v)
    changed += abs(len(base.commands) - len(new.commands))
    typer.echo(f"{file}: what if {', '.join(f'{k}={v}' for k, v in settings.items())}")
    typer.echo(
        f"  valve commands: {rec.commands} recorded, {pred.commands} with these settings "
        f"({changed} of them at another voltage)"
    )
    typer.echo(
        f"  corrections (steps that moved the valve): {rec.corrections} recorded, {pred.corrections} "
        "with these settings"
    )
    typer.echo("  pass figures in work (recorded | PREDICTED with these settings):")
    typer.echo(f"    share of distance in the band   {rec.band_share:8.3f} | {pred.band_share:8.3f}")
    typer.echo(f"    mean draught, kN               {rec.draught_mean_kn:8.2f} | {pred.draught_mean_kn:8.2f}")
    typer.echo(f"    drawbar energy, kWh            {rec.drawbar_energy_kwh:8.3f} | {pred.drawbar_energy_kwh:8.3f}")
    typer.echo("  The commands are the controller's own on the recorded sensor data. The PREDICTED figures are")
    typer.echo("  models, not measurements: the recorded depth moved by the change of the set depth, the")
    typer.echo("  draught scaled by the square law of depth, the energy its sum over the recorded distance.")
