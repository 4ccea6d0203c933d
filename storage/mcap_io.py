"""MCAP files of tlog messages: a writer that embeds the schemas and the
configuration, and a reader that decodes with only what the file carries."""

from __future__ import annotations

import os
from collections.abc import Iterator
from dataclasses import dataclass
from types import TracebackType
from typing import IO, Any

from mcap.reader import make_reader
from mcap.writer import CompressionType, Writer

import schemas

PROFILE = "tlog"
CONFIG_ATTACHMENT = "tlog-config.toml"


class McapWriter:
    """Writes tlog messages to one MCAP file; a context manager that always
    finishes the file (summary and footer), even when the body raises."""

    def __init__(
        self,
        path: str | os.PathLike[str],
        chunk_size: int = 1 << 20,
        compression: CompressionType = CompressionType.ZSTD,
        library: str = "tlog",
    ) -> None:
        self.path = os.fspath(path)
        self._fh: IO[bytes] = open(self.path, "wb")  # noqa: SIM115 - closed in close()
        self._w = Writer(self._fh, chunk_size=chunk_size, compression=compression)
        self._w.start(profile=PROFILE, library=library)
        self._schema_ids: dict[str, int] = {}
        self._channel_ids: dict[str, int] = {}
        self._seq: dict[int, int] = {}
        self.messages = 0
        self.closed = False

    def channel(self, topic: str, type_name: str, metadata: dict[str, str] | None = None) -> int:
        """The channel id for a topic (key expression), registering it on first use."""
        cid = self._channel_ids.get(topic)
        if cid is not None:
            return cid
        sid = self._schema_ids.get(type_name)
        if sid is None:
            sid = self._w.register_schema(type_name, schemas.ENCODING, schemas.file_descriptor_set())
            self._schema_ids[type_name] = sid
        cid = self._w.register_channel(topic, schemas.ENCODING, sid, metadata or {})
        self._channel_ids[topic] = cid
        return cid

    def write(self, topic: str, type_name: str, data: bytes, log_time_ns: int, publish_time_ns: int) -> None:
        """Write one serialized message: log time = receipt, publish time = sample time."""
        cid = self.channel(topic, type_name)
        seq = self._seq.get(cid, 0)
        self._seq[cid] = seq + 1
        self._w.add_message(cid, log_time_ns, data, publish_time_ns, seq)
        self.messages += 1

    def attach(self, name: str, media_type: str, data: bytes, time_ns: int) -> None:
        """Attach a file (the configuration, for one)."""
        self._w.add_attachment(time_ns, time_ns, name, media_type, data)

    def metadata(self, name: str, values: dict[str, str]) -> None:
        """Add a metadata record (string to string)."""
        self._w.add_metadata(name, values)

    def close(self) -> None:
        """Finish the file: summary, indexes, footer."""
        if self.closed:
            return
        self.closed = True
        try:
            self._w.finish()  # type: ignore[no-untyped-call]
        finally:
            self._fh.close()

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


def read_messages(path: str | os.PathLike[str]) -> Iterator[RecordedMessage]:
    """Every message of a file in log-time order, undecoded."""
    with open(path, "rb") as fh:
        reader = make_reader(fh)
        for schema, channel, message in reader.iter_messages(log_time_order=True):
            yield RecordedMessage(
                channel.topic, schema.name if schema else "", message.log_time, message.publish_time, message.data
            )


def read_decoded(path: str | os.PathLike[str]) -> Iterator[tuple[str, int, Any]]:
    """(topic, log_time_ns, message) decoded only from the schemas in the file."""
    from mcap_protobuf.decoder import DecoderFactory

    with open(path, "rb") as fh:
        reader = make_reader(fh, decoder_factories=[DecoderFactory()])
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
