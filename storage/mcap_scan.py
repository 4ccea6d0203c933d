"""Reading MCAP files record by record, leniently: what a file cut off
mid-write (a power cut, ``kill -9``) still holds, its recovery into a
complete file, and ``tlog info``'s description of a file. One module past 400
lines on purpose: recovery and the description of an unfinished file are
the scanner's own record walk, not separate readers; they share its rules
for what counts as a whole chunk.

The scanner reads the data section in order. Schemas, channels, attachments
and metadata are taken as they come; a chunk is kept when it is whole and its
CRC matches; a damaged chunk whose length is intact is skipped and counted;
the first record that is cut off, or whose length cannot be right, ends the
scan (everything after it is reported as lost bytes).
"""

from __future__ import annotations

import mmap
import os
import struct
import zlib
from collections.abc import Callable, Generator, Iterator
from dataclasses import dataclass, field
from io import BytesIO
from typing import Any

import zstandard
from mcap.data_stream import ReadDataStream
from mcap.opcode import Opcode
from mcap.reader import make_reader
from mcap.records import Attachment, Channel, Metadata, Schema
from mcap.summary import Summary

from processing.errors import TlogError
from storage.mcap_io import MAGIC, META_ACCOUNTING, McapWriter

_REC = struct.Struct("<BQ")
_MSG_BODY = struct.Struct("<HIQQ")
_CHUNK_FIXED = struct.Struct("<QQQI")


class NotMcapError(TlogError, ValueError):
    """The file is not an MCAP file at all."""


@dataclass(frozen=True)
class ScannedMessage:
    channel_id: int
    sequence: int
    log_time_ns: int
    publish_time_ns: int
    data: bytes


@dataclass
class ScanReport:
    """What a scan found, and what it could not read."""

    path: str
    size_bytes: int = 0
    chunks: int = 0
    messages: int = 0
    damaged_chunks: list[str] = field(default_factory=list)
    lost_bytes: int = 0
    stopped: str = ""
    finalised: bool = False
    schemas: dict[int, Schema] = field(default_factory=dict)
    channels: dict[int, Channel] = field(default_factory=dict)
    attachments: list[Attachment] = field(default_factory=list)
    metadata: list[Metadata] = field(default_factory=list)
    profile: str = ""
    library: str = ""
    #: first and last log time of the messages read (from the chunks' headers)
    start_ns: int | None = None
    end_ns: int | None = None
    #: bytes of the file read so far
    offset: int = 0

    def saw(self, start_ns: int, end_ns: int) -> None:
        if self.start_ns is None or start_ns < self.start_ns:
            self.start_ns = start_ns
        if self.end_ns is None or end_ns > self.end_ns:
            self.end_ns = end_ns


def _body(rec_type: Any, body: bytes) -> Any:
    return rec_type.read(ReadDataStream(BytesIO(body)))


def scan(path: str | os.PathLike[str], report: ScanReport | None = None) -> Generator[ScannedMessage, None, None]:
    """Every message that can be read, in file order; ``report`` is filled in
    as the scan goes (complete once the iterator is exhausted)."""
    return _scan(path, report, None)


#: (channel id, sequence, log time ns, publish time ns, data) of a message
RawMessage = tuple[int, int, int, int, bytes]


def scan_raw(
    path: str | os.PathLike[str], report: ScanReport, keep: Callable[[Channel], bool]
) -> Generator[RawMessage, None, None]:
    """As :func:`scan`, as tuples, and only the messages of channels ``keep``
    accepts (asked once per channel): what a reader that wants a few topics of
    a long file needs, at a fraction of the cost."""
    return _scan(path, report, keep)


def read_summary(path: str | os.PathLike[str]) -> Summary | None:
    """A finished file's summary (schemas, channels, chunk indexes), or None (no summary: unfinished or cut off)."""
    with open(os.fspath(path), "rb") as fh:
        try:
            return make_reader(fh).get_summary()
        except Exception:
            return None


