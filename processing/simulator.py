"""A simulated tractor in a simulated field: the ground truth tlog is tested on.

Pure physics: a seeded numpy generator, no clock, no I/O. The simulator
advances in chunks of 1 kHz samples and returns the true state (position,
linkage, depth, forces, loads, wheel speeds, fuel); :class:`SensorModel`
turns that into raw sensor signals through the inverse of each calibration,
with noise and injected faults.

What is modelled, and the choices made where the study is silent:

- Field: ``passes`` parallel passes of ``length_m`` along east, ``spacing_m``
  apart, joined by headland turns (run-out, a half circle, run-in) driven
  with the implement raised; ``stops`` stand the tractor still at the
  headland after a pass (implement raised, engine idling) for a while. Positions are local east/north metres around a
  WGS84 origin.
- Soil resistance: a smooth random field (Fourier modes, 30-150 m
  wavelengths) plus compacted patches (Gaussian bumps), and a fast
  fluctuation in time (tine-soil failure, AR(1)). Draught follows the square
  law F = F400 k (d / 400)^2 with the ASABE D497 speed factor for a
  sub-soiler (A = 226, C = 1.8, speed in km/h), normalised at work speed.
- Surface: undulations (long, mid and short wavelengths). The tractor
  follows the ground under its wheels; the tine depth changes by how far the
  surface under the tine departs from the line through the wheel contacts.
- Link forces: the inverse of the force resolution, the top link taking the
  moment of the soil force about the lower-link balls.
- Loads, tyres and attitude: weight transfer by tlog's own model, tyres as
  springs with a 80 ms lag, a little soil sinkage under load, body bounce.
  Depth = IID(alpha) + pitch change + half the sinkage + surface effect.
- Traction: slip from the pull-to-weight ratio; fuel from engine power.
- Hydraulics: dead time 0.484 s lifting, 0.388 s lowering; the implement
  moves at 1.55 mm/s per mm of error (31 mm/s at a 20 mm correction), at most
  200 mm/s for a full lift or drop.
- The tractor's own hitch control: position (the dial is a lower-link
  angle), draught (the dial is a draught on the lower-link pins, integral
  action on the filtered draught with a deadband) and mixed (position plus a
  proportional answer to draught deviations from their running mean), or
  ``tlog``: the valve follows tlog's command while it is active.
"""

from __future__ import annotations

import math
from bisect import insort
from collections.abc import Sequence
from dataclasses import dataclass, field, replace
from typing import Any, Literal

import numpy as np

from processing._num import FloatArray
from processing.config import Config
from processing.forces import resolve_forces, weight_transfer_kn
from processing.kinematics import alpha_for_depth_deg, linkage_angles_deg, quasi_static_depth_mm

BASE_RATE_HZ = 1000
DT_S = 1.0 / BASE_RATE_HZ
DT_NS = 1_000_000
EARTH_RADIUS_M = 6_371_000.0

HitchMode = Literal["position", "draught", "mixed", "tlog"]
FaultKind = Literal["pin_open", "pot_stuck", "depth_wheel_lift", "encoder_dropout", "gnss_loss"]
FAULT_KINDS: tuple[str, ...] = ("pin_open", "pot_stuck", "depth_wheel_lift", "encoder_dropout", "gnss_loss")


@dataclass(frozen=True)
class FieldSpec:
    """Field layout and driving."""

    passes: int = 12
    length_m: float = 200.0
    spacing_m: float = 3.3
    headland_m: float = 6.0
    lead_in_m: float = 8.0
    work_speed_m_s: float = 5.0 / 3.6
    turn_speed_m_s: float = 1.2
    origin_lat_deg: float = 52.0740
    origin_lon_deg: float = -0.6270
    origin_alt_m: float = 95.0
    antenna_height_m: float = 3.1
    slope_pct: float = 0.8
    #: brief lifts over obstacles: (pass index, distance along the pass m, length m)
    obstacles: tuple[tuple[int, float, float], ...] = ()
    #: stops at the headland after a pass, implement raised, engine idling (lunch): (pass index, seconds)
    stops: tuple[tuple[int, float], ...] = ()


@dataclass(frozen=True)
class SoilSpec:
    """Soil resistance and the forces it makes."""

    draught_400_kn: float = 36.0
    smooth_std: float = 0.045
    patches_per_ha: float = 5.0
    patch_gain: float = 0.2
    patch_radius_m: float = 8.0
    fast_std: float = 0.14
    fast_tau_s: float = 0.12
    vertical_ratio: float = 0.28
    implement_weight_kn: float = 9.0
    moment_arm_fraction: float = 0.65
    rolling_resistance: float = 0.05


@dataclass(frozen=True)
class SurfaceSpec:
    """Surface undulation amplitudes (mm) by wavelength band."""

    long_mm: float = 90.0
    mid_mm: float = 10.0
    short_mm: float = 2.5
    bounce_mm: float = 1.2
    bounce_tau_s: float = 0.05
    depth_wheel_rough_mm: float = 3.0


