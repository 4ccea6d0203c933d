"""Sources registered through entry points: a package of its own (here a
fake distribution on sys.path, as an installed one looks to importlib.metadata)
shows up in `tlog sources` and can be picked with `--source`."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

from storage.mcap_scan import describe

SOURCE = '''
import time

import numpy as np

from logger.runtime.sources import Source
from processing.blocks import RawBlock


class FakeDaq(Source):
    """Delivers BLOCKS blocks of the fuel chain, then ends."""

    name = "fakedaq"
    BLOCKS = 12

    def __init__(self, config, **options):
        super().__init__(config, **options)
        self.k = 0
        self.t0 = time.time_ns()

    @property
    def chains(self):
        return ["fuel"]

    def read(self, timeout_s=None):
        if self.k >= int(self.options.get("blocks", self.BLOCKS)):
            raise EOFError
        time.sleep(0.01)
        n = 10
        counts = np.arange(self.k * n, (self.k + 1) * n, dtype=np.int64) // 4
        b = RawBlock("fuel", self.t0 + self.k * n * 10_000_000, 10_000_000, {"FUEL": counts})
        self.k += 1
        return [b]

    @classmethod
    def usable(cls):
        return True, "a test's fake DAQ"
'''


def _fake_distribution(root: Path) -> Path:
    root.mkdir()
    (root / "fake_daq_source.py").write_text(SOURCE)
    info = root / "tlog_fake_daq-0.3.dist-info"
    info.mkdir()
    (info / "METADATA").write_text("Metadata-Version: 2.1\nName: tlog-fake-daq\nVersion: 0.3\n")
    (info / "entry_points.txt").write_text("[tlog.sources]\nfakedaq = fake_daq_source:FakeDaq\n")
    return root


def _tlog(args: list[str], path: Path, cwd: Path) -> subprocess.CompletedProcess[str]:
    env = {**os.environ, "PYTHONPATH": str(path)}
    return subprocess.run(
        [sys.executable, "-m", "logger.cli", *args], capture_output=True, text=True, cwd=cwd, env=env, timeout=120
    )


def test_a_source_from_another_distribution_is_listed_and_picked(tmp_path: Path) -> None:
    dist = _fake_distribution(tmp_path / "site")
    r = _tlog(["sources"], dist, tmp_path)
    assert r.returncode == 0, r.stderr
    rows = {ln.split()[0]: ln for ln in r.stdout.splitlines()}
    assert {"board", "can", "nmea", "sim", "fakedaq"} <= set(rows)
    assert "fake_daq_source:FakeDaq" in rows["fakedaq"] and "(tlog-fake-daq 0.3)" in rows["fakedaq"]
    assert "usable" in rows["fakedaq"] and "(tlog " in rows["sim"]

    out = tmp_path / "rec"
    args = ["record", "--source", "fakedaq", "--source-option", "fakedaq.blocks=12", "--out", str(out)]
    r = _tlog([*args, "--no-display", "--no-summary", "--min-free", "0", "--no-fsync", "--no-info"], dist, tmp_path)
    assert r.returncode == 0, r.stdout + r.stderr
    info = describe(sorted(out.glob("*.mcap"))[0])
    n = {c.topic: c.messages for c in info.channels}
    assert n["tlog/mf8480/fuel/data"] == 12
    assert info.metadata["tlog.recording"]["source"] == "fakedaq"


def test_an_unregistered_source_is_a_one_line_error_exit_2(tmp_path: Path) -> None:
    r = _tlog(["record", "--source", "nosuch", "--out", str(tmp_path)], tmp_path, tmp_path)
    assert r.returncode == 2
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("tlog record: no source named 'nosuch'"), r.stderr
