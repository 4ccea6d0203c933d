"""The codec between processing's types and the tlog.v1 Protobuf messages: chain
blocks, controller outputs, CAN frames and decoded J1939 groups."""

from __future__ import annotations

import functools
import math
import os
from typing import Any

import numpy as np
from google.protobuf.message import Message

import schemas
from processing.blocks import ChainBlock, ChannelData, GnssData
from processing.controller import CommandOut, DerivedOut, EventOut
from processing.j1939 import J1939Decoder, parse_id
from schemas import pb

_FIELDS_BY_CHAIN: dict[str, list[tuple[str, str]]] = {}
for _ch, (_chain, _field) in schemas.CHANNEL_FIELDS.items():
    _FIELDS_BY_CHAIN.setdefault(_chain, []).append((_ch, _field))


def _compiled() -> Any:
    """The compiled codec (``schemas/_wire.pyx``), or None: not built, or
    ``TLOG_PURE_CODEC=1`` (the plain-Python reference alone, for a check or a debugger)."""
    if os.environ.get("TLOG_PURE_CODEC", "") not in ("", "0"):
        return None
    try:
        from schemas import _wire
    except ImportError:
        return None
    return _wire


_wire = _compiled()
#: True when the chains' messages are written and read by the compiled codec
COMPILED = _wire is not None


def _layouts() -> tuple[dict[str, tuple[tuple[tuple[str, int], ...], int]], dict[str, bytes]]:
    """Each chain's message as the compiled codec takes it: for writing, its
    channels with their field numbers and the field of its supply or excitation
    float; for reading, what each field number holds (1 the header, 2 the float,
    16 + slot the channel of that slot in ``_FIELDS_BY_CHAIN`` order). A chain
    whose message has a field the codec does not know (a schema newer than
    it), or a field number past 15, is left to the reference."""
    enc: dict[str, tuple[tuple[tuple[str, int], ...], int]] = {}
    dec: dict[str, bytes] = {}
    if _wire is None:
        return enc, dec
    for chain, cls in schemas.CHAIN_TYPES.items():
        fields = cls.DESCRIPTOR.fields_by_name
        known = {"header", "supply_v", "excitation_v"} | {f for _c, f in _FIELDS_BY_CHAIN.get(chain, [])}
        if chain == "gnss" or not set(fields) <= known or max(f.number for f in fields.values()) > 15:
            continue
        table = bytearray(16)
        table[fields["header"].number] = 1
        extra = 0
        for name in ("supply_v", "excitation_v"):
            if name in fields:
                extra = fields[name].number
                table[extra] = 2
        chans = []
        for slot, (ch, fname) in enumerate(_FIELDS_BY_CHAIN[chain]):
            table[fields[fname].number] = 16 + slot
            chans.append((ch, fields[fname].number))
        enc[chain] = (tuple(sorted(chans, key=lambda cf: cf[1])), extra)
        dec[chain] = bytes(table)
    return enc, dec


_ENCODE_LAYOUT, _DECODE_LAYOUT = _layouts()

EVENT_KINDS = {
    "pass_started": pb.PASS_STARTED,
    "pass_ended": pb.PASS_ENDED,
    "fault_raised": pb.FAULT_RAISED,
    "fault_cleared": pb.FAULT_CLEARED,
    "mode_changed": pb.MODE_CHANGED,
    "settings_changed": pb.SETTINGS_CHANGED,
    "rejected_input": pb.REJECTED_INPUT,
    "source_restarted": pb.SOURCE_RESTARTED,
    "clock_stepped": pb.CLOCK_STEPPED,
    "node_exited": pb.NODE_EXITED,
    "node_restarted": pb.NODE_RESTARTED,
    "valve_fallback": pb.VALVE_FALLBACK,
    "valve_engaged": pb.VALVE_ENGAGED,
}
EVENT_NAMES = {v: k for k, v in EVENT_KINDS.items()}
_NO_COUNTS = np.zeros(0, dtype=np.int64)
_NAN = float("nan")


def encode_block(b: ChainBlock) -> bytes:
    """A chain block as its message's bytes: the compiled codec where it is
    built, the same bytes as ``encode(block_to_msg(b))`` (the reference)."""
    if _wire is not None:
        layout = _ENCODE_LAYOUT.get(b.chain)
        if layout is not None:
            extra = b.supply_v if b.chain == "pins" else b.excitation_v if b.chain == "links" else _NAN
            out: bytes | None = _wire.encode_chain(b, layout[0], layout[1], extra)
            if out is not None:
                return out
    return schemas.encode(block_to_msg(b))