@dataclass(frozen=True)
class HydraulicsSpec:
    """The linkage's response."""

    lift_delay_s: float = 0.484
    lower_delay_s: float = 0.388
    gain_per_s: float = 1.55
    max_speed_mm_s: float = 200.0
    raised_alpha_deg: float = -20.0


@dataclass(frozen=True)
class HitchSpec:
    """The tractor's own hitch control and its dial."""

    mode: HitchMode = "position"
    #: position and mixed: lower-link angle (deg); draught: lower-link pin draught (kN)
    dial: float = 13.0
    draught_filter_s: float = 0.3
    draught_gain_deg_s_kn: float = 0.05
    deadband_kn: float = 0.6
    mix_gain_deg_kn: float = 0.18
    mix_window_s: float = 20.0


@dataclass(frozen=True)
class Fault:
    """An injected fault: ``kind`` from ``start_s`` for ``duration_s`` (sim time)."""

    kind: FaultKind
    start_s: float
    duration_s: float

    def active(self, t_s: FloatArray) -> np.ndarray:
        return (t_s >= self.start_s) & (t_s < self.start_s + self.duration_s)


@dataclass(frozen=True)
class SimSpec:
    """Everything a run depends on besides the tractor configuration."""

    seed: int = 1
    field: FieldSpec = FieldSpec()
    soil: SoilSpec = SoilSpec()
    surface: SurfaceSpec = SurfaceSpec()
    hydraulics: HydraulicsSpec = HydraulicsSpec()
    hitch: HitchSpec = HitchSpec()
    faults: tuple[Fault, ...] = ()


# --- the route ---------------------------------------------------------------


@dataclass(frozen=True)
class _Segment:
    kind: str  # "line" or "arc"
    s0: float
    length: float
    x0: float
    y0: float
    heading: float  # rad, line direction or arc start tangent
    radius: float = 0.0
    turn: float = 0.0  # +1 left (counter-clockwise), -1 right
    pass_index: int = -1
    reverse: bool = False


class Route:
    """The path the tractor drives, by distance travelled (m)."""

    def __init__(self, f: FieldSpec) -> None:
        self.field = f
        segs: list[_Segment] = []
        s = 0.0
        # lead-in on the line of pass 0, before its start
        segs.append(_Segment("line", s, f.lead_in_m, -f.lead_in_m, 0.0, 0.0))
        s += f.lead_in_m
        for i in range(f.passes):
            y = i * f.spacing_m
            east = i % 2 == 0
            x0 = 0.0 if east else f.length_m
            h = 0.0 if east else math.pi
            segs.append(_Segment("line", s, f.length_m, x0, y, h, pass_index=i, reverse=not east))
            s += f.length_m
            xe = f.length_m if east else 0.0
            dirx = 1.0 if east else -1.0
            segs.append(_Segment("line", s, f.headland_m, xe, y, h))
            s += f.headland_m
            if i == f.passes - 1:
                break
            r = f.spacing_m / 2.0
            turn = 1.0 if east else -1.0  # turn left going east (north is +y)
            segs.append(_Segment("arc", s, math.pi * r, xe + dirx * f.headland_m, y, h, r, turn))
            s += math.pi * r
            segs.append(_Segment("line", s, f.headland_m, xe + dirx * f.headland_m, y + f.spacing_m, h + math.pi))
            s += f.headland_m
        self.segments = segs
        self.length_m = s
        self._starts = np.array([g.s0 for g in segs])

    def pass_bounds_m(self) -> list[tuple[float, float]]:
        """(start, end) route distance of each pass's work line."""
        return [(g.s0, g.s0 + g.length) for g in self.segments if g.pass_index >= 0]

    def at(self, s: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray, np.ndarray, FloatArray]:
        """x, y (m), heading (rad), pass index (-1 off the work lines) and
        distance along the pass (m) at route distances ``s``."""
        s = np.clip(np.asarray(s, dtype=np.float64), 0.0, self.length_m)
        idx = np.clip(np.searchsorted(self._starts, s, side="right") - 1, 0, len(self.segments) - 1)
        x = np.empty_like(s)
        y = np.empty_like(s)
        hd = np.empty_like(s)
        pi_ = np.full(s.shape, -1, dtype=np.int64)
        along = np.full(s.shape, np.nan)
        for j in np.unique(idx):
            g = self.segments[int(j)]
            m = idx == j
            u = s[m] - g.s0
            if g.kind == "line":
                x[m] = g.x0 + u * math.cos(g.heading)
                y[m] = g.y0 + u * math.sin(g.heading)
                hd[m] = g.heading
                if g.pass_index >= 0:
                    pi_[m] = g.pass_index
                    along[m] = u
            else:
                # centre to the left (turn=+1) or right (turn=-1) of the start tangent
                cx = g.x0 - g.turn * g.radius * math.sin(g.heading)
                cy = g.y0 + g.turn * g.radius * math.cos(g.heading)
                phi = g.heading - g.turn * math.pi / 2 + g.turn * u / g.radius
                x[m] = cx + g.radius * np.cos(phi)
                y[m] = cy + g.radius * np.sin(phi)
                hd[m] = g.heading + g.turn * u / g.radius
        return x, y, hd, pi_, along


