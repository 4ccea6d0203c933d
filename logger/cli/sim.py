"""``tlog sim``: the live loop on the simulated tractor, and comparisons of hitch controls."""

from __future__ import annotations

import dataclasses
import os
import signal
import threading
from concurrent.futures import ProcessPoolExecutor
from contextlib import nullcontext
from typing import Annotated, Any, Optional

import typer
from rich.console import Console
from rich.table import Table

from fieldsim import FieldSpec, HitchSpec, SimSpec
from logger.cli.common import (
    ConfigOption,
    ConnectOption,
    FieldVariationOption,
    ListenOption,
    SoilChangeOption,
    StartUtcOption,
    default_dial,
    field_variation,
    load_config,
    parse_fault,
    strict_json,
    with_control,
    with_season,
)
from processing.config import WORK_MODES, Config
from trials.compare import DEFAULT_FIELD, HITCHES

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
    variation: FieldVariationOption = "moderate",
    listen: ListenOption = None,
    connect: ConnectOption = None,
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
        field=FieldSpec(passes=passes, length_m=length, variation=field_variation(variation)),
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


def _seeds(seed: int, seeds: str | None) -> list[int]:
    if not seeds:
        return [seed]
    try:
        out = [int(x) for x in seeds.split(",") if x.strip()]
    except ValueError:
        raise typer.BadParameter(f"--seeds {seeds!r}: use comma-separated whole numbers, e.g. 1,2,3") from None
    if not out:
        raise typer.BadParameter("--seeds: give at least one seed")
    return out


def _jobs(jobs: int | None, tasks: int) -> int:
    return max(1, min(jobs if jobs is not None else (os.cpu_count() or 1), tasks))


def _lower_speeds(text: str | None) -> list[float] | None:
    if not text:
        return None
    try:
        out = [float(x) for x in text.split(",") if x.strip()]
    except ValueError:
        msg = f"--lower-speed-mm-s {text!r}: use comma-separated speeds in mm/s, e.g. 10,30,60"
        raise typer.BadParameter(msg) from None
    if not out or not all(0.1 <= v <= 1000.0 for v in out):
        raise typer.BadParameter(f"--lower-speed-mm-s {text!r}: speeds between 0.1 and 1000 mm/s")
    return out


def _ci(fig: dict[str, object], fmt: str) -> str:
    """A paired difference as 'mean [low, high]' (or 'mean (one seed)')."""
    m = float(fig["mean_diff"])  # type: ignore[arg-type]
    ci = fig["ci95"]
    if not isinstance(ci, list):
        return fmt.format(m) + " (no CI)"
    return f"{fmt.format(m)} [{fmt.format(float(ci[0]))}, {fmt.format(float(ci[1]))}]"


