"""The field: soil resistance in space and the surface's height, from a seed.

Small scale: soil resistance is a smooth random field (Fourier modes, 30-150
m wavelengths) plus compacted patches (Gaussian bumps), normalised so that
the field's mean is the reference soil (k = 1); the surface is a slope plus
undulations in three wavelength bands.

Large scale (``FieldSpec.variation``, :data:`fieldsim.specs.VARIATION`): soil
zones with smooth boundaries (a soft Voronoi partition, each zone its own
resistance and moisture), a gradient of resistance across the field,
moisture gathering in low ground (wetter soil: lower cone index, so less
draught, deeper ruts and more rolling resistance: :mod:`fieldsim.physics`),
and a large-scale surface trend (a tilted plane and a broad rise or hollow).
Drawn after the small-scale field from the same generator, so that a seed's
small-scale field is the same at every level and ``none`` is that field
alone; the combined resistance's mean over the field stays the reference
soil's.
"""

from __future__ import annotations

import math

import numpy as np

from fieldsim import physics as ph
from fieldsim.specs import VARIATION, SimSpec
from processing._num import FloatArray


class FieldModel:
    """Soil resistance and surface height over the field, from a seed."""

    def __init__(self, spec: SimSpec, rng: np.random.Generator) -> None:
        f, soil, surf = spec.field, spec.soil, spec.surface
        self.soil = soil

        def modes(n: int, lam_lo: float, lam_hi: float, amp: float) -> tuple[FloatArray, ...]:
            lam = rng.uniform(lam_lo, lam_hi, n)
            ang = rng.uniform(0, math.pi, n)
            k = 2 * math.pi / lam
            a = rng.normal(0, 1, n)
            a *= amp * math.sqrt(2.0 / n) / max(float(np.sqrt(np.mean(a * a))), 1e-9) / math.sqrt(2.0)
            return k * np.cos(ang), k * np.sin(ang), rng.uniform(0, 2 * math.pi, n), a

        # the std of a sum of n modes with these amplitudes is amp
        self._soil = modes(12, 30.0, 150.0, soil.smooth_std)
        w, h = f.length_m, f.passes * f.spacing_m
        # compacted patches by area, so that a small test field is not all patch
        n = max(1, round(w * h / 10_000.0 * soil.patches_per_ha)) if soil.patches_per_ha > 0 else 0
        self.patches = (
            np.column_stack((rng.uniform(0.1 * w, 0.9 * w, n), rng.uniform(0.0, max(h - f.spacing_m, 1.0), n)))
            if n
            else np.zeros((0, 2))
        )
        self.patch_gain = rng.uniform(0.7, 1.3, n) * soil.patch_gain if n else np.zeros(0)
        bands = (
            modes(6, 60.0, 150.0, surf.long_mm),
            modes(10, 8.0, 25.0, surf.mid_mm),
            modes(10, 2.0, 5.0, surf.short_mm),
        )
        # the reference soil is the field's mean: base level so that mean(k) = 1
        gx, gy = np.meshgrid(np.linspace(0, w, 81), np.linspace(0, max(h - f.spacing_m, 1.0), 41))
        self._soil_base = 0.0
        self._soil_base = 1.0 - float(np.mean(self.small_resistance(gx.ravel(), gy.ravel())))
        self._surface = tuple(np.concatenate([b[i] for b in bands]) for i in range(4))
        self.slope = f.slope_pct / 100.0

        # --- the large scale, drawn after the small scale (whose draws it leaves as they were)
        v = self.variation = VARIATION[f.variation]
        self.varies = v.active
        y1 = max(h - f.spacing_m, 1.0)
        self._centre = (0.5 * w, 0.5 * y1)
        size = v.zone_size_m
        ix, iy = np.meshgrid(np.arange(math.ceil((w + size) / size)), np.arange(math.ceil((y1 + size) / size)))
        jit = rng.uniform(0.0, 1.0, (2, ix.size))
        #: zone centres (m), a jittered grid reaching half a zone past the field
        self.zone_xy = np.column_stack(((ix.ravel() + jit[0] - 0.5) * size, (iy.ravel() + jit[1] - 0.5) * size))
        n_z = ix.size
        #: each zone's resistance factor and moisture offset (volumetric %-points)
        self.zone_gain = np.maximum(1.0 + v.zone_std * rng.normal(0.0, 1.0, n_z), 0.5)
        self.zone_moisture_pct = v.zone_moisture_std_pct * rng.normal(0.0, 1.0, n_z)
        self._grad_dir = float(rng.uniform(0.0, 2 * math.pi))
        self._tilt_dir = float(rng.uniform(0.0, 2 * math.pi))
        self._rise_xy = (float(rng.uniform(0.0, w)), float(rng.uniform(0.0, y1)))
        self._rise_sign = float(rng.choice((-1.0, 1.0)))
        # the field's mean moisture is the reference soil's, and its mean large-scale factor 1
        self._moisture_base = 0.0
        self._large_norm = 1.0
        if self.varies:
            gxr, gyr = gx.ravel(), gy.ravel()
            self._moisture_base = -float(np.mean(self.moisture_pct(gxr, gyr) - soil.ref_moisture_pct))
            self._large_norm = float(np.mean(self.large_factor(gxr, gyr)))

    @staticmethod
    def _eval(m: tuple[FloatArray, ...], x: FloatArray, y: FloatArray) -> FloatArray:
        kx, ky, ph, a = m
        out: FloatArray = np.sin(np.multiply.outer(x, kx) + np.multiply.outer(y, ky) + ph) @ a
        return out

    def _along(self, x: FloatArray, y: FloatArray, ang: float) -> FloatArray:
        """Distance (m) from the field's centre along the direction ``ang``."""
        cx, cy = self._centre
        out: FloatArray = (np.asarray(x) - cx) * math.cos(ang) + (np.asarray(y) - cy) * math.sin(ang)
        return out

    def _zone_weights(self, x: FloatArray, y: FloatArray) -> FloatArray:
        """Each zone's share at a point (..., zones): a soft nearest centre."""
        d = np.hypot(np.subtract.outer(x, self.zone_xy[:, 0]), np.subtract.outer(y, self.zone_xy[:, 1]))
        w = np.exp(-(d - d.min(axis=-1, keepdims=True)) / self.variation.zone_boundary_m)
        out: FloatArray = w / w.sum(axis=-1, keepdims=True)
        return out

    def zone(self, x: FloatArray, y: FloatArray) -> np.ndarray:
        """The soil zone at a point: the index of its nearest zone centre."""
        d2 = np.subtract.outer(x, self.zone_xy[:, 0]) ** 2 + np.subtract.outer(y, self.zone_xy[:, 1]) ** 2
        return np.argmin(d2, axis=-1)  # type: ignore[no-any-return]

    def zone_factor(self, x: FloatArray, y: FloatArray) -> FloatArray:
        """The soil zones' resistance factor, blended across their boundaries."""
        if not self.varies:
            return np.ones(np.shape(x))
        out: FloatArray = self._zone_weights(x, y) @ self.zone_gain
        return out

    def gradient_factor(self, x: FloatArray, y: FloatArray) -> FloatArray:
        """The resistance gradient across the field (1 at its centre)."""
        out: FloatArray = 1.0 + self.variation.gradient_per_100m / 100.0 * self._along(x, y, self._grad_dir)
        return out

    def trend_mm(self, x: FloatArray, y: FloatArray) -> FloatArray:
        """The large-scale surface trend (mm, 0 at the field's centre): a tilted
        plane and a broad rise or hollow."""
        v = self.variation
        if not self.varies:
            return np.zeros(np.shape(x))
        r2 = (np.asarray(x) - self._rise_xy[0]) ** 2 + (np.asarray(y) - self._rise_xy[1]) ** 2
        rise = self._rise_sign * v.rise_m * 1000.0 * np.exp(-r2 / (2.0 * v.rise_scale_m**2))
        out: FloatArray = v.tilt_pct * 10.0 * self._along(x, y, self._tilt_dir) + rise
        return out

    def moisture_pct(self, x: FloatArray, y: FloatArray) -> FloatArray:
        """Volumetric water content of the soil (%): the zone's, wetter in low
        ground (below the large-scale trend's mean), the field's mean the
        reference soil's."""
        if not self.varies:
            return np.full(np.shape(x), self.soil.ref_moisture_pct)
        return self._moisture(x, y, self._zone_weights(x, y))

    def _moisture(self, x: FloatArray, y: FloatArray, weights: FloatArray) -> FloatArray:
        low_m = -self.trend_mm(x, y) / 1000.0
        out: FloatArray = (
            self.soil.ref_moisture_pct + self._moisture_base + weights @ self.zone_moisture_pct
            + self.variation.moisture_per_m_pct * low_m
        )  # fmt: skip
        return out

    def cone_index_ratio(self, x: FloatArray, y: FloatArray) -> FloatArray:
        """The soil's cone index relative to the reference soil's (its moisture)."""
        if not self.varies:
            return np.ones(np.shape(x))
        return ph.cone_index_ratio(self.moisture_pct(x, y), self.soil)

    def large_factor(self, x: FloatArray, y: FloatArray) -> FloatArray:
        """The large-scale resistance factor: zones x gradient x moisture's
        effect on draught, its mean over the field 1."""
        if not self.varies:
            return np.ones(np.shape(x))
        w = self._zone_weights(x, y)
        wet = ph.moisture_draught_factor(ph.cone_index_ratio(self._moisture(x, y, w), self.soil), self.soil)
        out: FloatArray = (w @ self.zone_gain) * self.gradient_factor(x, y) * wet / self._large_norm
        return out

    def resistance(self, x: FloatArray, y: FloatArray) -> FloatArray:
        """Soil resistance factor (1 = the reference soil): the small scale times the large scale, times the
        soil's changes (:class:`fieldsim.specs.SoilChange`)."""
        k = self.small_resistance(x, y)
        if self.varies:
            k = k * self.large_factor(x, y)
        if self.soil.changes:
            k = k * self.change_factor(x, y)
        return k

    def change_factor(self, x: FloatArray, y: FloatArray) -> FloatArray:
        """The soil's changes: 1 + gain inside each change's disc, 1 elsewhere (the changes multiply)."""
        out: FloatArray = np.ones(np.shape(x))
        for c in self.soil.changes:
            inside = (np.asarray(x) - c.east_m) ** 2 + (np.asarray(y) - c.north_m) ** 2 <= c.radius_m**2
            out = out * np.where(inside, 1.0 + c.gain, 1.0)
        return out

    def small_resistance(self, x: FloatArray, y: FloatArray) -> FloatArray:
        """The small-scale soil resistance factor alone (smooth field and patches)."""
        k = 1.0 + self._soil_base + self._eval(self._soil, x, y)
        if self.patches.size:
            r2 = self.soil.patch_radius_m**2
            d2 = (np.subtract.outer(x, self.patches[:, 0])) ** 2 + (np.subtract.outer(y, self.patches[:, 1])) ** 2
            k = k + np.exp(-d2 / (2 * r2)) @ self.patch_gain
        return np.maximum(k, 0.2)

    def in_patch(self, x: FloatArray, y: FloatArray, radius_factor: float = 1.0) -> np.ndarray:
        """True within ``radius_factor`` patch radii of a compacted patch's centre."""
        if not self.patches.size:
            return np.zeros(np.shape(x), dtype=bool)
        d2 = (np.subtract.outer(x, self.patches[:, 0])) ** 2 + (np.subtract.outer(y, self.patches[:, 1])) ** 2
        return np.any(d2 <= (radius_factor * self.soil.patch_radius_m) ** 2, axis=-1)  # type: ignore[no-any-return]

    def height_mm(self, x: FloatArray, y: FloatArray) -> FloatArray:
        """Surface height (mm) relative to the origin: the slope, the undulations
        and the large-scale trend."""
        z = self.slope * x * 1000.0 + self._eval(self._surface, x, y)
        if not self.varies:
            return z
        return z + self.trend_mm(x, y)
