"""Ground speed from the best source, and the driven wheels' rolling radii
calibrated at zero slip on the headlands. Pure: arrays in, estimates out.

Ground speed, one rule (``best_ground_speed``): slip's ground speed is, in
this order, the first that is present and valid at the sample:

1. a ground-based sensor: the tractor's own ISOBUS ground-based speed
   (radar or ground-speed wheel, PGN 65096) where the tractor sends it, else
   tlog's radar or ground-speed wheel (``SOG``), unflagged: it sees the
   ground itself at the wheels' rate;
2. GNSS Doppler speed (RMC/VTG) with a fix (quality 1-5) no older than
   ``GNSS_FRESH_NS``: unbiased over the ground, but 10 Hz and the antenna's;
3. none: slip is not known (NaN).

Rolling radius: slip's zero is that of the surface itself (ASABE S296: a
wheel rolling with no drawbar pull). With the implement raised, at steady
speed and travelling straight (the headlands), a driven wheel's rolling
radius is its distance over its angle, r = Σ v / Σ ω; referred to the
static load by the configured tyre model (r_static = r + factor dZ / k), it
is the configured static radius's measured replacement."""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from processing._num import FloatArray

GNSS_FRESH_NS = 500_000_000
SOURCES = ("isobus", "ground", "gnss", "none")


def best_ground_speed(
    isobus_m_s: FloatArray, sog_m_s: FloatArray, gnss_m_s: FloatArray, gnss_ok: np.ndarray
) -> tuple[FloatArray, np.ndarray]:
    """(ground speed m/s, the index in ``SOURCES`` of its source) per sample by
    the module's rule; NaN marks a source absent or flagged."""
    iso, sog, gn = (np.asarray(a, dtype=np.float64) for a in (isobus_m_s, sog_m_s, gnss_m_s))
    ok_g = np.asarray(gnss_ok, dtype=bool) & np.isfinite(gn)
    src = np.where(np.isfinite(iso), 0, np.where(np.isfinite(sog), 1, np.where(ok_g, 2, 3)))
    v = np.where(src == 0, iso, np.where(src == 1, sog, np.where(src == 2, gn, np.nan)))
    return v, src


@dataclass(frozen=True)
class RadiusEstimate:
    """A wheel's rolling radius at static load (mm), as estimated at zero slip."""

    radius_mm: float
    #: relative standard error of the radius (a fraction); inf with one headland
    rel_std: float
    headlands: int
    distance_m: float
    t_ns: int
    source: str

    @property
    def confidence(self) -> float:
        """0-1: how far to trust it (1 - 100 x relative error, 0 below three headlands' worth)."""
        return confidence_of(self.rel_std)


