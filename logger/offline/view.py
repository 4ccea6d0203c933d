"""A recording in Rerun: forces, depth against the band, pitch, slip, power
and fuel over the recording's own time, the valve command, fault and pass
events, the sensor channels at their full rate and the GNSS track on a map,
laid out by a blueprint. High-rate data goes through Rerun's column API in
bounded batches, so an hour at 1 kHz converts in constant memory."""

from __future__ import annotations

import math
import os
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
import rerun as rr
import rerun.blueprint as rrb

import schemas
from schemas import pb
from schemas.codec import EVENT_NAMES
from storage.mcap_scan import ScanReport, scan

TIMELINE = "time"
BATCH = 20_000

DERIVED_SERIES = {
    "forces/draught_fx_kn": "fx_kn",
    "forces/vertical_fy_kn": "fy_kn",
    "forces/front_transfer_dzf_kn": "dzf_kn",
    "forces/rear_transfer_dzr_kn": "dzr_kn",
    "depth/measured_aid_mm": "aid_mm",
    "depth/predicted_iid_mm": "iid_mm",
    "depth/smoothed_mm": "depth_mm",
    "depth/set_mm": "set_depth_mm",
    "attitude/pitch_deg": "pitch_deg",
    "attitude/sinkage_mm": "sinkage_mm",
    "slip/front": "slip_front",
    "slip/rear": "slip_rear",
    "power/drawbar_kw": "dbp_kw",
    "power/pde": "pde",
    "fuel/rate_l_h": "fuel_l_h",
    "fuel/per_ha_l": "fuel_l_ha",
}
VALVE_SERIES = {"valve/command_v": "command_v", "depth/band_lo_mm": "band_lo_mm", "depth/band_hi_mm": "band_hi_mm"}


def blueprint() -> rrb.Blueprint:
    """Opens ready to read: forces and depth, attitude and slip, power and fuel, valve, map and events."""
    return rrb.Blueprint(
        rrb.Horizontal(
            rrb.Vertical(
                rrb.TimeSeriesView(origin="/depth", name="depth (measured, predicted, smoothed, set, band)"),
                rrb.TimeSeriesView(origin="/forces", name="forces and weight transfer, kN"),
                rrb.TimeSeriesView(origin="/attitude", name="pitch and sinkage"),
                rrb.TimeSeriesView(origin="/slip", name="slip"),
                rrb.TimeSeriesView(origin="/power", name="drawbar power and PDE"),
                rrb.TimeSeriesView(origin="/fuel", name="fuel"),
                rrb.TimeSeriesView(origin="/valve", name="valve command, V"),
            ),
            rrb.Vertical(
                rrb.MapView(origin="/gnss", name="GNSS track"),
                rrb.TextLogView(origin="/events", name="faults, passes, settings"),
                rrb.TimeSeriesView(origin="/sensors", name="sensor channels (full rate)"),
            ),
            column_shares=[3, 2],
        ),
        collapse_panels=True,
    )


@dataclass
class _Series:
    t: list[np.ndarray] = field(default_factory=list)
    v: list[np.ndarray] = field(default_factory=list)


@dataclass
class ViewStats:
    messages: int = 0
    samples: int = 0
    events: int = 0
    fixes: int = 0
    window: tuple[int, int] | None = None


def pass_window(path: str | os.PathLike[str], pass_id: int) -> tuple[int, int]:
    """(start, end) log time of a pass: from the recorder's pass events (the
    passes `tlog passes` lists; their times are on the recording clock), else
    from the controller's in-work events (their log times)."""
    found: dict[str, list[int | None]] = {}
    rep = ScanReport(os.fspath(path))
    for m in scan(path, rep):
        ch = rep.channels.get(m.channel_id)
        if ch is None or "/event/" not in ch.topic:
            continue
        e = schemas.decode(pb.Event, m.data)
        if e.pass_id != pass_id or e.kind not in (pb.PASS_STARTED, pb.PASS_ENDED):
            continue
        origin = "recorder" if ch.topic.endswith("/event/recorder") else "controller"
        t = e.t_ns if origin == "recorder" else m.log_time_ns
        span = found.setdefault(origin, [None, None])
        if e.kind == pb.PASS_STARTED and span[0] is None:
            span[0] = t
        elif e.kind == pb.PASS_ENDED and span[0] is not None and span[1] is None:
            span[1] = t
    best = found.get("recorder") or found.get("controller")
    if best is None or best[0] is None:
        raise ValueError(f"{path}: no pass {pass_id} (no pass_started event with that id)")
    return best[0], best[1] if best[1] is not None else 1 << 62


