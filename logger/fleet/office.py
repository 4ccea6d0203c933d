"""The office node (``tlog node office``): every tractor's live stream into
MCAP files, a folder per tractor, and the sync server that puts every pass
and its cells into the office database and takes recording files.

Folders under ``--out`` (one per tractor, made when it is first heard):

    <out>/<tractor>/live/tlog_<tractor>_<office UTC start>_<index>.mcap   recorded here, live
    <out>/<tractor>/synced/<the tractor's own file name>                  byte-identical copies
    <out>/<tractor>/synced/<name>.sync.json                               what the copy is (sidecar)

**Live files** are written by tlog's own recorder (the same checks,
``_rejected`` channel, accounting) from what reaches the office; their
``tlog.recording`` metadata says ``copy=live``, ``recorded_by=office`` and the
tractor's recording session; their ``tlog.accounting`` shows every gap the
link left (sequence gaps and messages missing per key). A new live file is
started when the tractor starts a new recording session, and at
``split`` like any recording. **Synced files** are the tractor's files, byte
for byte, with a sidecar ``<name>.sync.json`` (``copy: synced``, SHA-256,
size, when, how many chunks, resumed offsets). ``tlog info`` tells them apart
by that metadata or sidecar; the ``fleet_file`` table lists both.

**Coverage.** While recording live, the office keeps per tractor session and
key the sequence numbers it received (intervals) and the counts of keys
without sequence numbers, and saves them beside each live file
(``<live file>.coverage.json``). When the tractor offers a file of that
session, the office answers ``live`` (nothing to send) only if the live
copy holds every message of it: for each sequenced key, every number from
the file's first to its last; for the others, at least as many messages as
the tractor's session held up to the end of that file. Anything less, and the
file is sent.

The tractor's announcements (``tlog/X/_fleet/file``, sent by its
:class:`logger.fleet.agent.FleetAgent`) tell the office which recording
session the stream belongs to; its liveliness token (``tlog/X/_fleet/alive``)
gives the link state.
"""

from __future__ import annotations

import bisect
import contextlib
import dataclasses
import hashlib
import json
import logging
import math
import os
import threading
import time
import uuid
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import zenoh
from sqlalchemy import Engine

import schemas
from logger.fleet.config import TRACTOR_ID
from logger.fleet.sync import FILE_NAME, dumps, file_sha256, sequenced
from logger.runtime.clock import Clock, UtcClock
from logger.runtime.recorder import KeyCount, Recorder
from processing.passes import Cell, PassResult, PassSummary
from storage import fleet_db
from storage import summary_db as sdb
from storage.mcap_io import WriterOptions
from storage.recording import SplitMcapSink, SplitPolicy

log = logging.getLogger("tlog.fleet.office")

FLEET = "_fleet"
SYNC = "_sync"
ALIVE = "alive"
ANNOUNCE = "file"


def fleet_key(tractor: str, what: str) -> str:
    return f"tlog/{tractor}/{FLEET}/{what}"


def describe_copy(path: str | os.PathLike[str], metadata: dict[str, dict[str, str]]) -> str:
    """What an office copy of a recording is (``tlog info``): recorded live at
    the office, a synced byte-identical copy of a tractor's file (its sidecar),
    or '' for neither."""
    side = Path(path).with_name(Path(path).name + ".sync.json")
    if side.is_file():
        try:
            d = json.loads(side.read_text())
        except (OSError, ValueError) as exc:
            return f"synced copy? its sidecar {side.name} is unreadable: {exc}"
        return (f"synced from tractor {d.get('tractor', '?')}: a byte-identical copy of its file "
                f"(SHA-256 {str(d.get('sha256', '?'))[:16]}…, verified {d.get('received_utc', '?')})")
    rec = metadata.get("tlog.recording", {})
    if rec.get("copy") == "live":
        sid = rec.get("tractor_session_id") or "unknown"
        return (f"live: recorded at the office from tractor {rec.get('tractor_id', '?')}'s stream "
                f"(its recording session {sid}); gaps the link left are in its accounting")
    return ""


# --- coverage ---------------------------------------------------------------------------


