"""The ISOBUS-only tractor profile's inputs (``[tractor] profile = "isobus"``):
the tractor's own ISO 11783-7 messages turned into what the controller core
takes, and the models that can be worked out from them.

- **Linkage** from 65093's rear hitch position (%) through the fitted hitch
  map (``[tractor] hitch_map_coeffs``: position -> lower-link angle alpha).
- **Draught** from 65093's rear draft (N): the net horizontal force the
  tractor's own pins report, taken as tlog's Fx.
- **Speeds** from 65096 (wheel-based) and 65097 (ground-based); rear slip is
  ``1 - ground / wheel``. The wheel-based speed carries the tractor's own
  tyre radius: on each headland (the implement out of the ground, both
  speeds above 0.5 m/s, for 5 s or more) the ratio of the two is taken as
  zero slip, as the retrofit's rolling-radius calibration does, and the
  wheel-based speed is corrected by it from the next sample on (``VWC``;
  uncorrected until the first headland).

Each 65093 makes one sample of the core's linkage chain (``"pots"`` inside
the core, at ``RATE_HZ``) with channels ``ELP`` (alpha, deg), ``DRAFT`` (kN),
``VW`` and ``VG`` (the newest wheel- and ground-based speeds, m/s). The
recording keeps the tractor's groups as they came (``can/RHS``, ``can/WBSD``,
``can/GBSD``); nothing of the retrofit's chains is made up, so ``tlog
verify`` feeds the same groups through this adapter again.

What the profile cannot compute is NaN in the derived state and named in
``NOT_COMPUTED`` (the display, the summaries and the maps say it):

- no axle heights: no pitch or sinkage, and the depth is IID(alpha) alone
  (``iid_pred_mm`` = ``iid_mm``, not corrected for attitude);
- no top-link and lift-rod forces, only one draft figure: no vertical force
  Fy and no weight transfer (dZf, dZr), hence no loaded rolling radius;
- no depth wheel: the tracking law's estimator runs on IID and its
  compliance prior (per kN of the tractor's draft);
- one wheel-based speed for the tractor: no front slip;
- no fuel flowmeter: no fuel rate (unless the tractor sends LFE).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from processing._num import FloatArray, polyval
from processing.blocks import ChainBlock, ChannelData
from processing.chain import Derived, ModelParams
from processing.config import ChainConfig, Config
from processing.hitchmap import HitchMap
from processing.validity import MISSING, OUT_OF_RANGE

#: 65093 comes about every 100 ms: the core's linkage chain at this rate, one sample a block
RATE_HZ = 10.0
LINKAGE_CHAIN = ChainConfig(rate_hz=RATE_HZ, block_samples=1)
#: the tractor's groups the profile takes (the CAN source's names, ``schemas/can/j1939_tractor.dbc``)
HITCH, WHEEL, GROUND = "RHS", "WBSD", "GBSD"
GROUPS = (HITCH, WHEEL, GROUND)
#: the channels of the core's linkage block on this profile (alpha deg, draft kN, wheel and ground speed m/s, the
#: wheel-based speed corrected on the headlands m/s)
ISOBUS_CHANNELS = ("ELP", "DRAFT", "VW", "VG", "VWC")
#: the wheel-based speed's correction: samples (65093s) of a headland with the implement out of the ground
#: (IID below 0) and both speeds above ``HEADLAND_MIN_M_S`` before it is used
HEADLAND_SAMPLES = 50
HEADLAND_MIN_M_S = 0.5
POSITION, DRAFT_N = "RearHitchPosition", "RearHitchDraft"
WHEEL_SPEED, GROUND_SPEED = "WheelBasedMachineSpeed", "GroundBasedMachineSpeed"
#: a wheel or ground speed older than this (sample time) is not used
SPEED_FRESH_NS = 500_000_000

#: derived figures the isobus profile cannot compute, and why (the display, summaries and maps say so)
NOT_COMPUTED: dict[str, str] = {
    "pitch_deg": "no axle heights",
    "sinkage_mm": "no axle heights",
    "fy_kn": "one draft figure: no top-link or lift-rod forces",
    "dzf_kn": "one draft figure: no weight transfer",
    "dzr_kn": "one draft figure: no weight transfer",
    "aid_corr_mm": "no depth wheel (depth is IID from the hitch map and the compliance estimate)",
    "slip_front": "one wheel-based speed",
    "fuel_l_h": "no fuel flowmeter",
}

#: the figures' names as the display and summaries show them
NOT_COMPUTED_LABELS: dict[str, str] = {
    "pitch_deg": "pitch", "sinkage_mm": "sinkage", "fy_kn": "Fy", "dzf_kn": "weight transfer",
    "dzr_kn": "weight transfer", "aid_corr_mm": "depth wheel", "slip_front": "front slip", "fuel_l_h": "fuel",
}  # fmt: skip


def is_isobus(config: Config) -> bool:
    """Whether the configuration runs on the tractor's own messages alone."""
    return config.tractor.profile == "isobus"


