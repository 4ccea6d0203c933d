"""A pass's two draughts from its recording: tlog's Fx (``derived/state``)
and the tractor's own draft (``can/RHS``, 65093), side by side
(``processing.draftcheck``)."""

from __future__ import annotations

import math
import os
from collections.abc import Iterable

import numpy as np

import schemas
from processing.draftcheck import DraftAgreement, draft_agreement
from schemas import pb
from storage.mcap_io import read_messages


def pass_draft_agreement(
    paths: Iterable[str | os.PathLike[str]], t_start_ns: int, t_end_ns: int
) -> DraftAgreement | None:
    """Over ``[t_start_ns, t_end_ns]`` (the recorder's clock) of a session's
    files; None when they hold no 65093 draft (a tractor without it, a
    recording without the tractor bus). Both draughts carry their sample
    times; the recorder's clock is the sample clock moved by the median of
    (log time - sample time) of the derived states (the simulated tractor's
    sample clock starts at 0)."""
    t_fx: list[int] = []
    fx: list[float] = []
    lag: list[int] = []
    t_dr: list[int] = []
    dr: list[float] = []
    for p in paths:
        if not os.path.exists(p):
            continue
        for m in read_messages(p):
            if m.topic.endswith("/derived/state"):
                d = schemas.decode(pb.DerivedState, m.data)
                t_fx.append(d.t_ns)
                fx.append(float(d.fx_kn))
                lag.append(m.log_time_ns - d.t_ns)
            elif m.topic.endswith("/can/RHS"):
                j = schemas.decode(pb.J1939Message, m.data)
                s = next((s for s in j.signals if s.name == "RearHitchDraft"), None)
                if s is not None:
                    t_dr.append(j.t_ns)
                    dr.append(s.value / 1000.0 if s.flag_bits == 0 else math.nan)
    if not t_dr or not t_fx:
        return None
    off = int(np.median(np.array(lag, dtype=np.int64)))
    a, b = t_start_ns - off, t_end_ns - off
    tf, tr = np.array(t_fx, dtype=np.int64), np.array(t_dr, dtype=np.int64)
    kf, kr = (tf >= a) & (tf <= b), (tr >= a) & (tr <= b)
    return draft_agreement(tf[kf], np.array(fx)[kf], tr[kr], np.array(dr)[kr])
