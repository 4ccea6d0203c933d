"""The operator display of ``tlog record``: what the controller derives and
what the recorder sees, drawn from the recorder's newest message per key, and
the keys that change work mode, set depth and on/off.

Everything shown comes off the bus (derived state, valve commands, events),
so the display does not care in which process the controller runs.
"""

from __future__ import annotations

import math
import os
import select
import sys
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

from rich.console import Group
from rich.panel import Panel
from rich.table import Table
from rich.text import Text

from logger.runtime.recorder import Recorder, RecorderNode
from processing.config import WORK_MODES
from processing.control import band_mm
from processing.controller.estimator import Learnt
from processing.rolling import RadiusState
from schemas import pb

KEYS_HELP = "[m] work mode  [+/-] set depth ±10 mm  [c] controller on/off (re-enables the valve)  [q] stop recording"
DEPTH_STEP_MM = 10.0


@dataclass(kw_only=True)
class Health:
    """What the health line shows, from the recorder's counts."""

    rates_hz: dict[str, float] = field(default_factory=dict)
    gaps: int = 0
    missing: int = 0
    rejected: int = 0
    file_bytes: int = 0
    free_bytes: int = 0
    file_name: str = ""
    elapsed_s: float = 0.0
    #: the simulated tractor's real speed (simulated s per wall s) and the one asked for; NaN on hardware
    speed_x: float = math.nan
    speed_asked: float = math.nan


class RateMeter:
    """Messages per second per chain over the last refresh interval."""

    def __init__(self) -> None:
        self._last: dict[str, int] = {}
        self._t = time.monotonic()
        self.rates: dict[str, float] = {}

    def update(self, recorder: Recorder) -> dict[str, float]:
        now = time.monotonic()
        dt = now - self._t
        if dt < 0.5 and self.rates:
            return self.rates
        counts = {k: c.received for k, c in recorder.counts().items()}
        self.rates = {k: (n - self._last.get(k, 0)) / dt for k, n in counts.items()} if dt > 0 else {}
        self._last, self._t = counts, now
        return self.rates


def _short(key: str) -> str:
    parts = key.split("/")
    return parts[2] if len(parts) > 3 and parts[3] == "data" else "/".join(parts[2:])


def _f(x: float, fmt: str = "{:.1f}", unit: str = "") -> str:
    if x is None or (isinstance(x, float) and not math.isfinite(x)):
        return "—"
    return fmt.format(x) + (f" {unit}" if unit else "")


class _NoFile:
    """A sink that keeps nothing: what a display sees of the bus, without a file."""

    on_open = None
    on_close = None
    stop_reason = None
    writer = None

    def __init__(self) -> None:
        self.files: list[Any] = []

    def open(self, t_ns: int) -> None:
        return None

    def write(self, *args: Any) -> None:
        return None

    def tick(self, now_ns: int) -> None:
        return None

    def close(self) -> None:
        return None


def bus_view(session: Any, tractor: str, clock: Any) -> RecorderNode:
    """The recorder's view of ``tlog/<tractor>/**`` (newest derived state and
    valve command, events, counts and rates) without a file: the display of a
    ``tlog record`` whose recorder is a process of its own. Started."""
    return RecorderNode(session, Recorder(tractor, _NoFile()), clock).start()  # type: ignore[arg-type]


def valve_handed_back(recorder: Recorder) -> bool:
    """Whether the valve's watchdog has the linkage with the tractor (its newest valve event)."""
    e = getattr(recorder, "valve_state", None)
    return e is not None and e.kind == pb.VALVE_FALLBACK


def settings(recorder: Recorder) -> tuple[str, float, bool]:
    """The controller's current (work mode, set depth, enabled), from its derived state."""
    d = _latest(recorder, pb.DerivedState)
    if d is None:
        return WORK_MODES[0], float("nan"), False
    return d.work_mode, d.set_depth_mm, d.enabled


def _latest(recorder: Recorder, cls: type[Any]) -> Any:
    return recorder.newest(cls)


def key_request(key: str, recorder: Recorder) -> dict[str, Any] | None:
    """The control request a key press makes (None for other keys)."""
    mode, depth, enabled = settings(recorder)
    if key == "m":
        i = WORK_MODES.index(mode) if mode in WORK_MODES else -1
        return {"work_mode": WORK_MODES[(i + 1) % len(WORK_MODES)]}
    if key in ("+", "=") and math.isfinite(depth):
        return {"set_depth_mm": depth + DEPTH_STEP_MM}
    if key in ("-", "_") and math.isfinite(depth):
        return {"set_depth_mm": max(DEPTH_STEP_MM, depth - DEPTH_STEP_MM)}
    if key == "c":
        # handed back by the valve's watchdog: c is the operator's re-enable
        return {"enabled": True if valve_handed_back(recorder) else not enabled}
    return None


