"""``tlog record --processes``: the live loop's nodes as processes of their
own under the supervisor (:mod:`logger.runtime.supervisor`): the recorder,
the controller, the valve side (the simulated tractor's) and a sensor node
per source (and on a stock tractor whose configuration says [isobus]
hitch_command, ``tlog node hitch``), each started again when it dies while the others go on. This
process listens on the bus, shows the display or the log lines from it,
publishes each death and restart on ``tlog/<t>/event/supervisor`` (so the
recording shows the gap) and stops the nodes in order at the end: valve,
sensors, controller, recorder last. Each node's output goes to
``OUT/nodes/<name>.log``; ``OUT/nodes/status.json`` says who runs with which
pid and how often each was restarted."""

from __future__ import annotations

import contextlib
import json
import sys
import threading
import time
import uuid
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from types import SimpleNamespace
from typing import Any

from logger.cli.common import EXIT_FAILED, stop_on_signals

#: the recording options `tlog node recorder` takes as they are
RECORDER_FLAGS = ("split_size", "split_duration", "min_free", "flush_interval", "field", "operator", "db", "cell_m",
                  "pass_break")  # fmt: skip


@dataclass
class SupervisedRun:
    """What ``tlog record --processes`` was asked (the command line's options)."""

    config: Path | None
    mode: str | None
    set_depth: float | None
    out: Path
    recorder: dict[str, Any]
    fsync: bool
    summary: bool
    listen: list[str]
    connect: list[str]
    sources: list[str]
    source_options: list[str]
    sim: dict[str, Any]
    speed: float
    duration: float | None
    tractor: str | None = None
    #: [isobus] hitch_command on hardware: `tlog node hitch` as the valve side
    hitch: bool = False


def _flag(name: str) -> str:
    return "--" + name.replace("_", "-")


def _opt(args: list[str], name: str, value: Any) -> None:
    if value is None:
        return
    if isinstance(value, (list, tuple)):
        for v in value:
            args += [_flag(name), str(v)]
    else:
        args += [_flag(name), str(value)]


def summary_db_of(run: SupervisedRun) -> str | None:
    """The recorder's summary database (``tlog record``'s rule: --db, else OUT/tlog.sqlite; none with --no-summary)."""
    from storage.summary_db import DEFAULT_DB_NAME

    if not run.summary:
        return None
    return str(run.recorder.get("db") or run.out / DEFAULT_DB_NAME)


def hitch_spec(config: Path | None, endpoint: str, tractor: str, rundir: Path) -> Any:
    """``tlog node hitch`` as a supervised node ([isobus] hitch_command): its
    bus, map and NAME from the configuration's [isobus]; restarted handed back
    (the operator re-enables). No ready file: where the tractor does not offer
    the command it exits, saying why in its log, and is tried again (the
    supervisor's back-off, up to 10 s): the recording goes on meanwhile."""
    from logger.runtime.supervisor import NodeSpec

    argv = [sys.executable, "-P", "-m", "logger.cli", "node", "hitch", "--connect", endpoint,
            "--listen", "tcp/127.0.0.1:0", "--tractor", tractor]  # fmt: skip
    if config is not None:
        argv += ["--config", str(config)]
    return NodeSpec("hitch", argv, log_file=rundir / "hitch.log", restart_args=("--handed-back",))


