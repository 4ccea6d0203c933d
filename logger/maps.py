"""Maps of pass cells: GeoJSON (WGS84 polygons with every cell value as a
property), a self-contained HTML page (inline SVG, a legend, a tooltip; no
network needed) and PNG (Pillow) for reports.

Each cell is drawn as the rectangle its pass worked: the segment from the
cell's first to its last position, as wide as the implement. Cells without a
position (a pass without GNSS) cannot be placed and are counted, not drawn.
"""

from __future__ import annotations

import html
import json
import math
import os
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from processing.geo import to_local, to_wgs84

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


def _corners(d: MapData, lat_c: float, lon_c: float) -> tuple[np.ndarray, np.ndarray]:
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


def _centre(d: MapData) -> tuple[float, float]:
    c = d.columns
    return float(np.mean(c["lat0_deg"])), float(np.mean(c["lon0_deg"]))


def _range(d: MapData) -> tuple[float, float]:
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
    lo, hi = _range(d)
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


def _clean(v: Any) -> Any:
    if isinstance(v, (float, np.floating)):
        f = float(v)
        return f if math.isfinite(f) else None
    if isinstance(v, np.integer):
        return int(v)
    return v


def _json_column(a: np.ndarray, decimals: int | None) -> list[str]:
    """A column as JSON literals (null for NaN), column-wise."""
    if a.dtype.kind in "iub":
        return json.dumps(a.astype(np.int64).tolist())[1:-1].split(", ") if a.size else []
    if a.dtype.kind == "f":
        v = np.round(a, decimals) if decimals is not None else a
        if not v.size:
            return []
        # json's own float formatting, in C, over the whole column at once
        return json.dumps(v.tolist()).replace("NaN", "null").replace("Infinity", "null")[1:-1].split(", ")
    return [json.dumps(_clean(x)) for x in a.tolist()]


#: decimals kept in the GeoJSON properties (the measurements' own resolution and then some)
_DECIMALS = {"lat0_deg": 8, "lon0_deg": 8, "lat1_deg": 8, "lon1_deg": 8, "alt_m": 3}


def write_geojson(d: MapData, path: str | os.PathLike[str], extra: dict[int, dict[str, Any]] | None = None) -> int:
    """Cells as WGS84 polygons, every value a property (plus ``value``, the layer's); returns the count."""
    n = len(d)
    lines: list[str] = []
    if n:
        lat_c, lon_c = _centre(d)
        xs, ys = _corners(d, lat_c, lon_c)
        lat, lon = to_wgs84(xs, ys, lat_c, lon_c)
        lat_s, lon_s = np.round(lat, 8).tolist(), np.round(lon, 8).tolist()
        names = list(d.columns)
        cols = [_json_column(d.columns[k], _DECIMALS.get(k, 4)) for k in names]
        value = _json_column(d.values.astype(np.float64), 4)
        extra = extra or {}
        pids = d.columns["pass_id"].tolist()
        extra_s = {pid: "".join(f",{json.dumps(k)}:{json.dumps(v)}" for k, v in e.items()) for pid, e in extra.items()}
        head = ",".join(f'"{k}":%s' for k in names)
        tmpl = (
            '{"type":"Feature","geometry":{"type":"Polygon","coordinates":[[[%s,%s],[%s,%s],[%s,%s],[%s,%s],[%s,%s]]]},'
            '"properties":{' + head + "%s" + f',"layer":{json.dumps(d.layer)},"value":%s' + "}}"
        )
        ring = [
            (lo[0], la[0], lo[1], la[1], lo[2], la[2], lo[3], la[3], lo[0], la[0])
            for lo, la in zip(lon_s, lat_s, strict=True)
        ]
        ex = [extra_s.get(int(p), "") for p in pids]
        # one %-format per feature over columns already turned into JSON text
        rows = zip(ring, zip(*cols, strict=True), ex, value, strict=True)
        lines = [tmpl % (*g, *props, e, v) for g, props, e, v in rows]
    with open(path, "w", encoding="utf-8") as fh:
        fh.write('{"type":"FeatureCollection","name":"tlog_cells",')
        fh.write('"crs":{"type":"name","properties":{"name":"urn:ogc:def:crs:OGC:1.3:CRS84"}},"features":[\n')
        fh.write(",\n".join(lines))
        fh.write("\n]}\n")
    return n


