"""Passes from recorded messages: the feed that turns tlog messages into
:class:`processing.passes.PassTracker` inputs, and the live pass log the
recorder drives. ``tlog reindex``'s rebuild from MCAP files
(:mod:`logger.agronomy.reindex`) feeds the same messages in the same order
(file order is the recorder's arrival order), so both write the same rows.

Times: the tracker works on the controller's sample clock shifted onto the
recording's (UTC) clock by a fixed offset per clock, taken from the first
message of that clock in the session (log time minus sample time): the
potentiometer chain, derived state and events share the controller's clock;
GNSS has its own. Lost samples are placed at the log time of the message
after the gap.
"""

from __future__ import annotations

import logging
import os
import queue
import threading
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from sqlalchemy import Engine

import schemas
from logger.runtime import bus
from logger.runtime.record import RecordOptions
from processing.config import Config
from processing.controller.estimator import Learnt, config_with_learnt
from processing.passes import DERIVED_FIELDS, PassParams, PassResult, PassTracker
from processing.rolling import RadiusState, confidence_of, start_rel_std
from schemas import pb
from storage import summary_db as db

log = logging.getLogger("tlog.passes")

_EV_FAULT = pb.FAULT_RAISED
_DERIVED_ATTRS = DERIVED_FIELDS


def _derived_value(msg: Any, name: str) -> float:
    """One DERIVED_FIELDS value of a DerivedState (``aid_faulted``: an AID fault active)."""
    if name == "aid_faulted":
        return 1.0 if any("AID" in f for f in msg.active_faults) else 0.0
    return float(getattr(msg, name))


def params_for(
    config: Config | None,
    cell_m: float = 5.0,
    reference_depth_mm: float = 400.0,
    pass_break_s: float = PassParams.gap_standstill_s,
) -> PassParams:
    """Pass parameters for a recording's configuration (its implement's width, the antenna-to-tine lever arm)."""
    if config is None:
        return PassParams(cell_m=cell_m, reference_depth_mm=reference_depth_mm, gap_standstill_s=pass_break_s)
    imp = config.implement
    return PassParams(
        width_m=imp.width_m,
        cell_m=cell_m,
        reference_depth_mm=reference_depth_mm,
        tine_behind_m=imp.tine_behind_antenna_m,
        tine_right_m=imp.tine_right_of_antenna_m,
        gap_standstill_s=pass_break_s,
        tine_compliance_mm_kn=float(getattr(imp, "tine_compliance_mm_kn", PassParams.tine_compliance_mm_kn)),
    )


def pass_break_of(meta: dict[str, str]) -> float:
    """The standing time that ended a recording's passes (its ``pass_break_s`` metadata; the default without)."""
    try:
        v = float(meta.get("pass_break_s", ""))
    except ValueError:
        return PassParams.gap_standstill_s
    return v if v > 0 else PassParams.gap_standstill_s


