"""Maps of pass cells: the layers, the cells of a layer with their colours,
and the geometry every export draws (``logger/agronomy/exports/``: GeoJSON,
the self-contained HTML page, PNG).

Each cell is drawn as the rectangle its pass worked: the segment from the
cell's first to its last position, as wide as the implement. Cells without a
position (a pass without GNSS) cannot be placed and are counted, not drawn.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from processing.geo import to_local

#: layer name -> (cell column, label with unit)
LAYERS: dict[str, tuple[str, str]] = {
    "soil-resistance": ("soil_resistance_kn", "soil resistance: draught at the reference depth, kN"),
    "draught": ("draught_kn", "draught, kN"),
    "specific-draught": ("specific_draught_kn_m", "specific draught, kN/m"),
    "depth": ("depth_mm", "depth, mm"),
    "depth-error": ("depth_error_mm", "depth - set depth, mm"),
    "slip": ("slip_rear", "rear wheel slip"),
    "fuel": ("fuel_l_ha", "fuel, L/ha"),
    "altitude": ("alt_m", "GNSS altitude, m"),
    "pitch": ("pitch_deg", "pitch, deg"),
    "roughness": ("roughness_mm", "axle-height roughness, mm RMS"),
    "sinkage": ("sinkage_mm", "sinkage, mm"),
}
_DIVERGING = {"depth-error"}

# viridis, 9 stops
_SEQ = np.array(
    [
        [68, 1, 84], [71, 44, 122], [59, 81, 139], [44, 113, 142], [33, 144, 141],
        [39, 173, 129], [92, 200, 99], [170, 220, 50], [253, 231, 37],
    ],
    dtype=np.float64,
)  # fmt: skip
_DIV = np.array([[33, 102, 172], [103, 169, 207], [247, 247, 247], [239, 138, 98], [178, 24, 43]], dtype=np.float64)


def ramp(layer: str) -> np.ndarray:
    """The colour stops of a layer's ramp (diverging for signed layers)."""
    return _DIV if layer in _DIVERGING else _SEQ


@dataclass
class MapData:
    """Cells to map: every cell column (numpy arrays), the pass each is in and the implement width."""

    columns: dict[str, np.ndarray]
    width_m: np.ndarray
    layer: str
    unplaced: int = 0

    @property
    def values(self) -> np.ndarray:
        return self.columns[LAYERS[self.layer][0]]

    def __len__(self) -> int:
        return int(self.values.size)


def map_data(cells: dict[str, np.ndarray], width_by_pass: dict[int, float], layer: str) -> MapData:
    """Cells (as ``storage.summary_db.cells_for`` gives them) ready to draw: only those with a position."""
    if layer not in LAYERS:
        raise ValueError(f"unknown layer {layer!r} (layers: {', '.join(LAYERS)})")
    cols = {k: np.asarray(v) for k, v in cells.items()}
    if not cols or not cols["pass_id"].size:
        return MapData({k: np.zeros(0) for k in cells}, np.zeros(0), layer)
    lat0 = cols["lat0_deg"].astype(np.float64)
    lat1 = cols["lat1_deg"].astype(np.float64)
    lon0 = cols["lon0_deg"].astype(np.float64)
    lon1 = cols["lon1_deg"].astype(np.float64)
    ok = np.isfinite(lat0) & np.isfinite(lat1) & np.isfinite(lon0) & np.isfinite(lon1)
    width = np.asarray([width_by_pass.get(int(p), 3.0) for p in cols["pass_id"]], dtype=np.float64)
    return MapData({k: v[ok] for k, v in cols.items()}, width[ok], layer, int((~ok).sum()))