@app.command("compare")
def sim_compare(
    seed: Annotated[int, typer.Option(help="Simulation seed (one field).")] = 1,
    seeds: Annotated[
        Optional[str], typer.Option(help="Several seeds, comma-separated (1,2,3,4,5): each row's mean and spread.")
    ] = None,
    set_depth: Annotated[float, typer.Option("--set-depth", help="Set depth, mm.")] = 400.0,
    passes: Annotated[int, typer.Option(help="Passes in each field.")] = DEFAULT_FIELD.passes,
    length: Annotated[float, typer.Option(help="Pass length, m.")] = DEFAULT_FIELD.length_m,
    dial: Annotated[
        str,
        typer.Option(
            help="How the tractor's dial is set: once (on the depth wheel over the first 30 m of the first pass, "
            "then left alone) or oracle (searched on the whole field's true depth, for reference)."
        ),
    ] = "once",
    equal_guarantee: Annotated[
        bool,
        typer.Option(
            "--equal-guarantee",
            help="Search every hitch's setting until 5 % of the distance is shallower than the guarantee depth.",
        ),
    ] = False,
    guarantee_mm: Annotated[
        Optional[float], typer.Option("--guarantee-mm", help="The guarantee depth D_min, mm (default: by --mode).")
    ] = None,
    mode: Annotated[
        str, typer.Option(help="Work mode whose allowed shortfall sets D_min: depth (-20 mm), fuel (-20 %), work-rate.")
    ] = "depth",
    lower_speed_mm_s: Annotated[
        Optional[str],
        typer.Option(
            "--lower-speed-mm-s",
            help="The hitch's lowering speed in work, mm/s (the simulator's, and tlog configured for it); several "
            "comma-separated (10,30,60): the comparison at each. Default: the simulator's own.",
        ),
    ] = None,
    hitch: Annotated[
        Optional[list[str]], typer.Option(help=f"Only these hitches (repeatable): {', '.join(HITCHES)}.")
    ] = None,
    jobs: Annotated[Optional[int], typer.Option(help="Processes to run on (default: one per core).")] = None,
    variation: FieldVariationOption = "moderate",
    config: ConfigOption = None,
    fmt: Annotated[str, typer.Option("--format", help="table or json")] = "table",
) -> None:
    """The same fields under the tractor's position, draught and mixed control
    and under tlog in each work mode: each row's mean and spread over the seeds,
    and each tlog mode's difference from each tractor mode paired per seed."""
    from trials.compare import DIAL_METHODS, compare, guarantee_depth_mm, method_text

    if mode not in WORK_MODES:
        raise typer.BadParameter(f"--mode {mode!r}: use {', '.join(WORK_MODES)}")
    if dial not in DIAL_METHODS:
        raise typer.BadParameter(f"--dial {dial!r}: use {' or '.join(DIAL_METHODS)}")
    hitches = tuple(hitch) if hitch else HITCHES
    unknown = [h for h in hitches if h not in HITCHES]
    if unknown:
        raise typer.BadParameter(f"--hitch {unknown[0]!r}: use {', '.join(HITCHES)}")
    if guarantee_mm is not None and not 0.0 < guarantee_mm < set_depth + 200.0:
        raise typer.BadParameter(f"--guarantee-mm {guarantee_mm:g}: a depth between 0 and the set depth")
    speeds = _lower_speeds(lower_speed_mm_s)
    cfg = load_config(config)
    seed_list = _seeds(seed, seeds)
    field = FieldSpec(passes=passes, length_m=length, variation=field_variation(variation))
    spec = SimSpec(seed=seed_list[0], field=field)
    d_min = guarantee_mm if guarantee_mm is not None else guarantee_depth_mm(mode, set_depth)
    err = Console(stderr=True)
    n_jobs = _jobs(jobs, len(hitches) * len(seed_list) * len(speeds or [None]))
    with err.status("simulating") as status, ProcessPoolExecutor(n_jobs) if n_jobs > 1 else nullcontext() as ex:
        out = compare(
            cfg, spec, set_depth, hitches, progress=lambda m: status.update(m), seeds=seed_list,
            equal_guarantee=equal_guarantee, guarantee_mm=d_min, executor=ex, dial=dial, lower_speeds_mm_s=speeds,
        )  # fmt: skip
    method = method_text(equal_guarantee, dial)
    rows, pairs = out["rows"], out["paired"]
    if fmt == "json":
        settings = {"seeds": seed_list, "passes": passes, "length_m": length, "set_depth_mm": set_depth,
                    "dial": "guarantee-search" if equal_guarantee else dial, "equal_guarantee": equal_guarantee,
                    "guarantee_depth_mm": d_min, "lower_speeds_mm_s": speeds}  # fmt: skip
        typer.echo(strict_json({"settings": settings, "rows": rows, "paired": pairs, "method": method}))
        err.print(method)
        return
    how = (
        f"equal guarantee: 95 % of the distance at {d_min:g} mm or deeper"
        if equal_guarantee
        else f"set depth, dials {dial}"
    )
    several = speeds is not None and len(speeds) > 1
    table = Table(
        title=f"tlog sim compare: seeds {','.join(map(str, seed_list))}, {passes} x {length:g} m, "
        f"set depth {set_depth:g} mm, {how}"
    )
    cols = [
        ("hitch", "hitch", ""),
        ("lower_speed_mm_s", "lower mm/s", "{:g}"),
        ("dial", "setting", "{:.1f}"),
        ("depth_mean_mm", "depth mm", "{:.1f}"),
        ("depth_std_mm", "std mm", "{:.1f}"),
        ("depth_std_detrended_mm", "std detr. mm", "{:.1f}"),
        ("depth_rmse_to_set_mm", "rmse mm", "{:.1f}"),
        ("in_band_share", "in +-20 mm", "{:.3f}"),
        ("share_below_guarantee", f"< {d_min:g} mm", "{:.3f}"),
        ("draught_mean_kn", "draught kN", "{:.1f}"),
        ("drawbar_energy_kwh_per_ha", "kWh/ha", "{:.1f}"),
        ("fuel_l_per_ha", "L/ha", "{:.2f}"),
    ]
    if not several:
        cols = [c for c in cols if c[0] != "lower_speed_mm_s"]
    for k, title, _f in cols:
        table.add_column(title, justify="left" if k == "hitch" else "right", no_wrap=True)
    for r in rows:
        cells = []
        for k, _t, f in cols:
            if k == "hitch":
                cells.append(str(r[k]))
                continue
            text = f.format(float(r[k]))
            if len(seed_list) > 1 and k != "lower_speed_mm_s":
                text += " ± " + f.format(float(r["spread"][k]))
            cells.append(text)
        table.add_row(*cells)
    wide = Console(width=max(Console().width, 200))
    wide.print(table)
    ptab = Table(title="tlog - tractor on the same seeds: mean difference [95 % interval over the seeds]")
    pcols = [("depth_std_mm", "std mm", "{:+.1f}"), ("depth_std_detrended_mm", "std detr. mm", "{:+.1f}"),
             ("depth_rmse_to_set_mm", "rmse mm", "{:+.1f}"), ("depth_mean_mm", "depth mm", "{:+.1f}"),
             ("share_below_guarantee", f"< {d_min:g} mm", "{:+.3f}"),
             ("drawbar_energy_kwh_per_ha", "kWh/ha", "{:+.1f}"), ("fuel_l_per_ha", "L/ha", "{:+.2f}")]  # fmt: skip
    ptab.add_column("tlog - tractor", no_wrap=True)
    if several:
        ptab.add_column("lower mm/s", justify="right")
    for _k, title, _f in pcols:
        ptab.add_column(title, justify="right", no_wrap=True)
    for p in pairs:
        lead = [f"{p['tlog']} - {p['tractor']}"] + ([f"{p['lower_speed_mm_s']:g}"] if several else [])
        ptab.add_row(*lead, *[_ci(p["figures"][k], f) for k, _t, f in pcols])
    if pairs:
        wide.print(ptab)
        if len(seed_list) < 2:
            typer.echo("One seed: the differences have no interval (give --seeds for one).")
    typer.echo(method)
    typer.echo("setting: the dial (deg; kN of pin draught for draught control), tlog's set depth (mm)")


