"""A recording session: the split MCAP sink with the configuration attached
to every file, the recorder on Zenoh, and its summary at the end. Used by
``tlog record`` (with the simulated tractor or hardware sources) and by
``tlog node recorder`` (the recorder alone, as a process of its own)."""

from __future__ import annotations

import contextlib
import dataclasses
import json
import time
import uuid
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from types import TracebackType
from typing import Any, Protocol

import zenoh

import schemas
from logger.runtime.clock import Clock
from logger.runtime.recorder import KeyCount, Observer, Recorder, RecorderNode
from processing import __version__
from processing.config import Config, as_plain, preset_text
from schemas import pb
from storage.mcap_io import CONFIG_ATTACHMENT, CONFIG_JSON_ATTACHMENT, McapWriter, WriterOptions
from storage.recording import SplitMcapSink, SplitPolicy, free_bytes


class SummaryLog(Observer, Protocol):
    """What a session drives of its pass-summary log (the agronomists' side
    provides it: :func:`logger.agronomy.feed.open_summary_log`): the recorder's
    observer hooks, the live pass events, its counts, and close."""

    publish: Callable[[pb.Event], None] | None

    @property
    def stats(self) -> Any: ...

    def close(self) -> None: ...


#: makes a session's summary log: (config, tractor id, options, recording metadata, background thread)
SummaryLogFactory = Callable[[Config, str, "RecordOptions", dict[str, str], bool], SummaryLog]


@dataclass
class RecordOptions:
    out_dir: Path
    split: SplitPolicy = field(default_factory=SplitPolicy)
    min_free_bytes: int = 1 << 30
    writer: WriterOptions = field(default_factory=WriterOptions)
    field_name: str = ""
    operator: str = ""
    capacity: int = 65536
    prefix: str = ""
    #: the summary database (path or SQLAlchemy URL); None: no pass summaries
    db: str | None = None
    cell_m: float = 5.0
    #: seconds standing still, implement raised, that end a pass (PassParams.gap_standstill_s)
    pass_break_s: float = 30.0
    #: join this recording session (a recorder restarted mid-session): its id, the file index after its files
    session_id: str = ""
    #: makes the pass log into ``db`` (the runtime does not import the agronomists' side: it is handed in)
    summary_log: SummaryLogFactory | None = None


@dataclass
class RecordSummary:
    files: list[Path]
    counts: dict[str, KeyCount]
    totals: KeyCount
    stop_reason: str
    error: str
    bytes_on_disk: int
    #: the summary database, passes and cells written to it, and what went wrong with it
    db: str = ""
    passes: int = 0
    cells: int = 0
    db_error: str = ""


def config_toml(config: Config) -> str:
    """The configuration's TOML as loaded (a preset's text when it came from one)."""
    if config.text:
        return config.text
    if config.source.startswith("preset:"):
        return preset_text(config.source.split(":", 1)[1])
    return ""


def recording_metadata(
    config: Config, tractor: str, options: RecordOptions, source: str, start_ns: int, extra: dict[str, str] | None
) -> dict[str, str]:
    """The ``tlog.recording`` metadata every file of a session carries."""
    return {
        "tractor": config.tractor.name,
        "tractor_id": tractor,
        "implement": config.implement.name,
        "field": options.field_name,
        "operator": options.operator,
        "tlog_version": __version__,
        "start_time_utc": _iso(start_ns),
        "start_ns": str(start_ns),
        "session_id": options.session_id or uuid.uuid4().hex,
        "config_identity": config.identity(),
        "config_source": config.source,
        "source": source,
        "tractor_profile": config.tractor.profile,
        "work_mode": config.control.work_mode,
        "set_depth_mm": f"{config.control.set_depth_mm:g}",
        "pass_break_s": f"{options.pass_break_s:g}",
        **(extra or {}),
    }


def open_sink(config: Config, tractor: str, options: RecordOptions) -> SplitMcapSink:
    """The session's split MCAP sink; every file gets the configuration attached."""
    toml_text = config_toml(config).encode()
    json_text = json.dumps(as_plain(config), indent=1, sort_keys=True).encode()

    def on_open(w: McapWriter, index: int, t_ns: int) -> None:
        w.attach(CONFIG_ATTACHMENT, "application/toml", toml_text, t_ns)
        w.attach(CONFIG_JSON_ATTACHMENT, "application/json", json_text, t_ns)

    writer = options.writer
    if writer.schema_for is None:  # every file embeds tlog's schemas, so any MCAP reader decodes it
        writer = dataclasses.replace(writer, schema_for=schemas.schema_for)
    prefix = options.prefix or f"tlog_{tractor}"
    return SplitMcapSink(
        options.out_dir,
        prefix,
        writer,
        options.split,
        options.min_free_bytes,
        on_open=on_open,
        first_index=next_index(options.out_dir, prefix) if options.session_id else 0,
    )


