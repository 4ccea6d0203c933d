"""Force resolution, weight transfer and the whole chain."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from processing import attitude, tyres
from processing.chain import Channels, ModelParams, evaluate
from processing.forces import MF8480_GEOMETRY, lift_arm_corrected_h3_l3_mm, resolve_forces, weight_transfer_kn
from processing.kinematics import linkage_angles_deg, quasi_static_depth_mm

force = st.floats(min_value=-100.0, max_value=100.0)
angle = st.floats(min_value=-20.0, max_value=25.0)


@given(ftl=force, llp=force, rlp=force, llr=force, rlr=force, alpha=angle)
def test_weight_transfer_sums_to_the_vertical_force(ftl, llp, rlp, llr, rlr, alpha) -> None:  # type: ignore[no-untyped-def]
    f = resolve_forces(ftl, llp, rlp, llr, rlr, alpha, lift_rod_lean_deg=7.5)
    dzf, dzr = weight_transfer_kn(f, alpha)
    assert dzf + dzr == pytest.approx(f.fy_kn, abs=1e-9)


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


def test_pulling_unloads_the_front_axle() -> None:
    # a deep tine: top link pushing, lower links pulling, as in the study's draught plots
    f = resolve_forces(-40.0, 35.0, 35.0, 1.0, 1.0, 13.3, lift_rod_lean_deg=7.5)
    dzf, dzr = weight_transfer_kn(f, 13.3)
    assert f.fx_kn > 25
    assert dzf < -15 and dzr > 0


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


def test_chain_equals_the_module_functions(preset) -> None:  # type: ignore[no-untyped-def]
    rng = np.random.default_rng(1)
    ch = _channels(rng, 50)
    p = ModelParams.from_config(preset)
    d = evaluate(ch, p)
    t = preset.tractor
    f = resolve_forces(
        ch.ftl_kn, ch.llp_kn, ch.rlp_kn, ch.llr_kn, ch.rlr_kn, ch.alpha_deg, lift_rod_lean_deg=t.lift_rod_lean_deg
    )
    dzf, dzr = weight_transfer_kn(f, ch.alpha_deg, t.geometry, preset.fit)
    d_fah, d_rah = t.fah_static_mm - ch.fah_mm, t.rah_static_mm - ch.rah_mm
    pitch = attitude.pitch_deg(d_fah, d_rah, t.wheelbase_mm)
    sink = attitude.sinkage_mm(d_fah, d_rah)
    pred = attitude.predicted_depth_mm(quasi_static_depth_mm(ch.alpha_deg), pitch, sink, preset)
    r_f = tyres.dynamic_radius_mm(t.front_static_radius_mm, dzf, t.front_tyre_stiffness_n_mm)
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
