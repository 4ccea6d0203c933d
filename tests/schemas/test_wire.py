"""The compiled codec (``schemas/_wire.pyx``) against the plain-Python reference
(``block_to_msg`` + protobuf, protobuf + ``msg_to_block``): the same bytes out,
the same blocks in, on generated blocks, on damaged payloads and on the
recordings in ``tests/data``; and tlog without it (``TLOG_PURE_CODEC=1``)."""

from __future__ import annotations

import os
import struct
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import schemas
from processing.blocks import ChainBlock, ChannelData
from schemas import codec
from schemas.codec import block_to_msg, decode_values, encode_block, msg_to_block

DATA = Path(__file__).resolve().parents[1] / "data"
CHAINS = [c for c in schemas.CHAIN_TYPES if c != "gnss"]
_CHANNELS = {c: [ch for ch, (chain, _f) in schemas.CHANNEL_FIELDS.items() if chain == c] for c in CHAINS}

needs_compiled = pytest.mark.skipif(
    os.environ.get("TLOG_PURE_CODEC", "") not in ("", "0"), reason="TLOG_PURE_CODEC is set: the reference alone"
)


@needs_compiled
def test_the_compiled_codec_is_built() -> None:
    """The README's commands build it (setup.py, with the machine's C compiler):
    a failure here means pip's build of ``schemas._wire`` failed, and tlog runs
    on the reference alone."""
    assert codec.COMPILED, "schemas._wire was not built: see pip's build output (or set TLOG_PURE_CODEC=1)"


def _same(a: ChainBlock, b: ChainBlock) -> None:
    assert (a.chain, a.seq, a.t0_ns, a.period_ns, a.n, a.source, a.tractor, a.flagged) == (
        b.chain,
        b.seq,
        b.t0_ns,
        b.period_ns,
        b.n,
        b.source,
        b.tractor,
        b.flagged,
    )
    for x, y in ((a.supply_v, b.supply_v), (a.excitation_v, b.excitation_v)):
        assert x == y or (x != x and y != y)
    assert list(a.channels) == list(b.channels)
    for ch, ca in a.channels.items():
        cb = b.channels[ch]
        assert ca.value.dtype == cb.value.dtype == np.float64
        assert ca.flags.dtype == cb.flags.dtype == np.uint32
        # bit for bit, NaN payloads included
        assert ca.value.tobytes() == cb.value.tobytes()
        assert np.array_equal(ca.flags, cb.flags)


_text = st.text(max_size=6)
_float64 = st.floats(allow_nan=True, allow_infinity=True, width=64) | st.sampled_from([0.0, -0.0, 1e39, -3.5e38])


@st.composite
def blocks(draw: st.DrawFn) -> ChainBlock:
    chain = draw(st.sampled_from(CHAINS))
    n = draw(st.integers(0, 24))
    b = ChainBlock(
        chain,
        draw(st.integers(0, 2**64 - 1)),
        draw(st.integers(-(2**63), 2**63 - 1)),
        draw(st.integers(-(2**40), 2**40)),
        n,
        draw(_text),
        draw(_text),
        supply_v=draw(_float64),
        excitation_v=draw(_float64),
        flagged=draw(st.sampled_from([None, False, True])),
    )
    for ch in draw(st.lists(st.sampled_from(_CHANNELS[chain]), unique=True)):
        counts = np.array(draw(st.lists(st.integers(-(2**63), 2**63 - 1), min_size=n, max_size=n)), dtype=np.int64)
        value = np.array(draw(st.lists(_float64, min_size=n, max_size=n)), dtype=np.float64)
        flags = np.zeros(n, dtype=np.uint32)
        for i in draw(st.lists(st.integers(0, max(n - 1, 0)), max_size=3)) if n else []:
            flags[i] = draw(st.integers(1, 2**32 - 1))
        b.channels[ch] = ChannelData(ch, draw(_text), draw(_text), draw(_float64), draw(_float64), counts, value, flags)
    return b