def next_index(out_dir: Path, prefix: str) -> int:
    """The file index after the highest of ``out_dir``'s ``<prefix>_<time>_<index>.mcap`` files (0 without)."""
    best = -1
    for p in Path(out_dir).glob(f"{prefix}_*_*.mcap"):
        tail = p.stem.rsplit("_", 1)[-1]
        if tail.isdigit():
            best = max(best, int(tail))
    return best + 1


def open_passlog(
    config: Config, tractor: str, options: RecordOptions, meta: dict[str, str], background: bool = True
) -> SummaryLog | None:
    """The session's pass log into ``options.db`` (None without a database)."""
    if not options.db:
        return None
    if options.summary_log is None:
        raise ValueError(
            f"RecordOptions.db is {options.db!r} but no summary_log makes its pass log "
            "(logger.agronomy.feed.open_summary_log)"
        )
    return options.summary_log(config, tractor, options, meta, background)


def passlog_summary(options: RecordOptions, passlog: SummaryLog | None, observer_error: str) -> dict[str, Any]:
    """The RecordSummary fields about the summary database."""
    if passlog is None:
        return {}
    st = passlog.stats
    err = observer_error or st.last_error
    if st.write_errors:
        err = f"{st.write_errors} summary write(s) failed: {st.last_error} (tlog reindex rebuilds them)"
    return {"db": options.db or "", "passes": st.passes, "cells": st.cells, "db_error": err}


class RecordSession:
    """Records ``tlog/<tractor>/**`` from ``session`` until stopped."""

    def __init__(
        self,
        session: zenoh.Session,
        config: Config,
        tractor: str,
        options: RecordOptions,
        clock: Clock,
        source: str,
        extra: dict[str, str] | None = None,
    ) -> None:
        self.config = config
        self.options = options
        self.clock = clock
        self.started_ns = clock.now_ns()
        meta = recording_metadata(config, tractor, options, source, self.started_ns, extra)
        self.sink = open_sink(config, tractor, options)
        self.passlog = open_passlog(config, tractor, options, meta)
        self.recorder = Recorder(tractor, self.sink, meta, self.passlog)
        self.sink.open(self.started_ns)
        if self.sink.stop_reason is not None:
            raise RuntimeError(self.sink.stop_reason)
        self.node = RecorderNode(session, self.recorder, clock, capacity=options.capacity)
        self._pass_pub: zenoh.Publisher | None = None
        if self.passlog is not None:
            from logger.runtime import bus
            from schemas import encode

            pub = session.declare_publisher(bus.event_key(tractor, "recorder"))
            self._pass_pub = pub
            self.passlog.publish = lambda e: pub.put(encode(e))
        self._summary: RecordSummary | None = None

    def start(self) -> RecordSession:
        self.node.start()
        return self

    @property
    def stopped(self) -> bool:
        """The recorder stopped by itself (free space, a write error)."""
        return self.node.stopped.is_set()

    def free_bytes(self) -> int:
        return free_bytes(self.options.out_dir)

    def bytes_on_disk(self) -> int:
        total = 0
        for p in self.sink.files:
            with contextlib.suppress(OSError):
                total += p.stat().st_size
        return total

    def stop(self) -> RecordSummary:
        """Let in-flight messages arrive, finish the file, sum up."""
        if self._summary is None:
            self.node.stop()
            if self.passlog is not None:
                self.passlog.publish = None  # the session's last pass ends after the bus has gone quiet
                self.passlog.close()
            if self._pass_pub is not None:
                with contextlib.suppress(Exception):
                    self._pass_pub.undeclare()
            rec = self.recorder
            self._summary = RecordSummary(
                list(self.sink.files),
                rec.counts(),
                rec.totals(),
                self.node.reason or self.sink.stop_reason or "",
                rec.error or "",
                self.bytes_on_disk(),
                **passlog_summary(self.options, self.passlog, rec.observer_error),
            )
        return self._summary

    def __enter__(self) -> RecordSession:
        return self.start()

    def __exit__(self, et: type[BaseException] | None, ev: BaseException | None, tb: TracebackType | None) -> None:
        self.stop()


def _iso(t_ns: int) -> str:
    s, ns = divmod(t_ns, 1_000_000_000)
    return time.strftime("%Y-%m-%dT%H:%M:%S", time.gmtime(s)) + f".{ns // 1_000_000:03d}Z"
