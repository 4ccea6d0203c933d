"""Split recordings and the free-space guard."""

from __future__ import annotations

import contextlib
import os
import random
import subprocess
from collections.abc import Iterator
from pathlib import Path

import pytest

import schemas
from schemas import pb
from storage.mcap_io import McapWriter, WriterOptions, read_messages
from storage.recording import DiskSpaceLow, SplitMcapSink, SplitPolicy, file_stamp, free_bytes

T0 = 1_780_293_600_000_000_000


def _feed(sink: SplitMcapSink, n: int = 5000, size: int = 200) -> None:
    rnd = random.Random(1)
    for i in range(n):
        t = T0 + i * 1_000_000  # 1 kHz
        data = schemas.encode(pb.Rejected(t_ns=t, key="k", payload=rnd.randbytes(size)))
        topic = f"tlog/t/x{i % 3}"
        sink.write(topic, "tlog.v1.Rejected", data, t, t - 5, i)


def _all(files: list[Path]) -> list[tuple[str, int, int, bytes]]:
    out = []
    for f in files:
        out.extend((m.topic, m.log_time_ns, m.sequence, m.data) for m in read_messages(f))
    return out


@pytest.mark.parametrize(
    "policy", [SplitPolicy(size_bytes=200_000), SplitPolicy(duration_ns=700_000_000), SplitPolicy(100_000, 10**9)]
)
def test_split_files_union_equals_the_unsplit_recording(tmp_path: Path, policy: SplitPolicy) -> None:
    opts = WriterOptions(chunk_size=32_768, fsync=False, schema_for=schemas.schema_for)
    one = SplitMcapSink(tmp_path / "one", "rec", opts)
    many = SplitMcapSink(tmp_path / "many", "rec", opts, policy)
    for sink in (one, many):
        sink.open(T0)
        _feed(sink)
        sink.close()
    assert len(one.files) == 1 and len(many.files) > 3
    assert sorted(many.files) == many.files, "file names sort by time"
    whole = _all(one.files)
    assert len(whole) == 5000
    assert _all(many.files) == whole  # message for message, none lost or doubled at a seam
    if policy.duration_ns:
        for f in many.files:
            times = [m.log_time_ns for m in read_messages(f)]
            assert times[-1] - times[0] < policy.duration_ns
    if policy.size_bytes:
        assert all(f.stat().st_size < policy.size_bytes + 40_000 for f in many.files[:-1])


def test_file_stamp_sorts_by_time() -> None:
    stamps = [file_stamp(T0 + k) for k in (0, 999_999, 1_000_000, 59 * 10**9, 3600 * 10**9)]
    assert stamps[0] == "20260601T060000.000Z"
    assert stamps == sorted(stamps) and stamps[1] == stamps[0] and stamps[2] > stamps[1]


def test_guard_stops_below_min_free_with_the_file_finished(tmp_path: Path) -> None:
    """With the free space reported falling, the sink finishes its file and
    stops; every message it accepted is in the file."""
    left = [10_000_000]

    def free(_p: str) -> int:
        return left[0]

    sink = SplitMcapSink(
        tmp_path,
        "rec",
        WriterOptions(chunk_size=16_384, fsync=False, schema_for=schemas.schema_for),
        min_free_bytes=5_000_000,
        free=free,
    )
    sink.open(T0)
    accepted = 0
    with pytest.raises(DiskSpaceLow, match="below --min-free"):
        for i in range(100_000):
            left[0] -= 1000
            t = T0 + i * 1000
            sink.write("tlog/t/x", "tlog.v1.Event", schemas.encode(pb.Event(seq=i)), t, t, i)
            accepted += 1
    assert [m.sequence for m in read_messages(sink.files[0])] == list(range(accepted))