def node_specs(run: SupervisedRun, endpoint: str, tractor: str, mono0: int, session_id: str, rundir: Path) -> list[Any]:
    """The nodes of a supervised recording, in the order they start."""
    from logger.runtime.supervisor import NodeSpec

    base = [sys.executable, "-P", "-m", "logger.cli", "node"]
    # each node connects to this process and listens on a port of its own: peers learn of each other (gossip)
    # and link directly, so that no node's data goes through another (a peer does not route for others)
    common = ["--connect", endpoint, "--listen", "tcp/127.0.0.1:0", "--tractor", tractor]
    if run.config is not None:
        common += ["--config", str(run.config)]
    _opt(common, "mode", run.mode)
    _opt(common, "set_depth", run.set_depth)
    sim = run.sources == ["sim"]

    def spec(name: str, cmd: str, extra: list[str], **kw: Any) -> Any:
        ready = rundir / f"{name}.ready"
        argv = [*base, cmd, *common, *extra, "--ready-file", str(ready)]
        return NodeSpec(name, argv, ready_file=ready, log_file=rundir / f"{name}.log", **kw)

    rec = ["--out", str(run.out), "--session-id", session_id, "--summary-file", str(rundir / "summary.jsonl"),
           "--source-name", "+".join(run.sources)]  # fmt: skip
    for k in RECORDER_FLAGS:
        _opt(rec, k, run.recorder.get(k))
    rec.append("--fsync" if run.fsync else "--no-fsync")
    rec.append("--summary" if run.summary else "--no-summary")
    if sim:
        rec += ["--sim-speed", str(run.speed), "--session-mono0", str(mono0)]
        for k in ("seed", "passes", "length", "hitch"):
            rec += ["--meta", f"sim_{k}={run.sim[k]}"]
        rec += ["--meta", f"sim_speed={run.speed:g}", "--meta", "nodes=processes"]
    # the controller starts from the tractor's latest rolling-radius calibration in the recorder's database
    db = summary_db_of(run)
    specs = [spec("recorder", "recorder", rec), spec("controller", "controller", ["--db", db] if db else [])]
    if sim:
        specs.append(spec("valve", "valve", [], restart_args=("--handed-back",)))
        sens = ["--source", "sim", "--speed", str(run.speed), "--session-mono0", str(mono0)]
        for k in ("seed", "passes", "length", "hitch"):
            _opt(sens, k, run.sim[k])
        _opt(sens, "fault", run.sim.get("fault"))
        _opt(sens, "stop", run.sim.get("stop"))
        _opt(sens, "lift", run.sim.get("lift"))
        _opt(sens, "field_variation", run.sim.get("field_variation"))
        _opt(sens, "duration", run.duration)
        specs.append(spec("sensors", "sources", sens, may_finish=True, after_ready=True))
    else:
        for name in run.sources:
            mine = [o for o in run.source_options if o.startswith(name + ".")]
            extra = ["--source", name, *[x for o in mine for x in ("--source-option", o)]]
            first = not specs[-1].name.startswith("sensors")
            specs.append(spec(f"sensors-{name}", "sources", extra, may_finish=True, after_ready=first))
    if run.hitch:
        specs.append(hitch_spec(run.config, endpoint, tractor, rundir))
    return specs


class _File:
    """The newest recording file in a folder, as the health line shows it."""

    def __init__(self, out: Path, started: float) -> None:
        self.out, self.started = out, started

    def _newest(self) -> Path | None:
        files = [p for p in self.out.glob("*.mcap") if p.stat().st_mtime >= self.started - 1]
        return max(files, key=lambda p: p.stat().st_mtime) if files else None

    @property
    def path(self) -> str:
        p = self._newest()
        return str(p) if p else ""

    @property
    def bytes_written(self) -> int:
        p = self._newest()
        return p.stat().st_size if p else 0


def supervisor_events(
    session: Any, tractor: str, clock: Any, console: Any, said: str = ""
) -> tuple[Callable[[Any], None], Any]:
    """The supervisor's ``on_event``, and its publisher (undeclared by the caller at the end): each
    node's death or restart as an Event on ``tlog/<t>/event/supervisor`` (so the recording shows it;
    never raising) and as a log line (``said`` after its text)."""
    import schemas
    from logger.runtime import bus
    from schemas import pb

    events = bus.data_publisher(session, bus.event_key(tractor, "supervisor"))
    seq = [0]
    lock = threading.Lock()

    def on_event(ev: Any) -> None:
        kind = pb.NODE_EXITED if ev.kind == "exited" else pb.NODE_RESTARTED
        with lock:
            e = pb.Event(tractor=tractor, seq=seq[0], t_ns=clock.now_ns(), kind=kind, channel=ev.node, text=ev.text())
            seq[0] += 1
        with contextlib.suppress(Exception):
            events.put(schemas.encode(e))
        console.print(f"supervisor: {ev.text()}{said}", highlight=False)

    return on_event, events


def _merge_summaries(path: Path) -> SimpleNamespace:
    """The recorder runs' summaries (one line each; more than one after a restart) as one."""
    from logger.runtime.recorder import KeyCount

    files: list[Path] = []
    counts: dict[str, KeyCount] = {}
    totals = KeyCount()
    s = SimpleNamespace(files=files, counts=counts, totals=totals, stop_reason="", error="", bytes_on_disk=0,
                        db="", passes=0, cells=0, db_error="")  # fmt: skip
    with contextlib.suppress(OSError):
        for line in path.read_text().splitlines():
            d = json.loads(line)
            files += [Path(f) for f in d["files"]]
            for k, c in d["counts"].items():
                counts.setdefault(k, KeyCount()).add(KeyCount(**c))
            totals.add(KeyCount(**d["totals"]))
            s.stop_reason = s.stop_reason or d["stop_reason"]
            s.error = s.error or d["error"]
            s.bytes_on_disk += d["bytes_on_disk"]
            s.db, s.passes, s.cells = d["db"] or s.db, s.passes + d["passes"], s.cells + d["cells"]
            s.db_error = s.db_error or d["db_error"]
    s.counts = dict(sorted(counts.items()))
    return s