@app.command("validate")
def sim_validate(
    treatment: Annotated[
        Optional[list[int]], typer.Option(help="Treatment 1-6 of Appendix C (repeatable; default all).")
    ] = None,
    windows: Annotated[int, typer.Option(help="24 m windows per pass.")] = 6,
    passes: Annotated[int, typer.Option(help="Passes per treatment.")] = 2,
    seed: Annotated[int, typer.Option(help="Simulation seed.")] = 1,
    jobs: Annotated[Optional[int], typer.Option(help="Processes to run on (default: one per core).")] = None,
    config: ConfigOption = None,
    fmt: Annotated[str, typer.Option("--format", help="table or json")] = "table",
) -> None:
    """The simulator against the study's six treatments (Appendix C), on 24 m
    windows at the depths the study worked: fitted on 1, 2, 4 and 6, validated
    on 3 and 5."""
    from trials.validate import TREATMENTS, public_rows, validate

    numbers = tuple(treatment or [t.number for t in TREATMENTS])
    bad = [n for n in numbers if n not in {t.number for t in TREATMENTS}]
    if bad:
        raise typer.BadParameter(f"--treatment {bad[0]}: Appendix C numbers its treatments 1-6")
    if windows < 1 or passes < 1:
        raise typer.BadParameter("--windows and --passes: at least 1")
    cfg = load_config(config)
    n_jobs = _jobs(jobs, len(numbers))
    err = Console(stderr=True)
    with err.status("simulating") as status, ProcessPoolExecutor(n_jobs) if n_jobs > 1 else nullcontext() as ex:
        rows = validate(cfg, SimSpec(seed=seed), numbers, windows, passes, lambda m: status.update(m), ex)
    if fmt == "json":
        typer.echo(strict_json([row for r in rows for row in public_rows(r)]))
        return
    table = Table(
        title=f"tlog sim validate: Appendix C, {passes} x {windows} windows of 24 m per treatment and the whole "
        "passes, sim / study"
    )
    heads = [("treatment", "#"), ("hitch", "control"), ("nominal_depth_mm", "depth"), ("role", "role"),
             ("window", "window")]  # fmt: skip
    figs = [("fx_mean_kn", "Fx kN"), ("fx_std_kn", "Fx std"), ("aid_mean_mm", "AID mm"), ("aid_std_mm", "AID std"),
            ("iid_mean_mm", "IID mm"), ("iid_std_mm", "IID std")]  # fmt: skip
    for _k, title in heads + figs:
        table.add_column(title, justify="right", no_wrap=True)
    for r in rows:
        for row in public_rows(r):
            cells = [str(r["treatment"]), r["hitch"], f"{r['nominal_depth_mm']:g}", r["role"], row["window"]]
            for k, _t in figs:
                sim, study = float(row["sim"][k]), float(r["study"][k])
                cells.append(f"{sim:.1f} / {study:.1f} ({100 * (sim / study - 1):+.0f} %)")
            table.add_row(*cells)
    Console(width=max(Console().width, 200)).print(table)
    typer.echo("Weight transfer at the same windows, dZF kN (sim free body / tlog's published Eq 3.12 / study):")
    for r in rows:
        e = r["extra"]
        typer.echo(f"  treatment {r['treatment']}: {e['dzf_mean_kn']:.1f} / {e['published_dzf_mean_kn']:.1f} / "
                   f"{e['study_dzf_mean_kn']:.1f}")  # fmt: skip