def corners(d: MapData, lat_c: float, lon_c: float) -> tuple[np.ndarray, np.ndarray]:
    """Local (east, north) metres of each cell's rectangle: arrays (n, 4)."""
    c = d.columns
    e0, n0 = to_local(c["lat0_deg"], c["lon0_deg"], lat_c, lon_c)
    e1, n1 = to_local(c["lat1_deg"], c["lon1_deg"], lat_c, lon_c)
    de, dn = e1 - e0, n1 - n0
    ln = np.hypot(de, dn)
    ln = np.where(ln > 1e-6, ln, 1.0)
    # a cell with no length (standing still) is drawn as a square
    ue = np.where(np.hypot(de, dn) > 1e-6, de / ln, 1.0)
    un = np.where(np.hypot(de, dn) > 1e-6, dn / ln, 0.0)
    short = np.hypot(de, dn) <= 1e-6
    e1 = np.where(short, e0 + d.width_m, e1)
    n1 = np.where(short, n0, n1)
    ox, oy = -un * d.width_m / 2, ue * d.width_m / 2
    # counter-clockwise, as RFC 7946 wants exterior rings
    xs = np.stack([e0 - ox, e1 - ox, e1 + ox, e0 + ox], axis=1)
    ys = np.stack([n0 - oy, n1 - oy, n1 + oy, n0 + oy], axis=1)
    return xs, ys


def centre(d: MapData) -> tuple[float, float]:
    c = d.columns
    return float(np.mean(c["lat0_deg"])), float(np.mean(c["lon0_deg"]))


def value_range(d: MapData) -> tuple[float, float]:
    v = d.values[np.isfinite(d.values)]
    if not v.size:
        return 0.0, 1.0
    lo, hi = (float(x) for x in np.percentile(v, [2, 98]))
    if d.layer in _DIVERGING:
        m = max(abs(lo), abs(hi), 1e-9)
        return -m, m
    if hi <= lo:
        hi = lo + 1.0
    return lo, hi


def colours(d: MapData) -> np.ndarray:
    """RGB (n, 3) uint8 per cell; grey where the value is missing."""
    lo, hi = value_range(d)
    lut = _DIV if d.layer in _DIVERGING else _SEQ
    v = d.values.astype(np.float64)
    f = np.clip((v - lo) / (hi - lo), 0.0, 1.0)
    x = np.where(np.isfinite(f), f, 0.0) * (lut.shape[0] - 1)
    i = np.minimum(x.astype(np.int64), lut.shape[0] - 2)
    w = (x - i)[:, None]
    rgb = lut[i] * (1 - w) + lut[i + 1] * w
    rgb[~np.isfinite(v)] = (160, 160, 160)
    out: np.ndarray = np.rint(rgb).astype(np.uint8)
    return out


def clean_value(v: Any) -> Any:
    if isinstance(v, (float, np.floating)):
        f = float(v)
        return f if math.isfinite(f) else None
    if isinstance(v, np.integer):
        return int(v)
    return v


def project(d: MapData, width_px: int, margin_px: int) -> tuple[np.ndarray, np.ndarray, int, float]:
    """Cell corners in pixels (y down), the image height and metres per pixel."""
    lat_c, lon_c = centre(d)
    xs, ys = corners(d, lat_c, lon_c)
    x0, x1, y0, y1 = xs.min(), xs.max(), ys.min(), ys.max()
    span = max(x1 - x0, 1.0)
    scale = (width_px - 2 * margin_px) / span
    height = math.ceil((y1 - y0) * scale) + 2 * margin_px
    px = (xs - x0) * scale + margin_px
    py = (y1 - ys) * scale + margin_px
    return px, py, height, 1.0 / scale


def legend_stops(d: MapData, k: int = 5) -> list[tuple[float, str]]:
    lo, hi = value_range(d)
    out = []
    for i in range(k):
        v = lo + (hi - lo) * i / (k - 1)
        out.append((i / (k - 1), f"{v:.3g}"))
    return out


def hex_colours(rgb: np.ndarray) -> list[str]:
    return [f"#{int(r):02x}{int(g):02x}{int(b):02x}" for r, g, b in rgb]


def nice_step(x: float) -> float:
    """A round number near ``x`` (1, 2 or 5 times a power of ten)."""
    if x <= 0:
        return 1.0
    p = 10 ** math.floor(math.log10(x))
    for f in (1, 2, 5, 10):
        if f * p >= x:
            return float(f * p)
    return float(10 * p)
