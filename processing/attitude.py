"""Tractor attitude and sinkage from the axle-height sensors, and the
rigid-body depth changes they cause at the implement.

Axle-height changes are taken from the static heights (FAH 940, RAH 704 mm in
the preset) and are positive when that end of the tractor moves down towards
the ground: ``d_fah_mm = static - measured``. With that, pitch is positive
nose-up (rear down) and negative when the tractor pitches forwards.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from processing._num import N, asin_deg, cos_deg, sin_deg

if TYPE_CHECKING:
    from processing.config import Config


def pitch_deg(d_fah_mm: N, d_rah_mm: N, wheelbase_mm: float) -> N:
    """Pitch sigma = asin(dRPH / Lwb), dRPH = dRAH - dFAH; forwards is negative."""
    return asin_deg((d_rah_mm - d_fah_mm) / wheelbase_mm)


def sinkage_mm(d_fah_mm: N, d_rah_mm: N) -> N:
    """Sinkage dRPS = dFAH + dRAH (mm); the mid-wheelbase point drops by half of it."""
    return d_fah_mm + d_rah_mm


def effective_wheelbase_mm(wheelbase_mm: float, pitch: N) -> N:
    """Wheelbase projected on the horizontal, Lwb cos sigma (mm)."""
    return wheelbase_mm * cos_deg(pitch)


def rigid_body_change_mm(pitch: N, a_mm: float, b_mm: float) -> N:
    """Vertical change (mm) at a point of the implement when the tractor pitches
    by ``pitch`` degrees about the mid-wheelbase reference point:
    a sin sigma - b (1 - cos sigma), signed like sigma."""
    return a_mm * sin_deg(pitch) - b_mm * (1.0 - cos_deg(pitch))


def tine_depth_change_mm(pitch: N, config: Config) -> N:
    """Change of tine-tip depth (mm) caused by pitch; forwards pitch makes it shallower."""
    imp = config.implement
    return rigid_body_change_mm(pitch, imp.tine_a_mm, imp.tine_b_mm)


def ball_height_change_mm(pitch: N, config: Config) -> N:
    """Change of the lower-link ball height h2 (mm) caused by pitch, signed like sigma."""
    imp = config.implement
    return rigid_body_change_mm(pitch, imp.ball_a_mm, imp.ball_b_mm)


def predicted_depth_mm(iid_mm: N, pitch: N, sinkage: N, config: Config) -> N:
    """Predicted implement depth (mm): quasi-static IID(alpha) corrected for
    pitch and for the drop of the mid-wheelbase point (half the sinkage)."""
    return iid_mm + tine_depth_change_mm(pitch, config) + 0.5 * sinkage


def aid_corrected_mm(aid_mm: N, pitch: N, config: Config) -> N:
    """Depth-wheel reading (mm) corrected for pitch: the tine tip sits
    ``depth_wheel_lever_mm`` behind the wheel, so pitch moves it by lever sin sigma."""
    return aid_mm + config.implement.depth_wheel_lever_mm * sin_deg(pitch)