def not_computed_line(recorder: Recorder) -> str:
    """On the isobus profile (the recording's ``tractor_profile``): the figures it
    cannot compute and why, as one line ("" on the retrofit)."""
    if recorder.metadata.get("tractor_profile", "") != "isobus":
        return ""
    from processing.isobus_inputs import NOT_COMPUTED, NOT_COMPUTED_LABELS

    by_why: dict[str, list[str]] = {}
    for k, why in NOT_COMPUTED.items():
        by_why.setdefault(why, []).append(NOT_COMPUTED_LABELS.get(k, k))
    return "; ".join(f"{', '.join(dict.fromkeys(v))}: {why}" for why, v in by_why.items())


def _latest_basis(recorder: Recorder, channel: str, parse: Any, otherwise: str) -> str:
    """The description of the controller's latest ``channel`` event (``parse`` of its text), else of the
    session's start (the recording metadata under the same name), else ``otherwise``."""
    for _key, e in reversed(list(recorder.events)):
        if e.channel == channel:
            st = parse(e.text)
            if st is not None:
                return str(st.describe())
    st = parse(recorder.metadata.get(channel, ""))
    return str(st.describe()) if st is not None else otherwise


def slip_basis(recorder: Recorder) -> str:
    """Which rolling radius and ground-speed source slip uses: the controller's
    latest ``rolling_radius`` event, else the session's start (its metadata)."""
    if recorder.metadata.get("tractor_profile", "") == "isobus":
        return ("the tractor's 65096 wheel-based speed (its radius corrected at zero slip on the headlands) "
                "against its 65097 ground-based speed")
    return _latest_basis(recorder, "rolling_radius", RadiusState.parse, "r as configured")


def compliance_basis(recorder: Recorder) -> str:
    """Which compliance and climb lag the depth estimator uses: the controller's
    latest ``tine_compliance`` event (learnt), else the session's start (its metadata)."""
    return _latest_basis(recorder, "tine_compliance", Learnt.parse, "compliance as configured")


def render(recorder: Recorder, health: Health, title: str) -> Group:
    """The whole screen as a rich renderable."""
    d = _latest(recorder, pb.DerivedState)
    v = _latest(recorder, pb.ValveCommand)
    ctl = Table.grid(padding=(0, 2))
    for _ in range(4):
        ctl.add_column()
    if d is None:
        ctl.add_row("waiting for the controller's derived state …", "", "", "")
    else:
        lo, hi = band_mm(d.work_mode, d.set_depth_mm) if d.work_mode in WORK_MODES else (math.nan, math.nan)
        state = "ON" if d.enabled else "off"
        if valve_handed_back(recorder):
            state += " (valve handed back to the tractor: c re-enables)"
        elif v is not None and v.holding:
            state += " (holding: input fault)"
        elif v is not None and v.correcting:
            state += " (correcting)"
        ctl.add_row("work mode", Text(d.work_mode, style="bold"), "controller", state)
        ctl.add_row(
            "set depth", _f(d.set_depth_mm, "{:.0f}", "mm"), "band", f"{_f(lo, '{:.0f}')} … {_f(hi, '{:.0f}')} mm"
        )
        in_band = lo <= d.depth_mm <= hi if math.isfinite(d.depth_mm) else False
        ctl.add_row(
            "depth (smoothed)",
            Text(_f(d.depth_mm, "{:.0f}", "mm"), style="green" if in_band else "bold red"),
            "measured / predicted",
            f"{_f(d.aid_mm, '{:.0f}')} / {_f(d.iid_mm, '{:.0f}')} mm",
        )
        if d.no_depth_wheel:
            ctl.add_row("depth wheel", Text("none: depth from IID and the last compliance", style="yellow"), "", "")
        if d.no_depth_wheel or d.depth_std_mm > 0.0:  # the tracking law (its estimator gives a spread)
            ctl.add_row("depth uses", compliance_basis(recorder), "", "")
        ctl.add_row("pitch", _f(d.pitch_deg, "{:+.2f}", "°"), "sinkage", _f(d.sinkage_mm, "{:.0f}", "mm"))
        missing = not_computed_line(recorder)
        if missing:
            ctl.add_row("isobus profile", Text(f"not computed: {missing}", style="yellow"), "", "")
        ctl.add_row(
            "slip front / rear",
            f"{_f(100 * d.slip_front, '{:.1f}')} / {_f(100 * d.slip_rear, '{:.1f}')} %",
            "speed",
            _f(d.speed_m_s * 3.6, "{:.1f}", "km/h"),
        )
        ctl.add_row("slip uses", slip_basis(recorder), "", "")
        ctl.add_row("draught", _f(d.fx_kn, "{:.1f}", "kN"), "drawbar power", _f(d.dbp_kw, "{:.1f}", "kW"))
        # PDE over the engine's own power where EEC1 gives it, else over the configured engine point
        pde_label = "PDE (engine)" if d.pde_engine else "PDE (fixed pt)"
        ctl.add_row(pde_label, _f(d.pde, "{:.2f}"), "work rate", _f(d.work_rate_ha_h, "{:.2f}", "ha/h"))
        ctl.add_row("fuel", _f(d.fuel_l_h, "{:.1f}", "L/h"), "fuel per ha", _f(d.fuel_l_ha, "{:.1f}", "L/ha"))
        ctl.add_row(
            "implement",
            "in work" if d.lowered else "raised",
            "valve",
            _f(v.command_v if v else math.nan, "{:.2f}", "V"),
        )
    advice = Text("\n".join(d.advice) if d is not None and d.advice else "no advice", style="yellow")
    faults = ", ".join(d.active_faults) if d is not None and d.active_faults else "none"
    rates = "  ".join(f"{_short(k)} {r:.0f}/s" for k, r in sorted(health.rates_hz.items()) if "/event/" not in k)
    h = Text.assemble(
        ("rates ", "bold"),
        rates or "—",
        "\n",
        ("gaps ", "bold"),
        f"{health.gaps} ({health.missing} messages)  ",
        ("rejected ", "bold"),
        f"{health.rejected}  ",
        ("faults ", "bold"),
        (faults, "red" if d is not None and d.active_faults else ""),
        "\n",
        ("file ", "bold"),
        f"{health.file_name} {health.file_bytes / 2**20:.1f} MiB  ",
        ("free disk ", "bold"),
        f"{health.free_bytes / 2**30:.1f} GiB  ",
        ("recording ", "bold"),
        f"{health.elapsed_s:.0f} s",
        *_speed(health),
    )
    events = [event_line(k, e) for k, e in list(recorder.events)[-4:]]
    return Group(
        Panel(ctl, title=title, title_align="left"),
        Panel(advice, title="advice", title_align="left"),
        Panel(h, title="health", title_align="left"),
        Panel(Text("\n".join(events) or "no events yet"), title="events", title_align="left"),
        Text(KEYS_HELP, style="dim"),
    )