class Intervals:
    """A set of integers as sorted, disjoint, inclusive [a, b] intervals."""

    def __init__(self, spans: list[list[int]] | None = None) -> None:
        self.a: list[int] = []
        self.b: list[int] = []
        for x, y in sorted(spans or []):
            self.add_span(int(x), int(y))

    def add(self, x: int) -> None:
        b = self.b
        if b and b[-1] + 1 == x:  # the common case: the next number
            b[-1] = x
            return
        self.add_span(x, x)

    def add_span(self, x: int, y: int) -> None:
        a, b = self.a, self.b
        i = bisect.bisect_left(b, x - 1)  # first interval that may touch [x, y]
        j = i
        while j < len(a) and a[j] <= y + 1:
            x, y = min(x, a[j]), max(y, b[j])
            j += 1
        a[i:j] = [x]
        b[i:j] = [y]

    def covers(self, x: int, y: int) -> bool:
        i = bisect.bisect_right(self.a, x) - 1
        return i >= 0 and self.b[i] >= y

    def spans(self) -> list[list[int]]:
        return [[x, y] for x, y in zip(self.a, self.b, strict=True)]


@dataclass
class SessionCoverage:
    """What the office received live of one tractor recording session."""

    seqs: dict[str, Intervals] = field(default_factory=dict)
    counts: dict[str, int] = field(default_factory=dict)

    def merge(self, d: dict[str, Any]) -> None:
        for k, spans in d.get("seqs", {}).items():
            iv = self.seqs.setdefault(k, Intervals())
            for x, y in spans:
                iv.add_span(int(x), int(y))
        for k, n in d.get("counts", {}).items():
            self.counts[k] = max(self.counts.get(k, 0), int(n))

    def as_dict(self) -> dict[str, Any]:
        return {"seqs": {k: v.spans() for k, v in self.seqs.items()}, "counts": dict(self.counts)}

    def holds(self, keys: dict[str, dict[str, int]], cumulative: dict[str, int]) -> tuple[bool, str]:
        """Whether this covers a file with ``keys`` (its manifest); why not."""
        for k, d in keys.items():
            if "first" in d:
                iv = self.seqs.get(k)
                if iv is None or not iv.covers(int(d["first"]), int(d["last"])):
                    return False, f"{k}: sequence {d['first']}..{d['last']} not all received live"
            elif self.counts.get(k, 0) < cumulative.get(k, int(d.get("n", 0))):
                return False, f"{k}: {self.counts.get(k, 0)} received live, {cumulative.get(k)} recorded"
        return True, ""


class Coverage:
    """Per tractor: per recording session, what came live (saved beside the live files)."""

    def __init__(self) -> None:
        self._by: dict[tuple[str, str], SessionCoverage] = {}
        self._lock = threading.Lock()

    def session(self, tractor: str, session_id: str) -> SessionCoverage:
        with self._lock:
            return self._by.setdefault((tractor, session_id), SessionCoverage())

    def get(self, tractor: str, session_id: str) -> SessionCoverage | None:
        with self._lock:
            return self._by.get((tractor, session_id))

    def load(self, folder: Path, tractor: str) -> int:
        n = 0
        for p in sorted(folder.glob("*.coverage.json")):
            try:
                d = json.loads(p.read_text())
            except (OSError, ValueError) as exc:
                log.warning("%s: unreadable coverage (%s): its files will be synced again", p, exc)
                continue
            sid = d.get("tractor_session_id", "")
            if sid:
                self.session(tractor, sid).merge(d)
                n += 1
        return n


class _CoverageObserver:
    """Sees every message the office's live recorder writes (a recorder observer)."""

    def __init__(self, live: _Live) -> None:
        self.live = live
        self._seq: dict[str, bool] = {}

    def wants(self, key: str) -> bool:
        return True

    def observe(self, key: str, msg: Any, payload: bytes, log_ns: int, seq: int) -> None:
        cov = self.live.current
        if cov is None:
            return
        s = self._seq.get(key)
        if s is None:
            s = self._seq[key] = sequenced(self.live.tractor, key)
        if s:
            iv = cov.seqs.get(key)
            if iv is None:
                iv = cov.seqs[key] = Intervals()
            iv.add(seq)
        else:
            cov.counts[key] = cov.counts.get(key, 0) + 1

    def file_opened(self, path: str, index: int) -> None:
        self.live.file_opened(Path(path))

    def file_closed(self, start_ns: int | None, end_ns: int | None) -> None:
        self.live.file_closed()


