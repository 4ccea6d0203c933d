"""Store and forward: what a tractor recorded while the office could not hear
it, sent when the link is back (``tlog sync``), over Zenoh queries and replies.

Everything is a query from tractor X to the office's sync server on
``tlog/X/_sync/...`` (the ACL lets X query nothing else) and its JSON reply:

| key | query carries | reply |
| --- | --- | --- |
| ``passes/have`` | — | ``{"digests": {"<session>:<number>": sha256}}`` |
| ``passes/put`` | ``{"passes": [pass, ...]}`` (a batch) | ``{"inserted", "updated", "unchanged", "errors"}`` |
| ``files/offer`` | ``{name, size, sha256, session_id, file_index[, keys]}`` | ``{"state", "offset", "keys"}`` |
| ``files/chunk`` | the bytes; attachment ``{name, offset, size, sha256}`` (the chunk's) | ``{"ok", "offset"}`` |
| ``files/done`` | ``{name, size, sha256}`` (of the file) | ``{"ok", "error"}`` |
| ``status`` | ``{files, bytes, passes}`` still waiting | ``{"ok"}`` |

- **Passes** are the rows of the tractor's summary database (SQLite), one
  JSON object each with its cells and the files it starts and ends in. The
  office keeps each pass's SHA-256 (``pass.sync_digest``) and upserts by
  (session, number): a pass sent twice is one row, left untouched; a pass
  that changed (its end file was finished since) is updated in place.
- **Files**: every finished recording (finalised, or untouched for
  ``settle_s``; never the one being written). The office answers an offer with
  ``have`` (a byte-identical copy is there), ``live`` (its own live recording
  holds every message of the file: nothing to send; see
  :class:`logger.fleet.office.Coverage`) or ``need`` from ``offset`` (what it
  has verified of an interrupted transfer). Chunks (1 MiB) go ``window`` at a
  time, each with its SHA-256; the office checks each one and appends it at
  exactly its offset (a chunk at any other offset is refused with the offset
  wanted). ``done`` makes the office check the whole file's SHA-256 before the
  copy takes its name; a mismatch starts the file again from 0. A cut
  mid-file leaves the verified prefix, and the next sync resumes there.
"""

from __future__ import annotations

import hashlib
import json
import logging
import os
import re
import time
from collections import deque
from collections.abc import Callable, Iterable
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import zenoh
from sqlalchemy import Engine, select

from logger.fleet.config import FleetError, check_tractor_id
from logger.runtime.recorder import location_key, route_for
from processing.passes import CELL_FIELDS, SUMMARY_FIELDS
from storage import summary_db as sdb
from storage.mcap_io import META_RECORDING
from storage.mcap_scan import NotMcapError, ScanReport, scan, scan_raw

log = logging.getLogger("tlog.fleet.sync")

CHUNK_BYTES = 1 << 20
WINDOW = 4
PASS_BATCH = 20
#: a recording file's name: no folders, no surprises
FILE_NAME = re.compile(r"[A-Za-z0-9][A-Za-z0-9._-]{0,200}\.mcap")
CACHE_DIR = ".tlog-sync"


def sync_key(tractor: str, what: str) -> str:
    return f"tlog/{tractor}/_sync/{what}"


class SyncInterrupted(FleetError):
    """The office stopped answering (the link dropped): the next sync goes on from here."""


def dumps(obj: Any) -> bytes:
    return json.dumps(obj, sort_keys=True, separators=(",", ":")).encode()


def digest(obj: Any) -> str:
    return hashlib.sha256(dumps(obj)).hexdigest()


def file_sha256(path: Path, upto: int | None = None) -> str:
    h = hashlib.sha256()
    left = upto
    with open(path, "rb") as fh:
        while True:
            n = 1 << 22 if left is None else min(1 << 22, left)
            if n == 0:
                break
            b = fh.read(n)
            if not b:
                break
            h.update(b)
            if left is not None:
                left -= len(b)
    return h.hexdigest()


def sequenced(tractor: str, topic: str) -> bool:
    """Whether the recorder writes the publisher's sequence numbers for ``topic``
    (the chains, valve, derived state, events), so a copy can be checked
    message by message; other keys (control requests, CAN frames, rejects)
    are checked by their counts."""
    _cls, stamp = route_for(tractor, topic)
    return stamp is not None and getattr(stamp, "__name__", "") != "_time_stamp"