def linkage_chain(config: Config) -> ChainConfig:
    """The chain the core steps on: the potentiometers, or 65093 on the isobus profile."""
    return LINKAGE_CHAIN if is_isobus(config) else config.chains["pots"]


def hitch_map_of(config: Config) -> HitchMap:
    tr = config.tractor
    return HitchMap(tuple(tr.hitch_map_coeffs), tr.hitch_map_pct_min, tr.hitch_map_pct_max)


def not_computed(config: Config) -> dict[str, str]:
    """The derived figures this configuration cannot compute (empty on the retrofit)."""
    return dict(NOT_COMPUTED) if is_isobus(config) else {}


@dataclass
class InputCounts:
    """What the adapter took: groups by name, and the bad values it flagged."""

    groups: dict[str, int] = field(default_factory=dict)
    flagged: dict[str, int] = field(default_factory=dict)
    outside_map: int = 0


class IsobusInputs:
    """The tractor's groups in, the core's linkage blocks out (see the module docstring)."""

    def __init__(self, config: Config, tractor: str = "") -> None:
        self.map = hitch_map_of(config)
        self.tractor = tractor
        self.seq = 0
        self.counts = InputCounts()
        #: newest (value m/s, flag bits, sample time) of the wheel- and ground-based speeds
        self._speed: dict[str, tuple[float, int, int]] = {}
        self._period = LINKAGE_CHAIN.period_ns
        self._iid = config.linkage.iid_mm
        #: the wheel-based speed's correction (ground / wheel on the latest headland), and that headland's sums
        self.wheel_factor = 1.0
        self.headlands = 0
        self._hl: list[float] = [0.0, 0.0, 0.0]  # samples, sum of ground, sum of wheel speeds

    def take(self, group: str, t_ns: int, signals: Mapping[str, tuple[float, int]]) -> ChainBlock | None:
        """One decoded group (its name, sample time ns, {signal: (value, flag bits)}):
        a linkage block for 65093, None for the speeds (held for the next one)."""
        c = self.counts
        c.groups[group] = c.groups.get(group, 0) + 1
        if group in (WHEEL, GROUND):
            name = WHEEL_SPEED if group == WHEEL else GROUND_SPEED
            v, fl = signals.get(name, (math.nan, MISSING))
            self._speed[group] = (v, fl, t_ns)
            return None
        if group != HITCH:
            return None
        pct, fl_p = signals.get(POSITION, (math.nan, MISSING))
        draft, fl_d = signals.get(DRAFT_N, (math.nan, MISSING))
        alpha = float(self.map.alpha_deg(pct)) if not fl_p else math.nan
        if not fl_p and not math.isfinite(alpha):
            fl_p = OUT_OF_RANGE  # a position outside the fitted map: not extrapolated
            c.outside_map += 1
        chans = {
            "ELP": self._channel("ELP", "deg", alpha, fl_p),
            "DRAFT": self._channel("DRAFT", "kN", draft / 1000.0, fl_d),
        }
        for g, ch in ((WHEEL, "VW"), (GROUND, "VG")):
            v, fl, ts = self._speed.get(g, (math.nan, MISSING, t_ns))
            if t_ns - ts > SPEED_FRESH_NS:
                fl |= MISSING
            chans[ch] = self._channel(ch, "m/s", v, fl)
        vw, vg = float(chans["VW"].value[0]), float(chans["VG"].value[0])
        chans["VWC"] = ChannelData("VWC", "m/s", "m/s", 1.0, 0.0, np.zeros(1, dtype=np.int64),
                                   np.array([vw * self.wheel_factor]), np.zeros(1, dtype=np.uint32))  # fmt: skip
        self._headland(alpha, vw, vg)
        flagged = any(int(x.flags[0]) for x in chans.values())
        block = ChainBlock("pots", self.seq, int(t_ns), self._period, 1, "isobus", self.tractor, chans,
                           flagged=flagged)  # fmt: skip
        self.seq += 1
        return block

    def _headland(self, alpha: float, vw: float, vg: float) -> None:
        """Sum the speeds while the implement is out of the ground; at the
        end of a long enough headland, the correction for the next pass."""
        h = self._hl
        out = math.isfinite(alpha) and float(polyval(self._iid, alpha)) < 0.0
        if out and vw > HEADLAND_MIN_M_S and vg > HEADLAND_MIN_M_S:
            h[0] += 1
            h[1] += vg
            h[2] += vw
        elif not out and h[0]:
            if h[0] >= HEADLAND_SAMPLES and h[2] > 0.0:
                self.wheel_factor = h[1] / h[2]
                self.headlands += 1
            h[0], h[1], h[2] = 0.0, 0.0, 0.0

    def _channel(self, name: str, unit: str, value: float, flags: int) -> ChannelData:
        if flags:
            self.counts.flagged[name] = self.counts.flagged.get(name, 0) + 1
        v = value if not flags else math.nan
        return ChannelData(name, unit, unit, 1.0, 0.0, np.zeros(1, dtype=np.int64), np.array([v]),
                           np.array([flags], dtype=np.uint32))  # fmt: skip


