"""The simulated tractor as a set of sensor chains: raw blocks per chain,
as the hardware would deliver them (ADC codes, running pulse counters, GNSS
fixes with their NMEA sentences). Pure: the simulated source in ``logger``
wraps it; tests and ``sim compare`` drive it directly."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from processing.blocks import GnssData, RawBlock, chain_channels, volts_to_codes
from processing.config import Config
from processing.nmea import format_gga, format_vtg
from processing.simulator import BASE_RATE_HZ, GnssModel, SensorModel, SimSpec, TractorSim, Truth
from processing.validity import NOT_AVAILABLE

#: 2026-06-01 06:00 UTC: the simulated receiver's clock at sim time 0
UTC_EPOCH_NS = 1_780_293_600 * 1_000_000_000


@dataclass
class _Buf:
    ratio: int
    block: int
    t0_ns: int = -1
    counts: dict[str, list[np.ndarray]] = field(default_factory=dict)
    size: int = 0


class SimRig:
    """The simulator with its sensors, delivering raw blocks chain by chain."""

    def __init__(self, config: Config, spec: SimSpec, t0_ns: int = 0) -> None:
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
        self.chunk = config.chains["pots"].block_samples * self._bufs["pots"].ratio

    @property
    def t_ns(self) -> int:
        return self.sim.t_ns

    @property
    def finished(self) -> bool:
        return self.sim.finished

    def advance(self, n: int | None = None) -> tuple[Truth, list[RawBlock]]:
        """Advance the simulator by ``n`` 1 kHz samples (a pots block by
        default); the truth over them and every chain block that came due."""
        n = self.chunk if n is None else n
        tr = self.sim.advance(n)
        raw = self.sensors.raw(tr)
        out: list[RawBlock] = []
        base_idx = self._n_base + np.arange(n)
        self._n_base += n
        for chain, buf in self._bufs.items():
            take = np.flatnonzero(base_idx % buf.ratio == buf.ratio - 1)
            if not take.size:
                continue
            if chain == "gnss":
                for k in take.tolist():
                    out.append(self._gnss_block(tr, k, bool(raw.gnss_lost[k])))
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
            if buf.t0_ns < 0:
                buf.t0_ns = int(tr.t_ns[take[0]]) + self.t0_ns
            buf.size += take.size
            dropped = chain == "encoders" and bool(raw.dropout[take].any())
            while buf.size >= buf.block:
                cat = {ch: np.concatenate(v) for ch, v in buf.counts.items()}
                blk = {ch: v[: buf.block] for ch, v in cat.items()}
                rest = {ch: v[buf.block :] for ch, v in cat.items()}
                if not dropped:
                    out.append(RawBlock(chain, buf.t0_ns, cc.period_ns, blk, raw.supply_v, raw.excitation_v))
                buf.t0_ns += buf.block * cc.period_ns
                buf.size -= buf.block
                buf.counts = {ch: [v] for ch, v in rest.items()}
        return tr, out

    def _gnss_block(self, tr: Truth, k: int, lost: bool) -> RawBlock:
        fx = self.gnss.fix(tr, k, lost)
        t = int(tr.t_ns[k]) + self.t0_ns
        utc = UTC_EPOCH_NS + t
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
