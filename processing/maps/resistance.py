"""The soil-resistance index: draught brought to a reference depth and a
reference speed, with a depth exponent fitted to the field.

Draught grows with depth faster than the square law: the study's plots give
draught ~ depth^2.86 under the tractor's draught control and ~ depth^2.66
under mixed control (cone index roughly doubling with depth, a pan at
22-25 cm). With the square law a pass at 230 mm reads (230/400)^0.86, about
38 %, low against one at 400 mm.

Speed (ASABE D497 form, the draught of a tillage tool per unit width and
depth): D = F_i (A + B S + C S^2) W T with S in km/h. Only the speed factor
g(S) = A + B S + C S^2 matters here, the configured implement type's
(:mod:`processing.d497`: narrow point 226/1.8, winged 294/2.4), so a draught
at speed S is brought to the reference speed by g(S_ref) / g(S).

The index at the reference depth d_ref and speed S_ref:

    R = F * (d_ref / d)^n * g(S_ref) / g(S)     (kN, whole implement)

and from it kN per metre of width (R / W), per tine (R / tines) and the
draught per worked cross-section, R / (W d_ref) in kPa.

The exponent n is fitted per field by least squares of ln F' on ln d (F' the
speed-normalised draught) over the cleaned work samples, with a fixed effect
per spatial block when blocks are given (the soil differs from block to
block; within one, the depth varies over the same soil), and its standard
error inflated for the samples' serial correlation (lag-1 autocorrelation
rho of the residuals in sample order: n_eff = n (1 - rho) / (1 + rho)).
It is fitted only where depth does not answer the soil (tlog's control or the
tractor's position control, :data:`FITTED_UNDER`) and used when the field's
depth varies enough to say something (:data:`FIT_RULES`); otherwise the
study's value stands in, labelled with why.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from processing._num import FloatArray, Num
from processing.d497 import SPEED_TERMS
from processing.d497 import SpeedTerm as SpeedTerm  # the implement type's term, re-exported

_NARROW = SPEED_TERMS["narrow"]

#: the study's exponents, by the tractor's hitch control
STUDY_EXPONENT = {"draught": 2.86, "mixed": 2.66}
#: who set the depth of a field's passes: tlog's controller, or the tractor's own position, draught or mixed control
CONTROLS = ("tlog", "position", "draught", "mixed")
#: the controls under which depth does not answer the soil, so a field's own exponent can be fitted
FITTED_UNDER = ("tlog", "position")


@dataclass(frozen=True)
class FitRules:
    """When a field's own exponent is used instead of the study's."""

    #: within-block standard deviation of ln(depth): 0.10 is about +-10 % of depth
    min_log_depth_sd: float = 0.10
    min_effective_samples: float = 30.0
    max_stderr: float = 0.25
    min_exponent: float = 1.0
    max_exponent: float = 4.5

    def describe(self) -> str:
        return (
            f"fitted when SD(ln depth) within blocks >= {self.min_log_depth_sd:g}, effective samples >= "
            f"{self.min_effective_samples:g}, standard error <= {self.max_stderr:g} and "
            f"{self.min_exponent:g} <= n <= {self.max_exponent:g}; otherwise the study's value"
        )


FIT_RULES = FitRules()


@dataclass(frozen=True)
class ExponentFit:
    """The depth exponent a field's maps use, and where it came from."""

    exponent: float
    stderr: float  #: NaN when the study's value is used
    source: str  #: "fitted", "study-draught-control" or "study-mixed-control"
    reason: str
    samples: int
    effective_samples: float
    log_depth_sd: float
    fitted_exponent: float  #: the regression's slope even when not used (NaN when none)
    fitted_stderr: float

    @property
    def label(self) -> str:
        if self.source == "fitted":
            return f"depth exponent {self.exponent:.2f} +- {self.stderr:.2f} fitted to the field"
        control = self.source.removeprefix("study-").replace("-", " ")
        return f"depth exponent {self.exponent:.2f}, the study's value for {control} ({self.reason})"


def speed_normalised(
    draught_kn: Num, speed_m_s: Num, reference_speed_m_s: float, term: SpeedTerm = _NARROW
) -> Num:
    """Draught brought to the reference speed by the D497 speed factor (kN)."""
    return draught_kn * (term.factor(reference_speed_m_s * 3.6) / term.factor(speed_m_s * 3.6))


def resistance_index_kn(
    draught_kn: Num,
    depth_mm: Num,
    speed_m_s: Num,
    exponent: float,
    reference_depth_mm: float = 400.0,
    reference_speed_m_s: float = 5.0 / 3.6,
    term: SpeedTerm = _NARROW,
    min_depth_mm: float = 50.0,
) -> Num:
    """The soil-resistance index (kN, whole implement at the reference depth
    and speed). NaN at depths under ``min_depth_mm``, where a depth law says nothing."""
    d = np.asarray(depth_mm, dtype=np.float64)
    f = np.asarray(speed_normalised(draught_kn, speed_m_s, reference_speed_m_s, term), dtype=np.float64)
    with np.errstate(invalid="ignore", divide="ignore"):
        r = np.where(d >= min_depth_mm, f * (reference_depth_mm / np.maximum(d, min_depth_mm)) ** exponent, np.nan)
    return float(r) if r.ndim == 0 else r


def per_width_kn_m(index_kn: Num, width_m: float) -> Num:
    """The index per metre of worked width (kN/m)."""
    return index_kn / width_m


def per_tine_kn(index_kn: Num, tines: int) -> Num:
    """The index per tine (kN)."""
    return index_kn / tines


