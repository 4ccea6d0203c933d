"""The tractor's hitch position (ISO 11783-7 65093, %, 0 fully down) to
tlog's lower-link angle alpha (deg): a polynomial fitted on a calibration
drive through the hitch's range, and its inverse for the hitch command.

A stock tractor's position is its own rockshaft sensor's, not the lower
links' angle: the map is fitted on pairs (position, alpha) where alpha is
measured by an independent reference at each stop of the drive (an
inclinometer on a lower link; on a retrofitted tractor, tlog's own
potentiometer). The fit is judged on the stops it was not fitted on."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from processing._num import FloatArray


@dataclass(frozen=True)
class HitchMap:
    """alpha_deg = sum(coeffs[i] * pct**i) over [pct_min, pct_max] (ascending coefficients)."""

    coeffs: tuple[float, ...]
    pct_min: float
    pct_max: float
    #: RMS and largest error (deg) on the stops held out of the fit
    holdout_rms_deg: float = float("nan")
    holdout_max_deg: float = float("nan")
    points: int = 0

    def alpha_deg(self, pct: FloatArray | float) -> FloatArray:
        """The lower-link angle (deg) at a hitch position (%); nan outside the fitted range (no extrapolation)."""
        p = np.asarray(pct, dtype=np.float64)
        a = np.polynomial.polynomial.polyval(p, np.asarray(self.coeffs))
        return np.asarray(np.where((p >= self.pct_min - 0.5) & (p <= self.pct_max + 0.5), a, np.nan))

    def pct_for_alpha(self, alpha_deg: float) -> float:
        """The hitch position (%) that gives ``alpha_deg``: the map inverted on a 0.01 % grid (held to the range)."""
        grid = np.linspace(self.pct_min, self.pct_max, int((self.pct_max - self.pct_min) / 0.01) + 1)
        a = np.polynomial.polynomial.polyval(grid, np.asarray(self.coeffs))
        return float(grid[int(np.argmin(np.abs(a - alpha_deg)))])

    def as_plain(self) -> dict[str, object]:
        return {
            "coeffs": list(self.coeffs),
            "pct_min": self.pct_min,
            "pct_max": self.pct_max,
            "holdout_rms_deg": self.holdout_rms_deg,
            "holdout_max_deg": self.holdout_max_deg,
            "points": self.points,
        }

    @staticmethod
    def from_plain(d: dict[str, object]) -> HitchMap:
        c = d["coeffs"]
        assert isinstance(c, list)
        return HitchMap(
            tuple(float(x) for x in c),
            float(d["pct_min"]),  # type: ignore[arg-type]
            float(d["pct_max"]),  # type: ignore[arg-type]
            float(d.get("holdout_rms_deg", float("nan"))),  # type: ignore[arg-type]
            float(d.get("holdout_max_deg", float("nan"))),  # type: ignore[arg-type]
            int(d.get("points", 0)),  # type: ignore[call-overload]
        )


class HitchMapError(ValueError):
    """Too few usable stops, or a map that is not monotonic over its range."""


def fit_hitch_map(pct: FloatArray, alpha_deg: FloatArray, degree: int = 2) -> HitchMap:
    """Fit alpha(position) on every other stop (sorted by position), judge it
    on the rest, then refit on all of them. Non-finite pairs are dropped (and
    must leave at least ``2 (degree + 1)`` stops)."""
    p, a = np.asarray(pct, dtype=np.float64), np.asarray(alpha_deg, dtype=np.float64)
    ok = np.isfinite(p) & np.isfinite(a)
    p, a = p[ok], a[ok]
    if p.size < 2 * (degree + 1):
        raise HitchMapError(f"{p.size} usable stops: at least {2 * (degree + 1)} are needed for degree {degree}")
    order = np.argsort(p)
    p, a = p[order], a[order]
    fit_i, hold_i = np.arange(0, p.size, 2), np.arange(1, p.size, 2)
    c_fit = np.polynomial.polynomial.polyfit(p[fit_i], a[fit_i], degree)
    err = np.polynomial.polynomial.polyval(p[hold_i], c_fit) - a[hold_i]
    coeffs = np.polynomial.polynomial.polyfit(p, a, degree)
    grid = np.linspace(p[0], p[-1], 200)
    slope = np.polynomial.polynomial.polyval(grid, np.polynomial.polynomial.polyder(coeffs))
    if not (np.all(slope < 0) or np.all(slope > 0)):
        raise HitchMapError("the fitted map is not monotonic over the drive's range: drive it again, stop by stop")
    return HitchMap(
        tuple(float(x) for x in coeffs),
        float(p[0]),
        float(p[-1]),
        float(np.sqrt(np.mean(err**2))),
        float(np.max(np.abs(err))),
        int(p.size),
    )
