"""The variogram of a surface as a picture (Pillow): the experimental
semivariance per lag bin (dots, area by the number of pairs) and the fitted
model (line), with the method and the model's parameters in the title. A
surface interpolated by IDW shows its experimental variogram and why no
model was used."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
from PIL import Image, ImageDraw, ImageFont

from processing.maps.surface import ORDINARY_KRIGING, Surface


def _ticks(lo: float, hi: float, n: int = 5) -> list[float]:
    span = hi - lo if hi > lo else 1.0
    raw = span / n
    mag = 10 ** math.floor(math.log10(raw))
    step = next(m * mag for m in (1, 2, 2.5, 5, 10) if m * mag >= raw)
    start = math.ceil(lo / step) * step
    return [start + i * step for i in range(int((hi - start) / step) + 1)]


def write_variogram_png(surface: Surface, path: str | Path, size: tuple[int, int] = (720, 480)) -> Path:
    """Draw the variogram of ``surface`` to ``path`` (PNG)."""
    vg = surface.variogram
    w, h = size
    img = Image.new("RGB", size, "white")
    d = ImageDraw.Draw(img)
    font = ImageFont.load_default()
    left, right, top, bottom = 80, 20, 60, 60
    pw, ph = w - left - right, h - top - bottom
    x = np.asarray(vg.bin_centres_m, dtype=np.float64)
    y = np.asarray(vg.gamma, dtype=np.float64)
    ok = np.isfinite(x) & np.isfinite(y) & (np.asarray(vg.pairs) > 0) if x.size else np.zeros(0, dtype=bool)
    xmax = float(x[ok].max()) * 1.05 if ok.any() else 1.0
    hx = np.linspace(0.0, xmax, 200)
    model = vg.model_gamma(hx) if vg.model else np.full(hx.size, np.nan)
    ys = np.concatenate((y[ok], model[np.isfinite(model)]))
    ymax = float(ys.max()) * 1.1 if ys.size and float(ys.max()) > 0 else 1.0

    def px(v: float) -> float:
        return left + v / xmax * pw

    def py(v: float) -> float:
        return top + ph - v / ymax * ph

    d.rectangle([left, top, left + pw, top + ph], outline="black")
    for t in _ticks(0.0, xmax):
        d.line([px(t), top + ph, px(t), top + ph + 5], fill="black")
        d.text((px(t) - 10, top + ph + 8), f"{t:g}", fill="black", font=font)
    for t in _ticks(0.0, ymax):
        d.line([left - 5, py(t), left, py(t)], fill="black")
        d.text((5, py(t) - 6), f"{t:.4g}", fill="black", font=font)
    d.text((left + pw / 2 - 30, h - 25), "lag, m", fill="black", font=font)
    d.text((5, top - 20), f"semivariance, {surface.unit}^2", fill="black", font=font)
    if ok.any():
        pairs = np.asarray(vg.pairs, dtype=np.float64)[ok]
        rad = 2.0 + 5.0 * np.sqrt(pairs / pairs.max())
        for xv, yv, r in zip(x[ok], y[ok], rad, strict=True):
            d.ellipse([px(xv) - r, py(yv) - r, px(xv) + r, py(yv) + r], fill=(33, 102, 172))
    if vg.model and np.isfinite(model).any():
        line = [(px(a), py(b)) for a, b in zip(hx, model, strict=True) if np.isfinite(b) and b <= ymax]
        if len(line) > 1:
            d.line(line, fill=(178, 24, 43), width=2)
    title = f"{surface.name}: {surface.method}"
    sub = vg.describe() if surface.method == ORDINARY_KRIGING else f"IDW: {vg.reason}"
    d.text((left, 10), title, fill="black", font=font)
    d.text((left, 28), sub[:110], fill="black", font=font)
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    img.save(path, format="PNG")
    return path