def cross_section_kpa(index_kn: Num, width_m: float, reference_depth_mm: float) -> Num:
    """Draught per worked cross-section at the reference depth (kPa = kN/m^2)."""
    return index_kn / (width_m * reference_depth_mm / 1000.0)


def _lag1(r: FloatArray) -> float:
    if r.size < 3:
        return 0.0
    a, b = r[:-1], r[1:]
    den = math.sqrt(float(np.sum(a * a)) * float(np.sum(b * b)))
    return float(np.sum(a * b)) / den if den > 0 else 0.0


def fit_depth_exponent(
    draught_kn: FloatArray,
    depth_mm: FloatArray,
    speed_m_s: FloatArray | None = None,
    block: np.ndarray | None = None,
    control: str = "tlog",
    reference_speed_m_s: float = 5.0 / 3.6,
    term: SpeedTerm = _NARROW,
    rules: FitRules = FIT_RULES,
) -> ExponentFit:
    """The field's depth exponent from its cleaned work samples (in time order).

    ``block`` (any integer label per sample, e.g. a 10 m square of the tine
    position) gives each block its own intercept; ``control`` (who set the
    depth: :data:`CONTROLS`) decides whether it may be fitted at all. Under
    the tractor's draught or mixed control the hitch moves the depth with the
    draught, so depth answers the soil: harder soil, shallower tine, and the
    regression of ln F on ln d is biased low. The commanded linkage angle
    is no instrument for it there: the hitch sets the command from the
    draught, so the command answers the soil as the depth does (on the
    simulator's draught-controlled fields, seeds 73 and 74, the EHR's
    command correlates with ln of the soil's resistance at r = -0.75 and
    -0.24, and the instrumented fit gives 0.64 and 2.22 against its 2.88).
    There the study's value for that control is used and the fit says why;
    under tlog's control or the
    tractor's position control depth does not answer the soil and the field's
    own exponent is fitted (the study's draught-control value where the depth
    varies too little)."""
    if control not in CONTROLS:
        raise ValueError(f"unknown hitch control {control!r} (one of {', '.join(CONTROLS)})")
    f = np.asarray(draught_kn, dtype=np.float64)
    d = np.asarray(depth_mm, dtype=np.float64)
    if speed_m_s is not None:
        f = np.asarray(speed_normalised(f, np.asarray(speed_m_s, dtype=np.float64), reference_speed_m_s, term))
    ok = np.isfinite(f) & np.isfinite(d) & (f > 0) & (d > 0)
    g = np.zeros(f.size, dtype=np.int64) if block is None else np.asarray(block, dtype=np.int64)
    x, y, g = np.log(d[ok]), np.log(f[ok]), g[ok]
    n = int(x.size)
    slope = se = sd_x = math.nan
    n_eff = 0.0
    if n >= 3:
        _, inv, counts = np.unique(g, return_inverse=True, return_counts=True)
        keep = counts[inv] >= 2  # a block of one sample says nothing about depth
        x, y, inv = x[keep], y[keep], inv[keep]
        n = int(x.size)
        groups = int(np.unique(inv).size)
        if n - groups - 1 > 0:
            cnt = np.bincount(inv).astype(np.float64)
            cnt[cnt == 0] = 1.0
            xd = x - (np.bincount(inv, x) / cnt)[inv]
            yd = y - (np.bincount(inv, y) / cnt)[inv]
            sxx = float(np.sum(xd * xd))
            sd_x = math.sqrt(sxx / max(n - groups, 1))
            if sxx > 0:
                slope = float(np.sum(xd * yd)) / sxx
                r = yd - slope * xd
                rho = min(max(_lag1(r), 0.0), 0.99)
                n_eff = n * (1.0 - rho) / (1.0 + rho)
                s2 = float(np.sum(r * r)) / (n - groups - 1)
                se = math.sqrt(s2 / sxx) * math.sqrt((1.0 + rho) / (1.0 - rho))
    study = control if control in STUDY_EXPONENT else "draught"
    if control not in FITTED_UNDER:
        why = (
            f"not fitted: under the tractor's {control} control the depth answers the soil (harder soil, "
            "shallower tine), which biases the fit low; the commanded linkage angle is no instrument for it, "
            "since the hitch sets that from the draught too (it answers the soil as the depth does)"
        )
        return ExponentFit(STUDY_EXPONENT[study], math.nan, f"study-{study}-control", why, n, n_eff, sd_x, slope, se)
    why = _why_not(slope, se, sd_x, n_eff, rules)
    if not why:
        return ExponentFit(slope, se, "fitted", f"depth varies enough, {control} control", n, n_eff, sd_x, slope, se)
    return ExponentFit(STUDY_EXPONENT[study], math.nan, f"study-{study}-control", why, n, n_eff, sd_x, slope, se)


def _why_not(slope: float, se: float, sd_x: float, n_eff: float, rules: FitRules) -> str:
    """Why the fitted exponent cannot be used ('' when it can)."""
    if not math.isfinite(sd_x) or not math.isfinite(slope):
        return "too few samples to fit"
    if sd_x < rules.min_log_depth_sd:
        return f"depth varies too little: SD(ln depth) {sd_x:.3f} < {rules.min_log_depth_sd:g}"
    if n_eff < rules.min_effective_samples:
        return f"too few effective samples: {n_eff:.0f} < {rules.min_effective_samples:g}"
    if not se <= rules.max_stderr:
        return f"fit too uncertain: standard error {se:.2f} > {rules.max_stderr:g}"
    if not rules.min_exponent <= slope <= rules.max_exponent:
        return f"fitted exponent {slope:.2f} outside {rules.min_exponent:g}..{rules.max_exponent:g}"
    return ""
