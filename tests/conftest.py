"""Shared fixtures. Tests import the installed tlog, never the source tree."""

from __future__ import annotations

from pathlib import Path

import pytest

from processing.config import Config, load_preset

REPO = Path(__file__).resolve().parents[1]
SHARED = REPO.parent / "shared"


@pytest.fixture(scope="session")
def preset() -> Config:
    return load_preset("mf8480")


@pytest.fixture(scope="session")
def shared_dir() -> Path:
    """../shared beside the repository (the domain reference and real captures)."""
    if not SHARED.is_dir():
        pytest.skip(f"{SHARED} is absent: the shared reference folder sits beside the repository in CI")
    return SHARED


def free_port() -> int:
    """A TCP port on loopback nobody listens on now."""
    import socket

    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


@pytest.fixture()
def endpoint() -> str:
    """A loopback Zenoh endpoint of this test's own."""
    return f"tcp/127.0.0.1:{free_port()}"


@pytest.fixture(scope="session")
def record_sim():  # type: ignore[no-untyped-def]
    """`tlog record` of the simulated tractor (one 60 m pass, 4x speed, no
    display) as a function: (out, duration_s, *extra args) -> the file."""
    from typer.testing import CliRunner

    from logger.cli import app

    def run(out: Path, duration_s: float, *extra: str) -> Path:
        args = [
            "record",
            "--out",
            str(out),
            "--duration",
            str(duration_s),
            "--speed",
            "4",
            "--passes",
            "1",
            "--length",
            "60",
            "--no-display",
            "--no-fsync",
            "--no-info",
            "--min-free",
            "0",
            *extra,
        ]
        r = CliRunner().invoke(app, args)
        assert r.exit_code == 0, r.output
        return sorted(out.glob("*.mcap"))[0]

    return run