def decode_values(chain: str, payload: bytes) -> ChainBlock:
    """What the controller takes of a chain's message (``msg_to_block`` without
    ``with_raw``), read from its bytes: by the compiled codec where it is built
    and the payload is in the canonical layout, else by the reference, which
    raises :class:`schemas.DecodeError` on anything malformed."""
    if _wire is not None:
        table = _DECODE_LAYOUT.get(chain)
        if table is not None and type(payload) is bytes:
            r = _wire.decode_values(payload, table)
            if r is not None:
                return _compiled_block(chain, r)
    return msg_to_block(chain, schemas.decode(schemas.CHAIN_TYPES[chain], payload), with_raw=False)


def chain_stamp(chain: str, payload: bytes) -> tuple[int, int] | None:
    """(seq, t0_ns) of a chain's message, checked whole as the reference's
    parse checks it, by the compiled codec; None when it is not built or does
    not answer (the caller parses it with protobuf: read, or refused)."""
    if _wire is None or type(payload) is not bytes:
        return None
    table = _DECODE_LAYOUT.get(chain)
    return None if table is None else _wire.stamp(payload, table)


def _compiled_block(chain: str, r: tuple[Any, ...]) -> ChainBlock:
    tractor, seq, t0_ns, period_ns, n, source, extra, slots, every, flags = r
    b = ChainBlock(chain, seq, t0_ns, period_ns, n, source, tractor)
    if chain == "pins":
        b.supply_v = extra if extra else _NAN
    elif chain == "links":
        b.excitation_v = extra if extra else _NAN
    fields = _FIELDS_BY_CHAIN[chain]
    channels = b.channels
    flagged = False
    lo = 0
    for slot, f in zip(slots, flags, strict=True):
        ch = fields[slot][0]
        hi = lo + n
        if f is None:
            f = _zero_flags(n)
        else:
            flagged = True
        channels[ch] = ChannelData(ch, "", "", _NAN, _NAN, _NO_COUNTS, every[lo:hi], f)
        lo = hi
    b.flagged = flagged
    return b


def block_to_msg(b: ChainBlock) -> Message:
    """A chain block as its chain's message (the reference codec)."""
    cls = schemas.CHAIN_TYPES[b.chain]
    m = cls()
    h = m.header  # type: ignore[attr-defined]
    h.tractor, h.seq, h.t0_ns, h.period_ns, h.n_samples, h.source = (
        b.tractor,
        b.seq,
        b.t0_ns,
        b.period_ns,
        b.n,
        b.source,
    )
    if b.chain == "gnss":
        g = b.gnss or GnssData()
        m.time_utc_ns, m.lat_deg, m.lon_deg, m.alt_m = g.time_utc_ns, g.lat_deg, g.lon_deg, g.alt_m  # type: ignore[attr-defined]
        m.fix_quality, m.satellites, m.hdop = g.fix_quality, g.satellites, g.hdop  # type: ignore[attr-defined]
        m.speed_m_s, m.track_deg, m.flag_bits = g.speed_m_s, g.track_deg, g.flags  # type: ignore[attr-defined]
        m.nmea.extend(g.nmea)  # type: ignore[attr-defined]
        return m
    if b.chain == "pins" and b.supply_v == b.supply_v:
        m.supply_v = b.supply_v  # type: ignore[attr-defined]
    if b.chain == "links" and b.excitation_v == b.excitation_v:
        m.excitation_v = b.excitation_v  # type: ignore[attr-defined]
    unflagged = b.flagged is False  # no channel's flags to look through
    for ch, fname in _FIELDS_BY_CHAIN[b.chain]:
        c = b.channels.get(ch)
        if c is None:
            continue
        schemas.fill_channel(
            getattr(m, fname),
            ch,
            c.unit,
            c.raw_unit,
            c.raw_scale,
            c.raw_offset,
            c.counts,
            c.value,
            None if unflagged else c.flags,
        )
    return m


