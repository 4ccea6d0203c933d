"""What the command groups share: loading the configuration, the simulated
tractor's options, sizes and durations, the recording options, signals."""

from __future__ import annotations

import dataclasses
import json
import math
import re
import signal
import threading
from collections.abc import Callable
from pathlib import Path
from typing import Annotated, Any, Optional

import typer

from fieldsim import FAULT_KINDS, Fault, SimSpec
from logger.runtime.configfile import load_config_file
from processing.config import WORK_MODES, Config, load_preset
from processing.kinematics import alpha_for_depth_deg
from storage.mcap_io import WriterOptions
from storage.recording import SplitPolicy

#: a command that ran and failed (a file it could not read, a recording that stopped on an error)
EXIT_FAILED = 1
#: unusable input (a configuration, an option, a file that is not tlog's): any TlogError
EXIT_USAGE = 2
EXIT_CONFIG = EXIT_USAGE

ConfigOption = Annotated[Optional[Path], typer.Option(help="Tractor configuration (default: preset mf8480).")]
ListenOption = Annotated[Optional[list[str]], typer.Option(help="Zenoh endpoint to listen on.")]
ConnectOption = Annotated[Optional[list[str]], typer.Option(help="Zenoh endpoint to connect to.")]
TractorOption = Annotated[Optional[str], typer.Option(help="Tractor id in the key expressions.")]
SourceOptionOption = Annotated[
    Optional[list[str]],
    typer.Option("--source-option", help="SOURCE.KEY=VALUE for a source (over its [inputs.SOURCE] table)."),
]


def load_config(config: Path | None) -> Config:
    """A file's configuration, or the preset mf8480's (a ConfigError reaches the app's handler: exit 2)."""
    return load_config_file(config) if config is not None else load_preset("mf8480")


def parse_fault(text: str) -> Fault:
    """kind@start+duration, seconds of simulated time: pin_open@30+5"""
    m = re.fullmatch(r"([a-z_]+)@([0-9.]+)\+([0-9.]+)", text)
    if not m or m.group(1) not in FAULT_KINDS:
        raise typer.BadParameter(f"{text!r}: use KIND@START+DURATION with KIND one of {', '.join(FAULT_KINDS)}")
    return Fault(m.group(1), float(m.group(2)), float(m.group(3)))  # type: ignore[arg-type]


def parse_stop(text: str) -> tuple[int, float]:
    """pass:seconds, a stop at the headland after that pass (numbered from 1): 3:3600"""
    m = re.fullmatch(r"([0-9]+):([0-9.]+)", text.strip())
    if not m or int(m.group(1)) < 1:
        raise typer.BadParameter(f"{text!r}: use PASS:SECONDS, e.g. 3:3600 (an hour at the headland after pass 3)")
    return int(m.group(1)) - 1, float(m.group(2))


def parse_lift(text: str) -> tuple[int, float, float]:
    """pass:at_m:length_m, a lift over an obstacle in a pass (numbered from 1): 2:40:4"""
    m = re.fullmatch(r"([0-9]+):([0-9.]+):([0-9.]+)", text.strip())
    if not m or int(m.group(1)) < 1:
        raise typer.BadParameter(f"{text!r}: use PASS:AT_M:LENGTH_M, e.g. 2:40:4 (a 4 m lift 40 m into pass 2)")
    return int(m.group(1)) - 1, float(m.group(2)), float(m.group(3))


def sim_spec(
    cfg: Config,
    seed: int,
    passes: int,
    length: float,
    hitch: str,
    faults: list[str] | None = None,
    stops: list[str] | None = None,
    lifts: list[str] | None = None,
    variation: str = "moderate",
    start_utc: str | None = None,
    soil_changes: list[str] | None = None,
) -> Any:
    """The simulated tractor's run from the command line's options."""
    from fieldsim import FieldSpec, HitchSpec, SimSpec

    if hitch not in ("position", "draught", "mixed", "tlog"):
        raise typer.BadParameter(f"--hitch {hitch!r}: use tlog, position, draught or mixed", param_hint="--hitch")
    spec = SimSpec(
        seed=seed,
        field=FieldSpec(
            passes=passes,
            length_m=length,
            stops=tuple(parse_stop(s) for s in stops or ()),
            obstacles=tuple(parse_lift(x) for x in lifts or ()),
            variation=field_variation(variation),
        ),
        faults=tuple(parse_fault(f) for f in (faults or [])),
        hitch=HitchSpec(mode=hitch, dial=default_dial(cfg, hitch, cfg.control.set_depth_mm)),  # type: ignore[arg-type]
    )
    return with_season(spec, start_utc, soil_changes)