class PassFeed:
    """tlog messages in, completed passes out (see the module docstring)."""

    def __init__(self, tractor: str, params: PassParams, block_samples: dict[str, int] | None = None) -> None:
        self.tractor = tractor
        self.tracker = PassTracker(params)
        self.derived_key = bus.derived_key(tractor)
        self.gnss_key = bus.chain_key(tractor, "gnss")
        self.pots_key = bus.chain_key(tractor, "pots")
        self._event_prefix = f"tlog/{tractor}/event/"
        self._chain_prefix = f"tlog/{tractor}/"
        self._block = dict(block_samples or {})
        self._ctl_off: int | None = None
        self._gnss_off: int | None = None
        self._seq: dict[str, int] = {}

    def wants(self, key: str) -> bool:
        """Whether messages on ``key`` matter to passes (decoded or sequence-checked)."""
        return key == self.derived_key or key.startswith(self._event_prefix) or self._chain(key) is not None

    def _chain(self, key: str) -> str | None:
        if not key.startswith(self._chain_prefix) or not key.endswith("/" + bus.CHAIN_DATA):
            return None
        name = key[len(self._chain_prefix) : -len(bus.CHAIN_DATA) - 1]
        return name if name in schemas.CHAIN_TYPES else None

    def route(self, key: str) -> tuple[type[Any] | None, bool]:
        """For a key it wants: the type to decode (None: the sequence number is
        enough) and whether its sequence numbers count lost samples (the chains')."""
        cls = self.decode_needed(key)
        return cls, cls is None or (key != self.derived_key and not key.startswith(self._event_prefix))

    def decode_needed(self, key: str) -> type[Any] | None:
        """The message type to decode for ``key`` (None: the sequence number is enough)."""
        if key == self.derived_key:
            return pb.DerivedState
        if key == self.gnss_key:
            return pb.GnssFix
        if key == self.pots_key:
            return pb.Potentiometers
        if key.startswith(self._event_prefix):
            return pb.Event
        return None

    def sequence(self, key: str, seq: int, log_ns: int) -> None:
        """A chain message's sequence number: a gap is lost samples."""
        prev = self._seq.get(key)
        self._seq[key] = seq if prev is None else max(prev, seq)
        if prev is not None and seq > prev + 1:
            chain = self._chain(key) or ""
            self.tracker.missing(log_ns, (seq - prev - 1) * self._block.get(chain, 1))

    def raw(
        self, route: tuple[str, Any, bool], seq: int, log_ns: int, data: bytes, warnings: list[str], where: str
    ) -> tuple[Any, list[PassResult]] | None:
        """One raw MCAP message on a ``route`` (topic, message class or None, whether its
        sequence counts): its sequence noted, decoded and taken; (message, passes ended),
        or None when it is not decoded. A message that does not parse is a line in
        ``warnings``, after ``where`` (the file)."""
        topic, cls, counts = route
        if counts:
            self.sequence(topic, seq, log_ns)
        if cls is None:
            return None
        try:
            msg = cls.FromString(data)
        except Exception as exc:
            warnings.append(f"{where}: a {cls.__name__} on {topic} does not parse ({exc}); skipped")
            return None
        return msg, self.message(topic, msg, log_ns)

    def message(self, key: str, msg: Any, log_ns: int) -> list[PassResult]:
        """One decoded message (of the type :meth:`decode_needed` names)."""
        tr = self.tracker
        if key == self.derived_key:
            if self._ctl_off is None:
                self._ctl_off = log_ns - msg.t_ns
            vals = tuple(_derived_value(msg, a) for a in _DERIVED_ATTRS)
            return tr.derived(msg.t_ns + self._ctl_off, vals, msg.work_mode)
        if key == self.pots_key:
            h = msg.header
            if self._ctl_off is None:
                self._ctl_off = log_ns - h.t0_ns
            tr.axle(
                h.t0_ns + self._ctl_off,
                h.period_ns,
                list(msg.front_axle_height.value),
                list(msg.rear_axle_height.value),
            )
        elif key == self.gnss_key:
            h = msg.header
            if self._gnss_off is None:
                self._gnss_off = log_ns - h.t0_ns
            tr.gnss(h.t0_ns + self._gnss_off, msg.lat_deg, msg.lon_deg, msg.alt_m, msg.fix_quality)
        elif key.startswith(self._event_prefix) and msg.kind == _EV_FAULT:
            off = self._ctl_off if self._ctl_off is not None else log_ns - msg.t_ns
            tr.fault(msg.t_ns + off, msg.channel)
        return []

    def finish(self) -> list[PassResult]:
        return self.tracker.finish()


@dataclass
class FileSpan:
    info: db.RecordingInfo
    first_log_ns: int | None = None


def recording_info(path: str | os.PathLike[str], meta: dict[str, str], index: int) -> db.RecordingInfo:
    return db.RecordingInfo(
        path=str(Path(path).resolve()),
        session_id=meta.get("session_id", "") or f"file:{Path(path).resolve()}",
        file_index=int(meta.get("file_index", index) or index),
        tractor=meta.get("tractor_id", ""),
        implement=meta.get("implement", ""),
        operator=meta.get("operator", ""),
        field=meta.get("field", ""),
        source=meta.get("source", ""),
        config_identity=meta.get("config_identity", ""),
    )


def start_file(spans: Sequence[FileSpan], t_ns: int) -> db.RecordingInfo:
    """The file a moment belongs to: the last one whose first message is not after it."""
    best = spans[0]
    for s in spans:
        if s.first_log_ns is not None and s.first_log_ns <= t_ns:
            best = s
    return best.info


