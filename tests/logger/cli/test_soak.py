"""A scaled-down day (benchmarks/soak.py --quick: four simulated minutes of
`tlog record --processes` with a stop at the headland, a lift and faults,
about 20 s of wall time): every node's resident memory, open descriptors and
threads stay flat after the warm-up. The full ten-hour day is the
benchmark's (README, Benchmarks)."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

#: a long file: the test command starts it first (tests/conftest.py)
pytestmark = pytest.mark.slow

REPO = Path(__file__).resolve().parents[3]


def test_a_scaled_down_day_keeps_every_node_flat() -> None:
    r = subprocess.run(
        [sys.executable, "-P", str(REPO / "benchmarks" / "soak.py"), "--quick", "--json"],
        capture_output=True, text=True, timeout=240,
    )  # fmt: skip
    assert r.returncode == 0, r.stderr[-3000:]
    f = json.loads(r.stdout)
    for node in ("record", "recorder", "controller", "valve", "sensors"):
        assert f"{node}_rss_spread_pct" in f, (node, f)  # every node was measured after the warm-up
        assert f[f"{node}_fds_max"] - f[f"{node}_fds_min"] <= 2, (node, f)
        assert f[f"{node}_threads_max"] - f[f"{node}_threads_min"] <= 2, (node, f)
        assert f[f"{node}_rss_spread_pct"] <= 10.0, (node, f)
    assert f["flat_within_10_pct"] and f["restarts"] == 0
    assert f["messages_recorded"] > 10_000 and f["samples"] > 20
