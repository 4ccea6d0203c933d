"""Exports of a field's maps for GIS and farm software: GeoPackage (cells,
surface points, zones), GeoTIFF surfaces, variogram pictures and ISOXML
TaskData. Each names its cleaning, fitted exponent and method (metadata,
tags or attributes: :meth:`processing.maps.FieldMaps.provenance`)."""

from logger.agronomy.exports.geopackage import write_geopackage
from logger.agronomy.exports.geotiff import write_geotiffs
from logger.agronomy.exports.isoxml import DRAUGHT_DDI, write_taskdata
from logger.agronomy.exports.variogram_png import write_variogram_png

__all__ = ["DRAUGHT_DDI", "write_geopackage", "write_geotiffs", "write_taskdata", "write_variogram_png"]
