"""The map layers the page offers, and which of them a field's data has.

A layer is drawn from the cells (a column of the cell table, the layers of
``tlog map``) or as a surface (the field's interpolated grid of
:mod:`processing.maps`: soil resistance, depth, elevation, micro-relief,
roughness, and the management zones), or both. The page greys out a layer the
data has not got (no cell with a value; no surface for a layer that has none,
or the field's recordings not at hand), with the reason.
"""

from __future__ import annotations

from dataclasses import dataclass

from logger.agronomy.maps import LAYERS as MAP_LAYERS
from storage.summary_db import cells_t


@dataclass(frozen=True)
class Layer:
    """One layer: its name in URLs, the cell column it maps, a label and a unit."""

    name: str
    column: str | None
    label: str
    unit: str
    #: colour scale centred on zero (blue below, red above)
    diverging: bool = False
    #: a fraction, shown as a percentage
    percent: bool = False
    #: why the layer cannot be drawn from the cells, when it cannot
    needs: str = ""
    #: the page layer's surface (a key of fieldmaps.SURFACE_OF), if it has one
    surface: bool = False

    @property
    def from_cells(self) -> bool:
        return self.column is not None and self.column in cells_t.c


_UNITS = {
    "soil-resistance": "kN",
    "draught": "kN",
    "specific-draught": "kN/m",
    "depth": "mm",
    "depth-error": "mm",
    "slip": "",
    "fuel": "L/ha",
    "altitude": "m",
    "pitch": "deg",
    "roughness": "mm",
    "sinkage": "mm",
}
_LABELS = {
    "soil-resistance": "soil resistance (draught at the reference depth)",
    "draught": "draught",
    "specific-draught": "specific draught",
    "depth": "depth",
    "depth-error": "depth error (depth − set depth)",
    "slip": "rear wheel slip",
    "fuel": "fuel",
    "altitude": "elevation (GNSS altitude)",
    "pitch": "pitch",
    "roughness": "axle-height roughness (RMS)",
    "sinkage": "sinkage",
}
_SURFACE_ONLY = "a surface only: show the surface"
_SURFACES = {"soil-resistance", "depth", "altitude", "micro-relief", "roughness", "zones"}

#: every layer in the page's order
LAYERS: dict[str, Layer] = {
    name: Layer(name, col, _LABELS.get(name, label), _UNITS.get(name, ""), diverging=name == "depth-error",
                percent=name == "slip", surface=name in _SURFACES)
    for name, (col, label) in MAP_LAYERS.items()
}  # fmt: skip
LAYERS["micro-relief"] = Layer("micro-relief", None, "micro-relief (elevation, field slope removed)", "mm",
                               diverging=True, needs=_SURFACE_ONLY, surface=True)  # fmt: skip
LAYERS["zones"] = Layer("zones", None, "management zones", "", needs=_SURFACE_ONLY, surface=True)

#: layers drawn from cell columns
CELL_LAYERS = {k: v for k, v in LAYERS.items() if v.from_cells}
#: layers drawn as surfaces
SURFACE_LAYERS = {k: v for k, v in LAYERS.items() if v.surface}
