"""The supervisor: a live loop's nodes as child processes, each restarted
when it dies, the others untouched.

A :class:`NodeSpec` is a node's command line (``tlog node ...``), how it
says it is ready (a file it writes once subscribed, ``--ready-file``) and
the extra arguments it gets when it is started again (``restart_args``: a
valve node restarted mid-session starts handed back, say).
:class:`Supervisor` starts the nodes together, one marked ``after_ready``
(the sensors) once every node before it is ready, watches them in a thread of its own and, like systemd's
``Restart=on-failure``, starts again one that exits with a failure or a
signal (a clean exit 0 is a node that finished: the simulated field ended),
after a back-off that doubles from ``backoff_s`` up to ``max_backoff_s``
and resets once the node has run ``reset_after_s``. Each death and restart
is handed to ``on_event`` (the owner publishes them on
``tlog/<t>/event/supervisor``, so the recording shows the gap).
:meth:`Supervisor.stop` stops the nodes in the reverse order (SIGTERM, then
SIGKILL after ``stop_timeout_s``). A child started with
``TLOG_SUPERVISOR_PID`` in its environment stops by itself when that process
is gone (:func:`watch_parent`, which the ``tlog node`` commands call): none
is left behind.

The API, for a program that runs its nodes as processes::

    specs = [NodeSpec("recorder", [...], ready_file=...), NodeSpec("controller", [...]), ...]
    with Supervisor(specs, on_event=publish) as sup:   # started, each ready in turn
        sup.status()                                    # [NodeStatus(name, pid, alive, restarts, ...)]
        sup.pid("controller")
        sup.finished()                                  # every node that may finish has finished
    # stopped, in the reverse order
"""

from __future__ import annotations

import contextlib
import json
import logging
import os
import signal
import subprocess
import threading
import time
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path
from types import TracebackType
from typing import IO, Any

log = logging.getLogger("tlog.supervisor")

ENV_PARENT = "TLOG_SUPERVISOR_PID"


def watch_parent(on_gone: Callable[[], None], every_s: float = 0.5) -> threading.Thread | None:
    """In a supervised node: call ``on_gone`` once the supervisor's process
    (``TLOG_SUPERVISOR_PID``) is no longer this process's parent. None when not supervised."""
    want = os.environ.get(ENV_PARENT)
    if not want:
        return None

    def run() -> None:
        while os.getppid() == int(want):
            time.sleep(every_s)
        log.warning("the supervisor (pid %s) is gone: stopping", want)
        on_gone()

    t = threading.Thread(target=run, name="tlog-parent-watch", daemon=True)
    t.start()
    return t


@dataclass(frozen=True)
class NodeSpec:
    """One node: its command, readiness, restart arguments and output."""

    name: str
    argv: Sequence[str]
    #: the node writes this file once it is subscribed and publishing (None: ready when started)
    ready_file: Path | None = None
    #: appended to ``argv`` when the node is started again after a death
    restart_args: Sequence[str] = ()
    #: where its stdout and stderr go (appended; None: inherited)
    log_file: Path | None = None
    #: whether its clean exit ends the session (the sensor node at the end of the simulated field)
    may_finish: bool = False
    #: started only once every node before it is ready (the sensors, after the recorder and controller listen)
    after_ready: bool = False
    env: dict[str, str] | None = None


@dataclass(frozen=True)
class RestartPolicy:
    backoff_s: float = 0.2
    max_backoff_s: float = 10.0
    reset_after_s: float = 30.0
    ready_timeout_s: float = 60.0
    #: a recorder finishing its file and its pass log on a busy machine takes seconds
    stop_timeout_s: float = 30.0


@dataclass
class NodeStatus:
    """A node as the supervisor sees it now."""

    name: str
    pid: int | None
    alive: bool
    restarts: int
    #: the last death: exit code (negative: the signal's number), and its time (monotonic s)
    last_exit: int | None = None
    last_exit_at: float | None = None
    #: time down in all, s
    down_s: float = 0.0
    finished: bool = False


@dataclass(frozen=True)
class SupervisorEvent:
    """``exited`` (a node died: ``code``, negative for a signal) or
    ``restarted`` (started again, ready: ``down_s`` it was away)."""

    kind: str
    node: str
    pid: int | None
    code: int | None = None
    down_s: float = 0.0
    restarts: int = 0
    old_pid: int | None = None

    def text(self) -> str:
        if self.kind == "exited":
            c = self.code if self.code is not None else 0
            how = f"killed by {signal.Signals(-c).name}" if c < 0 else f"exit code {c}"
            return f"node {self.node} (pid {self.pid}) died: {how}"
        return (
            f"node {self.node} restarted (pid {self.old_pid} -> {self.pid}, restart {self.restarts}): "
            f"down {self.down_s:.2f} s"
        )


