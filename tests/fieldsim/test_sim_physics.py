"""The simulator as an independent field: its own physics, checked against
hand figures and against tlog's models only where both must agree by
statics, and never built from tlog's models."""

from __future__ import annotations

import ast
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

import fieldsim as simpkg
from fieldsim import FieldSpec, HitchSpec, SimSpec, SoilSpec, TractorSim
from fieldsim import physics as ph
from fieldsim.hydraulics import Hitch
from processing import d497, forces, passes, rolling, traction
from processing.forces import resolve_forces, weight_transfer_kn
from processing.maps import resistance

#: what the simulator may import from tlog: numbers helpers, the configuration, and the instruments' own formats
#: (the board's codes and channel order, NMEA's sentences, the not-available marker): instrument facts, no model
ALLOWED = {"processing._num", "processing.config", "processing.blocks", "processing.nmea", "processing.validity"}


def _imports(path: Path) -> set[str]:
    out: set[str] = set()
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
        if isinstance(node, ast.Import):
            out |= {a.name for a in node.names}
        elif isinstance(node, ast.ImportFrom) and node.module:
            out.add(node.module)
            out |= {f"{node.module}.{a.name}" for a in node.names if node.module == "processing"}
    return out


def test_the_simulator_imports_none_of_tlogs_models() -> None:
    files = sorted(Path(simpkg.__file__).parent.glob("*.py"))
    assert len(files) >= 6
    for f in files:
        mine = {m for m in _imports(f) if m.startswith("processing")}
        foreign = {m for m in mine if not m.startswith("fieldsim") and m not in ALLOWED}
        assert not foreign, f"{f.name} imports {sorted(foreign)}"
        assert len(f.read_text(encoding="utf-8").splitlines()) < 400, f"{f.name} is over 400 lines"


def test_the_simulator_runs_with_tlogs_models_broken(preset, monkeypatch) -> None:  # type: ignore[no-untyped-def]
    def broken(*_a: object, **_k: object) -> None:
        raise AssertionError("the simulator called one of tlog's models")

    for mod, names in (
        (forces, ("resolve_forces", "weight_transfer_kn", "free_body_weight_transfer_kn", "link_moment_kn_mm")),
        (traction, ("draught_at_depth_kn", "wheel_slip")),
        (passes, ("soil_resistance_kn",)),
        (d497, ("speed_term",)),
        (d497.SpeedTerm, ("factor",)),
        (rolling, ("best_ground_speed", "feed_calibrated")),
        (rolling.RadiusCalibration, ("feed", "estimate")),
        (resistance, ("fit_depth_exponent", "resistance_index_kn", "speed_normalised")),
    ):
        for n in names:
            monkeypatch.setattr(mod, n, broken)
    sim = TractorSim(preset, SimSpec(seed=3, field=FieldSpec(passes=1, length_m=40), hitch=HitchSpec("draught", 60.0)))
    fx = []
    while sim.t_ns < 30e9:
        tr = sim.advance(250)
        fx.append(tr.fx_kn[tr.lowered_cmd])
    assert np.concatenate(fx).mean() > 5.0  # it worked the soil


def test_the_simulator_reads_none_of_tlogs_implement_type_radius_or_compliance(preset) -> None:  # type: ignore[no-untyped-def]
    """Its draught, depth and slip are its own: the configured implement type (tlog's D497 term), rolling
    radii and tine compliance changed, the simulated field is the same sample for sample."""
    import dataclasses

    other = dataclasses.replace(
        preset,
        implement=dataclasses.replace(preset.implement, type="winged", tine_compliance_mm_kn=5.0),
        tractor=dataclasses.replace(preset.tractor, rear_static_radius_mm=850.0, front_static_radius_mm=650.0),
    )

    def run(cfg):  # type: ignore[no-untyped-def]
        sim = TractorSim(cfg, SimSpec(seed=4, field=FieldSpec(passes=1, length_m=30), hitch=HitchSpec("draught", 60.0)))
        out = []
        while sim.t_ns < 20e9:
            tr = sim.advance(250)
            out.append(np.c_[tr.fx_kn, tr.depth_mm, tr.slip_rear, tr.speed_m_s])
        return np.concatenate(out)

    a, b = run(preset), run(other)
    assert a.shape == b.shape and np.array_equal(a, b)
    assert a[:, 0].max() > 5.0  # in work


@pytest.fixture(scope="module")
def draught_run(preset):  # type: ignore[no-untyped-def]
    sim = TractorSim(preset, SimSpec(seed=2, field=FieldSpec(passes=1, length_m=60), hitch=HitchSpec("position", 14.0)))
    out = []
    while not sim.finished:
        out.append(sim.advance(250))
    return out


def test_its_free_body_and_tlogs_link_moments_agree(draught_run, preset) -> None:  # type: ignore[no-untyped-def]
    # the simulator takes the axle loads from the soil force, weight and depth wheel about the rear
    # contact; tlog from the link forces' r x F: the implement's equilibrium makes them one
    t = preset.tractor
    n = 0
    for tr in draught_run:
        lf = resolve_forces(tr.ftl_kn, tr.llp_kn, tr.rlp_kn, tr.llr_kn, tr.rlr_kn, tr.alpha_deg, preset.fit,
                            t.lift_rod_lean_deg)  # fmt: skip
        dzf, dzr = weight_transfer_kn(lf, tr.alpha_deg, t.geometry, preset.fit)
        assert np.allclose(lf.fx_kn, tr.fx_kn, atol=1e-6) and np.allclose(lf.fy_kn, tr.fy_kn, atol=1e-6)
        assert np.allclose(dzf, tr.dzf_kn, atol=1e-6) and np.allclose(dzr, tr.dzr_kn, atol=1e-6)
        n += int(tr.lowered_cmd.sum())
    assert n > 20_000


