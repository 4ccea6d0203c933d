"""The linkage controller's core: chain blocks in; valve commands, derived
state and events out. One module on purpose, past 400 lines: ControllerCore is
a single state machine (fault windows, the hold, the law's step and the
smoothing window it reads), and its fault-clearing logic (``_control``,
``_step``, ``_clear_due``, ``law_fault``, ``_Window``) stays together so that
changes to it read and merge as one.

No clock (time is the samples' time), no I/O: the live Zenoh node, ``sim
compare`` and replay verification all drive this class. The outputs' types and
the fail-safe's constants are in :mod:`processing.controller.outputs`.

Control runs on the potentiometer chain's samples (the linkage position and
depth), every sample evaluated by the models at the chain's rate (1 kHz);
the other chains' latest samples are held. The measured depth (depth wheel
corrected for pitch, or the predicted IID without a depth wheel) is smoothed
by a moving average with a value every ``smoothing_step_ms``, and the control
law steps on each value. Feed-forward of the pitch- and sinkage-predicted
depth change is smoothed the same way.

Fail-safe: a flagged sample on any linkage channel (pins, links,
potentiometers), a linkage chain that stops delivering, or a depth wheel that
disagrees with the prediction by more than ``PLAUSIBLE_MM`` raises a fault and
makes the law hold its last good command until the input has been good for
``CLEAR_NS``. After a fault that stops the law clears, the law holds on
until its smoothing windows hold samples from after the clearing alone (a
moving average still full of a lifted depth wheel's readings would be taken
for a shallow implement and answered by lowering it), and then waits for the
linkage afresh before it corrects. Faults of display-only chains (encoders, fuel, GNSS)
are raised and cleared as events but do not stop depth control: holding the
linkage because the GNSS lost its fix would be the wrong call.
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Callable
from typing import Any

import numpy as np

from processing.advice import AdviceParams, advise
from processing.blocks import ChainBlock
from processing.chain import Channels, Derived, ModelParams, depth_inputs, evaluate
from processing.config import CHANNELS, WORK_MODES, Config
from processing.control import ControlInputs, ControlLaw, ControlOutput, ControlState, control_step
from processing.controller.outputs import (
    CLEAR_NS,
    IMPLAUSIBLE,
    LAW_CHAINS,
    LIFT_RATE_MM_S,
    PLAUSIBLE_MM,
    STALE_NS,
    CommandOut,
    DerivedOut,
    EventOut,
    Outputs,
    _Fault,
)
from processing.smoothing import samples_for_ms
from processing.stats import RunningStats
from processing.traction import eec1_engine_power_kw
from processing.validity import MISSING, flag_names

#: an EEC1 engine figure counts for PDE this long (control time) after it came
ENGINE_FRESH_NS = 1_000_000_000
#: a lift is judged by how fast the smoothed predicted depth falls over this long
LIFT_BASE_NS = 250_000_000

_DISPLAY_FIELDS = (
    "fx_kn", "fy_kn", "dzf_kn", "dzr_kn", "pitch_deg", "sinkage_mm", "aid_corr_mm", "iid_pred_mm",
    "slip_front", "slip_rear", "dbp_kw", "pde", "fuel_l_h", "work_rate_ha_h",
)  # fmt: skip


class ControllerCore:
    """Chains in, commands/derived/events out; see the module docstring."""

    def __init__(self, config: Config, tractor: str = "", derived: bool = True) -> None:
        self.config = config
        #: called with each command as soon as it is made (the node publishes it before anything else)
        self.on_command: Callable[[CommandOut], None] | None = None
        self._blk_t = np.zeros(0, dtype=np.int64)
        self._blk_pots: dict[str, np.ndarray] = {}
        self._blk_derived: Derived[Any] | None = None
        self.publish_derived = derived
        self.tractor = tractor
        self.params = ModelParams.from_config(config)
        self.law = ControlLaw.from_config(config)
        c = config.control
        self.work_mode: str = c.work_mode
        self.set_depth_mm: float = c.set_depth_mm
        self.enabled: bool = c.enabled
        pots = config.chains["pots"]
        self.rate_hz = pots.rate_hz
        self.step = samples_for_ms(c.smoothing_step_ms, pots.rate_hz)
        self.window = samples_for_ms(c.smoothing_window_ms, pots.rate_hz)
        self.ff_window = samples_for_ms(c.feedforward_window_ms, pots.rate_hz)
        self.derived_every = max(1, round(pots.rate_hz / c.derived_rate_hz / self.step))
        self.state = ControlState()
        self.latest: dict[str, ChainBlock] = {}
        self.has_aid = config.has("AID")
        # windows are whole control steps (the published law: a value every 10 ms)
        self._win_d = _Window(round(self.window / self.step))
        self._win_p = _Window(round(self.window / self.step))
        self._win_q = _Window(round(self.window / self.step))  # IID(alpha) alone: the linkage's own movement
        self._win_f = _Window(round(self.ff_window / self.step))
        #: the law acts again only from this sample time: the latest law fault's clearing plus the longest window
        self._law_ready_ns = 0
        self._depth_window_ns = self.window * pots.period_ns
        self._ff_window_ns = self.ff_window * pots.period_ns if c.feedforward else 0
        self._n_seen = 0
        self._steps = 0
        self.faults: dict[str, _Fault] = {}
        self.lowered = False
        self._lowered_since: int | None = None
        self.pass_id = 0
        self._pass_stats: dict[str, RunningStats] = {}
        self.last_command: CommandOut | None = None
        self.counts = {"blocks": 0, "commands": 0, "rejected_requests": 0}
        self.last_depth_mm = math.nan
        self._blk_sog = np.zeros(0)
        self._first_t_ns: int | None = None
        #: (chain, fault name, ns of silence beyond which it is missing)
        self._stale_limits = [
            (c, c.upper(), max(3 * cc.block_samples * cc.period_ns, STALE_NS) + cc.block_samples * cc.period_ns)
            for c, cc in ((c, config.chains[c]) for c in ("pins", "links", "encoders", "fuel"))
        ]
        self._last_pred = math.nan
        self._last_pred_t = 0
        self._pred_hist: deque[tuple[int, float]] = deque()
        self._blk_alpha = np.zeros(0)
        #: the engine's power from J1939 EEC1 (kW) and the control time it came at
        self._engine_kw = math.nan
        self._engine_seen_ns: int | None = None
        self._last_step_ns = 0

    # settings --------------------------------------------------------------

    def request(
        self,
        t_ns: int,
        work_mode: str | None = None,
        set_depth_mm: float | None = None,
        enabled: bool | None = None,
        origin: str = "",
    ) -> list[EventOut]:
        """Change settings live; an invalid request changes nothing and is an event."""
        problems = []
        if work_mode is not None and work_mode not in WORK_MODES:
            problems.append(f"unknown work mode {work_mode!r}")
        if set_depth_mm is not None and not (math.isfinite(set_depth_mm) and 0.0 < set_depth_mm <= 800.0):
            problems.append(f"set depth {set_depth_mm!r} mm outside 0-800 mm")
        if problems:
            self.counts["rejected_requests"] += 1
            return [EventOut(t_ns, "rejected_input", text=f"{origin or 'request'}: " + "; ".join(problems))]
        out = []
        if work_mode is not None and work_mode != self.work_mode:
            self.work_mode = work_mode
            out.append(self._settings_event(t_ns, "mode_changed", origin))
        changed = False
        if set_depth_mm is not None and set_depth_mm != self.set_depth_mm:
            self.set_depth_mm = float(set_depth_mm)
            changed = True
        if enabled is not None and enabled != self.enabled:
            self.enabled = bool(enabled)
            changed = True
        if changed:
            out.append(self._settings_event(t_ns, "settings_changed", origin))
        return out

    def _settings_event(self, t_ns: int, kind: str, origin: str) -> EventOut:
        return EventOut(
            t_ns, kind, work_mode=self.work_mode, set_depth_mm=self.set_depth_mm, enabled=self.enabled, text=origin
        )

    # blocks ----------------------------------------------------------------

    def engine(self, speed_rpm: float, actual_torque_pct: float) -> None:
        """The engine's speed (rpm) and actual percent torque (of the reference
        torque, ``tractor.engine_torque_nm``) from J1939 EEC1: PDE is then taken
        from the power the engine delivers, for ``ENGINE_FRESH_NS`` of control time."""
        ok = math.isfinite(speed_rpm) and math.isfinite(actual_torque_pct) and speed_rpm > 0.0
        tr = self.config.tractor
        self._engine_kw = eec1_engine_power_kw(speed_rpm, actual_torque_pct, tr.engine_torque_nm) if ok else math.nan
        self._engine_seen_ns = self._last_step_ns

    def feed(self, block: ChainBlock) -> Outputs:
        """Take one block; control steps run on potentiometer blocks."""
        self.counts["blocks"] += 1
        out = Outputs()
        prev = self.latest.get(block.chain)
        if prev is not None and block.seq != prev.seq + 1 and block.seq > prev.seq:
            self._raise(
                out,
                block.chain.upper() + "_SEQ",
                MISSING,
                block.t0_ns,
                block.t0_ns,
                f"{block.seq - prev.seq - 1} message(s) lost on chain {block.chain}",
            )
        self.latest[block.chain] = block
        self._chain_flags(block, out)
        if block.chain == "pots" and block.n:
            self._control(block, out)
        return out

    def _chain_flags(self, block: ChainBlock, out: Outputs) -> None:
        # what this block shows of each input: its newest sample time
        if any(f.bits for f in self.faults.values()):
            names = [*block.channels, block.chain.upper(), block.chain.upper() + "_SEQ"]
            if block.chain == "gnss":
                names.append("GNSS")
            if block.chain == "pots":
                names.append("AID_PLAUSIBILITY")
            for name in names:
                f = self.faults.get(name)
                if f is not None and f.bits:
                    f.seen_ns = max(f.seen_ns, block.t_end_ns)
        for name, ch in block.channels.items():
            if ch.flags.size and ch.flags.any():
                idx = np.flatnonzero(ch.flags)
                bits = int(np.bitwise_or.reduce(ch.flags[idx]))
                t = block.t0_ns + idx * block.period_ns
                self._raise(out, name, bits, int(t[0]), int(t[-1]), ", ".join(flag_names(bits)))
        if block.gnss is not None and block.gnss.flags:
            bits = block.gnss.flags
            self._raise(out, "GNSS", bits, block.t0_ns, block.t0_ns, ", ".join(flag_names(bits)) or "no fix")
        if block.chain in ("encoders", "fuel", "gnss"):
            self._clear_due(out, block.t_end_ns, (block.chain.upper(), *block.channels, "GNSS"))

    def _raise(self, out: Outputs, name: str, bits: int, first_ns: int, last_ns: int, text: str) -> None:
        """Bad input from ``first_ns`` to ``last_ns``: raise (once) and hold the fault open."""
        f = self.faults.get(name)
        if f is None or not f.bits:
            self.faults[name] = _Fault(bits, first_ns, last_ns, last_ns)
            out.events.append(EventOut(first_ns, "fault_raised", name, bits, text=text))
        else:
            f.bits |= bits
            f.last_bad_ns = max(f.last_bad_ns, last_ns)
            f.seen_ns = max(f.seen_ns, last_ns)

    def _clear_due(self, out: Outputs, t_ns: int, names: tuple[str, ...] | None = None) -> None:
        """Clear every fault whose input has been seen good for CLEAR_NS since
        its last bad sample, and whose last bad sample is CLEAR_NS before ``t_ns``."""
        for name, f in self.faults.items():
            if (
                f.bits
                and (names is None or name in names)
                and t_ns - f.last_bad_ns >= CLEAR_NS
                and f.seen_ns - f.last_bad_ns >= CLEAR_NS
            ):
                out.events.append(EventOut(t_ns, "fault_cleared", name, f.bits, text=", ".join(flag_names(f.bits))))
                if self.stops_control(name):
                    self._law_ready_ns = max(self._law_ready_ns, t_ns + self.flush_ns(name))
                f.bits = 0

    @staticmethod
    def stops_control(name: str) -> bool:
        """Whether a fault of this name makes the law hold."""
        if CHANNELS.get(name) in LAW_CHAINS:
            return True
        return name.split("_")[0] in ("PINS", "LINKS", "POTS", "AID")

    def flush_ns(self, name: str) -> int:
        """How long after a law fault of this name clears its bad samples can
        still sit in the law's windows (ns): the depth window, and the longer
        feed-forward window where the fault was on an input of the pitch
        prediction (linkage position, axle heights)."""
        ff_input = name in ("ELP", "FAH", "RAH") or name.startswith("POTS")
        return max(self._depth_window_ns, self._ff_window_ns if ff_input else 0)

    def law_fault(self, t_ns: int | None = None) -> bool:
        """True while any fault that stops depth control is active (at ``t_ns``)."""
        return any(
            f.bits and self.stops_control(n) and (t_ns is None or f.first_ns <= t_ns) for n, f in self.faults.items()
        )

    def active_fault_names(self) -> list[str]:
        return sorted(f"{n}:{'|'.join(flag_names(f.bits)) or 'implausible'}" for n, f in self.faults.items() if f.bits)

    # control ----------------------------------------------------------------

    def _aligned(self, chain: str, t: np.ndarray, names: tuple[str, ...]) -> dict[str, np.ndarray]:
        b = self.latest.get(chain)
        if b is None or not b.n:
            return {n: np.full(t.size, np.nan) for n in names}
        idx = np.clip(np.rint((t - b.t0_ns) / b.period_ns).astype(np.int64), 0, b.n - 1)
        return {n: (b.channels[n].value[idx] if n in b.channels else np.full(t.size, np.nan)) for n in names}

    def _stale(self, out: Outputs, t_ns: int) -> None:
        if self._first_t_ns is None:
            self._first_t_ns = t_ns
        for chain, name, limit in self._stale_limits:
            b = self.latest.get(chain)
            if b is None and t_ns - self._first_t_ns <= limit:
                continue  # starting up: the chain has had no time to deliver yet
            if b is None or t_ns - b.t_end_ns > limit:
                self._raise(out, name, MISSING, t_ns, t_ns, f"chain {chain} not delivering")

    def _control(self, pots: ChainBlock, out: Outputs) -> None:
        t = pots.times_ns()
        n = pots.n
        pv = {
            name: (pots.channels[name].value if name in pots.channels else np.full(n, np.nan))
            for name in ("ELP", "FAH", "RAH", "AID")
        }
        # what the law needs first (the command goes out before the display's figures are made)
        iid, iid_pred, aid_corr = depth_inputs(pv["ELP"], pv["FAH"], pv["RAH"], pv["AID"], self.params)
        self._blk_t, self._blk_pots, self._blk_derived = t, pv, None
        depth = aid_corr if self.has_aid else iid_pred
        ff = iid_pred - iid
        depth = np.where(np.isfinite(depth), depth, np.nan)
        self._stale(out, int(t[0]))
        if self.has_aid and self.lowered:
            # a depth wheel far from the prediction is not measuring the tine's depth (lifted, broken arm)
            bad = np.abs(aid_corr - iid_pred) > PLAUSIBLE_MM
            if bad.any():
                idx = np.flatnonzero(bad)
                self._raise(
                    out,
                    "AID_PLAUSIBILITY",
                    IMPLAUSIBLE,
                    int(t[idx[0]]),
                    int(t[idx[-1]]),
                    f"depth wheel {aid_corr[idx[0]]:.0f} mm against predicted {iid_pred[idx[0]]:.0f} mm",
                )
        # smoothing: the mean of the last `window` samples at every `step`-th sample
        first = (-self._n_seen - 1) % self.step
        emits = np.arange(first, n, self.step)
        self._n_seen += n
        d_s = self._win_d.push(depth, emits)
        p_s = self._win_p.push(iid_pred, emits)
        q_s = self._win_q.push(iid, emits)
        f_s = self._win_f.push(ff, emits)
        for i, e in enumerate(emits.tolist()):
            self._step(int(t[e]), d_s[i], f_s[i], p_s[i], e, out, q_s[i])

    def _step(
        self, t_ns: int, depth_s: float, ff_s: float, pred_s: float, e: int, out: Outputs, iid_s: float = math.nan
    ) -> None:
        self._steps += 1
        self._last_step_ns = t_ns
        self._update_lowered(t_ns, pred_s, out, iid_s)
        self._clear_due(out, t_ns)
        # a window still holding samples from before a law fault cleared is not yet a measurement
        fault = self.law_fault(t_ns) or t_ns < self._law_ready_ns
        inp = ControlInputs(
            depth_mm=depth_s,
            set_depth_mm=self.set_depth_mm,
            work_mode=self.work_mode,
            enabled=self.enabled,
            lowered=self.lowered,
            fault=fault,
            new_value=True,
            dt_s=self.step / self.rate_hz,
            feedforward_mm=ff_s if math.isfinite(ff_s) else 0.0,
        )
        res: ControlOutput
        res, self.state = control_step(self.law, self.state, inp)
        self.last_depth_mm = depth_s
        cmd = CommandOut(
            t_ns=t_ns,
            command_v=res.command_v,
            active=res.active,
            holding=res.holding,
            correcting=res.correcting,
            depth_mm=depth_s,
            set_depth_mm=self.set_depth_mm,
            work_mode=self.work_mode,
            band_lo_mm=res.band_lo_mm,
            band_hi_mm=res.band_hi_mm,
            feedforward_mm=ff_s,
        )
        self.last_command = cmd
        self.counts["commands"] += 1
        out.commands.append(cmd)
        if self.on_command is not None:
            self.on_command(cmd)
        if self.publish_derived and self._steps % self.derived_every == 0:
            out.derived.append(self._derived(t_ns, depth_s, self._full(), e))

    def _full(self) -> Derived[Any]:
        """Every model over the current pots block, the other chains' samples held (made when needed)."""
        if self._blk_derived is not None:
            return self._blk_derived
        t, pv = self._blk_t, self._blk_pots
        v = dict(pv)
        v.update(self._aligned("pins", t, ("LLP", "RLP")))
        v.update(self._aligned("links", t, ("FTL", "LLR", "RLR")))
        v.update(self._aligned("encoders", t, ("FOS", "FNS", "ROS", "RNS", "SOG")))
        v.update(self._aligned("fuel", t, ("FUEL",)))
        ch = Channels(
            llp_kn=v["LLP"],
            rlp_kn=v["RLP"],
            ftl_kn=v["FTL"],
            llr_kn=v["LLR"],
            rlr_kn=v["RLR"],
            alpha_deg=v["ELP"],
            fah_mm=v["FAH"],
            rah_mm=v["RAH"],
            aid_mm=v["AID"],
            fos_rad_s=v["FOS"],
            fns_rad_s=v["FNS"],
            ros_rad_s=v["ROS"],
            rns_rad_s=v["RNS"],
            sog_m_s=v["SOG"],
            fuel_l_h=v["FUEL"],
        )
        self._blk_sog, self._blk_alpha = v["SOG"], v["ELP"]
        self._blk_derived = evaluate(ch, self.params)
        return self._blk_derived

    def _derived(self, t_ns: int, depth_s: float, d: Derived[Any], e: int) -> DerivedOut:
        lo = max(0, e - self.step * self.derived_every + 1)
        means = {f: _mean(getattr(d, f)[lo : e + 1]) for f in _DISPLAY_FIELDS}
        means["depth_mm"] = depth_s
        means["alpha_deg"] = _mean(self._blk_alpha[lo : e + 1])
        means["speed_m_s"] = _mean(self._blk_sog[lo : e + 1])
        wr = means["work_rate_ha_h"]
        means["fuel_l_ha"] = means["fuel_l_h"] / wr if wr and wr > 1e-6 else math.nan
        # PDE from the engine's own power where EEC1 tells it; else the fixed engine point (the chain's)
        fresh = self._engine_seen_ns is not None and t_ns - self._engine_seen_ns <= ENGINE_FRESH_NS
        eng = self._engine_kw if fresh else math.nan
        means["engine_kw"] = eng
        means["pde_engine"] = 1.0 if math.isfinite(eng) and eng > 1.0 else 0.0
        if means["pde_engine"]:
            means["pde"] = means["dbp_kw"] / eng
        if self.lowered:
            for k in ("dbp_kw", "fx_kn", "fy_kn", "speed_m_s", "slip_rear"):
                if math.isfinite(means[k]):
                    self._pass_stats.setdefault(k, RunningStats()).update(means[k])
        return DerivedOut(
            t_ns,
            means,
            self.active_fault_names(),
            self._advice(),
            self.work_mode,
            self.set_depth_mm,
            self.enabled,
            self.lowered,
        )

    def _advice(self) -> list[str]:
        s = self._pass_stats
        if not self.lowered or "dbp_kw" not in s or s["dbp_kw"].count < 50:
            return []
        imp, tr = self.config.implement, self.config.tractor

        def mean(k: str) -> float:
            return s[k].mean if k in s else math.nan

        fy = mean("fy_kn")
        params = AdviceParams(
            wheel_power_kw=tr.wheel_power_kw,
            width_m=imp.width_m,
            tines=imp.tines,
            tine_options=imp.tine_counts,
            max_speed_km_h=imp.max_speed_km_h,
            speed_a=imp.draught_speed_a,
            speed_c=imp.draught_speed_c,
            motion_resistance_kn=tr.motion_resistance * (tr.weight_kn + (fy if math.isfinite(fy) else 0.0)),
        )
        return advise(mean("dbp_kw"), mean("fx_kn"), mean("speed_m_s"), mean("slip_rear"), params).lines()

    def _update_lowered(self, t_ns: int, pred_s: float, out: Outputs, iid_s: float = math.nan) -> None:
        """In work: the predicted depth at half the set depth or more for a
        second. Out of work at once when it falls below half, or when the
        linkage lifts the implement faster than a correction ever moves it (the
        operator is lifting): the law must not correct a lift as if the soil had
        pushed the tine up. The lift is judged on IID(alpha) alone over
        LIFT_BASE_NS: the predicted depth carries the axle-height sensors'
        bounce (the study's IID spread is twice the depth wheel's), which over a
        smoothing step can look like a lift."""
        sd = self.set_depth_mm
        if not math.isfinite(pred_s):
            return
        q = iid_s if math.isfinite(iid_s) else pred_s
        hist = self._pred_hist
        hist.append((t_ns, q))
        while len(hist) > 2 and t_ns - hist[1][0] >= LIFT_BASE_NS:
            hist.popleft()
        t0, q0 = hist[0]
        rate = (q - q0) / ((t_ns - t0) / 1e9) if t_ns > t0 else 0.0
        self._last_pred, self._last_pred_t = pred_s, t_ns
        lifting = rate < -LIFT_RATE_MM_S
        if not self.lowered:
            if pred_s >= 0.5 * sd and not lifting:
                if self._lowered_since is None:
                    self._lowered_since = t_ns
                elif t_ns - self._lowered_since >= 1_000_000_000:
                    self.lowered = True
                    self.pass_id += 1
                    self._pass_stats = {}
                    # each pass starts from the set depth: no correction carried over the headland
                    self.state = ControlState(wait_s=self.law.settle_s)
                    out.events.append(self._pass_event(t_ns, "pass_started"))
            else:
                self._lowered_since = None
        elif pred_s < 0.5 * sd or lifting:
            self.lowered = False
            self._lowered_since = None
            out.events.append(self._pass_event(t_ns, "pass_ended"))

    def _pass_event(self, t_ns: int, kind: str) -> EventOut:
        return EventOut(t_ns, kind, pass_id=self.pass_id, work_mode=self.work_mode, set_depth_mm=self.set_depth_mm,
                        enabled=self.enabled)


