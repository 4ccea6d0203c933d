"""The simulated tractor ECU: its frames, packed from the standard's field
definitions, read back through tlog's DBC to the simulator's own truth; its
answer to 65090 (the hitch follows, a silent stream or the operator's lever
hands it back with the standard's exit code); 65033 on request."""

from __future__ import annotations

import numpy as np
import pytest

from fieldsim import FieldSpec, HitchSpec, SimSpec, TractorSim
from fieldsim.ecu import (
    PGN_FACILITIES,
    PGN_HITCH_COMMAND,
    PGN_REQUEST,
    EcuSpec,
    TractorEcu,
    alpha_for_pct,
    j1939_id,
    pgn_of,
    position_pct,
)
from processing.j1939 import J1939Decoder
from schemas.codec import j1939_decoder

NS = 1_000_000_000


@pytest.fixture(scope="module")
def dec() -> J1939Decoder:
    return j1939_decoder()


def _sim(preset, **ecu):  # type: ignore[no-untyped-def]
    spec = SimSpec(seed=3, field=FieldSpec(passes=2, length_m=200.0), hitch=HitchSpec("position", 13.0))
    sim = TractorSim(preset, spec)
    return sim, TractorEcu(EcuSpec(**ecu), sim.hitch, seed=spec.seed)


def _command(pct: float | None) -> bytes:
    d = bytearray([0xFF] * 8)
    if pct is not None:
        d[1] = round(pct / 0.4)
    return bytes(d)


def _run(sim, ecu, seconds: float, command=None):  # type: ignore[no-untyped-def]
    """Frames and truth over ``seconds``, a 65090 ``command(t_ns)`` (bytes or None) sent every 100 ms."""
    frames, truths = [], []
    for _ in range(int(seconds * 4)):
        tr = sim.advance(250)
        truths.append(tr)
        if command is not None:
            for t in tr.t_ns[99::100].tolist():
                d = command(int(t))
                if d is not None:
                    ecu.receive(int(t), j1939_id(PGN_HITCH_COMMAND, 0x80, 3, 0xF0), d)
        frames.extend(ecu.frames(tr))
    return frames, truths


def test_the_broadcasts_read_back_through_tlogs_dbc_as_the_simulators_truth(preset, dec) -> None:  # type: ignore[no-untyped-def]
    sim, ecu = _sim(preset)
    frames, truths = _run(sim, ecu, 40.0)
    t_all = np.concatenate([tr.t_ns for tr in truths])
    alpha = np.concatenate([tr.alpha_deg for tr in truths])
    pins = np.concatenate([tr.fx_kn for tr in truths])
    ground = np.concatenate([tr.speed_m_s for tr in truths])
    omega = np.concatenate([tr.omega_r_rad_s for tr in truths])
    seen: dict[str, list[tuple[int, dict[str, float]]]] = {}
    for t, cid, data in frames:
        d = dec.decode(t, cid, data)
        assert d is not None, hex(cid)
        assert all(s.flags == 0 for n, s in d.signals.items() if n in _USED.get(d.name, ())), d
        seen.setdefault(d.name, []).append((t, {n: s.value for n, s in d.signals.items()}))
    assert {"RHS", "WBSD", "GBSD", "TFR"} <= set(seen)
    lk = preset.linkage
    spec = ecu.spec
    for name in ("RHS", "WBSD", "GBSD"):
        ts = np.array([t for t, _ in seen[name]])
        assert np.all(np.diff(ts) == 100_000_000), name  # every 100 ms of sim time
        assert ts.size >= 399
    for t, v in seen["RHS"]:
        k = int(np.searchsorted(t_all, t))
        want = float(position_pct(alpha[k], spec, lk.alpha_min_deg, lk.alpha_max_deg))
        assert v["RearHitchPosition"] == pytest.approx(want, abs=0.4 + 4 * spec.position_noise_pct)
        want_n = 1000.0 * pins[k] * spec.draft_gain
        assert v["RearHitchDraft"] == pytest.approx(want_n, abs=10.0 + 5 * spec.draft_noise_n)
        assert v["RearHitchInWorkIndication"] == (1 if want < spec.in_work_below_pct else 0)
        assert v["RearHitchExitReasonCode"] == 0
    for t, v in seen["WBSD"]:
        k = int(np.searchsorted(t_all, t))
        assert v["WheelBasedMachineSpeed"] == pytest.approx(omega[k] * spec.wheel_radius_mm / 1000, abs=0.0011)
        assert v["WheelBasedMachineDirection"] == 1  # forward: read in bits 2-1
    for t, v in seen["GBSD"]:
        k = int(np.searchsorted(t_all, t))
        assert v["GroundBasedMachineSpeed"] == pytest.approx(ground[k], abs=0.001 + 5 * spec.radar_noise_m_s)
    # distance: the integral of the ground speed (the radar's noise averages out)
    last_t, last = seen["GBSD"][-1]
    k = int(np.searchsorted(t_all, last_t))
    true_m = float(np.sum(ground[: k + 1]) * 1e-3)
    assert last["GroundBasedMachineDistance"] == pytest.approx(true_m, rel=0.01)
    assert seen["TFR"][0][1]["RearHitchPositionCommandSupported"] == 1
    assert seen["TFR"][0][1]["RearDraftSupported"] == 1


