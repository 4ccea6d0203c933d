"""Files cut off or damaged: the scanner keeps every complete chunk, recover
makes a finished file of them, describe says what a file holds."""

from __future__ import annotations

import random
from pathlib import Path

import pytest
from mcap.reader import make_reader
from mcap.writer import Writer

import schemas
from schemas import pb
from storage.mcap_io import McapWriter, read_attachment, read_messages, read_metadata
from storage.mcap_scan import NotMcapError, ScanReport, describe, recover, scan


def _write(p: Path, n: int = 4000, chunk: int = 8192) -> None:
    with McapWriter(p, chunk_size=chunk, fsync=False, schema_for=schemas.schema_for) as w:
        w.attach("tlog-config.toml", "application/toml", b"[tractor]\n", 5)
        w.metadata("tlog.recording", {"tractor": "t"})
        for i in range(n):
            m = pb.ValveCommand(seq=i, t_ns=i * 1000, command_v=4.0 + (i % 100) / 100)
            w.write("tlog/t/control/valve", "tlog.v1.ValveCommand", schemas.encode(m), 10_000 + i, i * 1000, i)


def _chunks(p: Path) -> list[tuple[int, int, int]]:
    """(end offset, first seq, last seq) of every chunk, from the summary."""
    out = []
    with open(p, "rb") as fh:
        r = make_reader(fh)
        s = r.get_summary()
        assert s is not None
        for ci in s.chunk_indexes:
            window = r.iter_messages(starting_at=ci.message_start_time, ending_at=ci.message_end_time)
            seqs = [m.sequence for _s, _c, m in window]
            out.append((ci.chunk_start_offset + ci.chunk_length, min(seqs), max(seqs)))
    return out


def test_truncation_at_random_offsets_keeps_every_complete_chunk(tmp_path: Path) -> None:
    src = tmp_path / "full.mcap"
    _write(src)
    data = src.read_bytes()
    chunks = _chunks(src)
    assert len(chunks) > 10
    rnd = random.Random(4)
    offsets = [rnd.randrange(0, len(data)) for _ in range(60)] + [0, 8, 9, 40, len(data) - 1, len(data)]
    for k, off in enumerate(offsets):
        cut = tmp_path / f"cut{k}.mcap"
        cut.write_bytes(data[:off])
        out = tmp_path / f"rec{k}.mcap"
        if off < 8:
            with pytest.raises(NotMcapError):
                recover(cut, out)
            continue
        res = recover(cut, out)
        whole = [c for c in chunks if c[0] <= off]
        expect = whole[-1][2] + 1 if whole else 0
        seqs = [m.sequence for m in read_messages(out)]  # the official reader, on the recovered file
        assert seqs == list(range(len(seqs))), f"offset {off}: out of order or holes"
        assert len(seqs) >= expect, f"offset {off}: kept {len(seqs)}, complete chunks hold {expect}"
        assert res.kept_messages == len(seqs)
        if off == len(data):
            assert res.source.finalised and len(seqs) == 4000


def test_damaged_chunk_is_skipped_and_the_rest_kept(tmp_path: Path) -> None:
    src = tmp_path / "full.mcap"
    _write(src)
    chunks = _chunks(src)
    data = bytearray(src.read_bytes())
    # flip a byte in the middle of the third chunk's compressed records
    end3, first3, last3 = chunks[2]
    start3 = chunks[1][0]
    while data[start3] != 0x06:  # skip the message indexes between chunks
        start3 += 1
    data[(start3 + end3) // 2] ^= 0xFF
    bad = tmp_path / "bad.mcap"
    bad.write_bytes(bytes(data))
    rep = ScanReport(str(bad))
    seqs = [m.sequence for m in scan(bad, rep)]
    assert len(rep.damaged_chunks) == 1 and "byte" in rep.damaged_chunks[0]
    assert seqs == [s for s in range(4000) if not first3 <= s <= last3]
    res = recover(bad, tmp_path / "rec.mcap")
    assert res.kept_messages == 4000 - (last3 - first3 + 1)


def test_recovered_file_keeps_attachments_metadata_and_schemas(tmp_path: Path) -> None:
    src = tmp_path / "full.mcap"
    _write(src, n=500)
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(src.read_bytes()[: int(src.stat().st_size * 0.8)])
    out = tmp_path / "rec.mcap"
    recover(cut, out)
    assert read_attachment(out, "tlog-config.toml") == b"[tractor]\n"
    meta = read_metadata(out)
    assert meta["tlog.recording"] == {"tractor": "t"}
    assert "cut off" in meta["tlog.recovered"]["stopped"]
    from storage.mcap_io import read_decoded

    decoded = list(read_decoded(out))  # only the schema the recovered file carries
    assert decoded[3][2].seq == 3


def test_describe_finished_and_cut_files(tmp_path: Path) -> None:
    src = tmp_path / "full.mcap"
    _write(src)
    i = describe(src)
    assert i.finalised and i.messages == 4000
    assert i.channels[0].topic == "tlog/t/control/valve" and i.channels[0].schema == "tlog.v1.ValveCommand"
    assert i.channels[0].rate_hz == pytest.approx(4000 / 3999e-9, rel=1e-6)
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(src.read_bytes()[: src.stat().st_size // 2])
    j = describe(cut)
    assert not j.finalised and 0 < j.messages < 4000 and "cut off" in j.problem
    assert j.metadata["tlog.recording"] == {"tractor": "t"}


def test_files_from_other_programs(tmp_path: Path) -> None:
    """Not MCAP: a clear error. MCAP from the official writer: read and recovered."""
    junk = tmp_path / "junk.mcap"
    junk.write_bytes(b"this is a CSV file\n1,2,3\n")
    with pytest.raises(NotMcapError, match="not an MCAP file"):
        describe(junk)
    other = tmp_path / "other.mcap"
    with open(other, "wb") as fh:
        w = Writer(fh)
        w.start("x", "someone else")
        sid = w.register_schema("std_msgs/String", "ros2msg", b"string data")
        cid = w.register_channel("/chatter", "cdr", sid)
        for i in range(50):
            w.add_message(cid, i, b"\x00\x01" * 5, i, i)
        w.finish()
    assert describe(other).messages == 50
    cut = tmp_path / "other_cut.mcap"
    cut.write_bytes(other.read_bytes()[:-100])
    res = recover(cut, tmp_path / "other_rec.mcap")
    with open(tmp_path / "other_rec.mcap", "rb") as fh:
        r = make_reader(fh)
        msgs = list(r.iter_messages())
    assert res.kept_messages == len(msgs) == 50
    assert msgs[0][0].name == "std_msgs/String" and msgs[0][0].data == b"string data"
    assert msgs[0][1].message_encoding == "cdr"