# --- the field: soil and surface ---------------------------------------------


class FieldModel:
    """Soil resistance and surface height over the field, from a seed."""

    def __init__(self, spec: SimSpec, rng: np.random.Generator) -> None:
        f, soil, surf = spec.field, spec.soil, spec.surface
        self.soil = soil

        def modes(n: int, lam_lo: float, lam_hi: float, amp: float) -> tuple[FloatArray, ...]:
            lam = rng.uniform(lam_lo, lam_hi, n)
            ang = rng.uniform(0, math.pi, n)
            k = 2 * math.pi / lam
            a = rng.normal(0, 1, n)
            a *= amp * math.sqrt(2.0 / n) / max(float(np.sqrt(np.mean(a * a))), 1e-9) / math.sqrt(2.0)
            return k * np.cos(ang), k * np.sin(ang), rng.uniform(0, 2 * math.pi, n), a

        # the std of a sum of n modes with these amplitudes is amp
        self._soil = modes(12, 30.0, 150.0, soil.smooth_std)
        w, h = f.length_m, f.passes * f.spacing_m
        # compacted patches by area, so that a small test field is not all patch
        n = max(1, round(w * h / 10_000.0 * soil.patches_per_ha)) if soil.patches_per_ha > 0 else 0
        self.patches = (
            np.column_stack((rng.uniform(0.1 * w, 0.9 * w, n), rng.uniform(0.0, max(h - f.spacing_m, 1.0), n)))
            if n
            else np.zeros((0, 2))
        )
        self.patch_gain = rng.uniform(0.7, 1.3, n) * soil.patch_gain if n else np.zeros(0)
        bands = (
            modes(6, 60.0, 150.0, surf.long_mm),
            modes(10, 8.0, 25.0, surf.mid_mm),
            modes(10, 2.0, 5.0, surf.short_mm),
        )
        # the reference soil is the field's mean: base level so that mean(k) = 1
        gx, gy = np.meshgrid(np.linspace(0, w, 81), np.linspace(0, max(h - f.spacing_m, 1.0), 41))
        self._soil_base = 0.0
        self._soil_base = 1.0 - float(np.mean(self.resistance(gx.ravel(), gy.ravel())))
        self._surface = tuple(np.concatenate([b[i] for b in bands]) for i in range(4))
        self.slope = f.slope_pct / 100.0

    @staticmethod
    def _eval(m: tuple[FloatArray, ...], x: FloatArray, y: FloatArray) -> FloatArray:
        kx, ky, ph, a = m
        return np.sin(np.multiply.outer(x, kx) + np.multiply.outer(y, ky) + ph) @ a

    def resistance(self, x: FloatArray, y: FloatArray) -> FloatArray:
        """Soil resistance factor (1 = the reference soil)."""
        k = 1.0 + self._soil_base + self._eval(self._soil, x, y)
        if self.patches.size:
            r2 = self.soil.patch_radius_m**2
            d2 = (np.subtract.outer(x, self.patches[:, 0])) ** 2 + (np.subtract.outer(y, self.patches[:, 1])) ** 2
            k = k + np.exp(-d2 / (2 * r2)) @ self.patch_gain
        return np.maximum(k, 0.2)

    def in_patch(self, x: FloatArray, y: FloatArray, radius_factor: float = 1.0) -> np.ndarray:
        """True within ``radius_factor`` patch radii of a compacted patch's centre."""
        if not self.patches.size:
            return np.zeros(np.shape(x), dtype=bool)
        d2 = (np.subtract.outer(x, self.patches[:, 0])) ** 2 + (np.subtract.outer(y, self.patches[:, 1])) ** 2
        return np.any(d2 <= (radius_factor * self.soil.patch_radius_m) ** 2, axis=-1)  # type: ignore[no-any-return]

    def height_mm(self, x: FloatArray, y: FloatArray) -> FloatArray:
        """Surface height (mm) relative to the origin."""
        return self.slope * x * 1000.0 + self._eval(self._surface, x, y)


# --- truth ---------------------------------------------------------------------


@dataclass
class Truth:
    """The true state over a chunk of 1 kHz samples (arrays of equal length)."""

    t_ns: np.ndarray
    x_m: FloatArray
    y_m: FloatArray
    heading_deg: FloatArray
    pass_index: np.ndarray
    along_m: FloatArray
    lowered_cmd: np.ndarray
    speed_m_s: FloatArray
    alpha_deg: FloatArray
    depth_mm: FloatArray
    aid_mm: FloatArray
    fx_kn: FloatArray
    fy_kn: FloatArray
    ftl_kn: FloatArray
    llp_kn: FloatArray
    rlp_kn: FloatArray
    llr_kn: FloatArray
    rlr_kn: FloatArray
    dzf_kn: FloatArray
    dzr_kn: FloatArray
    fah_mm: FloatArray
    rah_mm: FloatArray
    pitch_deg: FloatArray
    omega_f_rad_s: FloatArray
    omega_r_rad_s: FloatArray
    slip_front: FloatArray
    slip_rear: FloatArray
    fuel_l_h: FloatArray
    alt_m: FloatArray
    soil_k: FloatArray
    valve_active: np.ndarray