@dataclass
class _Node:
    spec: NodeSpec
    proc: subprocess.Popen[bytes] | None = None
    restarts: int = 0
    started_at: float = 0.0
    died_at: float | None = None
    down_s: float = 0.0
    last_exit: int | None = None
    last_exit_at: float | None = None
    backoff_s: float = 0.0
    next_start: float | None = None
    finished: bool = False
    old_pid: int | None = None
    out: IO[bytes] | None = field(default=None, repr=False)


class Supervisor:
    """Runs ``specs`` as child processes (see the module docstring)."""

    def __init__(
        self,
        specs: Sequence[NodeSpec],
        policy: RestartPolicy | None = None,
        on_event: Callable[[SupervisorEvent], None] | None = None,
        status_file: Path | None = None,
    ) -> None:
        names = [s.name for s in specs]
        if len(set(names)) != len(names):
            raise ValueError(f"node names must differ: {names}")
        self.policy = policy or RestartPolicy()
        self.on_event = on_event
        self.status_file = status_file
        self._nodes = {s.name: _Node(s, backoff_s=self.policy.backoff_s) for s in specs}
        self._lock = threading.RLock()
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._watch, name="tlog-supervisor", daemon=True)
        self.stopped = False

    # --- starting ---------------------------------------------------------------------------

    def _spawn(self, n: _Node, again: bool) -> None:
        s = n.spec
        if s.ready_file is not None:
            with contextlib.suppress(FileNotFoundError):
                s.ready_file.unlink()
        argv = [*s.argv, *(s.restart_args if again else ())]
        if s.log_file is not None and n.out is None:
            s.log_file.parent.mkdir(parents=True, exist_ok=True)
            n.out = open(s.log_file, "ab")  # noqa: SIM115 - closed in stop()
        env = {**os.environ, **(s.env or {}), ENV_PARENT: str(os.getpid())}
        n.proc = subprocess.Popen(
            argv,
            stdin=subprocess.DEVNULL,
            stdout=n.out,
            stderr=subprocess.STDOUT if n.out is not None else None,
            env=env,
        )
        n.started_at = time.monotonic()
        log.info("started %s (pid %s)", s.name, n.proc.pid)

    def _wait_ready(self, n: _Node) -> bool:
        """Until the node's ready file exists (or it died, or the time-out)."""
        f = n.spec.ready_file
        if f is None:
            return True
        deadline = time.monotonic() + self.policy.ready_timeout_s
        while time.monotonic() < deadline and not self._stop.is_set():
            if f.exists():
                return True
            if n.proc is not None and n.proc.poll() is not None:
                return False
            time.sleep(0.02)
        return False

    def start(self) -> Supervisor:
        """Start the nodes in order, together (they start in parallel) except
        that a node marked ``after_ready`` waits for every one before it to be
        ready; then watch them."""
        pending: list[_Node] = []
        for n in self._nodes.values():
            if n.spec.after_ready:
                self._ready_or_raise(pending)
                pending = []
            with self._lock:
                self._spawn(n, again=False)
            pending.append(n)
        self._ready_or_raise(pending)
        self._write_status()
        self._thread.start()
        return self

    def _ready_or_raise(self, nodes: list[_Node]) -> None:
        for n in nodes:
            if not self._wait_ready(n):
                code = n.proc.poll() if n.proc is not None else None
                self.stop()
                why = "did not get ready" if code is None else f"exited with {code} before it was ready"
                where = f" (its output: {n.spec.log_file})" if n.spec.log_file is not None else ""
                raise RuntimeError(f"node {n.spec.name} {why}{where}")

    # --- watching ---------------------------------------------------------------------------

    def _watch(self) -> None:
        while not self._stop.wait(0.05):
            for n in list(self._nodes.values()):
                try:
                    self._check(n)
                except Exception:  # the watch goes on for the other nodes
                    log.exception("supervisor: node %s", n.spec.name)

    def _check(self, n: _Node) -> None:
        now = time.monotonic()
        with self._lock:
            if self._stop.is_set() or n.finished:
                return
            p = n.proc
            if p is not None and n.next_start is None:
                code = p.poll()
                if code is None:
                    if now - n.started_at >= self.policy.reset_after_s:
                        n.backoff_s = self.policy.backoff_s
                    return
                n.last_exit, n.last_exit_at, n.died_at, n.old_pid = code, now, now, p.pid
                if code == 0 and n.spec.may_finish:
                    n.finished = True
                    log.info("%s finished", n.spec.name)
                    self._write_status()
                    return
                ev = SupervisorEvent("exited", n.spec.name, p.pid, code)
                n.next_start = now + n.backoff_s
                n.backoff_s = min(2 * n.backoff_s, self.policy.max_backoff_s)
            elif n.next_start is not None and now >= n.next_start:
                n.next_start = None
                n.restarts += 1
                self._spawn(n, again=True)
                ev = None
            else:
                return
        if ev is not None:
            log.warning("%s", ev.text())
            self._write_status()  # before the event: whoever hears of it finds the status file already saying so
            self._emit(ev)
            return
        ready = self._wait_ready(n)  # outside the lock: status() stays answerable meanwhile
        with self._lock:
            if n.died_at is not None:
                n.down_s += time.monotonic() - n.died_at
            down = time.monotonic() - n.died_at if n.died_at is not None else 0.0
            n.died_at = None
            assert n.proc is not None
            ev = SupervisorEvent("restarted", n.spec.name, n.proc.pid, down_s=down, restarts=n.restarts,
                                 old_pid=n.old_pid)  # fmt: skip
        if not ready:
            log.error("node %s restarted but not ready", n.spec.name)
        log.warning("%s", ev.text())
        self._write_status()
        self._emit(ev)

    def _emit(self, ev: SupervisorEvent) -> None:
        if self.on_event is not None:
            try:
                self.on_event(ev)
            except Exception:
                log.exception("supervisor: event handler")

    # --- looking ----------------------------------------------------------------------------

    def status(self) -> list[NodeStatus]:
        with self._lock:
            out = []
            for n in self._nodes.values():
                p = n.proc
                alive = p is not None and p.poll() is None
                down = n.down_s + (time.monotonic() - n.died_at if n.died_at is not None else 0.0)
                out.append(
                    NodeStatus(n.spec.name, p.pid if p else None, alive, n.restarts, n.last_exit, n.last_exit_at,
                               down, n.finished)
                )
            return out

    def pid(self, name: str) -> int | None:
        p = self._nodes[name].proc
        return p.pid if p is not None else None

    def finished(self) -> bool:
        """Every node that may finish (``may_finish``) has finished cleanly."""
        ends = [n for n in self._nodes.values() if n.spec.may_finish]
        return bool(ends) and all(n.finished for n in ends)

    def _write_status(self) -> None:
        if self.status_file is None:
            return
        data = [asdict(s) for s in self.status()]
        tmp = self.status_file.with_suffix(".tmp")
        with contextlib.suppress(OSError):
            tmp.write_text(json.dumps(data, indent=1))
            os.replace(tmp, self.status_file)

    # --- stopping ---------------------------------------------------------------------------

    def stop(self, order: Sequence[str] | None = None) -> dict[str, int | None]:
        """Stop the nodes (``order``, default the reverse of the start), each
        with SIGTERM and up to ``stop_timeout_s`` before SIGKILL; their exit codes."""
        self._stop.set()
        if self._thread.is_alive() and self._thread is not threading.current_thread():
            self._thread.join(5)
        names = list(order) if order is not None else list(reversed(self._nodes))
        codes: dict[str, int | None] = {}
        for name in names:
            n = self._nodes[name]
            p = n.proc
            if p is None:
                continue
            if p.poll() is None:
                with contextlib.suppress(ProcessLookupError):
                    p.send_signal(signal.SIGTERM)
                try:
                    p.wait(self.policy.stop_timeout_s)
                except subprocess.TimeoutExpired:
                    log.error("node %s did not stop on SIGTERM: killed", name)
                    p.kill()
                    p.wait(5)
            codes[name] = p.returncode
            if n.out is not None:
                n.out.close()
                n.out = None
        self.stopped = True
        self._write_status()
        return codes

    def __enter__(self) -> Supervisor:
        return self.start()

    def __exit__(self, et: type[BaseException] | None, ev: BaseException | None, tb: TracebackType | None) -> None:
        if not self.stopped:
            self.stop()


def status_json(path: Path) -> list[dict[str, Any]]:
    """A supervisor's status file, read back (``[]`` when it is not there yet)."""
    try:
        return list(json.loads(path.read_text()))
    except (OSError, ValueError):
        return []
