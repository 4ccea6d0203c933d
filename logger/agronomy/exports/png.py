"""The map as a PNG (Pillow) for reports."""

from __future__ import annotations

import os

import numpy as np

from logger.agronomy.maps import (
    LAYERS,
    MapData,
    colours,
    legend_stops,
    nice_step,
    project,
    ramp,
)


def write_png(d: MapData, path: str | os.PathLike[str], title: str, width_px: int = 1600) -> int:
    """The map as a PNG with a title, a legend and a scale bar."""
    from PIL import Image, ImageDraw

    n = len(d)
    top, bottom = 40, 70
    if n:
        px, py, h, m_px = project(d, width_px, 20)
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
    lut = ramp(d.layer)
    y0 = h + top + 15
    for x in range(300):
        f = x / 299 * (lut.shape[0] - 1)
        i = min(int(f), lut.shape[0] - 2)
        w = f - i
        c = lut[i] * (1 - w) + lut[i + 1] * w
        dr.line([(20 + x, y0), (20 + x, y0 + 16)], fill=tuple(int(v) for v in c))
    for f, t in legend_stops(d):
        dr.text((20 + f * 300 - 10, y0 + 22), t, fill=(0, 0, 0))
    scale_m = nice_step(150 * m_px)
    x1 = 400 + scale_m / m_px
    dr.line([(400, y0 + 8), (x1, y0 + 8)], fill=(0, 0, 0), width=3)
    dr.text((400, y0 + 22), f"{scale_m:g} m", fill=(0, 0, 0))
    img.save(path, format="PNG")
    return n
