"""A recording as a series of MCAP files: splitting by size and duration,
file names that sort by time, and the free-space guard.

A split happens between two messages: the message that crosses the limit is
the first of the next file, so the files' union is the unsplit recording,
message for message.
"""

from __future__ import annotations

import os
import shutil
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

from processing.errors import TlogError
from storage.mcap_io import McapWriter, WriterOptions

_NEVER = 1 << 62


def file_stamp(t_ns: int) -> str:
    """UTC time as it goes into a file name: 20261213T203501.250Z (sorts by time)."""
    s, ns = divmod(t_ns, 1_000_000_000)
    return time.strftime("%Y%m%dT%H%M%S", time.gmtime(s)) + f".{ns // 1_000_000:03d}Z"


def free_bytes(path: str | os.PathLike[str]) -> int:
    """Free space for an unprivileged writer on the filesystem holding ``path``."""
    return shutil.disk_usage(path).free


@dataclass
class SplitPolicy:
    """When to start the next file (0 = never)."""

    size_bytes: int = 0
    duration_ns: int = 0


class SplitMcapSink:
    """Writes a recording into ``out_dir`` as ``<prefix>_<UTC start>_<index>.mcap``
    files, never over a file that is there: where the name is taken (a second
    simulated run into the same folder starts at the same simulated time) its
    files are ``<prefix>_<UTC start>_runNN_<index>.mcap``, NN from 02, sorting
    after the first run's. ``on_open(writer, index, t_ns)`` adds each file's attachments and
    metadata; ``on_close(writer)`` its closing metadata. Below ``min_free_bytes``
    of free space (checked after every chunk and before every new file) the
    current file is finished and ``stop_reason`` says why; nothing more is written."""

    def __init__(
        self,
        out_dir: str | os.PathLike[str],
        prefix: str,
        options: WriterOptions | None = None,
        policy: SplitPolicy | None = None,
        min_free_bytes: int = 0,
        on_open: Callable[[McapWriter, int, int], None] | None = None,
        on_close: Callable[[McapWriter], None] | None = None,
        free: Callable[[str], int] = free_bytes,
        first_index: int = 0,
    ) -> None:
        self.out_dir = Path(out_dir)
        self.out_dir.mkdir(parents=True, exist_ok=True)
        self.prefix = prefix
        self.options = options or WriterOptions()
        self.policy = policy or SplitPolicy()
        self.min_free_bytes = min_free_bytes
        self.on_open = on_open
        self.on_close = on_close
        self._free = free
        self.writer: McapWriter | None = None
        self.files: list[Path] = []
        self.stop_reason: str | None = None
        self._file_start_ns = 0
        self._split_at_ns = _NEVER
        self._index = first_index
        #: 1, or the run number its files carry (``_runNN``) where a file of its name was there before
        self._run = 1

    def _space_ok(self) -> bool:
        if self.min_free_bytes <= 0:
            return True
        free = self._free(str(self.out_dir))
        if free < self.min_free_bytes:
            self.stop_reason = (
                f"free space on {self.out_dir} is {free / 2**20:.1f} MiB, below --min-free "
                f"{self.min_free_bytes / 2**20:.1f} MiB: recording stopped, file finished"
            )
            return False
        return True

    def _after_chunk(self, _on_disk: int) -> None:
        if self.stop_reason is None:
            self._space_ok()

    def open(self, t_ns: int) -> McapWriter | None:
        """Start the next file at recording time ``t_ns`` (None when out of space)."""
        if self.writer is not None:
            self._finish()
        if self.stop_reason is not None or not self._space_ok():
            return None
        o = self.options
        while True:
            tag = f"_run{self._run:02d}" if self._run > 1 else ""
            path = self.out_dir / f"{self.prefix}_{file_stamp(t_ns)}{tag}_{self._index:04d}.mcap"
            try:
                w = McapWriter(
                    path,
                    chunk_size=o.chunk_size,
                    flush_interval_ns=o.flush_interval_ns,
                    level=o.level,
                    fsync=o.fsync,
                    after_chunk=self._after_chunk,
                    schema_for=o.schema_for,
                    exclusive=True,
                )
                break
            except FileExistsError:
                # another recording's file (a simulated tractor starts at the same simulated time each run):
                # this one takes the next run number, for all its files, and the other is never overwritten
                self._run += 1
        self.writer = w
        self.files.append(path)
        self._file_start_ns = t_ns
        self._split_at_ns = t_ns + self.policy.duration_ns if self.policy.duration_ns else _NEVER
        if self.on_open is not None:
            self.on_open(w, self._index, t_ns)
        self._index += 1
        return w

    def write(
        self, topic: str, type_name: str, data: bytes, log_time_ns: int, publish_time_ns: int, sequence: int = 0
    ) -> None:
        w = self.writer
        if (
            w is None
            or self.stop_reason is not None
            or log_time_ns >= self._split_at_ns
            or (self.policy.size_bytes and w.bytes_written >= self.policy.size_bytes and w.messages_in_file)
        ):
            w = self._next(log_time_ns)
        w.write(topic, type_name, data, log_time_ns, publish_time_ns, sequence)

    def _next(self, log_time_ns: int) -> McapWriter:
        """The writer for a message that may not go into the current file."""
        if self.stop_reason is not None:
            self._finish()
            raise DiskSpaceLow(self.stop_reason)
        w = self.writer
        if w is None or w.messages_in_file:
            w = self.open(log_time_ns)
            if w is None:
                raise DiskSpaceLow(self.stop_reason or "no file open")
        return w

    def tick(self, now_ns: int) -> None:
        if self.writer is not None:
            self.writer.tick(now_ns)

    def _finish(self) -> None:
        w = self.writer
        if w is None:
            return
        self.writer = None
        try:
            if self.on_close is not None:
                self.on_close(w)
        finally:
            w.close()

    def close(self) -> None:
        """Finish the current file."""
        self._finish()


class DiskSpaceLow(TlogError, RuntimeError):
    """The free-space guard stopped the recording."""