# --- live ----------------------------------------------------------------------


@dataclass
class PassLogStats:
    passes: int = 0
    cells: int = 0
    write_errors: int = 0
    last_error: str = ""


class PassLog:
    """The recorder's pass log: fed every message the recorder wrote
    (``observe``), it writes each pass and its cells in one transaction when
    the pass ends, on a thread of its own (a slow database never holds up the
    recording; the queue is bounded and a full one waits). A database error is
    logged and counted: the rows can always be rebuilt with ``tlog reindex``."""

    def __init__(
        self,
        engine: Engine,
        tractor: str,
        params: PassParams,
        metadata: dict[str, str],
        block_samples: dict[str, int] | None = None,
        background: bool = True,
        on_pass: Callable[[PassResult], None] | None = None,
    ) -> None:
        self.engine = engine
        self.tractor = tractor
        #: publishes the pass events live (set by the recording session); None: no events
        self.publish: Callable[[pb.Event], None] | None = None
        self._event_seq = 0
        self.feed = PassFeed(tractor, params, block_samples)
        self._routes: dict[str, tuple[type[Any] | None, bool]] = {}
        self.metadata = dict(metadata)
        self.on_pass = on_pass
        self.stats = PassLogStats()
        self._controller_events = f"tlog/{tractor}/event/controller"
        self._radius_started = False
        #: the rolling radius slip uses now (None before the first message)
        self.radius: RadiusState | None = None
        #: the depth estimator's compliance and climb lag, as last recorded
        self.compliance: Learnt | None = None
        self._spans: list[FileSpan] = []
        self._q: queue.Queue[Callable[[], None] | None] = queue.Queue(maxsize=256)
        self._thread: threading.Thread | None = None
        if background:
            self._thread = threading.Thread(target=self._run, name="tlog-passes", daemon=True)
            self._thread.start()

    # the recorder's hooks (its thread) ---------------------------------------

    def wants(self, key: str) -> bool:
        return self.feed.wants(key)

    def file_opened(self, path: str, index: int) -> None:
        self._prune_spans()
        self._spans.append(FileSpan(recording_info(path, {**self.metadata, "file_index": str(index)}, index)))

    def _prune_spans(self) -> None:
        """Forget the files no pass can start in any more (before the oldest derived row the tracker keeps):
        a day of split files does not grow the list."""
        b = self.feed.tracker.b
        if not len(b):
            return
        oldest = int(b.t[0])
        keep = 0
        for i, s in enumerate(self._spans):
            if s.first_log_ns is not None and s.first_log_ns <= oldest:
                keep = i  # the file holding the oldest row: start_file never picks one before it
        del self._spans[:keep]

    def file_closed(self, start_ns: int | None, end_ns: int | None) -> None:
        if not self._spans:
            return
        s = self._spans[-1]
        s.info = db.RecordingInfo(**{**s.info.__dict__, "start_ns": start_ns, "end_ns": end_ns})
        info = s.info
        self._submit(lambda: self._write_files([info]))

    def observe(self, key: str, msg: Any, payload: bytes, log_ns: int, seq: int) -> None:
        """One message the recorder wrote (``msg`` decoded, or None for undecoded keys)."""
        if self._spans and self._spans[-1].first_log_ns is None:
            self._spans[-1].first_log_ns = log_ns
        if not self._radius_started:
            self._radius_started = True
            start = RadiusState.parse(self.metadata.get("rolling_radius", ""), log_ns)
            if start is not None:
                self._radius(start)
            learnt = Learnt.parse(self.metadata.get("tine_compliance", ""), log_ns)
            if learnt is not None:
                self._compliance(learnt)
        if key == self._controller_events:
            ev = msg if msg is not None else pb.Event.FromString(payload)
            if ev.channel == "rolling_radius":
                st = RadiusState.parse(ev.text, log_ns)  # on the recorder's clock, the passes' own
                if st is not None:
                    self._radius(st)
            elif ev.channel == "tine_compliance":
                learnt = Learnt.parse(ev.text, log_ns)
                if learnt is not None:
                    self._compliance(learnt)
        f = self.feed
        rt = self._routes.get(key)
        if rt is None:
            rt = self._routes[key] = f.route(key)
        cls, counts_seq = rt
        if counts_seq:
            f.sequence(key, seq, log_ns)
        if cls is None:
            return
        if msg is None:
            msg = cls.FromString(payload)
        results = f.message(key, msg, log_ns)
        started = f.tracker.started
        if started:
            for number, t in started:
                self._event(pb.PASS_STARTED, t, number, f"pass {number}: implement in work")
            started.clear()
        for r in results:
            self._pass(r)

    def _radius(self, st: RadiusState) -> None:
        """A change of the rolling radius slip uses, into the database (its own transaction)."""
        row = db.RadiusRow(self.tractor, self.metadata.get("session_id", ""), st.t_ns, st.basis, st.rear_mm,
                           st.front_mm, st.headlands, st.rel_std, st.confidence, st.ground_speed)  # fmt: skip
        self.radius = st

        def job() -> None:
            with db.transaction(self.engine) as conn:
                db.write_radius(conn, row)

        self._submit(job)

    def _compliance(self, st: Learnt) -> None:
        """The depth estimator's compliance and lag (at the start, and learnt), into the database."""
        row = db.ComplianceRow(self.tractor, self.metadata.get("implement", ""), self.metadata.get("session_id", ""),
                               st.t_ns, st.basis, st.compliance_mm_kn, st.compliance_sd_mm_kn, st.lag_s, st.lag_sd_s,
                               st.taught_s)  # fmt: skip
        self.compliance = st

        def job() -> None:
            with db.transaction(self.engine) as conn:
                db.write_compliance(conn, row)

        self._submit(job)

    def _event(self, kind: int, t_ns: int, number: int, text: str) -> None:
        if self.publish is None:
            return
        e = pb.Event(tractor=self.tractor, seq=self._event_seq, t_ns=t_ns, kind=kind, pass_id=number, text=text)  # type: ignore[arg-type]
        self._event_seq += 1
        publish = self.publish
        # from the writer thread: the recorder's own thread must never wait on the bus it drains

        def job() -> None:
            try:
                publish(e)
            except Exception as exc:  # the bus going away at the end of a session
                log.debug("pass event not published: %s", exc)

        self._submit(job)

    def _pass(self, r: PassResult) -> None:
        s = r.summary
        self._event(
            pb.PASS_ENDED,
            s.t_end_ns,
            s.number,
            f"pass {s.number}: {s.distance_m:.0f} m, {s.area_ha:.3f} ha, {s.fx_kn_mean:.1f} kN, "
            f"{s.aid_mm_mean if s.aid_mm_mean == s.aid_mm_mean else s.iid_mm_mean:.0f} mm ({s.ended_by})",
        )
        if not self._spans:
            return
        start = start_file(self._spans, r.summary.t_start_ns)
        end = self._spans[-1].info
        if self.on_pass is not None:
            self.on_pass(r)
        self._submit(lambda: self._write_pass(start, end, r))

    def close(self) -> None:
        """The session ended: a pass still open ends here; wait for the writes."""
        for r in self.feed.finish():
            self._pass(r)
        if self._thread is not None:
            self._q.put(None)
            self._thread.join(60)
            self._thread = None

    # the writer ---------------------------------------------------------------

    def _submit(self, job: Callable[[], None]) -> None:
        if self._thread is None:
            self._do(job)
        else:
            self._q.put(job)

    def _run(self) -> None:
        while True:
            job = self._q.get()
            if job is None:
                return
            self._do(job)

    def _do(self, job: Callable[[], None]) -> None:
        try:
            job()
        except Exception as exc:
            self.stats.write_errors += 1
            self.stats.last_error = f"summary database: {exc}"
            log.error("cannot write to the summary database (tlog reindex rebuilds it): %s", exc)

    def _write_files(self, infos: list[db.RecordingInfo]) -> None:
        with db.transaction(self.engine) as conn:
            db.record_files(conn, infos)

    def _write_pass(self, start: db.RecordingInfo, end: db.RecordingInfo, r: PassResult) -> None:
        with db.transaction(self.engine) as conn:
            db.write_pass(conn, start, end, r, db.UpsertCounts())
        self.stats.passes += 1
        self.stats.cells += len(r.cells)


