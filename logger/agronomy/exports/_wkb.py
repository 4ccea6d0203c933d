"""Well-known binary (little-endian) for the few geometry kinds the exports
write, vectorised with numpy: no geometry library needed."""

from __future__ import annotations

import struct
from collections.abc import Sequence

import numpy as np


def _split(buf: bytes, size: int, n: int) -> np.ndarray:
    out = np.empty(n, dtype=object)
    out[:] = [buf[i * size : (i + 1) * size] for i in range(n)]
    return out


def points(x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """WKB Points, one per (x, y)."""
    n = int(np.asarray(x).size)
    a = np.zeros(n, dtype=[("bo", "u1"), ("t", "<u4"), ("x", "<f8"), ("y", "<f8")])
    a["bo"], a["t"], a["x"], a["y"] = 1, 1, x, y
    return _split(a.tobytes(), a.dtype.itemsize, n)


def quads(xs: np.ndarray, ys: np.ndarray) -> np.ndarray:
    """WKB Polygons from corner arrays (n, 4), closed here."""
    n = int(xs.shape[0])
    a = np.zeros(n, dtype=[("bo", "u1"), ("t", "<u4"), ("nr", "<u4"), ("np", "<u4"), ("xy", "<f8", (5, 2))])
    a["bo"], a["t"], a["nr"], a["np"] = 1, 3, 1, 5
    a["xy"][:, :4, 0], a["xy"][:, :4, 1] = xs, ys
    a["xy"][:, 4, 0], a["xy"][:, 4, 1] = xs[:, 0], ys[:, 0]
    return _split(a.tobytes(), a.dtype.itemsize, n)


def _polygon(rings: Sequence[Sequence[Sequence[float]]]) -> bytes:
    parts = [struct.pack("<BII", 1, 3, len(rings))]
    for ring in rings:
        r = np.asarray(ring, dtype="<f8")[:, :2]
        parts.append(struct.pack("<I", r.shape[0]))
        parts.append(r.tobytes())
    return b"".join(parts)


def multipolygon(polygons: Sequence[Sequence[Sequence[Sequence[float]]]]) -> bytes:
    """One WKB MultiPolygon from GeoJSON-style polygons (each a list of rings)."""
    return struct.pack("<BII", 1, 6, len(polygons)) + b"".join(_polygon(p) for p in polygons)