# --- one tractor's live recording ----------------------------------------------------------


class _Live:
    """One tractor's live stream into ``<out>/<tractor>/live`` through tlog's recorder."""

    def __init__(self, office: OfficeNode, tractor: str) -> None:
        self.office = office
        self.tractor = tractor
        self.folder = office.out_dir / tractor / "live"
        self.folder.mkdir(parents=True, exist_ok=True)
        office.coverage.load(self.folder, tractor)
        self.session_id = ""
        self.current: SessionCoverage | None = None
        self.path: Path | None = None
        self.sink = SplitMcapSink(self.folder, f"tlog_{tractor}", office.writer, office.split, 0)
        meta = {
            "tractor_id": tractor,
            "copy": "live",
            "recorded_by": "office",
            "office_session_id": office.office_session,
            "source": "fleet-live",
            "session_id": f"office-{office.office_session}-{tractor}",
            "tractor_session_id": "",
            "tractor_file": "",
        }
        self.recorder = Recorder(tractor, self.sink, meta, _CoverageObserver(self))
        self.messages = 0
        self.reported = KeyCount()

    def announce(self, d: dict[str, Any]) -> None:
        """The tractor opened a recording file (its session and name)."""
        sid = str(d.get("session_id", ""))
        name = str(d.get("name", ""))
        if not sid:
            return
        if sid != self.session_id:
            w = self.sink.writer
            if w is not None and w.messages_in_file:
                self.sink.close()  # the next message opens a file of the new session
            self.session_id = sid
            self.current = self.office.coverage.session(self.tractor, sid)
            self.recorder.metadata["tractor_session_id"] = sid
        self.recorder.metadata["tractor_file"] = name

    def ingest(self, key: str, payload: bytes, now_ns: int) -> None:
        self.recorder.ingest(key, payload, now_ns)
        self.messages += 1

    def file_opened(self, path: Path) -> None:
        self.path = path
        self.office.ledger(
            lambda c, now: fleet_db.record_file(
                c, self.tractor, path.name, "live", str(path), "recording", now, session_id=self.session_id
            )
        )

    def file_closed(self) -> None:
        path, cov, sid = self.path, self.current, self.session_id
        if path is None:
            return
        if cov is not None and sid:
            side = path.with_name(path.name + ".coverage.json")
            with contextlib.suppress(OSError):
                side.write_text(json.dumps({"tractor_session_id": sid, **cov.as_dict()}))

        def done(c: Any, now: int) -> None:
            size = path.stat().st_size if path.exists() else None
            fleet_db.record_file(c, self.tractor, path.name, "live", str(path), "complete", now, size=size,
                                 session_id=sid)

        self.office.ledger(done)

    def close(self) -> None:
        self.recorder.close()


# --- the node ---------------------------------------------------------------------------


@dataclass
class OfficeStats:
    live_messages: int = 0
    tractors: int = 0
    not_tlog: int = 0
    announcements: int = 0
    sync_queries: int = 0
    sync_errors: int = 0
    passes_written: int = 0
    files_synced: int = 0
    last_error: str = ""


def _nan(v: Any) -> Any:
    return math.nan if v is None else v