# --- the tractor's passes -------------------------------------------------------------


def _rec(row: Any, prefix: str) -> dict[str, Any]:
    return {
        k: row[f"{prefix}{k}"]
        for k in ("name", "session_id", "file_index", "tractor", "implement", "operator", "source",
                  "config_identity", "start_ns", "end_ns")
    }


def local_passes(engine: Engine) -> list[dict[str, Any]]:
    """Every pass of the tractor's summary database as the sync sends it
    (summary, cells, its start and end files, the field's name)."""
    p, r, f, c = sdb.passes_t, sdb.recordings_t, sdb.fields_t, sdb.cells_t
    r_end = r.alias("rend")
    cols = [p.c.id, p.c.session_id, *[p.c[n] for n in SUMMARY_FIELDS], f.c.name.label("field_name")]
    for alias, t in (("s_", r), ("e_", r_end)):
        cols += [t.c[k].label(alias + k) for k in ("name", "session_id", "file_index", "tractor", "implement",
                                                      "operator", "source", "config_identity", "start_ns", "end_ns")]
    q = (
        select(*cols)
        .select_from(
            p.join(r, p.c.recording_id == r.c.id)
            .join(r_end, p.c.end_recording_id == r_end.c.id)
            .outerjoin(f, r.c.field_id == f.c.id)  # the name typed at the recording (the office places passes)
        )
        .order_by(p.c.t_start_ns, p.c.id)
    )
    cell_cols = [c.c.pass_id, *[c.c["cell_index" if n == "index" else n] for n in CELL_FIELDS]]
    out: list[dict[str, Any]] = []
    with engine.connect() as conn:
        rows = list(conn.execute(q).mappings())
        cells: dict[int, list[dict[str, Any]]] = {}
        for cr in conn.execute(select(*cell_cols).order_by(c.c.pass_id, c.c.cell_index)).mappings():
            d = {n: cr["cell_index" if n == "index" else n] for n in CELL_FIELDS}
            cells.setdefault(int(cr["pass_id"]), []).append(d)
    for row in rows:
        start, end = _rec(row, "s_"), _rec(row, "e_")
        field_name = row["field_name"] or ""
        start["field"] = end["field"] = field_name
        out.append(
            {
                "session_id": row["session_id"],
                "number": row["number"],
                "summary": {n: row[n] for n in SUMMARY_FIELDS},
                "start": start,
                "end": end,
                "cells": cells.get(int(row["id"]), []),
            }
        )
    return out


# --- the tractor's files ----------------------------------------------------------------


@dataclass
class LocalFile:
    """A finished recording on the tractor, as offered."""

    path: Path
    name: str
    size: int
    mtime_ns: int
    sha256: str
    session_id: str
    file_index: int

    def offer(self) -> dict[str, Any]:
        return {
            "name": self.name,
            "size": self.size,
            "sha256": self.sha256,
            "session_id": self.session_id,
            "file_index": self.file_index,
        }


def _recording_meta(path: Path) -> dict[str, str]:
    rep = ScanReport(str(path))
    it = scan(path, rep)
    try:
        next(it, None)  # metadata comes before the first chunk
    finally:
        it.close()
    for m in rep.metadata:
        if m.name == META_RECORDING:
            return dict(m.metadata)
    return {}


def key_manifest(path: Path, tractor: str) -> dict[str, dict[str, int]]:
    """Per key of a file: its message count and, for sequenced keys, the first
    and last sequence numbers (what the office checks its live copy against)."""
    rep = ScanReport(str(path))
    per: dict[int, list[int]] = {}
    for cid, seq, _lt, _pt, _data in scan_raw(path, rep, lambda _ch: True):
        e = per.get(cid)
        if e is None:
            per[cid] = [1, seq, seq]
        else:
            e[0] += 1
            if seq < e[1]:
                e[1] = seq
            if seq > e[2]:
                e[2] = seq
    out: dict[str, dict[str, int]] = {}
    derived = location_key(tractor)  # written by the recorder from gnss/data, which the office records too
    for cid, (n, first, last) in per.items():
        topic = rep.channels[cid].topic
        if topic == derived:
            continue
        d = {"n": n}
        if sequenced(tractor, topic):
            d |= {"first": first, "last": last}
        out[topic] = d
    return out