def test_deep_work_barely_changes_the_front_load(draught_run) -> None:  # type: ignore[no-untyped-def]
    # a sub-soiler's soil force acts below the ground: its line of pull passes under the rear
    # contact, and the implement's weight and suction behind it unload the front a little
    fx = np.concatenate([tr.fx_kn[tr.lowered_cmd & (tr.along_m > 15)] for tr in draught_run])
    dzf = np.concatenate([tr.dzf_kn[tr.lowered_cmd & (tr.along_m > 15)] for tr in draught_run])
    assert fx.mean() > 25.0
    assert -5.0 < dzf.mean() < 0.0


def test_draught_law_of_the_simulated_soil() -> None:
    s = SoilSpec()
    one = np.ones(3)
    z = np.zeros(3)
    d = ph.draught_kn(np.array([200.0, 400.0, -5.0]), one, 1.0, z, z, s)
    assert d[1] == pytest.approx(s.draught_ref_kn)
    assert d[1] / d[0] == pytest.approx(2.0**s.depth_exponent)  # the soil's own exponent
    assert d[2] == 0.0
    assert 2.7 <= s.depth_exponent <= 3.1
    # ASABE D497 narrow-point sub-soiler: (226 + 1.8 S^2), S in km/h
    assert ph.speed_factor(8 / 3.6, 5 / 3.6, s) == pytest.approx((226 + 1.8 * 64) / (226 + 1.8 * 25))


def test_fuel_rises_at_part_load() -> None:
    e = SimSpec().engine
    x = np.array([0.2, 0.4, 0.7, 1.0])
    assert np.all(np.diff(ph.sfc_l_kwh(x, e)) < 0)  # specific consumption falls as the load rises
    # ASABE D497.7 at full load and rated speed: 0.22 + 0.096 = 0.316 L/kWh
    rated = replace(e, work_rpm=e.rated_rpm)
    assert float(ph.sfc_l_kwh(np.array([1.0]), rated)[0]) == pytest.approx(0.316)
    # and not a straight line in power
    f = ph.fuel_l_h(np.array([0.1, 0.55, 1.0]) * e.rated_kw, e)
    assert abs(f[1] - 0.5 * (f[0] + f[2])) > 0.01 * f[1]


def test_rolling_radius_changes_by_a_fraction_of_the_deflection() -> None:
    assert ph.rolling_radius_mm(890.0, np.array([9.0]), 1.0 / 3.0)[0] == pytest.approx(887.0)


def test_hydraulics_lift_and_lower_each_at_their_own_delay_and_rate(preset) -> None:  # type: ignore[no-untyped-def]
    spec = SimSpec(hitch=HitchSpec("tlog", 13.0))
    h = Hitch(preset, spec)
    hyd, v = spec.hydraulics, preset.valve
    slope = preset.linkage.iid_mm[1]
    t = np.arange(1, 40_001, dtype=np.int64) * 1_000_000
    low = np.ones(t.size, dtype=bool)
    a0 = 12.0
    v_deep = v.lower_v[0] + v.lower_v[1] * (a0 + 100.0 / slope)
    h.valve_command(0, v.lower_v[0] + v.lower_v[1] * a0, True)  # drop into work at 12 deg
    h.valve_command(10_000_000_000, v_deep, True)  # 100 mm deeper
    h.valve_command(25_000_000_000, v_deep - v.lower_v[1] * 140.0 / slope, True)  # 140 mm up
    alpha = np.concatenate([h.move(t[i : i + 250], low[i : i + 250])[0] for i in range(0, t.size, 250)])
    depth = alpha * slope
    ts = t / 1e9
    speed = np.gradient(depth, ts)  # mm/s, + deeper
    # the drop starts after the lowering dead time and runs at the drop rate
    assert ts[np.argmax(speed > 1.0)] == pytest.approx(hyd.lower_delay_s, abs=0.002)
    assert speed.max() == pytest.approx(hyd.drop_rate_mm_s, rel=0.01)
    assert alpha[int(9.9e3)] == pytest.approx(a0, abs=hyd.deadband_mm / slope)  # the position loop rests in its band
    # lowering in work: after 0.388 s, at its rate while the error is large
    start = ts[np.argmax((ts > 10) & (speed > 1.0))]
    assert start == pytest.approx(10.0 + hyd.lower_delay_s, abs=0.002)
    k = np.searchsorted(ts, [start + 0.2, start + 1.2])
    assert (depth[k[1]] - depth[k[0]]) / 1.0 == pytest.approx(hyd.lower_rate_mm_s, rel=0.02)
    # of the order of lifting: Appendix E's 2.567 mm/s was the draught loop creeping back, no lowering rate
    assert hyd.lower_rate_mm_s >= 0.5 * hyd.lift_rate_mm_s
    assert depth[int(24.9e3)] - depth[int(9.9e3)] == pytest.approx(100.0, abs=hyd.deadband_mm)
    # lifting in work: after 0.484 s, at 31 mm/s while the error is large
    start = ts[np.argmax((ts > 25) & (speed < -1.0))]
    assert start == pytest.approx(25.0 + hyd.lift_delay_s, abs=0.002)
    k = np.searchsorted(ts, [start + 0.05, start + 0.15])
    assert (depth[k[0]] - depth[k[1]]) / 0.1 == pytest.approx(hyd.lift_rate_mm_s, rel=0.02)
