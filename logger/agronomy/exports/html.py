"""The map as one self-contained HTML page: inline SVG, a legend, a scale bar
and a tooltip; nothing fetched."""

from __future__ import annotations

import html
import json
import os
from pathlib import Path

import numpy as np

from logger.agronomy.maps import (
    LAYERS,
    MapData,
    clean_value,
    colours,
    hex_colours,
    legend_stops,
    nice_step,
    project,
    ramp,
)


def write_html(d: MapData, path: str | os.PathLike[str], title: str) -> int:
    """One self-contained page: the cells in SVG coloured by the layer, a legend, a tooltip."""
    label = LAYERS[d.layer][1]
    n = len(d)
    paths: list[str] = []
    width_px, height_px, m_px = 1000, 200, 1.0
    if n:
        px, py, height_px, m_px = project(d, width_px, 20)
        cols = hex_colours(colours(d))
        pxr, pyr = np.round(px, 1).tolist(), np.round(py, 1).tolist()
        for i in range(n):
            a, b = pxr[i], pyr[i]
            paths.append(
                f'<path d="M{a[0]} {b[0]}L{a[1]} {b[1]}L{a[2]} {b[2]}L{a[3]} {b[3]}Z" fill="{cols[i]}" data-i="{i}"/>'
            )
    lut = ramp(d.layer)
    grad = "".join(
        f'<stop offset="{j / (lut.shape[0] - 1):.3f}" stop-color="#{int(r):02x}{int(g):02x}{int(b):02x}"/>'
        for j, (r, g, b) in enumerate(lut)
    )
    ticks = "".join(
        f'<text x="{20 + f * 300:.0f}" y="44" font-size="12" text-anchor="middle">{html.escape(t)}</text>'
        for f, t in legend_stops(d)
    )
    info = {
        "v": [clean_value(x) for x in d.values.tolist()],
        "pass": [int(x) for x in d.columns["pass_id"].tolist()] if n else [],
        "cell": [int(x) for x in d.columns["cell_index"].tolist()] if n else [],
    }
    # each cell's confidence, for the tooltip (cells of a database made before it have none)
    for key, col in (("conf", "confidence"), ("kept", "kept_samples"), ("src", "depth_source"),
                     ("rtk", "rtk_share"), ("faults", "faults_seen")):  # fmt: skip
        if n and col in d.columns:
            info[key] = [clean_value(x) for x in d.columns[col].tolist()]
    scale_m = nice_step(150 * m_px)
    scale_px = scale_m / m_px
    unplaced = f" &middot; {d.unplaced} cells without a position not drawn" if d.unplaced else ""
    doc = f"""<!DOCTYPE html>
<html lang="en"><head><meta charset="utf-8"><title>{html.escape(title)}</title>
<style>body{{font-family:sans-serif;margin:16px}}#tip{{position:fixed;pointer-events:none;background:#fff;
border:1px solid #888;padding:2px 6px;font-size:12px;display:none}}svg path:hover{{stroke:#000;stroke-width:1}}</style>
</head><body>
<h2>{html.escape(title)}</h2>
<p>{html.escape(label)} &middot; {n} cells{unplaced}</p>
<svg xmlns="http://www.w3.org/2000/svg" width="340" height="56" role="img" aria-label="legend">
<defs><linearGradient id="g">{grad}</linearGradient></defs>
<rect x="20" y="8" width="300" height="20" fill="url(#g)" stroke="#444"/>{ticks}</svg>
<div><svg id="map" xmlns="http://www.w3.org/2000/svg" width="{width_px}" height="{height_px}"
 viewBox="0 0 {width_px} {height_px}" style="border:1px solid #ccc;background:#fafafa">
<g shape-rendering="crispEdges">{"".join(paths)}</g>
<line x1="20" y1="{height_px - 8}" x2="{20 + scale_px:.1f}" y2="{height_px - 8}" stroke="#000" stroke-width="3"/>
<text x="20" y="{height_px - 12}" font-size="12">{scale_m:g} m</text></svg></div>
<div id="tip"></div>
<script>
const D={json.dumps(info, allow_nan=False)};
const tip=document.getElementById("tip");
document.getElementById("map").addEventListener("mousemove",e=>{{
 const i=e.target.dataset?e.target.dataset.i:undefined;
 if(i===undefined){{tip.style.display="none";return;}}
 const v=D.v[i];
 tip.textContent="pass "+D.pass[i]+", cell "+D.cell[i]+": "+(v===null?"no value":v.toPrecision(4))+
  (D.conf&&D.conf[i]?"; confidence "+D.conf[i]+" ("+D.kept[i]+" samples kept, depth "+D.src[i]+", RTK "+
   (D.rtk[i]===null?"-":Math.round(100*D.rtk[i])+" %")+", faults "+D.faults[i]+")":"");
 tip.style.left=(e.clientX+12)+"px";tip.style.top=(e.clientY+12)+"px";tip.style.display="block";
}});
</script></body></html>
"""
    Path(path).write_text(doc, encoding="utf-8")
    return n