@needs_compiled
@settings(max_examples=400, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(blocks())
def test_the_compiled_writer_gives_the_references_bytes(b: ChainBlock) -> None:
    with np.errstate(over="ignore", invalid="ignore"):  # the reference's float32 cast of 1e39 (inf, as protobuf's)
        ref = schemas.encode(block_to_msg(b))
    out = codec._wire.encode_chain(b, *codec._ENCODE_LAYOUT[b.chain], _extra(b))
    assert out == ref
    assert encode_block(b) == ref


def _extra(b: ChainBlock) -> float:
    return b.supply_v if b.chain == "pins" else b.excitation_v if b.chain == "links" else float("nan")


def _reference(chain: str, payload: bytes) -> ChainBlock:
    return msg_to_block(chain, schemas.decode(schemas.CHAIN_TYPES[chain], payload), with_raw=False)


@needs_compiled
@settings(max_examples=400, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(blocks())
def test_the_compiled_reader_gives_the_references_block(b: ChainBlock) -> None:
    with np.errstate(over="ignore", invalid="ignore"):
        payload = schemas.encode(block_to_msg(b))
    assert codec._wire.decode_values(payload, codec._DECODE_LAYOUT[b.chain]) is not None  # the canonical layout
    _same(decode_values(b.chain, payload), _reference(b.chain, payload))


@st.composite
def damaged(draw: st.DrawFn) -> tuple[str, bytes]:
    """A valid payload with bytes flipped, cut, inserted or a field appended."""
    b = draw(blocks())
    with np.errstate(over="ignore", invalid="ignore"):
        p = bytearray(schemas.encode(block_to_msg(b)))
    for _ in range(draw(st.integers(1, 3))):
        how = draw(st.sampled_from(["flip", "cut", "insert", "append"]))
        at = draw(st.integers(0, len(p)))
        if how == "flip" and p:
            p[min(at, len(p) - 1)] ^= draw(st.integers(1, 255))
        elif how == "cut":
            del p[at:]
        elif how == "insert":
            p[at:at] = draw(st.binary(min_size=1, max_size=4))
        else:
            p += draw(st.binary(min_size=1, max_size=12))
    return b.chain, bytes(p)


@needs_compiled
@settings(max_examples=1500, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(damaged())
def test_the_compiled_reader_never_takes_what_the_reference_refuses_nor_reads_it_otherwise(
    case: tuple[str, bytes],
) -> None:
    """Where the compiled reader answers, the reference reads the payload and
    agrees; where it declines (None), ``decode_values`` is the reference, which
    answers or raises ``DecodeError`` (never another exception). The
    recorder's stamp (``chain_stamp``) answers exactly where it does, with the
    reference's header."""
    chain, payload = case
    fast = codec._wire.decode_values(payload, codec._DECODE_LAYOUT[chain])
    stamp = codec.chain_stamp(chain, payload)  # the recorder's check: the same parse, nothing built
    assert (stamp is None) == (fast is None)
    try:
        ref = _reference(chain, payload)
    except schemas.DecodeError:
        assert fast is None
        with pytest.raises(schemas.DecodeError):
            decode_values(chain, payload)
        return
    if fast is not None:
        _same(codec._compiled_block(chain, fast), ref)
        assert stamp == (ref.seq, ref.t0_ns)
    _same(decode_values(chain, payload), ref)


def _varint(x: int) -> bytes:
    out = b""
    while x >= 0x80:
        out += bytes([x & 0x7F | 0x80])
        x >>= 7
    return out + bytes([x])


def _field(f: int, payload: bytes) -> bytes:
    return _varint(f << 3 | 2) + _varint(len(payload)) + payload


_HEAD = _varint(5 << 3) + _varint(2)  # n_samples = 2
_CHAN = _field(7, struct.pack("<2f", 1.0, 2.0))


@needs_compiled
@pytest.mark.parametrize(
    ("payload", "valid"),
    [
        (_field(1, _HEAD) + _field(2, _CHAN), True),  # the canonical layout, read by the compiled reader
        (bytes([0x8A, 0x80, 0x80, 0x80, 0x80, 0x00]) + _varint(len(_HEAD)) + _HEAD + _field(2, _CHAN), False),
        (bytes([0x8A, 0x80, 0x80, 0x80, 0x00]) + _varint(len(_HEAD)) + _HEAD + _field(2, _CHAN), True),  # 5: fine
        (_field(1, _HEAD) + _varint(2 << 3 | 2) + bytes([len(_CHAN) | 0x80, 0x80, 0x80, 0x80, 0x80, 0]) + _CHAN, False),
        (_field(1, _HEAD) + _varint(2 << 3 | 2) + bytes([len(_CHAN) | 0x80, 0x80, 0x80, 0x80, 0]) + _CHAN, True),
        (_field(1, _HEAD) + _field(2, _CHAN) + _field(1, _HEAD), True),  # a header twice: merged (the reference)
        (_field(1, _HEAD) + _field(2, _CHAN + _varint(99 << 3) + b"\x01"), True),  # an unknown field: kept
    ],
)
def test_over_long_tags_and_lengths_and_what_the_reference_reads_alone(payload: bytes, valid: bool) -> None:
    """A tag or a length of more than 5 bytes is corrupt to protobuf (upb); the
    compiled reader declines it and anything outside the canonical layout, and
    ``decode_values`` then is the reference: the same block or DecodeError."""
    fast = codec._wire.decode_values(payload, codec._DECODE_LAYOUT["pins"])
    if not valid:
        assert fast is None
        with pytest.raises(schemas.DecodeError):
            decode_values("pins", payload)
        return
    ref = _reference("pins", payload)
    if fast is not None:
        _same(codec._compiled_block("pins", fast), ref)
    _same(decode_values("pins", payload), ref)


@needs_compiled
@pytest.mark.parametrize(
    "change",
    [
        {"seq": 1.5},
        {"t0_ns": True},
        {"period_ns": np.float64(1e7)},
        {"tractor": b"T"},
        {"n": 2.0},
        {"LLP.counts": None},
        {"LLP.value": None},
    ],
)
def test_the_compiled_writer_leaves_what_is_not_a_plain_block_to_the_reference(change: dict[str, object]) -> None:
    """A float or a bool in an integer field, bytes for a str, a channel without
    its counts or values: not written by the compiled writer (protobuf refuses
    or converts them its own way)."""
    b = ChainBlock("pins", 1, 0, 10_000_000, 2, "sim", "T")
    b.channels["LLP"] = ChannelData(
        "LLP", "kN", "V", 1.0, 0.0, np.zeros(2, np.int64), np.ones(2), np.zeros(2, np.uint32)
    )
    assert codec._wire.encode_chain(b, *codec._ENCODE_LAYOUT["pins"], _extra(b)) is not None
    for k, v in change.items():
        if "." in k:
            ch, attr = k.split(".")
            setattr(b.channels[ch], attr, v)
        else:
            setattr(b, k, v)
    assert codec._wire.encode_chain(b, *codec._ENCODE_LAYOUT["pins"], _extra(b)) is None


@needs_compiled
def test_the_recordings_in_tests_data_read_and_write_the_same_both_ways() -> None:
    """Every chain message of the recordings made before issue 16 (by the
    reference): the compiled reader takes each one and reads the reference's
    block, and the compiled writer gives back the recorded bytes."""
    from storage.mcap_io import read_messages

    files = sorted(DATA.rglob("*.mcap"))
    assert files
    seen = dict.fromkeys(CHAINS, 0)
    for path in files:
        for m in read_messages(path):
            parts = m.topic.split("/")
            if len(parts) != 4 or parts[3] != "data" or parts[2] not in seen:
                continue
            chain = parts[2]
            assert codec._wire.decode_values(m.data, codec._DECODE_LAYOUT[chain]) is not None
            _same(decode_values(chain, m.data), _reference(chain, m.data))
            full = msg_to_block(chain, schemas.decode(schemas.CHAIN_TYPES[chain], m.data))
            assert encode_block(full) == m.data
            seen[chain] += 1
    assert min(seen.values()) >= 100, seen


def test_tlog_without_the_compiled_codec_verifies_a_recording_it_made(tmp_path: Path, record_sim) -> None:  # type: ignore[no-untyped-def]
    """The README's way to run without it: ``TLOG_PURE_CODEC=1``. A recording
    made with this process's codec verifies clean in a process on the reference."""
    rec = record_sim(tmp_path, 6)
    # out of the checkout, so that the subprocesses import the installed tlog (with its build) as this one does
    run = tmp_path / "run"
    run.mkdir()
    probe = [sys.executable, "-c", "from schemas import codec; print(codec.COMPILED)"]
    alone = dict(os.environ)
    alone.pop("TLOG_PURE_CODEC", None)
    if codec.COMPILED:  # the probe would see the build: so its False below is the variable's doing
        built = subprocess.run(probe, env=alone, cwd=run, capture_output=True, text=True)
        assert built.stdout.strip() == "True", built.stderr
    env = dict(os.environ, TLOG_PURE_CODEC="1")
    pure = subprocess.run(probe, env=env, cwd=run, capture_output=True, text=True)
    assert pure.stdout.strip() == "False", pure.stderr
    r = subprocess.run(
        [sys.executable, "-m", "logger.cli", "verify", str(rec)],
        env=env,
        cwd=run,
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert r.returncode == 0, r.stdout + r.stderr
    assert "verified: all" in r.stdout
