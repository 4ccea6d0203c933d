"""The simulated tractor as a set of sensor chains: raw blocks per chain,
as the hardware would deliver them (ADC codes, running pulse counters, GNSS
fixes with their NMEA sentences). Pure: the simulated source in ``logger``
wraps it; tests and ``sim compare`` drive it directly."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import numpy.typing as npt

from fieldsim import BASE_RATE_HZ, DT_NS, GnssModel, SensorModel, SimSpec, TractorSim, Truth
from fieldsim.specs import UTC_EPOCH_NS as _EPOCH
from processing.blocks import GnssData, RawBlock, chain_channels, volts_to_codes
from processing.config import Config
from processing.nmea import format_gga, format_vtg
from processing.validity import NOT_AVAILABLE

#: 2026-06-01 06:00 UTC: the simulated receiver's clock at sim time 0 (by default: ``SimSpec.start_utc_ns``)
UTC_EPOCH_NS = _EPOCH


@dataclass
class _Buf:
    ratio: int
    block: int
    t0_ns: int = -1
    counts: dict[str, list[np.ndarray]] = field(default_factory=dict)
    size: int = 0
    #: per buffered sample: its base-rate index, and whether the chain was not delivering
    base: list[np.ndarray] = field(default_factory=list)
    dropout: list[np.ndarray] = field(default_factory=list)


@dataclass
class Tick:
    """What a chain-block period (one potentiometer block: 10 ms) delivers:
    every block that came due in it, in the order the sources deliver them."""

    t_end_ns: int  #: its last sample's time
    blocks: list[RawBlock]


class SimRig:
    """The simulator with its sensors, delivering raw blocks chain by chain.

    ``advance`` moves the simulator on by a chunk (``chunk`` 1 kHz samples; a
    potentiometer block by default) and returns the blocks that came due,
    ordered by the tick (potentiometer block period) they came due in and,
    within a tick, chain by chain: the order of a rig advanced one tick at a
    time. :meth:`advance_ticks` gives them tick by tick."""

    def __init__(self, config: Config, spec: SimSpec, t0_ns: int = 0, chunk: int | None = None) -> None:
        """``t0_ns``: the sample time of the simulator's time 0 (a simulated
        tractor restarted mid-session starts its field again, its times going on)."""
        self.config = config
        self.spec = spec
        self.t0_ns = t0_ns
        self.sim = TractorSim(config, spec)
        self.sensors = SensorModel(config, spec.faults, spec.seed)
        self.gnss = GnssModel(spec.field, spec.seed)
        self._bufs: dict[str, _Buf] = {}
        for chain, cc in config.chains.items():
            ratio = BASE_RATE_HZ / cc.rate_hz
            if abs(ratio - round(ratio)) > 1e-9 or ratio < 1:
                raise ValueError(f"chains.{chain}.rate_hz: the simulator needs a divisor of {BASE_RATE_HZ} Hz")
            self._bufs[chain] = _Buf(round(ratio), cc.block_samples)
        self._n_base = 0
        #: base samples per tick: a potentiometer block
        self.tick = config.chains["pots"].block_samples * self._bufs["pots"].ratio
        self.chunk = chunk or self.tick

    @staticmethod
    def tick_samples(config: Config) -> int:
        """1 kHz samples per tick (a potentiometer block) of a configuration."""
        cc = config.chains["pots"]
        return cc.block_samples * round(BASE_RATE_HZ / cc.rate_hz)

    @property
    def t_ns(self) -> int:
        return self.sim.t_ns

    @property
    def finished(self) -> bool:
        return self.sim.finished

    def advance(self, n: int | None = None) -> tuple[Truth, list[RawBlock]]:
        """Advance the simulator by ``n`` 1 kHz samples (``chunk`` by
        default); the truth over them and every chain block that came due."""
        tr, ticks = self._advance(self.chunk if n is None else n)
        return tr, [b for t in ticks for b in t.blocks]

    def advance_ticks(self, n: int | None = None) -> tuple[Truth, list[Tick]]:
        """As :meth:`advance`, the blocks tick by tick (every tick the chunk
        ends, those with no block too)."""
        return self._advance(self.chunk if n is None else n)

    def _advance(self, n: int) -> tuple[Truth, list[Tick]]:
        base0 = self._n_base
        tr = self.sim.advance(n)
        raw = self.sensors.raw(tr)
        due: list[tuple[int, int, RawBlock]] = []  # (tick, chain order, block)
        m = tr.t_ns.size  # fewer than n at the field's end
        base_idx = base0 + np.arange(m)
        self._n_base += m
        for order, (chain, buf) in enumerate(self._bufs.items()):
            take = np.flatnonzero(base_idx % buf.ratio == buf.ratio - 1)
            if not take.size:
                continue
            if chain == "gnss":
                for k in take.tolist():
                    due.append(((base0 + k) // self.tick, order, self._gnss_block(tr, k, bool(raw.gnss_lost[k]))))
                continue
            cc = self.config.chains[chain]
            for ch in chain_channels(self.config, chain):
                vals = raw.fuel_pulses if ch == "FUEL" else raw.raw[ch]
                sel = vals[take]
                codes = (
                    sel.astype(np.int64)
                    if ch in ("FOS", "FNS", "ROS", "RNS", "SOG", "FUEL")
                    else volts_to_codes(sel, cc)
                )
                buf.counts.setdefault(ch, []).append(codes)
            buf.base.append(base0 + take)
            buf.dropout.append(raw.dropout[take])
            if buf.t0_ns < 0:
                buf.t0_ns = int(tr.t_ns[take[0]]) + self.t0_ns
            buf.size += take.size
            if buf.size < buf.block:
                continue
            cat = {ch: np.concatenate(v) for ch, v in buf.counts.items()}
            base = np.concatenate(buf.base)
            drop = np.concatenate(buf.dropout)
            # the whole blocks that came due, as rows of each channel's codes
            k, size = buf.size // buf.block, buf.block
            lo = k * size
            rows = [(ch, list(v[:lo].reshape(k, size))) for ch, v in cat.items()]
            ends = (base[size - 1 : lo : size] // self.tick).tolist()
            # a chain not delivering (the encoders' dropout) loses the blocks it was silent in
            silent: list[bool] = [False] * k
            if chain == "encoders":
                quiet: npt.NDArray[np.bool_] = np.asarray(drop[:lo].reshape(k, size).any(axis=1), dtype=bool)
                silent = [bool(x) for x in quiet]
            period = cc.period_ns
            t0 = buf.t0_ns
            for i in range(k):
                if not silent[i]:
                    rb = RawBlock(chain, t0, period, {ch: r[i] for ch, r in rows}, raw.supply_v, raw.excitation_v)
                    due.append((ends[i], order, rb))
                t0 += size * period
            buf.t0_ns = t0
            buf.size -= lo
            buf.counts = {ch: [v[lo:]] for ch, v in cat.items()}
            buf.base, buf.dropout = [base[lo:]], [drop[lo:]]
        due.sort(key=lambda d: (d[0], d[1]))
        first_tick, last_tick = base0 // self.tick, (self._n_base - 1) // self.tick
        ticks = {k: Tick((k + 1) * self.tick * DT_NS, []) for k in range(first_tick, last_tick + 1)}
        for k, _order, b in due:
            ticks.setdefault(k, Tick((k + 1) * self.tick * DT_NS, [])).blocks.append(b)
        return tr, [ticks[k] for k in sorted(ticks)]

    def _gnss_block(self, tr: Truth, k: int, lost: bool) -> RawBlock:
        fx = self.gnss.fix(tr, k, lost)
        t = int(tr.t_ns[k]) + self.t0_ns
        utc = self.spec.start_utc_ns + t
        g = GnssData(time_utc_ns=utc)
        for key, val in fx.items():
            setattr(g, key, val)
        if lost:
            g.flags = NOT_AVAILABLE
        g.nmea = [
            format_gga(utc, g.lat_deg, g.lon_deg, g.alt_m, g.fix_quality, g.satellites, g.hdop),
            format_vtg(g.track_deg, g.speed_m_s),
        ]
        return RawBlock("gnss", t, self.config.chains["gnss"].period_ns, {}, gnss=g)
