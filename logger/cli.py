"""The ``tlog`` command."""

from __future__ import annotations

import dataclasses
import json
import re
import signal
import threading
from pathlib import Path
from typing import Annotated, Optional

import typer
from rich.console import Console
from rich.table import Table

from logger.configfile import load_config_file
from processing import __version__
from processing.config import WORK_MODES, Config, ConfigError, as_plain, load_preset, preset_names, preset_text
from processing.kinematics import alpha_for_depth_deg
from processing.simulator import FAULT_KINDS, Fault, FieldSpec, HitchSpec, SimSpec, SoilSpec

app = typer.Typer(
    name="tlog",
    help="tlog: data logging and linkage depth control for draught cultivation.",
    no_args_is_help=True,
    add_completion=False,
)
config_app = typer.Typer(help="Check and show tractor configurations.", no_args_is_help=True)
app.add_typer(config_app, name="config")
node_app = typer.Typer(help="Run one node of the live loop as a process of its own.", no_args_is_help=True)
app.add_typer(node_app, name="node")
sim_app = typer.Typer(
    help="The simulated tractor: the live loop, and comparisons of hitch controls.", no_args_is_help=True
)
app.add_typer(sim_app, name="sim")

EXIT_CONFIG = 2


def _version(value: bool) -> None:
    if value:
        typer.echo(f"tlog {__version__}")
        raise typer.Exit()


@app.callback()
def main(
    version: Annotated[
        Optional[bool],
        typer.Option("--version", callback=_version, is_eager=True, help="Print the version and exit."),
    ] = None,
) -> None:
    """tlog: data logging and linkage depth control for draught cultivation."""


def _fail_config(exc: ConfigError) -> None:
    typer.echo(str(exc), err=True)
    raise typer.Exit(EXIT_CONFIG)


def _describe(cfg: Config) -> str:
    return (
        f"tractor {cfg.tractor.name!r}, implement {cfg.implement.name!r} "
        f"({cfg.implement.width_m:g} m, {cfg.implement.tines} tines), "
        f"{len(cfg.sensors)} channels, work mode {cfg.control.work_mode} at {cfg.control.set_depth_mm:g} mm, "
        f"identity {cfg.identity()}"
    )


@config_app.command("check")
def config_check(file: Annotated[Path, typer.Argument(help="A TOML configuration file.")]) -> None:
    """Validate a configuration file; exit 2 with every problem named if it is not usable."""
    try:
        cfg = load_config_file(file)
    except ConfigError as exc:
        _fail_config(exc)
        return
    typer.echo(f"OK {file}: {_describe(cfg)}")


@config_app.command("show")
def config_show(
    preset: Annotated[str, typer.Option(help=f"Preset to show ({', '.join(preset_names())}).")] = "mf8480",
    file: Annotated[Optional[Path], typer.Option(help="Show this file instead of a preset.")] = None,
    fmt: Annotated[str, typer.Option("--format", help="toml (the text) or json (validated values).")] = "toml",
) -> None:
    """Print a preset (or a file) as TOML, or its validated values as JSON."""
    try:
        if file is not None:
            cfg = load_config_file(file)
            text = cfg.text
        else:
            text = preset_text(preset)
            cfg = load_preset(preset)
    except ConfigError as exc:
        _fail_config(exc)
        return
    if fmt == "toml":
        typer.echo(text, nl=False)
    elif fmt == "json":
        typer.echo(json.dumps(as_plain(cfg), indent=2))
    else:
        typer.echo(f"unknown format {fmt!r}: use toml or json", err=True)
        raise typer.Exit(EXIT_CONFIG)


def _load(config: Path | None) -> Config:
    try:
        return load_config_file(config) if config is not None else load_preset("mf8480")
    except ConfigError as exc:
        _fail_config(exc)
        raise  # unreachable


def _parse_fault(text: str) -> Fault:
    """kind@start+duration, seconds of simulated time: pin_open@30+5"""
    m = re.fullmatch(r"([a-z_]+)@([0-9.]+)\+([0-9.]+)", text)
    if not m or m.group(1) not in FAULT_KINDS:
        raise typer.BadParameter(f"{text!r}: use KIND@START+DURATION with KIND one of {', '.join(FAULT_KINDS)}")
    return Fault(m.group(1), float(m.group(2)), float(m.group(3)))  # type: ignore[arg-type]


