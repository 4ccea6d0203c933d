"""The preview of the tracking law: the ground rebuilt from the tractor's own
sensors against distance travelled, and the depth change it predicts at the
tine a lead time ahead (the dead time and the linkage's lag).

The front wheels pass over the tine's line ``front_to_tine_m`` before the
tine (about 4.3 m on the preset: 3 s at work speed). The ground under the
front wheel is rebuilt from the ground the rear wheel stood on a wheelbase
earlier and the pitch from the axle heights (z_front = z_rear + wheelbase x
sin pitch); the tine's depth changes with the ground at the tine against the
line through the wheel contacts. The prediction is high-passed
(``highpass_s``): the rebuilt ground integrates every error of the pitch, and
only its changes over a few seconds are worth acting on ahead of the dead time.

What the preview can know is what the pitch from the axle heights says about
the ground: axle heights measured from the axles to the ground under them
see the tyres' deflection and the tractor's attitude on its wheels, not the
ground's own shape. The law weighs the preview by ``[control]
preview_gain`` (0 switches it off).

It reads only the axle heights, the pitch and the distance travelled (ground
speed x time): never a field model.
"""

from __future__ import annotations

import math
from bisect import bisect_left
from collections import deque
from dataclasses import dataclass


@dataclass(frozen=True)
class PreviewGeometry:
    """Where the wheels and the tine are (m), and how far ahead to act (s)."""

    wheelbase_m: float = 3.07131
    #: the tine tip behind the mid-wheelbase reference point (DESIGN.md: a = 2773.58 mm)
    tine_behind_mid_m: float = 2.77358
    #: act this far ahead: the dead times (0.39-0.48 s, Appendix E) and the linkage's own lag
    lead_s: float = 1.0
    highpass_s: float = 5.0
    #: the rear wheel's rebuilt ground counts this much in the front's: the rebuild from pitch is known only
    #: up to a shape repeating every wheelbase (its start is unknown), which this lets die away
    carry: float = 0.9
    #: samples of the ground kept (m of travel)
    keep_m: float = 12.0

    @property
    def front_to_tine_m(self) -> float:
        return 0.5 * self.wheelbase_m + self.tine_behind_mid_m


class Preview:
    """The rebuilt ground and the predicted depth change; ``step`` once per control step."""

    def __init__(self, geometry: PreviewGeometry | None = None, dt_s: float = 0.01) -> None:
        self.g = geometry or PreviewGeometry()
        self.dt_s = dt_s
        self.distance_m = 0.0
        self._x: deque[float] = deque()  # the front wheel's positions (m travelled)
        self._z: deque[float] = deque()  # the ground under it (mm, relative)
        self._mean = math.nan

    def reset(self) -> None:
        """Forget the ground (a new pass: the headland turn is not the ground ahead)."""
        self._x.clear()
        self._z.clear()
        self._mean = math.nan

    def _ground(self, x_m: float) -> float:
        """The rebuilt ground at ``x_m`` (interpolated); NaN before the first."""
        xs = self._x
        if not xs or x_m < xs[0]:
            return math.nan
        i = bisect_left(xs, x_m)
        if i >= len(xs):
            return self._z[-1]
        if i == 0 or xs[i] == x_m:
            return self._z[i]
        x0, x1 = xs[i - 1], xs[i]
        z0, z1 = self._z[i - 1], self._z[i]
        return z0 + (z1 - z0) * (x_m - x0) / (x1 - x0)

    def step(self, speed_m_s: float, pitch_deg: float) -> float:
        """Advance by the ground speed (m/s) over one step with the pitch
        (deg, forwards negative, from the axle heights): the predicted change
        of the tine's depth ``lead_s`` ahead (mm, deeper positive, high-passed);
        0.0 until a wheelbase of ground is rebuilt."""
        g = self.g
        if not (math.isfinite(speed_m_s) and math.isfinite(pitch_deg)) or speed_m_s <= 0.0:
            return 0.0
        self.distance_m += speed_m_s * self.dt_s
        x_f = self.distance_m
        rise = g.wheelbase_m * 1000.0 * math.sin(math.radians(pitch_deg))
        z_r = self._ground(x_f - g.wheelbase_m)
        # forwards pitch (negative) puts the front wheel's ground below the rear's
        z_f = (g.carry * z_r if math.isfinite(z_r) else 0.0) + rise
        if self._x and x_f <= self._x[-1]:
            return 0.0
        self._x.append(x_f)
        self._z.append(z_f)
        while self._x and self._x[0] < x_f - g.keep_m:
            self._x.popleft()
            self._z.popleft()
        if not math.isfinite(z_r):
            return 0.0
        # the tine's ground lead_s ahead, against the line through today's wheel contacts
        x_t = x_f - g.front_to_tine_m + speed_m_s * g.lead_s
        z_t = self._ground(x_t)
        if not math.isfinite(z_t):
            return 0.0
        # the line then: through the rear wheel's ground then (already rebuilt), at today's slope (the front
        # wheel's ground then is not yet known)
        behind_rear_m = g.tine_behind_mid_m - 0.5 * g.wheelbase_m
        z_r_then = self._ground(x_f - g.wheelbase_m + speed_m_s * g.lead_s)
        line = z_r_then + (z_r - z_f) / g.wheelbase_m * behind_rear_m
        d = z_t - line  # ground above the line: the tine runs deeper
        a = self.dt_s / g.highpass_s
        self._mean = d if not math.isfinite(self._mean) else self._mean + a * (d - self._mean)
        return d - self._mean
