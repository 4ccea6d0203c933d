"""The linkage controller: its core (:mod:`processing.controller.core`) and
its outputs (:mod:`processing.controller.outputs`), re-exported here."""

from __future__ import annotations

from processing.controller.core import ControllerCore
from processing.controller.outputs import (
    CLEAR_NS,
    IMPLAUSIBLE,
    LAW_CHAINS,
    LIFT_RATE_MM_S,
    PLAUSIBLE_MM,
    STALE_NS,
    CommandOut,
    DerivedOut,
    EventOut,
    Outputs,
)

__all__ = [
    "CLEAR_NS",
    "IMPLAUSIBLE",
    "LAW_CHAINS",
    "LIFT_RATE_MM_S",
    "PLAUSIBLE_MM",
    "STALE_NS",
    "CommandOut",
    "ControllerCore",
    "DerivedOut",
    "EventOut",
    "Outputs",
]