def _with_control(cfg: Config, mode: str | None, set_depth: float | None) -> Config:
    ctl = cfg.control
    if mode is not None:
        if mode not in WORK_MODES:
            typer.echo(f"unknown work mode {mode!r}: use {', '.join(WORK_MODES)}", err=True)
            raise typer.Exit(EXIT_CONFIG)
        ctl = dataclasses.replace(ctl, work_mode=mode)  # type: ignore[arg-type]
    if set_depth is not None:
        ctl = dataclasses.replace(ctl, set_depth_mm=set_depth)
    return dataclasses.replace(cfg, control=ctl)


def _default_dial(cfg: Config, hitch: str, set_depth: float) -> float:
    if hitch == "draught":
        return 1.6 * SoilSpec().draught_400_kn * (set_depth / 400.0) ** 2
    a = alpha_for_depth_deg(set_depth, cfg.fit)
    return a if hitch == "tlog" else a - 2.0


@sim_app.command("run")
def sim_run(
    seed: Annotated[int, typer.Option(help="Simulation seed (same seed, same field and noise).")] = 1,
    mode: Annotated[Optional[str], typer.Option(help="tlog work mode: work-rate, fuel or depth.")] = None,
    set_depth: Annotated[Optional[float], typer.Option("--set-depth", help="Set depth, mm.")] = None,
    hitch: Annotated[str, typer.Option(help="Who drives the hitch: position, draught, mixed or tlog.")] = "tlog",
    dial: Annotated[Optional[float], typer.Option(help="The tractor's dial (deg, or kN for draught).")] = None,
    duration: Annotated[
        Optional[float], typer.Option(help="Simulated seconds to run (default: the whole field).")
    ] = None,
    speed: Annotated[float, typer.Option(help="Simulated time per wall-clock time.")] = 1.0,
    passes: Annotated[int, typer.Option(help="Passes in the field.")] = 12,
    length: Annotated[float, typer.Option(help="Pass length, m.")] = 200.0,
    fault: Annotated[Optional[list[str]], typer.Option(help="Inject KIND@START+DURATION (s), repeatable.")] = None,
    listen: Annotated[Optional[list[str]], typer.Option(help="Zenoh endpoint to listen on.")] = None,
    connect: Annotated[Optional[list[str]], typer.Option(help="Zenoh endpoint to connect to.")] = None,
    config: Annotated[Optional[Path], typer.Option(help="Tractor configuration (default: preset mf8480).")] = None,
    fmt: Annotated[str, typer.Option("--format", help="table or json")] = "table",
) -> None:
    """Run the live loop on the simulated tractor, without recording, and print a summary."""
    from logger.bus import BusConfig
    from logger.live import LiveSim

    if hitch not in ("position", "draught", "mixed", "tlog"):
        raise typer.BadParameter(f"--hitch {hitch!r}: use position, draught, mixed or tlog")
    cfg = _with_control(_load(config), mode, set_depth)
    faults = tuple(_parse_fault(f) for f in (fault or []))
    sd = cfg.control.set_depth_mm
    spec = SimSpec(
        seed=seed,
        field=FieldSpec(passes=passes, length_m=length),
        faults=faults,
        hitch=HitchSpec(mode=hitch, dial=dial if dial is not None else _default_dial(cfg, hitch, sd)),  # type: ignore[arg-type]
    )
    bc = BusConfig(listen=tuple(listen or ()), connect=tuple(connect or ()))
    stop = threading.Event()
    old = signal.signal(signal.SIGTERM, lambda *_: stop.set())
    try:
        with LiveSim(cfg, spec, speed=speed, bus_config=bc) as live:
            try:
                summary = live.run(duration, stop)
            except KeyboardInterrupt:
                summary = live.summary(0.0)
    finally:
        signal.signal(signal.SIGTERM, old)
    if fmt == "json":
        typer.echo(json.dumps(dataclasses.asdict(summary), indent=2, default=str))
        return
    f = summary.figures
    typer.echo(f"tlog sim run: seed {seed}, hitch {hitch}, work mode {cfg.control.work_mode}, set depth {sd:g} mm")
    typer.echo(f"  simulated {summary.sim_time_s:.1f} s in {summary.wall_time_s:.1f} s of wall time")
    for chain, n in summary.published.items():
        typer.echo(f"  {chain:9s} {n:7d} messages {summary.samples[chain]:9d} samples")
    typer.echo(
        f"  controller: {summary.commands} commands ({summary.valve_received} reached the valve), "
        f"{summary.derived} derived states"
    )
    if f.get("depth_mean_mm") == f.get("depth_mean_mm"):
        typer.echo(
            f"  in work: depth {f['depth_mean_mm']:.1f} +- {f['depth_std_mm']:.1f} mm, "
            f"{100 * float(f['in_band_share']):.1f} % within +-20 mm, draught {f['draught_mean_kn']:.1f} kN, "
            f"{f['drawbar_energy_kwh_per_ha']:.1f} kWh/ha, {f['fuel_l_per_ha']:.1f} L/ha (simulator truth)"
        )
    typer.echo(f"  faults raised: {len(summary.faults_raised)}")
    for line in summary.faults_raised[:20]:
        typer.echo(f"    {line}")
    if summary.rejected:
        typer.echo(f"  rejected payloads: {summary.rejected}")
    if summary.error:
        typer.echo(f"  error: {summary.error}", err=True)
        raise typer.Exit(1)


