"""Smoothing: how many samples a span of milliseconds holds. The controller's
moving mean over its control steps is ``processing.controller.window._Window``."""

from __future__ import annotations


def samples_for_ms(ms: float, rate_hz: float) -> int:
    """Whole samples in a span of milliseconds at a rate (at least 1)."""
    return max(1, round(ms * rate_hz / 1000.0))