def with_season(spec: Any, start_utc: str | None, soil_changes: list[str] | None) -> Any:
    """The run on another start (``--start-utc``, ISO 8601, UTC) with the soil changed (``--soil-change``)."""
    import dataclasses
    from datetime import UTC, datetime

    from fieldsim import SoilChange

    if start_utc:
        try:
            t = datetime.fromisoformat(start_utc.replace("Z", "+00:00"))
        except ValueError:
            raise typer.BadParameter(f"{start_utc!r} is not an ISO 8601 time", param_hint="--start-utc") from None
        if t.tzinfo is None:
            t = t.replace(tzinfo=UTC)
        spec = dataclasses.replace(spec, start_utc_ns=round(t.timestamp() * 1e6) * 1000)
    if soil_changes:
        try:
            changes = tuple(SoilChange.parse(c) for c in soil_changes)
        except ValueError as exc:
            raise typer.BadParameter(str(exc), param_hint="--soil-change") from None
        spec = dataclasses.replace(spec, soil=dataclasses.replace(spec.soil, changes=changes))
    return spec


#: the simulated field's large-scale variation (FieldSpec.variation)
FieldVariationOption = Annotated[
    str,
    typer.Option(
        "--field-variation",
        help="Simulated field: large-scale variation (soil zones, gradient, moisture, slopes): none, moderate, strong.",
    ),
]


def field_variation(text: str) -> Any:
    """``--field-variation``: none, moderate or strong (FieldSpec.variation)."""
    from fieldsim.specs import FIELD_VARIATIONS

    if text not in FIELD_VARIATIONS:
        raise typer.BadParameter(f"{text!r}: use {', '.join(FIELD_VARIATIONS)}", param_hint="--field-variation")
    return text


#: the simulated tractor's lifts over obstacles
LiftOption = Annotated[
    Optional[list[str]],
    typer.Option("--lift", help="Simulated tractor: lift PASS:AT_M:LENGTH_M over an obstacle in a pass."),
]
#: the simulated tractor's stops at the headland
StopOption = Annotated[
    Optional[list[str]],
    typer.Option("--stop", help="Simulated tractor: stand PASS:SECONDS at the headland after a pass."),
]


def with_control(cfg: Config, mode: str | None, set_depth: float | None) -> Config:
    ctl = cfg.control
    if mode is not None:
        if mode not in WORK_MODES:
            typer.echo(f"unknown work mode {mode!r}: use {', '.join(WORK_MODES)}", err=True)
            raise typer.Exit(EXIT_CONFIG)
        ctl = dataclasses.replace(ctl, work_mode=mode)  # type: ignore[arg-type]
    if set_depth is not None:
        ctl = dataclasses.replace(ctl, set_depth_mm=set_depth)
    return dataclasses.replace(cfg, control=ctl)


def default_dial(cfg: Config, hitch: str, set_depth: float) -> float:
    """The tractor's dial for about a set depth (tlog: its own set point's angle)."""
    if hitch == "tlog":
        return float(alpha_for_depth_deg(set_depth, cfg.fit))
    from trials.compare import first_dial

    return first_dial(cfg, SimSpec(), hitch, set_depth)  # type: ignore[arg-type]


_UNITS = {
    "": 1,
    "b": 1,
    "k": 1000,
    "kb": 1000,
    "m": 1000**2,
    "mb": 1000**2,
    "g": 1000**3,
    "gb": 1000**3,
    "t": 1000**4,
    "tb": 1000**4,
    "kib": 2**10,
    "mib": 2**20,
    "gib": 2**30,
    "tib": 2**40,
}
_SECONDS = {"": 1, "s": 1, "m": 60, "min": 60, "h": 3600}


