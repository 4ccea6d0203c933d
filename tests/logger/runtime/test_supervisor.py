"""The supervisor: a node killed with SIGKILL is started again, the others
untouched; a node that finishes cleanly is not; the stop goes in order."""

from __future__ import annotations

import json
import os
import signal
import sys
import time
from pathlib import Path

from logger.runtime.supervisor import NodeSpec, RestartPolicy, Supervisor, SupervisorEvent

# a node: writes its ready file, then lives until SIGTERM (exit 0) or its time is up
_NODE = (
    "import os, signal, sys, time\n"
    "signal.signal(signal.SIGTERM, lambda *a: (open(sys.argv[2], 'a').write(sys.argv[1] + '\\n'), sys.exit(0)))\n"
    "open(sys.argv[3], 'w').write('ready')\n"
    "end = time.monotonic() + float(sys.argv[4])\n"
    "while time.monotonic() < end: time.sleep(0.02)\n"
)


def _spec(tmp: Path, name: str, life_s: float = 600.0, **kw) -> NodeSpec:  # type: ignore[no-untyped-def]
    ready = tmp / f"{name}.ready"
    argv = [sys.executable, "-c", _NODE, name, str(tmp / "stopped"), str(ready), str(life_s)]
    return NodeSpec(name, argv, ready_file=ready, **kw)


def _wait(cond, timeout: float = 10.0) -> bool:  # type: ignore[no-untyped-def]
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if cond():
            return True
        time.sleep(0.02)
    return False


def test_a_killed_node_is_restarted_and_the_others_go_on(tmp_path: Path) -> None:
    events: list[SupervisorEvent] = []
    specs = [_spec(tmp_path, "a"), _spec(tmp_path, "b", restart_args=("--again",)), _spec(tmp_path, "c")]
    sup = Supervisor(specs, RestartPolicy(backoff_s=0.1), on_event=events.append, status_file=tmp_path / "s.json")
    with sup:
        before = {s.name: s.pid for s in sup.status()}
        assert all(s.alive for s in sup.status())
        os.kill(before["b"], signal.SIGKILL)
        assert _wait(lambda: sup.pid("b") != before["b"] and any(e.kind == "restarted" for e in events))
        after = {s.name: s for s in sup.status()}
        assert after["b"].alive and after["b"].restarts == 1 and after["b"].last_exit == -signal.SIGKILL
        assert {n: after[n].pid for n in "ac"} == {n: before[n] for n in "ac"}  # the others untouched
        assert all(after[n].alive and after[n].restarts == 0 for n in "ac")
        exited, restarted = events
        assert exited.kind == "exited" and exited.node == "b" and exited.code == -signal.SIGKILL
        assert "killed by SIGKILL" in exited.text()
        assert restarted.node == "b" and restarted.old_pid == before["b"] and restarted.pid == sup.pid("b")
        assert 0.1 <= restarted.down_s < 10 and "down" in restarted.text()
        status = {d["name"]: d for d in json.loads((tmp_path / "s.json").read_text())}
        assert status["b"]["restarts"] == 1 and status["b"]["pid"] == sup.pid("b")
        # a second death waits twice as long (the back-off doubles)
        t = time.monotonic()
        os.kill(sup.pid("b"), signal.SIGKILL)  # type: ignore[arg-type]
        assert _wait(lambda: sum(e.kind == "restarted" for e in events) == 2)
        assert time.monotonic() - t >= 0.2
    # stopped in the reverse order, each with SIGTERM
    assert (tmp_path / "stopped").read_text().split() == ["c", "b", "a"]


def test_a_node_that_finishes_cleanly_is_not_restarted(tmp_path: Path) -> None:
    events: list[SupervisorEvent] = []
    sup = Supervisor([_spec(tmp_path, "keeps"), _spec(tmp_path, "ends", 0.3, may_finish=True)],
                     RestartPolicy(backoff_s=0.05), on_event=events.append)  # fmt: skip
    with sup:
        assert _wait(sup.finished)
        time.sleep(0.3)
        st = {s.name: s for s in sup.status()}
        assert st["ends"].finished and st["ends"].restarts == 0 and st["ends"].last_exit == 0
        assert st["keeps"].alive
    assert events == []


def test_a_node_that_never_gets_ready_is_a_clear_error(tmp_path: Path) -> None:
    import pytest

    bad = NodeSpec("bad", [sys.executable, "-c", "import sys; sys.exit(3)"], ready_file=tmp_path / "never")
    with pytest.raises(RuntimeError, match="node bad exited with 3 before it was ready"):
        Supervisor([_spec(tmp_path, "first"), bad, _spec(tmp_path, "later", after_ready=True)]).start()
    assert (tmp_path / "stopped").read_text().split() == ["first"]  # what had started is stopped
