"""Exports of the agronomists' maps, one module per format: the database's
cells as GeoJSON, HTML and PNG (``tlog map``), and a field's maps for GIS and
farm software (``tlog export``): GeoPackage (cells, surface points, zones),
GeoTIFF surfaces, variogram pictures and ISOXML TaskData, each naming its
cleaning, fitted exponent and method (metadata, tags or attributes:
:meth:`processing.maps.FieldMaps.provenance`)."""

from __future__ import annotations

from logger.agronomy.exports.geojson import write_geojson
from logger.agronomy.exports.geopackage import write_geopackage
from logger.agronomy.exports.geotiff import write_geotiffs
from logger.agronomy.exports.html import write_html
from logger.agronomy.exports.isoxml import DRAUGHT_DDI, write_taskdata
from logger.agronomy.exports.png import write_png
from logger.agronomy.exports.variogram_png import write_variogram_png

__all__ = [
    "DRAUGHT_DDI",
    "write_geojson",
    "write_geopackage",
    "write_geotiffs",
    "write_html",
    "write_png",
    "write_taskdata",
    "write_variogram_png",
]
