"""Management zones: k-means on normalised layers.

Each layer is brought to zero mean and unit standard deviation over the
nodes where every layer has a value, so that kN and mm weigh alike; k-means
(Lloyd's iterations from k-means++ starts, ``n_init`` seeded restarts, the
lowest within-zone sum of squares kept; fitted on a seeded sample of at most
20,000 nodes, then every node takes its nearest centre) groups the nodes. Zones are then
numbered 1..k by the first layer's mean, lowest first, so the numbering does
not depend on the seed. numpy only: the algorithm is twenty lines, and
scikit-learn would be a large dependency for it.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from processing._num import FloatArray


@dataclass(frozen=True)
class ZoneStats:
    """One zone: its size and each layer's mean and standard deviation (layer units)."""

    zone: int
    nodes: int
    area_ha: float
    mean: dict[str, float]
    sd: dict[str, float]


@dataclass
class Zones:
    """Zone labels (0 = no zone: a layer missing) over the nodes, and each zone's statistics."""

    labels: np.ndarray
    layers: tuple[str, ...]
    stats: list[ZoneStats]
    k: int
    seed: int
    inertia: float

    def describe(self) -> str:
        return f"{self.k} zones by k-means (seed {self.seed}) on normalised {', '.join(self.layers)}"


def kmeans(
    x: FloatArray, k: int, seed: int = 0, n_init: int = 3, max_iter: int = 100, fit_sample: int = 20_000
) -> tuple[np.ndarray, FloatArray, float]:
    """k-means of the rows of ``x`` (n, f): (labels 0..k-1, centres (k, f), inertia).

    The centres are fitted on a seeded sample of at most ``fit_sample`` rows
    (a 2 m grid of 100 ha has 250,000 nodes), then every row takes its nearest."""
    n = x.shape[0]
    if k < 1:
        raise ValueError(f"k must be at least 1, got {k}")
    if n < k:
        raise ValueError(f"{n} points cannot make {k} zones")
    rng = np.random.default_rng(seed)
    fit = x if n <= fit_sample else x[rng.choice(n, fit_sample, replace=False)]
    m = fit.shape[0]
    sq = np.einsum("ij,ij->i", fit, fit)
    best: tuple[float, FloatArray] | None = None
    for _ in range(n_init):
        centres = np.empty((k, x.shape[1]))
        centres[0] = fit[rng.integers(m)]
        d2 = np.maximum(sq - 2.0 * fit @ centres[0] + centres[0] @ centres[0], 0.0)
        for j in range(1, k):  # k-means++: the next centre drawn with probability ~ squared distance
            total = float(d2.sum())
            pick = rng.integers(m) if total <= 0 else np.searchsorted(np.cumsum(d2), rng.random() * total)
            c = fit[min(int(pick), m - 1)]
            centres[j] = c
            d2 = np.minimum(d2, np.maximum(sq - 2.0 * fit @ c + c @ c, 0.0))
        labels = np.full(m, -1, dtype=np.int64)
        inertia = np.inf
        for _it in range(max_iter):
            dist = sq[:, None] - 2.0 * fit @ centres.T + np.einsum("ij,ij->i", centres, centres)[None, :]
            new = np.argmin(dist, axis=1)
            inertia = float(np.maximum(dist[np.arange(m), new], 0.0).sum())
            if np.array_equal(new, labels):
                break
            labels = new
            counts = np.bincount(labels, minlength=k)
            for f in range(x.shape[1]):
                sums = np.bincount(labels, fit[:, f], minlength=k)
                centres[:, f] = np.where(counts > 0, sums / np.maximum(counts, 1), centres[:, f])
            for j in np.flatnonzero(counts == 0).tolist():  # an empty zone restarts at the furthest point
                centres[j] = fit[int(np.argmax(dist[np.arange(m), labels]))]
        if best is None or inertia < best[0]:
            best = (inertia, centres.copy())
    assert best is not None
    centres = best[1]
    dist = (
        np.einsum("ij,ij->i", x, x)[:, None] - 2.0 * x @ centres.T + np.einsum("ij,ij->i", centres, centres)[None, :]
    )
    labels = np.argmin(dist, axis=1)
    return labels, centres, float(np.maximum(dist[np.arange(n), labels], 0.0).sum())


def zones(
    layers: dict[str, FloatArray], k: int = 3, seed: int = 0, area_ha_per_node: float = 1.0, n_init: int = 3
) -> Zones:
    """Zones over nodes from equally shaped layer arrays (NaN: no value there)."""
    names = tuple(layers)
    if not names:
        raise ValueError("zones need at least one layer")
    shape = np.asarray(layers[names[0]]).shape
    stack = np.stack([np.asarray(layers[n], dtype=np.float64).ravel() for n in names], axis=1)
    ok = np.all(np.isfinite(stack), axis=1)
    labels = np.zeros(stack.shape[0], dtype=np.int64)
    if int(ok.sum()) < k:
        raise ValueError(f"only {int(ok.sum())} nodes have every layer: too few for {k} zones")
    data = stack[ok]
    mu, sd = data.mean(axis=0), data.std(axis=0)
    z = (data - mu) / np.where(sd > 0, sd, 1.0)
    lab, _centres, inertia = kmeans(z, k, seed, n_init)
    # number the zones by the first layer's mean, lowest first
    means0 = np.array([data[lab == j, 0].mean() if np.any(lab == j) else np.inf for j in range(k)])
    rank = np.empty(k, dtype=np.int64)
    rank[np.argsort(means0, kind="stable")] = np.arange(1, k + 1)
    labels[ok] = rank[lab]
    stats = []
    for zone in range(1, k + 1):
        sel = labels[ok] == zone
        nodes = int(sel.sum())
        stats.append(
            ZoneStats(
                zone,
                nodes,
                nodes * area_ha_per_node,
                {n: float(data[sel, i].mean()) if nodes else float("nan") for i, n in enumerate(names)},
                {n: float(data[sel, i].std(ddof=1)) if nodes > 1 else float("nan") for i, n in enumerate(names)},
            )
        )
    return Zones(labels.reshape(shape), names, stats, k, seed, inertia)
