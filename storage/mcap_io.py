"""MCAP files of tlog messages: a fast chunked writer that embeds the schemas
and bounds what is only in memory, and readers that decode with only what the
file carries. One module past 400 lines on purpose: the writer is one class
whose chunk packing, message indexes, summary section and flush/fsync rules
together make one valid file, and the readers beside it are the few lines
that read back exactly what it writes.

Why tlog writes its own chunks instead of calling ``mcap.writer.Writer``:
that writer builds each message record through a dataclass and a byte
builder (about 10 µs a message here), which alone would cap the recorder
below its 100,000 msg/s target. This writer packs each message record with one
precompiled ``struct`` call into the open chunk and writes every other record
(header, schemas, channels, chunk, indexes, summary, footer) with the
``mcap`` package's own record classes, so the file is the format the ``mcap``
reader checks. The tests read every file back with that reader.

A file's chunk indexes (one per chunk written, all needed for its summary
section) are serialized as they are made into an unlinked temporary file
beside the recording and copied into the summary when the file is finished,
so a day in one file does not grow the recorder's memory (about 1 KiB a chunk
as objects, two chunks a second).

What is in memory, and for how long: messages go into the open chunk; the
chunk is compressed (zstd) and written with its message indexes when it
reaches ``chunk_size`` bytes or when its oldest message is
``flush_interval_ns`` old (``tick`` checks the latter when no message comes),
and the file is ``fdatasync``-ed at most every ``flush_interval_ns`` too.
(Compressing in a thread of its own was tried: on two cores the GIL hand-overs
cost more than the compression they moved.) With the default half second each, a message
received more than a second ago is on the disk, in a complete chunk with its
CRC, which ``recover`` keeps.
"""

from __future__ import annotations

import json
import os
import struct
import tempfile
import zlib
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from types import TracebackType
from typing import IO, Any, Protocol

import zstandard
from mcap.data_stream import RecordBuilder
from mcap.decoder import DecoderFactory as _DecoderFactory
from mcap.opcode import Opcode
from mcap.reader import make_reader
from mcap.records import (
    Attachment,
    AttachmentIndex,
    Channel,
    ChunkIndex,
    DataEnd,
    Footer,
    Header,
    Metadata,
    MetadataIndex,
    Schema,
    Statistics,
    SummaryOffset,
)

PROFILE = "tlog"
MAGIC = b"\x89MCAP0\r\n"
CONFIG_ATTACHMENT = "tlog-config.toml"
CONFIG_JSON_ATTACHMENT = "tlog-config.json"
#: metadata record names tlog writes
META_RECORDING = "tlog.recording"
META_ACCOUNTING = "tlog.accounting"

_MSG = struct.Struct("<BQHIQQ")  # opcode, record length, channel id, sequence, log time, publish time
_MSG_OVERHEAD = _MSG.size  # 31 bytes before the payload
_CHUNK_HEAD = struct.Struct("<BQQQQI")  # opcode, length, start, end, uncompressed size, crc


#: a message type's schema as MCAP embeds it, (encoding, data), or None; storage
#: does not import the schemas package: its writer is handed ``schemas.schema_for``
SchemaFor = Callable[[str], "tuple[str, bytes] | None"]


class MessageSink(Protocol):
    """Where the recorder puts messages (one file, or a series of split files)."""

    def write(
        self, topic: str, type_name: str, data: bytes, log_time_ns: int, publish_time_ns: int, sequence: int = 0
    ) -> None: ...

    def tick(self, now_ns: int) -> None:
        """Called when no message came for a while: flush what is too old."""
        ...

    def close(self) -> None: ...


@dataclass
class _ChannelInfo:
    cid: int
    topic: str
    type_name: str
    count: int = 0


class _File:
    """The output file and its write offset."""

    def __init__(self, fh: IO[bytes]) -> None:
        self.fh = fh
        self.offset = 0

    def write(self, data: bytes) -> None:
        self.fh.write(data)
        self.offset += len(data)


