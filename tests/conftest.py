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


def _pg_bindir() -> Path | None:
    """Debian's PostgreSQL server binaries (the newest), or initdb on PATH."""
    import shutil

    found = sorted(Path("/usr/lib/postgresql").glob("*/bin/initdb"), key=lambda p: int(p.parts[-3]))
    if found:
        return found[-1].parent
    w = shutil.which("initdb")
    return Path(w).parent if w else None


@pytest.fixture(scope="session")
def pg_server():  # type: ignore[no-untyped-def]
    """A PostgreSQL server of the test session's own on loopback: its base URL.
    $TLOG_TEST_PG_URL names an existing one instead. Skipped, saying so, only
    where PostgreSQL is not installed."""
    import os
    import shutil
    import subprocess
    import tempfile

    url = os.environ.get("TLOG_TEST_PG_URL")
    if url:
        yield url
        return
    bindir = _pg_bindir()
    if bindir is None:
        pytest.skip("PostgreSQL is not installed (Debian: apt-get install postgresql, as .ci/run does)")
    root = Path(tempfile.mkdtemp(prefix="tlog-pg-"))
    data = root / "data"
    as_user: list[str] = []
    if os.geteuid() == 0:  # initdb refuses root: run the server as Debian's postgres user
        if shutil.which("runuser") is None:
            pytest.skip("running as root without runuser: cannot start PostgreSQL as another user")
        as_user = ["runuser", "-u", "postgres", "--"]
        shutil.chown(root, "postgres")
    port = free_port()
    subprocess.run(
        [*as_user, str(bindir / "initdb"), "-D", str(data), "-A", "trust", "-U", "tlog", "-E", "UTF8"],
        check=True,
        capture_output=True,
    )
    opts = f"-p {port} -k {root} -c listen_addresses=127.0.0.1 -c fsync=off"
    subprocess.run(
        [*as_user, str(bindir / "pg_ctl"), "-D", str(data), "-o", opts, "-l", str(root / "log"), "-w", "start"],
        check=True,
        capture_output=True,
    )
    try:
        yield f"postgresql+psycopg://tlog@127.0.0.1:{port}"
    finally:
        subprocess.run([*as_user, str(bindir / "pg_ctl"), "-D", str(data), "-m", "fast", "stop"], capture_output=True)
        shutil.rmtree(root, ignore_errors=True)


@pytest.fixture()
def pg_url(pg_server: str) -> str:
    """A new, empty PostgreSQL database for this test: its SQLAlchemy URL."""
    import uuid

    from sqlalchemy import create_engine, text

    name = "t_" + uuid.uuid4().hex[:12]
    engine = create_engine(pg_server + "/postgres", isolation_level="AUTOCOMMIT")
    with engine.connect() as c:
        c.execute(text(f"CREATE DATABASE {name}"))
    engine.dispose()
    return f"{pg_server}/{name}"


SEASON_SPEC_ARGS = {"seed": 5, "passes": 4, "length_m": 150.0, "obstacles": ((1, 60.0, 3.0),)}
#: compacted patches: three in the 0.2 ha field, each adding about 30 % to the draught at its centre
SEASON_SOIL_ARGS = {"patches_per_ha": 15.0, "patch_gain": 0.3}


@pytest.fixture(scope="session")
def sim_season(tmp_path_factory, preset):  # type: ignore[no-untyped-def]
    """A simulated field of 4 passes x 150 m (a lift over an obstacle in the
    second, three compacted patches), recorded offline through the recorder with its pass log into
    SQLite, split into files of 200 s: (folder, files, database, spec)."""
    from types import SimpleNamespace

    from logger.agronomy.feed import open_summary_log
    from logger.offline.simfile import write_simulated_recording
    from logger.runtime.record import RecordOptions
    from processing.simulator import FieldSpec, SimSpec, SoilSpec
    from storage.mcap_io import WriterOptions
    from storage.recording import SplitPolicy

    a = SEASON_SPEC_ARGS
    spec = SimSpec(
        seed=int(a["seed"]),  # type: ignore[call-overload]
        field=FieldSpec(passes=a["passes"], length_m=a["length_m"], obstacles=a["obstacles"]),  # type: ignore[arg-type]
        soil=SoilSpec(**SEASON_SOIL_ARGS),
    )
    out = tmp_path_factory.mktemp("season")
    db = out / "live.sqlite"
    opts = RecordOptions(
        out,
        split=SplitPolicy(duration_ns=200 * 10**9),
        writer=WriterOptions(fsync=False),
        min_free_bytes=0,
        field_name="long-acre",
        db=str(db),
        summary_log=open_summary_log,
    )
    summary = write_simulated_recording(preset, spec, 900.0, opts)
    assert not summary.error and not summary.db_error
    return SimpleNamespace(dir=out, files=[Path(f) for f in summary.files], db=db, spec=spec, summary=summary)