def record_processes(
    run: SupervisedRun,
    cfg: Any,
    no_display: bool,
    log_every: float,
    info: bool,
    watch: Callable[..., None],
    print_summary: Callable[[Any, Any], None],
) -> None:
    """`tlog record --processes`: see the module docstring (``watch`` and
    ``print_summary`` are `tlog record`'s display loop and summary table)."""
    import typer

    from fieldsim.rig import UTC_EPOCH_NS
    from logger.cli.common import log_console
    from logger.cli.info import print_info
    from logger.runtime import bus
    from logger.runtime.clock import ScaledClock, UtcClock
    from logger.runtime.display import bus_view
    from logger.runtime.session import tractor_id
    from logger.runtime.supervisor import Supervisor

    console = log_console()
    err = log_console(stderr=True)
    tractor = run.tractor or tractor_id(cfg)
    endpoint = run.listen[0] if run.listen else _free_endpoint()
    session = bus.open_session(bus.BusConfig(listen=(endpoint, *run.listen[1:]), connect=tuple(run.connect)))
    mono0 = time.monotonic_ns()
    sim = run.sources == ["sim"]
    clock: Any = ScaledClock(UTC_EPOCH_NS, run.speed, mono0) if sim else UtcClock()
    rundir = run.out / "nodes"
    rundir.mkdir(parents=True, exist_ok=True)
    with contextlib.suppress(FileNotFoundError):
        (rundir / "summary.jsonl").unlink()
    specs = node_specs(run, endpoint, tractor, mono0, uuid.uuid4().hex, rundir)
    db = summary_db_of(run)
    if db:
        from logger.agronomy.feed import start_radius

        # made and upgraded here once, before the recorder and the controller read it side by side
        start_radius(cfg, db, tractor)
    on_event, events = supervisor_events(session, tractor, clock, console)

    view = bus_view(session, tractor, clock)
    stop = threading.Event()
    restore = stop_on_signals(stop)
    sup = Supervisor(specs, on_event=on_event, status_file=rundir / "status.json")
    # the sensors end a simulated session (its --duration, the field's end); this is a safety net for a slow one
    t_end = time.monotonic() + 1.5 * run.duration / run.speed + 30 if sim and run.duration is not None else None
    try:
        try:
            sup.start()
        except RuntimeError as exc:
            err.print(f"tlog record: {exc}")
            raise typer.Exit(EXIT_FAILED) from None
        if not sim and run.duration is not None:  # hardware: --duration on the wall clock, from the nodes' start
            t_end = time.monotonic() + run.duration
        live = SimpleNamespace(sessions=[session], tractor=tractor, config=cfg)
        started = time.time()
        rs = SimpleNamespace(
            recorder=view.recorder,
            stopped=False,
            sink=SimpleNamespace(writer=_File(run.out, started)),
            free_bytes=lambda: __import__("shutil").disk_usage(run.out).free,
        )

        def finished() -> bool:
            return sup.finished() or (t_end is not None and time.monotonic() >= t_end)

        watch(live, rs, stop, console, not no_display and console.is_terminal, log_every, finished)
        status = {s.name: s for s in sup.status()}
        # the valve first (its watchdog would take the sensors' end for a dead controller), the recorder last
        order: list[str] = [n for n in ("valve", "hitch") if n in status]
        order += [s.name for s in specs if s.name.startswith("sensors")]
        order += [n for n in ("controller", "recorder") if n in status]
        sup.stop(order)
    finally:
        restore()
        if not sup.stopped:
            sup.stop()
        view.stop(0.05)
        with contextlib.suppress(Exception):
            events.undeclare()
        session.close()
    summary = _merge_summaries(rundir / "summary.jsonl")
    print_summary(console, summary)
    restarts = {s.name: s.restarts for s in status.values() if s.restarts}
    console.print(
        "nodes: " + ", ".join(f"{n} restarted {k} time(s)" for n, k in restarts.items()) if restarts
        else "nodes: none restarted",
        highlight=False,
    )  # fmt: skip
    if info:
        for f in summary.files:
            if f.exists():
                print_info(console, f)
    if summary.error or summary.stop_reason or not summary.files:
        err.print(f"tlog record: {summary.error or summary.stop_reason or 'the recorder wrote no summary'}")
        raise typer.Exit(EXIT_FAILED)


def _free_endpoint() -> str:
    import socket

    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        return f"tcp/127.0.0.1:{s.getsockname()[1]}"
