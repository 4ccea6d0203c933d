"""Maps an agronomist can trust: cells where the tine worked, a soil index
fitted to the field, stated cleaning, per-cell confidence, kriged surfaces
with their standard error, undulation and management zones. Pure: no I/O,
no clock (the exports in ``logger.agronomy.exports`` write the files)."""

from processing.maps.field import FieldMaps, MapInputError, MapParams, WorkSamples, map_field

__all__ = ["FieldMaps", "MapInputError", "MapParams", "WorkSamples", "map_field"]