def _lowpass(u: FloatArray, y_prev: float, a: float) -> FloatArray:
    """y_k = a y_{k-1} + (1 - a) u_k over an array: a first-order lag."""
    return _ar1((1.0 - a) * u, y_prev, a)


def _ar1(e: FloatArray, y_prev: float, a: float) -> FloatArray:
    """y_k = a y_{k-1} + e_k, vectorised (short arrays)."""
    n = e.size
    p = a ** np.arange(1, n + 1)
    return p * (y_prev + np.cumsum(e / p))


@dataclass
class _Cmd:
    t_ns: int
    value: float
    active: bool = True


class TractorSim:
    """The simulated tractor, advanced chunk by chunk."""

    def __init__(self, config: Config, spec: SimSpec) -> None:
        self.config = config
        self.spec = spec
        root = np.random.default_rng(spec.seed)
        field_rng, self._noise = root.spawn(2)
        self.route = Route(spec.field)
        self.field = FieldModel(spec, field_rng)
        t, imp = config.tractor, config.implement
        self._wb = t.wheelbase_mm
        self._iid_slope = config.fit.iid_mm[1]
        self.t_ns = 0
        self.dist_m = 0.0
        self.alpha = spec.hydraulics.raised_alpha_deg
        self._defl = (0.0, 0.0)  # front, rear extra deflection (mm), lagged
        self._load = (0.0, 0.0)
        self._bounce = (0.0, 0.0)
        self._fast = 0.0
        self._side = 0.0
        self._rough = 0.0
        self._f_filt = 0.0
        self._f_slow = math.nan
        self._fx_prev = 0.0
        self._fy_prev = spec.soil.implement_weight_kn
        dial = spec.hitch.dial
        self._work_target = (
            dial if spec.hitch.mode in ("position", "mixed", "tlog") else alpha_for_depth_deg(400.0, config.fit)
        )
        self._targets: list[_Cmd] = [_Cmd(-(10**12), spec.hydraulics.raised_alpha_deg)]
        #: pending valve events (effective t_ns, kind 0 off / 1 absolute / 2 increment, value deg)
        self._valve: list[tuple[int, int, float]] = []
        self._valve_last: float | None = None
        self._valve_target = math.nan
        self.width_m = imp.width_m
        self.finished = False
        ends = {g.pass_index: g.s0 + g.length for g in self.route.segments if g.pass_index >= 0}
        #: (route distance where the tractor stops, seconds), in the order they come
        self._stops = sorted(
            (ends[i] + 0.5 * spec.field.headland_m, float(s)) for i, s in spec.field.stops if i in ends and s > 0
        )
        self._stop_until_ns: int | None = None

    # commands ------------------------------------------------------------

    def valve_command(self, t_ns: int, volts: float, active: bool) -> None:
        """tlog's valve command issued at ``t_ns`` (sim time).

        The hitch answers a voltage step through the lowering calibration
        when the voltage rises and through the raising one when it falls (rams
        that behave differently each way), after that direction's dead time.
        Steps add up, so the order in which they take effect does not matter."""
        if self.spec.hitch.mode != "tlog":
            return  # the tractor's own control has the valve
        hyd, v = self.spec.hydraulics, self.config.valve
        t_ns = int(t_ns)
        prev = self._valve_last
        if not active or not math.isfinite(volts):
            if prev is not None:
                insort(self._valve, (t_ns + int(hyd.lift_delay_s * 1e9), 0, math.nan))
            self._valve_last = None
            return
        if prev is None:
            a = (volts - v.lower_v[0]) / v.lower_v[1]
            insort(self._valve, (t_ns + int(hyd.lower_delay_s * 1e9), 1, a))
        else:
            dv = volts - prev
            if dv > 0:
                insort(self._valve, (t_ns + int(hyd.lower_delay_s * 1e9), 2, dv / v.lower_v[1]))
            elif dv < 0:
                insort(self._valve, (t_ns + int(hyd.lift_delay_s * 1e9), 2, dv / v.raise_v[1]))
        self._valve_last = volts

    def _prune(self, lst: list[_Cmd], keep_after_ns: int) -> None:
        i = 0
        while i + 1 < len(lst) and lst[i + 1].t_ns <= keep_after_ns:
            i += 1
        if i:
            del lst[:i]

    # the chunk -------------------------------------------------------------

    def advance(self, n: int) -> Truth:
        """Advance ``n`` 1 kHz samples and return the true state over them."""
        spec, cfg = self.spec, self.config
        f, soil, hyd, hitch = spec.field, spec.soil, spec.hydraulics, spec.hitch
        rng = self._noise
        t0 = self.t_ns
        t_ns = t0 + np.arange(1, n + 1, dtype=np.int64) * DT_NS

        # --- kinematics of the route (speed from the previous chunk's slip)
        x, y, hd, pidx, along = self.route.at(np.array([self.dist_m]))
        in_pass_now = pidx[0] >= 0
        v_target = f.work_speed_m_s if in_pass_now else f.turn_speed_m_s
        if self._stop_until_ns is None and self._stops and self.dist_m >= self._stops[0][0]:
            self._stop_until_ns = t0 + int(self._stops.pop(0)[1] * 1e9)
        if self._stop_until_ns is not None:
            if t0 < self._stop_until_ns:
                v_target = 0.0  # standing at the headland
            else:
                self._stop_until_ns = None
        slip_r_prev = self._slip_from(self._fx_prev, self._fy_prev)
        v_t = v_target / (1.0 - 0.12) if in_pass_now else v_target / (1.0 - slip_r_prev)
        v_g_scalar = v_t * (1.0 - slip_r_prev)
        dist = self.dist_m + v_g_scalar * DT_S * np.arange(1, n + 1)
        x, y, hd, pidx, along = self.route.at(dist)
        lowered = pidx >= 0
        for pi_, at_m, length in f.obstacles:
            lowered &= ~((pidx == pi_) & (along >= at_m) & (along < at_m + length))
        if dist[-1] >= self.route.length_m:
            self.finished = True

        # --- hydraulics: the hitch follows its delayed target, sample by sample
        dl = int(hyd.lower_delay_s * 1e9)
        dr = int(hyd.lift_delay_s * 1e9)
        tractor_targets = self._targets
        tt = np.array([c.t_ns for c in tractor_targets], dtype=np.int64)
        tv = np.array([c.value for c in tractor_targets])
        tl_arr = tv[np.maximum(np.searchsorted(tt, t_ns - dl, side="right") - 1, 0)].tolist()
        tr_arr = tv[np.maximum(np.searchsorted(tt, t_ns - dr, side="right") - 1, 0)].tolist()
        active_arr = np.zeros(n, dtype=bool)
        alpha_l: list[float] = [0.0] * n
        a = self.alpha
        slope = self._iid_slope
        gain, vmax = hyd.gain_per_s, hyd.max_speed_mm_s
        vt = self._valve_target
        events = self._valve
        ptr = 0
        tk_list = t_ns.tolist()
        low = lowered.tolist()
        for k in range(n):
            tk = tk_list[k]
            while ptr < len(events) and events[ptr][0] <= tk:
                _t, kind, val = events[ptr]
                ptr += 1
                if kind == 0:
                    vt = math.nan
                elif kind == 1:
                    vt = val
                elif vt == vt:
                    vt += val
            if vt == vt and low[k]:  # tlog drives the valve; the operator's lift switch overrides it
                tgt = vt
                active_arr[k] = True
            else:
                tgt_l = tl_arr[k]
                tgt_r = tr_arr[k]
                if tgt_l > a + 1e-4:
                    tgt = tgt_l
                elif tgt_r < a - 1e-4:
                    tgt = tgt_r
                else:
                    tgt = a
            vel = gain * (tgt - a) * slope
            if vel > vmax:
                vel = vmax
            elif vel < -vmax:
                vel = -vmax
            a += vel / slope * DT_S
            alpha_l[k] = a
        del events[:ptr]
        self._valve_target = vt
        self.alpha = a
        alpha = np.array(alpha_l)

        # --- surface: the line through the wheel contacts against the ground at the tine
        c, s_ = np.cos(hd), np.sin(hd)
        half = self._wb / 2000.0
        tine_m = cfg.implement.tine_a_mm / 1000.0
        z3 = self.field.height_mm(
            np.concatenate((x + half * c, x - half * c, x - tine_m * c, x)),
            np.concatenate((y + half * s_, y - half * s_, y - tine_m * s_, y)),
        )
        zf, zr, zt, z_here = z3[:n], z3[n : 2 * n], z3[2 * n : 3 * n], z3[3 * n :]
        z_line = zr + (zr - zf) / (2 * half) * (tine_m - half)
        geo = z_line - zt
        k_soil = self.field.resistance(x - tine_m * c, y - tine_m * s_)
        a_fast = math.exp(-DT_S / soil.fast_tau_s)
        fast = _ar1(rng.normal(0, soil.fast_std * math.sqrt(1 - a_fast**2), n), self._fast, a_fast)
        self._fast = float(fast[-1])
        side = _ar1(rng.normal(0, 0.03 * math.sqrt(1 - 0.999**2), n), self._side, 0.999)
        self._side = float(side[-1])
        a_b = math.exp(-DT_S / spec.surface.bounce_tau_s)
        bounce_n = rng.normal(0, spec.surface.bounce_mm * math.sqrt(1 - a_b**2), (2, n))
        bf = _ar1(bounce_n[0], self._bounce[0], a_b)
        br = _ar1(bounce_n[1], self._bounce[1], a_b)
        self._bounce = (float(bf[-1]), float(br[-1]))
        a_r = math.exp(-DT_S / 0.1)
        rough = _ar1(rng.normal(0, spec.surface.depth_wheel_rough_mm * math.sqrt(1 - a_r**2), n), self._rough, a_r)
        self._rough = float(rough[-1])
        speed_kmh = v_g_scalar * 3.6
        speed_factor = (226.0 + 1.8 * speed_kmh**2) / (226.0 + 1.8 * (f.work_speed_m_s * 3.6) ** 2)

        # --- forces, loads and attitude: two passes settle the depth-pitch coupling
        iid = quasi_static_depth_mm(alpha, cfg.fit)
        t = cfg.tractor
        k_f = t.tyres_per_axle * t.front_tyre_stiffness_n_mm / 1000.0  # kN/mm per axle
        k_r = t.tyres_per_axle * t.rear_tyre_stiffness_n_mm / 1000.0
        a_tyre = math.exp(-DT_S / 0.08)
        load_f = np.full(n, self._load[0])
        load_r = np.full(n, self._load[1])
        for _ in range(2):
            defl_f = _lowpass(load_f / k_f, self._defl[0], a_tyre)
            defl_r = _lowpass(load_r / k_r, self._defl[1], a_tyre)
            d_fah = defl_f + 0.05 * np.maximum(load_f, 0.0) + bf
            d_rah = defl_r + 0.08 * np.maximum(load_r, 0.0) + br
            sin_p = (d_rah - d_fah) / self._wb
            cos_p = np.sqrt(1.0 - sin_p * sin_p)
            tine = cfg.implement.tine_a_mm * sin_p - cfg.implement.tine_b_mm * (1.0 - cos_p)
            depth = iid + tine + 0.5 * (d_fah + d_rah) + geo
            d_soil = np.maximum(depth, 0.0)
            fx = soil.draught_400_kn * k_soil * (d_soil / 400.0) ** 2 * speed_factor * (1.0 + fast)
            fx = np.maximum(fx, 0.0)
            fy = soil.vertical_ratio * fx + soil.implement_weight_kn * np.clip(1.0 - depth / 50.0, 0.0, 1.0)
            ftl, fx2, flr = self._split(fx, fy, alpha)
            llr = rlr = 0.5 * flr / math.cos(math.radians(t.lift_rod_lean_deg))
            llp = fx2 * (0.5 + side)
            rlp = fx2 * (0.5 - side)
            lf = resolve_forces(ftl, llp, rlp, llr, rlr, alpha, cfg.fit, t.lift_rod_lean_deg)
            dzf, dzr = weight_transfer_kn(lf, alpha, t.geometry, cfg.fit)
            load_f, load_r = dzf, dzr
        self._defl = (float(defl_f[-1]), float(defl_r[-1]))
        self._load = (float(dzf[-1]), float(dzr[-1]))
        pitch = np.degrees(np.arcsin(sin_p))
        fah = t.fah_static_mm - d_fah
        rah = t.rah_static_mm - d_rah
        # out of the ground the depth wheel hangs on its stop
        aid = np.maximum(depth - cfg.implement.depth_wheel_lever_mm * sin_p + rough, -30.0)

        # --- traction and fuel
        w_tot = t.front_static_load_kn + t.rear_static_load_kn + fy
        f_rr = soil.rolling_resistance * w_tot
        slip_r = self._slip_from(fx, fy)
        slip_f = slip_r - 0.015
        v_g = v_t * (1.0 - slip_r)
        r_f = t.front_static_radius_mm - dzf / k_f
        r_r = t.rear_static_radius_mm - dzr / k_r
        om_r = v_t / (r_r / 1000.0)
        om_f = v_g / ((1.0 - slip_f) * r_f / 1000.0)
        p_engine = (fx + f_rr) * v_t / t.wheel_power_share
        fuel = 4.0 + 0.25 * p_engine

        # the distance actually covered this chunk follows the ground speed
        self.dist_m = float(self.dist_m + np.sum(v_g) * DT_S)
        self._fx_prev, self._fy_prev = float(fx[-1]), float(fy[-1])

        # --- the tractor's own hitch control, every 10 ms, into the target history
        a_f = math.exp(-DT_S / hitch.draught_filter_s)
        f_filt = _lowpass(fx2, self._f_filt, a_f)
        self._f_filt = float(f_filt[-1])
        for k in range(9, n, 10):
            tk = int(t_ns[k])
            if not lowered[k]:
                target = hyd.raised_alpha_deg
            elif hitch.mode == "draught":
                e = float(f_filt[k]) - hitch.dial
                if abs(e) > hitch.deadband_kn:
                    e -= math.copysign(hitch.deadband_kn, e)
                    self._work_target -= hitch.draught_gain_deg_s_kn * e * 0.01
                    self._work_target = min(max(self._work_target, -5.0), cfg.fit.alpha_max_deg)
                target = self._work_target
            elif hitch.mode == "mixed":
                ff = float(f_filt[k])
                if not math.isfinite(self._f_slow):
                    self._f_slow = ff
                self._f_slow += (ff - self._f_slow) * 0.01 / hitch.mix_window_s
                target = hitch.dial - hitch.mix_gain_deg_kn * (ff - self._f_slow)
            else:  # position, and tlog's fallback when it is not driving
                target = hitch.dial
            if target != tractor_targets[-1].value:
                tractor_targets.append(_Cmd(tk, target))
        horizon = int(t_ns[-1]) - 2 * dr
        self._prune(tractor_targets, horizon)
        self.t_ns = int(t_ns[-1])

        alt = f.origin_alt_m + f.antenna_height_m + z_here / 1000.0
        return Truth(
            t_ns=t_ns,
            x_m=x,
            y_m=y,
            heading_deg=np.degrees(hd),
            pass_index=pidx,
            along_m=along,
            lowered_cmd=lowered,
            speed_m_s=v_g,
            alpha_deg=alpha,
            depth_mm=depth,
            aid_mm=aid,
            fx_kn=fx,
            fy_kn=fy,
            ftl_kn=ftl,
            llp_kn=llp,
            rlp_kn=rlp,
            llr_kn=llr,
            rlr_kn=rlr,
            dzf_kn=dzf,
            dzr_kn=dzr,
            fah_mm=fah,
            rah_mm=rah,
            pitch_deg=pitch,
            omega_f_rad_s=om_f,
            omega_r_rad_s=om_r,
            slip_front=slip_f,
            slip_rear=slip_r,
            fuel_l_h=fuel,
            alt_m=alt,
            soil_k=k_soil,
            valve_active=active_arr,
        )

    def _slip_from(self, fx: Any, fy: Any) -> Any:
        """Rear-wheel slip from the pull-to-weight ratio (floats or arrays)."""
        t = self.config.tractor
        w = t.front_static_load_kn + t.rear_static_load_kn + fy
        return 0.02 + 0.28 * (fx + self.spec.soil.rolling_resistance * w) / w

    def _split(self, fx: FloatArray, fy: FloatArray, alpha: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray]:
        """Link forces (top link, lower links' horizontal total, lift rods in the
        longitudinal plane) that resolve to (fx, fy): the inverse of the
        resolution, with the top link taking the soil force's moment."""
        imp = self.config.implement
        beta, _g, theta = linkage_angles_deg(alpha, self.config.fit)
        th = np.radians(theta)
        z_arm = self.spec.soil.moment_arm_fraction * imp.tip_to_ball_mm
        ftl_x = -fx * z_arm / imp.mast_height_mm + 0.5 * fy
        ftl = ftl_x / np.cos(th)
        rx = fx - ftl_x
        ry = fy - ftl * np.sin(th)
        ab = np.radians(alpha + beta)
        ta = np.tan(np.radians(alpha))
        det = np.sin(ab) - np.cos(ab) * ta
        flr = (ry - rx * ta) / det
        fx2 = rx - flr * np.cos(ab)
        return ftl, fx2, flr