def read_range(
    path: str | os.PathLike[str],
    keep: Callable[[Channel], bool],
    start_ns: int,
    end_ns: int,
    summary: Summary | None = None,
) -> list[RawMessage] | None:
    """The messages of the channels ``keep`` accepts with log times in
    [start_ns, end_ns], in log-time order, through a finished file's chunk
    index: only the chunks overlapping the range are read and decompressed
    (a pass's minutes out of an hour's file). None when the file has no
    summary to index it (still being written, or cut off: :func:`scan_raw`
    reads those); a damaged chunk in the range raises :class:`NotMcapError`.
    ``summary``: the file's, from :func:`read_summary`, when the caller keeps it."""
    p = os.fspath(path)
    if summary is None:
        summary = read_summary(p)
    if summary is None or not summary.chunk_indexes:
        return None
    with open(p, "rb") as fh:
        rep = ScanReport(p, schemas=dict(summary.schemas), channels=dict(summary.channels), finalised=True)
        kept: dict[int, bool] = {}
        out: list[RawMessage] = []
        for ci in sorted(summary.chunk_indexes, key=lambda c: c.chunk_start_offset):
            if ci.message_end_time < start_ns or ci.message_start_time > end_ns:
                continue
            fh.seek(ci.chunk_start_offset)
            head = fh.read(_REC.size)
            op, length = _REC.unpack(head) if len(head) == _REC.size else (0, 0)
            body = fh.read(length) if op == Opcode.CHUNK else b""
            msgs = _chunk_raw(body, rep, keep, kept) if len(body) == length and body else None
            if msgs is None:
                raise NotMcapError(f"{p}: the chunk at byte {ci.chunk_start_offset} cannot be read ({rep.stopped})")
            out.extend(m for m in msgs if start_ns <= m[2] <= end_ns)
    out.sort(key=lambda m: m[2])
    return out


def _scan(
    path: str | os.PathLike[str], report: ScanReport | None, keep: Callable[[Channel], bool] | None
) -> Generator[Any, None, None]:
    p = os.fspath(path)
    rep = report if report is not None else ScanReport(p)
    rep.path = p
    with open(p, "rb") as fh:
        size = os.fstat(fh.fileno()).st_size
        rep.size_bytes = size
        if size < len(MAGIC) or fh.read(len(MAGIC)) != MAGIC:
            raise NotMcapError(f"{p}: not an MCAP file (no MCAP magic at the start)")
        if size == len(MAGIC):
            rep.stopped = "the file ends after its magic"
            return
        with mmap.mmap(fh.fileno(), 0, access=mmap.ACCESS_READ) as mm:
            rep.finalised = size >= 2 * len(MAGIC) + 9 and mm[size - len(MAGIC) :] == MAGIC
            yield from _scan_data(mm, size, rep, keep)


def _scan_data(
    mm: mmap.mmap, size: int, rep: ScanReport, keep: Callable[[Channel], bool] | None
) -> Iterator[Any]:
    pos = len(MAGIC)
    kept: dict[int, bool] = {}
    while True:
        if pos + 9 > size:
            rep.lost_bytes = size - pos
            rep.stopped = f"cut off at byte {pos}" if pos < size else "the file ends without a summary"
            rep.finalised = False
            return
        op, length = _REC.unpack_from(mm, pos)
        if pos + 9 + length > size:
            rep.lost_bytes = size - pos
            rep.stopped = f"record at byte {pos} cut off ({size - pos - 9} of {length} bytes)"
            rep.finalised = False
            return
        body = mm[pos + 9 : pos + 9 + length]
        start = pos
        pos += 9 + length
        rep.offset = pos
        try:
            if op == Opcode.CHUNK:
                msgs = _chunk(body, rep) if keep is None else _chunk_raw(body, rep, keep, kept)
                if msgs is None:
                    rep.damaged_chunks.append(f"chunk at byte {start}: {rep.stopped}")
                    rep.stopped = ""
                    continue
                rep.chunks += 1
                rep.messages += len(msgs)
                yield from msgs
            elif op == Opcode.MESSAGE:
                rep.messages += 1
                m = _message(body, 0)
                rep.saw(m.log_time_ns, m.log_time_ns)
                if keep is None:
                    yield m
                elif _kept(m.channel_id, rep, keep, kept):
                    yield (m.channel_id, m.sequence, m.log_time_ns, m.publish_time_ns, m.data)
            elif op == Opcode.SCHEMA:
                s = _body(Schema, body)
                rep.schemas[s.id] = s
            elif op == Opcode.CHANNEL:
                c = _body(Channel, body)
                rep.channels[c.id] = c
            elif op == Opcode.ATTACHMENT:
                rep.attachments.append(_body(Attachment, body))
            elif op == Opcode.METADATA:
                rep.metadata.append(_body(Metadata, body))
            elif op == Opcode.HEADER:
                ds = ReadDataStream(BytesIO(body))
                rep.profile, rep.library = ds.read_prefixed_string(), ds.read_prefixed_string()
            elif op == Opcode.DATA_END:
                return  # the summary repeats what the data section held
            elif op not in (Opcode.MESSAGE_INDEX, 0x00) and not 1 <= op <= 0x0F:
                rep.lost_bytes = size - start
                rep.stopped = f"unknown record 0x{op:02x} at byte {start}: the rest cannot be trusted"
                rep.finalised = False
                return
        except Exception as exc:  # a record that does not parse: stop here, keep what came before
            rep.lost_bytes = size - start
            rep.stopped = f"record 0x{op:02x} at byte {start} does not parse: {exc}"
            rep.finalised = False
            return