def _mean(a: np.ndarray) -> float:
    """Mean of the finite values; NaN when there are none."""
    if not a.size:
        return math.nan
    s = float(a.sum())
    if math.isfinite(s):
        return s / a.size
    f = a[np.isfinite(a)]
    return float(f.mean()) if f.size else math.nan


class _Window:
    """Moving mean of the finite values over the last ``steps`` control steps,
    taken at the end of each step. Keeps one (sum, count) per step, so a block
    costs a few operations per step, whatever the window's length."""

    def __init__(self, steps: int) -> None:
        self.steps = max(1, steps)
        self._parts: deque[tuple[float, int]] = deque()
        self._sum = 0.0
        self._count = 0
        self._carry = (0.0, 0)  # the current step's samples from earlier blocks

    def push(self, a: np.ndarray, at: np.ndarray) -> list[float]:
        """Add a block; ``at`` are the block indices where steps end."""
        out: list[float] = []
        start = 0
        cs, cc = self._carry
        for e in at.tolist():
            seg = a[start : e + 1]
            tot = float(seg.sum())
            if math.isfinite(tot):
                cs, cc = cs + tot, cc + seg.size
            else:
                fin = seg[np.isfinite(seg)]
                cs, cc = cs + float(fin.sum()), cc + fin.size
            self._parts.append((cs, cc))
            self._sum += cs
            self._count += cc
            if len(self._parts) > self.steps:
                old_s, old_c = self._parts.popleft()
                self._sum -= old_s
                self._count -= old_c
            out.append(self._sum / self._count if self._count else math.nan)
            cs, cc = 0.0, 0
            start = e + 1
        rest = a[start:]
        if rest.size:
            tot = float(rest.sum())
            if not math.isfinite(tot):
                rest = rest[np.isfinite(rest)]
                tot = float(rest.sum())
            cs, cc = cs + tot, cc + rest.size
        self._carry = (cs, cc)
        return out
