"""Configuration: the preset loads; every error is named, with the key and the file."""

from __future__ import annotations

import re

import pytest

from processing.config import ConfigError, load_preset, parse_config, preset_text


def _edit(pattern: str, repl: str, count: int = 1) -> str:
    text = preset_text("mf8480")
    new, n = re.subn(pattern, repl, text, count=count, flags=re.M)
    assert n == count, f"pattern {pattern!r} not found"
    return new


def _error(text: str) -> ConfigError:
    with pytest.raises(ConfigError) as exc:
        parse_config(text, source="field.toml")
    assert "field.toml" in str(exc.value)
    return exc.value


def test_preset_loads(preset) -> None:  # type: ignore[no-untyped-def]
    assert preset.tractor.h1_mm == 1224.0
    assert preset.tractor.wheelbase_mm == 3071.31
    assert preset.implement.width_m == 3.3
    assert preset.cal("LLR").sensitivity_mv_kn == 30.46  # type: ignore[attr-defined]
    assert set(preset.sensors) >= {"LLP", "RLP", "FTL", "LLR", "RLR", "ELP", "FAH", "RAH", "AID", "SOG", "FUEL"}
    assert preset.identity() == load_preset("mf8480").identity()


def test_preset_marks_its_assumptions() -> None:
    text = preset_text("mf8480")
    for key in (
        "front_tyre_stiffness_n_mm",
        "rear_tyre_stiffness_n_mm",
        "front_static_load_kn",
        "rear_static_radius_mm",
    ):
        line = next(ln for ln in text.splitlines() if ln.startswith(key))
        assert "assumed" in line, key


@pytest.mark.parametrize(
    ("pattern", "repl", "message"),
    [
        (r"^h1_mm = .*$", "h1_mm = 1224.0\nh9_mm = 3.0", "tractor.h9_mm: unknown key"),
        (r"^\[control\]", "[contorl]", "contorl: unknown key (did you mean 'control'?)"),
        (r"^h2_mm = .*$", "", "tractor.h2_mm: missing"),
        (r"^wheelbase_mm = .*$", 'wheelbase_mm = "long"', "tractor.wheelbase_mm: expected a number, got string 'long'"),
        (r"^wheelbase_mm = .*$", "wheelbase_mm = 30.0", "tractor.wheelbase_mm: 30 mm is outside the physical range"),
        (r"^tines = .*$", "tines = 2.5", "implement.tines: expected a whole number"),
        (r"^tines = .*$", "tines = 7", "implement.tines: 7 is more than max_tines 5"),
        (r"^work_mode = .*$", 'work_mode = "turbo"', "control.work_mode: must be one of"),
        (r"^enabled = .*$", 'enabled = "yes"', "control.enabled: expected true or false"),
        (r"^lower_v = .*$", "lower_v = [5.0, 0.0, 0.01]", "valve.lower_v: not monotonic"),
        (r"^iid_mm = .*$", "iid_mm = [167.0, 0.0, 1.0]", "linkage.iid_mm: not monotonic"),
        (r"raw_min = 2.59", "raw_min = 2.0", "sensors.ELP.calibration: polynomial"),
        (
            r'kind = "bridge", excitation_v = 5.0',
            'kind = "brige", excitation_v = 5.0',
            "sensors.FTL.calibration.kind: must be one of",
        ),
        (
            r"supply_v = 10.0, range_kn",
            "supply_v = 100.0, range_kn",
            "sensors.LLP.calibration.supply_v: 100 V is outside",
        ),
        (
            r"sensitivity_mv_kn = 24.81",
            "sensitivity_mv_kn = 24.81, offset = 2",
            "sensors.FTL.calibration.offset: unknown key",
        ),
        (r'^chain = "pins"', 'chain = "links"', "sensors.LLP.chain: LLP belongs to chain 'pins'"),
        (r"^valid_max = 135.0", "valid_max = -200.0", "sensors.LLP: valid_min must be below valid_max"),
        (r"^\[sensors.FUEL\]", "[sensors.FULE]", "sensors.FULE: unknown key"),
        (r"^\[chains.gnss\]\nrate_hz = 10.0", "[chains.gnss]\nrate_hz = 0.0", "chains.gnss.rate_hz: 0 Hz is outside"),
        (r"^v_max = 9.5", "v_max = 0.1", "valve: v_min must be below v_max"),
        (r"^h1_mm = 1224.0", "h1_mm = 1224.0,", "not valid TOML"),
        (r'^type = "narrow".*$', 'type = "chisel"', "implement.type: must be one of 'narrow', 'winged', got 'chisel'"),
        (r'^type = "narrow".*$', "type = 3", "implement.type: must be one of"),
        (r'^type = "narrow".*$', 'type = "narrow"\ndraught_speed_a = 226.0',
         "implement.draught_speed_a: no longer set"),
    ],
)
def test_each_error_names_its_key(pattern: str, repl: str, message: str) -> None:
    err = _error(_edit(pattern, repl))
    assert any(message in e for e in err.errors), err.errors


