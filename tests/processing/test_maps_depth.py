"""The index's depth (processing.maps.depth): the depth wheel where trusted,
else the predicted IID less the tine's compliance fitted on the field's own
depth-wheel samples (never raw IID); each cell says which."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from processing.maps import map_field
from processing.maps.depth import DEPTH_SOURCES, fit_compliance, index_depth


def test_the_compliance_is_fitted_where_the_wheel_works_else_the_configured_one() -> None:
    rng = np.random.default_rng(4)
    f = rng.uniform(15.0, 45.0, 2000)
    true = rng.uniform(250.0, 420.0, 2000)
    iid = true + 6.0 + 2.2 * f + rng.normal(0, 4.0, f.size)
    aid = true + rng.normal(0, 2.0, f.size)
    c = fit_compliance(iid, aid, f, np.ones(f.size, dtype=bool), configured_mm_kn=0.85)
    assert c.source == "fitted" and c.samples == 2000
    assert c.mm_per_kn == pytest.approx(2.2, abs=0.05) and c.intercept_mm == pytest.approx(6.0, abs=2.0)
    none = fit_compliance(iid, np.full(f.size, np.nan), f, np.zeros(f.size, dtype=bool), configured_mm_kn=0.85)
    assert none.source == "configured" and none.mm_per_kn == 0.85 and "no depth wheel" in none.reason
    few = fit_compliance(iid[:50], aid[:50], f[:50], np.ones(50, dtype=bool), configured_mm_kn=0.85)
    assert few.source == "configured" and "50 depth-wheel samples" in few.reason
    depth, src = index_depth(iid, aid, np.arange(f.size) % 2 == 0, f, c)
    assert (src[::2] == 0).all() and (src[1::2] == 1).all() and DEPTH_SOURCES[1] == "iid-compliance"
    np.testing.assert_array_equal(depth[::2], aid[::2])
    assert float(np.sqrt(np.mean((depth[1::2] - true[1::2]) ** 2))) < 6.0  # raw IID is 40-105 mm deeper
    assert "fitted on 2000 depth-wheel samples" in c.describe()


def test_cells_without_the_wheel_take_iid_less_the_compliance(synth_field) -> None:  # type: ignore[no-untyped-def]
    samples, _truth = synth_field(passes=4)
    rng = np.random.default_rng(9)
    depth = np.asarray(samples.depth_mm)
    f = np.asarray(samples.draught_kn)
    iid = depth + 1.8 * np.maximum(f, 0.0) + rng.normal(0, 3.0, depth.size)  # the tine rides shallower than IID
    wheel = np.asarray(samples.depth_from_wheel)  # pass 1 has no depth wheel
    with_iid = dataclasses.replace(samples, iid_mm=iid, aid_mm=np.where(wheel, depth, np.nan))
    maps = map_field(with_iid, surfaces=False)
    assert maps.compliance is not None and maps.compliance.source == "fitted"
    assert maps.compliance.mm_per_kn == pytest.approx(1.8, abs=0.1)
    c = maps.cells
    p1 = (c["pass_id"] == 1) & np.isfinite(c["resistance_kn"])
    assert set(c["depth_source"][p1]) == {"iid-compliance"}
    assert set(c["depth_source"][(c["pass_id"] == 0) & np.isfinite(c["resistance_kn"])]) == {"depth-wheel"}
    assert "predicted" not in set(c["depth_source"])
    # against the same field mapped on its true depth, pass 1's index agrees; on raw IID it reads low
    ref = map_field(samples, surfaces=False).cells
    raw = map_field(dataclasses.replace(samples, depth_mm=np.where(wheel, depth, iid)), surfaces=False).cells
    r1 = (ref["pass_id"] == 1) & np.isfinite(ref["resistance_kn"])
    ratio = float(np.nanmean(c["resistance_kn"][p1]) / np.nanmean(ref["resistance_kn"][r1]))
    ratio_raw = float(np.nanmean(raw["resistance_kn"][r1]) / np.nanmean(ref["resistance_kn"][r1]))
    assert abs(ratio - 1.0) < 0.03 and ratio_raw < 0.9, (ratio, ratio_raw)
    assert "depth wheel where trusted" in maps.provenance()["tlog_depth"]
