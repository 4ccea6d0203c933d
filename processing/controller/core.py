"""The linkage controller's core: chain blocks in; valve commands, derived
state and events out. One module on purpose, past 400 lines: ControllerCore is
a single state machine (fault windows, the hold, the law's step and the
smoothing window it reads), and its fault-clearing logic (``_control``,
``_step``, ``_clear_due``, ``law_fault``, ``_Window``) stays together so that
changes to it read and merge as one; ``_Batch`` is the numpy half of one
pass over a run of blocks, and must stay in step with it.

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
from bisect import bisect_left
from collections import deque
from collections.abc import Callable, Sequence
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
#: the advice is worked out again at most this often (sample time): it is drawn from the pass's
#: running means, which a second moves by little, and its bisection would otherwise cost a third of
#: the controller's time at the derived rate
ADVICE_EVERY_NS = 1_000_000_000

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
        if self.has_aid and self.lowered and batch.bad_any[j]:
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
        d_s, p_s, q_s, f_s = batch.smoothed
        k = batch.step_off[j]
        for i, e in enumerate(batch.emits[j], k):
            self._step(t0 + e * period, d_s[i], f_s[i], p_s[i], q_s[i], batch, j, e, out)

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
            out.derived.append(self._derived(t_ns, depth_s, batch.means(j, e)))

    def _aligned(self, b: ChainBlock | None, t: np.ndarray, names: tuple[str, ...]) -> dict[str, np.ndarray]:
        """The samples of block ``b`` (another chain's latest) nearest to the times ``t``."""
        if b is None or not b.n:
            return {n: np.full(t.size, np.nan) for n in names}
        idx = np.clip(np.rint((t - b.t0_ns) / b.period_ns).astype(np.int64), 0, b.n - 1)
        return {n: (b.channels[n].value[idx] if n in b.channels else np.full(t.size, np.nan)) for n in names}

    def _derived(self, t_ns: int, depth_s: float, means: dict[str, float]) -> DerivedOut:
        means["depth_mm"] = depth_s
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


def _sums(a: np.ndarray, starts: list[int], stops: list[int]) -> list[float]:
    """``float(a[s:e].sum())`` for each (start, stop), bit for bit: slices of
    one length are summed as the rows of one array, which numpy adds exactly
    as it adds each slice alone (pairwise, from the first element)."""
    if len(starts) <= 4:
        return [float(a[s:e].sum()) for s, e in zip(starts, stops, strict=True)]
    st = np.asarray(starts, dtype=np.int64)
    ln = np.asarray(stops, dtype=np.int64) - st
    out = np.empty(st.size)
    for length in np.unique(ln).tolist():
        m = ln == length
        if length == 0:
            out[m] = 0.0
            continue
        out[m] = a[st[m][:, None] + np.arange(length)].sum(axis=1)
    return out.tolist()


def _piece_sums(a: np.ndarray, starts: list[int], stops: list[int]) -> tuple[list[float], list[int]]:
    """(sum, count) of the finite values of each slice: the plain sum where it
    is finite, else the sum of the finite values alone (as ``_Window.push``)."""
    sums = _sums(a, starts, stops)
    counts = [e - s for s, e in zip(starts, stops, strict=True)]
    for i, v in enumerate(sums):
        if not math.isfinite(v):
            seg = a[starts[i] : stops[i]]
            fin = seg[np.isfinite(seg)]
            sums[i], counts[i] = float(fin.sum()), int(fin.size)
    return sums, counts


def _means(a: np.ndarray, starts: list[int], stops: list[int]) -> list[float]:
    """``_mean(a[s:e])`` for each (start, stop)."""
    out = _sums(a, starts, stops)
    for i, v in enumerate(out):
        n = stops[i] - starts[i]
        out[i] = v / n if math.isfinite(v) and n else _mean(a[starts[i] : stops[i]])
    return out


#: from this many pieces at once a window works in numpy (a long run of blocks: verification)
_VECTOR_PIECES = 16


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
        starts, stops, ends = [], [], []
        start = 0
        for e in at.tolist():
            starts.append(start)
            stops.append(e + 1)
            ends.append(True)
            start = e + 1
        if start < a.size:
            starts.append(start)
            stops.append(a.size)
            ends.append(False)
        sums, counts = _piece_sums(a, starts, stops)
        return self.push_pieces(sums, counts, ends)

    def push_pieces(self, sums: list[float], counts: list[int], ends: list[bool]) -> list[float]:
        """Add a block as its pieces in order: each piece's (sum, count) of its
        finite samples, and whether a step ends with it."""
        if len(sums) >= _VECTOR_PIECES and self._carry == (0.0, 0) and all(ends):
            return self._push_steps(sums, counts)
        out: list[float] = []
        cs, cc = self._carry
        for tot, k, end in zip(sums, counts, ends, strict=True):
            cs, cc = cs + tot, cc + k
            if not end:
                continue
            self._parts.append((cs, cc))
            self._sum += cs
            self._count += cc
            if len(self._parts) > self.steps:
                old_s, old_c = self._parts.popleft()
                self._sum -= old_s
                self._count -= old_c
            out.append(self._sum / self._count if self._count else math.nan)
            cs, cc = 0.0, 0
        self._carry = (cs, cc)
        return out

    def _push_steps(self, sums: list[float], counts: list[int]) -> list[float]:
        """``push_pieces`` for pieces that are each a whole step (a run of
        blocks, each one step), in numpy with the same floating-point
        operations in the same order: the running sum gains each step's sum
        (0.0 + its piece's, as the loop adds it to the empty carry) and, once
        the window is full, loses the oldest's; ``np.add.accumulate`` adds in
        sequence, and s - x is s + (-x) exactly."""
        k = len(sums)
        new = np.add(0.0, np.asarray(sums, dtype=np.float64))
        cnt = np.asarray(counts, dtype=np.int64)
        old_s = np.array([p[0] for p in self._parts] + new.tolist())
        old_c = np.array([p[1] for p in self._parts] + counts, dtype=np.int64)
        held = len(self._parts)
        # the i-th new step is the (held + i)-th kept: the oldest leaves when more than `steps` are kept
        g = held + np.arange(k)
        leaves = g + 1 > self.steps
        gone = np.where(leaves, g - self.steps, 0)
        ops = np.empty(2 * k + 1)
        ops[0] = self._sum
        ops[1::2] = new
        ops[2::2] = np.where(leaves, -old_s[gone], 0.0)  # + 0.0 leaves the sum as it is (never -0.0)
        run = np.add.accumulate(ops)[2::2]
        cops = np.empty(2 * k + 1, dtype=np.int64)
        cops[0] = self._count
        cops[1::2] = cnt
        cops[2::2] = np.where(leaves, -old_c[gone], 0)
        runc = np.cumsum(cops)[2::2]
        with np.errstate(invalid="ignore", divide="ignore"):
            means = np.where(runc > 0, run / np.maximum(runc, 1), np.nan)
        self._sum, self._count = float(run[-1]), int(runc[-1])
        keep = min(self.steps, held + k)
        self._parts = deque(zip(old_s[-keep:].tolist(), old_c[-keep:].tolist(), strict=True))
        out: list[float] = means.tolist()
        return out


_CHAINS_HELD = (
    ("pins", ("LLP", "RLP")),
    ("links", ("FTL", "LLR", "RLR")),
    ("encoders", ("FOS", "FNS", "ROS", "RNS", "SOG")),
    ("fuel", ("FUEL",)),
)


class _Batch:
    """What a run of blocks needs computed before the controller steps through
    it block by block: the potentiometer blocks' depth inputs and the
    smoothing's sums per piece (a piece: the samples of one block within one
    control step), all before any command; and, when the first derived state
    is due (after that step's command has gone out), every model over the
    blocks a derived state comes from, with the other chains' samples held as
    the controller held them then, and the means the derived states show."""

    def __init__(self, core: ControllerCore, blocks: Sequence[ChainBlock]) -> None:
        self.core = core
        self.blocks = blocks
        self.latest0 = dict(core.latest)  # the other chains' blocks from before this run
        self.pos = [i for i, b in enumerate(blocks) if b.chain == "pots" and b.n]
        self.pots = [blocks[i] for i in self.pos]
        self.off = [0]
        for b in self.pots:
            self.off.append(self.off[-1] + b.n)
        self._next = 0
        pv = {name: self._cat(name) for name in ("ELP", "FAH", "RAH", "AID")}
        self.pv = pv
        iid, iid_pred, aid_corr = depth_inputs(pv["ELP"], pv["FAH"], pv["RAH"], pv["AID"], core.params)
        self.iid_pred, self.aid_corr = iid_pred, aid_corr
        depth = aid_corr if core.has_aid else iid_pred
        ff = iid_pred - iid
        depth = np.where(np.isfinite(depth), depth, np.nan)
        if core.has_aid:
            self.bad = np.abs(aid_corr - iid_pred) > PLAUSIBLE_MM
            if len(self.pots) == 1:
                self.bad_any = [bool(self.bad.any())]
            else:
                self.bad_any = np.logical_or.reduceat(self.bad, self.off[:-1]).tolist()
        else:
            self.bad, self.bad_any = np.zeros(0, dtype=bool), [False] * len(self.pots)
        # the control steps: where each ends (block index), which ones make a derived state
        step, seen, steps = core.step, core._n_seen, core._steps
        self.emits: list[list[int]] = []
        self.due: dict[tuple[int, int], int] = {}
        starts: list[int] = []
        stops: list[int] = []
        ends: list[bool] = []
        #: per pots block: how many control steps end before it in the run
        self.step_off: list[int] = []
        n_steps = 0
        for j, b in enumerate(self.pots):
            o = self.off[j]
            first = (-(seen + o) - 1) % step
            em = list(range(first, b.n, step))
            self.emits.append(em)
            self.step_off.append(n_steps)
            n_steps += len(em)
            start = 0
            for e in em:
                starts.append(o + start)
                stops.append(o + e + 1)
                ends.append(True)
                start = e + 1
                steps += 1
                if core.publish_derived and steps % core.derived_every == 0:
                    self.due[(j, e)] = len(self.due)
            if start < b.n:
                starts.append(o + start)
                stops.append(o + b.n)
                ends.append(False)
        self.piece_ends = ends
        self.sum_d, self.cnt_d = _piece_sums(depth, starts, stops)
        self.sum_p, self.cnt_p = _piece_sums(iid_pred, starts, stops)
        self.sum_q, self.cnt_q = _piece_sums(iid, starts, stops)
        self.sum_f, self.cnt_f = _piece_sums(ff, starts, stops)
        #: the four windows' means at every step of the run (depth, predicted, IID(alpha), feed-forward)
        self.smoothed: tuple[list[float], list[float], list[float], list[float]] | None = None
        self._means: list[dict[str, float]] | None = None
        self._at: dict[str, list[int]] | None = None  #: each chain's block positions in the run

    def _cat(self, name: str) -> np.ndarray:
        parts = [b.channels[name].value if name in b.channels else np.full(b.n, np.nan) for b in self.pots]
        return parts[0] if len(parts) == 1 else np.concatenate(parts)

    def next_pots(self) -> int:
        """The index of the next potentiometer block the controller steps through."""
        j = self._next
        self._next += 1
        return j

    def means(self, j: int, e: int) -> dict[str, float]:
        """The derived state's means for the step ending at index ``e`` of pots block ``j``."""
        if self._means is None:
            self._means = self._all_means()
        return self._means[self.due[(j, e)]]

    def _held(self, chain: str) -> list[ChainBlock | None]:
        """Per pots block that makes a derived state: ``chain``'s latest block at that point."""
        if self._at is None:
            self._at = {}
            for i, b in enumerate(self.blocks):
                self._at.setdefault(b.chain, []).append(i)
        at = self._at.get(chain, [])
        out = []
        for j in self._eval:
            k = bisect_left(at, self.pos[j]) - 1
            out.append(self.blocks[at[k]] if k >= 0 else self.latest0.get(chain))
        return out

    def _held_values(self, chain: str, names: tuple[str, ...], times: list[np.ndarray]) -> dict[str, np.ndarray]:
        """``ControllerCore._aligned`` of each block ``chain`` had at each pots
        block to evaluate, over its sample times, concatenated: one gather for
        the run, index for index the same."""
        held = self._held(chain)
        core = self.core
        if len(held) <= 2:
            cols: dict[str, list[np.ndarray]] = {n: [] for n in names}
            for b, t in zip(held, times, strict=True):
                for n, x in core._aligned(b, t, names).items():
                    cols[n].append(x)
            return {n: xs[0] if len(xs) == 1 else np.concatenate(xs) for n, xs in cols.items()}
        slot: dict[int, int] = {}
        cands: list[ChainBlock] = []
        which = []
        for b in held:
            if b is None or not b.n:
                which.append(-1)
                continue
            k = slot.get(id(b))
            if k is None:
                k = slot[id(b)] = len(cands)
                cands.append(b)
            which.append(k)
        t_all = np.concatenate(times)
        if not cands:
            return {n: np.full(t_all.size, np.nan) for n in names}
        kk = np.repeat(np.asarray(which, dtype=np.int64), [t.size for t in times])
        missing = kk < 0
        kk[missing] = 0
        t0 = np.array([b.t0_ns for b in cands], dtype=np.int64)[kk]
        per = np.array([b.period_ns for b in cands], dtype=np.int64)[kk]
        sizes = np.array([b.n for b in cands], dtype=np.int64)
        base = (np.cumsum(sizes) - sizes)[kk]
        idx = np.clip(np.rint((t_all - t0) / per).astype(np.int64), 0, sizes[kk] - 1) + base
        any_missing = bool(missing.any())
        out = {}
        for name in names:
            col = np.concatenate(
                [b.channels[name].value if name in b.channels else np.full(b.n, np.nan) for b in cands]
            )[idx]
            if any_missing:
                col[missing] = np.nan
            out[name] = col
        return out

    def _all_means(self) -> list[dict[str, float]]:
        core = self.core
        self._eval = sorted({j for j, _e in self.due})
        evs = self._eval
        times = [self.pots[j].times_ns() for j in evs]
        eoff = [0]
        for t in times:
            eoff.append(eoff[-1] + t.size)
        v: dict[str, np.ndarray] = {}
        for name, a in self.pv.items():
            parts = [a[self.off[j] : self.off[j + 1]] for j in evs]
            v[name] = parts[0] if len(parts) == 1 else np.concatenate(parts)
        for chain, names in _CHAINS_HELD:
            v.update(self._held_values(chain, names, times))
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
        d: Derived[Any] = evaluate(ch, core.params)
        where = {j: k for k, j in enumerate(evs)}
        starts, stops = [], []
        for (j, e), _slot in sorted(self.due.items(), key=lambda kv: kv[1]):
            lo = max(0, e - core.step * core.derived_every + 1)
            base = eoff[where[j]]
            starts.append(base + lo)
            stops.append(base + e + 1)
        cols = {f: _means(getattr(d, f), starts, stops) for f in _DISPLAY_FIELDS}
        cols["alpha_deg"] = _means(v["ELP"], starts, stops)
        cols["speed_m_s"] = _means(v["SOG"], starts, stops)
        return [{f: c[k] for f, c in cols.items()} for k in range(len(starts))]
