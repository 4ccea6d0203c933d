"""Verification: a recording's sensor messages fed straight into the
controller code (no bus, no wall clock, in the recorded order) with the
configuration the file carries, and the valve commands and derived state it
recomputes compared with those recorded. And what-if: the same sensor data
through the controller with other settings.

A split recording is one session in several files: its files are fed to one
controller in their order (``tlog.recording``'s session id and file index),
so its state (smoothing, faults, the wait for the linkage) carries from one
file into the next as it did live.

Tolerance: the recomputed outputs are encoded exactly as the live controller
encodes them (float32 fields), so a message whose bytes equal the recorded
ones agrees; any other is compared field by field with |recorded -
recomputed| <= 1e-6 + 1e-6 * |recorded| (NaN equals NaN), times and flags
exactly.
"""

from __future__ import annotations

import contextlib
import dataclasses
import functools
import gc
import json
import math
import os
from collections.abc import Iterator, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Union

import schemas
from processing.blocks import ChainBlock
from processing.config import Config, ConfigError, as_plain, config_from_plain
from processing.control import band_mm, band_target_mm
from processing.controller import ControllerCore, Outputs
from processing.errors import TlogError
from processing.isobus_inputs import GROUPS as ISOBUS_GROUPS
from processing.isobus_inputs import IsobusInputs, signals_of
from processing.rolling import feed_calibrated, with_radius_tracker
from schemas import pb
from schemas.codec import command_to_msg, decode_values, derived_to_msg, engine_signals
from storage.mcap_io import CONFIG_JSON_ATTACHMENT, META_RECORDING
from storage.mcap_scan import NotMcapError, ScanReport, scan, scan_raw

#: one file, or a session's files in their order
Paths = Union[str, "os.PathLike[str]", Sequence[Union[str, "os.PathLike[str]"]]]

ABS_TOL = 1e-6
REL_TOL = 1e-6
_SKIP = {"tractor", "seq", "input_t_ns"}


class VerifyError(TlogError, ValueError):
    """A file that cannot be verified (not a tlog recording, no configuration)."""


@dataclass(frozen=True)
class Divergence:
    t_ns: int
    channel: str
    field: str
    recorded: Any
    recomputed: Any

    def __str__(self) -> str:
        return (
            f"t={self.t_ns / 1e9:.3f} s {self.channel}.{self.field}: recorded {self.recorded!r}, "
            f"recomputed {self.recomputed!r}"
        )


@dataclass
class Run:
    """What the controller recomputed beside what was recorded (the recorded
    outputs as their bytes; decoded when asked for)."""

    recorded_command_data: list[bytes] = field(default_factory=list)
    recorded_derived_data: list[bytes] = field(default_factory=list)
    #: the recomputed outputs, encoded as the live controller encodes them (bytes: an hour's 540,000 of them
    #: held as messages made every garbage collection walk them, and verification slowed with the file's length)
    command_data: list[bytes] = field(default_factory=list)
    derived_data: list[bytes] = field(default_factory=list)
    sensor_messages: int = 0
    requests: int = 0
    #: J1939 EEC1 messages fed (the engine's power for PDE)
    engine_messages: int = 0
    rejected: int = 0
    span_ns: int = 0
    problem: str = ""
    files: int = 0

    @functools.cached_property
    def commands(self) -> list[pb.ValveCommand]:
        return [schemas.decode(pb.ValveCommand, d) for d in self.command_data]

    @functools.cached_property
    def derived(self) -> list[pb.DerivedState]:
        return [schemas.decode(pb.DerivedState, d) for d in self.derived_data]

    @functools.cached_property
    def recorded_commands(self) -> list[pb.ValveCommand]:
        return [schemas.decode(pb.ValveCommand, d) for d in self.recorded_command_data]

    @functools.cached_property
    def recorded_derived(self) -> list[pb.DerivedState]:
        return [schemas.decode(pb.DerivedState, d) for d in self.recorded_derived_data]


