"""A field's work samples from its recordings: what the maps and exports are
made of, read from the MCAP files alone (the SQL summary is not needed).

For each derived state (the controller's outputs, 50 Hz) a sample holds:
draught, depth (the depth wheel's, corrected for pitch, where it reads; the
predicted depth IID where it does not), speed, pitch, fuel rate, whether any
fault was active, and the GNSS position, altitude, fix quality, HDOP and
satellites interpolated to its time (positions linearly, from fixes at most
1 s away; quality, HDOP and satellites from the last fix), and the axle
heights (their 10 ms block means, interpolated). Passes are the ones the
recorder finds (the same :class:`PassFeed` as ``tlog reindex``), and each
sample in one carries its pass number. Clocks as the feed has them: the
controller's sample clock and the GNSS clock each shifted onto the
recording's by the offset of their first message.
"""

from __future__ import annotations

import json
import os
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from logger.agronomy.feed import PassFeed, params_for
from processing.config import Config, config_from_plain
from processing.maps import WorkSamples
from processing.passes import PassResult
from schemas import pb
from storage.mcap_io import CONFIG_JSON_ATTACHMENT, META_RECORDING
from storage.mcap_scan import NotMcapError, ScanReport, scan_raw


@dataclass
class RecordedField:
    """The samples of one or more recordings, and what was found on the way."""

    samples: WorkSamples
    passes: list[PassResult]
    config: Config | None
    metadata: dict[str, str]
    warnings: list[str] = field(default_factory=list)


class _Collect:
    def __init__(self) -> None:
        self.d: list[tuple[float, ...]] = []
        self.g: list[tuple[float, ...]] = []
        self.a: list[tuple[float, float, float]] = []
        self.ctl_off: int | None = None
        self.gnss_off: int | None = None


def _order(paths: Sequence[str | os.PathLike[str]]) -> list[tuple[str, dict[str, str], ScanReport]]:
    """The files with their metadata, in session and file order."""
    out = []
    for p in paths:
        rep = ScanReport(os.fspath(p))
        it = scan_raw(p, rep, lambda _ch: False)
        try:
            next(it, None)
        finally:
            it.close()
        meta: dict[str, str] = {}
        for m in rep.metadata:
            if m.name == META_RECORDING:
                meta = dict(m.metadata)
        out.append((os.fspath(p), meta, rep))
    out.sort(key=lambda x: (x[1].get("session_id", x[0]), int(x[1].get("file_index", "0") or 0)))
    return out


class _Reader:
    """Reads a field's files in order: a new session starts a new feed (and its own clock offsets)."""

    def __init__(self, cell_m: float) -> None:
        self.cell_m = cell_m
        self.config: Config | None = None
        self.meta: dict[str, str] = {}
        self.warnings: list[str] = []
        self.passes: list[PassResult] = []
        self.windows: list[tuple[int, int, int]] = []
        self.col = _Collect()
        self.feed: PassFeed | None = None
        self.session: str | None = None
        self.base = 0  #: pass numbers of earlier sessions come first

    def _took(self, got: list[PassResult]) -> None:
        self.passes.extend(got)
        self.windows.extend((self.base + r.summary.number, r.summary.t_start_ns, r.summary.t_end_ns) for r in got)

    def end_session(self) -> None:
        if self.feed is not None:
            self._took(self.feed.finish())
            self.base = max([w[0] for w in self.windows], default=0)
        self.feed = None
        self.col.ctl_off = self.col.gnss_off = None

    def _make_feed(self, rep: ScanReport, fmeta: dict[str, str], topic: str) -> PassFeed:
        for a in rep.attachments:
            if a.name == CONFIG_JSON_ATTACHMENT and self.config is None:
                try:
                    self.config = config_from_plain(json.loads(a.data))
                except Exception as exc:
                    self.warnings.append(f"{rep.path}: its configuration cannot be read ({exc}); preset values used")
        self.meta = self.meta or dict(fmeta)
        tractor = fmeta.get("tractor_id", "") or (topic.split("/")[1] if topic.startswith("tlog/") else "")
        blocks = {n: c.block_samples for n, c in self.config.chains.items()} if self.config is not None else {}
        return PassFeed(tractor, params_for(self.config, self.cell_m), blocks)

    def read(self, path: str, fmeta: dict[str, str]) -> None:
        session = fmeta.get("session_id", path)
        if session != self.session:
            self.end_session()
            self.session = session
        rep = ScanReport(path)
        routes: dict[int, tuple[str, Any, bool]] = {}

        def keep(ch: Any) -> bool:
            if self.feed is None:
                self.feed = self._make_feed(rep, fmeta, ch.topic)
            if not self.feed.wants(ch.topic):
                return False
            routes[ch.id] = (ch.topic, *self.feed.route(ch.topic))
            return True

        try:
            for cid, seq, lt, _pt, data in scan_raw(path, rep, keep):
                rt = routes.get(cid)
                feed = self.feed
                if rt is None or feed is None:
                    continue
                r = feed.raw(rt, seq, lt, data, self.warnings, str(path))
                if r is None:
                    continue
                msg, got = r
                if got:
                    self._took(got)
                _take(self.col, feed, rt[0], msg, lt)
        except NotMcapError as exc:
            self.warnings.append(f"{path}: {exc}; skipped")
        if rep.stopped:
            self.warnings.append(f"{path}: {rep.stopped}; everything before it was read")


