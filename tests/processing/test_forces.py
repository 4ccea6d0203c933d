"""Force resolution, weight transfer and the whole chain."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from processing import attitude, tyres
from processing.chain import Channels, ModelParams, evaluate
from processing.forces import (
    MF8480_GEOMETRY,
    LinkForces,
    TractorGeometry,
    lift_arm_corrected_h3_l3_mm,
    resolve_forces,
    weight_transfer_kn,
)
from processing.kinematics import linkage_angles_deg, quasi_static_depth_mm

force = st.floats(min_value=-100.0, max_value=100.0)
angle = st.floats(min_value=-20.0, max_value=25.0)


METHODS = st.sampled_from(["free-body", "published"])


@given(ftl=force, llp=force, rlp=force, llr=force, rlr=force, alpha=angle, method=METHODS)
def test_weight_transfer_sums_to_the_vertical_force(ftl, llp, rlp, llr, rlr, alpha, method) -> None:  # type: ignore[no-untyped-def]
    f = resolve_forces(ftl, llp, rlp, llr, rlr, alpha, lift_rod_lean_deg=7.5)
    dzf, dzr = weight_transfer_kn(f, alpha, method=method)
    assert dzf + dzr == pytest.approx(f.fy_kn, abs=1e-9)


def _only(**kw: float) -> LinkForces[float]:
    base = dict.fromkeys(("fx1_kn", "fy1_kn", "fx2_kn", "fy2_kn", "fx3_kn", "fy3_kn"), 0.0)
    return LinkForces(**{**base, **kw})


L_WB = 3071.31


def test_free_body_horizontal_pull_at_the_lower_links() -> None:
    # 30 kN pulling backwards at h2 = 601 mm: moment 30 x 601 about the rear contact lifts the front
    dzf, dzr = weight_transfer_kn(_only(fx2_kn=30.0), 13.0)
    assert dzf == pytest.approx(-30.0 * 601.0 / L_WB)  # -5.871 kN
    assert dzr == pytest.approx(+30.0 * 601.0 / L_WB)  # what the front loses the rear gains (Fy = 0)


def test_free_body_vertical_load_behind_the_rear_axle() -> None:
    # 10 kN down, 1000 mm behind the rear contact: the rear axle carries it and levers the front up
    g = TractorGeometry(l2_mm=1000.0)
    dzf, dzr = weight_transfer_kn(_only(fy2_kn=10.0), 13.0, g)
    assert dzf == pytest.approx(-10.0 * 1000.0 / L_WB)  # -3.256 kN
    assert dzr == pytest.approx(10.0 + 10.0 * 1000.0 / L_WB)  # 13.256 kN
    # the preset's lower-link pivot, 217 mm behind
    assert weight_transfer_kn(_only(fy2_kn=10.0), 13.0)[0] == pytest.approx(-0.7065, abs=1e-4)


def test_free_body_top_link_alone_in_compression() -> None:
    # the top link pushing the tractor forwards (-20 kN, horizontal) at h1 = 1224 mm loads the front
    dzf, dzr = weight_transfer_kn(_only(fx1_kn=-20.0), 13.0)
    assert dzf == pytest.approx(20.0 * 1224.0 / L_WB)  # +7.971 kN
    assert dzr == pytest.approx(-dzf)
    # and along its real line at 13 deg: the upward component (fy < 0) adds l1 x 20 sin(theta)
    f = resolve_forces(-20.0, 0.0, 0.0, 0.0, 0.0, 13.0)
    th = np.radians(linkage_angles_deg(13.0)[2])
    assert weight_transfer_kn(f, 13.0)[0] == pytest.approx(20.0 * (1224.0 * np.cos(th) + 448.0 * np.sin(th)) / L_WB)
    # the published Eq 3.12 gives the top link the opposite sense: it unloads the front
    assert weight_transfer_kn(_only(fx1_kn=-20.0), 13.0, method="published")[0] == pytest.approx(-dzf)


def test_free_body_superposition() -> None:
    parts = [_only(fx2_kn=30.0), _only(fy2_kn=10.0), _only(fx1_kn=-20.0)]
    together = _only(fx2_kn=30.0, fy2_kn=10.0, fx1_kn=-20.0)
    dzf_sum = sum(weight_transfer_kn(p, 13.0)[0] for p in parts)
    dzr_sum = sum(weight_transfer_kn(p, 13.0)[1] for p in parts)
    dzf, dzr = weight_transfer_kn(together, 13.0)
    assert dzf == pytest.approx(dzf_sum) and dzr == pytest.approx(dzr_sum)
    assert dzf == pytest.approx((-30.0 * 601.0 - 10.0 * 217.0 + 20.0 * 1224.0) / L_WB)


def test_unknown_weight_transfer_is_an_error() -> None:
    with pytest.raises(ValueError, match="free-body or published"):
        weight_transfer_kn(_only(fx2_kn=1.0), 13.0, method="guess")


def test_resolution_by_hand() -> None:
    alpha = 13.0
    beta, gamma, theta = linkage_angles_deg(alpha)
    f = resolve_forces(-30.0, 20.0, 21.0, 2.0, 3.0, alpha, lift_rod_lean_deg=0.0)
    rad = np.radians
    assert f.fx1_kn == pytest.approx(-30 * np.cos(rad(theta)))
    assert f.fy2_kn == pytest.approx(41 * np.tan(rad(alpha)))
    assert f.fx3_kn == pytest.approx(5 * np.cos(rad(alpha + beta)))
    assert f.fx_kn == pytest.approx(f.fx1_kn + 41 + f.fx3_kn)
    lean = resolve_forces(-30.0, 20.0, 21.0, 2.0, 3.0, alpha, lift_rod_lean_deg=10.0)
    assert lean.fy3_kn == pytest.approx(f.fy3_kn * np.cos(rad(10.0)))
    h3, l3 = lift_arm_corrected_h3_l3_mm(gamma, MF8480_GEOMETRY)
    assert h3 == pytest.approx(1334 - gamma * np.cos(rad(355)))
    assert l3 == pytest.approx(608 - gamma * np.sin(rad(355)))


def _channels(rng: np.random.Generator, n: int) -> Channels[np.ndarray]:  # type: ignore[type-arg]
    def a(m: float, s: float) -> np.ndarray:  # type: ignore[type-arg]
        return rng.normal(m, s, n)

    return Channels(
        llp_kn=a(20, 3),
        rlp_kn=a(20, 3),
        ftl_kn=a(-30, 5),
        llr_kn=a(2, 1),
        rlr_kn=a(2, 1),
        alpha_deg=a(13, 2),
        fah_mm=a(930, 5),
        rah_mm=a(715, 5),
        aid_mm=a(400, 20),
        fos_rad_s=a(1.6, 0.05),
        fns_rad_s=a(1.6, 0.05),
        ros_rad_s=a(1.6, 0.05),
        rns_rad_s=a(1.6, 0.05),
        sog_m_s=a(1.39, 0.05),
        fuel_l_h=a(30, 2),
    )


@pytest.mark.parametrize("method", ["free-body", "published"])
def test_chain_equals_the_module_functions(preset, method: str) -> None:  # type: ignore[no-untyped-def]
    preset = dataclasses.replace(preset, tractor=dataclasses.replace(preset.tractor, weight_transfer=method))
    rng = np.random.default_rng(1)
    ch = _channels(rng, 50)
    p = ModelParams.from_config(preset)
    d = evaluate(ch, p)
    t = preset.tractor
    f = resolve_forces(
        ch.ftl_kn, ch.llp_kn, ch.rlp_kn, ch.llr_kn, ch.rlr_kn, ch.alpha_deg, lift_rod_lean_deg=t.lift_rod_lean_deg
    )
    dzf, dzr = weight_transfer_kn(f, ch.alpha_deg, t.geometry, preset.fit, method=t.weight_transfer)
    d_fah, d_rah = t.fah_static_mm - ch.fah_mm, t.rah_static_mm - ch.rah_mm
    pitch = attitude.pitch_deg(d_fah, d_rah, t.wheelbase_mm)
    sink = attitude.sinkage_mm(d_fah, d_rah)
    pred = attitude.predicted_depth_mm(quasi_static_depth_mm(ch.alpha_deg), pitch, sink, preset)
    r_f = tyres.dynamic_radius_mm(
        t.front_static_radius_mm, dzf, t.front_tyre_stiffness_n_mm, factor=t.rolling_radius_factor
    )
    assert np.allclose(d.fx_kn, f.fx_kn) and np.allclose(d.fy_kn, f.fy_kn)
    assert np.allclose(d.dzf_kn, dzf) and np.allclose(d.dzr_kn, dzr)
    assert np.allclose(d.pitch_deg, pitch) and np.allclose(d.sinkage_mm, sink)
    assert np.allclose(d.iid_pred_mm, pred)
    assert np.allclose(d.aid_corr_mm, attitude.aid_corrected_mm(ch.aid_mm, pitch, preset))
    assert np.allclose(d.r_front_mm, r_f)


@settings(max_examples=30)
@given(seed=st.integers(0, 2**32 - 1), n=st.integers(1, 40))
def test_chain_vectorised_equals_scalar(preset, seed: int, n: int) -> None:  # type: ignore[no-untyped-def]
    ch = _channels(np.random.default_rng(seed), n)
    p = ModelParams.from_config(preset)
    vec = evaluate(ch, p)
    for i in range(n):
        one = Channels(**{f.name: float(getattr(ch, f.name)[i]) for f in dataclasses.fields(ch)})
        s = evaluate(one, p)
        for f in dataclasses.fields(s):
            sv, vv = getattr(s, f.name), getattr(vec, f.name)[i]
            assert isinstance(sv, float), f.name
            assert sv == pytest.approx(vv, rel=1e-9, abs=1e-9, nan_ok=True), f.name


def test_chain_in_chunks_equals_one_pass(preset) -> None:  # type: ignore[no-untyped-def]
    import processing.chain as pc

    ch = _channels(np.random.default_rng(3), 3 * pc._CHUNK + 17)
    p = ModelParams.from_config(preset)
    big = evaluate(ch, p)
    part = evaluate(Channels(**{f.name: getattr(ch, f.name)[-17:] for f in dataclasses.fields(ch)}), p)
    assert np.allclose(big.dzf_kn[-17:], part.dzf_kn)
    assert np.allclose(big.slip_rear[-17:], part.slip_rear, equal_nan=True)


def test_depth_inputs_equal_the_full_chain(preset) -> None:  # type: ignore[no-untyped-def]
    from processing.chain import depth_inputs

    ch = _channels(np.random.default_rng(9), 64)
    p = ModelParams.from_config(preset)
    d = evaluate(ch, p)
    iid, pred, aid = depth_inputs(ch.alpha_deg, ch.fah_mm, ch.rah_mm, ch.aid_mm, p)
    assert np.allclose(iid, d.iid_mm) and np.allclose(pred, d.iid_pred_mm) and np.allclose(aid, d.aid_corr_mm)
