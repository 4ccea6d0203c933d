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

from typing import Any

import numpy as np

from logger.runtime.sources import Source, SourceError
from processing.blocks import RawBlock, chain_channels
from processing.board import BoardFrame, FrameParser
from processing.config import CHANNELS, Config

ADC_CHAINS = ("pins", "links", "pots")
COUNTER_CHAINS = ("encoders", "fuel")


def default_layout(config: Config) -> tuple[list[str], list[str]]:
    adc = [c for ch in ADC_CHAINS if ch in config.chains for c in chain_channels(config, ch)]
    cnt = [c for ch in COUNTER_CHAINS if ch in config.chains for c in chain_channels(config, ch)]
    return adc, cnt


class BoardSplitter:
    """Board frames -> raw chain blocks (pure bookkeeping, no I/O)."""

    def __init__(self, config: Config, adc: list[str], counters: list[str]) -> None:
        self.config = config
        self.adc, self.counters = adc, counters
        unknown = [c for c in adc + counters if c not in CHANNELS or not config.has(c)]
        if unknown:
            raise SourceError(f"board layout names channels the configuration has not: {', '.join(unknown)}")
        self.chains = sorted({CHANNELS[c] for c in adc + counters})
        self._n = 0
        self._wrap = np.zeros(len(counters), dtype=np.int64)
        self._last = np.full(len(counters), -1, dtype=np.int64)
        self._buf: dict[str, dict[str, list[np.ndarray]]] = {c: {} for c in self.chains}
        self._size = dict.fromkeys(self.chains, 0)
        self._t0 = dict.fromkeys(self.chains, -1)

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

    def split(self, f: BoardFrame) -> list[RawBlock]:
        s = f.n_samples
        idx = self._n + np.arange(s)
        self._n += s
        counts = self._unwrap(f.counters) if len(self.counters) else f.counters
        out: list[RawBlock] = []
        for chain in self.chains:
            cc = self.config.chains[chain]
            ratio = max(1, round(cc.period_ns / f.period_ns))
            take = np.flatnonzero(idx % ratio == ratio - 1)
            if not take.size:
                continue
            if self._t0[chain] < 0:
                self._t0[chain] = f.t0_ns + int(take[0]) * f.period_ns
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

    @property
    def chains(self) -> list[str]:
        return self.splitter.chains

    def read(self, timeout_s: float | None = None) -> list[RawBlock]:
        self._serial.timeout = 0.1 if timeout_s is None else timeout_s
        data = self._serial.read(max(1, self._serial.in_waiting))
        out: list[RawBlock] = []
        for f in self.parser.feed(data):
            out.extend(self.splitter.split(f))
        return out

    def close(self) -> None:
        self._serial.close()

    @classmethod
    def usable(cls) -> tuple[bool, str]:
        from logger.runtime.sources.nmea import NmeaSerialSource

        return NmeaSerialSource.usable()
