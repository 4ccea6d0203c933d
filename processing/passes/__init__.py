"""Passes: detection (:mod:`processing.passes.tracker`), per-pass summaries
and map cells (:mod:`processing.passes.summary`), re-exported here. Pure: the
live recorder and ``tlog reindex`` feed the same :class:`PassTracker` the same
messages in the same order and get the same rows."""

from __future__ import annotations

from processing.passes.summary import (
    CELL_FIELDS,
    DERIVED_FIELDS,
    STUDY_FIELDS,
    SUMMARY_FIELDS,
    Axle,
    Cell,
    PassParams,
    PassResult,
    PassSummary,
    TrackerCounts,
    soil_resistance_kn,
    summarise,
)
from processing.passes.tracker import CANDIDATE, GAP, IDLE, IN_PASS, PassTracker

__all__ = [
    "CANDIDATE",
    "CELL_FIELDS",
    "DERIVED_FIELDS",
    "GAP",
    "IDLE",
    "IN_PASS",
    "STUDY_FIELDS",
    "SUMMARY_FIELDS",
    "Axle",
    "Cell",
    "PassParams",
    "PassResult",
    "PassSummary",
    "PassTracker",
    "TrackerCounts",
    "soil_resistance_kn",
    "summarise",
]