class OfficeNode:
    """Subscribes to ``tlog/**`` (every tractor, a new one picked up when it
    first speaks) and serves ``tlog/*/_sync/**``. ``db``: the office database
    (a SQLAlchemy URL; PostgreSQL for a fleet) or None (files only)."""

    def __init__(
        self,
        session: zenoh.Session,
        out_dir: Path,
        db: str | os.PathLike[str] | None,
        *,
        split: SplitPolicy | None = None,
        writer: WriterOptions | None = None,
        clock: Clock | None = None,
        capacity: int = 1 << 17,
        flush_s: float = 2.0,
    ) -> None:
        self.session = session
        self.out_dir = Path(out_dir)
        self.out_dir.mkdir(parents=True, exist_ok=True)
        self.split = split or SplitPolicy(duration_ns=3600 * 10**9)
        w = writer or WriterOptions()
        # every live file embeds tlog's schemas, as every recording does
        self.writer = w if w.schema_for is not None else dataclasses.replace(w, schema_for=schemas.schema_for)
        self.clock = clock or UtcClock()
        self.flush_s = flush_s
        self.office_session = uuid.uuid4().hex
        self.engine: Engine | None = fleet_db.open_office_db(db) if db is not None else None
        self.coverage = Coverage()
        self.stats = OfficeStats()
        self.live: dict[str, _Live] = {}
        self._ledger_q: list[Any] = []
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self._links: dict[str, str] = {}
        self._offers: dict[tuple[str, str], dict[int, dict[str, int]]] = {}
        self._sub = session.declare_subscriber("tlog/**", zenoh.handlers.FifoChannel(capacity))
        self._fifo = self._sub.handler
        self._qy = session.declare_queryable(f"tlog/*/{SYNC}/**", zenoh.handlers.FifoChannel(1024))
        self._qfifo = self._qy.handler
        self._alive = session.liveliness().declare_subscriber(
            f"tlog/*/{FLEET}/{ALIVE}", self._on_alive, history=True
        )
        self._threads = [
            threading.Thread(target=self._run_live, name="tlog-office-live", daemon=True),
            threading.Thread(target=self._run_sync, name="tlog-office-sync", daemon=True),
            threading.Thread(target=self._run_ledger, name="tlog-office-ledger", daemon=True),
        ]
        for t in self._threads:
            t.start()

    # live ---------------------------------------------------------------------------

    def _tractor_of(self, key: str) -> str | None:
        parts = key.split("/", 3)
        if len(parts) < 3 or parts[0] != "tlog" or not TRACTOR_ID.fullmatch(parts[1]):
            return None
        return parts[1]

    def _live_for(self, tractor: str) -> _Live:
        lv = self.live.get(tractor)
        if lv is None:
            lv = self.live[tractor] = _Live(self, tractor)
            self.stats.tractors = len(self.live)
            log.info("tractor %s: first heard; recording it into %s", tractor, lv.folder)
        return lv

    def _handle(self, key: str, payload: bytes, now: int) -> None:
        tractor = self._tractor_of(key)
        if tractor is None:
            self.stats.not_tlog += 1
            return
        lv = self._live_for(tractor)
        if key.startswith(f"tlog/{tractor}/{FLEET}/"):
            if key.endswith("/" + ANNOUNCE):
                self.stats.announcements += 1
                try:
                    lv.announce(json.loads(payload))
                except ValueError as exc:
                    log.warning("tractor %s: unreadable announcement: %s", tractor, exc)
            return
        lv.ingest(key, payload, now)

    def _drain(self) -> int:
        try_recv, now = self._fifo.try_recv, self.clock.now_ns
        n = 0
        while True:
            try:
                s = try_recv()
            except Exception:
                return n
            if s is None:
                return n
            self._handle(str(s.key_expr), s.payload.to_bytes(), now())
            n += 1
            if n & 1023 == 0:
                self._tick()

    def _tick(self) -> None:
        now = self.clock.now_ns()
        for lv in list(self.live.values()):
            lv.sink.tick(now)

    def _run_live(self) -> None:
        try:
            while not self._stop.is_set():
                n = self._drain()
                self.stats.live_messages += n
                self._tick()
                if n == 0:
                    time.sleep(0.002)
            self.stats.live_messages += self._drain()
        except BaseException as exc:  # reported by stats and the log; the node keeps serving sync
            self.stats.last_error = f"live recording stopped: {exc!r}"
            log.exception("live recording stopped")

    # ledger (database writes off the live thread) -------------------------------------

    def ledger(self, job: Any) -> None:
        """Run ``job(conn, now_ns)`` in a transaction on the ledger thread."""
        if self.engine is None:
            return
        with self._lock:
            self._ledger_q.append(job)

    def _flush_ledger(self) -> None:
        if self.engine is None:
            return
        with self._lock:
            jobs, self._ledger_q = self._ledger_q, []
        now = self.clock.now_ns()
        seen = []
        for t, lv in list(self.live.items()):
            tot = lv.recorder.totals()
            d = tot.received - lv.reported.received
            m = tot.missing - lv.reported.missing
            if d or m:
                seen.append((t, d, m))
                lv.reported = KeyCount(*(getattr(tot, f) for f in lv.reported.__dataclass_fields__))
        if not jobs and not seen:
            return
        # each job in a transaction of its own: one that fails loses nothing of the others
        work = [lambda c, now, t=t, d=d, m=m: fleet_db.tractor_seen(c, t, now, d, max(0, m)) for t, d, m in seen]
        for job in [*work, *jobs]:
            try:
                with sdb.transaction(self.engine) as c:
                    job(c, now)
            except Exception as exc:
                self.stats.last_error = f"office database: {exc}"
                log.error("office database: %s", exc)

    def _run_ledger(self) -> None:
        while not self._stop.wait(self.flush_s):
            self._flush_ledger()

    def _on_alive(self, sample: zenoh.Sample) -> None:
        tractor = self._tractor_of(str(sample.key_expr))
        if tractor is None:
            return
        link = "up" if sample.kind == zenoh.SampleKind.PUT else "down"
        self._links[tractor] = link
        log.info("tractor %s: link %s", tractor, link)
        self.ledger(lambda c, now: fleet_db.tractor_link(c, tractor, link, now))

    def link(self, tractor: str) -> str:
        return self._links.get(tractor, "unknown")

    # sync server ----------------------------------------------------------------------

    def _run_sync(self) -> None:
        while not self._stop.is_set():
            try:
                q = self._qfifo.recv()
            except Exception:  # undeclared: the node is closing
                return
            try:
                self._serve(q)
            finally:
                with contextlib.suppress(Exception):
                    q.drop()

    def _serve(self, q: zenoh.Query) -> None:
        key = str(q.key_expr)
        parts = key.split("/")
        tractor = parts[1] if len(parts) > 3 else ""
        what = "/".join(parts[3:])
        self.stats.sync_queries += 1
        if not TRACTOR_ID.fullmatch(tractor):
            q.reply_err(f"{key}: not a tractor's sync key".encode())
            return
        payload = q.payload.to_bytes() if q.payload is not None else b""
        try:
            if what == "files/chunk":
                att = json.loads(q.attachment.to_bytes()) if q.attachment is not None else {}
                out = self.chunk(tractor, att, payload)
            else:
                body = json.loads(payload) if payload else {}
                if not isinstance(body, dict):
                    raise ValueError("the payload is not a JSON object")
                handler = {
                    "passes/have": self.pass_digests,
                    "passes/put": self.put_passes,
                    "files/offer": self.offer,
                    "files/done": self.done,
                    "status": self.status_report,
                }.get(what)
                if handler is None:
                    q.reply_err(f"{what!r}: no such sync request".encode())
                    return
                out = handler(tractor, body)
        except (ValueError, KeyError, TypeError) as exc:
            self.stats.sync_errors += 1
            self.stats.last_error = f"tractor {tractor}: bad {what}: {exc}"
            log.warning("tractor %s: bad %s: %s", tractor, what, exc)
            q.reply_err(f"bad {what}: {exc}".encode())
            return
        except Exception as exc:
            self.stats.sync_errors += 1
            self.stats.last_error = f"tractor {tractor}: {what}: {exc}"
            log.exception("tractor %s: %s failed", tractor, what)
            q.reply_err(f"{what} failed at the office: {exc}".encode())
            return
        q.reply(q.key_expr, dumps(out))

    # passes

    def _need_db(self) -> Engine:
        if self.engine is None:
            raise RuntimeError("this office node has no database (--db)")
        return self.engine

    def pass_digests(self, tractor: str, _body: dict[str, Any]) -> dict[str, Any]:
        with self._need_db().connect() as c:
            return {"digests": fleet_db.pass_digests(c, tractor)}

    def _recording(self, tractor: str, r: dict[str, Any]) -> sdb.RecordingInfo:
        name = str(r["name"])
        return sdb.RecordingInfo(
            path=f"fleet:{tractor}/{name}",
            session_id=str(r["session_id"]),
            file_index=int(r["file_index"]),
            tractor=tractor,
            implement=str(r.get("implement") or ""),
            operator=str(r.get("operator") or ""),
            field=str(r.get("field") or ""),
            source=str(r.get("source") or ""),
            config_identity=str(r.get("config_identity") or ""),
            start_ns=r.get("start_ns"),
            end_ns=r.get("end_ns"),
        )

    def put_passes(self, tractor: str, body: dict[str, Any]) -> dict[str, Any]:
        """Upsert a batch of the tractor's passes in one transaction (the tractor
        column is the authenticated tractor, whatever the rows say)."""
        counts = sdb.UpsertCounts()
        errors: list[str] = []
        results = []
        for p in body["passes"]:
            try:
                summary = PassSummary(**{k: _nan(v) for k, v in p["summary"].items()})
                cells = [Cell(**{k: _nan(v) for k, v in c.items()}) for c in p["cells"]]
                start, end = self._recording(tractor, p["start"]), self._recording(tractor, p["end"])
                results.append((str(p["digest"]), start, end, PassResult(summary, cells)))
            except (KeyError, TypeError, ValueError) as exc:
                errors.append(f"{p.get('session_id', '?')}:{p.get('number', '?')}: {exc!r}")
        with sdb.transaction(self._need_db()) as c:
            for d, start, end, r in results:
                pid = sdb.write_pass(c, start, end, r, counts)
                fleet_db.set_pass_digest(c, pid, d)
            fleet_db.tractor_seen(c, tractor, self.clock.now_ns())
        self.stats.passes_written += counts.inserted + counts.updated
        return {"inserted": counts.inserted, "updated": counts.updated, "unchanged": counts.unchanged,
                "errors": errors}

    def status_report(self, tractor: str, body: dict[str, Any]) -> dict[str, Any]:
        files, nbytes, passes = int(body["files"]), int(body["bytes"]), int(body["passes"])
        with sdb.transaction(self._need_db()) as c:
            fleet_db.tractor_report(c, tractor, self.clock.now_ns(), files, nbytes, passes, bool(body.get("synced")))
        return {"ok": True}

    # files

    def synced_dir(self, tractor: str) -> Path:
        return self.out_dir / tractor / "synced"

    def _partial(self, tractor: str, name: str) -> Path:
        return self.synced_dir(tractor) / ".partial" / (name + ".part")

    def _name(self, d: dict[str, Any]) -> str:
        name = str(d["name"])
        if not FILE_NAME.fullmatch(name):
            raise ValueError(f"{name!r} is not a recording's file name")
        return name

    def offer(self, tractor: str, body: dict[str, Any]) -> dict[str, Any]:
        name = self._name(body)
        size, sha = int(body["size"]), str(body["sha256"])
        final = self.synced_dir(tractor) / name
        side = final.with_name(name + ".sync.json")
        if final.exists() and side.exists():
            try:
                meta = json.loads(side.read_text())
            except ValueError:
                meta = {}
            if meta.get("sha256") == sha and final.stat().st_size == size:
                return {"state": "have", "offset": size}
        sid = str(body.get("session_id", ""))
        cov = self.coverage.get(tractor, sid) if sid else None
        keys = body.get("keys")
        if cov is not None and keys is None:
            return {"state": "need", "offset": self._have_bytes(tractor, name, size), "keys": True}
        if cov is not None and isinstance(keys, dict):
            cumulative = self._cumulative(tractor, sid, int(body.get("file_index", 0)), keys)
            ok, why = cov.holds(keys, cumulative)
            if ok:
                live = [r["path"] for r in self._live_files(tractor, sid)]
                self.ledger(lambda c, now: fleet_db.record_file(
                    c, tractor, name, "live", ";".join(live) or "", "complete", now, size=size, sha256=sha,
                    session_id=sid, file_index=int(body.get("file_index", 0))))
                return {"state": "live", "offset": size}
            log.info("tractor %s: %s not whole in the live copy (%s): it is synced", tractor, name, why)
        return {"state": "need", "offset": self._have_bytes(tractor, name, size)}

    def _live_files(self, tractor: str, sid: str) -> list[dict[str, Any]]:
        if self.engine is None:
            return []
        return [r for r in fleet_db.files_of(self.engine, tractor) if r["copy"] == "live" and r["session_id"] == sid]

    def _cumulative(self, tractor: str, sid: str, index: int, keys: dict[str, Any]) -> dict[str, int]:
        """Counts of the unsequenced keys over the session up to this file: the
        offers of earlier files of the session are remembered for that."""
        book = self._offers.setdefault((tractor, sid), {})
        book[index] = {k: int(d.get("n", 0)) for k, d in keys.items() if "first" not in d}
        out: dict[str, int] = {}
        for i, counts in book.items():
            if i <= index:
                for k, n in counts.items():
                    out[k] = out.get(k, 0) + n
        return out

    def _have_bytes(self, tractor: str, name: str, size: int) -> int:
        part = self._partial(tractor, name)
        try:
            have = part.stat().st_size
        except OSError:
            return 0
        if have > size:  # another file of that name: start again
            part.unlink()
            return 0
        return have

    def chunk(self, tractor: str, att: dict[str, Any], data: bytes) -> dict[str, Any]:
        name = self._name(att)
        offset, size = int(att["offset"]), int(att["size"])
        part = self._partial(tractor, name)
        part.parent.mkdir(parents=True, exist_ok=True)
        have = part.stat().st_size if part.exists() else 0
        if offset != have:
            return {"ok": False, "offset": have, "error": f"chunk at {offset}, {have} bytes held"}
        if hashlib.sha256(data).hexdigest() != att["sha256"]:
            self.stats.sync_errors += 1
            return {"ok": False, "offset": have, "error": "chunk checksum mismatch"}
        if offset + len(data) > size:
            return {"ok": False, "offset": have, "error": "chunk beyond the file's size"}
        with open(part, "ab") as fh:
            fh.write(data)
        if offset == 0 or (offset // (64 << 20)) != ((offset + len(data)) // (64 << 20)):
            self.ledger(lambda c, now: fleet_db.record_file(
                c, tractor, name, "synced", str(self.synced_dir(tractor) / name), "partial", now, size=size,
                bytes_done=offset + len(data)))
        return {"ok": True, "offset": offset + len(data)}

    def done(self, tractor: str, body: dict[str, Any]) -> dict[str, Any]:
        name = self._name(body)
        size, sha = int(body["size"]), str(body["sha256"])
        part = self._partial(tractor, name)
        final = self.synced_dir(tractor) / name
        if not part.exists():
            return {"ok": False, "offset": 0, "error": "no transfer of that file under way"}
        with open(part, "rb+") as fh:
            os.fsync(fh.fileno())
        got = file_sha256(part)
        if part.stat().st_size != size or got != sha:
            part.unlink()
            self.stats.sync_errors += 1
            return {"ok": False, "offset": 0, "error": f"whole-file SHA-256 {got} is not {sha}: sent again from 0"}
        meta = {
            "copy": "synced",
            "tractor": tractor,
            "name": name,
            "size": size,
            "sha256": sha,
            "received_utc": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
            "office_session_id": self.office_session,
        }
        side = final.with_name(name + ".sync.json")
        side.write_text(json.dumps(meta, indent=1))
        os.replace(part, final)
        self.stats.files_synced += 1
        self.ledger(lambda c, now: fleet_db.record_file(
            c, tractor, name, "synced", str(final), "complete", now, size=size, sha256=sha, bytes_done=size))
        return {"ok": True}

    # ----------------------------------------------------------------------------------

    def close(self) -> None:
        """Stop: what is queued is written, every live file finished."""
        with contextlib.suppress(Exception):
            self._sub.undeclare()
        with contextlib.suppress(Exception):
            self._alive.undeclare()
        time.sleep(0.05)
        self._stop.set()
        with contextlib.suppress(Exception):
            self._qy.undeclare()
        for t in self._threads:
            t.join(10)
        for lv in list(self.live.values()):
            try:
                lv.close()
            except OSError as exc:
                log.error("tractor %s: cannot finish %s: %s", lv.tractor, lv.path, exc)
        self._flush_ledger()
        if self.engine is not None:
            self.engine.dispose()
