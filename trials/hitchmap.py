"""The hitch map's calibration drive on the simulated tractor: the drive's
65093 frames read through tlog's DBC, paired stop by stop with the
inclinometer's readings, fitted (``processing.hitchmap``)."""

from __future__ import annotations

import numpy as np

from fieldsim import SimSpec
from fieldsim.ecu import CALIBRATION_STOPS_PCT, EcuSpec, calibration_drive
from processing.config import Config
from processing.hitchmap import HitchMap, fit_hitch_map
from schemas.codec import j1939_decoder

#: the last this many seconds of each stop are averaged (the hitch has settled)
SETTLED_S = 1.0


def stop_positions(frames: list[tuple[int, int, bytes]], stops: int, settle_s: float) -> list[float]:
    """The mean 65093 position (%) over the settled end of each stop; nan where none was valid."""
    dec = j1939_decoder()
    t, pos = [], []
    for ft, cid, data in frames:
        d = dec.decode(ft, cid, data)
        if d is None or d.name != "RHS":
            continue
        s = d.signals["RearHitchPosition"]
        t.append(ft)
        pos.append(s.value if s.flags == 0 else np.nan)
    tt, pp = np.asarray(t, dtype=np.int64), np.asarray(pos)
    out = []
    for i in range(stops):
        end = int((i + 1) * settle_s * 1e9)
        sel = (tt > end - SETTLED_S * 1e9) & (tt <= end) & np.isfinite(pp)
        out.append(float(pp[sel].mean()) if sel.any() else float("nan"))
    return out


def calibrate_on_sim(config: Config, spec: SimSpec, ecu: EcuSpec | None = None, settle_s: float = 4.0) -> HitchMap:
    """Drive the simulated hitch through its range and fit tlog's position-to-alpha map."""
    stops = CALIBRATION_STOPS_PCT
    frames, readings = calibration_drive(config, spec, ecu, stops, settle_s)
    return fit_hitch_map(np.asarray(stop_positions(frames, len(stops), settle_s)), np.asarray(readings))