_USED = {
    "RHS": ("RearHitchPosition", "RearHitchDraft", "RearHitchInWorkIndication", "RearHitchExitReasonCode"),
    "WBSD": ("WheelBasedMachineSpeed", "WheelBasedMachineDistance", "WheelBasedMachineDirection", "KeySwitchState"),
    "GBSD": ("GroundBasedMachineSpeed", "GroundBasedMachineDistance", "GroundBasedMachineDirection"),
}


def test_the_position_map_and_its_inverse_agree(preset) -> None:  # type: ignore[no-untyped-def]
    lk, spec = preset.linkage, EcuSpec()
    for pct in (0.0, 12.4, 50.0, 87.6, 100.0):
        a = alpha_for_pct(pct, spec, lk.alpha_min_deg, lk.alpha_max_deg)
        assert float(position_pct(a, spec, lk.alpha_min_deg, lk.alpha_max_deg)) == pytest.approx(pct, abs=1e-9)
    assert alpha_for_pct(0.0, spec, lk.alpha_min_deg, lk.alpha_max_deg) == pytest.approx(lk.alpha_max_deg)


def test_a_hitch_command_moves_the_hitch_and_a_silent_stream_hands_it_back(preset, dec) -> None:  # type: ignore[no-untyped-def]
    sim, ecu = _sim(preset)
    lk = preset.linkage
    _run(sim, ecu, 25.0)  # into work on the tractor's own position control (13 deg)
    own = sim.alpha
    target = float(position_pct(5.0, ecu.spec, lk.alpha_min_deg, lk.alpha_max_deg))
    stop_at = 35 * NS
    frames, truths = _run(sim, ecu, 20.0, lambda t: _command(target) if t < stop_at else None)
    a = np.concatenate([tr.alpha_deg for tr in truths])
    t = np.concatenate([tr.t_ns for tr in truths])
    at_stop = a[np.searchsorted(t, stop_at) - 1]
    assert abs(own - 13.0) < 1.0
    assert abs(at_stop - 5.0) < 0.6  # the commanded angle, within the position loop's dead band
    assert abs(a[-1] - 13.0) < 1.0  # back on the tractor's own control
    codes = [(ft, dec.decode(ft, cid, d)) for ft, cid, d in frames]
    hs = [(ft, x.signals["RearHitchExitReasonCode"].value) for ft, x in codes if x is not None and x.name == "RHS"]
    first5 = next(ft for ft, c in hs if c == 5)
    assert 0 < first5 - stop_at <= ecu.spec.command_timeout_s * NS + 200_000_000
    assert ecu.commands > 0 and not ecu.obeying


def test_the_operators_lever_overrides_the_command_until_a_new_stream(preset, dec) -> None:  # type: ignore[no-untyped-def]
    sim, ecu = _sim(preset, overrides=(30.0,))
    lk = preset.linkage
    _run(sim, ecu, 25.0)
    target = float(position_pct(5.0, ecu.spec, lk.alpha_min_deg, lk.alpha_max_deg))
    frames, truths = _run(sim, ecu, 15.0, lambda t: _command(target))
    a = np.concatenate([tr.alpha_deg for tr in truths])
    assert abs(a[-1] - 13.0) < 1.0  # the operator has it, though the commands go on
    last = dec.decode(0, frames[-3][1], frames[-3][2])
    assert last is not None and last.name == "RHS"
    assert last.signals["RearHitchExitReasonCode"].value == 3
    assert last.signals["RearHitchPositionLimitStatus"].value == 1
    assert ecu.ignored > 0
    # the stream stops and starts again: the ECU obeys it anew
    _run(sim, ecu, 1.0)
    _run(sim, ecu, 12.0, lambda t: _command(target))
    assert ecu.obeying and abs(sim.alpha - 5.0) < 0.6


def test_without_the_facility_the_command_is_ignored_and_65033_says_so(preset, dec) -> None:  # type: ignore[no-untyped-def]
    sim, ecu = _sim(preset, hitch_command_supported=False)
    _run(sim, ecu, 25.0)
    lk = preset.linkage
    target = float(position_pct(5.0, ecu.spec, lk.alpha_min_deg, lk.alpha_max_deg))
    _run(sim, ecu, 8.0, lambda t: _command(target))
    assert abs(sim.alpha - 13.0) < 1.0 and ecu.commands == 0 and ecu.ignored > 0
    req = ecu.receive(1, j1939_id(PGN_REQUEST, 0x80, 6, 0xF0), PGN_FACILITIES.to_bytes(3, "little"))
    assert len(req) == 1 and pgn_of(req[0][1])[0] == PGN_FACILITIES
    d = dec.decode(1, req[0][1], req[0][2])
    assert d is not None and d.signals["RearHitchPositionCommandSupported"].value == 0
    # a command with its rear field not commanded (0xFF) is never a position
    _sim2, ecu2 = _sim(preset)
    ecu2.receive(1, j1939_id(PGN_HITCH_COMMAND, 0x80, 3, 0xF0), _command(None))
    assert ecu2.commands == 0 and not ecu2.obeying