def read_recordings(paths: Sequence[str | os.PathLike[str]], cell_m: float = 5.0) -> RecordedField:
    """The work samples of the recordings ``paths`` (one field; several sessions are read one after another)."""
    files = []
    warnings: list[str] = []
    for p in paths:
        try:
            files.extend(_order([p]))
        except (NotMcapError, OSError) as exc:
            warnings.append(f"{p}: {exc}; skipped")
    files.sort(key=lambda x: (x[1].get("session_id", x[0]), int(x[1].get("file_index", "0") or 0)))
    if not files:
        raise NotMcapError("no recording could be read: " + "; ".join(warnings))
    r = _Reader(cell_m)
    r.warnings = warnings
    for path, fmeta, _rep in files:
        r.read(path, fmeta)
    r.end_session()
    if not r.col.d:
        r.warnings.append("no derived state (the controller's outputs) in the recordings: nothing to map")
    return RecordedField(_samples(r.col, r.windows), r.passes, r.config, r.meta, r.warnings)


def _take(col: _Collect, feed: PassFeed, topic: str, msg: object, log_ns: int) -> None:
    if topic == feed.derived_key:
        m: pb.DerivedState = msg  # type: ignore[assignment]
        if col.ctl_off is None:
            col.ctl_off = log_ns - m.t_ns
        col.d.append(
            (m.t_ns + col.ctl_off, m.fx_kn, m.aid_mm, m.iid_mm, m.speed_m_s, m.pitch_deg, m.fuel_l_h,
             1.0 if len(m.active_faults) else 0.0, 1.0 if any("AID" in f for f in m.active_faults) else 0.0)
        )  # fmt: skip
    elif topic == feed.gnss_key:
        g: pb.GnssFix = msg  # type: ignore[assignment]
        if col.gnss_off is None:
            col.gnss_off = log_ns - g.header.t0_ns
        t = g.header.t0_ns + col.gnss_off
        col.g.append((t, g.lat_deg, g.lon_deg, g.alt_m, g.fix_quality, g.hdop, g.satellites))
    elif topic == feed.pots_key:
        p: pb.Potentiometers = msg  # type: ignore[assignment]
        if col.ctl_off is None:
            col.ctl_off = log_ns - p.header.t0_ns
        f, r = p.front_axle_height.value, p.rear_axle_height.value
        if len(f) and len(f) == len(r):
            mid = p.header.t0_ns + col.ctl_off + p.header.period_ns * (len(f) - 1) // 2
            col.a.append((float(mid), float(np.mean(f)), float(np.mean(r))))


def _samples(col: _Collect, windows: list[tuple[int, int, int]]) -> WorkSamples:
    d = np.asarray(col.d, dtype=np.float64).reshape(-1, 9)
    t = d[:, 0].astype(np.int64)
    n = t.size
    pid = np.full(n, -1, dtype=np.int64)
    for number, t0, t1 in windows:
        pid[(t >= t0) & (t <= t1)] = number
    g = np.asarray(col.g, dtype=np.float64).reshape(-1, 7)
    g = g[np.argsort(g[:, 0], kind="stable")] if g.size else g
    fixed = g[g[:, 4] > 0] if g.size else g
    lat = lon = alt = np.full(n, np.nan)
    q = np.zeros(n, dtype=np.int64)
    hdop = np.full(n, np.nan)
    sats = np.zeros(n, dtype=np.int64)
    if fixed.shape[0] >= 2:
        tf = fixed[:, 0]
        near = np.minimum(np.abs(t - tf[np.clip(np.searchsorted(tf, t) - 1, 0, tf.size - 1)]),
                          np.abs(t - tf[np.clip(np.searchsorted(tf, t), 0, tf.size - 1)]))  # fmt: skip
        ok = near <= 1e9
        lat = np.where(ok, np.interp(t, tf, fixed[:, 1]), np.nan)
        lon = np.where(ok, np.interp(t, tf, fixed[:, 2]), np.nan)
        alt = np.where(ok, np.interp(t, tf, fixed[:, 3]), np.nan)
    if g.shape[0]:
        k = np.searchsorted(g[:, 0], t, side="right") - 1
        has = k >= 0
        kk = np.clip(k, 0, g.shape[0] - 1)
        q = np.where(has, g[kk, 4], 0).astype(np.int64)
        hdop = np.where(has, g[kk, 5], np.nan)
        sats = np.where(has, g[kk, 6], 0).astype(np.int64)
        q = np.where(np.isfinite(lat), q, 0)
    a = np.asarray(col.a, dtype=np.float64).reshape(-1, 3)
    a = a[np.argsort(a[:, 0], kind="stable")] if a.size else a
    fah = np.interp(t, a[:, 0], a[:, 1]) if a.shape[0] else np.full(n, np.nan)
    rah = np.interp(t, a[:, 0], a[:, 2]) if a.shape[0] else np.full(n, np.nan)
    aid, iid = d[:, 2], d[:, 3]
    wheel = np.isfinite(aid) & (d[:, 8] == 0)
    return WorkSamples(
        t_ns=t,
        pass_id=pid,
        lat_deg=lat,
        lon_deg=lon,
        alt_m=alt,
        fix_quality=q,
        speed_m_s=d[:, 4],
        draught_kn=d[:, 1],
        depth_mm=np.where(wheel, aid, iid),
        depth_from_wheel=wheel,
        iid_mm=iid,
        aid_mm=np.where(wheel, aid, np.nan),
        faulted=d[:, 7] > 0,
        pitch_deg=d[:, 5],
        fah_mm=fah,
        rah_mm=rah,
        fuel_l_h=d[:, 6],
        hdop=hdop,
        satellites=sats,
    )


def recording_files(paths: Sequence[str | os.PathLike[str]]) -> list[Path]:
    """MCAP files named, and those inside folders named (sorted)."""
    out: list[Path] = []
    for p in paths:
        pp = Path(p)
        out.extend(sorted(pp.rglob("*.mcap")) if pp.is_dir() else [pp])
    return out
