"""Cleaning: each rule removes what it says, counted under its reason."""

from __future__ import annotations

import numpy as np

from processing.maps.cleaning import CODE, REASONS, CleaningRules, clean, report, steady_state, trim


def _pass(n: int = 400) -> dict[str, np.ndarray]:
    depth = np.full(n, 400.0)
    depth[:20] = np.linspace(0, 400, 20, endpoint=False)  # lowering
    depth[-20:] = np.linspace(400, 0, 20)  # lifting
    return {
        "pass_id": np.zeros(n, dtype=np.int64),
        "depth": depth,
        "faulted": np.zeros(n, dtype=bool),
        "yaw": np.zeros(n),
        "speed": np.full(n, 1.4),
        "fix": np.full(n, 4),
    }


def test_steady_state_excludes_the_lowering_and_lifting_edges() -> None:
    p = _pass()
    ss = steady_state(p["pass_id"], p["depth"], 0.85)
    # 0.85 x 400 = 340 mm: reached at sample 17 on the way down, last held at sample 382 on the way up
    assert not ss[:17].any() and ss[17:383].all() and not ss[383:].any()


def test_every_rule_counts_its_own_samples() -> None:
    p = _pass()
    p["pass_id"][:5] = -1
    p["faulted"][100:110] = True
    p["yaw"][150:160] = 8.0
    p["speed"][200:205] = 0.1  # a stop
    p["speed"][210:213] = 2.4  # a lurch
    p["fix"][250:270] = 5
    rules = CleaningRules(rtk_only=True)
    code = clean(p["pass_id"], p["depth"], p["faulted"], p["yaw"], p["speed"], p["fix"], rules)
    value = np.full(p["depth"].size, 10.0) + np.random.default_rng(0).normal(0, 0.1, p["depth"].size)
    value[300] = 50.0  # a spike
    value[301] = np.nan
    code = trim(code, value, rules)
    c = report(code, rules).counts
    assert list(c) == list(REASONS)
    assert c["not_in_pass"] == 5
    assert c["fault"] == 10
    assert c["edge"] == 17 - 5 + 17  # the rest of the lowering edge, and the lifting edge
    assert c["turn"] == 10
    assert c["speed_outlier"] == 8
    assert c["non_rtk"] == 20
    assert c["no_value"] == 1
    assert c["trim_3sd"] >= 1 and code[300] == CODE["trim_3sd"]
    assert sum(c.values()) == 400


def test_non_rtk_is_kept_unless_asked() -> None:
    p = _pass()
    p["fix"][:] = 1
    code = clean(p["pass_id"], p["depth"], p["faulted"], p["yaw"], p["speed"], p["fix"])
    assert report(code).counts["non_rtk"] == 0


def test_the_local_trim_keeps_a_real_patch_that_a_global_trim_cuts() -> None:
    rng = np.random.default_rng(1)
    n = 1000
    value = 10.0 + rng.normal(0, 0.5, n)
    value[500:540] += 6.0  # a compacted patch, 12 SD high
    stretch = np.arange(n) // 20
    code = np.zeros(n, dtype=np.int8)
    local = trim(code, value, CleaningRules(), stretch)
    global_ = trim(code, value, CleaningRules(local_trim=False))
    assert (local[500:540] == 0).all()
    assert (global_[500:540] == CODE["trim_3sd"]).sum() > 30


def test_the_report_names_its_rules() -> None:
    r = report(np.array([0, 0, 2, 8], dtype=np.int8))
    assert r.kept == 2 and r.total == 4
    assert "fault 1" in r.describe() and "trim_3sd 1" in r.describe()
    assert "3 SD" in r.rules