def _message(buf: bytes, off: int) -> ScannedMessage:
    cid, seq, lt, pt = _MSG_BODY.unpack_from(buf, off)
    return ScannedMessage(cid, seq, lt, pt, buf[off + 22 :])


def _chunk(body: bytes, rep: ScanReport) -> list[ScannedMessage] | None:
    """A whole chunk's messages, or None (``rep.stopped`` says why)."""
    msgs = _chunk_raw(body, rep, None, {})
    return None if msgs is None else [ScannedMessage(*m) for m in msgs]


def _chunk_bytes(body: bytes, rep: ScanReport) -> bytes | None:
    """A chunk's records, decompressed and checked, or None (``rep.stopped`` says why)."""
    _start, _end, usize, crc = _CHUNK_FIXED.unpack_from(body, 0)
    (clen,) = struct.unpack_from("<I", body, 28)
    comp = body[32 : 32 + clen].decode()
    (rlen,) = struct.unpack_from("<Q", body, 32 + clen)
    data = body[40 + clen : 40 + clen + rlen]
    if len(data) != rlen:
        rep.stopped = "records shorter than their length"
        return None
    try:
        if comp == "zstd":
            raw = zstandard.ZstdDecompressor().decompress(data, max_output_size=usize)
        elif comp == "":
            raw = data
        elif comp == "lz4":
            import lz4.frame  # type: ignore[import-not-found,import-untyped,unused-ignore]

            raw = lz4.frame.decompress(data)
        else:
            rep.stopped = f"unknown compression {comp!r}"
            return None
    except Exception as exc:
        rep.stopped = f"does not decompress: {exc}"
        return None
    if crc and zlib.crc32(raw) != crc:
        rep.stopped = "CRC mismatch"
        return None
    rep.saw(_start, _end)
    return raw


def _kept(cid: int, rep: ScanReport, keep: Callable[[Channel], bool], kept: dict[int, bool]) -> bool:
    k = kept.get(cid)
    if k is None:
        ch = rep.channels.get(cid)
        if ch is None:
            return True  # a message before its channel: the caller reports it
        k = kept[cid] = keep(ch)
    return k


def _chunk_raw(
    body: bytes, rep: ScanReport, keep: Callable[[Channel], bool] | None, kept: dict[int, bool]
) -> list[RawMessage] | None:
    """A chunk's messages (of the channels ``keep`` accepts; all without it) as
    tuples, or None (``rep.stopped`` says why)."""
    raw = _chunk_bytes(body, rep)
    if raw is None:
        return None
    out: list[RawMessage] = []
    pos, n = 0, len(raw)
    unpack_rec, unpack_msg = _REC.unpack_from, _MSG_BODY.unpack_from
    total = 0
    while pos + 9 <= n:
        op, length = unpack_rec(raw, pos)
        b0 = pos + 9
        pos = b0 + length
        if pos > n:
            rep.stopped = "a record inside runs past the chunk"
            return None
        if op == Opcode.MESSAGE:
            total += 1
            cid, seq, lt, pt = unpack_msg(raw, b0)
            if keep is not None:
                k = kept.get(cid)
                if k is None:
                    k = _kept(cid, rep, keep, kept)
                if not k:
                    continue
            out.append((cid, seq, lt, pt, raw[b0 + 22 : pos]))
        elif op == Opcode.SCHEMA:
            s = _body(Schema, raw[b0:pos])
            rep.schemas[s.id] = s
        elif op == Opcode.CHANNEL:
            c = _body(Channel, raw[b0:pos])
            rep.channels[c.id] = c
    rep.messages += total - len(out)  # the ones returned are counted by the caller's loop
    return out


@dataclass
class RecoverResult:
    source: ScanReport
    out_path: str
    kept_messages: int
    skipped_messages: int


def recover(
    src: str | os.PathLike[str],
    dst: str | os.PathLike[str],
    progress: Callable[[int], None] | None = None,
) -> RecoverResult:
    """Write every readable message, schema, channel, attachment and metadata
    record of ``src`` into a new, finished file ``dst``. Messages on a channel
    the file never declared cannot be decoded and are counted, not kept."""
    rep = ScanReport(os.fspath(src))
    kept = skipped = 0
    declared: set[int] = set()
    with McapWriter(dst, fsync=True, library=f"tlog recover ({rep.library or 'unknown writer'})") as w:
        for m in scan(src, rep):
            ch = rep.channels.get(m.channel_id)
            if ch is None:
                skipped += 1
                continue
            if m.channel_id not in declared:
                sc = rep.schemas.get(ch.schema_id)
                w.channel(
                    ch.topic,
                    sc.name if sc else "",
                    dict(ch.metadata),
                    schema=(sc.encoding, sc.data) if sc else ("", b""),
                    message_encoding=ch.message_encoding,
                )
                declared.add(m.channel_id)
            w.write(ch.topic, "", m.data, m.log_time_ns, m.publish_time_ns, m.sequence)
            kept += 1
            if progress is not None and kept % 100_000 == 0:
                progress(kept)
        for a in rep.attachments:
            w.attach(a.name, a.media_type, a.data, a.log_time)
        for md in rep.metadata:
            w.metadata(md.name, dict(md.metadata))
        if not rep.finalised:
            w.metadata("tlog.recovered", {"from": rep.path, "stopped": rep.stopped, "lost_bytes": str(rep.lost_bytes)})
    return RecoverResult(rep, os.fspath(dst), kept, skipped)


