"""The map layers the page offers, and which of them a field's data has.

A cell layer is a column of the cell table (the same layers as ``tlog map``).
Layers that need the maps work (micro-relief, zones, interpolated surfaces)
are listed too, marked unavailable with the reason, until the database or the
maps module provides them; the page shows them greyed out.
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
    #: why the layer cannot be had from this tlog's data, when it cannot
    needs: str = ""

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
_MAPS_WORK = "needs the maps work (issue 14: surfaces, undulation and zones), not in this tlog yet"

#: every layer in the page's order
LAYERS: dict[str, Layer] = {
    name: Layer(
        name,
        col,
        _LABELS.get(name, label),
        _UNITS.get(name, ""),
        diverging=name == "depth-error",
        percent=name == "slip",
    )
    for name, (col, label) in MAP_LAYERS.items()
}
LAYERS["micro-relief"] = Layer("micro-relief", None, "micro-relief (elevation, field slope removed)", "m",
                               diverging=True, needs=_MAPS_WORK)  # fmt: skip
LAYERS["zones"] = Layer("zones", None, "management zones", "", needs=_MAPS_WORK)

#: layers drawn from cell columns
CELL_LAYERS = {k: v for k, v in LAYERS.items() if v.from_cells}
