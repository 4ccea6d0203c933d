"""Message schemas: round trips, malformed payloads, and decoding from the file alone."""

from __future__ import annotations

import contextlib
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

import schemas
from schemas import pb
from storage.mcap_io import McapWriter

REPO = Path(__file__).resolve().parents[2]

f32 = st.floats(width=32, allow_nan=False)
i64 = st.integers(-(2**63), 2**63 - 1)
u64 = st.integers(0, 2**64 - 1)


@given(
    seq=u64,
    t0=i64,
    raw=st.lists(st.integers(-(2**40), 2**40), max_size=50),
    flags=st.lists(st.integers(0, 255), max_size=50),
    supply=f32,
)
def test_draught_pins_round_trip(seq: int, t0: int, raw: list[int], flags: list[int], supply: float) -> None:
    m = pb.DraughtPins(supply_v=supply)
    m.header.seq, m.header.t0_ns, m.header.period_ns, m.header.n_samples = seq, t0, 1_000_000, len(raw)
    values = np.asarray(raw, dtype=np.float32) * 0.5
    fl = (flags + [0] * len(raw))[: len(raw)]
    schemas.fill_channel(m.left, "LLP", "kN", "V", 10 / 65535, 0.0, raw, values, fl)
    back = schemas.decode(pb.DraughtPins, schemas.encode(m))
    assert back == m
    r, v, f = schemas.channel_arrays(back.left)
    assert np.array_equal(v, values.astype(np.float64))
    assert np.array_equal(f, np.asarray(fl, dtype=np.uint32))
    assert np.allclose(r, np.asarray(raw) * 10 / 65535)


@given(
    t=i64,
    fx=f32,
    pitch=f32,
    faults=st.lists(st.text(max_size=10), max_size=4),
    mode=st.sampled_from(["work-rate", "fuel", "depth"]),
    enabled=st.booleans(),
)
def test_derived_command_event_round_trip(
    t: int, fx: float, pitch: float, faults: list[str], mode: str, enabled: bool
) -> None:
    d = pb.DerivedState(t_ns=t, fx_kn=fx, pitch_deg=pitch, work_mode=mode, enabled=enabled)
    d.active_faults.extend(faults)
    c = pb.ValveCommand(t_ns=t, command_v=fx, active=enabled, work_mode=mode)
    e = pb.Event(t_ns=t, kind=pb.FAULT_RAISED, channel="LLP", flag_bits=2, text="open circuit")
    r = pb.ControlRequest(set_depth_mm=fx)
    for m in (d, c, e, r):
        assert schemas.decode(type(m), schemas.encode(m)) == m
    assert schemas.decode(pb.ControlRequest, schemas.encode(r)).HasField("set_depth_mm")
    assert not schemas.decode(pb.ControlRequest, schemas.encode(r)).HasField("work_mode")


@given(
    lat=st.floats(-90, 90),
    lon=st.floats(-180, 180),
    alt=st.floats(-500, 9000),
    q=st.integers(0, 9),
    nmea=st.lists(st.text(max_size=80), max_size=3),
)
def test_gnss_round_trip(lat: float, lon: float, alt: float, q: int, nmea: list[str]) -> None:
    m = pb.GnssFix(lat_deg=lat, lon_deg=lon, alt_m=alt, fix_quality=q)
    m.nmea.extend(nmea)
    assert schemas.decode(pb.GnssFix, schemas.encode(m)) == m


@pytest.mark.parametrize("payload", [b"\xff\xff\xff", b"\x0a\x05\x01", b"\x08" + b"\xff" * 11, b"\x12\x80"])
def test_malformed_payload_is_a_decode_error(payload: bytes) -> None:
    with pytest.raises(schemas.DecodeError, match=r"not a valid tlog\.v1\.DraughtPins"):
        schemas.decode(pb.DraughtPins, payload)


@given(st.binary(max_size=64))
def test_random_bytes_never_escape_as_another_exception(payload: bytes) -> None:
    for cls in schemas.MESSAGE_TYPES.values():
        with contextlib.suppress(schemas.DecodeError):
            schemas.decode(cls, payload)


def test_every_chain_has_a_type_and_every_channel_a_field() -> None:
    for channel, (chain, fieldname) in schemas.CHANNEL_FIELDS.items():
        cls = schemas.CHAIN_TYPES[chain]
        assert fieldname in cls.DESCRIPTOR.fields_by_name, channel
    assert schemas.decode_named("tlog.v1.Event", b"").kind == 0
    with pytest.raises(schemas.DecodeError):
        schemas.decode_named("tlog.v1.Nope", b"")


def test_generated_code_is_fresh() -> None:
    r = subprocess.run(
        [sys.executable, str(REPO / "scripts" / "gen_schemas.py"), "--check"], capture_output=True, text=True
    )
    assert r.returncode == 0, r.stdout + r.stderr