class _Cache:
    """Per file name: what was computed of it (size and mtime say when to redo)."""

    def __init__(self, folder: Path) -> None:
        self.path = folder / CACHE_DIR / "files.json"
        try:
            self.data: dict[str, dict[str, Any]] = json.loads(self.path.read_text())
        except (OSError, ValueError):
            self.data = {}
        self.dirty = False

    def get(self, name: str, size: int, mtime_ns: int) -> dict[str, Any] | None:
        d = self.data.get(name)
        if d is not None and d.get("size") == size and d.get("mtime_ns") == mtime_ns:
            return d
        return None

    def put(self, name: str, d: dict[str, Any]) -> None:
        self.data[name] = d
        self.dirty = True

    def save(self) -> None:
        if not self.dirty:
            return
        self.path.parent.mkdir(parents=True, exist_ok=True)
        tmp = self.path.with_suffix(".tmp")
        tmp.write_text(json.dumps(self.data, indent=0, sort_keys=True))
        os.replace(tmp, self.path)
        self.dirty = False


def _finished(path: Path, settle_s: float, now: float) -> bool:
    """A file no recorder writes any more: finalised (summary and footer), or
    not touched for ``settle_s`` (a recording cut off by a crash)."""
    try:
        with open(path, "rb") as fh:
            fh.seek(-8, os.SEEK_END)
            tail = fh.read(8)
    except OSError:
        return False
    if tail == b"\x89MCAP0\r\n":
        return True
    return now - path.stat().st_mtime > settle_s


# --- the client (tractor side) ------------------------------------------------------------


@dataclass
class SyncReport:
    """What one ``tlog sync`` did."""

    passes_local: int = 0
    passes_sent: int = 0
    passes_inserted: int = 0
    passes_updated: int = 0
    passes_unchanged: int = 0
    files_local: int = 0
    files_have: int = 0
    files_live: int = 0
    files_sent: int = 0
    files_resumed: int = 0
    bytes_sent: int = 0
    seconds: float = 0.0
    pending_files: int = 0
    pending_bytes: int = 0
    pending_passes: int = 0
    complete: bool = False
    errors: list[str] = field(default_factory=list)

    @property
    def mb_s(self) -> float:
        return self.bytes_sent / 1e6 / self.seconds if self.seconds > 0 else 0.0

    def as_dict(self) -> dict[str, Any]:
        return {**asdict(self), "mb_s": self.mb_s}