@sim_app.command("compare")
def sim_compare(
    seed: Annotated[int, typer.Option(help="Simulation seed.")] = 1,
    set_depth: Annotated[float, typer.Option("--set-depth", help="Set depth, mm.")] = 400.0,
    passes: Annotated[int, typer.Option(help="Passes in the field.")] = 12,
    length: Annotated[float, typer.Option(help="Pass length, m.")] = 200.0,
    config: Annotated[Optional[Path], typer.Option(help="Tractor configuration (default: preset mf8480).")] = None,
    fmt: Annotated[str, typer.Option("--format", help="table or json")] = "table",
) -> None:
    """The same field and seed under the tractor's position, draught and mixed
    control and under tlog in each work mode."""
    from processing.compare import METHOD, compare

    cfg = _load(config)
    spec = SimSpec(seed=seed, field=FieldSpec(passes=passes, length_m=length))
    err = Console(stderr=True)
    with err.status("simulating") as status:
        rows = compare(cfg, spec, set_depth, progress=lambda m: status.update(m))
    if fmt == "json":
        typer.echo(json.dumps(rows))
        err.print(METHOD)
        return
    table = Table(title=f"tlog sim compare: seed {seed}, {passes} x {length:g} m, set depth {set_depth:g} mm")
    cols = [
        ("hitch", "hitch"),
        ("depth_mean_mm", "depth mm"),
        ("depth_std_mm", "std mm"),
        ("in_band_share", "in +-20 mm"),
        ("depth_max_mm", "max mm"),
        ("draught_mean_kn", "draught kN"),
        ("draught_std_kn", "std kN"),
        ("drawbar_energy_kwh_per_ha", "kWh/ha"),
        ("fuel_l_per_ha", "L/ha"),
    ]
    for _k, title in cols:
        table.add_column(title, justify="left" if _k == "hitch" else "right", no_wrap=True)
    for r in rows:
        table.add_row(
            *[
                str(r[k]) if k == "hitch" else f"{float(r[k]):.3f}" if k == "in_band_share" else f"{float(r[k]):.1f}"
                for k, _t in cols
            ]
        )
    Console(width=max(Console().width, 110)).print(table)
    typer.echo(METHOD)


@node_app.command("controller")
def node_controller(
    listen: Annotated[Optional[list[str]], typer.Option(help="Zenoh endpoint to listen on.")] = None,
    connect: Annotated[Optional[list[str]], typer.Option(help="Zenoh endpoint to connect to.")] = None,
    tractor: Annotated[Optional[str], typer.Option(help="Tractor id in the key expressions.")] = None,
    config: Annotated[Optional[Path], typer.Option(help="Tractor configuration (default: preset mf8480).")] = None,
    ready_file: Annotated[Optional[Path], typer.Option(help="Touch this file once subscribed.")] = None,
) -> None:
    """The linkage controller alone: subscribes to the chains, publishes valve
    commands, derived state and events, until SIGTERM or Ctrl-C."""
    from logger.bus import BusConfig, open_session
    from logger.live import tractor_id
    from logger.nodes import ControllerNode

    cfg = _load(config)
    stop = threading.Event()
    signal.signal(signal.SIGTERM, lambda *_: stop.set())
    session = open_session(BusConfig(listen=tuple(listen or ()), connect=tuple(connect or ())))
    node = ControllerNode(session, cfg, tractor or tractor_id(cfg))
    if ready_file is not None:
        ready_file.write_text("ready\n")
    try:
        while not stop.wait(0.2):
            pass
    except KeyboardInterrupt:
        pass
    finally:
        node.close()
        session.close()
    typer.echo(
        f"controller: {node.core.counts['blocks']} blocks, {node.core.counts['commands']} commands, "
        f"rejected {dict(node.rejected)}"
    )


def run() -> None:
    """Console-script entry point."""
    app()


# the commands of these modules register themselves on `app`
from logger import cli_inputs, cli_passes, cli_record, cli_replay, cli_verify, cli_view  # noqa: E402,F401