def test_all_errors_at_once() -> None:
    text = _edit(r"^h1_mm = .*$", "h1_mm = -5.0")
    text = re.sub(r"^tines = .*$", "tines = 0", text, flags=re.M)
    err = _error(text)
    assert len(err.errors) == 2


def test_the_implement_type_picks_one_d497_speed_term() -> None:
    from processing.d497 import speed_term

    narrow = parse_config(preset_text("mf8480"))
    winged = parse_config(re.sub(r'^type = "narrow"', 'type = "winged"', preset_text("mf8480"), flags=re.M))
    assert narrow.implement.type == "narrow" and winged.implement.type == "winged"
    assert (narrow.implement.draught_speed_a, narrow.implement.draught_speed_c) == (226.0, 1.8)
    assert winged.implement.speed_term == speed_term("winged") and winged.implement.draught_speed_a == 294.0
    assert narrow.identity() != winged.identity()  # the type is physics: the digest tells them apart


def test_a_recording_from_before_the_type_reads_its_terms_as_the_type() -> None:
    import dataclasses

    from processing.config import as_plain, config_from_plain

    plain = as_plain(load_preset("mf8480"))
    for (a, c), kind in (((226.0, 1.8), "narrow"), ((294.0, 2.4), "winged")):
        old = dict(plain, implement={**{k: v for k, v in plain["implement"].items() if k != "type"},
                                     "draught_speed_a": a, "draught_speed_c": c})  # fmt: skip
        assert config_from_plain(old).implement.type == kind
    odd = dict(plain, implement={**plain["implement"], "draught_speed_a": 250.0, "draught_speed_c": 2.0})
    odd["implement"].pop("type")
    with pytest.raises(ConfigError, match="draught_speed_a: no longer set"):
        config_from_plain(odd)
    assert dataclasses.is_dataclass(config_from_plain(plain))


def test_optional_depth_wheel() -> None:
    text = preset_text("mf8480")
    start = text.index("[sensors.AID]")
    end = text.index("[sensors.FOS]")
    cfg = parse_config(text[:start] + text[end:])
    assert not cfg.has("AID")


def test_unknown_preset() -> None:
    with pytest.raises(ConfigError, match="no preset named 'jd'"):
        load_preset("jd")


def test_inputs_tables_hold_source_options() -> None:
    text = (
        preset_text("mf8480")
        + '\n[inputs.board]\nport = "/dev/ttyACM0"\nbaud = 921600\n\n[inputs.can]\nchannel = "can0"\n'
    )
    cfg = parse_config(text)
    assert cfg.inputs == {"board": {"port": "/dev/ttyACM0", "baud": 921600}, "can": {"channel": "can0"}}
    assert cfg.identity() == load_preset("mf8480").identity()  # where signals come from is not physics
    with pytest.raises(ConfigError, match=r"inputs.board: expected a table of options"):
        parse_config(preset_text("mf8480") + "\n[inputs]\nboard = 3\n")
    with pytest.raises(ConfigError, match=r"inputs.can.channel: expected a string"):
        parse_config(preset_text("mf8480") + "\n[inputs.can]\nchannel = {a = {b = 1}}\n")


def test_the_isobus_table_is_optional_checked_and_not_physics() -> None:
    from processing.config import as_plain, config_from_plain

    base = load_preset("mf8480")
    assert base.isobus.hitch_command is False and base.isobus.realtime_priority == 0  # off unless configured
    text = preset_text("mf8480") + (
        '\n[isobus]\nhitch_command = true\nhitch_map = "hitch-map.json"\nchannel = "can1"\nrealtime_priority = 50\n'
    )
    cfg = parse_config(text)
    assert cfg.isobus.hitch_command and cfg.isobus.hitch_map == "hitch-map.json" and cfg.isobus.channel == "can1"
    assert cfg.isobus.realtime_priority == 50 and cfg.isobus.interface == "socketcan"
    assert cfg.identity() == base.identity()  # which bus carries the command is not physics
    assert config_from_plain(as_plain(cfg)).isobus == cfg.isobus  # a recording's configuration reads it back
    assert config_from_plain(as_plain(base)).isobus == base.isobus  # and one without it
    e = _error(preset_text("mf8480") + "\n[isobus]\nhitch_command = true\n")
    assert any(x.startswith("isobus.hitch_map: hitch_command needs") for x in e.errors)
    e = _error(preset_text("mf8480") + "\n[isobus]\nrealtime_priority = 120\n")
    assert any(x.startswith("isobus.realtime_priority") for x in e.errors)
    e = _error(preset_text("mf8480") + "\n[isobus]\nrealtime = 5\n")
    assert any("isobus.realtime: unknown key (did you mean 'realtime_priority'?)" in x for x in e.errors)