@dataclass
class VerifyReport:
    path: str
    run: Run
    compared: int
    diverging: int
    first: Divergence | None
    #: every file of the session, in the order fed
    paths: list[str] = field(default_factory=list)

    @property
    def ok(self) -> bool:
        return self.diverging == 0


def _as_list(paths: Paths) -> list[str]:
    if isinstance(paths, str | os.PathLike):
        return [os.fspath(paths)]
    return [os.fspath(p) for p in paths]


def file_session(path: str | os.PathLike[str]) -> tuple[str, int]:
    """(session id, file index) from a file's ``tlog.recording`` metadata
    (("", 0) without it); read from the start of the file only."""
    rep = ScanReport(os.fspath(path))
    try:
        for _ in scan_raw(path, rep, lambda c: False):
            break
    except NotMcapError as exc:
        raise VerifyError(str(exc)) from None
    for m in rep.metadata:
        if m.name == META_RECORDING:
            try:
                return m.metadata.get("session_id", ""), int(m.metadata.get("file_index", "0"))
            except ValueError:
                return m.metadata.get("session_id", ""), 0
    return "", 0


def recorded_version(path: str | os.PathLike[str]) -> str:
    """The tlog release that made the file (its ``tlog.recording`` metadata's ``tlog_version``; "" without)."""
    rep = ScanReport(os.fspath(path))
    try:
        for _ in scan_raw(path, rep, lambda c: False):
            break
    except NotMcapError:
        return ""
    return next((m.metadata.get("tlog_version", "") for m in rep.metadata if m.name == META_RECORDING), "")


def sessions(paths: Sequence[str | os.PathLike[str]]) -> list[list[str]]:
    """Files and folders (their ``*.mcap``) as sessions: each session's files
    in their order (file index, then name); sessions in the order first named."""
    files: list[str] = []
    for p in paths:
        if Path(p).is_dir():
            files += sorted(str(f) for f in Path(p).glob("*.mcap"))
        else:
            files.append(os.fspath(p))
    groups: dict[str, list[tuple[int, str]]] = {}
    for f in dict.fromkeys(files):
        sid, index = file_session(f)
        groups.setdefault(sid or f"file:{f}", []).append((index, f))
    return [[f for _i, f in sorted(g)] for g in groups.values()]


def recording_config(path: str | os.PathLike[str]) -> Config:
    """The configuration a tlog recording carries (``tlog-config.json``)."""
    rep = ScanReport(os.fspath(path))
    try:
        for _ in scan(path, rep):
            break
    except NotMcapError as exc:
        raise VerifyError(str(exc)) from None
    # attachments precede the chunks in tlog's files; a full scan finds them otherwise
    atts = {a.name: a for a in rep.attachments}
    if CONFIG_JSON_ATTACHMENT not in atts:
        for _ in scan(path, rep):
            pass
        atts = {a.name: a for a in rep.attachments}
    if CONFIG_JSON_ATTACHMENT not in atts:
        raise VerifyError(
            f"{path}: no {CONFIG_JSON_ATTACHMENT} attached: not a tlog recording, nothing to verify against"
        )
    try:
        plain = json.loads(atts[CONFIG_JSON_ATTACHMENT].data)
        ctl = plain.get("control") if isinstance(plain, dict) else None
        if isinstance(ctl, dict) and "law" not in ctl:
            ctl["law"] = "study"  # recorded before ``[control] law`` existed (issue 25): the study's law ran
        return config_from_plain(plain, source=f"{path}:{CONFIG_JSON_ATTACHMENT}")
    except (ValueError, ConfigError) as exc:
        raise VerifyError(f"{path}: the attached configuration does not load: {exc}") from None


#: chain blocks fed to the controller at a time (bounded memory over a long file)
FEED_BLOCKS = 2048

_CHAIN, _REQUEST, _VALVE, _DERIVED, _ENGINE, _ISOBUS = 1, 2, 3, 4, 5, 6


def feed(core: ControllerCore, blocks: list[ChainBlock]) -> list[Outputs]:
    """Feed chain blocks to the controller in order: what each produced
    (``ControllerCore.feed_many``: the same as one block at a time), the
    rolling radii calibrated on the headlands applied as live
    (:func:`processing.rolling.feed_calibrated`)."""
    return feed_calibrated(core, blocks)


