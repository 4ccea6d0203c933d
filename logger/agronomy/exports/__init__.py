"""Exports of the agronomists' maps, one module per format."""

from __future__ import annotations

from logger.agronomy.exports.geojson import write_geojson
from logger.agronomy.exports.html import write_html
from logger.agronomy.exports.png import write_png

__all__ = ["write_geojson", "write_html", "write_png"]
