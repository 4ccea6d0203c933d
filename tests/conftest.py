"""Shared fixtures. Tests import the installed tlog, never the source tree."""

from __future__ import annotations

from pathlib import Path

import pytest

from processing.config import Config, load_preset

REPO = Path(__file__).resolve().parents[1]
SHARED = REPO.parent / "shared"


def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    """Files with a test marked ``slow`` first, each file's tests in their own order: the two workers
    (``--dist loadfile``) then start the long files and fill in with the short ones, instead of one worker
    finishing a long file alone at the end."""
    slow = {item.path for item in items if item.get_closest_marker("slow") is not None}
    items.sort(key=lambda item: item.path not in slow)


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


#: the small-scale field alone (variation "none"): the season's tests find its 8 m compacted patches on a
#: background they model as smooth, which the large-scale field's zone boundaries (ramps of about 18 m) are not
SEASON_SPEC_ARGS = {"seed": 5, "passes": 4, "length_m": 150.0, "obstacles": ((1, 60.0, 3.0),), "variation": "none"}
#: compacted patches: three in the 0.2 ha field, each adding about 30 % to the draught at its centre
SEASON_SOIL_ARGS = {"patches_per_ha": 15.0, "patch_gain": 0.3}


@pytest.fixture(scope="session")
def sim_season(tmp_path_factory, preset):  # type: ignore[no-untyped-def]
    """A simulated field of 4 passes x 150 m (a lift over an obstacle in the
    second, three compacted patches), recorded offline through the recorder with its pass log into
    SQLite, split into files of 200 s: (folder, files, database, spec)."""
    from types import SimpleNamespace

    from fieldsim import FieldSpec, SimSpec, SoilSpec
    from logger.agronomy.feed import open_summary_log
    from logger.offline.simfile import write_simulated_recording
    from logger.runtime.record import RecordOptions
    from storage.mcap_io import WriterOptions
    from storage.recording import SplitPolicy

    a = SEASON_SPEC_ARGS
    spec = SimSpec(
        seed=int(a["seed"]),  # type: ignore[call-overload]
        field=FieldSpec(passes=a["passes"], length_m=a["length_m"], obstacles=a["obstacles"], variation=a["variation"]),  # type: ignore[arg-type]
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


# --- a synthetic field for the maps (issue 14) ----------------------------------------------


def cone_index_draught_kn(depth_mm, width_m: float = 3.3):  # type: ignore[no-untyped-def]
    """Draught (kN) of a tine frame worked to ``depth_mm`` through a cone-index
    profile, integrated over depth: CI(z) = 4 + 65 (z / 0.4 m)^1.9 (an effective
    resistance, kPa), with
    a plough pan 30 % harder at 220-250 mm; draught = width x integral of CI
    dz (trapezoid, 1 mm steps). No power law of depth anywhere."""
    import numpy as np

    z = np.arange(0.0, 0.601, 0.001)
    ci = 4.0 + 65.0 * (z / 0.4) ** 1.9
    ci = np.where((z >= 0.22) & (z <= 0.25), ci * 1.3, ci)
    cum = np.concatenate(([0.0], np.cumsum(0.5 * (ci[1:] + ci[:-1]) * 0.001)))
    return width_m * np.interp(np.asarray(depth_mm, dtype=float) / 1000.0, z, cum)


def make_synth_field(  # type: ignore[no-untyped-def]
    passes: int = 8,
    length_m: float = 120.0,
    spacing_m: float = 3.3,
    rate_hz: float = 10.0,
    depths_mm=(260.0, 340.0, 420.0),
    seed: int = 1,
    tine_behind_m: float = 2.8,
    patch=(12.0, 60.0, 6.0, 0.6),
    antenna_height_m: float = 3.1,
    fault_pass: int | None = 2,
    origin=(52.0740, -0.6270),
):
    """WorkSamples of a serpentine of north-south passes over a known soil, and its truth.

    The soil factor at the tine, k(x, y) = 1 + 0.12 sin(2 pi x / 50) cos(2 pi y / 70)
    + gain exp(-r^2 / 2 sigma^2) for the patch (x, y, sigma, gain); draught =
    k x the cone-index integral of depth x a speed effect (1 + 0.012 (S^2 - 25),
    S km/h) x 3 % noise; ground elevation 95 m + a 0.8 % slope northwards + 40 mm
    waves in x; axle heights 6 mm rougher west of x = 8 m."""
    import numpy as np

    from processing.geo import to_wgs84
    from processing.maps import WorkSamples

    rng = np.random.default_rng(seed)
    dt = 1.0 / rate_hz
    xs, ys, hd, pid, depth, speed, wheel, faulted, q = [], [], [], [], [], [], [], [], []
    for i in range(passes):
        x = i * spacing_m
        v = 1.4 + (0.15 if i % 4 == 3 else 0.0)
        n = int(length_m / v / dt)
        s = np.arange(n) * v * dt + rng.normal(0, 0.005, n)
        north = i % 2 == 0
        y = s if north else length_m - s
        # lowering over the first 3 m, lifting over the last 3 m
        ramp = np.clip(np.minimum(s, length_m - s) / 3.0, 0.0, 1.0)
        set_d = depths_mm[i % len(depths_mm)]
        e = np.zeros(n)
        for k in range(1, n):
            e[k] = 0.97 * e[k - 1] + rng.normal(0, 3.0)
        d = ramp * (set_d + e)
        xs.append(np.full(n, x) + rng.normal(0, 0.01, n))
        ys.append(y)
        hd.append(np.full(n, 0.0 if north else 180.0))
        pid.append(np.full(n, i))
        depth.append(d)
        speed.append(v + rng.normal(0, 0.02, n))
        wheel.append(np.full(n, i != 1))
        f = np.zeros(n, dtype=bool)
        if fault_pass is not None and i == fault_pass:
            f[n // 3 : n // 3 + 60] = True
        faulted.append(f)
        qq = np.full(n, 4)
        if i == 3:
            qq[n // 2 : n // 2 + 40] = 5
        q.append(qq)
        # a headland turn (not in a pass) to the next line
        m = 40
        ang = np.linspace(0, np.pi, m)
        cx, cy = x + spacing_m / 2, (length_m + 4.0) if north else -4.0
        xs.append(cx - spacing_m / 2 * np.cos(ang))
        ys.append(cy + (1 if north else -1) * 4.0 * np.sin(ang))
        hd.append(np.full(m, np.nan))
        pid.append(np.full(m, -1))
        depth.append(np.zeros(m))
        speed.append(np.full(m, 1.2))
        wheel.append(np.ones(m, dtype=bool))
        faulted.append(np.zeros(m, dtype=bool))
        q.append(np.full(m, 4))
    tx, ty = np.concatenate(xs), np.concatenate(ys)
    pid_a = np.concatenate(pid)
    depth_a = np.concatenate(depth)
    speed_a = np.concatenate(speed)
    n_all = tx.size
    heading = np.concatenate(hd)
    # the turn's heading from its track
    bad = ~np.isfinite(heading)
    gx, gy = np.gradient(tx), np.gradient(ty)
    heading[bad] = np.degrees(np.arctan2(gx[bad], gy[bad])) % 360.0
    h = np.radians(heading)
    ax, ay = tx + tine_behind_m * np.sin(h), ty + tine_behind_m * np.cos(h)  # the antenna ahead of the tine
    px, py, sig, gain = patch
    soil = 1.0 + 0.12 * np.sin(2 * np.pi * tx / 50.0) * np.cos(2 * np.pi * ty / 70.0)
    soil += gain * np.exp(-((tx - px) ** 2 + (ty - py) ** 2) / (2 * sig**2))
    s_kmh = speed_a * 3.6
    draught = soil * cone_index_draught_kn(depth_a) * (1 + 0.012 * (s_kmh**2 - 25.0)) * rng.lognormal(0, 0.03, n_all)
    faulted_a = np.concatenate(faulted)
    draught[faulted_a] *= 3.0
    pitch = rng.normal(0, 0.4, n_all)
    ground = 95.0 + 0.008 * ay + 0.04 * np.sin(2 * np.pi * ax / 40.0)
    alt = ground + antenna_height_m * np.cos(np.radians(pitch)) + rng.normal(0, 0.005, n_all)
    t = np.arange(n_all) * dt
    rough = np.where(ax < 8.0, 6.0, 1.0)
    fah = 940 + rough * np.sin(2 * np.pi * t / 0.7) + rng.normal(0, 0.3, n_all)
    rah = 704 + rough * np.sin(2 * np.pi * t / 0.9 + 1.0) + rng.normal(0, 0.3, n_all)
    lat, lon = to_wgs84(ax, ay, origin[0], origin[1])
    samples = WorkSamples(
        t_ns=(1_780_000_000_000_000_000 + (t * 1e9)).astype(np.int64),
        pass_id=pid_a,
        lat_deg=lat,
        lon_deg=lon,
        alt_m=alt,
        fix_quality=np.concatenate(q),
        speed_m_s=speed_a,
        draught_kn=draught,
        depth_mm=depth_a,
        depth_from_wheel=np.concatenate(wheel),
        faulted=faulted_a,
        pitch_deg=pitch,
        fah_mm=fah,
        rah_mm=rah,
    )
    truth = {"tine_x": tx, "tine_y": ty, "soil": soil, "patch": patch, "origin": origin}
    return samples, truth


@pytest.fixture(scope="session")
def synth_field():  # type: ignore[no-untyped-def]
    """make_synth_field, as a fixture (see its docstring)."""
    return make_synth_field


@pytest.fixture(scope="session")
def cone_index_draught():  # type: ignore[no-untyped-def]
    return cone_index_draught_kn