def with_hitch(spec: SimSpec, mode: HitchMode, dial: float) -> SimSpec:
    """The same run with another hitch control and dial."""
    return replace(spec, hitch=replace(spec.hitch, mode=mode, dial=dial))


# --- sensors --------------------------------------------------------------------


@dataclass
class RawChunk:
    """Raw signals of the 1 kHz chains over a chunk: volts or running pulse counts."""

    t_ns: np.ndarray
    raw: dict[str, FloatArray]
    supply_v: float
    excitation_v: float
    fuel_pulses: FloatArray  # running total at every 1 kHz sample
    dropout: np.ndarray  # encoders chain not delivering
    gnss_lost: np.ndarray


@dataclass
class SensorModel:
    """Raw sensor signals from the truth, through the inverse calibrations,
    with noise and injected faults."""

    config: Config
    faults: Sequence[Fault] = ()
    seed: int = 0
    noise_v: dict[str, float] = field(
        default_factory=lambda: {
            "LLP": 0.003,
            "RLP": 0.003,
            "FTL": 0.002,
            "LLR": 0.002,
            "RLR": 0.002,
            "ELP": 0.0005,
            "FAH": 0.0005,
            "RAH": 0.0005,
            "AID": 0.0005,
        }
    )

    def __post_init__(self) -> None:
        self._rng = np.random.default_rng([self.seed, 7])
        self._pulses = dict.fromkeys(("FOS", "FNS", "ROS", "RNS", "SOG", "FUEL"), 0.0)
        self._stuck: dict[str, float] = {}

    def _fault(self, kind: str, t_s: FloatArray) -> np.ndarray:
        m = np.zeros(t_s.shape, dtype=bool)
        for f in self.faults:
            if f.kind == kind:
                m |= f.active(t_s)
        return m

    def raw(self, tr: Truth) -> RawChunk:
        cfg = self.config
        n = tr.t_ns.size
        t_s = tr.t_ns / 1e9
        out: dict[str, FloatArray] = {}
        eng = {
            "LLP": tr.llp_kn,
            "RLP": tr.rlp_kn,
            "FTL": tr.ftl_kn,
            "LLR": tr.llr_kn,
            "RLR": tr.rlr_kn,
            "ELP": tr.alpha_deg,
            "FAH": tr.fah_mm,
            "RAH": tr.rah_mm,
            "AID": tr.aid_mm,
        }
        lift = self._fault("depth_wheel_lift", t_s)
        if lift.any():
            # the wheel rides up out of its furrow: it reads far shallower than the tine works
            eng["AID"] = np.where(lift, np.maximum(tr.aid_mm - 180.0, 0.0), tr.aid_mm)
        for ch, val in eng.items():
            if not cfg.has(ch):
                continue
            cal = cfg.cal(ch)
            volts = np.asarray(cal.to_raw(val), dtype=np.float64) + self._rng.normal(0, self.noise_v[ch], n)
            out[ch] = volts
        pin = self._fault("pin_open", t_s)
        if pin.any():
            out["LLP"] = np.where(pin, 0.02 + self._rng.normal(0, 0.002, n), out["LLP"])
        stuck = self._fault("pot_stuck", t_s)
        if stuck.any():
            first = int(np.argmax(stuck))
            held = self._stuck.setdefault("ELP", float(out["ELP"][first]))
            out["ELP"] = np.where(stuck, held, out["ELP"])
        else:
            self._stuck.pop("ELP", None)
        # encoders: running pulse counters (fractions carried, not lost)
        per_rev = 2 * math.pi
        enc = {"FOS": tr.omega_f_rad_s, "FNS": tr.omega_f_rad_s, "ROS": tr.omega_r_rad_s, "RNS": tr.omega_r_rad_s}
        for ch, om in enc.items():
            ppr = getattr(cfg.cal(ch), "pulses_per_rev", 128.0)
            out[ch] = self._count(ch, om * DT_S / per_rev * ppr)
        sog = cfg.cal("SOG")
        r_sog = (getattr(sog, "radius_mm", None) or 300.0) / 1000.0
        out["SOG"] = self._count("SOG", tr.speed_m_s * DT_S / (per_rev * r_sog) * getattr(sog, "pulses_per_rev", 128.0))
        cm3 = getattr(cfg.cal("FUEL"), "cm3_per_pulse", 1.0)
        fuel = self._count("FUEL", tr.fuel_l_h / 3.6 * DT_S / cm3)
        return RawChunk(
            t_ns=tr.t_ns,
            raw=out,
            supply_v=10.0,
            excitation_v=5.0,
            fuel_pulses=fuel,
            dropout=self._fault("encoder_dropout", t_s),
            gnss_lost=self._fault("gnss_loss", t_s),
        )

    def _count(self, ch: str, increments: FloatArray) -> FloatArray:
        total = self._pulses[ch] + np.cumsum(increments)
        self._pulses[ch] = float(total[-1])
        return np.floor(total)