def msg_to_block(chain: str, m: Message, with_raw: bool = True) -> ChainBlock:
    """A chain's message back into a block (values as float64). Without
    ``with_raw``, what the controller takes: each channel's values and flags
    alone (no raw codes, no units or raw calibration: the controller reads
    neither, and on a freshly parsed message each field read costs)."""
    h = m.header  # type: ignore[attr-defined]
    n = h.n_samples
    b = ChainBlock(chain, h.seq, h.t0_ns, h.period_ns, n, h.source, h.tractor)
    if chain == "gnss":
        b.n = 1
        b.gnss = GnssData(
            m.time_utc_ns,  # type: ignore[attr-defined]
            m.lat_deg,  # type: ignore[attr-defined]
            m.lon_deg,  # type: ignore[attr-defined]
            m.alt_m,  # type: ignore[attr-defined]
            m.fix_quality,  # type: ignore[attr-defined]
            m.satellites,  # type: ignore[attr-defined]
            m.hdop,  # type: ignore[attr-defined]
            m.speed_m_s,  # type: ignore[attr-defined]
            m.track_deg,  # type: ignore[attr-defined]
            m.flag_bits,  # type: ignore[attr-defined]
            list(m.nmea),  # type: ignore[attr-defined]
        )
        return b
    if chain == "pins":
        b.supply_v = m.supply_v if m.supply_v else _NAN  # type: ignore[attr-defined]
    elif chain == "links":
        b.excitation_v = m.excitation_v if m.excitation_v else _NAN  # type: ignore[attr-defined]
    if not with_raw:
        return _values_block(b, chain, m, n)
    # every channel's values in one array (and its flag words in another), each channel a slice of its own
    present, every = _present(chain, m, n)
    every_flags = np.zeros(every.size, dtype=np.uint32)
    flagged = False
    channels = b.channels
    lo = 0
    for ch, c, fname in present:
        hi = lo + n
        flags = every_flags[lo:hi]
        if c.flag_index:
            flagged = True
            idx, bits = _flag_lists(chain, ch, c)
            ok = idx < n
            flags[idx[ok]] = bits[ok]
        if with_raw:
            counts = np.array(c.raw_counts, dtype=np.int64)
            if counts.size != n:
                raise schemas.DecodeError(f"{chain}.{fname}: {counts.size} raw readings for {n} samples")
        else:
            counts = _NO_COUNTS
        channels[ch] = ChannelData(ch, c.unit, c.raw_unit, c.raw_scale, c.raw_offset, counts, every[lo:hi], flags)
        lo = hi
    b.flagged = flagged
    return b


def _values_block(b: ChainBlock, chain: str, m: Message, n: int) -> ChainBlock:
    """``msg_to_block`` without ``with_raw``: values (one array, a slice per
    channel) and flags (an unflagged channel shares one read-only zero array)."""
    present, every = _present(chain, m, n)
    flagged = False
    channels = b.channels
    lo = 0
    for ch, c, _fname in present:
        hi = lo + n
        if c.flag_index:
            flagged = True
            flags = np.zeros(n, dtype=np.uint32)
            idx, bits = _flag_lists(chain, ch, c)
            ok = idx < n
            flags[idx[ok]] = bits[ok]
        else:
            flags = _zero_flags(n)  # n is a checked length here: the channel's values came in n
        channels[ch] = ChannelData(ch, "", "", _NAN, _NAN, _NO_COUNTS, every[lo:hi], flags)
        lo = hi
    b.flagged = flagged
    return b


def _present(chain: str, m: Message, n: int) -> tuple[list[tuple[str, Any, str]], np.ndarray]:
    """The channels a chain's message holds, (channel, its message, field),
    and all their values in one float64 array, channel after channel."""
    present = []
    values: list[float] = []
    has = m.HasField
    for ch, fname in _FIELDS_BY_CHAIN[chain]:
        if has(fname):
            c = getattr(m, fname)
            v = c.value[:]  # a list in one call: the quickest way out of the repeated field
            if len(v) != n:
                raise schemas.DecodeError(f"{chain}.{fname}: {len(v)} values for {n} samples")
            values += v
            present.append((ch, c, fname))
    return present, np.array(values, dtype=np.float64)


def _flag_lists(chain: str, ch: str, c: Any) -> tuple[np.ndarray, np.ndarray]:
    """A channel's sparse flags (sample indices, flag words), one word per index."""
    idx = np.array(c.flag_index, dtype=np.int64)
    bits = np.array(c.flag_bits, dtype=np.uint32)
    if bits.size != idx.size:
        raise schemas.DecodeError(f"{chain}.{ch}: {idx.size} flagged samples with {bits.size} flag words")
    return idx, bits


@functools.lru_cache(maxsize=64)
def _zero_flags(n: int) -> np.ndarray:
    z = np.zeros(n, dtype=np.uint32)
    z.flags.writeable = False  # shared by every unflagged channel of n samples
    return z


def command_to_msg(c: CommandOut, tractor: str, seq: int) -> pb.ValveCommand:
    return pb.ValveCommand(
        tractor=tractor,
        seq=seq,
        t_ns=c.t_ns,
        command_v=c.command_v,
        active=c.active,
        holding=c.holding,
        correcting=c.correcting,
        depth_mm=_f(c.depth_mm),
        set_depth_mm=c.set_depth_mm,
        work_mode=c.work_mode,
        band_lo_mm=c.band_lo_mm,
        band_hi_mm=c.band_hi_mm,
        feedforward_mm=_f(c.feedforward_mm),
        input_t_ns=c.t_ns,
    )


