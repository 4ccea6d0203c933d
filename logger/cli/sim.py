"""``tlog sim``: the live loop on the simulated tractor, and comparisons of hitch controls."""

from __future__ import annotations

import dataclasses
import signal
import threading
from typing import Annotated, Optional

import typer
from rich.console import Console
from rich.table import Table

from logger.cli.common import ConfigOption, default_dial, load_config, parse_fault, strict_json, with_control
from processing.simulator import FieldSpec, HitchSpec, SimSpec

app = typer.Typer(help="The simulated tractor: the live loop, and comparisons of hitch controls.", no_args_is_help=True)


@app.command("run")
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
    config: ConfigOption = None,
    fmt: Annotated[str, typer.Option("--format", help="table or json")] = "table",
) -> None:
    """Run the live loop on the simulated tractor, without recording, and print a summary."""
    from logger.runtime.bus import BusConfig
    from logger.runtime.session import LiveSim

    if hitch not in ("position", "draught", "mixed", "tlog"):
        raise typer.BadParameter(f"--hitch {hitch!r}: use position, draught, mixed or tlog")
    cfg = with_control(load_config(config), mode, set_depth)
    faults = tuple(parse_fault(f) for f in (fault or []))
    sd = cfg.control.set_depth_mm
    spec = SimSpec(
        seed=seed,
        field=FieldSpec(passes=passes, length_m=length),
        faults=faults,
        hitch=HitchSpec(mode=hitch, dial=dial if dial is not None else default_dial(cfg, hitch, sd)),  # type: ignore[arg-type]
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
        typer.echo(strict_json(dataclasses.asdict(summary), indent=2))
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
    typer.echo(f"  faults raised: {summary.faults}")
    for line in summary.faults_raised[:20]:
        typer.echo(f"    {line}")
    if summary.rejected:
        typer.echo(f"  rejected payloads: {summary.rejected}")
    if summary.error:
        typer.echo(f"  error: {summary.error}", err=True)
        raise typer.Exit(1)


@app.command("compare")
def sim_compare(
    seed: Annotated[int, typer.Option(help="Simulation seed.")] = 1,
    set_depth: Annotated[float, typer.Option("--set-depth", help="Set depth, mm.")] = 400.0,
    passes: Annotated[int, typer.Option(help="Passes in the field.")] = 12,
    length: Annotated[float, typer.Option(help="Pass length, m.")] = 200.0,
    config: ConfigOption = None,
    fmt: Annotated[str, typer.Option("--format", help="table or json")] = "table",
) -> None:
    """The same field and seed under the tractor's position, draught and mixed
    control and under tlog in each work mode."""
    from processing.compare import METHOD, compare

    cfg = load_config(config)
    spec = SimSpec(seed=seed, field=FieldSpec(passes=passes, length_m=length))
    err = Console(stderr=True)
    with err.status("simulating") as status:
        rows = compare(cfg, spec, set_depth, progress=lambda m: status.update(m))
    if fmt == "json":
        typer.echo(strict_json(rows))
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