def parse_size(text: str) -> int:
    """'1GiB', '500MB', '1048576' -> bytes."""
    m = re.fullmatch(r"\s*([0-9]*\.?[0-9]+)\s*([a-zA-Z]*)\s*", text)
    if not m or m.group(2).lower() not in _UNITS:
        raise typer.BadParameter(f"{text!r}: a size such as 500MB, 1GiB or 1048576 (bytes)")
    return int(float(m.group(1)) * _UNITS[m.group(2).lower()])


def parse_duration(text: str) -> float:
    """'10m', '1h', '90s', '90' -> seconds."""
    m = re.fullmatch(r"\s*([0-9]*\.?[0-9]+)\s*([a-z]*)\s*", text)
    if not m or m.group(2) not in _SECONDS:
        raise typer.BadParameter(f"{text!r}: a duration such as 90, 90s, 10m or 1h")
    return float(m.group(1)) * _SECONDS[m.group(2)]


#: the summary-database options of `tlog record` and `tlog node recorder` (and the cell length of `tlog reindex`)
RecordDbOption = Annotated[
    Optional[str], typer.Option("--db", help="Summary database: a path or SQLAlchemy URL (default: OUT/tlog.sqlite).")
]
SummaryOption = Annotated[
    bool, typer.Option("--summary/--no-summary", help="Write each pass's summary and map cells to the database.")
]
CellMOption = Annotated[float, typer.Option("--cell-m", help="Map cell length along a pass, m.", min=0.5)]
PassBreakOption = Annotated[
    float,
    typer.Option(
        "--pass-break", help="Seconds standing still with the implement raised that end a pass.", min=1.0
    ),
]


StartOption = Annotated[
    Optional[str],
    typer.Option("--start", help="UTC time of the capture's first frame (e.g. 2026-06-01T06:00:00Z)."),
]


def start_ns_of(start: str | None) -> int | None:
    """``--start`` as ns since the epoch (a usage error when it is not a time)."""
    if start is None:
        return None
    from logger.offline.timeline import parse_utc

    try:
        return parse_utc(start)
    except ValueError:
        raise typer.BadParameter(f"{start!r}: a UTC time such as 2026-06-01T06:00:00Z", param_hint="--start") from None