def signals_of(msg: Any) -> dict[str, tuple[float, int]]:
    """A ``pb.J1939Message``'s signals as {name: (value, flag bits)}."""
    return {s.name: (float(s.value), int(s.flag_bits)) for s in msg.signals}


def depth_inputs(alpha_deg: FloatArray, p: ModelParams) -> tuple[FloatArray, FloatArray, FloatArray]:
    """(IID, predicted IID, depth wheel), mm, without axle heights or a depth
    wheel: the prediction is IID(alpha) itself (no attitude correction), the
    depth wheel absent (NaN)."""
    iid = np.asarray(polyval(p.iid, alpha_deg), dtype=np.float64)
    return iid, iid, np.full(iid.shape, np.nan)


def evaluate(v: Mapping[str, FloatArray], p: ModelParams) -> Derived[Any]:
    """The derived figures from the profile's channels (``ELP``, ``DRAFT``,
    ``VWC``, ``VG``, arrays): Fx the tractor's draft, rear slip from the two
    speeds (the wheel-based one corrected on the headlands), drawbar power and work rate; NaN for ``NOT_COMPUTED``."""
    alpha = np.asarray(v["ELP"], dtype=np.float64)
    fx = np.asarray(v["DRAFT"], dtype=np.float64)
    vw = np.asarray(v["VWC"], dtype=np.float64)
    vg = np.asarray(v["VG"], dtype=np.float64)
    nan = np.full(alpha.shape, np.nan)
    iid = np.asarray(polyval(p.iid, alpha), dtype=np.float64)
    with np.errstate(divide="ignore", invalid="ignore"):
        slip_r = np.where(vw > 0.05, 1.0 - vg / vw, np.nan)
    dbp = fx * vg
    return Derived(
        fx, nan, nan, fx, nan, nan, nan, nan,  # Fx, Fy and the link components: the draft alone
        nan, nan, nan, nan,  # dZf, dZr, pitch, sinkage
        iid, iid, nan,  # IID, predicted IID (no attitude correction), depth wheel
        nan, nan,  # the loaded rolling radii (no weight transfer)
        nan, slip_r, dbp, dbp / p.engine_kw, vg * p.width_m * 0.36, nan,
    )  # fmt: skip
