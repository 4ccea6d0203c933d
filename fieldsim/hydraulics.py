"""The simulated hitch: one position loop that moves the lower-link angle
towards a target, and who sets the target: the tractor's own position,
draught or mixed control, or tlog's valve command.

The loop is the same for every hitch (see :class:`HydraulicsSpec`): a
target change takes effect after the dead time of its direction (lifting or
lowering); the valve opens outside a dead band and closes inside a smaller
one (its hysteresis), moves the hitch at that direction's rate, and the
closed rams leak down. tlog's valve voltage is a position command: it maps
to a target angle absolutely, through the valve's calibration (the lowering
calibration, the one tlog's set point is made with), whatever the voltage
did before, so a command that wiggles around a mean leaves the hitch at the
mean's angle.
"""

from __future__ import annotations

import math
from bisect import insort
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from fieldsim.specs import DT_S, SimSpec
from processing._num import FloatArray

if TYPE_CHECKING:
    from processing.config import Config

#: the drop into work ends once the hitch is this close to its target (mm)
DROP_DONE_MM = 5.0


@dataclass
class _Cmd:
    t_ns: int
    value: float


def _at(hist: list[_Cmd], t_ns: np.ndarray, delay_ns: int) -> list[float]:
    """The history's value in force at each ``t_ns - delay_ns``."""
    tt = np.array([c.t_ns for c in hist], dtype=np.int64)
    tv = np.array([c.value for c in hist])
    return [float(x) for x in tv[np.maximum(np.searchsorted(tt, t_ns - delay_ns, side="right") - 1, 0)]]


def _trim(hist: list[_Cmd], keep_ns: int) -> None:
    """Drop what no dead time can read any more (the value in force at ``keep_ns`` stays)."""
    i = 0
    while i + 1 < len(hist) and hist[i + 1].t_ns <= keep_ns:
        i += 1
    if i:
        del hist[:i]


