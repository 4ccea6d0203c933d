"""``tlog reindex``: the pass summaries and map cells rebuilt from MCAP files,
a session's files in their order, each session in one transaction; the same
feed as the live pass log (:mod:`logger.agronomy.feed`), so the same rows."""

from __future__ import annotations

import functools
import json
import os
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from sqlalchemy import Engine

from logger.agronomy.feed import FileSpan, PassFeed, params_for, pass_break_of, recording_info, start_file
from processing.config import Config, config_from_plain
from processing.passes import PassResult
from storage import summary_db as db
from storage.mcap_io import CONFIG_JSON_ATTACHMENT, META_RECORDING
from storage.mcap_scan import NotMcapError, ScanReport, scan, scan_raw


@dataclass
class FileReport:
    path: str
    session_id: str = ""
    messages: int = 0
    error: str = ""
    warnings: list[str] = field(default_factory=list)


@dataclass
class ReindexReport:
    files: list[FileReport] = field(default_factory=list)
    passes: int = 0
    cells: int = 0
    counts: db.UpsertCounts = field(default_factory=db.UpsertCounts)
    recorded_s: float = 0.0


def _session_of(path: str) -> tuple[str, int, dict[str, str]]:
    """(session id, file index, recording metadata) read from the start of a file."""
    rep = ScanReport(path)
    it = scan(path, rep)
    try:
        next(it, None)  # metadata and attachments come before the first chunk
    finally:
        it.close()
    meta: dict[str, str] = {}
    for m in rep.metadata:
        if m.name == META_RECORDING:
            meta = dict(m.metadata)
    sid = meta.get("session_id") or f"file:{Path(path).resolve()}"
    return sid, int(meta.get("file_index", "0") or 0), meta


def reindex(
    engine: Engine,
    paths: Iterable[str | os.PathLike[str]],
    cell_m: float = 5.0,
    progress: Callable[[str, int, int], None] | None = None,
) -> ReindexReport:
    """Rebuild the summary rows of the given MCAP files, session by session
    (a session's files in their order), each session in one transaction."""
    report = ReindexReport()
    sessions: dict[str, list[tuple[int, str, dict[str, str]]]] = {}
    for p in paths:
        path = os.fspath(p)
        try:
            sid, index, meta = _session_of(path)
        except (NotMcapError, OSError) as exc:
            report.files.append(FileReport(path, error=str(exc)))
            continue
        sessions.setdefault(sid, []).append((index, path, meta))
    for sid, files in sessions.items():
        files.sort()
        indexes = [i for i, _p, _m in files]
        fr0 = FileReport(files[0][1], sid)
        whole = indexes == list(range(len(indexes)))
        if not whole:
            fr0.warnings.append(
                f"session {sid}: files {indexes} given, not the whole session from file 0: "
                "pass numbers may differ from the live recorder's; give all of its files together"
            )
        _reindex_session(engine, sid, files, cell_m, report, progress, fr0, whole)
    return report


