"""The numpy half of one pass of the controller over a run of blocks: the
depth inputs, the smoothing's sums per piece and the derived state's models,
computed before the controller steps through the run block by block
(:class:`processing.controller.core.ControllerCore`); it must stay in step
with it."""

from __future__ import annotations

from bisect import bisect_left
from collections.abc import Sequence
from typing import Any

import numpy as np

from processing.blocks import ChainBlock
from processing.chain import Channels, Derived, depth_inputs, evaluate
from processing.controller.outputs import PLAUSIBLE_MM
from processing.controller.window import _means, _piece_sums
from processing.isobus_inputs import ISOBUS_CHANNELS
from processing.isobus_inputs import depth_inputs as isobus_depth_inputs
from processing.isobus_inputs import evaluate as isobus_evaluate

_DISPLAY_FIELDS = (
    "fx_kn", "fy_kn", "dzf_kn", "dzr_kn", "pitch_deg", "sinkage_mm", "aid_corr_mm", "iid_pred_mm",
    "slip_front", "slip_rear", "dbp_kw", "pde", "fuel_l_h", "work_rate_ha_h",
)  # fmt: skip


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

    def __init__(self, core: Any, blocks: Sequence[ChainBlock]) -> None:
        # core: the ControllerCore stepping through the run (Any: the core imports this module)
        self.core = core
        self.blocks = blocks
        self.latest0 = dict(core.latest)  # the other chains' blocks from before this run
        self.pos = [i for i, b in enumerate(blocks) if b.chain == "pots" and b.n]
        self.pots = [blocks[i] for i in self.pos]
        self.off = [0]
        for b in self.pots:
            self.off.append(self.off[-1] + b.n)
        self._next = 0
        pv = {name: self._cat(name) for name in ("ELP", "FAH", "RAH", "AID", *(ISOBUS_CHANNELS if core.isobus else ()))}
        self.pv = pv
        if core.isobus:
            iid, iid_pred, aid_corr = isobus_depth_inputs(pv["ELP"], core.params)
        else:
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
        self._pieces = (starts, stops)
        #: the tracking law's one-step means (depth wheel, predicted IID, IID(alpha), FAH, RAH) over the run
        self.steps1: tuple[list[float], ...] | None = None
        self.sum_d, self.cnt_d = _piece_sums(depth, starts, stops)
        self.sum_p, self.cnt_p = _piece_sums(iid_pred, starts, stops)
        self.sum_q, self.cnt_q = _piece_sums(iid, starts, stops)
        self.sum_f, self.cnt_f = _piece_sums(ff, starts, stops)
        #: the four windows' means at every step of the run (depth, predicted, IID(alpha), feed-forward)
        self.smoothed: tuple[list[float], list[float], list[float], list[float]] | None = None
        self._means: list[dict[str, float]] | None = None
        self._at: dict[str, list[int]] | None = None  #: each chain's block positions in the run

    def sums1(self) -> list[tuple[list[float], list[int]]]:
        """The pieces' (sums, counts) of the estimator's inputs (the same five as ``steps1``): the depth
        wheel's, the predicted IID's and IID(alpha)'s are the smoothing's own; the axle heights are summed
        only for the preview (nothing else reads them: with it off their means are NaN)."""
        starts, stops = self._pieces
        none = ([0.0] * len(starts), [0] * len(starts))
        aid = (self.sum_d, self.cnt_d) if self.core.has_aid else none
        arms = [none, none]
        if self.core.preview_gain:
            arms = [_piece_sums(self.pv[n], starts, stops) for n in ("FAH", "RAH")]
        return [aid, (self.sum_p, self.cnt_p), (self.sum_q, self.cnt_q), *arms]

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
        if core.isobus:
            d: Derived[Any] = isobus_evaluate(v, core.params)
            return self._display_means(d, v, evs, eoff, "VG")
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
        d = evaluate(ch, core.params)
        return self._display_means(d, v, evs, eoff, "SOG")

    def _display_means(
        self, d: Derived[Any], v: dict[str, np.ndarray], evs: list[int], eoff: list[int], speed: str
    ) -> list[dict[str, float]]:
        core = self.core
        where = {j: k for k, j in enumerate(evs)}
        starts, stops = [], []
        for (j, e), _slot in sorted(self.due.items(), key=lambda kv: kv[1]):
            lo = max(0, e - core.step * core.derived_every + 1)
            base = eoff[where[j]]
            starts.append(base + lo)
            stops.append(base + e + 1)
        cols = {f: _means(getattr(d, f), starts, stops) for f in _DISPLAY_FIELDS}
        cols["alpha_deg"] = _means(v["ELP"], starts, stops)
        cols["speed_m_s"] = _means(v[speed], starts, stops)
        return [{f: c[k] for f, c in cols.items()} for k in range(len(starts))]
