"""What a tractor runs beside its recorder for the fleet (the recorder's sync timer).

- a liveliness token ``tlog/X/_fleet/alive``: the office sees the link come and go;
- an announcement ``tlog/X/_fleet/file`` of the recording file being written
  (its name, the recording session, its index), when a file opens and every
  ``announce_every_s``, sent to remote subscribers only (the tractor's own
  recorder never sees it): the office's live recording knows which session
  it holds;
- a queryable ``tlog/X/_fleet/status``: what is waiting to be synced;
- ``tlog sync`` (:class:`logger.fleet.sync.SyncClient`) every ``sync_every_s``
  and as soon as a link to the office opens, in a thread of its own: the
  recording never waits for the link.
"""

from __future__ import annotations

import contextlib
import json
import logging
import os
import threading
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import zenoh

from logger.fleet.office import ALIVE, ANNOUNCE, fleet_key
from logger.fleet.sync import SyncClient, SyncReport, dumps
from storage.mcap_io import McapWriter
from storage.recording import SplitMcapSink

log = logging.getLogger("tlog.fleet.agent")


class FleetAgent:
    """The fleet side of one tractor session (see the module docstring).

    ``sink`` and ``session_id``: the recording being written (None: sync only,
    e.g. ``tlog sync`` on its own)."""

    def __init__(
        self,
        session: zenoh.Session,
        tractor: str,
        recordings: Path | None,
        db: str | os.PathLike[str] | None,
        *,
        sink: SplitMcapSink | None = None,
        session_id: str = "",
        sync_every_s: float | None = 30.0,
        announce_every_s: float = 5.0,
        on_sync: Callable[[SyncReport], None] | None = None,
        **sync_options: Any,
    ) -> None:
        self.session = session
        self.tractor = tractor
        self.sink = sink
        self.session_id = session_id
        self.sync_every_s = sync_every_s
        self.announce_every_s = announce_every_s
        self.on_sync = on_sync
        self.client = SyncClient(session, tractor, recordings, db, active=self._active, **sync_options)
        self.reports: list[SyncReport] = []
        self._lock = threading.Lock()
        self._wake = threading.Event()
        self._stop = threading.Event()
        self._announce_due = threading.Event()
        self._token = session.liveliness().declare_token(fleet_key(tractor, ALIVE))
        self._pub = session.declare_publisher(
            fleet_key(tractor, ANNOUNCE),
            priority=zenoh.Priority.DATA_HIGH,  # the chains' queue: it travels in order with them
            congestion_control=zenoh.CongestionControl.DROP,
            reliability=zenoh.Reliability.RELIABLE,
            allowed_destination=zenoh.Locality.REMOTE,
        )
        self._status = session.declare_queryable(fleet_key(tractor, "status"), self._on_status)
        self._events: Any = None
        with contextlib.suppress(Exception):  # transport events: a sync as soon as the link is back
            self._events = session.info.declare_transport_events_listener(self._on_transport)
        if sink is not None:
            prev = sink.on_open

            def on_open(w: McapWriter, index: int, t_ns: int) -> None:
                if prev is not None:
                    prev(w, index, t_ns)
                self._announce_due.set()
                self._wake.set()

            sink.on_open = on_open
            self.announce()  # before the first sample: the office files the stream under this session
        self._thread = threading.Thread(target=self._run, name="tlog-fleet-agent", daemon=True)
        self._thread.start()

    # announcements and status ---------------------------------------------------------

    def _active(self) -> list[Path]:
        w = self.sink.writer if self.sink is not None else None
        return [Path(w.path)] if w is not None else []

    def announce(self) -> None:
        """Tell the office which file and session is being recorded."""
        sink = self.sink
        if sink is None or sink.writer is None:
            return
        d = {
            "event": "opened",
            "name": Path(sink.writer.path).name,
            "session_id": self.session_id,
            "file_index": len(sink.files) - 1,
        }
        try:
            self._pub.put(json.dumps(d).encode())
        except Exception as exc:  # the session closing
            log.debug("announcement not sent: %s", exc)

    def status(self) -> dict[str, Any]:
        last = self.client.last
        w = self.sink.writer if self.sink is not None else None
        return {
            "tractor": self.tractor,
            "recording": Path(w.path).name if w is not None else "",
            "pending_files": last.pending_files if last else None,
            "pending_bytes": last.pending_bytes if last else None,
            "pending_passes": last.pending_passes if last else None,
            "last_sync_complete": last.complete if last else None,
            "last_sync_errors": last.errors[-3:] if last else [],
        }

    def _on_status(self, q: zenoh.Query) -> None:
        q.reply(q.key_expr, dumps(self.status()))

    def _on_transport(self, ev: Any) -> None:
        if getattr(ev, "kind", None) == zenoh.SampleKind.PUT:
            self._announce_due.set()
            self.sync_now()

    # the timer ----------------------------------------------------------------------

    def sync_now(self) -> None:
        self._wake.set()

    def sync_once(self) -> SyncReport:
        with self._lock:
            rep = self.client.run()
        self.reports.append(rep)
        if rep.errors:
            log.info("sync: %s", rep.errors[-1])
        if self.on_sync is not None:
            self.on_sync(rep)
        return rep

    def _run(self) -> None:
        every = self.sync_every_s
        last_announce = 0.0
        next_sync = 0.0 if every is not None else float("inf")
        while not self._stop.is_set():
            now = time.monotonic()
            if self._announce_due.is_set() or now - last_announce >= self.announce_every_s:
                self._announce_due.clear()
                self.announce()
                last_announce = now
            if self._wake.is_set() or now >= next_sync:
                self._wake.clear()
                if self._stop.is_set():
                    break
                self.sync_once()
                next_sync = time.monotonic() + every if every is not None else float("inf")
            self._wake.wait(min(self.announce_every_s, max(0.05, next_sync - time.monotonic())))

    def close(self) -> None:
        self._stop.set()
        self._wake.set()
        self._thread.join(60)
        for d in (self._events, self._status, self._pub, self._token):
            if d is not None:
                with contextlib.suppress(Exception):
                    d.undeclare()
        self.client.close()