def _speed(h: Health) -> tuple[Any, ...]:
    """The simulated tractor's real speed beside the one asked for (nothing on hardware)."""
    if not math.isfinite(h.speed_asked):
        return ()
    real = f"{h.speed_x:.1f}x" if math.isfinite(h.speed_x) else "…"
    slow = math.isfinite(h.speed_x) and h.speed_asked > 0 and h.speed_x < 0.9 * h.speed_asked
    return ("  ", ("speed ", "bold"), (f"{real} (asked {h.speed_asked:.10g}x)", "yellow" if slow else ""))


def event_line(key: str, e: pb.Event) -> str:
    """One event as a line: the recorder's (passes) on the recording's UTC clock, the others on the sample clock."""
    if key.endswith(("/event/recorder", "/event/supervisor")):
        when = time.strftime("%H:%M:%S UTC", time.gmtime(e.t_ns / 1e9))
    else:
        when = f"{e.t_ns / 1e9:9.2f} s"
    return f"{when} {pb.EventKind.Name(e.kind).lower()} {e.channel} {e.text}".rstrip()


def status_line(recorder: Recorder, health: Health) -> str:
    """One plain log line for ``--no-display``."""
    d = _latest(recorder, pb.DerivedState)
    parts = [f"t={health.elapsed_s:.0f}s"]
    if d is not None:
        parts.append(
            f"{d.work_mode} set {d.set_depth_mm:.0f} mm depth {_f(d.depth_mm, '{:.0f}')} mm "
            f"draught {_f(d.fx_kn)} kN slip {_f(100 * d.slip_front)}/{_f(100 * d.slip_rear)} % "
            f"[{slip_basis(recorder)}] "
            f"DBP {_f(d.dbp_kw)} kW fuel {_f(d.fuel_l_h)} L/h faults {','.join(d.active_faults) or 'none'}"
        )
    parts.append(f"msgs {sum(health.rates_hz.values()):.0f}/s gaps {health.gaps} rejected {health.rejected}")
    parts.append(f"file {health.file_bytes / 2**20:.1f} MiB free {health.free_bytes / 2**30:.1f} GiB")
    if math.isfinite(health.speed_asked):
        real = f"{health.speed_x:.1f}x" if math.isfinite(health.speed_x) else "?"
        parts.append(f"speed {real} of {health.speed_asked:.10g}x")
    return " | ".join(parts)


class KeyReader:
    """Single key presses from a terminal's stdin (cbreak mode), in a thread."""

    def __init__(self, on_key: Callable[[str], None]) -> None:
        self.on_key = on_key
        self.stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="tlog-keys", daemon=True)
        self._saved: Any = None

    @staticmethod
    def available() -> bool:
        return sys.stdin.isatty() and os.name == "posix"

    def start(self) -> KeyReader:
        import termios
        import tty

        fd = sys.stdin.fileno()
        self._saved = termios.tcgetattr(fd)
        tty.setcbreak(fd)
        self._thread.start()
        return self

    def _run(self) -> None:
        fd = sys.stdin.fileno()
        while not self.stop.is_set():
            r, _, _ = select.select([fd], [], [], 0.1)
            if r:
                ch = os.read(fd, 1).decode(errors="ignore")
                if ch:
                    self.on_key(ch)

    def close(self) -> None:
        self.stop.set()
        self._thread.join(1)
        if self._saved is not None:
            import termios

            termios.tcsetattr(sys.stdin.fileno(), termios.TCSADRAIN, self._saved)
            self._saved = None