class SyncClient:
    """The tractor's side: its summary database (``db``) and recording folder
    (``recordings``) against the office's sync server, through ``session``."""

    def __init__(
        self,
        session: zenoh.Session,
        tractor: str,
        recordings: Path | None,
        db: str | os.PathLike[str] | None,
        *,
        chunk_bytes: int = CHUNK_BYTES,
        window: int = WINDOW,
        timeout_s: float = 10.0,
        settle_s: float = 120.0,
        active: Callable[[], Iterable[Path]] | None = None,
        recheck: bool = False,
    ) -> None:
        self.session = session
        self.tractor = check_tractor_id(tractor)
        self.recordings = Path(recordings) if recordings is not None else None
        self.db = db
        self.chunk_bytes = chunk_bytes
        self.window = max(1, window)
        self.timeout_s = timeout_s
        self.settle_s = settle_s
        self.active = active
        self.recheck = recheck
        self._engine: Engine | None = None
        #: files the office confirmed (name -> sha256): not offered again by this client
        self.confirmed: dict[str, str] = {}
        self.last: SyncReport | None = None

    # queries ---------------------------------------------------------------------

    def ask(self, what: str, payload: bytes = b"", attachment: bytes | None = None) -> dict[str, Any]:
        """One query to the office's sync server: its JSON reply (SyncInterrupted: none came)."""
        return self._first(self._send(what, payload, attachment), what)

    def _send(self, what: str, payload: bytes, attachment: bytes | None) -> Any:
        return self.session.get(
            sync_key(self.tractor, what),
            payload=payload,
            attachment=attachment,
            timeout=self.timeout_s,
            congestion_control=zenoh.CongestionControl.BLOCK,
        )

    def _first(self, handler: Any, what: str) -> dict[str, Any]:
        out: dict[str, Any] | None = None
        for reply in handler:
            if out is not None:
                continue  # drain: the query ends when every reply (or the timeout) is in
            if reply.ok is None:
                err = reply.err.payload.to_bytes().decode(errors="replace") if reply.err else "?"
                raise FleetError(f"office refused {what}: {err}")
            try:
                out = json.loads(reply.ok.payload.to_bytes())
            except ValueError as exc:
                raise FleetError(f"office's reply to {what} is not JSON: {exc}") from None
        if out is None:
            raise SyncInterrupted(
                f"no answer from the office on {sync_key(self.tractor, what)} within {self.timeout_s:g} s "
                "(link down, or no office node running)"
            )
        return out

    # passes ------------------------------------------------------------------------

    def engine(self) -> Engine | None:
        if self.db is None:
            return None
        if self._engine is None:
            self._engine = sdb.open_db(self.db)
        return self._engine

    def pending_passes(self, have: dict[str, str]) -> list[tuple[str, dict[str, Any]]]:
        eng = self.engine()
        if eng is None:
            return []
        out = []
        for p in local_passes(eng):
            d = digest(p)
            if have.get(f"{p['session_id']}:{p['number']}") != d:
                out.append((d, p))
        return out

    def sync_passes(self, rep: SyncReport) -> None:
        eng = self.engine()
        if eng is None:
            return
        have = self.ask("passes/have").get("digests", {})
        todo = self.pending_passes(have)
        rep.passes_local = len(local_passes(eng))
        rep.pending_passes = len(todo)
        for i in range(0, len(todo), PASS_BATCH):
            batch = todo[i : i + PASS_BATCH]
            r = self.ask("passes/put", dumps({"passes": [{"digest": d, **p} for d, p in batch]}))
            rep.passes_sent += len(batch)
            rep.passes_inserted += int(r.get("inserted", 0))
            rep.passes_updated += int(r.get("updated", 0))
            rep.passes_unchanged += int(r.get("unchanged", 0))
            for e in r.get("errors", []):
                rep.errors.append(f"pass {e}")
            rep.pending_passes -= len(batch) - len(r.get("errors", []))

    # files -------------------------------------------------------------------------

    def local_files(self) -> list[LocalFile]:
        """The finished recordings of the folder, oldest first, with their SHA-256 (cached)."""
        if self.recordings is None or not self.recordings.is_dir():
            return []
        active = {Path(p).resolve() for p in (self.active() if self.active is not None else ())}
        cache = _Cache(self.recordings)
        now = time.time()
        out: list[LocalFile] = []
        for path in sorted(self.recordings.glob("*.mcap")):
            if path.resolve() in active or not FILE_NAME.fullmatch(path.name):
                continue
            if not _finished(path, self.settle_s, now):
                continue
            st = path.stat()
            c = cache.get(path.name, st.st_size, st.st_mtime_ns)
            if c is None:
                try:
                    meta = _recording_meta(path)
                except (NotMcapError, OSError) as exc:
                    log.warning("%s: not synced: %s", path, exc)
                    continue
                c = {
                    "size": st.st_size,
                    "mtime_ns": st.st_mtime_ns,
                    "sha256": file_sha256(path),
                    "session_id": meta.get("session_id", ""),
                    "file_index": int(meta.get("file_index", "0") or 0),
                }
                cache.put(path.name, c)
            out.append(
                LocalFile(path, path.name, st.st_size, st.st_mtime_ns, c["sha256"], c["session_id"], c["file_index"])
            )
        cache.save()
        return out

    def _keys(self, f: LocalFile) -> dict[str, dict[str, int]]:
        assert self.recordings is not None
        cache = _Cache(self.recordings)
        c = cache.get(f.name, f.size, f.mtime_ns) or {}
        if "keys" not in c:
            c = {**c, "keys": key_manifest(f.path, self.tractor)}
            cache.put(f.name, c)
            cache.save()
        keys: dict[str, dict[str, int]] = c["keys"]
        return keys

    def sync_files(self, rep: SyncReport, files: list[LocalFile] | None = None) -> None:
        files = self.local_files() if files is None else files
        rep.files_local = len(files)
        todo = [f for f in files if self.recheck or self.confirmed.get(f.name) != f.sha256]
        rep.pending_files = len(todo)
        rep.pending_bytes = sum(f.size for f in todo)
        for f in todo:
            r = self.ask("files/offer", dumps(f.offer()))
            if r.get("state") == "need" and r.get("keys"):
                r = self.ask("files/offer", dumps({**f.offer(), "keys": self._keys(f)}))
            state = r.get("state")
            if state in ("have", "live"):
                rep.files_have += state == "have"
                rep.files_live += state == "live"
            elif state == "need":
                offset = int(r.get("offset", 0))
                if offset:
                    rep.files_resumed += 1
                self._send_file(f, offset, rep)
                rep.files_sent += 1
            else:
                rep.errors.append(f"{f.name}: the office answered {r!r}")
                continue
            self.confirmed[f.name] = f.sha256
            rep.pending_files -= 1
            rep.pending_bytes -= f.size

    def _send_file(self, f: LocalFile, offset: int, rep: SyncReport) -> None:
        inflight: deque[tuple[int, int, Any]] = deque()
        with open(f.path, "rb") as fh:
            nxt = offset
            while True:
                while len(inflight) < self.window and nxt < f.size:
                    fh.seek(nxt)
                    data = fh.read(self.chunk_bytes)
                    if not data:
                        raise FleetError(f"{f.path}: shorter than its {f.size} bytes (changed while syncing?)")
                    att = dumps({"name": f.name, "offset": nxt, "size": f.size,
                                 "sha256": hashlib.sha256(data).hexdigest()})
                    inflight.append((nxt, len(data), self._send("files/chunk", data, att)))
                    nxt += len(data)
                if not inflight:
                    break
                off, n, h = inflight.popleft()
                r = self._first(h, "files/chunk")
                if r.get("ok"):
                    rep.bytes_sent += n
                    continue
                # the office wants another offset (a chunk lost or refused): what is in flight is void
                for _o, _n, other in inflight:
                    for _ in other:
                        pass
                inflight.clear()
                want = int(r.get("offset", 0))
                log.info("%s: office asks for offset %d instead of %d (%s)", f.name, want, off, r.get("error", ""))
                nxt = want
        r = self.ask("files/done", dumps({"name": f.name, "size": f.size, "sha256": f.sha256}))
        if not r.get("ok"):
            raise FleetError(f"{f.name}: the office could not verify the copy: {r.get('error', '?')}")

    # all ----------------------------------------------------------------------------

    def report_status(self, rep: SyncReport, synced: bool) -> None:
        self.ask(
            "status",
            dumps({"files": rep.pending_files, "bytes": rep.pending_bytes, "passes": rep.pending_passes,
                   "synced": synced}),
        )

    def run(self, passes: bool = True, files: bool = True) -> SyncReport:
        """Passes, then files, then tell the office what is left. Never raises
        for a link that drops: the report says what was done and why it stopped."""
        rep = SyncReport()
        t0 = time.monotonic()
        try:
            # the files' checksums first: a run while the link is down prepares the next one
            local = self.local_files()
            if passes:
                self.sync_passes(rep)
            if files:
                self.sync_files(rep, local)
            else:  # what waits, for the status report
                waiting = [f for f in local if self.confirmed.get(f.name) != f.sha256]
                rep.files_local = len(waiting)
                rep.pending_files, rep.pending_bytes = len(waiting), sum(f.size for f in waiting)
            rep.complete = not rep.errors
            self.report_status(rep, rep.complete)
        except (FleetError, sdb.DatabaseError, OSError) as exc:
            rep.errors.append(str(exc))
            rep.complete = False
        rep.seconds = time.monotonic() - t0
        self.last = rep
        return rep

    def close(self) -> None:
        if self._engine is not None:
            self._engine.dispose()
            self._engine = None