class Hitch:
    """Hydraulics and hitch control, advanced chunk by chunk."""

    def __init__(self, config: Config, spec: SimSpec) -> None:
        self.config = config
        self.spec = spec
        hyd, hitch = spec.hydraulics, spec.hitch
        self.slope = config.linkage.iid_mm[1]  # mm of depth per degree
        self.alpha = hyd.raised_alpha_deg
        self.dropping = False
        self.open = False  #: the position loop's valve is open
        self._was_lowered = False
        self._targets: list[_Cmd] = [_Cmd(-(10**12), hyd.raised_alpha_deg)]
        #: tlog's commands as target angles (nan: tlog does not drive the valve)
        self._valve: list[_Cmd] = [_Cmd(-(10**12), math.nan)]
        self._f_filt = 0.0
        self._f_slow = math.nan
        self._in_work_s = 0.0
        self._work_target = hitch.dial if hitch.mode != "draught" else self._alpha_for(400.0)

    def _alpha_for(self, depth_mm: float) -> float:
        c = self.config.linkage.iid_mm
        return (depth_mm - c[0]) / c[1]

    # tlog's valve -----------------------------------------------------------

    def valve_target_deg(self, volts: float) -> float:
        """The angle the valve holds for a command voltage (deg): the inverse of
        the (linear) lowering calibration."""
        c = self.config.valve.lower_v
        return (volts - c[0]) / c[1]

    def valve_command(self, t_ns: int, volts: float, active: bool) -> None:
        """tlog's valve command issued at ``t_ns`` (sim time)."""
        if self.spec.hitch.mode != "tlog":
            return  # the tractor's own control has the valve
        a = self.valve_target_deg(volts) if active and math.isfinite(volts) else math.nan
        last = self._valve[-1].value
        if a != last and not (math.isnan(a) and math.isnan(last)):
            insort(self._valve, _Cmd(int(t_ns), a), key=lambda c: c.t_ns)

    def position_command(self, t_ns: int, alpha_deg: float) -> None:
        """A remote position command through the tractor's ECU (ISO 11783-7's
        65090) from ``t_ns``: the hitch's target angle (deg), nan to hand the
        hitch back to the tractor's own control. It takes the place of tlog's
        valve (the same position loop, the same dead times)."""
        last = self._valve[-1].value
        if alpha_deg != last and not (math.isnan(alpha_deg) and math.isnan(last)):
            insort(self._valve, _Cmd(int(t_ns), alpha_deg), key=lambda c: c.t_ns)

    # the hydraulics ---------------------------------------------------------

    def move(self, t_ns: np.ndarray, lowered: np.ndarray) -> tuple[FloatArray, np.ndarray]:
        """The lower-link angle (deg) over a chunk, and where tlog's valve drove it."""
        hyd = self.spec.hydraulics
        n = t_ns.size
        dl, dr = int(hyd.lower_delay_s * 1e9), int(hyd.lift_delay_s * 1e9)
        own_l, own_r = _at(self._targets, t_ns, dl), _at(self._targets, t_ns, dr)
        tlog_l, tlog_r = _at(self._valve, t_ns, dl), _at(self._valve, t_ns, dr)
        active = np.zeros(n, dtype=bool)
        out: list[float] = [0.0] * n
        a, slope, gain = self.alpha, self.slope, hyd.gain_per_s
        # rates and bands in degrees (per sample)
        k_dt = DT_S / slope
        lift, lower = hyd.lift_rate_mm_s * k_dt, hyd.lower_rate_mm_s * k_dt
        drop, up = hyd.drop_rate_mm_s * k_dt, hyd.raise_rate_mm_s * k_dt
        leak = hyd.leak_mm_min / 60.0 * k_dt
        band_open = hyd.deadband_mm / slope
        band_close = max(hyd.deadband_mm - hyd.hysteresis_mm, 0.0) / slope
        g = gain * DT_S
        done = DROP_DONE_MM / slope
        dropping, was, is_open = self.dropping, self._was_lowered, self.open
        low = lowered.tolist()
        for k in range(n):
            lk = low[k]
            if lk and not was:
                dropping = True
            was = lk
            # a lowering takes effect after the lowering dead time, a lift after the lifting one
            tgt_l, tgt_r = tlog_l[k], tlog_r[k]
            if lk and (tgt_l == tgt_l or tgt_r == tgt_r):  # tlog drives; the operator's lift switch overrides it
                active[k] = True
                if tgt_l != tgt_l or tgt_r != tgt_r:  # taking over or handing back: whichever is in force
                    tgt_l = tgt_r = tgt_l if tgt_l == tgt_l else tgt_r
            else:
                tgt_l, tgt_r = own_l[k], own_r[k]
            tgt = tgt_l if tgt_l > a else tgt_r if tgt_r < a else a
            e = tgt - a
            ae = e if e > 0.0 else -e
            if is_open:
                is_open = ae > band_close
            else:
                is_open = ae > band_open or dropping
            if not is_open:
                a += leak  # the closed rams creep down under the load
            elif e > 0.0:
                step = g * e
                cap = drop if dropping else lower
                a += step if step < cap else cap
                if dropping and tgt - a < done:
                    dropping = False
            elif e < 0.0:
                step = g * e
                cap = lift if lk else up
                a += step if step > -cap else -cap
            out[k] = a
        keep = int(t_ns[-1]) - 2 * max(dl, dr)
        _trim(self._valve, keep)
        self.alpha, self.dropping, self._was_lowered, self.open = a, dropping, was, is_open
        return np.array(out), active

    # the tractor's own control ----------------------------------------------

    def control(self, t_ns: np.ndarray, lowered: np.ndarray, pins_kn: FloatArray) -> None:
        """The tractor's own hitch control over a chunk, every 10 ms: new
        targets into the history the hydraulics read with their dead times."""
        hitch, hyd = self.spec.hitch, self.spec.hydraulics
        a_f = math.exp(-DT_S / hitch.draught_filter_s)
        f_filt = _lowpass(pins_kn, self._f_filt, a_f)
        self._f_filt = float(f_filt[-1])
        alpha_max = self.config.linkage.alpha_max_deg
        targets = self._targets
        for k in range(9, t_ns.size, 10):
            if not lowered[k]:
                target = hyd.raised_alpha_deg
                self._f_slow, self._in_work_s = math.nan, 0.0
            elif hitch.mode == "draught":
                # the error relative to the set draught: the loop answers percentages
                e = (float(f_filt[k]) - hitch.dial) / max(abs(hitch.dial), 1.0)
                if abs(e) > hitch.deadband:
                    e -= math.copysign(hitch.deadband, e)
                    self._work_target -= hitch.draught_gain_deg_s * e * 0.01
                    self._work_target = min(max(self._work_target, -5.0), alpha_max)
                target = self._work_target
            elif hitch.mode == "mixed":
                # deviations from the pass's running mean draught (the mean of the pass so far, then over the
                # last mix_window_s), counted from when the drop into work is done: the draught of the drop
                # itself is no reference
                ff = float(f_filt[k])
                if self.dropping:
                    target = hitch.dial
                else:
                    self._in_work_s += 0.01
                    if not math.isfinite(self._f_slow):
                        self._f_slow = ff
                    self._f_slow += (ff - self._f_slow) * 0.01 / min(hitch.mix_window_s, max(self._in_work_s, 0.5))
                    target = hitch.dial - hitch.mix_gain_deg * (ff - self._f_slow) / max(abs(self._f_slow), 1.0)
                    target = min(max(target, -5.0), alpha_max)
            else:  # position, and tlog's fallback when it is not driving
                target = hitch.dial
            if target != targets[-1].value:
                targets.append(_Cmd(int(t_ns[k]), target))
        # keep what the longer dead time may still read
        _trim(targets, int(t_ns[-1]) - 2 * int(max(hyd.lift_delay_s, hyd.lower_delay_s) * 1e9))


def _lowpass(u: FloatArray, y_prev: float, a: float) -> FloatArray:
    """y_k = a y_{k-1} + (1 - a) u_k over an array: a first-order lag."""
    return ar1((1.0 - a) * u, y_prev, a)


def ar1(e: FloatArray, y_prev: float, a: float) -> FloatArray:
    """y_k = a y_{k-1} + e_k, vectorised (in pieces of 256 samples, so that
    a^k stays far from underflow)."""
    n = e.size
    if a < 0.5:  # a lag far shorter than a sample: a^k would underflow
        out = np.empty(n)
        y = y_prev
        for i, v in enumerate(e.tolist()):
            y = a * y + v
            out[i] = y
        return out
    if n > 256:
        out = np.empty(n)
        for lo in range(0, n, 256):
            out[lo : lo + 256] = ar1(e[lo : lo + 256], y_prev, a)
            y_prev = float(out[min(lo + 256, n) - 1])
        return out
    p = a ** np.arange(1, n + 1)
    return np.asarray(p * (y_prev + np.cumsum(e / p)), dtype=np.float64)


def lowpass(u: FloatArray, y_prev: float, tau_s: float) -> FloatArray:
    """A first-order lag of time constant ``tau_s`` over a chunk of 1 kHz samples."""
    if tau_s <= 2e-4:
        return u.copy()
    return _lowpass(u, y_prev, math.exp(-DT_S / tau_s))
