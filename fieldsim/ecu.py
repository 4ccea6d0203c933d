"""The simulated tractor's own ECU on its implement bus (ISO 11783-7): the
frames a stock tractor broadcasts, from the simulator's own physics, and its
answer to an implement's rear hitch position command.

Pure: frames are ``(t_ns, can_id, data)`` tuples made from a chunk of truth;
the bus they go onto is the caller's. The frames are packed here from the
standard's field definitions (bit positions and resolutions written out
below), never through tlog's DBC or decoder, so a slip on either side shows
when tlog reads what the simulator sent.

- 65093 Rear Hitch Status every 100 ms: the position of the tractor's own
  rockshaft sensor (not tlog's lower-link angle: a mildly curved map of it,
  :attr:`EcuSpec.position_curve`), in-work, limit status, the draft of the
  tractor's own pins (by default its maker's estimate of the implement's
  draught, the net horizontal force; :attr:`EcuSpec.draft_from`), with their
  own gain error and noise, and the exit/reason code of the last remote command.
- 65096 / 65097 wheel- and ground-based speed and distance every 100 ms: the
  rear wheels' speed times the radius the tractor's ECU assumes, and a radar
  on the true ground speed.
- 65033 Tractor Facilities Response at power-up and on request (59904).
- 65090 received: byte 2, the rear hitch position command, moves the hitch
  (:meth:`fieldsim.hydraulics.Hitch.position_command`) when the spec offers
  the command; a stream that stops for ``command_timeout_s`` (exit code 5),
  or the operator touching the hitch (:attr:`EcuSpec.overrides`, exit code 3,
  limit status 1 "operator limited") hands the hitch back to the tractor's
  own control until the implement starts a new command stream.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from fieldsim.hydraulics import Hitch
from fieldsim.specs import DT_S, SimSpec
from fieldsim.truth import Truth

if TYPE_CHECKING:
    from processing.config import Config

PGN_HITCH_STATUS = 65093
PGN_WHEEL_SPEED = 65096
PGN_GROUND_SPEED = 65097
PGN_FACILITIES = 65033
PGN_HITCH_COMMAND = 65090
PGN_REQUEST = 59904
PGN_ADDRESS_CLAIMED = 60928

#: ISO 11783-7 exit/reason codes (the SPN's table, as AgIsoStack++'s ExitReasonCode lists it)
EXIT_ALL_CLEAR = 0
EXIT_OPERATOR_OVERRIDE = 3
EXIT_COMMAND_TIMEOUT = 5
EXIT_OUT_OF_RANGE = 6
LIMIT_NOT_LIMITED = 0
LIMIT_OPERATOR = 1


@dataclass(frozen=True)
class EcuSpec:
    """The simulated tractor ECU: what it offers and how its own sensors read."""

    source_address: int = 0xF0  #: ISO 11783's preferred address of the tractor ECU
    #: 65033 byte 4 bit 8: the tractor accepts 65090's rear hitch position command
    hitch_command_supported: bool = True
    period_ms: int = 100
    #: the first broadcast's offset in the 100 ms grid (the ECU's own phase)
    phase_ms: int = 7
    #: the rockshaft sensor: position % = 100 (u + c u (1 - u)), u the travel from fully down (alpha_max)
    #: to fully up (alpha_min); assumed, so that tlog's fitted map has something to fit
    position_curve: float = 0.08
    position_noise_pct: float = 0.1
    #: what the tractor's draft is: its maker's estimate of the implement's draught from its pins ("implement",
    #: the net horizontal force on all three links) or its lower-link pins' horizontal force alone ("lower_links")
    draft_from: str = "implement"
    #: the tractor's own pins: gain error and noise of their draft (assumed)
    draft_gain: float = 1.015
    draft_noise_n: float = 150.0
    #: the nominal lower-link force that 100 % stands for (assumed)
    nominal_force_n: float = 100_000.0
    #: the radius the ECU turns the rear wheels' speed into wheel-based speed with (its own setting, mm)
    wheel_radius_mm: float = 960.0
    radar_noise_m_s: float = 0.01
    #: the hitch is reported in work below this position
    in_work_below_pct: float = 60.0
    #: the ECU stops obeying a command stream that has been silent this long (s)
    command_timeout_s: float = 0.3
    #: times (sim s) the operator moves the hitch lever: the remote command is cancelled
    overrides: tuple[float, ...] = ()


def j1939_id(pgn: int, source: int, priority: int = 3, destination: int = 0xFF) -> int:
    """A 29-bit J1939 identifier (PDU1 groups carry ``destination`` in PS)."""
    pf = (pgn >> 8) & 0xFF
    if pf < 240:
        pgn = (pgn & 0x3FF00) | (destination & 0xFF)
    return ((priority & 7) << 26) | ((pgn & 0x3FFFF) << 8) | (source & 0xFF)


def pgn_of(can_id: int) -> tuple[int, int, int]:
    """(PGN, source address, destination address) of a 29-bit identifier."""
    pgn = (can_id >> 8) & 0x3FFFF
    pf = (pgn >> 8) & 0xFF
    if pf < 240:
        return pgn & 0x3FF00, can_id & 0xFF, pgn & 0xFF
    return pgn, can_id & 0xFF, 0xFF


class _Frame:
    """Eight bytes of ones, fields written at (byte 1..8, lowest bit 1..8, width)."""

    def __init__(self) -> None:
        self.v = (1 << 64) - 1

    def put(self, byte: int, bit: int, width: int, raw: int) -> None:
        shift = 8 * (byte - 1) + (bit - 1)
        mask = ((1 << width) - 1) << shift
        self.v = (self.v & ~mask) | ((int(raw) << shift) & mask)

    def data(self) -> bytes:
        return self.v.to_bytes(8, "little")


def _raw(value: float, res: float, offset: float, width: int) -> int:
    """A physical value as its raw count, held inside the valid range (below 0xFA.. for 8+ bits)."""
    top = {8: 0xFA, 16: 0xFAFF, 32: 0xFAFFFFFF}.get(width, (1 << width) - 1)
    r = round((value - offset) / res)
    return min(max(r, 0), top)


def position_pct(alpha_deg: np.ndarray | float, spec: EcuSpec, alpha_min: float, alpha_max: float) -> np.ndarray:
    """The rockshaft sensor's position (%, 0 fully down) at a lower-link angle."""
    u = (alpha_max - np.asarray(alpha_deg, dtype=np.float64)) / (alpha_max - alpha_min)
    return np.asarray(100.0 * (u + spec.position_curve * u * (1.0 - u)), dtype=np.float64)


