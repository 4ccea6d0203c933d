"""Sources: where raw sensor blocks come from.

Like python-can's buses: one small base class with one hook to implement,
:meth:`Source.read` (the next raw blocks), one module per kind of hardware,
and a registry by name: the package entry points of group ``tlog.sources``
(``name = "module:Class"``; tlog's own ``sim``, ``board``, ``nmea`` and ``can``
are declared in its pyproject.toml like any other package's). A source's
module (and its hardware libraries) is imported only when that source is
picked, so a source for other hardware ships as a package of its own and
appears in ``tlog sources``.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass
from importlib.metadata import EntryPoint, entry_points
from types import TracebackType
from typing import Any, ClassVar

from processing.blocks import RawBlock
from processing.config import Config
from processing.errors import TlogError

#: the entry-point group sources register under
GROUP = "tlog.sources"


class SourceError(TlogError, RuntimeError):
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
    #: "module:Class" as registered
    target: str
    #: the distribution (package) that registers it, with its version
    distribution: str
    usable: bool
    reason: str


def registry() -> dict[str, EntryPoint]:
    """Every registered source by name (nothing imported yet). Where two
    distributions register one name, the first found on the path wins."""
    out: dict[str, EntryPoint] = {}
    for ep in entry_points(group=GROUP):
        out.setdefault(ep.name, ep)
    return out


def _distribution(ep: EntryPoint) -> str:
    d = ep.dist
    return f"{d.name} {d.version}" if d is not None else "?"


def source_class(name: str) -> type[Source]:
    """The class registered under ``name`` (its module imported now)."""
    reg = registry()
    ep = reg.get(name)
    if ep is None:
        raise SourceError(f"no source named {name!r} (sources: {', '.join(sorted(reg)) or 'none registered'})")
    try:
        cls = ep.load()
    except ImportError as exc:
        raise SourceError(f"source {name!r} needs {exc.name or exc}: {exc}") from None
    except AttributeError as exc:
        raise SourceError(f"source {name!r} ({ep.value}) cannot be loaded: {exc}") from None
    if not (isinstance(cls, type) and issubclass(cls, Source)):
        raise SourceError(f"source {name!r} ({ep.value}) is not a tlog Source class")
    return cls


def open_source(name: str, config: Config, **options: Any) -> Source:
    """Instantiate a registered source."""
    return source_class(name)(config, **options)


def list_sources() -> list[SourceInfo]:
    """Every registered source and whether it is usable here (each module imported to ask it)."""
    out = []
    for name, ep in sorted(registry().items()):
        try:
            ok, why = source_class(name).usable()
        except SourceError as exc:
            ok, why = False, str(exc)
        out.append(SourceInfo(name, ep.value, _distribution(ep), ok, why))
    return out
