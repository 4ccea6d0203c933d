"""The depth the soil-resistance index divides by, and where it comes from.

The linkage's predicted IID (the implement's rigid geometry from the linkage
angle and pitch) reads the tine deeper than it works under draught: the tine
and linkage give, so the tip rides shallower the harder it pulls (about 17 %
of the index at 400 mm when the predicted depth is used as it is). The index
therefore never takes raw IID. Per sample, in this order:

1. ``depth-wheel``: the depth wheel, where it is fitted and trusted (no AID fault);
2. ``estimator``: the tracking law's depth estimator, where the recording
   carries it (a derived state with a positive, finite ``depth_std_mm``:
   the estimator's own spread; the study law and recordings made before the
   estimator carry none);
3. ``iid-compliance``: the predicted IID less the tine's compliance,
   ``a + b F`` (F the draught, kN). The compliance is fitted to the field's
   own samples where the depth wheel is trusted (IID - AID against draught,
   least squares, samples in work) and used where it is not; with too few
   such samples, the configured ``[implement] tine_compliance_mm_kn`` (b,
   with a = 0) stands in, labelled as such;
3. ``estimator``: reserved for the controller's depth estimator (not yet
   recorded), which will rank first where present.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from processing._num import FloatArray

DEPTH_SOURCES = ("depth-wheel", "iid-compliance", "estimator")


@dataclass(frozen=True)
class Compliance:
    """IID - true depth = intercept + per_kn x draught (mm), and where it came from."""

    intercept_mm: float
    mm_per_kn: float
    source: str  #: "fitted" (the field's depth-wheel samples) or "configured"
    samples: int
    reason: str = ""

    def describe(self) -> str:
        how = (
            f"fitted on {self.samples} depth-wheel samples of the field"
            if self.source == "fitted"
            else f"configured ({self.reason})"
        )
        return (
            f"where the depth wheel is not trusted: predicted IID - ({self.intercept_mm:.1f} mm + "
            f"{self.mm_per_kn:.3f} mm/kN x draught), {how}"
        )


def fit_compliance(
    iid_mm: FloatArray,
    aid_mm: FloatArray,
    draught_kn: FloatArray,
    wheel_ok: np.ndarray,
    configured_mm_kn: float,
    min_samples: int = 200,
    min_draught_spread_kn: float = 2.0,
) -> Compliance:
    """The tine's compliance from the samples with a trusted depth wheel (in
    work: both depths beyond 50 mm, draught positive); the configured value
    where they are too few or their draught varies too little to fit."""
    iid, aid, f = (np.asarray(a, dtype=np.float64) for a in (iid_mm, aid_mm, draught_kn))
    ok = np.asarray(wheel_ok, dtype=bool) & np.isfinite(iid) & np.isfinite(aid) & np.isfinite(f)
    ok &= (iid > 50.0) & (aid > 50.0) & (f > 0.0)
    n = int(ok.sum())
    if n < min_samples:
        why = f"{n} depth-wheel samples in work < {min_samples}" if n else "no depth wheel in work"
        return Compliance(0.0, configured_mm_kn, "configured", n, why)
    x, y = f[ok], iid[ok] - aid[ok]
    if float(np.std(x)) < min_draught_spread_kn / 2.0:
        return Compliance(0.0, configured_mm_kn, "configured", n, "the draught varies too little to fit")
    b, a = np.polyfit(x, y, 1)
    if not (math.isfinite(a) and math.isfinite(b)):
        return Compliance(0.0, configured_mm_kn, "configured", n, "the fit failed")
    return Compliance(float(a), float(b), "fitted", n)


def index_depth(
    iid_mm: FloatArray,
    aid_mm: FloatArray,
    wheel_ok: np.ndarray,
    draught_kn: FloatArray,
    c: Compliance,
    estimator_mm: FloatArray | None = None,
) -> tuple[FloatArray, np.ndarray]:
    """(depth mm, per sample its source's index in :data:`DEPTH_SOURCES`) by
    the module's rule; ``estimator_mm`` NaN (or None) where the estimator's
    depth is not recorded."""
    iid, aid, f = (np.asarray(a, dtype=np.float64) for a in (iid_mm, aid_mm, draught_kn))
    wheel = np.asarray(wheel_ok, dtype=bool) & np.isfinite(aid)
    est = np.full(iid.shape, np.nan) if estimator_mm is None else np.asarray(estimator_mm, dtype=np.float64)
    has_est = ~wheel & np.isfinite(est)
    corrected = iid - (c.intercept_mm + c.mm_per_kn * np.maximum(np.nan_to_num(f), 0.0))
    depth = np.where(wheel, aid, np.where(has_est, est, corrected))
    return depth, np.where(wheel, 0, np.where(has_est, 2, 1)).astype(np.int8)


def cell_source(src: np.ndarray) -> str:
    """A cell's ``depth_source`` from its samples' sources (indices into
    :data:`DEPTH_SOURCES`): the one 90 % of them share, else ``mixed``; ""
    with no samples."""
    s = np.asarray(src)
    if not s.size:
        return ""
    counts = np.bincount(s.astype(np.int64), minlength=len(DEPTH_SOURCES))
    top = int(np.argmax(counts))
    return DEPTH_SOURCES[top] if counts[top] >= 0.9 * s.size else "mixed"