def alpha_for_pct(pct: float, spec: EcuSpec, alpha_min: float, alpha_max: float) -> float:
    """The lower-link angle (deg) the hitch holds for a position command (%): the inverse of :func:`position_pct`."""
    p, c = pct / 100.0, spec.position_curve
    # c u^2 - (1 + c) u + p = 0, the root in [0, 1]
    u = p if abs(c) < 1e-12 else ((1.0 + c) - math.sqrt((1.0 + c) ** 2 - 4.0 * c * p)) / (2.0 * c)
    return alpha_max - u * (alpha_max - alpha_min)


class TractorEcu:
    """The tractor ECU: frames from each chunk of truth, commands from the bus."""

    def __init__(self, spec: EcuSpec, hitch: Hitch, seed: int = 1, t0_ns: int = 0) -> None:
        self.spec = spec
        self.hitch = hitch
        lk = hitch.config.linkage
        self._amin, self._amax = lk.alpha_min_deg, lk.alpha_max_deg
        self._rng = np.random.default_rng([seed, 0xEC0])
        self.t0_ns = t0_ns
        self._period_ns = spec.period_ms * 1_000_000
        self._next_ns = spec.phase_ms * 1_000_000
        self._wheel_m = 0.0
        self._ground_m = 0.0
        self._last_sample_ns = 0
        self._facilities_due = True
        self._overrides = sorted(spec.overrides)
        #: the remote command: last received (sim ns), its target (deg), whether the ECU obeys it
        self._cmd_ns: int | None = None
        self._obeying = False
        self.exit_code = EXIT_ALL_CLEAR
        self.limit = LIMIT_NOT_LIMITED
        #: counts of what it received: commands obeyed, ignored (not offered / not obeying), requests
        self.commands = 0
        self.ignored = 0
        self.requests = 0

    # -- frames out ----------------------------------------------------------

    def facilities(self) -> bytes:
        """65033's eight bytes (ISOAgLib's facility numbering: facility n in byte n/8+1, bit 8-n%8)."""
        f = _Frame()
        f.v = 0
        f.put(1, 7, 2, 1)  # tractor ECU class 2
        for byte, bit in (
            (1, 1),  # engine speed
            (1, 2),  # ground-based speed
            (1, 3),  # wheel-based speed
            (2, 8),  # rear hitch position
            (2, 7),  # rear hitch in-work
            (3, 6),  # ground-based distance
            (3, 5),  # wheel-based distance
            (3, 3),  # rear draft
            (3, 4),  # wheel-based direction
            (3, 7),  # ground-based direction
        ):
            f.put(byte, bit, 1, 1)
        f.put(4, 8, 1, 1 if self.spec.hitch_command_supported else 0)
        return f.data()

    def frames(self, truth: Truth) -> list[tuple[int, int, bytes]]:
        """The frames due over a chunk of truth, in time order (times plus ``t0_ns``)."""
        out: list[tuple[int, int, bytes]] = []
        sa, t = self.spec.source_address, truth.t_ns
        if self._facilities_due and t.size:
            out.append((int(t[0]) + self.t0_ns, j1939_id(PGN_FACILITIES, sa, 6), self.facilities()))
            self._facilities_due = False
        if not t.size:
            return out
        last = int(t[-1])
        while self._next_ns <= last:
            k = int(np.searchsorted(t, self._next_ns))
            k = min(k, t.size - 1)
            tk = int(t[k])
            self._distances(truth, k, tk)
            self._watch(tk)
            pins = truth.llp_kn[k] + truth.rlp_kn[k] if self.spec.draft_from == "lower_links" else truth.fx_kn[k]
            row = (float(truth.alpha_deg[k]), float(pins))
            speeds = (float(truth.omega_r_rad_s[k]), float(truth.speed_m_s[k]))
            out.extend((tk + self.t0_ns, cid, d) for cid, d in self._broadcast(*row, *speeds))
            self._next_ns += self._period_ns
        return out

    def _distances(self, truth: Truth, k: int, tk: int) -> None:
        dt = (tk - self._last_sample_ns) * 1e-9
        self._last_sample_ns = tk
        self._wheel_m += float(truth.omega_r_rad_s[k]) * self.spec.wheel_radius_mm / 1000.0 * dt
        self._ground_m += float(truth.speed_m_s[k]) * dt

    def _watch(self, tk: int) -> None:
        """The remote command's state at ``tk``: the operator's lever, the stream's timeout."""
        s = self.spec
        if self._overrides and tk * 1e-9 >= self._overrides[0]:
            self._overrides.pop(0)
            if self._obeying:
                self._release(tk, EXIT_OPERATOR_OVERRIDE)
            self.limit = LIMIT_OPERATOR
        if self._obeying and self._cmd_ns is not None and tk - self._cmd_ns > s.command_timeout_s * 1e9:
            self._release(tk, EXIT_COMMAND_TIMEOUT)

    def _release(self, t_ns: int, code: int) -> None:
        self._obeying = False
        self.exit_code = code
        self.hitch.position_command(t_ns, math.nan)

    def _broadcast(self, alpha: float, pins_kn: float, omega_r: float, ground_m_s: float) -> list[tuple[int, bytes]]:
        s, sa, rng = self.spec, self.spec.source_address, self._rng
        true_pct = float(position_pct(alpha, s, self._amin, self._amax))
        pos = true_pct + rng.normal(0.0, s.position_noise_pct)
        draft_n = 1000.0 * pins_kn * s.draft_gain + rng.normal(0.0, s.draft_noise_n)
        h = _Frame()
        h.put(1, 1, 8, _raw(pos, 0.4, 0.0, 8))
        h.put(2, 7, 2, 1 if true_pct < s.in_work_below_pct else 0)
        h.put(2, 4, 3, self.limit)
        h.put(3, 1, 8, _raw(100.0 * draft_n / s.nominal_force_n, 0.8, -100.0, 8))
        h.put(4, 1, 16, _raw(draft_n, 10.0, -320_000.0, 16))
        h.put(6, 1, 6, self.exit_code)
        v_w = omega_r * s.wheel_radius_mm / 1000.0
        v_g = max(ground_m_s + rng.normal(0.0, s.radar_noise_m_s), 0.0) if ground_m_s > 0 else 0.0
        w = _Frame()
        w.put(1, 1, 16, _raw(v_w, 0.001, 0.0, 16))
        w.put(3, 1, 32, round(self._wheel_m * 1000.0) % 0xFAFFFFFF)
        w.put(8, 1, 2, 1)  # forward
        w.put(8, 3, 2, 1)  # key switch on
        w.put(8, 5, 2, 3)  # implement start/stop: not available
        w.put(8, 7, 2, 0)  # operator direction not reversed
        g = _Frame()
        g.put(1, 1, 16, _raw(v_g, 0.001, 0.0, 16))
        g.put(3, 1, 32, round(self._ground_m * 1000.0) % 0xFAFFFFFF)
        g.put(8, 1, 2, 1)
        return [
            (j1939_id(PGN_HITCH_STATUS, sa, 3), h.data()),
            (j1939_id(PGN_WHEEL_SPEED, sa, 3), w.data()),
            (j1939_id(PGN_GROUND_SPEED, sa, 3), g.data()),
        ]

    def standing(self, t_ns: int) -> list[tuple[int, int, bytes]]:
        """The tractor standing in the yard, the implement hanging clear (no
        draft, no speed): its hitch moved on to ``t_ns`` (sim ns, without
        ``t0_ns``) under its own control or the implement's command, and the
        frames due by then (65033 first, at the first call). For an ECU node
        on a bus of its own, stepped by its caller's clock."""
        out: list[tuple[int, int, bytes]] = []
        sa = self.spec.source_address
        if self._facilities_due:
            out.append((t_ns + self.t0_ns, j1939_id(PGN_FACILITIES, sa, 6), self.facilities()))
            self._facilities_due = False
        step = round(DT_S * 1e9)
        while self._next_ns <= t_ns:
            tk = self._next_ns
            n = max((tk - self._last_sample_ns) // step, 1)
            tt = self._last_sample_ns + np.arange(1, n + 1, dtype=np.int64) * step
            alpha, _active = self.hitch.move(tt, np.ones(n, dtype=bool))
            self._last_sample_ns = int(tt[-1])
            self._watch(tk)
            out.extend((tk + self.t0_ns, cid, d) for cid, d in self._broadcast(float(alpha[-1]), 0.0, 0.0, 0.0))
            self._next_ns += self._period_ns
        return out

    def lever(self, t_s: float) -> None:
        """The operator moves the hitch lever at ``t_s`` (sim s): as :attr:`EcuSpec.overrides`, chosen as it runs."""
        self._overrides = sorted([*self._overrides, t_s])

    # -- frames in -----------------------------------------------------------

    def receive(self, t_ns: int, can_id: int, data: bytes) -> list[tuple[int, int, bytes]]:
        """A frame from the bus at sim time ``t_ns`` (without ``t0_ns``); the frames it answers with."""
        pgn, _src, dst = pgn_of(can_id)
        sa = self.spec.source_address
        if pgn == PGN_REQUEST and dst in (sa, 0xFF) and len(data) >= 3:
            asked = data[0] | data[1] << 8 | data[2] << 16
            if asked == PGN_FACILITIES:
                self.requests += 1
                return [(t_ns + self.t0_ns, j1939_id(PGN_FACILITIES, sa, 6), self.facilities())]
            return []
        if pgn != PGN_HITCH_COMMAND or len(data) < 8:
            return []
        raw = data[1]
        if not self.spec.hitch_command_supported or raw == 0xFF:
            self.ignored += 1
            return []
        if raw > 250:
            self.ignored += 1
            self.exit_code = EXIT_OUT_OF_RANGE
            return []
        if not self._obeying:
            if self.limit == LIMIT_OPERATOR and self._cmd_ns is not None and t_ns - self._cmd_ns <= (
                self.spec.command_timeout_s * 1e9
            ):
                # the operator took the hitch during this stream: it stays his until the implement starts anew
                self._cmd_ns = t_ns
                self.ignored += 1
                return []
            self._obeying, self.exit_code, self.limit = True, EXIT_ALL_CLEAR, LIMIT_NOT_LIMITED
        self._cmd_ns = t_ns
        self.commands += 1
        self.hitch.position_command(t_ns, alpha_for_pct(raw * 0.4, self.spec, self._amin, self._amax))
        return []

    @property
    def obeying(self) -> bool:
        """Whether the hitch follows the implement's command now."""
        return self._obeying


#: the calibration drive's stops, from the top down (%)
#: the drive's stops (%): fully raised (the transport position, which the headland turns use), then 95 to 5
CALIBRATION_STOPS_PCT = (100.0, *(float(x) for x in range(95, 0, -5)))


def calibration_drive(
    config: Config,
    spec: SimSpec,
    ecu: EcuSpec | None = None,
    stops_pct: tuple[float, ...] = CALIBRATION_STOPS_PCT,
    settle_s: float = 4.0,
    inclinometer_sd_deg: float = 0.1,
) -> tuple[list[tuple[int, int, bytes]], list[float]]:
    """The documented calibration drive, in the yard: the tractor standing, the
    implement hanging clear of the ground, the hitch commanded (65090) to each
    stop in turn and left ``settle_s`` to settle; at each stop an inclinometer
    on a lower link reads its angle (the true angle plus its own noise).
    Returns every frame the ECU broadcast (65093 every 100 ms) and the
    inclinometer's reading at each stop's end (deg)."""
    hitch = Hitch(config, spec)
    te = TractorEcu(ecu or EcuSpec(), hitch, spec.seed)
    rng = np.random.default_rng([spec.seed, 0x1C])
    frames: list[tuple[int, int, bytes]] = []
    readings: list[float] = []
    t = 0
    n = 100  # one broadcast period per step
    cmd_id = j1939_id(PGN_HITCH_COMMAND, 0x80, 3)
    for pct in stops_pct:
        data = bytes([0xFF, min(max(round(pct / 0.4), 0), 250), 0xFF, 0xFF, 0xFF, 0xFF, 0xFF, 0xFF])
        for _ in range(int(settle_s * 10)):
            te.receive(t, cmd_id, data)
            tt = t + np.arange(1, n + 1, dtype=np.int64) * 1_000_000
            alpha, _active = hitch.move(tt, np.ones(n, dtype=bool))
            t = int(tt[-1])
            te._watch(t)
            for cid, d in te._broadcast(float(alpha[-1]), 0.0, 0.0, 0.0):
                frames.append((t, cid, d))
        readings.append(float(hitch.alpha) + float(rng.normal(0.0, inclinometer_sd_deg)))
    return frames, readings
