"""The tine's compliance (mm/kN) from a depth check: the tine's depth measured
with a probe or a rule at a few spots of a pass, against what tlog predicted
there.

At each reading, the predicted depth IID (mm, from the linkage angle alone;
on the isobus profile from the hitch map) less the measured depth is the
tine's deflection under the draught Fx (kN) at that moment:

- ``"zero"``: ``IID - depth = c * Fx`` (least squares through zero, the model
  tlog's maps apply: depth = IID - c * Fx);
- ``"offset"``: ``IID - depth = d0 + c * Fx`` (an offset of the depth as well,
  reported but not used by the maps).

The standard error is the least-squares one from the residuals' scatter (the
probe's error and the tine's wander about the model), so it grows with a poor
probe and shrinks with more readings and a wider spread of draught."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from processing._num import FloatArray

#: fewest usable readings a fit takes
MIN_READINGS = 5
#: least spread of the readings' draught (kN, standard deviation) a fit takes
MIN_SPREAD_KN = 1.0
MODELS = ("zero", "offset")


class DepthCheckError(ValueError):
    """Too few usable readings, or no spread of draught to fit the compliance on."""


@dataclass(frozen=True)
class ComplianceFit:
    """The fitted compliance (mm/kN) and its standard error, from ``readings`` usable readings."""

    compliance_mm_kn: float
    se_mm_kn: float
    #: the depth's offset (mm) of the ``"offset"`` model; 0 through zero
    offset_mm: float
    offset_se_mm: float
    readings: int
    #: RMS of the residuals (mm): the scatter of the readings about the fitted model
    residual_rms_mm: float
    draught_min_kn: float
    draught_max_kn: float
    model: str

    def as_plain(self) -> dict[str, object]:
        return {
            "compliance_mm_kn": self.compliance_mm_kn,
            "se_mm_kn": self.se_mm_kn,
            "offset_mm": self.offset_mm,
            "offset_se_mm": self.offset_se_mm,
            "readings": self.readings,
            "residual_rms_mm": self.residual_rms_mm,
            "draught_min_kn": self.draught_min_kn,
            "draught_max_kn": self.draught_max_kn,
            "model": self.model,
        }


def fit_compliance(
    iid_pred_mm: FloatArray,
    draught_kn: FloatArray,
    depth_mm: FloatArray,
    model: str = "zero",
    min_readings: int = MIN_READINGS,
    min_spread_kn: float = MIN_SPREAD_KN,
) -> ComplianceFit:
    """Fit the compliance (mm/kN) on readings (IID predicted, mm; draught, kN;
    measured depth, mm). Readings with a non-finite value are not used; fewer
    than ``min_readings`` usable ones, or a draught spread (standard deviation)
    below ``min_spread_kn``, raise ``DepthCheckError`` saying why."""
    if model not in MODELS:
        raise DepthCheckError(f"model {model!r}: {' or '.join(MODELS)}")
    iid = np.asarray(iid_pred_mm, dtype=np.float64)
    fx = np.asarray(draught_kn, dtype=np.float64)
    dep = np.asarray(depth_mm, dtype=np.float64)
    if not (iid.shape == fx.shape == dep.shape):
        raise DepthCheckError(f"readings of unequal length: {iid.size} IID, {fx.size} draught, {dep.size} depths")
    ok = np.isfinite(iid) & np.isfinite(fx) & np.isfinite(dep)
    x, y = fx[ok], iid[ok] - dep[ok]
    n = int(x.size)
    k = 1 if model == "zero" else 2
    need = max(min_readings, k + 1)
    if n < need:
        left = f" ({int(ok.size - n)} left out: a value not finite)" if n < ok.size else ""
        raise DepthCheckError(f"{n} usable readings{left}: at least {need} are needed")
    spread = float(np.std(x))
    if spread < min_spread_kn:
        raise DepthCheckError(
            f"the readings' draught spreads {spread:.2f} kN (standard deviation), below {min_spread_kn:g} kN: "
            "the compliance cannot be told from an offset of the depth; take readings where the draught differs "
            "(lighter and heavier ground, or another depth)"
        )
    if model == "zero":
        sxx = float(np.sum(x * x))
        c = float(np.sum(x * y)) / sxx
        d0, res = 0.0, y - c * x
        s2 = float(np.sum(res**2)) / (n - 1)
        se, d0_se = float(np.sqrt(s2 / sxx)), 0.0
    else:
        a = np.c_[np.ones(n), x]
        coef, *_ = np.linalg.lstsq(a, y, rcond=None)
        d0, c = float(coef[0]), float(coef[1])
        res = y - (d0 + c * x)
        s2 = float(np.sum(res**2)) / (n - 2)
        cov = s2 * np.linalg.inv(a.T @ a)
        se, d0_se = float(np.sqrt(cov[1, 1])), float(np.sqrt(cov[0, 0]))
    return ComplianceFit(
        c, se, d0, d0_se, n, float(np.sqrt(np.mean(res**2))), float(np.min(x)), float(np.max(x)), model
    )