def open_summary_log(
    config: Config, tractor: str, options: RecordOptions, meta: dict[str, str], background: bool = True
) -> PassLog:
    """A recording session's pass log into ``options.db`` (``RecordOptions.summary_log``)."""
    from storage.summary_db import open_db

    assert options.db, "a summary log needs RecordOptions.db"
    return PassLog(
        open_db(options.db),
        tractor,
        params_for(config, options.cell_m, pass_break_s=options.pass_break_s),
        meta,
        {n: c.block_samples for n, c in config.chains.items()},
        background=background,
    )


def start_radius(
    config: Config, db_path: str | None, tractor: str, migrate: bool = True
) -> tuple[Config, RadiusState]:
    """The configuration a recording starts from, with the tractor's latest
    stored rolling-radius calibration in place of the configured radii (when
    the database holds one and the configuration calibrates), and that start
    (its ``text()`` goes into the recording's metadata as ``rolling_radius``).
    ``migrate`` False (the controller node beside the recorder, which makes
    and upgrades the database): the database is only read, a SQLite file
    that does not exist yet is not made."""
    import dataclasses

    from storage.summary_db import db_url, latest_calibrated_radius, make_engine, open_db

    t = config.tractor
    configured = RadiusState(t.rear_static_radius_mm, t.front_static_radius_mm, "configured")
    if not db_path or not t.rolling_radius_calibration:
        return config, configured
    url = db_url(db_path)
    if not migrate and url.startswith("sqlite:///") and not Path(url[len("sqlite:///") :]).exists():
        return config, configured
    try:
        row = latest_calibrated_radius(open_db(db_path) if migrate else make_engine(db_path), tractor)
    except Exception as exc:  # the recording goes on from the configured radius; the pass log reports the database
        log.warning("no stored rolling radius read from %s: %s", db_path, exc)
        return config, configured
    if row is None:
        return config, configured
    # the stored radii with their error (and the drift since) weigh against this run's headlands
    # (processing.rolling.blend)
    prior = start_rel_std(row.rel_std)
    tr = dataclasses.replace(t, rear_static_radius_mm=row.rear_mm, front_static_radius_mm=row.front_mm,
                             rolling_radius_rel_std=prior)  # fmt: skip
    st = RadiusState(row.rear_mm, row.front_mm, "stored", row.headlands, prior, confidence_of(prior), row.ground_speed)
    return dataclasses.replace(config, tractor=tr), st


