"""A simulated tractor in a simulated field: the ground truth tlog is tested on.

Pure physics: a seeded numpy generator, no clock, no I/O. The simulator
advances in chunks of 1 kHz samples and returns the true state (position,
linkage, depth, forces, loads, wheel speeds, fuel); :class:`SensorModel`
turns that into raw sensor signals through the inverse of each calibration,
with noise and injected faults.

It is an independent field, a package of its own beside ``processing`` (the
appliance's core): its ground truth comes from its own physics, never from
tlog's models (an import-linter contract in ``pyproject.toml`` and a test
that walks these modules' imports both say so). It shares
with tlog only instrument facts: the linkage geometry and its fitted angles,
the attachment coordinates, the sensor calibrations, and the tractor's
static facts. Its modules:

- :mod:`.specs`: every parameter of a run (soil, surface, tyres, hydraulics,
  the tractor's own hitch control, engine), with the fitted values marked.
- :mod:`.route`: passes joined by headland turns, driven with the implement
  raised.
- :mod:`.field`: soil resistance in space (smooth field plus compacted
  patches) and the surface's undulations; at large scale (FieldSpec.variation)
  soil zones, a gradient, moisture and a surface trend.
- :mod:`.physics`: draught from depth with the soil's own depth exponent
  and ASABE D497's speed term; the free body of implement and tractor (link
  forces along the links' lines of action, axle loads from the moments of
  soil force, weight and depth wheel about the rear contact); tyres whose
  rolling radius changes by a fraction of their deflection; slip from pull;
  fuel from ASABE D497.7's part-load specific fuel consumption.
- :mod:`.hydraulics`: per-direction dead times and rates, the drop into work,
  and the tractor's own position, draught and mixed control, or tlog's valve.
- :mod:`.tractor`: one chunk of truth, the depth with the study's IID error
  (tine compliance, the tine following the linkage with a lag, swing arms
  riding on clods).
- :mod:`.sensors`: raw signals and the RTK receiver.
- :mod:`.rig`: the simulated tractor as sensor chains, raw blocks as the
  hardware delivers them.

The harness that runs tlog's controller and models against it is the
``trials`` package beside it.
"""

from fieldsim.field import FieldModel
from fieldsim.hydraulics import Hitch
from fieldsim.route import Route
from fieldsim.sensors import GnssModel, RawChunk, SensorModel, local_to_wgs84
from fieldsim.specs import (
    BASE_RATE_HZ,
    DT_NS,
    DT_S,
    EARTH_RADIUS_M,
    FAULT_KINDS,
    UTC_EPOCH_NS,
    EngineSpec,
    Fault,
    FaultKind,
    FieldSpec,
    HitchMode,
    HitchSpec,
    HydraulicsSpec,
    SimSpec,
    SoilChange,
    SoilSpec,
    SurfaceSpec,
    TyreSpec,
    with_hitch,
)
from fieldsim.tractor import TractorSim
from fieldsim.truth import Truth

__all__ = [
    "BASE_RATE_HZ",
    "DT_NS",
    "DT_S",
    "EARTH_RADIUS_M",
    "FAULT_KINDS",
    "UTC_EPOCH_NS",
    "EngineSpec",
    "Fault",
    "FaultKind",
    "FieldModel",
    "FieldSpec",
    "GnssModel",
    "Hitch",
    "HitchMode",
    "HitchSpec",
    "HydraulicsSpec",
    "RawChunk",
    "Route",
    "SensorModel",
    "SimSpec",
    "SoilChange",
    "SoilSpec",
    "SurfaceSpec",
    "TractorSim",
    "Truth",
    "TyreSpec",
    "local_to_wgs84",
    "with_hitch",
]
