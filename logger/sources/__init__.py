"""Sources: where raw sensor blocks come from.

Like python-can's buses: one small base class with one hook to implement,
:meth:`Source.read` (the next raw blocks), one module per kind of hardware,
and a registry by name that imports a source's module (and its hardware
libraries) only when that source is picked.
"""

from __future__ import annotations

import importlib
from abc import ABC, abstractmethod
from dataclasses import dataclass
from types import TracebackType
from typing import Any, ClassVar

from processing.config import Config
from processing.simrig import RawBlock

#: name -> "module:Class"; hardware modules are imported only when picked
REGISTRY: dict[str, str] = {
    "sim": "logger.sources.sim:SimSource",
    "nmea": "logger.sources.nmea:NmeaSerialSource",
    "board": "logger.sources.board:BoardSource",
    "can": "logger.sources.can:CanSource",
}


class SourceError(RuntimeError):
    """A source that cannot start (a missing device, a missing library)."""


class Source(ABC):
    """A producer of raw blocks. Implement :meth:`read`."""

    name: ClassVar[str] = ""

    def __init__(self, config: Config, **options: Any) -> None:
        self.config = config
        self.options = options

    @abstractmethod
    def read(self, timeout_s: float | None = None) -> list[RawBlock]:
        """The next raw blocks (any chains), waiting at most ``timeout_s``;
        an empty list on time-out. Raises EOFError when the source has ended."""

    def close(self) -> None:  # noqa: B027 - most sources have nothing to release
        """Release the device."""

    @property
    def chains(self) -> list[str]:
        """The tlog chains this source delivers (default: every configured chain)."""
        return list(self.config.chains)

    def messages(self) -> list[tuple[str, str, bytes]]:
        """Other messages to publish as they are, (key under ``tlog/<t>/``, type
        name, payload): a CAN source's frames and decoded groups."""
        return []

    @classmethod
    def usable(cls) -> tuple[bool, str]:
        """Whether this source can run on this machine, and why not."""
        return True, ""

    def __enter__(self) -> Source:
        return self

    def __exit__(self, et: type[BaseException] | None, ev: BaseException | None, tb: TracebackType | None) -> None:
        self.close()


@dataclass(frozen=True)
class SourceInfo:
    name: str
    target: str
    usable: bool
    reason: str


def source_class(name: str) -> type[Source]:
    """The class registered under ``name`` (its module imported now)."""
    target = REGISTRY.get(name)
    if target is None:
        raise SourceError(f"no source named {name!r} (sources: {', '.join(sorted(REGISTRY))})")
    mod, _, cls = target.partition(":")
    try:
        module = importlib.import_module(mod)
    except ImportError as exc:
        raise SourceError(f"source {name!r} needs {exc.name or exc}: {exc}") from None
    return getattr(module, cls)  # type: ignore[no-any-return]


def open_source(name: str, config: Config, **options: Any) -> Source:
    """Instantiate a registered source."""
    return source_class(name)(config, **options)


def list_sources() -> list[SourceInfo]:
    """Every registered source and whether it is usable here."""
    out = []
    for name, target in sorted(REGISTRY.items()):
        try:
            ok, why = source_class(name).usable()
        except SourceError as exc:
            ok, why = False, str(exc)
        out.append(SourceInfo(name, target, ok, why))
    return out