def finite(obj: Any) -> Any:
    """``obj`` with every NaN or infinity (floats, numpy scalars, in dicts,
    lists and tuples) replaced by None."""
    if isinstance(obj, float):
        return obj if math.isfinite(obj) else None
    if isinstance(obj, dict):
        return {k: finite(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [finite(v) for v in obj]
    item = getattr(obj, "item", None)  # a numpy scalar
    if item is not None and getattr(obj, "shape", None) == ():
        return finite(item())
    return obj


def strict_json(obj: Any, **kw: Any) -> str:
    """JSON any parser takes (RFC 8259): NaN and infinities as null, other
    objects (paths, times) as their text. Every ``--format json`` goes through it."""
    return json.dumps(finite(obj), allow_nan=False, default=str, **kw)


def log_console(stderr: bool = False) -> Any:
    """A rich console for a command's log lines: the terminal's own, else
    (a pipe, a file, a service's journal) one that never wraps a line."""
    from rich.console import Console

    c = Console(stderr=stderr)
    return c if c.is_terminal else Console(stderr=stderr, width=200, soft_wrap=True)


def stop_on_signals(stop: threading.Event) -> Callable[[], None]:
    """SIGTERM and Ctrl-C set ``stop``; returns the restorer."""
    old_term = signal.signal(signal.SIGTERM, lambda *_: stop.set())
    old_int = signal.signal(signal.SIGINT, lambda *_: stop.set())

    def restore() -> None:
        signal.signal(signal.SIGTERM, old_term)
        signal.signal(signal.SIGINT, old_int)

    return restore


def record_options(
    out: Path,
    split_size: str | None,
    split_duration: str | None,
    min_free: str,
    flush_interval: float,
    fsync: bool,
    field: str,
    operator: str,
    db: str | None = None,
    summary: bool = True,
    cell_m: float = 5.0,
    pass_break_s: float = 30.0,
) -> Any:
    """The recording options of `tlog record` and `tlog node recorder` from their flags."""
    from logger.agronomy.feed import open_summary_log
    from logger.runtime.record import RecordOptions
    from storage.summary_db import DEFAULT_DB_NAME

    return RecordOptions(
        out,
        SplitPolicy(
            parse_size(split_size) if split_size else 0,
            int(parse_duration(split_duration) * 1e9) if split_duration else 0,
        ),
        parse_size(min_free),
        WriterOptions(flush_interval_ns=int(flush_interval * 1e9), fsync=fsync),
        field,
        operator,
        db=(db or str(out / DEFAULT_DB_NAME)) if summary else None,
        cell_m=cell_m,
        pass_break_s=pass_break_s,
        summary_log=open_summary_log,
    )


# --- the fleet: a tractor connecting to the office's router --------------------------

UserOption = Annotated[
    Optional[str],
    typer.Option(
        "--user", help="Zenoh user to connect as (the tractor's, to the office's router; with --password-file)."
    ),
]
PasswordFileOption = Annotated[
    Optional[Path], typer.Option("--password-file", help="File holding --user's password (its first line).")
]
TlsRootOption = Annotated[
    Optional[Path], typer.Option("--tls-root-ca", help="CA certificate that signed the router's (for tls/ endpoints).")
]
SyncEveryOption = Annotated[
    float,
    typer.Option("--sync-every", help="With --user: seconds between syncs to the office (and on reconnect); 0: never."),
]


def tractor_bus_config(
    tractor: str,
    listen: list[str] | None,
    connect: list[str] | None,
    user: str | None,
    password_file: Path | None,
    tls_root_ca: Path | None,
) -> Any:
    """The bus of a tractor's process: as before without --user; with --user and
    --password-file, the fleet's (its own router connecting up to the office, or
    a client of the appliance's router on a unix socket)."""
    from logger.fleet.config import Credentials, TlsFiles, tractor_bus
    from logger.runtime.bus import BusConfig

    if user is None and password_file is None:
        if tls_root_ca is not None:
            raise typer.BadParameter("--tls-root-ca goes with --user and --password-file")
        return BusConfig(tuple(listen or ()), tuple(connect or ()))
    if user is None or password_file is None:
        raise typer.BadParameter("--user and --password-file go together")
    if not connect:
        raise typer.BadParameter("--user needs --connect (the office's router, or the appliance's bus)")
    tls = TlsFiles(root_ca=tls_root_ca) if tls_root_ca is not None else None
    return tractor_bus(tractor, connect, Credentials.from_file(user, password_file), listen or (), tls)


def start_fleet_agent(session: Any, tractor: str, rs: Any, user: str | None, sync_every: float) -> Any:
    """With --user: the fleet agent beside the recording session (announcements,
    liveliness, status, the sync timer); None without."""
    if user is None:
        return None
    from logger.fleet.agent import FleetAgent

    return FleetAgent(
        session,
        tractor,
        rs.options.out_dir,
        rs.options.db,
        sink=rs.sink,
        session_id=rs.recorder.metadata["session_id"],
        sync_every_s=sync_every if sync_every > 0 else None,
    )


def stop_fleet_agent(agent: Any, console: Any) -> None:
    """Stop the agent and sync once more what the session finished (its last file)."""
    if agent is None:
        return
    agent.close()
    rep = agent.client.run()
    agent.client.close()
    state = "complete" if rep.complete else f"incomplete ({rep.errors[-1] if rep.errors else '?'})"
    console.print(
        f"sync to the office {state}: {rep.passes_sent} pass(es) sent, {rep.files_sent} file(s) sent "
        f"({rep.bytes_sent / 1e6:.1f} MB), {rep.files_live} held live, {rep.pending_files} file(s) waiting",
        highlight=False,
    )


StartUtcOption = Annotated[
    Optional[str],
    typer.Option(help="Simulated tractor: the UTC time its field work starts (ISO 8601; a second season: a later "
                      "one), default 2026-06-01T06:00Z."),
]  # fmt: skip
SoilChangeOption = Annotated[
    Optional[list[str]],
    typer.Option(help="Simulated tractor: the soil changed in a known place, EAST_M,NORTH_M,RADIUS_M,GAIN from the "
                      "field's origin (resistance x (1 + GAIN) in the disc); repeatable."),
]  # fmt: skip