def test_mcap_decodes_from_the_embedded_schema_without_tlog(tmp_path: Path) -> None:
    path = tmp_path / "one.mcap"
    m = pb.DraughtPins(supply_v=10.0)
    m.header.tractor, m.header.seq = "mf8480", 7
    schemas.fill_channel(m.left, "LLP", "kN", "V", 1e-4, 0.0, [50000, 50010], [36.5, 36.9], [0, 2])
    with McapWriter(path, schema_for=schemas.schema_for) as w:
        w.write("tlog/mf8480/pins", "tlog.v1.DraughtPins", schemas.encode(m), 10, 5)
    # a fresh interpreter that cannot import any tlog package decodes it with mcap alone
    script = textwrap.dedent(
        f"""
        import sys, importlib.abc
        class Block(importlib.abc.MetaPathFinder):
            def find_spec(self, name, path, target=None):
                if name.split('.')[0] in ('schemas', 'processing', 'logger', 'storage'):
                    raise ImportError('tlog blocked: ' + name)
        sys.meta_path.insert(0, Block())
        from mcap.reader import make_reader
        from mcap_protobuf.decoder import DecoderFactory
        with open({str(path)!r}, 'rb') as fh:
            r = make_reader(fh, decoder_factories=[DecoderFactory()])
            for schema, channel, message, msg in r.iter_decoded_messages():
                print(schema.name, channel.topic, msg.header.seq, list(msg.left.value), list(msg.left.flag_bits))
        """
    )
    out = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, check=True).stdout.split()
    assert out[:3] == ["tlog.v1.DraughtPins", "tlog/mf8480/pins", "7"]
    assert "36.5," in out[3] or out[3].startswith("[36.5")


@given(
    n=st.integers(1, 20),
    flagged=st.lists(st.tuples(st.integers(0, 19), st.integers(1, 255)), max_size=6),
    channels=st.sets(st.sampled_from(["FOS", "FNS", "ROS", "RNS", "SOG"]), min_size=1),
)
def test_the_controllers_decode_keeps_every_value_and_flag(
    n: int, flagged: list[tuple[int, int]], channels: set[str]
) -> None:
    """``msg_to_block(with_raw=False)`` (what the controller takes) has the
    full decode's values and flags, channel for channel; an unflagged
    channel's shared zero flags cannot be written to."""
    from processing.blocks import ChainBlock, ChannelData
    from schemas.codec import block_to_msg, msg_to_block

    rng = np.random.default_rng(n)
    b = ChainBlock("encoders", 3, 10**9, 10**6, n, "t", "x", flagged=bool(flagged))
    for i, ch in enumerate(sorted(channels)):
        fl = np.zeros(n, dtype=np.uint32)
        for k, bits in flagged:
            if k < n and i == k % len(channels):
                fl[k] = bits
        vals = rng.normal(10, 3, n).astype(np.float32).astype(np.float64)
        b.channels[ch] = ChannelData(ch, "rad/s", "pulses", 1.0, 0.0, np.arange(n, dtype=np.int64), vals, fl)
    b.flagged = any(c.flags.any() for c in b.channels.values())
    m = schemas.decode(pb.Encoders, schemas.encode(block_to_msg(b)))
    full, ctl = msg_to_block("encoders", m), msg_to_block("encoders", m, with_raw=False)
    assert list(ctl.channels) == list(full.channels) and ctl.flagged == full.flagged == b.flagged
    assert (ctl.seq, ctl.t0_ns, ctl.period_ns, ctl.n) == (full.seq, full.t0_ns, full.period_ns, full.n)
    for ch, c in ctl.channels.items():
        assert np.array_equal(c.value, full.channels[ch].value) and np.array_equal(c.flags, full.channels[ch].flags)
        assert np.array_equal(c.value, b.channels[ch].value) and np.array_equal(c.flags, b.channels[ch].flags)
        if not c.flags.any():
            with pytest.raises(ValueError):
                c.flags[0] = 1


@pytest.mark.parametrize("with_raw", [True, False])
def test_malformed_blocks_are_decode_errors_not_crashes(with_raw: bool) -> None:
    """A header claiming 2**32 - 1 samples with no channel allocates nothing
    for them; flag indices without a flag word each are a DecodeError (the
    node and verify count those as rejected), both decodes alike."""
    from schemas.codec import _zero_flags, msg_to_block

    m = pb.DraughtPins()
    m.header.n_samples = 2**32 - 1
    made = _zero_flags.cache_info().misses
    b = msg_to_block("pins", schemas.decode(pb.DraughtPins, schemas.encode(m)), with_raw=with_raw)
    assert b.channels == {} and _zero_flags.cache_info().misses == made  # no 16 GiB of flag words
    m = pb.DraughtPins()
    m.header.n_samples = 3
    schemas.fill_channel(m.left, "LLP", "kN", "V", 1.0, 0.0, [1, 2, 3], [1.0, 2.0, 3.0], [0, 4, 0])
    m.left.flag_bits.append(8)  # two words for one flagged sample
    with pytest.raises(schemas.DecodeError, match="1 flagged samples with 2 flag words"):
        msg_to_block("pins", schemas.decode(pb.DraughtPins, schemas.encode(m)), with_raw=with_raw)