def start_compliance(
    config: Config, db_path: str | None, tractor: str, migrate: bool = True
) -> tuple[Config, Learnt]:
    """The configuration a recording starts from, with the depth estimator's
    compliance and climb lag learnt beside a trusted depth wheel for this
    tractor and implement (the summary database's latest) in place of the
    configured ones, where the database holds one; and that start (its
    ``text()`` goes into the recording's metadata as ``tine_compliance``).
    ``migrate`` False: only read, as in ``start_radius``."""
    from storage.summary_db import db_url, latest_learnt_compliance, make_engine, open_db

    i = config.implement
    configured = Learnt(i.pin_compliance_mm_kn, i.pin_compliance_sd_mm_kn, i.tine_lag_s, i.tine_lag_sd_s, "configured")
    if not db_path:
        return config, configured
    url = db_url(db_path)
    if not migrate and url.startswith("sqlite:///") and not Path(url[len("sqlite:///") :]).exists():
        return config, configured
    try:
        row = latest_learnt_compliance(open_db(db_path) if migrate else make_engine(db_path), tractor, i.name)
    except Exception as exc:  # the recording goes on from the configured compliance; the pass log reports the database
        log.warning("no stored tine compliance read from %s: %s", db_path, exc)
        return config, configured
    if row is None:
        return config, configured
    st = Learnt(row.compliance_mm_kn, row.compliance_sd_mm_kn, row.lag_s, row.lag_sd_s, "stored", row.taught_s)
    cfg = config_with_learnt(config, st)
    ci = cfg.implement
    held = Learnt(ci.pin_compliance_mm_kn, ci.pin_compliance_sd_mm_kn, ci.tine_lag_s, ci.tine_lag_sd_s, "stored",
                  row.taught_s)  # fmt: skip
    if held != st:
        log.warning("the stored tine compliance %s is outside [implement]'s ranges: starting from %s",
                    st.text(), held.text())  # fmt: skip
    return cfg, held