def _project(d: MapData, width_px: int, margin_px: int) -> tuple[np.ndarray, np.ndarray, int, float]:
    """Cell corners in pixels (y down), the image height and metres per pixel."""
    lat_c, lon_c = _centre(d)
    xs, ys = _corners(d, lat_c, lon_c)
    x0, x1, y0, y1 = xs.min(), xs.max(), ys.min(), ys.max()
    span = max(x1 - x0, 1.0)
    scale = (width_px - 2 * margin_px) / span
    height = math.ceil((y1 - y0) * scale) + 2 * margin_px
    px = (xs - x0) * scale + margin_px
    py = (y1 - ys) * scale + margin_px
    return px, py, height, 1.0 / scale


def _legend_stops(d: MapData, k: int = 5) -> list[tuple[float, str]]:
    lo, hi = _range(d)
    out = []
    for i in range(k):
        v = lo + (hi - lo) * i / (k - 1)
        out.append((i / (k - 1), f"{v:.3g}"))
    return out


def _hex(rgb: np.ndarray) -> list[str]:
    return [f"#{int(r):02x}{int(g):02x}{int(b):02x}" for r, g, b in rgb]


def write_html(d: MapData, path: str | os.PathLike[str], title: str) -> int:
    """One self-contained page: the cells in SVG coloured by the layer, a legend, a tooltip."""
    label = LAYERS[d.layer][1]
    n = len(d)
    paths: list[str] = []
    width_px, height_px, m_px = 1000, 200, 1.0
    if n:
        px, py, height_px, m_px = _project(d, width_px, 20)
        cols = _hex(colours(d))
        pxr, pyr = np.round(px, 1).tolist(), np.round(py, 1).tolist()
        for i in range(n):
            a, b = pxr[i], pyr[i]
            paths.append(
                f'<path d="M{a[0]} {b[0]}L{a[1]} {b[1]}L{a[2]} {b[2]}L{a[3]} {b[3]}Z" fill="{cols[i]}" data-i="{i}"/>'
            )
    lut = _DIV if d.layer in _DIVERGING else _SEQ
    grad = "".join(
        f'<stop offset="{j / (lut.shape[0] - 1):.3f}" stop-color="#{int(r):02x}{int(g):02x}{int(b):02x}"/>'
        for j, (r, g, b) in enumerate(lut)
    )
    ticks = "".join(
        f'<text x="{20 + f * 300:.0f}" y="44" font-size="12" text-anchor="middle">{html.escape(t)}</text>'
        for f, t in _legend_stops(d)
    )
    info = {
        "v": [_clean(x) for x in d.values.tolist()],
        "pass": [int(x) for x in d.columns["pass_id"].tolist()] if n else [],
        "cell": [int(x) for x in d.columns["cell_index"].tolist()] if n else [],
    }
    scale_m = _nice(150 * m_px)
    scale_px = scale_m / m_px
    unplaced = f" &middot; {d.unplaced} cells without a position not drawn" if d.unplaced else ""
    doc = f"""<!DOCTYPE html>
<html lang="en"><head><meta charset="utf-8"><title>{html.escape(title)}</title>
<style>body{{font-family:sans-serif;margin:16px}}#tip{{position:fixed;pointer-events:none;background:#fff;
border:1px solid #888;padding:2px 6px;font-size:12px;display:none}}svg path:hover{{stroke:#000;stroke-width:1}}</style>
</head><body>
<h2>{html.escape(title)}</h2>
<p>{html.escape(label)} &middot; {n} cells{unplaced}</p>
<svg xmlns="http://www.w3.org/2000/svg" width="340" height="56" role="img" aria-label="legend">
<defs><linearGradient id="g">{grad}</linearGradient></defs>
<rect x="20" y="8" width="300" height="20" fill="url(#g)" stroke="#444"/>{ticks}</svg>
<div><svg id="map" xmlns="http://www.w3.org/2000/svg" width="{width_px}" height="{height_px}"
 viewBox="0 0 {width_px} {height_px}" style="border:1px solid #ccc;background:#fafafa">
<g shape-rendering="crispEdges">{"".join(paths)}</g>
<line x1="20" y1="{height_px - 8}" x2="{20 + scale_px:.1f}" y2="{height_px - 8}" stroke="#000" stroke-width="3"/>
<text x="20" y="{height_px - 12}" font-size="12">{scale_m:g} m</text></svg></div>
<div id="tip"></div>
<script>
const D={json.dumps(info, allow_nan=False)};
const tip=document.getElementById("tip");
document.getElementById("map").addEventListener("mousemove",e=>{{
 const i=e.target.dataset?e.target.dataset.i:undefined;
 if(i===undefined){{tip.style.display="none";return;}}
 const v=D.v[i];
 tip.textContent="pass "+D.pass[i]+", cell "+D.cell[i]+": "+(v===null?"no value":v.toPrecision(4));
 tip.style.left=(e.clientX+12)+"px";tip.style.top=(e.clientY+12)+"px";tip.style.display="block";
}});
</script></body></html>
"""
    Path(path).write_text(doc, encoding="utf-8")
    return n