def _kind(topic: str) -> tuple[int, str, str]:
    """(what a topic carries for verification, its chain, its tractor); kind 0: nothing."""
    parts = topic.split("/")
    if len(parts) < 4 or parts[0] != "tlog":
        return 0, "", ""
    rest = parts[2:]
    if len(rest) == 2 and rest[1] == "data" and rest[0] in schemas.CHAIN_TYPES:
        return _CHAIN, rest[0], parts[1]
    if rest == ["control", "request"]:
        return _REQUEST, "", parts[1]
    if rest == ["control", "valve"]:
        return _VALVE, "", parts[1]
    if rest == ["derived", "state"]:
        return _DERIVED, "", parts[1]
    if rest == ["can", "EEC1"]:  # the engine's own power for PDE, as the live controller takes it
        return _ENGINE, "", parts[1]
    if len(rest) == 2 and rest[0] == "can" and rest[1] in ISOBUS_GROUPS:  # the isobus profile's inputs
        return _ISOBUS, rest[1], parts[1]
    return 0, "", parts[1]


@contextlib.contextmanager
def _fewer_collections() -> Iterator[None]:
    """The cyclic garbage collector less often while a file is recomputed:
    the work makes and drops many small objects (blocks, channels) that hold
    no cycles, and a collection every 700 of them cost a sixth of the time."""
    old = gc.get_threshold()
    gc.set_threshold(max(old[0], 50_000), old[1], old[2])
    try:
        yield
    finally:
        gc.set_threshold(*old)


def recompute(paths: Paths, config: Config) -> Run:
    """Feed the recorded chains and control requests of one file, or of a
    session's files in order, into one fresh controller."""
    with _fewer_collections():
        return _recompute(paths, config)


def _recompute(paths: Paths, config: Config) -> Run:
    run = Run()
    state: dict[str, Any] = {"core": None, "tractor": "", "first": None, "last": None}
    pending: list[ChainBlock] = []

    def flush() -> None:
        core = state["core"]
        if core is None or not pending:
            pending.clear()
            return
        tractor = state["tractor"]
        for out in feed(core, pending):
            for c in out.commands:
                run.command_data.append(command_to_msg(c, tractor, len(run.command_data)).SerializeToString())
            for d in out.derived:
                run.derived_data.append(derived_to_msg(d, tractor, len(run.derived_data)).SerializeToString())
        pending.clear()

    problems = []
    for path in _as_list(paths):
        rep = ScanReport(os.fspath(path))
        kinds: dict[int, tuple[int, str, str]] = {}

        def keep(c: Any, kinds: dict[int, tuple[int, str, str]] = kinds) -> bool:
            k = kinds[c.id] = _kind(c.topic)
            return k[0] != 0

        for cid, _seq, _log, _pub, data in scan_raw(path, rep, keep):
            kind, chain, tractor = kinds[cid]
            if state["core"] is None:
                state["tractor"] = tractor
                new = ControllerCore(config, tractor)
                state["core"] = with_radius_tracker(new)
                state["isobus"] = IsobusInputs(config, tractor) if new.isobus else None
            core = state["core"]
            try:
                if kind == _CHAIN:
                    block = decode_values(chain, data)
                    pending.append(block)
                    if len(pending) >= FEED_BLOCKS:
                        flush()
                    run.sensor_messages += 1
                    if state["first"] is None:
                        state["first"] = block.t0_ns
                    state["last"] = block.t0_ns
                elif kind == _REQUEST:
                    r = schemas.decode(pb.ControlRequest, data)
                    flush()
                    t = core.last_command.t_ns if core.last_command else 0
                    core.request(
                        t,
                        r.work_mode if r.HasField("work_mode") else None,
                        r.set_depth_mm if r.HasField("set_depth_mm") else None,
                        r.enabled if r.HasField("enabled") else None,
                        r.origin,
                    )
                    run.requests += 1
                elif kind == _ENGINE:
                    m = schemas.decode(pb.J1939Message, data)
                    flush()  # a message that is not a block ends the run, as in the node
                    core.engine(*engine_signals(m))
                    run.engine_messages += 1
                elif kind == _ISOBUS:
                    if state["isobus"] is not None:
                        m = schemas.decode(pb.J1939Message, data)
                        ib = state["isobus"].take(chain, m.t_ns, signals_of(m))
                        if ib is not None:
                            pending.append(ib)
                            if len(pending) >= FEED_BLOCKS:
                                flush()
                            run.sensor_messages += 1
                elif kind == _VALVE:
                    run.recorded_command_data.append(data)
                elif kind == _DERIVED:
                    run.recorded_derived_data.append(data)
            except schemas.DecodeError:
                run.rejected += 1  # the live controller rejected it too
        run.files += 1
        if rep.stopped or rep.damaged_chunks:
            problems.append(f"{path}: " + (rep.stopped or "; ".join(rep.damaged_chunks)))
    flush()
    run.problem = "; ".join(problems)
    if state["first"] is not None and state["last"] is not None:
        run.span_ns = state["last"] - state["first"]
    return run