def _reindex_session(
    engine: Engine,
    sid: str,
    files: list[tuple[int, str, dict[str, str]]],
    cell_m: float,
    report: ReindexReport,
    progress: Callable[[str, int, int], None] | None,
    first_report: FileReport,
    whole: bool,
) -> None:
    feed: PassFeed | None = None
    spans: list[FileSpan] = []
    results: list[tuple[db.RecordingInfo, db.RecordingInfo, PassResult]] = []

    def take(rs: list[PassResult]) -> None:
        for r in rs:
            results.append((start_file(spans, r.summary.t_start_ns), spans[-1].info, r))

    for n, (index, path, meta) in enumerate(files):
        fr = first_report if n == 0 else FileReport(path, sid)
        report.files.append(fr)
        rep = ScanReport(path)
        span = FileSpan(recording_info(path, meta, index))
        spans.append(span)
        first: int | None = None
        size = os.path.getsize(path)
        routes = _Routes(feed, functools.partial(_feed_for, rep, meta, cell_m, fr))
        route = routes.route

        try:
            i = 0
            for cid, seq, lt, _pt, data in scan_raw(path, rep, routes):
                i += 1
                if first is None:
                    first = span.first_log_ns = lt
                rt = route.get(cid)
                if rt is None:
                    continue
                got = routes.feed.raw(rt, seq, lt, data, fr.warnings, str(path))
                if got is not None and got[1]:
                    take(got[1])
                if progress is not None and i % 20000 == 0:
                    progress(path, min(size, rep.offset), size)
            feed = routes.feed if routes.has_feed else feed
            fr.messages = rep.messages
        except NotMcapError as exc:
            fr.error = str(exc)
            spans.pop()
            continue
        if rep.stopped:
            fr.warnings.append(f"{path}: {rep.stopped}; everything before it was indexed")
        for d in rep.damaged_chunks:
            fr.warnings.append(f"{path}: {d} skipped")
        span.first_log_ns = first
        span.info = db.RecordingInfo(**{**span.info.__dict__, "start_ns": rep.start_ns, "end_ns": rep.end_ns})
        if rep.start_ns is not None and rep.end_ns is not None:
            report.recorded_s += (rep.end_ns - rep.start_ns) / 1e9
        if progress is not None:
            progress(path, size, size)
    if feed is not None:
        take(feed.finish())
    if not spans:
        return
    if feed is not None and feed.tracker.counts.derived == 0 and any(s.first_log_ns is not None for s in spans):
        first_report.warnings.append(
            f"session {sid}: no derived state (the controller's outputs) in it: no pass can be found; "
            "`tlog replay` of it through the controller records one"
        )
    has_gnss = feed is not None and feed.tracker.counts.gnss > 0
    if feed is not None and not has_gnss and results:
        first_report.warnings.append(f"session {sid}: no GNSS fix: passes are summarised but have no position (no map)")
    counts = db.UpsertCounts()
    with db.transaction(engine) as conn:
        db.record_files(conn, [s.info for s in spans])
        if not whole and results and db.session_has_passes(conn, sid):
            first_report.warnings.append(
                f"session {sid}: its passes are in the database already and only part of it was given: "
                "passes left as they are"
            )
            results = []
        for start, end, r in results:
            db.write_pass(conn, start, end, r, counts)
        if whole:
            counts.deleted += db.prune_session(conn, sid, [r.summary.number for _s, _e, r in results])
    report.counts.add(counts)
    report.passes += len(results)
    report.cells += sum(len(r.cells) for _s, _e, r in results)


class _Routes:
    """Which channels of a file the feed reads (asked once per channel), and
    for each: its topic, the type to decode (None: its sequence only) and
    whether its sequence numbers count. The feed is made from the first file's
    configuration when the first channel shows up."""

    def __init__(self, feed: PassFeed | None, make: Callable[[], PassFeed]) -> None:
        self._feed = feed
        self._make = make
        self.route: dict[int, tuple[str, Any, bool]] = {}

    @property
    def has_feed(self) -> bool:
        return self._feed is not None

    @property
    def feed(self) -> PassFeed:
        if self._feed is None:
            self._feed = self._make()
        return self._feed

    def __call__(self, ch: Any) -> bool:
        f = self.feed
        if not f.wants(ch.topic):
            return False
        self.route[ch.id] = (ch.topic, *f.route(ch.topic))
        return True


def _feed_for(rep: ScanReport, meta: dict[str, str], cell_m: float, fr: FileReport) -> PassFeed:
    config: Config | None = None
    for a in rep.attachments:
        if a.name == CONFIG_JSON_ATTACHMENT:
            try:
                config = config_from_plain(json.loads(a.data))
            except Exception as exc:
                fr.warnings.append(f"{rep.path}: its configuration cannot be read ({exc}); preset width used")
    if not meta:
        fr.warnings.append(
            f"{rep.path}: not a tlog recording (no {META_RECORDING} metadata; written by "
            f"{rep.library or 'another program'}): no passes in it"
        )
    elif config is None and not any(a.name == CONFIG_JSON_ATTACHMENT for a in rep.attachments):
        fr.warnings.append(f"{rep.path}: no configuration attached; the preset implement width is used")
    tractor = meta.get("tractor_id", "")
    if not tractor:
        topics = [c.topic for c in rep.channels.values()]
        parts = [t.split("/") for t in topics if t.startswith("tlog/")]
        tractor = parts[0][1] if parts else ""
    blocks = {n: c.block_samples for n, c in config.chains.items()} if config is not None else {}
    return PassFeed(tractor, params_for(config, cell_m, pass_break_s=pass_break_of(meta)), blocks)
