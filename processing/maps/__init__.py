"""Maps an agronomist can trust: cells where the tine worked, a soil index
fitted to the field, stated cleaning, per-cell confidence, kriged surfaces
with their standard error, undulation and management zones. Pure: no I/O,
no clock (the exports in ``logger.agronomy.exports`` write the files).

The pipeline's names are loaded when first used: the pass summaries import
the light modules (lever arm, cleaning, cell confidence) without bringing in
the geostatistics."""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from processing.maps.field import FieldMaps, MapInputError, MapParams, WorkSamples, map_field

__all__ = ["FieldMaps", "MapInputError", "MapParams", "WorkSamples", "map_field"]


def __getattr__(name: str) -> Any:
    if name in __all__:
        from processing.maps import field

        return getattr(field, name)
    raise AttributeError(f"module 'processing.maps' has no attribute {name!r}")