def write_rrd(
    path: str | os.PathLike[str],
    out: str | os.PathLike[str] | None,
    pass_id: int | None = None,
    spawn: bool = False,
    progress: Callable[[int], None] | None = None,
) -> ViewStats:
    """Convert a recording for Rerun: into ``out`` (.rrd) or a spawned viewer."""
    stats = ViewStats()
    window = pass_window(path, pass_id) if pass_id is not None else None
    stats.window = window
    rec = rr.RecordingStream("tlog", recording_id=os.path.basename(os.fspath(path)))
    bp = blueprint()
    if out is not None:
        rec.save(os.fspath(out), default_blueprint=bp)
    elif spawn:
        rec.spawn(default_blueprint=bp)
    series: dict[str, _Series] = {}
    track: list[tuple[float, float]] = []
    pending = 0

    def add(name: str, t: int | np.ndarray, v: float | np.ndarray) -> None:
        nonlocal pending
        s = series.get(name)
        if s is None:
            s = series[name] = _Series()
        ta, va = np.atleast_1d(np.asarray(t, dtype=np.int64)), np.atleast_1d(np.asarray(v, dtype=np.float64))
        s.t.append(ta)
        s.v.append(va)
        pending += ta.size

    def flush() -> None:
        nonlocal pending
        for name, s in series.items():
            if not s.t:
                continue
            ts = np.concatenate(s.t).astype("datetime64[ns]")
            rec.send_columns(
                name,
                indexes=[rr.TimeColumn(TIMELINE, timestamp=ts)],
                columns=rr.Scalars.columns(scalars=np.concatenate(s.v)),
            )
            stats.samples += ts.size
            s.t.clear()
            s.v.clear()
        pending = 0
        rec.flush()  # to the file now: the SDK would otherwise hold every batch until the end

    rep = ScanReport(os.fspath(path))
    for m in scan(path, rep):
        if window is not None and not window[0] <= m.log_time_ns <= window[1]:
            continue
        ch = rep.channels.get(m.channel_id)
        if ch is None:
            continue
        parts = ch.topic.split("/")
        if len(parts) < 4:
            continue
        kind = "/".join(parts[2:])
        t = m.log_time_ns
        try:
            if kind == "derived/state":
                d = schemas.decode(pb.DerivedState, m.data)
                for name, f in DERIVED_SERIES.items():
                    add(name, t, getattr(d, f))
            elif kind == "control/valve":
                c = schemas.decode(pb.ValveCommand, m.data)
                for name, f in VALVE_SERIES.items():
                    add(name, t, getattr(c, f))
            elif parts[2] == "event":
                e = schemas.decode(pb.Event, m.data)
                name = EVENT_NAMES.get(e.kind, "event")
                text = " ".join(x for x in (name, e.channel, e.text, f"pass {e.pass_id}" if e.pass_id else "") if x)
                rec.set_time(TIMELINE, timestamp=np.datetime64(t, "ns"))
                level = "WARN" if name == "fault_raised" else "INFO"
                rec.log("events", rr.TextLog(text, level=level))
                stats.events += 1
            elif kind == "gnss/data":
                g = schemas.decode(pb.GnssFix, m.data)
                if math.isfinite(g.lat_deg) and math.isfinite(g.lon_deg) and g.fix_quality:
                    rec.set_time(TIMELINE, timestamp=np.datetime64(t, "ns"))
                    rec.log(
                        "gnss/position", rr.GeoPoints(lat_lon=[[g.lat_deg, g.lon_deg]], radii=rr.Radius.ui_points(6))
                    )
                    track.append((g.lat_deg, g.lon_deg))
                    add("attitude/gnss_altitude_m", t, g.alt_m)
                    stats.fixes += 1
            elif len(parts) == 4 and parts[3] == "data" and parts[2] in schemas.CHAIN_TYPES:
                msg = schemas.decode(schemas.CHAIN_TYPES[parts[2]], m.data)
                h = msg.header  # type: ignore[attr-defined]
                for fd in msg.DESCRIPTOR.fields:
                    if fd.message_type is not None and fd.message_type.name == "Channel" and msg.HasField(fd.name):
                        c = getattr(msg, fd.name)
                        vals = np.array(list(c.value), dtype=np.float64)
                        n = vals.size
                        # sample i on the recording's clock: the block arrived after its last sample
                        add(f"sensors/{parts[2]}/{c.name}", t - (n - 1 - np.arange(n)) * h.period_ns, vals)
        except schemas.DecodeError:
            continue
        stats.messages += 1
        if pending >= BATCH:
            flush()
            if progress is not None:
                progress(stats.messages)
    flush()
    if track:
        rec.log("gnss/track", rr.GeoLineStrings(lat_lon=[track[:: max(1, len(track) // 5000)]]), static=True)
    rec.flush()
    if out is not None:
        rec.disconnect()
    return stats
