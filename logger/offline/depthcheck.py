"""``tlog can depth-check``: a depth check's readings (CSV) matched to a
recording's derived state, for ``processing.depthcheck.fit_compliance``.

The CSV has a header naming ``t_ns`` (the recording's sample time, ns) or
``utc`` (ISO 8601; without a zone, UTC: the wall-clock time a technician
notes, put on the sample clock through the recording's own receipt times,
which are UTC, since a board's or the simulator's sample clock is not), and
``depth_mm`` (the tine's measured depth, mm); ``#`` lines are comments. Each reading is matched to the
recording's derived state in work (lowered) within ``window_s`` of its time:
the mean predicted depth IID (mm) and draught Fx (kN) there. A row that
cannot be used is reported with its line and why, and left out."""

from __future__ import annotations

import csv
import math
from dataclasses import dataclass, field
from datetime import UTC, datetime, timedelta
from pathlib import Path

import numpy as np


class DepthCheckFileError(ValueError):
    """A CSV without the columns a depth check needs, or a recording without derived state."""


@dataclass
class Reading:
    """One usable reading: its CSV line, time (ns), measured depth (mm), and the recording's mean IID (mm),
    draught (kN) and samples within the window."""

    line: int
    t_ns: int
    depth_mm: float
    iid_mm: float
    fx_kn: float
    samples: int


@dataclass
class DepthCheckInput:
    readings: list[Reading] = field(default_factory=list)
    #: (CSV line, why) of every row left out
    rejected: list[tuple[int, str]] = field(default_factory=list)
    files: int = 0
    states: int = 0


def _parse_utc(text: str) -> int:
    d = datetime.fromisoformat(text.strip())
    if d.tzinfo is None:
        d = d.replace(tzinfo=UTC)
    return (d - datetime(1970, 1, 1, tzinfo=UTC)) // timedelta(microseconds=1) * 1000


def read_checks(path: Path, rejected: list[tuple[int, str]]) -> list[tuple[int, int, float, bool]]:
    """The CSV's rows as (line, t_ns, depth_mm, the time is UTC); bad rows into ``rejected``."""
    rows: list[tuple[int, int, float, bool]] = []
    header: list[str] | None = None
    with path.open(newline="", encoding="utf-8-sig", errors="replace") as fh:
        for n, row in enumerate(csv.reader(fh), start=1):
            if not row or not "".join(row).strip() or row[0].strip().startswith("#"):
                continue
            if header is None:
                header = [c.strip().lower() for c in row]
                if "depth_mm" not in header or not ({"t_ns", "utc"} & set(header)):
                    raise DepthCheckFileError(
                        f"line {n}: the header must name depth_mm and t_ns or utc (it names {', '.join(header)})"
                    )
                continue
            cells = dict(zip(header, (c.strip() for c in row), strict=False))
            is_utc = not cells.get("t_ns")
            try:
                t_ns = _parse_utc(cells.get("utc", "")) if is_utc else int(cells["t_ns"])
            except (ValueError, OverflowError):
                rejected.append((n, f"time {cells.get('t_ns') or cells.get('utc') or '(empty)'!r} is not a time"))
                continue
            try:
                depth = float(cells.get("depth_mm", ""))
            except ValueError:
                rejected.append((n, f"depth_mm {cells.get('depth_mm', '')!r} is not a number"))
                continue
            if not math.isfinite(depth) or depth <= 0.0:
                rejected.append((n, f"depth_mm {depth:g} is not a depth in the ground"))
                continue
            rows.append((n, t_ns, depth, is_utc))
    if header is None:
        raise DepthCheckFileError("no header and no readings")
    return rows


def _states(recording: Path) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray, int]:
    """(t_ns, iid_mm, fx_kn, lowered, log_time_ns) of every derived state of the recording (a file or a
    folder of them), in sample time's order."""
    import schemas
    from schemas import pb
    from storage.mcap_io import read_messages

    files = [recording] if recording.is_file() else sorted(recording.glob("*.mcap"))
    t: list[int] = []
    iid: list[float] = []
    fx: list[float] = []
    low: list[bool] = []
    log: list[int] = []
    for f in files:
        for m in read_messages(f):
            if m.topic.endswith("/derived/state"):
                d = schemas.decode(pb.DerivedState, m.data)
                t.append(d.t_ns)
                iid.append(d.iid_mm)
                fx.append(d.fx_kn)
                low.append(d.lowered)
                log.append(m.log_time_ns)
    order = np.argsort(np.asarray(t, dtype=np.int64), kind="stable")
    return (np.asarray(t, dtype=np.int64)[order], np.asarray(iid, dtype=np.float64)[order],
            np.asarray(fx, dtype=np.float64)[order], np.asarray(low, dtype=bool)[order],
            np.asarray(log, dtype=np.int64)[order], len(files))  # fmt: skip


def match(recording: Path, checks: Path, window_s: float = 0.5) -> DepthCheckInput:
    """The CSV's readings with the recording's IID and draught around each (see the module docstring)."""
    out = DepthCheckInput()
    rows = read_checks(checks, out.rejected)
    t, iid, fx, low, log, out.files = _states(recording)
    out.states = int(t.size)
    if t.size == 0:
        raise DepthCheckFileError(f"{recording}: no derived state (tlog/<t>/derived/state) in it")
    w = int(window_s * 1e9)
    by_log = np.argsort(log, kind="stable")
    log_sorted, offset = log[by_log], (log - t)[by_log]
    for line, t_row, depth, is_utc in rows:
        t_ns = t_row
        if is_utc:
            # onto the sample clock by the median receipt offset of the states received within 5 s of that
            # time (one state's offset carries its own delivery delay)
            a0, b0 = np.searchsorted(log_sorted, [t_row - 5_000_000_000, t_row + 5_000_000_000])
            if b0 == a0:  # nothing near: the nearest state's, and the reading then falls outside the recording
                a0 = min(int(a0), log.size - 1)
                b0 = a0 + 1
            t_ns = t_row - int(np.median(offset[int(a0) : int(b0)]))
        # within +- w, both ends included
        a, b = np.searchsorted(t, t_ns - w, side="left"), np.searchsorted(t, t_ns + w, side="right")
        sel = slice(int(a), int(b))
        ok = low[sel] & np.isfinite(iid[sel]) & np.isfinite(fx[sel])
        if b == a:
            where = "before" if t_ns < t[0] else ("after" if t_ns > t[-1] else "in a gap of")
            said = f"t {t_ns} ns" + (" (its utc on the recording's sample clock)" if is_utc else "")
            out.rejected.append((line, f"{said} is {where} the recording ({t[0]}..{t[-1]} ns)"))
        elif not ok.any():
            out.rejected.append((line, f"the implement was not in work within {window_s:g} s of t {t_ns} ns"))
        else:
            out.readings.append(
                Reading(line, t_ns, depth, float(np.mean(iid[sel][ok])), float(np.mean(fx[sel][ok])), int(ok.sum()))
            )
    out.rejected.sort()
    return out