@pytest.fixture()
def small_fs(tmp_path: Path) -> Iterator[Path]:
    """A 24 MiB tmpfs of this test's own (root can mount one here); skipped, saying so, where it cannot."""
    d = tmp_path / "small"
    d.mkdir()
    r = subprocess.run(["mount", "-t", "tmpfs", "-o", "size=24m", "tmpfs", str(d)], capture_output=True, text=True)
    if r.returncode != 0:
        pytest.skip(f"cannot mount a tmpfs here ({r.stderr.strip()}); test_guard_stops_below_min_free covers the logic")
    try:
        yield d
    finally:
        subprocess.run(["umount", "-l", str(d)], check=False)  # lazy: never leave it mounted


def test_guard_on_a_small_filesystem_never_fills_it(small_fs: Path) -> None:
    sink = SplitMcapSink(
        small_fs,
        "rec",
        WriterOptions(chunk_size=256 * 1024, fsync=True, schema_for=schemas.schema_for),
        min_free_bytes=8 << 20,
    )
    sink.open(T0)
    n = 0
    with pytest.raises(DiskSpaceLow):
        for i in range(1_000_000):
            t = T0 + i * 1_000_000
            sink.write("tlog/t/x", "tlog.v1.Rejected", schemas.encode(pb.Rejected(payload=os.urandom(2000))), t, t, i)
            n += 1
    sink.close()
    assert sink.stop_reason is not None and "free space" in sink.stop_reason
    assert free_bytes(small_fs) > 4 << 20, "the guard left the margin"
    got = [m.sequence for m in read_messages(sink.files[0])]
    assert got == list(range(n)) and n > 3000
    # a finished file; a new one cannot start below the threshold
    assert sink.open(T0 + 10**12) is None


def test_writer_raises_on_a_full_disk_and_recover_keeps_the_rest(small_fs: Path) -> None:
    """Without the guard a full disk is an OSError for the caller (the recorder
    reports it); the chunks on disk stay recoverable."""
    from storage.mcap_scan import recover

    p = small_fs / "full.mcap"
    w = McapWriter(p, chunk_size=256 * 1024, fsync=False, schema_for=schemas.schema_for)
    with pytest.raises(OSError):
        for i in range(10**6):
            w.write("tlog/t/x", "tlog.v1.Rejected", schemas.encode(pb.Rejected(payload=os.urandom(2000))), i, i, i)
    with contextlib.suppress(OSError):
        w.close()
    res = recover(p, small_fs.parent / "rec.mcap")
    assert res.kept_messages > 5000


def test_a_sink_never_writes_over_a_file_that_is_there(tmp_path: Path) -> None:
    """Two recordings starting at the same time into one folder: the second's files all carry ``_run02``
    (its split files too), a third ``_run03``; an exclusive writer refuses a path that exists."""
    names = []
    for _ in range(3):
        opts = WriterOptions(fsync=False, schema_for=schemas.schema_for)
        sink = SplitMcapSink(tmp_path, "tlog_t", opts, SplitPolicy(duration_ns=2_000_000_000))
        _feed(sink, n=3000)
        sink.close()
        names.append([p.name for p in sink.files])
    stamp0, stamp1 = file_stamp(T0), file_stamp(T0 + 2_000_000_000)
    assert names[0] == [f"tlog_t_{stamp0}_0000.mcap", f"tlog_t_{stamp1}_0001.mcap"]
    assert names[1] == [f"tlog_t_{stamp0}_run02_0000.mcap", f"tlog_t_{stamp1}_run02_0001.mcap"]
    assert names[2] == [f"tlog_t_{stamp0}_run03_0000.mcap", f"tlog_t_{stamp1}_run03_0001.mcap"]
    assert sorted(p.name for p in tmp_path.glob("*.mcap")) == sorted(n for run in names for n in run)
    assert len(_all(sorted(tmp_path.glob("tlog_t_*_run02_*.mcap")))) == 3000  # each run whole
    with pytest.raises(FileExistsError):
        McapWriter(tmp_path / names[0][0], exclusive=True)