def _close(a: float, b: float) -> bool:
    if math.isnan(a) or math.isnan(b):
        return math.isnan(a) and math.isnan(b)
    return abs(a - b) <= ABS_TOL + REL_TOL * abs(a)


def _diff(rec: Any, new: Any, channel: str) -> Divergence | None:
    for f in rec.DESCRIPTOR.fields:
        if f.name in _SKIP:
            continue
        a, b = getattr(rec, f.name), getattr(new, f.name)
        if not isinstance(a, int | float | str | bytes):  # a repeated field
            a, b = list(a), list(b)
        if isinstance(a, float) and isinstance(b, float):
            if not _close(a, b):
                return Divergence(rec.t_ns, channel, f.name, a, b)
        elif a != b:
            return Divergence(rec.t_ns, channel, f.name, a, b)
    return None


def compare(run: Run) -> tuple[int, int, Divergence | None]:
    """(messages compared, diverging, the first divergence in time)."""
    compared = diverging = 0
    firsts: list[Divergence] = []
    for name, rec_data, cls, new_data in (
        ("control/valve", run.recorded_command_data, pb.ValveCommand, run.command_data),
        ("derived/state", run.recorded_derived_data, pb.DerivedState, run.derived_data),
    ):
        first = None
        for data, new in zip(rec_data, new_data, strict=False):
            compared += 1
            if new == data:
                continue  # encoded alike: every field agrees
            d = _diff(schemas.decode(cls, data), schemas.decode(cls, new), name)
            if d is not None:
                diverging += 1
                first = first or d
        if len(rec_data) != len(new_data):
            diverging += abs(len(rec_data) - len(new_data))
            n = min(len(rec_data), len(new_data))
            extra = rec_data[n] if len(rec_data) > n else new_data[n]
            t = int(getattr(schemas.decode(cls, extra), "t_ns"))  # noqa: B009
            first = first or Divergence(t, name, "count", len(rec_data), len(new_data))
        if first is not None:
            firsts.append(first)
    return compared, diverging, min(firsts, key=lambda d: d.t_ns) if firsts else None


def verify(paths: Paths, config: Config | None = None) -> VerifyReport:
    """Recompute one file, or one session's files in order, with the first
    file's own configuration (or ``config``) and compare."""
    files = _as_list(paths)
    if not files:
        raise VerifyError("no file to verify")
    cfg = config or recording_config(files[0])
    run = recompute(files, cfg)
    if not run.sensor_messages:
        raise VerifyError(f"{files[0]}: no sensor messages to feed the controller")
    compared, diverging, first = compare(run)
    return VerifyReport(files[0], run, compared, diverging, first, files)