@dataclass
class ChannelInfo:
    topic: str
    schema: str
    messages: int
    rate_hz: float
    gaps: int | None = None
    rejected: int | None = None


@dataclass
class FileInfo:
    """What ``tlog info`` shows about one file."""

    path: str
    size_bytes: int
    finalised: bool
    start_ns: int
    end_ns: int
    messages: int
    chunks: int
    channels: list[ChannelInfo]
    metadata: dict[str, dict[str, str]]
    attachments: list[tuple[str, str, int]]
    compression: str = ""
    problem: str = ""
    library: str = ""

    @property
    def duration_s(self) -> float:
        return max(0, self.end_ns - self.start_ns) / 1e9


def describe(path: str | os.PathLike[str]) -> FileInfo:
    """Duration, channels with counts, rates and schemas, metadata, gaps and
    whether the file was finalised: from the summary when there is one,
    otherwise by scanning what the file holds."""
    p = os.fspath(path)
    info = _from_summary(p)
    if info is None:
        info = _from_scan(p)
    acc = info.metadata.get(META_ACCOUNTING, {})
    for c in info.channels:
        a = acc.get(c.topic)
        if a:
            fields = dict(kv.split("=", 1) for kv in a.split(",") if "=" in kv)
            c.gaps = int(fields.get("gaps", 0))
            c.rejected = int(fields.get("rejected", 0))
    return info


def _from_summary(p: str) -> FileInfo | None:
    with open(p, "rb") as fh:
        head = fh.read(len(MAGIC))
        if head != MAGIC:
            raise NotMcapError(f"{p}: not an MCAP file (no MCAP magic at the start)")
        fh.seek(0)
        try:
            reader = make_reader(fh)
            summary = reader.get_summary()
            header = reader.get_header()
        except Exception:
            return None
        if summary is None or summary.statistics is None:
            return None
        st = summary.statistics
        dur = max(0, st.message_end_time - st.message_start_time) / 1e9
        chans = []
        for cid, ch in sorted(summary.channels.items()):
            sc = summary.schemas.get(ch.schema_id)
            n = st.channel_message_counts.get(cid, 0)
            chans.append(ChannelInfo(ch.topic, sc.name if sc else "", n, n / dur if dur > 0 else 0.0))
        meta = {m.name: dict(m.metadata) for m in reader.iter_metadata()}
        atts = [(a.name, a.media_type, a.data_size) for a in summary.attachment_indexes]
        comps = sorted({ci.compression or "none" for ci in summary.chunk_indexes})
        return FileInfo(
            p,
            os.path.getsize(p),
            True,
            st.message_start_time,
            st.message_end_time,
            st.message_count,
            st.chunk_count,
            chans,
            meta,
            atts,
            ",".join(comps),
            library=header.library,
        )


def _from_scan(p: str) -> FileInfo:
    rep = ScanReport(p)
    counts: dict[int, int] = {}
    t0, t1 = None, 0
    for m in scan(p, rep):
        counts[m.channel_id] = counts.get(m.channel_id, 0) + 1
        if t0 is None or m.log_time_ns < t0:
            t0 = m.log_time_ns
        t1 = max(t1, m.log_time_ns)
    start = t0 or 0
    dur = max(0, t1 - start) / 1e9
    chans = []
    for cid, ch in sorted(rep.channels.items()):
        sc = rep.schemas.get(ch.schema_id)
        n = counts.get(cid, 0)
        chans.append(ChannelInfo(ch.topic, sc.name if sc else "", n, n / dur if dur > 0 else 0.0))
    problem = rep.stopped
    if rep.damaged_chunks:
        problem = "; ".join([*rep.damaged_chunks, problem] if problem else rep.damaged_chunks)
    return FileInfo(
        p,
        rep.size_bytes,
        False,
        start,
        t1,
        rep.messages,
        rep.chunks,
        chans,
        {m.name: dict(m.metadata) for m in rep.metadata},
        [(a.name, a.media_type, len(a.data)) for a in rep.attachments],
        problem=problem or "not finalised",
        library=rep.library,
    )