@dataclass
class RadiusCalibration:
    """Zero-slip rolling radius of one axle's driven wheels from the headlands.

    ``feed`` takes the encoders' samples (M/T speeds over their window of
    ``window_ns``) with the implement's state; a sample counts where its whole
    window was raised, straight and steady. Each headland (a run of counted
    samples of at least ``min_run_ns``) gives one radius, Σ v / Σ ω over it,
    referred to static load; the estimate is their distance-weighted mean."""

    configured_mm: float
    rolling_factor: float
    axle_stiffness_kn_mm: float
    window_ns: int = 2_000_000_000
    min_run_ns: int = 1_000_000_000
    min_speed_m_s: float = 0.6
    steady: float = 0.02  #: largest relative departure of the speed from its window's mean
    straight: float = 0.01  #: largest relative difference of the axle's two wheels (a turn)
    max_turn_deg_s: float = 2.0
    runs: list[tuple[float, float, float, int]] = field(default_factory=list)  #: (Σ v dt, Σ ω dt, Σ dZ, n)
    _run: list[float] = field(default_factory=lambda: [0.0, 0.0, 0.0, 0.0])
    _run_t0: int = -1
    _last_t: int = -1
    _bad_until: int = -1
    _win: list[tuple[int, float]] = field(default_factory=list)
    t_ns: int = 0
    source: str = "none"

    def feed(
        self,
        t_ns: np.ndarray,
        omega_1: FloatArray,
        omega_2: FloatArray,
        speed_m_s: FloatArray,
        source: np.ndarray,
        raised: np.ndarray,
        dz_kn: FloatArray,
        turn_deg_s: FloatArray | None = None,
    ) -> None:
        """Samples of the axle's two wheels (rad/s), ground speed (m/s) and its
        source, whether the implement is raised, the axle's load change (kN)."""
        w = 0.5 * (np.asarray(omega_1) + np.asarray(omega_2))
        v = np.asarray(speed_m_s, dtype=np.float64)
        with np.errstate(divide="ignore", invalid="ignore"):
            diff = np.abs(np.asarray(omega_1) - np.asarray(omega_2)) / w
        good = np.asarray(raised, dtype=bool) & np.isfinite(v) & np.isfinite(w) & (v > self.min_speed_m_s)
        good &= diff < self.straight
        if turn_deg_s is not None:
            good &= np.abs(np.asarray(turn_deg_s)) < self.max_turn_deg_s
        # steady: the speed near its mean over the M/T window (a second's running mean stands in)
        k = max(1, t_ns.size and round(1e9 / max(float(np.median(np.diff(t_ns))) if t_ns.size > 1 else 1e6, 1.0)))
        vm = _running_mean(v, k)
        with np.errstate(invalid="ignore"):
            good &= np.abs(v / vm - 1.0) < self.steady
        self._count(np.asarray(t_ns, dtype=np.int64), good, v, w, np.asarray(dz_kn, dtype=np.float64),
                    np.asarray(source))  # fmt: skip
        self.t_ns = int(t_ns[-1]) if t_ns.size else self.t_ns

    def _count(self, t: np.ndarray, good: np.ndarray, v: FloatArray, w: FloatArray, dz: FloatArray,
               src: np.ndarray) -> None:  # fmt: skip
        """The samples into the headland runs, in order: a sample not ``good``
        closes the open run and spoils the M/T windows reaching back over it
        (``window_ns``); a good one after that adds to the run. Whole stretches
        at a time (``np.cumsum`` adds in order, as one sample at a time would:
        the same sums to the bit)."""
        bad = ~np.asarray(good, dtype=bool)
        n = t.size
        if not n:
            return
        idx = np.arange(n)
        last_bad = np.maximum.accumulate(np.where(bad, idx, -1))
        bad_until = np.where(last_bad >= 0, t[np.maximum(last_bad, 0)] + self.window_ns, self._bad_until)
        counted = ~bad & (t >= bad_until)
        seg = np.cumsum(bad)  # bad samples up to each sample: a run lies within one segment
        n_bad = int(seg[-1])
        run_seg = 0 if self._run_t0 >= 0 else -1  # an open run goes on in the first segment
        ks = np.flatnonzero(counted)
        if ks.size:
            cuts = np.flatnonzero(np.diff(seg[ks])) + 1
            for g in np.split(ks, cuts):
                sg = int(seg[g[0]])
                if run_seg >= 0 and run_seg != sg:
                    self._close()
                if self._run_t0 < 0:
                    self._run_t0 = int(t[g[0]])
                r = self._run
                r[0] = float(np.cumsum(np.concatenate(([r[0]], v[g])))[-1])
                r[1] = float(np.cumsum(np.concatenate(([r[1]], np.asarray(w[g], dtype=np.float64))))[-1])
                r[2] = float(np.cumsum(np.concatenate(([r[2]], dz[g])))[-1])
                r[3] += float(g.size)
                self._last_t = int(t[g[-1]])
                self.source = SOURCES[int(src[g[-1]])]
                run_seg = sg
        if run_seg >= 0 and run_seg < n_bad:
            self._close()  # a bad sample after the run's last
        elif run_seg < 0 and n_bad:
            self._close()
        if n_bad:
            self._bad_until = int(t[int(np.flatnonzero(bad)[-1])] + self.window_ns)

    def _close(self) -> None:
        if self._run_t0 >= 0 and self._last_t - self._run_t0 >= self.min_run_ns and self._run[1] > 0:
            self.runs.append((self._run[0], self._run[1], self._run[2], int(self._run[3])))
        self._run = [0.0, 0.0, 0.0, 0.0]
        self._run_t0 = -1

    def estimate(self, dt_s: float = 1e-3) -> RadiusEstimate:
        """The radius at static load so far (the configured one before any headland)."""
        if not self.runs:
            return RadiusEstimate(self.configured_mm, math.inf, 0, 0.0, self.t_ns, "configured")
        r = np.array([1000.0 * sv / sw + self.rolling_factor * dz / n / self.axle_stiffness_kn_mm
                      for sv, sw, dz, n in self.runs])  # fmt: skip
        d = np.array([sv * dt_s for sv, _sw, _dz, _n in self.runs])
        mean = float(np.sum(r * d) / np.sum(d))
        rel = float(np.std(r, ddof=1) / math.sqrt(r.size) / mean) if r.size > 1 else math.inf
        return RadiusEstimate(mean, rel, r.size, float(d.sum()), self.t_ns, self.source)