@app.command("truth")
def sim_truth(
    out: Annotated[Optional[str], typer.Option(help="The GeoJSON file to write (WGS84).")] = None,
    seed: Annotated[int, typer.Option(help="Simulation seed (the field of `tlog sim run` / `record` with it).")] = 1,
    passes: Annotated[int, typer.Option(help="Passes in the field.")] = 12,
    length: Annotated[float, typer.Option(help="Pass length, m.")] = 200.0,
    grid_m: Annotated[float, typer.Option(help="Spacing of the sampled truth, m.")] = 2.0,
    patches_per_ha: Annotated[
        Optional[float], typer.Option(help="Compacted patches per ha, where the simulator was given other than its.")
    ] = None,
    patch_gain: Annotated[Optional[float], typer.Option(help="Their mean gain, likewise.")] = None,
    variation: FieldVariationOption = "moderate",
    start_utc: StartUtcOption = None,
    soil_change: SoilChangeOption = None,
    series: Annotated[
        Optional[str],
        typer.Option(help="Also write the run's 10 Hz truth (slip, ground speed, depth, draught) to this CSV."),
    ] = None,
    series_hitch: Annotated[
        str, typer.Option(help="--series: who drives the hitch, as `tlog record --sim --hitch`.")
    ] = "tlog",
    config: ConfigOption = None,
) -> None:
    """The simulated field's truth for a seed, from the simulator's own physics: each
    compacted patch as a Point (``radius_m``, ``gain``), each soil zone's centre as a
    Point (``zone``, ``gain``, ``moisture_offset_pct``), and on a grid, as Points: the
    combined soil resistance at the reference depth and work speed
    (``soil_resistance_kn``), its layers (``zone``, ``zone_factor``,
    ``gradient_factor``, ``moisture_factor``, ``small_scale_factor``), the soil's
    moisture (``moisture_pct``) and what it does (``cone_index_ratio``,
    ``sinkage_factor``, ``rolling_resistance``), the surface elevation
    (``elevation_m``), its large-scale trend without the undulations
    (``elevation_trend_m``) and that trend's slope (``slope_pct``). With
    ``--series``, the run's truth every 100 ms at the recording's sample times
    (``t_ns``, ``true_depth_mm``, ``true_slip_front``, ``true_slip_rear``,
    ``true_ground_speed_m_s``, ``true_draught_kn``)."""
    import numpy as np

    from fieldsim import physics as ph
    from fieldsim.sensors import local_to_wgs84
    from fieldsim.tractor import TractorSim

    cfg = load_config(config)
    if series is not None:
        _truth_series(cfg, seed, passes, length, series_hitch, series, variation)
        if out is None:
            return
    if out is None:
        raise typer.BadParameter("give --out (the GeoJSON) or --series (the CSV)", param_hint="--out")
    soil_args: dict[str, Any] = {
        k: v for k, v in (("patches_per_ha", patches_per_ha), ("patch_gain", patch_gain)) if v is not None}
    spec = SimSpec(seed=seed, field=FieldSpec(passes=passes, length_m=length, variation=field_variation(variation)))
    if soil_args:
        spec = dataclasses.replace(spec, soil=dataclasses.replace(spec.soil, **soil_args))
    spec = with_season(spec, start_utc, soil_change)
    sim = TractorSim(cfg, spec)
    field, f, soil = sim.field, spec.field, spec.soil
    feats: list[dict[str, object]] = []
    for c in soil.changes:
        clat, clon = local_to_wgs84(f, np.array([c.east_m]), np.array([c.north_m]))
        feats.append({"type": "Feature", "geometry": {"type": "Point", "coordinates": [float(clon[0]), float(clat[0])]},
                      "properties": {"kind": "soil_change", "east_m": c.east_m, "north_m": c.north_m,
                                     "radius_m": c.radius_m, "gain": c.gain}})  # fmt: skip
    if field.patches.size:
        plat, plon = local_to_wgs84(f, field.patches[:, 0], field.patches[:, 1])
        for la, lo, g in zip(plat.tolist(), plon.tolist(), field.patch_gain.tolist(), strict=True):
            feats.append({"type": "Feature", "geometry": {"type": "Point", "coordinates": [lo, la]},
                          "properties": {"kind": "patch", "radius_m": soil.patch_radius_m, "gain": g}})  # fmt: skip
    if field.varies:
        zlat, zlon = local_to_wgs84(f, field.zone_xy[:, 0], field.zone_xy[:, 1])
        for i, (la, lo, g, m) in enumerate(zip(zlat.tolist(), zlon.tolist(), field.zone_gain.tolist(),
                                               field.zone_moisture_pct.tolist(), strict=True)):  # fmt: skip
            feats.append({"type": "Feature", "geometry": {"type": "Point", "coordinates": [lo, la]},
                          "properties": {"kind": "zone", "zone": i, "gain": round(g, 4),
                                         "moisture_offset_pct": round(m, 3)}})  # fmt: skip
    xs = np.arange(0.0, f.length_m + 1e-9, grid_m)
    ys = np.arange(-f.spacing_m / 2, (f.passes - 0.5) * f.spacing_m + 1e-9, grid_m)
    gx, gy = (a.ravel() for a in np.meshgrid(xs, ys))
    # the simulator's draught at its reference depth and work speed: draught_ref_kn x the soil's factor
    k = soil.draught_ref_kn * field.resistance(gx, gy)
    z = f.origin_alt_m + field.height_mm(gx, gy) / 1000.0

    def trend_m(x: np.ndarray, y: np.ndarray) -> np.ndarray:
        out: np.ndarray = f.origin_alt_m + (field.slope * x * 1000.0 + field.trend_mm(x, y)) / 1000.0
        return out

    zt = trend_m(gx, gy)
    dzx, dzy = trend_m(gx + 0.5, gy) - trend_m(gx - 0.5, gy), trend_m(gx, gy + 0.5) - trend_m(gx, gy - 0.5)
    slope = 100.0 * np.hypot(dzx, dzy)
    moist = field.moisture_pct(gx, gy)
    ci = field.cone_index_ratio(gx, gy)
    layers = {
        "zone": field.zone(gx, gy).tolist() if field.varies else [0] * gx.size,
        "zone_factor": field.zone_factor(gx, gy),
        "gradient_factor": field.gradient_factor(gx, gy),
        "moisture_factor": ph.moisture_draught_factor(ci, soil),
        "change_factor": field.change_factor(gx, gy),
        "small_scale_factor": field.small_resistance(gx, gy),
        "moisture_pct": moist,
        "cone_index_ratio": ci,
        "sinkage_factor": ph.sinkage_factor(ci),
        "rolling_resistance": soil.rolling_resistance * ph.rolling_resistance_factor(ci, soil),
        "elevation_trend_m": zt,
        "slope_pct": slope,
    }
    cols = {n: v if isinstance(v, list) else np.round(np.broadcast_to(v, gx.shape), 4).tolist()
            for n, v in layers.items()}  # fmt: skip
    lat, lon = local_to_wgs84(f, gx, gy)
    for i, (la, lo, kk, zz) in enumerate(zip(lat.tolist(), lon.tolist(), k.tolist(), z.tolist(), strict=True)):
        props: dict[str, object] = {"kind": "grid", "soil_resistance_kn": round(kk, 4), "elevation_m": round(zz, 4)}
        props.update((n, c[i]) for n, c in cols.items())
        feats.append({"type": "Feature", "geometry": {"type": "Point", "coordinates": [round(lo, 9), round(la, 9)]},
                      "properties": props})  # fmt: skip
    doc = {
        "type": "FeatureCollection",
        "name": f"tlog_sim_truth_seed_{seed}",
        "tlog": {"seed": seed, "passes": passes, "length_m": length, "reference_depth_mm": soil.ref_depth_mm,
                 "work_speed_m_s": f.work_speed_m_s, "depth_exponent": soil.depth_exponent,
                 "field_variation": f.variation, "reference_moisture_pct": soil.ref_moisture_pct,
                 "start_utc_ns": spec.start_utc_ns},
        "features": feats,
    }
    with open(out, "w", encoding="utf-8") as fh:
        fh.write(strict_json(doc))
    zones = f", {len(set(cols['zone']))} soil zone(s)" if field.varies else ""
    typer.echo(f"{len(field.patches)} patch(es){zones}, {gx.size} grid points -> {out}")


def _truth_series(cfg: Config, seed: int, passes: int, length: float, hitch: str, path: str, variation: str) -> None:
    """``tlog sim truth --series``: the run of ``tlog record --sim`` with these
    options (tlog's controller in the loop with ``--series-hitch tlog``), its truth every 100 ms."""
    from fieldsim.series import TruthSeries
    from logger.cli.common import sim_spec
    from trials.closedloop import run

    spec = sim_spec(cfg, seed, passes, length, hitch, variation=variation)
    ts = TruthSeries()
    for step in run(cfg, spec, use_tlog=hitch == "tlog", derived=False):
        ts.add(step.truth)
    with open(path, "w", encoding="utf-8") as fh:
        fh.write(ts.csv())
    typer.echo(f"{len(ts.rows)} rows of 10 Hz truth -> {path}")