def derived_to_msg(d: DerivedOut, tractor: str, seq: int) -> pb.DerivedState:
    v = d.values
    m = pb.DerivedState(
        tractor=tractor,
        seq=seq,
        t_ns=d.t_ns,
        fx_kn=_f(v["fx_kn"]),
        fy_kn=_f(v["fy_kn"]),
        dzf_kn=_f(v["dzf_kn"]),
        dzr_kn=_f(v["dzr_kn"]),
        pitch_deg=_f(v["pitch_deg"]),
        sinkage_mm=_f(v["sinkage_mm"]),
        aid_mm=_f(v["aid_corr_mm"]),
        iid_mm=_f(v["iid_pred_mm"]),
        depth_mm=_f(v["depth_mm"]),
        slip_front=_f(v["slip_front"]),
        slip_rear=_f(v["slip_rear"]),
        dbp_kw=_f(v["dbp_kw"]),
        pde=_f(v["pde"]),
        fuel_l_h=_f(v["fuel_l_h"]),
        work_rate_ha_h=_f(v["work_rate_ha_h"]),
        fuel_l_ha=_f(v["fuel_l_ha"]),
        speed_m_s=_f(v["speed_m_s"]),
        alpha_deg=_f(v["alpha_deg"]),
        work_mode=d.work_mode,
        set_depth_mm=d.set_depth_mm,
        enabled=d.enabled,
        lowered=d.lowered,
        engine_kw=_f(v.get("engine_kw", float("nan"))),
        pde_engine=bool(v.get("pde_engine", 0.0)),
        depth_std_mm=_f(v.get("depth_std_mm", float("nan"))),
        no_depth_wheel=bool(v.get("no_depth_wheel", 0.0)),
    )
    m.active_faults.extend(d.active_faults)
    m.advice.extend(d.advice)
    return m


def event_to_msg(e: EventOut, tractor: str, seq: int) -> pb.Event:
    return pb.Event(
        tractor=tractor,
        seq=seq,
        t_ns=e.t_ns,
        kind=EVENT_KINDS[e.kind],
        channel=e.channel,
        flag_bits=e.flag_bits,
        work_mode=e.work_mode,
        set_depth_mm=_f(e.set_depth_mm),
        enabled=e.enabled,
        pass_id=e.pass_id,
        text=e.text,
    )


def _f(x: float) -> float:
    """NaN travels as NaN in a float field; keep it (readers check isfinite)."""
    return float(x)


# --- CAN ---------------------------------------------------------------------------


def j1939_decoder(sources: frozenset[int] | None = None) -> J1939Decoder:
    """A decoder for tlog's DBC (``schemas/can/j1939_tractor.dbc``); cantools is imported now."""
    import cantools

    return J1939Decoder(cantools.database.load_file(schemas.j1939_dbc_path()), sources)


def frame_msg(t_ns: int, can_id: int, extended: bool, data: bytes, origin: str) -> pb.CanFrame:
    """A raw CAN frame, its J1939 identifier split out when it is a 29-bit one."""
    m = pb.CanFrame(t_ns=t_ns, can_id=can_id, extended=extended, data=bytes(data), origin=origin)
    if extended:
        j = parse_id(can_id)
        m.priority, m.pgn, m.source_address, m.destination_address = j.priority, j.pgn, j.source, j.destination
    return m


def decoded_msg(d: Any) -> pb.J1939Message:
    """A decoded J1939 parameter group (``processing.j1939``'s decode result)."""
    m = pb.J1939Message(t_ns=d.t_ns, pgn=d.id.pgn, name=d.name, source_address=d.id.source, priority=d.id.priority)
    for s in d.signals.values():
        m.signals.add(name=s.name, value=s.value, raw=s.raw, unit=s.unit, flag_bits=s.flags)
    return m


def engine_signals(m: pb.J1939Message) -> tuple[float, float]:
    """(engine speed rpm, actual percent torque) of a decoded EEC1 group, NaN
    where a signal is absent or flagged (not used)."""
    sig = {s.name: s.value if not s.flag_bits else math.nan for s in m.signals}
    return sig.get("EngSpeed", math.nan), sig.get("ActualEngPercentTorque", math.nan)


def can_keys(tractor: str) -> tuple[str, str]:
    """(raw frames key, decoded prefix) of a tractor's CAN traffic."""
    return f"tlog/{tractor}/can/frames", f"tlog/{tractor}/can/"
