"""Two instruments of one draught, side by side: tlog's draught (its pins and
strain links, Fx, kN) against the tractor's own draft (ISO 11783-7 65093,
from the tractor's own pins, kN) over a pass: their mean difference and
their correlation, a standing check on both. A tractor whose draft is its
lower links' horizontal force alone (without the top link's push) shows a
steady difference with a high correlation; a drifting or failing pin on
either side, a falling correlation."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from processing._num import FloatArray


@dataclass(frozen=True)
class DraftAgreement:
    """Over the tractor's samples that have tlog's draught beside them."""

    samples: int
    tractor_mean_kn: float
    tlog_mean_kn: float
    mean_difference_kn: float  #: tractor minus tlog
    correlation: float  #: Pearson's r; nan below 3 samples or with no spread


def draft_agreement(
    t_tlog_ns: np.ndarray,
    tlog_kn: FloatArray,
    t_tractor_ns: np.ndarray,
    tractor_kn: FloatArray,
    window_ns: int = 100_000_000,
) -> DraftAgreement:
    """Each tractor sample (its 100 ms broadcast) against the mean of tlog's
    draught over the ``window_ns`` before it; non-finite samples on either
    side are left out."""
    tt, tv = np.asarray(t_tlog_ns, dtype=np.int64), np.asarray(tlog_kn, dtype=np.float64)
    ok = np.isfinite(tv)
    tt, tv = tt[ok], tv[ok]
    order = np.argsort(tt, kind="stable")
    tt, tv = tt[order], tv[order]
    cs = np.concatenate(([0.0], np.cumsum(tv)))
    rt, rv = np.asarray(t_tractor_ns, dtype=np.int64), np.asarray(tractor_kn, dtype=np.float64)
    hi = np.searchsorted(tt, rt, side="right")
    lo = np.searchsorted(tt, rt - window_ns, side="right")
    n = hi - lo
    keep = (n > 0) & np.isfinite(rv)
    mine = (cs[hi[keep]] - cs[lo[keep]]) / n[keep]
    theirs = rv[keep]
    if not theirs.size:
        return DraftAgreement(0, math.nan, math.nan, math.nan, math.nan)
    r = math.nan
    if theirs.size >= 3 and np.std(theirs) > 0 and np.std(mine) > 0:
        r = float(np.corrcoef(theirs, mine)[0, 1])
    return DraftAgreement(
        int(theirs.size), float(theirs.mean()), float(mine.mean()), float(np.mean(theirs - mine)), r
    )