def _nice(x: float) -> float:
    """A round number near ``x`` (1, 2 or 5 times a power of ten)."""
    if x <= 0:
        return 1.0
    p = 10 ** math.floor(math.log10(x))
    for f in (1, 2, 5, 10):
        if f * p >= x:
            return float(f * p)
    return float(10 * p)


def write_png(d: MapData, path: str | os.PathLike[str], title: str, width_px: int = 1600) -> int:
    """The map as a PNG with a title, a legend and a scale bar."""
    from PIL import Image, ImageDraw

    n = len(d)
    top, bottom = 40, 70
    if n:
        px, py, h, m_px = _project(d, width_px, 20)
    else:
        px = py = np.zeros((0, 4))
        h, m_px = 200, 1.0
    img = Image.new("RGB", (width_px, h + top + bottom), (255, 255, 255))
    dr = ImageDraw.Draw(img)
    dr.text((20, 12), f"{title}  ({LAYERS[d.layer][1]}, {n} cells)", fill=(0, 0, 0))
    if n:
        cols = [tuple(int(x) for x in c) for c in colours(d)]
        pts = np.stack([px, py + top], axis=2).tolist()
        for i in range(n):
            dr.polygon([tuple(p) for p in pts[i]], fill=cols[i])
    # legend
    lut = _DIV if d.layer in _DIVERGING else _SEQ
    y0 = h + top + 15
    for x in range(300):
        f = x / 299 * (lut.shape[0] - 1)
        i = min(int(f), lut.shape[0] - 2)
        w = f - i
        c = lut[i] * (1 - w) + lut[i + 1] * w
        dr.line([(20 + x, y0), (20 + x, y0 + 16)], fill=tuple(int(v) for v in c))
    for f, t in _legend_stops(d):
        dr.text((20 + f * 300 - 10, y0 + 22), t, fill=(0, 0, 0))
    scale_m = _nice(150 * m_px)
    x1 = 400 + scale_m / m_px
    dr.line([(400, y0 + 8), (x1, y0 + 8)], fill=(0, 0, 0), width=3)
    dr.text((400, y0 + 22), f"{scale_m:g} m", fill=(0, 0, 0))
    img.save(path, format="PNG")
    return n


WRITERS: dict[str, Callable[..., int]] = {".geojson": write_geojson, ".json": write_geojson, ".html": write_html}
