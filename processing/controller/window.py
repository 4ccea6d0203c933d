"""The smoothing windows of the controller: moving means over whole control
steps, summed piece by piece so that a run of blocks (``feed_many``) gives the
same floating-point values, bit for bit, as one block at a time."""

from __future__ import annotations

import math
from collections import deque

import numpy as np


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