class McapWriter:
    """Writes tlog messages to one MCAP file; a context manager that always
    finishes the file (summary and footer), even when the body raises.

    ``after_chunk(bytes_on_disk)`` runs after every chunk written (the
    recorder's free-space guard; in the file thread); ``fsync`` makes each
    flush durable. A write error (a full disk) is raised by the next call."""

    def __init__(
        self,
        path: str | os.PathLike[str],
        chunk_size: int = 1 << 20,
        flush_interval_ns: int = 500_000_000,
        compression: str = "zstd",
        level: int = 3,
        fsync: bool = True,
        library: str = "tlog",
        after_chunk: Callable[[int], None] | None = None,
        schema_for: SchemaFor | None = None,
        exclusive: bool = False,
    ) -> None:
        """``exclusive``: FileExistsError where ``path`` exists (never overwrite it)."""
        if compression not in ("zstd", ""):
            raise ValueError(f"compression {compression!r}: use 'zstd' or ''")
        self.path = os.fspath(path)
        self.chunk_size = chunk_size
        self.flush_interval_ns = flush_interval_ns
        self.compression = compression
        self.fsync = fsync
        self.after_chunk = after_chunk
        self.schema_for = schema_for
        self._zstd = zstandard.ZstdCompressor(level=level) if compression == "zstd" else None
        self._fh: IO[bytes] = open(self.path, "xb" if exclusive else "wb")  # noqa: SIM115 - closed in close()
        self._file = _File(self._fh)
        self._schemas: dict[str, Schema] = {}
        self._channels: dict[str, _ChannelInfo] = {}
        # topic -> (channel id, the open chunk's (log time, offset) pairs, flattened)
        self._cids: dict[str, tuple[int, list[int]]] = {}
        self._channel_records: list[Channel] = []
        # the chunk indexes, serialized, in an unlinked file of their own (nothing left behind on a kill)
        self._chunk_index_file: IO[bytes] = tempfile.TemporaryFile(  # noqa: SIM115 - closed in close()
            dir=os.path.dirname(os.path.abspath(self.path))
        )
        self._chunk_index_count = 0
        self._attachment_indexes: list[AttachmentIndex] = []
        self._metadata_indexes: list[MetadataIndex] = []
        # the open chunk's record bytes
        self._parts: list[bytes] = []
        self._chunk_bytes = 0
        self._chunk_opened_ns = 0
        self._last_sync_ns: int | None = None
        self._unsynced = False
        self.messages = 0
        self.chunks = 0
        self.start_ns: int | None = None
        self.end_ns = 0
        self.closed = False
        self._record(MAGIC)
        self._record(Header(profile=PROFILE, library=library))

    # -- records ------------------------------------------------------------

    def _record(self, rec: Any, index: Callable[[int, int], None] | None = None) -> None:
        """Queue one record outside a chunk; ``index(offset, length)`` runs once it is placed."""
        if isinstance(rec, bytes):
            data = rec
        else:
            rb = RecordBuilder()
            rec.write(rb)
            data = rb.end()  # type: ignore[no-untyped-call]
        f = self._file
        off = f.offset
        f.write(data)
        if index is not None:
            index(off, len(data))

    def channel(
        self,
        topic: str,
        type_name: str,
        metadata: dict[str, str] | None = None,
        schema: tuple[str, bytes] | None = None,
        message_encoding: str | None = None,
    ) -> int:
        """The channel id for a topic (key expression), registering it (and its
        schema) on first use. Both go to the file before any of its messages.
        A type gets the schema ``schema_for`` gives it (tlog's messages: their
        FileDescriptorSet, ``schemas.schema_for``); ``schema`` = (encoding, data)
        keeps another (a recovered file's own); otherwise none. The messages'
        encoding is ``message_encoding``, else json under a JSON Schema and
        protobuf otherwise."""
        ch = self._channels.get(topic)
        if ch is not None:
            return ch.cid
        sc = self._schemas.get(type_name)
        if sc is None:
            if schema is None and self.schema_for is None:
                # a writer that cannot embed a schema would make channels no reader decodes: say so
                raise ValueError(
                    f"{self.path}: no schema for {type_name!r}: give the writer schema_for "
                    "(schemas.schema_for, or WriterOptions(schema_for=...)) or the channel its schema"
                )
            found = schema if schema is not None else self.schema_for(type_name) if self.schema_for else None
            enc, data = found if found is not None else ("", b"")
            sc = Schema(id=len(self._schemas) + 1, data=data, encoding=enc, name=type_name)
            self._schemas[type_name] = sc
            self._record(sc)
        cid = len(self._channels) + 1
        if message_encoding is None:
            message_encoding = "json" if sc.encoding == "jsonschema" else "protobuf"
        rec = Channel(
            id=cid,
            topic=topic,
            message_encoding=message_encoding,
            metadata=metadata or {},
            schema_id=sc.id,
        )
        self._channel_records.append(rec)
        self._channels[topic] = _ChannelInfo(cid, topic, type_name)
        self._record(rec)
        self._cids[topic] = (cid, [])
        return cid

    def write(
        self, topic: str, type_name: str, data: bytes, log_time_ns: int, publish_time_ns: int, sequence: int = 0
    ) -> None:
        """Add one serialized message: log time = receipt, publish time = sample time."""
        ch = self._cids.get(topic)
        if ch is None:
            self.channel(topic, type_name)
            ch = self._cids[topic]
        cid, idx = ch
        if not self._parts:
            self._chunk_opened_ns = log_time_ns
        idx.append(log_time_ns)
        idx.append(self._chunk_bytes)
        self._parts.append(_MSG.pack(5, 22 + len(data), cid, sequence & 0xFFFFFFFF, log_time_ns, publish_time_ns))
        self._parts.append(data)
        self._chunk_bytes += _MSG_OVERHEAD + len(data)
        if self._chunk_bytes >= self.chunk_size or log_time_ns - self._chunk_opened_ns >= self.flush_interval_ns:
            self.flush(log_time_ns)

    def tick(self, now_ns: int) -> None:
        """Write the open chunk if its oldest message is ``flush_interval_ns`` old."""
        if self._parts and now_ns - self._chunk_opened_ns >= self.flush_interval_ns:
            self.flush(now_ns)
        elif (
            self._unsynced and self._last_sync_ns is not None and now_ns - self._last_sync_ns >= self.flush_interval_ns
        ):
            self._sync(now_ns)

    def log_time_range(self) -> tuple[int | None, int | None]:
        """(first, last) log time of the messages in the file, the open chunk's included."""
        lo, hi = self.start_ns, (self.end_ns if self.start_ns is not None else None)
        for _cid, lst in self._cids.values():
            if lst:
                times = lst[0::2]
                a, b = min(times), max(times)
                lo = a if lo is None or a < lo else lo
                hi = b if hi is None or b > hi else hi
        return lo, hi

    @property
    def messages_in_file(self) -> int:
        """Messages written or waiting in the open chunk."""
        return self.messages + len(self._parts) // 2

    @property
    def bytes_written(self) -> int:
        """Bytes in the file so far plus the open chunk's (uncompressed)."""
        return self._file.offset + self._chunk_bytes

    def flush(self, now_ns: int | None = None) -> None:
        """Compress and write the open chunk and its message indexes; sync the
        file if the last sync is ``flush_interval_ns`` old."""
        if self._parts:
            self._write_chunk()
        self._unsynced = True
        t = now_ns if now_ns is not None else self.end_ns
        if self._last_sync_ns is None or t - self._last_sync_ns >= self.flush_interval_ns:
            self._sync(t)

    def _sync(self, t: int) -> None:
        self._fh.flush()
        if self.fsync:
            os.fdatasync(self._fh.fileno())
        self._last_sync_ns = t
        self._unsynced = False

    def _write_chunk(self) -> None:
        parts = self._parts
        self._parts, self._chunk_bytes = [], 0
        index: dict[int, list[int]] = {}
        start = end = -1
        for topic, (cid, lst) in self._cids.items():
            if not lst:
                continue
            index[cid] = lst[:]
            lst.clear()
            times = index[cid][0::2]
            lo, hi = min(times), max(times)
            start = lo if start < 0 or lo < start else start
            end = hi if hi > end else end
            self._channels[topic].count += len(times)
            self.messages += len(times)
        if self.start_ns is None or start < self.start_ns:
            self.start_ns = start
        if end > self.end_ns:
            self.end_ns = end
        self.chunks += 1
        comp, f = self.compression.encode(), self._file
        body = b"".join(parts)
        packed = self._zstd.compress(body) if self._zstd is not None else body
        length = 8 + 8 + 8 + 4 + 4 + len(comp) + 8 + len(packed)
        chunk_start = f.offset
        f.write(
            _CHUNK_HEAD.pack(Opcode.CHUNK, length, start, end, len(body), zlib.crc32(body))
            + struct.pack("<I", len(comp))
            + comp
            + struct.pack("<Q", len(packed))
        )
        f.write(packed)
        chunk_length = f.offset - chunk_start
        index_start = f.offset
        offsets: dict[int, int] = {}
        for cid, flat in index.items():
            offsets[cid] = f.offset
            k = len(flat)  # (log time, offset) pairs, flattened
            f.write(struct.pack(f"<BQHI{k}Q", Opcode.MESSAGE_INDEX, 6 + 8 * k, cid, 8 * k, *flat))
        rb = RecordBuilder()
        ChunkIndex(
            message_start_time=start,
            message_end_time=end,
            chunk_start_offset=chunk_start,
            chunk_length=chunk_length,
            message_index_offsets=offsets,
            message_index_length=f.offset - index_start,
            compression=self.compression,
            compressed_size=len(packed),
            uncompressed_size=len(body),
        ).write(rb)
        self._chunk_index_file.write(rb.end())  # type: ignore[no-untyped-call]
        self._chunk_index_count += 1
        if self.after_chunk is not None:
            self.after_chunk(f.offset)

    def attach(self, name: str, media_type: str, data: bytes, time_ns: int) -> None:
        """Attach a file (the configuration, for one)."""

        def index(offset: int, length: int) -> None:
            self._attachment_indexes.append(
                AttachmentIndex(
                    offset=offset,
                    length=length,
                    log_time=time_ns,
                    create_time=time_ns,
                    data_size=len(data),
                    name=name,
                    media_type=media_type,
                )
            )

        self._record(
            Attachment(create_time=time_ns, log_time=time_ns, name=name, media_type=media_type, data=data), index
        )

    def metadata(self, name: str, values: dict[str, str]) -> None:
        """Add a metadata record (string to string)."""

        def index(offset: int, length: int) -> None:
            self._metadata_indexes.append(MetadataIndex(offset=offset, length=length, name=name))

        self._record(Metadata(name=name, metadata=dict(values)), index)

    def close(self) -> None:
        """Finish the file: last chunk, summary, indexes, footer; sync it."""
        if self.closed:
            return
        self.closed = True
        try:
            if self._parts:
                self._write_chunk()
            self._write_summary()
            self._fh.flush()
            if self.fsync:
                os.fsync(self._fh.fileno())
        finally:
            self._fh.close()
            self._chunk_index_file.close()

    def _write_summary(self) -> None:
        """Data end, summary, footer. The summary goes out in pieces, its CRC
        taken as it goes: the chunk indexes are copied from their file, never
        all in memory."""
        f = self._file

        def put(rec: Any) -> None:
            rb = RecordBuilder()
            rec.write(rb)
            f.write(rb.end())  # type: ignore[no-untyped-call]

        put(DataEnd(data_section_crc=0))
        summary_start = f.offset
        groups: list[SummaryOffset] = []
        crc = 0

        def out(data: bytes) -> None:
            nonlocal crc
            crc = zlib.crc32(data, crc)
            f.write(data)

        def group(opcode: int, records: list[Any]) -> None:
            if not records:
                return
            rb = RecordBuilder()
            for r in records:
                r.write(rb)
            start = f.offset
            out(rb.end())  # type: ignore[no-untyped-call]
            groups.append(SummaryOffset(opcode, start, f.offset - start))

        group(Opcode.SCHEMA, list(self._schemas.values()))
        group(Opcode.CHANNEL, self._channel_records)
        group(
            Opcode.STATISTICS,
            [
                Statistics(
                    attachment_count=len(self._attachment_indexes),
                    channel_count=len(self._channels),
                    channel_message_counts={c.cid: c.count for c in self._channels.values()},
                    chunk_count=self._chunk_index_count,
                    message_count=self.messages,
                    message_end_time=self.end_ns,
                    message_start_time=self.start_ns or 0,
                    metadata_count=len(self._metadata_indexes),
                    schema_count=len(self._schemas),
                )
            ],
        )
        if self._chunk_index_count:
            cif = self._chunk_index_file
            cif.flush()
            cif.seek(0)
            start = f.offset
            while piece := cif.read(1 << 20):
                out(piece)
            groups.append(SummaryOffset(Opcode.CHUNK_INDEX, start, f.offset - start))
        group(Opcode.ATTACHMENT_INDEX, self._attachment_indexes)
        group(Opcode.METADATA_INDEX, self._metadata_indexes)
        offsets_start = f.offset
        rb = RecordBuilder()
        for g in groups:
            g.write(rb)
        out(rb.end())  # type: ignore[no-untyped-call]
        crc = zlib.crc32(struct.pack("<BQQQ", Opcode.FOOTER, 8 + 8 + 4, summary_start, offsets_start), crc)
        put(Footer(summary_start=summary_start, summary_offset_start=offsets_start, summary_crc=crc))
        f.write(MAGIC)

    def __enter__(self) -> McapWriter:
        return self

    def __exit__(self, et: type[BaseException] | None, ev: BaseException | None, tb: TracebackType | None) -> None:
        self.close()


