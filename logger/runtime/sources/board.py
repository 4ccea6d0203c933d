"""The analog/pulse acquisition board over USB serial (tlog board protocol,
``processing/board.py``): strain-gauge bridges, potentiometers, encoders and
the fuel meter, sampled together at the board's rate and split here into
tlog's chains, each at its configured rate and block size. pyserial is
imported only when this source is picked.

Options: ``port``, ``baud`` (default 921600), ``adc`` and ``counters``: the
tlog channel on each ADC input and pulse counter, in the board's order
(comma-separated; default: the configured pins, links and pots channels, then
the encoders and the fuel meter, in tlog's channel order).
"""

from __future__ import annotations

import time
from collections import deque
from typing import Any

import numpy as np

import schemas
from logger.runtime.sources import Source, SourceError
from processing.blocks import RawBlock, chain_channels
from processing.board import BoardFrame, FrameParser
from processing.config import CHANNELS, Config
from schemas import messages_pb2 as pb

ADC_CHAINS = ("pins", "links", "pots")
COUNTER_CHAINS = ("encoders", "fuel")


def default_layout(config: Config) -> tuple[list[str], list[str]]:
    adc = [c for ch in ADC_CHAINS if ch in config.chains for c in chain_channels(config, ch)]
    cnt = [c for ch in COUNTER_CHAINS if ch in config.chains for c in chain_channels(config, ch)]
    return adc, cnt