# --- GNSS -------------------------------------------------------------------------


@dataclass
class GnssModel:
    """A simulated RTK receiver: position of the antenna with RTK fixed most
    of the time and spells of float."""

    field: FieldSpec
    seed: int = 0
    quality: int = 4

    def __post_init__(self) -> None:
        self._rng = np.random.default_rng([self.seed, 11])

    def fix(self, tr: Truth, k: int, lost: bool) -> dict[str, float | int]:
        """One fix from sample ``k`` of a chunk."""
        if lost:
            return {"fix_quality": 0, "satellites": int(self._rng.integers(0, 4)), "hdop": 99.9}
        r = self._rng.random()
        if self.quality == 4 and r < 0.002:
            self.quality = 5
        elif self.quality == 5 and r < 0.05:
            self.quality = 4
        sig_h, sig_v = (0.01, 0.02) if self.quality == 4 else (0.12, 0.25)
        e = float(tr.x_m[k]) + self._rng.normal(0, sig_h)
        nn = float(tr.y_m[k]) + self._rng.normal(0, sig_h)
        lat0 = math.radians(self.field.origin_lat_deg)
        lat = self.field.origin_lat_deg + math.degrees(nn / EARTH_RADIUS_M)
        lon = self.field.origin_lon_deg + math.degrees(e / (EARTH_RADIUS_M * math.cos(lat0)))
        return {
            "lat_deg": lat,
            "lon_deg": lon,
            "alt_m": float(tr.alt_m[k]) + self._rng.normal(0, sig_v),
            "fix_quality": self.quality,
            "satellites": int(self._rng.integers(13, 19)),
            "hdop": round(0.7 + 0.2 * self._rng.random(), 2),
            "speed_m_s": float(tr.speed_m_s[k]),
            "track_deg": (90.0 - float(tr.heading_deg[k])) % 360.0,
        }


def local_to_wgs84(field: FieldSpec, east_m: FloatArray, north_m: FloatArray) -> tuple[FloatArray, FloatArray]:
    """Local east/north metres to latitude/longitude (deg) about the field origin."""
    lat0 = math.radians(field.origin_lat_deg)
    lat = field.origin_lat_deg + np.degrees(north_m / EARTH_RADIUS_M)
    lon = field.origin_lon_deg + np.degrees(east_m / (EARTH_RADIUS_M * math.cos(lat0)))
    return lat, lon
