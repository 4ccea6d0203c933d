"""The linkage controller's core: chain blocks in; valve commands, derived
state and events out. ControllerCore is a single state machine (fault
windows, the hold, the law's step and the smoothing windows it reads); its
fault-clearing logic (``_control``, ``_step``, ``_clear_due``, ``law_fault``)
stays together so that changes to it read and merge as one. The numpy half of
a pass over a run of blocks is :mod:`processing.controller.batch`, the
windows :mod:`processing.controller.window`.

Blocks come one at a time (``feed``, the live node) or as a run
(``feed_many``, verification and offline recordings): a run's depth inputs,
smoothing sums and derived-state models are computed together, the rest steps
through it block by block, and the outputs are exactly those of one block at
a time (``feed`` is ``feed_many`` of one block).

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
from collections.abc import Callable, Sequence

import numpy as np

from processing.advice import AdviceParams, advise
from processing.attitude import pitch_deg
from processing.blocks import ChainBlock
from processing.chain import ModelParams
from processing.config import CHANNELS, WORK_MODES, Config
from processing.control import ControlInputs, ControlOutput
from processing.controller.batch import _Batch
from processing.controller.climb import ClimbRate
from processing.controller.estimator import LEARNT_MIN_S, DepthEstimator, Estimate, EstimatorParams
from processing.controller.law import LawState, control_step, make_law, new_state, settle_s
from processing.controller.outputs import (
    CLEAR_NS,
    IMPLAUSIBLE,
    LAW_CHAINS,
    LIFT_RATE_MM_S,
    STALE_NS,
    CommandOut,
    DerivedOut,
    EventOut,
    Outputs,
    _Fault,
)
from processing.controller.preview import Preview
from processing.controller.window import _Window
from processing.isobus_inputs import is_isobus, linkage_chain
from processing.smoothing import samples_for_ms
from processing.stats import RunningStats
from processing.traction import eec1_engine_power_kw
from processing.validity import MISSING, flag_names

#: an EEC1 engine figure counts for PDE this long (control time) after it came
ENGINE_FRESH_NS = 1_000_000_000
#: a lift is judged by how fast the smoothed predicted depth falls over this long
LIFT_BASE_NS = 250_000_000
#: the advice is worked out again at most this often (sample time): it is drawn from the pass's
#: running means, which a second moves by little, and its bisection would otherwise cost a third of
#: the controller's time at the derived rate
ADVICE_EVERY_NS = 1_000_000_000

class ControllerCore:
    """Chains in, commands/derived/events out; see the module docstring."""

    def __init__(self, config: Config, tractor: str = "", derived: bool = True) -> None:
        self.config = config
        #: called with each command as soon as it is made (the node publishes it before anything else)
        self.on_command: Callable[[CommandOut], None] | None = None
        self.publish_derived = derived
        self.tractor = tractor
        self.params = ModelParams.from_config(config)
        self.law = make_law(config)
        self.tracking = config.control.law == "tracking"
        c = config.control
        self.work_mode: str = c.work_mode
        self.set_depth_mm: float = c.set_depth_mm
        self.enabled: bool = c.enabled
        #: the isobus profile: the linkage, draught and speeds from the tractor's own messages
        #: (processing.isobus_inputs builds the linkage blocks; the retrofit's chains are absent)
        self.isobus = is_isobus(config)
        pots = linkage_chain(config)
        self.rate_hz = pots.rate_hz
        self.step = samples_for_ms(c.smoothing_step_ms, pots.rate_hz)
        self.window = samples_for_ms(c.smoothing_window_ms, pots.rate_hz)
        self.ff_window = samples_for_ms(c.feedforward_window_ms, pots.rate_hz)
        self.derived_every = max(1, round(pots.rate_hz / c.derived_rate_hz / self.step))
        self.state: LawState = new_state(self.law)
        dt_s = self.step / self.rate_hz
        #: the tracking law's estimator and preview, stepped once per control step
        self.estimator = DepthEstimator(EstimatorParams.from_config(config), dt_s=dt_s)
        #: the climb rate from GNSS altitude (the estimator's lag term; none where its sd is 0)
        self.climb = ClimbRate() if config.implement.tine_lag_sd_s > 0.0 or config.implement.tine_lag_s else None
        self.preview = Preview(dt_s=dt_s)
        self.preview_gain = c.preview_gain
        self.estimate: Estimate | None = None
        self._linkage1_mm = math.nan
        self._held_cache: dict[str, tuple[int, int, float]] = {}
        # one-step means (the estimator's inputs): depth wheel, predicted IID, IID(alpha), FAH, RAH
        self._win1 = tuple(_Window(1) for _ in range(5))
        self.latest: dict[str, ChainBlock] = {}
        self.has_aid = config.has("AID") and not self.isobus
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
        self._active = 0  #: faults with bits set (most blocks come when none is: nothing to look through)
        self.lowered = False
        self._lowered_since: int | None = None
        self.pass_id = 0
        self._pass_stats: dict[str, RunningStats] = {}
        #: (pass, sample time ns, lines) of the advice last worked out
        self._advice_at: tuple[int, int, list[str]] | None = None
        self.last_command: CommandOut | None = None
        self.counts = {"blocks": 0, "commands": 0, "rejected_requests": 0}
        self.last_depth_mm = math.nan
        self._first_t_ns: int | None = None
        #: (chain, fault name, ns of silence beyond which it is missing)
        self._stale_limits = [
            (c, c.upper(), max(3 * cc.block_samples * cc.period_ns, STALE_NS) + cc.block_samples * cc.period_ns)
            for c, cc in ((c, config.chains[c]) for c in ("pins", "links", "encoders", "fuel"))
            if not self.isobus
        ]
        self._last_pred = math.nan
        self._last_pred_t = 0
        self._pred_hist: deque[tuple[int, float]] = deque()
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
        return self.feed_many((block,))[0]

    def feed_many(self, blocks: Sequence[ChainBlock]) -> list[Outputs]:
        """Take blocks in order: what each produced, exactly as feeding them one
        at a time would (the models and the smoothing's sums of a run of blocks
        are computed together; the fault checks and the law step through them
        block by block)."""
        batch = _Batch(self, blocks) if any(b.chain == "pots" and b.n for b in blocks) else None
        outs = []
        for block in blocks:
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
            if block.gnss is not None and self.climb is not None:
                self.climb.push(block.t0_ns, block.gnss.alt_m, block.gnss.fix_quality, block.gnss.flags,
                                now_ns=self._last_step_ns)  # fmt: skip
            self._chain_flags(block, out)
            if batch is not None and block.chain == "pots" and block.n:
                self._control(batch, block, out)
            outs.append(out)
        return outs

    def _chain_flags(self, block: ChainBlock, out: Outputs) -> None:
        # what this block shows of each input: its newest sample time
        if self._active:
            names = [*block.channels, block.chain.upper(), block.chain.upper() + "_SEQ"]
            if block.chain == "gnss":
                names.append("GNSS")
            if block.chain == "pots":
                names.append("AID_PLAUSIBILITY")
            for name in names:
                f = self.faults.get(name)
                if f is not None and f.bits:
                    f.seen_ns = max(f.seen_ns, block.t_end_ns)
        for name, ch in block.channels.items() if block.flagged is not False else ():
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
            self._active += 1
            out.events.append(EventOut(first_ns, "fault_raised", name, bits, text=text))
        else:
            f.bits |= bits
            f.last_bad_ns = max(f.last_bad_ns, last_ns)
            f.seen_ns = max(f.seen_ns, last_ns)

    def _clear_due(self, out: Outputs, t_ns: int, names: tuple[str, ...] | None = None) -> None:
        """Clear every fault whose input has been seen good for CLEAR_NS since
        its last bad sample, and whose last bad sample is CLEAR_NS before ``t_ns``."""
        if not self._active:
            return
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
                self._active -= 1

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
        return bool(self._active) and any(
            f.bits and self.stops_control(n) and (t_ns is None or f.first_ns <= t_ns) for n, f in self.faults.items()
        )

    def active_fault_names(self) -> list[str]:
        if not self._active:
            return []
        return sorted(f"{n}:{'|'.join(flag_names(f.bits)) or 'implausible'}" for n, f in self.faults.items() if f.bits)

    # control ----------------------------------------------------------------

    def _stale(self, out: Outputs, t_ns: int) -> None:
        if self._first_t_ns is None:
            self._first_t_ns = t_ns
        for chain, name, limit in self._stale_limits:
            b = self.latest.get(chain)
            if b is None and t_ns - self._first_t_ns <= limit:
                continue  # starting up: the chain has had no time to deliver yet
            if b is None or t_ns - b.t_end_ns > limit:
                self._raise(out, name, MISSING, t_ns, t_ns, f"chain {chain} not delivering")

    def _control(self, batch: _Batch, pots: ChainBlock, out: Outputs) -> None:
        j = batch.next_pots()
        o, n = batch.off[j], pots.n
        t0, period = pots.t0_ns, pots.period_ns
        self._stale(out, t0)
        if self.has_aid and self.lowered and not self.tracking and batch.bad_any[j]:
            # a depth wheel far from the prediction is not measuring the tine's depth (lifted, broken arm)
            idx = np.flatnonzero(batch.bad[o : o + n])
            aid_corr, iid_pred = batch.aid_corr, batch.iid_pred
            self._raise(
                out,
                "AID_PLAUSIBILITY",
                IMPLAUSIBLE,
                t0 + int(idx[0]) * period,
                t0 + int(idx[-1]) * period,
                f"depth wheel {aid_corr[o + idx[0]]:.0f} mm against predicted {iid_pred[o + idx[0]]:.0f} mm",
            )
        # smoothing: the mean of the last `window` samples at every `step`-th sample
        self._n_seen += n
        if batch.smoothed is None:
            # the windows hold data alone (no control state): the whole run's means at once
            ends = batch.piece_ends
            batch.smoothed = (
                self._win_d.push_pieces(batch.sum_d, batch.cnt_d, ends),
                self._win_p.push_pieces(batch.sum_p, batch.cnt_p, ends),
                self._win_q.push_pieces(batch.sum_q, batch.cnt_q, ends),
                self._win_f.push_pieces(batch.sum_f, batch.cnt_f, ends),
            )
        if self.tracking and batch.steps1 is None:
            ends = batch.piece_ends
            batch.steps1 = tuple(
                w.push_pieces(sm, cn, ends)
                for w, (sm, cn) in zip(self._win1, batch.sums1(), strict=True)
            )
        d_s, p_s, q_s, f_s = batch.smoothed
        k = batch.step_off[j]
        for i, e in enumerate(batch.emits[j], k):
            self._step(t0 + e * period, d_s[i], f_s[i], p_s[i], q_s[i], batch, j, e, out, i)

    def _held_mean(self, chain: str, names: tuple[str, ...]) -> float:
        """The sum of ``names``' means over ``chain``'s latest block (held; NaN without one)."""
        b = self.latest.get(chain)
        if b is None or not b.n:
            return math.nan
        hit = self._held_cache.get(chain)
        if hit is not None and hit[0] == b.seq and hit[1] == b.t0_ns:
            return hit[2]
        v = 0.0
        for name in names:
            ch = b.channels.get(name)
            v += float(ch.value.mean()) if ch is not None and ch.value.size else math.nan
        self._held_cache[chain] = (b.seq, b.t0_ns, v)
        return v

    def _estimate(self, t_ns: int, batch: _Batch, i: int, out: Outputs) -> tuple[float, float, float]:
        """The tracking law's step of the estimator and the preview: (depth, its
        standard deviation, the preview's correction), mm; a depth wheel outside
        the estimator's gate for ``trip_steps`` steps is implausible (a fault)."""
        assert batch.steps1 is not None
        a1, p1, q1, fah1, rah1 = (w[i] for w in batch.steps1)
        p = self.params
        if not self.lowered:
            # out of work: each pass starts afresh (the compliance learned is kept)
            self.estimator.restart()
            self.preview.reset()
            if self.climb is not None:
                self.climb.reset()
        # the wheel is always tested against the estimate (while it is out of the gate it is not used, and
        # the fault is held open; back inside it, the fault clears after CLEAR_NS as any other)
        pins = self._held_mean("pots", ("DRAFT",)) if self.isobus else self._held_mean("pins", ("LLP", "RLP"))
        # the compliance is not learnt from inputs a fault holds the law on
        climb = self.climb.rate_mm_s(t_ns) if self.climb is not None else math.nan
        est = self.estimator.step(q1, p1, a1 if self.has_aid else math.nan, pins,
                                  learn=self.lowered and not self.law_fault(t_ns), climb_mm_s=climb)
        self.estimate = est
        self._linkage1_mm = q1
        if self.has_aid and self.lowered and est.implausible:
            # the depth wheel is not measuring the tine's depth (lifted, broken arm)
            self._raise(out, "AID_PLAUSIBILITY", IMPLAUSIBLE, t_ns, t_ns,
                        f"depth wheel {a1:.0f} mm against estimated {est.depth_mm:.0f} +- {est.depth_std_mm:.0f} mm")
        prev = 0.0
        if self.preview_gain:
            pitch = pitch_deg(p.fah_static - fah1, p.rah_static - rah1, p.wheelbase)
            prev = -self.preview_gain * self.preview.step(self._held_mean("encoders", ("SOG",)), pitch)
        return est.depth_mm, est.depth_std_mm, prev

    def _step(
        self,
        t_ns: int,
        depth_s: float,
        ff_s: float,
        pred_s: float,
        iid_s: float,
        batch: _Batch,
        j: int,
        e: int,
        out: Outputs,
        i: int = 0,
    ) -> None:
        self._steps += 1
        self._last_step_ns = t_ns
        self._update_lowered(t_ns, pred_s, out, iid_s)
        self._clear_due(out, t_ns)
        sd, prev = math.nan, 0.0
        if self.tracking:
            depth_s, sd, prev = self._estimate(t_ns, batch, i, out)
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
            depth_std_mm=sd,
            linkage_mm=self._linkage1_mm if self.tracking else iid_s,
            preview_mm=prev,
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
            out.derived.append(self._derived(t_ns, depth_s, batch.means(j, e)))

    def _aligned(self, b: ChainBlock | None, t: np.ndarray, names: tuple[str, ...]) -> dict[str, np.ndarray]:
        """The samples of block ``b`` (another chain's latest) nearest to the times ``t``."""
        if b is None or not b.n:
            return {n: np.full(t.size, np.nan) for n in names}
        idx = np.clip(np.rint((t - b.t0_ns) / b.period_ns).astype(np.int64), 0, b.n - 1)
        return {n: (b.channels[n].value[idx] if n in b.channels else np.full(t.size, np.nan)) for n in names}

    def _derived(self, t_ns: int, depth_s: float, means: dict[str, float]) -> DerivedOut:
        means["depth_mm"] = depth_s
        est = self.estimate if self.tracking else None
        means["depth_std_mm"] = est.depth_std_mm if est is not None else math.nan
        # running on IID and the last compliance: no depth wheel configured, or it is faulted
        means["no_depth_wheel"] = 1.0 if not self.has_aid or (est is not None and not est.aid_used) else 0.0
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
            self._advice(t_ns),
            self.work_mode,
            self.set_depth_mm,
            self.enabled,
            self.lowered,
        )

    def _advice(self, t_ns: int) -> list[str]:
        """The advice lines: the last ones again while they are younger than
        ``ADVICE_EVERY_NS`` in the same pass, else worked out anew."""
        s = self._pass_stats
        if not self.lowered or "dbp_kw" not in s or s["dbp_kw"].count < 50:
            self._advice_at = None
            return []
        at = self._advice_at
        if at is not None and at[0] == self.pass_id and 0 <= t_ns - at[1] < ADVICE_EVERY_NS:
            return list(at[2])
        lines = self._work_out_advice()
        self._advice_at = (self.pass_id, t_ns, lines)
        return list(lines)

    def _work_out_advice(self) -> list[str]:
        s = self._pass_stats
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
                    self.state = new_state(self.law, settle_s(self.law), self.state)
                    out.events.append(self._pass_event(t_ns, "pass_started"))
            else:
                self._lowered_since = None
        elif pred_s < 0.5 * sd or lifting:
            self.lowered = False
            self._lowered_since = None
            out.events.append(self._pass_event(t_ns, "pass_ended"))
            learnt = self.estimator.learnt(t_ns)
            if self.tracking and learnt.taught_s >= LEARNT_MIN_S:
                # what the depth wheel taught so far: the summary database keeps it for runs without one
                out.events.append(EventOut(t_ns, "settings_changed", channel="tine_compliance", text=learnt.text()))

    def _pass_event(self, t_ns: int, kind: str) -> EventOut:
        return EventOut(t_ns, kind, pass_id=self.pass_id, work_mode=self.work_mode, set_depth_mm=self.set_depth_mm,
                        enabled=self.enabled)