def with_settings(config: Config, settings: dict[str, str]) -> Config:
    """``work_mode=fuel``, ``set_depth_mm=350``, ``control.correction_fraction=0.5`` ..."""
    ctl = config.control
    names = {f.name: f for f in dataclasses.fields(ctl)}
    changes: dict[str, Any] = {}
    for k, v in settings.items():
        key = k.removeprefix("control.")
        if key not in names:
            raise VerifyError(f"--set {k}: no such control setting (settings: {', '.join(sorted(names))})")
        cur = getattr(ctl, key)
        try:
            if isinstance(cur, bool):
                if v.lower() not in ("true", "false", "1", "0", "on", "off"):
                    raise ValueError(v)
                changes[key] = v.lower() in ("true", "1", "on")
            elif isinstance(cur, float | int) and not isinstance(cur, bool):
                changes[key] = type(cur)(float(v))
            else:
                changes[key] = v
        except ValueError:
            raise VerifyError(f"--set {k}={v}: expected a {type(cur).__name__}") from None
    data = as_plain(config)
    data["control"] = as_plain(dataclasses.replace(ctl, **changes))
    try:
        return config_from_plain(data, source="what-if")  # validated like a file: ranges, modes
    except ConfigError as exc:
        raise VerifyError(str(exc)) from None


@dataclass
class Figures:
    commands: int
    band_share: float
    draught_mean_kn: float
    drawbar_energy_kwh: float
    corrections: int = 0


def pass_figures(
    derived: list[pb.DerivedState], shift: list[float] | None = None, modes: list[tuple[str, float]] | None = None
) -> Figures:
    """Band share (by distance), mean draught and drawbar energy in work, from
    derived states; with ``shift`` (mm per state) the depths are moved and the
    draught scaled by the square law: a prediction."""
    dist = in_band = 0.0
    draught_x_dist = energy_kj = 0.0
    prev_t = None
    for i, d in enumerate(derived):
        dt = (d.t_ns - prev_t) / 1e9 if prev_t is not None else 0.0
        prev_t = d.t_ns
        if not d.lowered or not math.isfinite(d.depth_mm) or not math.isfinite(d.speed_m_s) or d.depth_mm <= 50:
            continue
        depth = d.depth_mm + (shift[i] if shift else 0.0)
        mode, sd = modes[i] if modes else (d.work_mode, d.set_depth_mm)
        lo, hi = band_mm(mode, sd)
        fx = d.fx_kn * (depth / d.depth_mm) ** 2 if shift else d.fx_kn
        ds = d.speed_m_s * dt
        dist += ds
        in_band += ds if lo <= depth <= hi else 0.0
        if math.isfinite(fx):
            draught_x_dist += fx * ds
            energy_kj += fx * ds
    return Figures(
        0, in_band / dist if dist else math.nan, draught_x_dist / dist if dist else math.nan, energy_kj / 3600.0
    )


def middle(mode: str, set_depth_mm: float) -> float:
    """Where the law aims the depth: the set depth (it corrects toward it from outside the band)."""
    return band_target_mm(mode, set_depth_mm)


def what_if(paths: Paths, settings: dict[str, str]) -> tuple[Run, Run, Figures, Figures]:
    """(recorded run, what-if run, recorded figures, predicted figures) of a file or a session's files."""
    files = _as_list(paths)
    base_cfg = recording_config(files[0])
    base = recompute(files, base_cfg)
    new = recompute(files, with_settings(base_cfg, settings))
    rec = pass_figures(base.recorded_derived)
    rec.commands = len(base.recorded_commands)
    rec.corrections = sum(1 for c in base.recorded_commands if c.correcting)
    n = min(len(base.recorded_derived), len(new.derived))
    shift = [
        middle(new.derived[i].work_mode, new.derived[i].set_depth_mm)
        - middle(base.recorded_derived[i].work_mode, base.recorded_derived[i].set_depth_mm)
        for i in range(n)
    ]
    modes = [(new.derived[i].work_mode, new.derived[i].set_depth_mm) for i in range(n)]
    pred = pass_figures(base.recorded_derived[:n], shift, modes)
    pred.commands = len(new.commands)
    pred.corrections = sum(1 for c in new.commands if c.correcting)
    return base, new, rec, pred