def _running_mean(a: FloatArray, k: int) -> FloatArray:
    """Centred running mean over ``k`` samples (edges: what there is)."""
    a = np.asarray(a, dtype=np.float64)
    if a.size == 0 or k <= 1:
        return a
    c = np.concatenate(([0.0], np.cumsum(np.nan_to_num(a))))
    n = np.concatenate(([0], np.cumsum(np.isfinite(a))))
    lo = np.clip(np.arange(a.size) - k // 2, 0, a.size)
    hi = np.clip(np.arange(a.size) + k // 2 + 1, 0, a.size)
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.asarray((c[hi] - c[lo]) / (n[hi] - n[lo]), dtype=np.float64)


# --- the calibration applied live -------------------------------------------------------------

#: how far a tyre's rolling radius drifts between sessions (tyre pressure, wear, ballast), relative
#: standard deviation: added to a stored calibration's own error when a session starts from it
#: (assumed, not measured: it keeps a long session's small error from outweighing the next one's headlands)
STORED_DRIFT_REL = 0.002


def _weight(rel_std: float) -> float:
    return 1.0 / (rel_std * rel_std) if math.isfinite(rel_std) and rel_std > 0.0 else 0.0


def blend(prior_mm: float, prior_rel_std: float, new_mm: float, new_rel_std: float) -> tuple[float, float]:
    """The radius slip uses (mm) and its relative standard error, from the
    start's radius (configured or stored) and this run's headland estimate.

    The rule: each side weighs 1 / (relative standard error)²; a side whose
    error is not known (a configured radius, a single headland: inf) weighs
    nothing. The radius is the weighted mean, its error 1 / √(sum of weights).
    Where neither side weighs anything, the run's estimate replaces the start
    (the first headland corrects a configured radius); where only the start
    does, the start stays (one headland at confidence 0 never replaces a
    stored calibration)."""
    wp, wn = _weight(prior_rel_std), _weight(new_rel_std)
    if wn == 0.0:
        return (new_mm, new_rel_std) if wp == 0.0 else (prior_mm, prior_rel_std)
    if wp == 0.0:
        return new_mm, new_rel_std
    return (wp * prior_mm + wn * new_mm) / (wp + wn), 1.0 / math.sqrt(wp + wn)


def start_rel_std(stored_rel_std: float) -> float:
    """A stored calibration's relative error when a new session starts from it (:data:`STORED_DRIFT_REL` added)."""
    if not math.isfinite(stored_rel_std):
        return math.inf
    return math.hypot(stored_rel_std, STORED_DRIFT_REL)


def confidence_of(rel_std: float) -> float:
    """0-1 from a relative standard error (:attr:`RadiusEstimate.confidence`'s rule)."""
    if not math.isfinite(rel_std):
        return 0.0
    return float(min(max(1.0 - 100.0 * rel_std, 0.0), 1.0))

#: the implement counts as raised where tlog's predicted depth is above the ground by this much (mm)
RAISED_MM = -30.0
#: encoder samples the calibrator takes at a time (its steadiness check looks over a second)
_CHUNK = 1000
BASES = ("configured", "stored", "calibrated")


@dataclass(frozen=True)
class RadiusState:
    """The rolling radii (at static load, mm) slip uses now, and where they come from.

    ``basis``: "configured" (the configuration's), "stored" (the summary
    database's latest calibration for this tractor) or "calibrated" (this
    run's headlands); ``ground_speed``: the ground speed's source by
    :func:`best_ground_speed` ("ground": tlog's radar or ground-speed wheel)."""

    rear_mm: float
    front_mm: float
    basis: str
    headlands: int = 0
    rel_std: float = math.inf
    confidence: float = 0.0
    ground_speed: str = "ground"
    t_ns: int = 0

    def text(self) -> str:
        """One line of ``key=value`` (an event's text; :meth:`parse` reads it back)."""
        return (
            f"rear_mm={self.rear_mm:.2f} front_mm={self.front_mm:.2f} basis={self.basis} headlands={self.headlands} "
            f"rel_std={self.rel_std:.6g} confidence={self.confidence:.3f} ground_speed={self.ground_speed}"
        )

    @classmethod
    def parse(cls, text: str, t_ns: int = 0) -> RadiusState | None:
        """The state from :meth:`text`; None where the text is not one."""
        try:
            kv = dict(p.split("=", 1) for p in text.split())
            return cls(float(kv["rear_mm"]), float(kv["front_mm"]), kv["basis"], int(kv["headlands"]),
                       float(kv["rel_std"]), float(kv["confidence"]), kv["ground_speed"], t_ns)  # fmt: skip
        except (KeyError, ValueError):
            return None

    def describe(self) -> str:
        """For the operator: which radius, from what, and the ground speed's source."""
        how = {"configured": "configured", "stored": "stored calibration"}.get(
            self.basis, f"calibrated, {self.headlands} headland(s), confidence {self.confidence:.2f}"
        )
        return f"r {self.rear_mm:.0f}/{self.front_mm:.0f} mm ({how}); ground speed: {GROUND_NAMES[self.ground_speed]}"


GROUND_NAMES = {
    "isobus": "tractor's ISOBUS ground speed",
    "ground": "radar/ground wheel",
    "gnss": "GNSS Doppler",
    "none": "none",
}


class RadiusTracker:
    """The zero-slip calibration on the live stream: chain blocks in (in the
    controller's order), a new :class:`RadiusState` out when a headland has
    changed the estimate.

    Each encoders block is marked raised (tlog's predicted depth above
    :data:`RAISED_MM`) with the axles' load change, from one evaluation of the
    models at its last sample with the latest pins, links and pots blocks;
    the encoder samples go to each axle's :class:`RadiusCalibration` a second
    (``_CHUNK`` samples) at a time, so the outcome does not depend on how the
    blocks were grouped. The estimate is weighed against the radius the run
    started from by :func:`blend`: a configured radius
    (``[tractor] rolling_radius_rel_std`` inf) is replaced from the first
    headland on (one headland's is within 0.1 % in the simulator); a stored
    calibration (the configuration the controller was given carries it, with
    its error) stays until the run's own estimate has an error of its own
    (two headlands), and is then blended with it."""

    def __init__(self, config: Any, basis: str = "configured") -> None:
        from processing.chain import ModelParams

        if basis not in BASES:
            raise ValueError(f"unknown radius basis {basis!r} (one of {', '.join(BASES)})")
        t = config.tractor
        self.params = ModelParams.from_config(config)
        self.enabled = bool(getattr(t, "rolling_radius_calibration", True))
        window_ns = round(config.chains["encoders"].window_ms * 1e6)
        self.rear = RadiusCalibration(t.rear_static_radius_mm, t.rolling_radius_factor,
                                      self.params.k_rear_axle_kn_mm, window_ns=window_ns)  # fmt: skip
        self.front = RadiusCalibration(t.front_static_radius_mm, t.rolling_radius_factor,
                                       self.params.k_front_axle_kn_mm, window_ns=window_ns)  # fmt: skip
        #: the start's relative error (inf: configured, no weight against the headlands)
        self.prior_rel_std = float(getattr(t, "rolling_radius_rel_std", math.inf))
        if basis == "configured" and math.isfinite(self.prior_rel_std):
            basis = "stored"
        self.state = RadiusState(t.rear_static_radius_mm, t.front_static_radius_mm, basis,
                                 rel_std=self.prior_rel_std, confidence=confidence_of(self.prior_rel_std))  # fmt: skip
        self._latest: dict[str, Any] = {}
        self._buf: list[tuple[np.ndarray, dict[str, np.ndarray], bool, float, float]] = []
        self._n = 0

    def take(self, block: Any) -> RadiusState | None:
        """One chain block; the new state when this block changed it."""
        if not self.enabled or block.chain not in ("pins", "links", "pots", "encoders") or not block.n:
            return None
        if block.chain != "encoders":
            self._latest[block.chain] = block
            return None
        names = ("FOS", "FNS", "ROS", "RNS", "SOG")
        if any(n not in block.channels for n in names):
            return None
        raised, dzf, dzr = self._at(block)
        # a flagged sample (a radar or encoder fault) is not a measurement: it never enters the calibration
        vals = {n: np.where(np.asarray(block.channels[n].flags) != 0, np.nan, block.channels[n].value) for n in names}
        self._buf.append((block.times_ns(), vals, raised, dzf, dzr))
        self._n += block.n
        if self._n < _CHUNK:
            return None
        return self._flush()

    def _at(self, enc: Any) -> tuple[bool, float, float]:
        """(raised, front and rear axles' load change kN) from the latest other chains' last samples."""
        from processing.chain import Channels, evaluate

        def last(chain: str, name: str) -> float:
            b = self._latest.get(chain)
            if b is None or name not in b.channels:
                return math.nan
            return float(b.channels[name].value[-1])

        ch = Channels(
            llp_kn=last("pins", "LLP"), rlp_kn=last("pins", "RLP"), ftl_kn=last("links", "FTL"),
            llr_kn=last("links", "LLR"), rlr_kn=last("links", "RLR"), alpha_deg=last("pots", "ELP"),
            fah_mm=last("pots", "FAH"), rah_mm=last("pots", "RAH"), aid_mm=last("pots", "AID"),
            fos_rad_s=math.nan, fns_rad_s=math.nan, ros_rad_s=math.nan, rns_rad_s=math.nan, sog_m_s=math.nan,
            fuel_l_h=math.nan,
        )  # fmt: skip
        d = evaluate(ch, self.params)
        raised = bool(d.iid_pred_mm < RAISED_MM)
        return raised, float(d.dzf_kn) if raised else 0.0, float(d.dzr_kn) if raised else 0.0

    def _in_work_only(self) -> bool:
        """No buffered block raised and no headland run open: the flush can change nothing but the spoiling."""
        return not any(b[2] for b in self._buf) and self.rear._run_t0 < 0 and self.front._run_t0 < 0

    def _flush(self) -> RadiusState | None:
        if self._in_work_only():
            # in work, no headland run open: every sample would only spoil the M/T windows after it
            t_last = int(self._buf[-1][0][-1])
            for cal in (self.rear, self.front):
                cal._bad_until, cal.t_ns = t_last + cal.window_ns, t_last
            self._buf, self._n = [], 0
            return None
        t = np.concatenate([b[0] for b in self._buf])
        v = {n: np.concatenate([b[1][n] for b in self._buf]) for n in self._buf[0][1]}
        # each block's one evaluation over its samples
        sizes = [b[0].size for b in self._buf]
        raised = np.repeat(np.array([b[2] for b in self._buf], dtype=bool), sizes)
        dzf = np.repeat(np.array([b[3] for b in self._buf], dtype=np.float64), sizes)
        dzr = np.repeat(np.array([b[4] for b in self._buf], dtype=np.float64), sizes)
        self._buf, self._n = [], 0
        nan = np.full(t.size, np.nan)
        gs, src = best_ground_speed(nan, v["SOG"], nan, np.zeros(t.size, dtype=bool))
        before = len(self.rear.runs), len(self.front.runs)
        self.rear.feed(t, v["ROS"], v["RNS"], gs, src, raised, np.nan_to_num(dzr))
        self.front.feed(t, v["FOS"], v["FNS"], gs, src, raised, np.nan_to_num(dzf))
        if (len(self.rear.runs), len(self.front.runs)) == before or not self.rear.runs:
            return None
        r, f = self.rear.estimate(), self.front.estimate()
        pr = self.prior_rel_std
        rear_mm, rel = blend(self.rear.configured_mm, pr, r.radius_mm, r.rel_std)
        front_mm = self.state.front_mm
        if f.headlands:
            front_mm = blend(self.front.configured_mm, pr, f.radius_mm, f.rel_std)[0]
        if _weight(r.rel_std) == 0.0 and _weight(pr) > 0.0:
            return None  # the stored calibration stays: the run's estimate has no error of its own yet
        self.state = RadiusState(rear_mm, front_mm, "calibrated", r.headlands, rel, confidence_of(rel),
                                 r.source, int(t[-1]))  # fmt: skip
        return self.state

    def estimates(self) -> tuple[RadiusEstimate, RadiusEstimate]:
        """(rear, front) estimates so far."""
        return self.rear.estimate(), self.front.estimate()


def with_radius_tracker(core: Any) -> Any:
    """The controller core with a :class:`RadiusTracker` of its configuration
    (``core.radius_tracker``; off where the configuration turns it off)."""
    # the isobus profile: no wheel encoders; its slip is the tractor's own wheel- against ground-based speed
    core.radius_tracker = None if core.config.tractor.profile == "isobus" else RadiusTracker(core.config)
    return core


def feed_calibrated(core: Any, blocks: Any) -> list[Any]:
    """``core.feed_many(blocks)`` with the rolling radii applied live: where a
    block changes the tracker's state the blocks so far go through with the
    radii before it, then the core's model takes the new ones and a
    ``settings_changed`` event on channel ``rolling_radius`` says which (its
    text :meth:`RadiusState.text`). The same however the blocks are grouped;
    a core without a tracker (:func:`with_radius_tracker`) is fed as it is."""
    tracker = getattr(core, "radius_tracker", None)
    if tracker is None or not tracker.enabled:
        return list(core.feed_many(blocks))
    import dataclasses

    from processing.controller import EventOut

    outs: list[Any] = []
    start = 0
    for i, b in enumerate(blocks):
        st = tracker.take(b)
        if st is None:
            continue
        outs.extend(core.feed_many(blocks[start : i + 1]))
        start = i + 1
        core.params = dataclasses.replace(core.params, r_rear=st.rear_mm, r_front=st.front_mm)
        outs[-1].events.append(EventOut(b.t_end_ns, "settings_changed", channel="rolling_radius", text=st.text()))
    if start < len(blocks):
        outs.extend(core.feed_many(blocks[start:]))
    return outs
