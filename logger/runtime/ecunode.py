"""The simulated tractor's ECU (:class:`fieldsim.ecu.TractorEcu`) as a node
on a python-can bus of its own, the tractor standing in the yard: its 65093
every 100 ms from its own hitch, 65033 at start and on request, and its
answer to 65090 through that hitch, on the wall clock. It stands in for a
stock tractor where tlog's implement-bus side is tested or measured (the
frames are packed by the simulator from the standard's field definitions,
never by tlog's code). On a ``tlog_udp`` bus it is heard by every process on
the machine that opens the same channel.
"""

from __future__ import annotations

import threading
import time

import can

from fieldsim.ecu import PGN_HITCH_COMMAND, PGN_HITCH_STATUS, EcuSpec, TractorEcu, pgn_of
from fieldsim.hydraulics import Hitch
from fieldsim.specs import SimSpec
from processing.config import Config


class EcuNode:
    """The yard tractor's ECU on ``bus`` from :meth:`start` until :meth:`close`.

    Kept for the caller to look at: ``commands`` (monotonic ns, data, source)
    of every 65090 received, ``statuses`` (monotonic ns, data) of every 65093
    sent, and :attr:`status_sent` set at each of them."""

    def __init__(self, bus: can.BusABC, config: Config, spec: EcuSpec | None = None, seed: int = 1,
                 step_s: float = 0.002) -> None:  # fmt: skip
        self.bus = bus
        self.ecu = TractorEcu(spec or EcuSpec(), Hitch(config, SimSpec(seed=seed)), seed)
        self.step_s = step_s
        self.commands: list[tuple[int, bytes, int]] = []
        self.statuses: list[tuple[int, bytes]] = []
        self.status_sent = threading.Event()
        self.send_errors = 0
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self._t0 = time.monotonic_ns()
        self._thread = threading.Thread(target=self._run, name="tlog-sim-ecu", daemon=True)

    def start(self) -> EcuNode:
        self._t0 = time.monotonic_ns()
        self._thread.start()
        return self

    def sim_ns(self) -> int:
        """The ECU's own time (ns since :meth:`start`)."""
        return time.monotonic_ns() - self._t0

    def lever(self, after_s: float = 0.0) -> None:
        """The operator moves the hitch lever ``after_s`` from now (seen at the ECU's next status after it)."""
        with self._lock:
            self.ecu.lever(self.sim_ns() / 1e9 + after_s)

    def _send(self, frames: list[tuple[int, int, bytes]]) -> None:
        for _t, cid, data in frames:
            try:
                self.bus.send(can.Message(arbitration_id=cid, data=data, is_extended_id=True))
            except can.CanError:
                self.send_errors += 1
                continue
            if pgn_of(cid)[0] == PGN_HITCH_STATUS:
                self.statuses.append((time.monotonic_ns(), data))
                self.status_sent.set()

    def _run(self) -> None:
        while not self._stop.is_set():
            with self._lock:
                out = self.ecu.standing(self.sim_ns())
            self._send(out)
            try:
                msg = self.bus.recv(self.step_s)
            except (can.CanError, OSError, ValueError):
                return
            while msg is not None:
                if msg.is_extended_id and not msg.is_error_frame:
                    data = bytes(msg.data)
                    pgn, src, _dst = pgn_of(msg.arbitration_id)
                    if pgn == PGN_HITCH_COMMAND:
                        self.commands.append((time.monotonic_ns(), data, src))
                    with self._lock:
                        answer = self.ecu.receive(self.sim_ns(), msg.arbitration_id, data)
                    self._send(answer)
                try:
                    msg = self.bus.recv(0)
                except (can.CanError, OSError, ValueError):
                    return

    def close(self) -> None:
        self._stop.set()
        if self._thread.is_alive():
            self._thread.join(2)

