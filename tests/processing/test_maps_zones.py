"""Management zones from k-means on normalised layers."""

from __future__ import annotations

import numpy as np
import pytest

from processing.maps.zones import kmeans, zones


def _clusters(seed: int = 0):  # type: ignore[no-untyped-def]
    rng = np.random.default_rng(seed)
    truth = np.repeat([0, 1, 2], 300)
    centre_kn = np.array([20.0, 35.0, 50.0])[truth]
    centre_mm = np.array([5.0, -5.0, 15.0])[truth]
    return truth, centre_kn + rng.normal(0, 1.5, truth.size), centre_mm + rng.normal(0, 1.0, truth.size)


def test_clearly_separated_clusters_are_separated_exactly() -> None:
    truth, kn, mm = _clusters()
    z = zones({"soil_resistance": kn, "micro_relief": mm}, k=3, seed=1, area_ha_per_node=0.0004)
    # zones numbered by the first layer's mean: the 20 kN cluster is zone 1
    assert np.array_equal(z.labels, truth + 1)
    assert [s.nodes for s in z.stats] == [300, 300, 300]
    assert z.stats[0].mean["soil_resistance"] == pytest.approx(20.0, abs=0.3)
    assert z.stats[2].sd["soil_resistance"] == pytest.approx(1.5, abs=0.3)
    assert z.stats[1].area_ha == pytest.approx(0.12)
    assert "3 zones" in z.describe()


def test_the_numbering_does_not_depend_on_the_seed() -> None:
    _t, kn, mm = _clusters(3)
    a = zones({"a": kn, "b": mm}, k=3, seed=1).labels
    b = zones({"a": kn, "b": mm}, k=3, seed=99).labels
    assert np.array_equal(a, b)


def test_normalisation_lets_a_small_unit_count() -> None:
    """Clusters only in the mm layer (a few mm apart) are found though the kN layer is hundreds wide."""
    rng = np.random.default_rng(2)
    n = 400
    truth = np.repeat([0, 1], n // 2)
    kn = rng.uniform(0, 400, n) * 0.0 + rng.normal(300, 0.5, n)
    mm = np.where(truth == 0, 0.0, 4.0) + rng.normal(0, 0.2, n)
    z = zones({"kn": kn, "mm": mm}, k=2, seed=0)
    groups = {tuple(np.unique(z.labels[truth == t])) for t in (0, 1)}
    assert groups == {(1,), (2,)} or groups == {(2,), (1,)}


def test_nodes_missing_a_layer_get_no_zone() -> None:
    _t, kn, mm = _clusters()
    mm[:10] = np.nan
    z = zones({"a": kn, "b": mm}, k=3)
    assert (z.labels[:10] == 0).all() and (z.labels[10:] > 0).all()


def test_bad_requests_are_refused() -> None:
    with pytest.raises(ValueError, match="cannot make"):
        kmeans(np.zeros((2, 1)), 3)
    with pytest.raises(ValueError, match="at least 1"):
        kmeans(np.zeros((5, 1)), 0)