@dataclass(frozen=True)
class RecordedMessage:
    """One message as read back."""

    topic: str
    schema_name: str
    log_time_ns: int
    publish_time_ns: int
    data: bytes
    sequence: int = 0


def read_messages(path: str | os.PathLike[str]) -> Iterator[RecordedMessage]:
    """Every message of a finished file in log-time order, undecoded."""
    with open(path, "rb") as fh:
        reader = make_reader(fh)
        for schema, channel, message in reader.iter_messages(log_time_order=True):
            yield RecordedMessage(
                channel.topic,
                schema.name if schema else "",
                message.log_time,
                message.publish_time,
                message.data,
                message.sequence,
            )


class _JsonDecoders(_DecoderFactory):
    """Decodes JSON channels (Foxglove's well-known schemas tlog writes) to dicts."""

    def decoder_for(self, message_encoding: str, schema: Schema | None) -> Callable[[bytes], Any] | None:
        return json.loads if message_encoding == "json" else None


def read_decoded(path: str | os.PathLike[str]) -> Iterator[tuple[str, int, Any]]:
    """(topic, log_time_ns, message) decoded only from the schemas in the file
    (a JSON channel's messages as dicts)."""
    from mcap_protobuf.decoder import DecoderFactory

    with open(path, "rb") as fh:
        reader = make_reader(fh, decoder_factories=[DecoderFactory(), _JsonDecoders()])
        for _schema, channel, message, decoded in reader.iter_decoded_messages(log_time_order=True):
            yield channel.topic, message.log_time, decoded


def read_attachment(path: str | os.PathLike[str], name: str) -> bytes | None:
    """The data of a named attachment, or None."""
    with open(path, "rb") as fh:
        reader = make_reader(fh)
        for att in reader.iter_attachments():
            if att.name == name:
                return bytes(att.data)
    return None


def read_metadata(path: str | os.PathLike[str]) -> dict[str, dict[str, str]]:
    """Every metadata record of a finished file by name (a later one wins)."""
    out: dict[str, dict[str, str]] = {}
    with open(path, "rb") as fh:
        for m in make_reader(fh).iter_metadata():
            out[m.name] = dict(m.metadata)
    return out


@dataclass
class WriterOptions:
    """How each file of a recording is written."""

    chunk_size: int = 1 << 20
    flush_interval_ns: int = 500_000_000
    #: zstd level 1: a third less CPU than 3 for 7 % more bytes (benchmarks/recorder.py)
    level: int = 1
    fsync: bool = True
    #: the schemas to embed (``schemas.schema_for`` for tlog's messages)
    schema_for: SchemaFor | None = None