class BoardSplitter:
    """Board frames -> raw chain blocks (pure bookkeeping, no I/O).

    Every block takes its time from its frame's board time, so frames lost on
    the way leave a gap in the times (the calibrator flags the first sample
    after it MISSING on every channel) instead of making every later sample
    early. A chain's samples are picked by their board time, so a gap keeps
    each decimated chain in phase. A block never spans a gap: the samples
    before it go out as a shorter block. A board restart (sequence number or
    board time going back) is an event: times and pulse counters are re-based
    to carry on from where they were, at least one sample period later, and
    pulses the board counted while restarting are not seen (no speed spike).
    """

    def __init__(self, config: Config, adc: list[str], counters: list[str]) -> None:
        self.config = config
        self.adc, self.counters = adc, counters
        unknown = [c for c in adc + counters if c not in CHANNELS or not config.has(c)]
        if unknown:
            raise SourceError(f"board layout names channels the configuration has not: {', '.join(unknown)}")
        self.chains = sorted({CHANNELS[c] for c in adc + counters})
        self._wrap = np.zeros(len(counters), dtype=np.int64)
        self._last = np.full(len(counters), -1, dtype=np.int64)
        self._buf: dict[str, dict[str, list[np.ndarray]]] = {c: {} for c in self.chains}
        self._size = dict.fromkeys(self.chains, 0)
        self._t0 = dict.fromkeys(self.chains, -1)  # time of the pending block's first sample
        self._next = dict.fromkeys(self.chains, -1)  # when the chain's next sample is due
        self._offset_ns = 0  # board time -> sample time (non-zero after a restart)
        self._anchor_ns: int | None = None  # sample time of the first board sample since (re)start
        self._end_ns: int | None = None  # sample time just after the newest frame's last sample
        self._supply = (np.nan, np.nan)
        self._received_ns: int | None = None
        #: (sample time ns, text) of each restart, for the source to publish as events
        self.restarts: deque[tuple[int, str]] = deque(maxlen=64)

    def _unwrap(self, cnt: np.ndarray) -> np.ndarray:
        out = cnt.astype(np.int64)
        for i in range(out.shape[0]):
            row = out[i] + self._wrap[i]
            prev = np.concatenate(([self._last[i]], row[:-1])) if self._last[i] >= 0 else row
            back = np.flatnonzero(row < prev)  # the 32-bit counter wrapped
            for k in back:
                row[k:] += 1 << 32
                self._wrap[i] += 1 << 32
            out[i] = row
            self._last[i] = row[-1]
        return out

    def _restart(self, f: BoardFrame, received_ns: int | None) -> list[RawBlock]:
        """The board restarted before ``f``: flush, then re-base times and counters.

        The restart lasted as long as the host waited for ``f`` beyond the
        frame's own length (when the receipt times are known), and at least
        one sample period of the slowest chain, so the samples it cost show as
        a gap on every chain."""
        out = [b for chain in self.chains for b in self._flush(chain)]
        assert self._end_ns is not None
        gap_ns = max(self.config.chains[c].period_ns for c in self.chains)
        if received_ns is not None and self._received_ns is not None:
            gap_ns = max(gap_ns, received_ns - self._received_ns - f.n_samples * f.period_ns)
        gap_ns = -(-gap_ns // f.period_ns) * f.period_ns  # whole board periods
        self._offset_ns = self._end_ns + gap_ns - f.t0_ns
        self._anchor_ns = None
        if len(self.counters):
            self._wrap = np.where(self._last >= 0, self._last - f.counters[:, 0].astype(np.int64), 0)
        self.restarts.append(
            (self._end_ns + gap_ns, f"board restarted (sequence {f.seq}, board time {f.t0_ns / 1e9:.3f} s): "
             "sample times and pulse counters re-based")
        )
        return out

    def _flush(self, chain: str) -> list[RawBlock]:
        """The chain's pending samples as one (short) block."""
        if not self._size[chain]:
            return []
        cat = {k: np.concatenate(v) for k, v in self._buf[chain].items()}
        self._buf[chain] = {}
        self._size[chain] = 0
        cc = self.config.chains[chain]
        return [RawBlock(chain, self._t0[chain], cc.period_ns, cat, *self._supply)]

    def split(self, f: BoardFrame, received_ns: int | None = None) -> list[RawBlock]:
        """A frame's samples into chain blocks; ``received_ns`` is the host's
        monotonic time of its receipt (it sizes the gap of a restart)."""
        out: list[RawBlock] = []
        if f.restarted and self._end_ns is not None:
            out += self._restart(f, received_ns)
        if received_ns is not None:
            self._received_ns = received_ns
        t_first = f.t0_ns + self._offset_ns
        if self._anchor_ns is None:
            self._anchor_ns = t_first
        s = f.n_samples
        # board sample index since (re)start, from the board's own time
        k0 = round((t_first - self._anchor_ns) / f.period_ns)
        idx = k0 + np.arange(s)
        self._end_ns = t_first + s * f.period_ns
        counts = self._unwrap(f.counters) if len(self.counters) else f.counters
        for chain in self.chains:
            cc = self.config.chains[chain]
            ratio = max(1, round(cc.period_ns / f.period_ns))
            take = np.flatnonzero(idx % ratio == ratio - 1)
            if not take.size:
                continue
            t_take = t_first + int(take[0]) * f.period_ns
            if self._size[chain] and abs(t_take - self._next[chain]) > cc.period_ns // 2:
                out += self._flush(chain)  # frames were lost: the block ends at the gap
            if not self._size[chain]:
                self._t0[chain] = t_take
            self._next[chain] = t_take + take.size * cc.period_ns
            buf = self._buf[chain]
            for i, name in enumerate(self.adc):
                if CHANNELS[name] == chain:
                    buf.setdefault(name, []).append(f.adc[i, take].astype(np.int64))
            for i, name in enumerate(self.counters):
                if CHANNELS[name] == chain:
                    buf.setdefault(name, []).append(counts[i, take])
            self._size[chain] += take.size
            block = cc.block_samples
            while self._size[chain] >= block:
                cat = {k: np.concatenate(v) for k, v in buf.items()}
                out.append(
                    RawBlock(
                        chain,
                        self._t0[chain],
                        cc.period_ns,
                        {k: v[:block] for k, v in cat.items()},
                        f.supply_v,
                        f.excitation_v,
                    )
                )
                self._buf[chain] = buf = {k: [v[block:]] for k, v in cat.items()}
                self._size[chain] -= block
                self._t0[chain] += block * cc.period_ns
        self._supply = (f.supply_v, f.excitation_v)
        return out


class BoardSource(Source):
    """The acquisition board on a serial device."""

    name = "board"

    def __init__(
        self, config: Config, port: str = "", baud: int = 921600, adc: str = "", counters: str = "", **options: Any
    ) -> None:
        super().__init__(config, port=port, baud=baud, **options)
        if options:
            raise SourceError(f"source 'board': unknown option(s) {', '.join(sorted(options))}")
        if not port:
            raise SourceError("source 'board' needs a serial port (option port, e.g. /dev/ttyACM0)")
        d_adc, d_cnt = default_layout(config)
        self.splitter = BoardSplitter(
            config,
            [c.strip() for c in adc.split(",") if c.strip()] or d_adc,
            [c.strip() for c in counters.split(",") if c.strip()] or d_cnt,
        )
        import serial

        try:
            self._serial = serial.Serial(port, baudrate=int(baud), timeout=0.1)
        except (serial.SerialException, OSError, ValueError) as exc:
            raise SourceError(f"acquisition board on {port!r} cannot be opened: {exc}") from None
        self.port = port
        self.parser = FrameParser()
        self._events = 0

    @property
    def chains(self) -> list[str]:
        return self.splitter.chains

    def read(self, timeout_s: float | None = None) -> list[RawBlock]:
        self._serial.timeout = 0.1 if timeout_s is None else timeout_s
        data = self._serial.read(max(1, self._serial.in_waiting))
        out: list[RawBlock] = []
        now = time.monotonic_ns()
        for f in self.parser.feed(data):
            out.extend(self.splitter.split(f, now))
        return out

    def messages(self) -> list[tuple[str, str, bytes]]:
        """A board restart as an event on ``event/board``."""
        out = []
        for t_ns, text in self.splitter.restarts:
            self._events += 1
            ev = pb.Event(
                tractor="",  # the source does not know it: the key under tlog/<tractor>/ names it
                seq=self._events - 1,
                t_ns=t_ns,
                kind=pb.SOURCE_RESTARTED,
                channel="BOARD",
                text=text,
            )
            out.append(("event/board", "tlog.v1.Event", schemas.encode(ev)))
        self.splitter.restarts.clear()
        return out

    def close(self) -> None:
        self._serial.close()

    @classmethod
    def usable(cls) -> tuple[bool, str]:
        from logger.runtime.sources.nmea import NmeaSerialSource

        return NmeaSerialSource.usable()
