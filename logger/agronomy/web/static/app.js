/* tlog serve: the page. Hash routes: #/ (fields), #/field/ID, #/passes?..., #/pass/ID, #/compare?ids=...
   Everything comes from this server's /api/v1/; the map is Leaflet on a blank background (no tiles). */
"use strict";
(function () {
  const API = "/api/v1";
  const view = document.getElementById("view");
  const banner = document.getElementById("banner");
  const picked = new Set(JSON.parse(sessionStorage.getItem("tlog.picked") || "[]"));
  let map = null; // the one Leaflet map on screen

  // viridis (9 stops) and a blue-white-red diverging scale, as tlog map draws them
  const SEQ = [[68, 1, 84], [71, 44, 122], [59, 81, 139], [44, 113, 142], [33, 144, 141], [39, 173, 129],
    [92, 200, 99], [170, 220, 50], [253, 231, 37]];
  const DIV = [[33, 102, 172], [103, 169, 207], [247, 247, 247], [239, 138, 98], [178, 24, 43]];

  // --- helpers -----------------------------------------------------------------------------

  function h(tag, attrs, ...kids) {
    const e = document.createElement(tag);
    for (const k in attrs || {}) {
      const v = attrs[k];
      if (v === null || v === undefined || v === false) continue;
      if (k === "class") e.className = v;
      else if (k === "text") e.textContent = v;
      else if (k.startsWith("on")) e.addEventListener(k.slice(2), v);
      else if (k === "dataset") Object.assign(e.dataset, v);
      else e.setAttribute(k, v === true ? "" : v);
    }
    for (const c of kids.flat()) if (c !== null && c !== undefined && c !== false) e.append(c instanceof Node ? c : String(c));
    return e;
  }

  function qs(params) {
    const u = new URLSearchParams();
    for (const [k, v] of Object.entries(params || {})) {
      if (v === null || v === undefined || v === "") continue;
      if (Array.isArray(v)) v.forEach(x => u.append(k, x)); else u.append(k, v);
    }
    const s = u.toString();
    return s ? "?" + s : "";
  }

  async function api(path, params) {
    const r = await fetch(API + path + qs(params), { headers: { Accept: "application/json, application/geo+json" } });
    let body = null;
    try { body = await r.json(); } catch (e) { body = null; }
    if (!r.ok) {
      const msg = body ? (body.error || body.detail || r.statusText) : r.statusText;
      throw new Error(`${r.status}: ${typeof msg === "string" ? msg : JSON.stringify(msg)}`);
    }
    return body;
  }

  function showError(e) {
    banner.textContent = String(e.message || e);
    banner.hidden = false;
  }

  function num(v, d) {
    if (v === null || v === undefined || !isFinite(v)) return "–";
    const t = Number(v).toFixed(d === undefined ? 1 : d);
    return /^-0(\.0*)?$/.test(t) ? t.slice(1) : t;
  }
  function pct(v) { return v === null || v === undefined || !isFinite(v) ? "–" : (100 * v).toFixed(1); }
  function utc(s) { return s ? s.replace("T", " ").replace(/\.\d+Z$/, "").replace(/Z$/, "") : "–"; }

  function savePicked() {
    sessionStorage.setItem("tlog.picked", JSON.stringify([...picked]));
    const b = document.getElementById("pick-count");
    b.textContent = picked.size;
    b.hidden = picked.size === 0;
  }

  function colour(v, lo, hi, diverging) {
    if (v === null || v === undefined || !isFinite(v)) return "#a0a0a0";
    const lut = diverging ? DIV : SEQ;
    let f = (v - lo) / ((hi - lo) || 1);
    f = Math.min(1, Math.max(0, f)) * (lut.length - 1);
    const i = Math.min(Math.floor(f), lut.length - 2), w = f - i;
    const c = lut[i].map((x, k) => Math.round(x * (1 - w) + lut[i + 1][k] * w));
    return `rgb(${c[0]},${c[1]},${c[2]})`;
  }

  function gradient(diverging) {
    const lut = diverging ? DIV : SEQ;
    return "linear-gradient(to right," + lut.map((c, i) => `rgb(${c}) ${(100 * i / (lut.length - 1)).toFixed(0)}%`).join(",") + ")";
  }

  function fmtValue(v, layer) {
    if (v === null || v === undefined || !isFinite(v)) return "no value";
    if (layer.percent) return (100 * v).toFixed(1) + " %";
    const a = Math.abs(v);
    return (a >= 100 ? v.toFixed(0) : a >= 10 ? v.toFixed(1) : v.toFixed(2)) + (layer.unit ? " " + layer.unit : "");
  }

  // --- the map --------------------------------------------------------------------------------

  const NorthArrow = L.Control.extend({
    options: { position: "topright" },
    onAdd() {
      const d = L.DomUtil.create("div", "north");
      d.title = "north is up";
      d.dataset.testid = "north-arrow";
      d.innerHTML = '<svg width="30" height="42" viewBox="0 0 30 42" aria-label="north arrow">' +
        '<polygon points="15,3 24,30 15,24 6,30" fill="#1d2327"/><polygon points="15,3 15,24 6,30" fill="#6b777e"/>' +
        '<text x="15" y="40" text-anchor="middle" font-size="11" font-weight="700" font-family="sans-serif">N</text></svg>';
      return d;
    },
  });

  const Legend = L.Control.extend({
    options: { position: "bottomright" },
    onAdd() {
      this._div = L.DomUtil.create("div", "legend");
      this._div.dataset.testid = "legend";
      return this._div;
    },
    set(layer, range, extra) {
      const d = this._div;
      d.innerHTML = "";
      d.append(h("div", { text: layer.label + (layer.unit && !layer.percent ? ` (${layer.unit})` : layer.percent ? " (%)" : "") }));
      if (!range) { d.append(h("div", { class: "muted", text: "no values" })); return; }
      d.append(h("div", { class: "bar", style: "background:" + gradient(layer.diverging) }));
      const t = h("div", { class: "ticks" });
      for (let i = 0; i < 5; i++) {
        const v = range[0] + (range[1] - range[0]) * i / 4;
        t.append(h("span", { text: layer.percent ? (100 * v).toFixed(1) : Math.abs(v) >= 100 ? v.toFixed(0) : v.toFixed(1) }));
      }
      d.append(t);
      d.append(h("div", { class: "muted" }, h("span", { class: "nodata" }), "no value", extra ? " · " + extra : ""));
    },
  });

  function newMap(el) {
    if (map) { map.remove(); map = null; }
    map = L.map(el, { preferCanvas: true, attributionControl: false, zoomSnap: 0.25, maxZoom: 23, minZoom: 2 });
    map.setView([0, 0], 3);
    L.control.scale({ imperial: false, maxWidth: 160 }).addTo(map);
    new NorthArrow().addTo(map);
    map._legend = new Legend().addTo(map);
    window.tlogMap = map; // for the browser tests: where the cells are on screen
    return map;
  }

  function cellTooltip(p, layer, confidence) {
    const lines = [`<b>${fmtValue(p.value, layer)}</b>`, `pass ${p.pass_id}, cell ${p.cell_index}`];
    for (const k of confidence) if (k in p) lines.push(`${k.replace(/_/g, " ")}: ${p[k] === null ? "–" : p[k]}`);
    return lines.join("<br>");
  }

  function drawCells(m, fc, layer, group) {
    const [lo, hi] = fc.range || [0, 1];
    const conf = fc.confidence || [];
    const gj = L.geoJSON(fc, {
      style: f => ({ stroke: false, fillOpacity: 0.9, fillColor: colour(f.properties.value, lo, hi, layer.diverging) }),
      onEachFeature: (f, l) => l.bindTooltip(cellTooltip(f.properties, layer, conf), { sticky: true, className: "cell-tip" }),
    });
    gj.addTo(group);
    return gj;
  }

  // --- views ------------------------------------------------------------------------------------

  async function viewFields() {
    const fields = await api("/fields");
    view.append(h("h1", { text: "Fields" }));
    if (!fields.length) {
      view.append(h("p", { class: "note", text: "No passes in this database yet. `tlog record` writes them as it records; `tlog reindex` builds them from recordings." }));
      return;
    }
    const grid = h("div", { class: "fields", dataset: { testid: "field-list" } });
    for (const f of fields) {
      grid.append(h("a", { class: "card field-card", href: `#/field/${f.id}`, dataset: { testid: "field", field: f.label } },
        h("h2", { text: f.label }),
        h("dl", { class: "kv" },
          f.farm ? [h("dt", { text: "farm" }), h("dd", { text: f.farm })] : [],
          h("dt", { text: "passes" }), h("dd", { text: f.passes }),
          h("dt", { text: "area" }), h("dd", { dataset: { testid: "field-area" }, text: f.boundary ? num(f.area_ha, 2) + " ha (boundary)" : "no boundary" }),
          h("dt", { text: "area worked" }), h("dd", { text: num(f.worked_area_ha, 2) + " ha" }),
          h("dt", { text: "seasons" }), h("dd", { dataset: { testid: "field-seasons" },
            text: (f.seasons || []).map(x => `${x.season} (${x.passes})`).join(", ") || "–" }),
          h("dt", { text: "first" }), h("dd", { text: utc(f.first_utc) }),
          h("dt", { text: "last" }), h("dd", { text: utc(f.last_utc) }))));
    }
    view.append(grid);
  }

  function exportButtons(exports, params, testid) {
    const box = h("div", { class: "downloads", dataset: { testid: testid || "downloads" } });
    for (const e of exports) {
      if (e.available) {
        box.append(h("a", { class: "btn ghost", href: API + "/exports/" + e.kind + qs(params), download: "",
          dataset: { testid: "download-" + e.kind } }, "⤓ " + e.label));
      } else {
        box.append(h("span", { class: "btn disabled", title: e.note, dataset: { testid: "download-" + e.kind } }, e.label));
      }
    }
    return box;
  }

  // categorical colours for zones (colour-blind safe)
  const ZONE = ["#1b9e77", "#d95f02", "#7570b3", "#e7298a", "#66a61e", "#e6ab02", "#a6761d", "#666666"];

  function okIn(l, mode) { return mode === "surface" ? l.surface_available : l.available; }
  function whyNot(l, mode) { return mode === "surface" ? l.surface_reason : l.reason; }

  function drawSurface(m, fc, layer, group) {
    const [lo, hi] = fc.range || [0, 1];
    const zones = fc.kind === "zones";
    const gj = L.geoJSON(fc, {
      style: f => ({ stroke: false, fillOpacity: 0.85,
        fillColor: zones ? ZONE[(f.properties.value - 1) % ZONE.length] : colour(f.properties.value, lo, hi, layer.diverging) }),
      onEachFeature: (f, l) => {
        const p = f.properties;
        const u = fc.unit ? " " + fc.unit : "";
        l.bindTooltip(zones ? `<b>zone ${p.value}</b>` : `<b>${num(p.value, 2)}${u}</b><br>standard error ${num(p.stderr, 2)}${u}`,
          { sticky: true, className: "cell-tip" });
      },
    });
    gj.addTo(group);
    return gj;
  }

  function zoneLegend(m, fc) {
    const d = m._legend._div;
    d.innerHTML = "";
    d.append(h("div", { text: "management zones" }));
    for (const z of fc.zones || []) {
      const means = Object.entries(z.mean).map(([k, v]) => `${k.replace(/_/g, " ")} ${num(v, 1)}`).join(", ");
      d.append(h("div", { class: "row", style: "gap:.4rem;min-height:0" },
        h("span", { class: "nodata", style: `background:${ZONE[(z.zone - 1) % ZONE.length]}` }),
        `zone ${z.zone}: ${num(z.area_ha, 2)} ha · ${means}`));
    }
  }

  async function viewField(id, q) {
    const d = await api(`/fields/${id}`);
    const f = d.field;
    const layers = d.layers;
    const mode0 = q.get("show") === "surface" ? "surface" : "cells";
    const firstOk = (layers.find(l => okIn(l, mode0)) || {}).name;
    const state = { layer: q.get("layer") || firstOk, season: q.get("season") || "", outlines: q.get("outlines") !== "0", mode: mode0 };
    view.append(h("h1", {}, f.label, h("span", { class: "muted", text: ` · ${f.passes} passes · `
      + (f.boundary ? `${num(f.area_ha, 2)} ha, ${num(f.worked_area_ha, 2)} ha worked` : `${num(f.worked_area_ha, 2)} ha worked`) })));
    const seasonOf = y => (f.seasons || []).find(x => String(x.season) === String(y));
    const page = h("div", { class: "field-page" });
    const panel = h("div", { class: "panel" });
    const mapEl = h("div", { class: "map", id: "map", dataset: { testid: "map" } });
    page.append(panel, mapEl);
    view.append(page);

    const layerBox = h("div", { class: "card" });
    const list = h("div", { class: "layers", role: "radiogroup", dataset: { testid: "layers" } });
    const inputs = {};
    for (const l of layers) {
      const input = h("input", { type: "radio", name: "layer", value: l.name, checked: l.name === state.layer });
      input.addEventListener("change", () => { state.layer = l.name; go().catch(showError); });
      inputs[l.name] = input;
      list.append(h("label", { dataset: { testid: "layer-" + l.name } }, input, l.label));
    }
    function markLayers() {
      for (const l of layers) {
        const ok = okIn(l, state.mode);
        const lab = inputs[l.name].parentElement;
        inputs[l.name].disabled = !ok;
        lab.className = ok ? "" : "off";
        lab.title = ok ? (state.mode === "surface" ? "interpolated surface" : `${l.cells} cells`) : whyNot(l, state.mode);
        lab.dataset.available = ok ? "1" : "0";
      }
    }
    const anySurface = layers.some(l => l.surface_available);
    const surfaceWhy = (layers.find(l => l.surface) || {}).surface_reason || "";
    const modeInput = (value, label, ok, why) => {
      const input = h("input", { type: "radio", name: "display", value, checked: state.mode === value, disabled: !ok,
        dataset: { testid: "show-" + value } });
      input.addEventListener("change", () => {
        state.mode = value;
        const cur = layers.find(l => l.name === state.layer);
        if (!cur || !okIn(cur, state.mode)) state.layer = (layers.find(l => okIn(l, state.mode)) || {}).name;
        if (state.layer) inputs[state.layer].checked = true;
        markLayers();
        go().catch(showError);
      });
      return h("label", { class: ok ? "" : "muted", title: ok ? "" : why }, input, " " + label);
    };
    layerBox.append(h("h2", { text: "Show" }), h("div", { class: "row", dataset: { testid: "show" } },
      modeInput("cells", "the cells", true, ""),
      modeInput("surface", "a surface", anySurface, surfaceWhy)));
    if (!anySurface && surfaceWhy) layerBox.append(h("p", { class: "note", text: "surfaces: " + surfaceWhy }));
    layerBox.append(h("h2", { text: "Layer" }), list);
    markLayers();
    const outl = h("input", { type: "checkbox", checked: state.outlines, dataset: { testid: "outlines" } });
    outl.addEventListener("change", () => { state.outlines = outl.checked; go().catch(showError); });
    layerBox.append(h("label", { class: "row" }, outl, "pass outlines"));
    panel.append(layerBox);

    const seasonSel = h("select", { dataset: { testid: "season" } }, h("option", { value: "", text: "all seasons" }),
      d.seasons.map(y => h("option", { value: y, text: y, selected: String(y) === state.season })));
    seasonSel.addEventListener("change", () => { state.season = seasonSel.value; go().catch(showError); });
    panel.append(h("div", { class: "card" }, h("h2", { text: "Season" }), seasonSel));

    if (d.seasons.length > 1) {
      const a = h("select", { dataset: { testid: "season-a" } }, d.seasons.map(y => h("option", { value: y, text: y })));
      const b = h("select", { dataset: { testid: "season-b" } }, d.seasons.map((y, i) => h("option", { value: y, text: y, selected: i === d.seasons.length - 1 })));
      const btn = h("button", { dataset: { testid: "compare-seasons" }, onclick: () => {
        location.hash = `#/compare?field_id=${id}&a_year=${a.value}&b_year=${b.value}&layer=${state.layer}`;
      } }, "Compare");
      panel.append(h("div", { class: "card" }, h("h2", { text: "Two seasons" }), h("div", { class: "row" }, a, "→", b, btn)));
    }
    const dl = h("div", { class: "card" }, h("h2", { text: "Download" }));
    panel.append(dl);
    const status = h("p", { class: "note", dataset: { testid: "map-status" } });
    panel.append(status);

    const m = newMap(mapEl);
    const cellsGroup = L.layerGroup().addTo(m);
    const outlineGroup = L.layerGroup().addTo(m);
    let fitted = false;
    if (f.boundary) {
      const bfc = await api(`/fields/${id}/boundary`);
      const bl = L.geoJSON(bfc, { style: { color: "#c2185b", weight: 2.5, fill: false }, interactive: false }).addTo(m);
      mapEl.dataset.boundary = bfc.count;
      if (bfc.count) { m.fitBounds(bl.getBounds(), { padding: [20, 20] }); fitted = true; }
    }
    if (f.bounds) { m.fitBounds(f.bounds, { padding: [20, 20] }); }
    let seq = 0; // the newest request wins when layers are switched quickly

    async function go() {
      const mine = ++seq;
      const season = state.season;
      const sn = seasonOf(season);
      const since = sn ? sn.start_utc : null, until = sn ? sn.end_utc : null;
      const qp = new URLSearchParams({ layer: state.layer || "", show: state.mode, season: season, outlines: state.outlines ? "1" : "0" });
      history.replaceState(null, "", `#/field/${id}?${qp}`);
      const fieldEx = d.exports.filter(e => e.scope === "field"), selEx = d.exports.filter(e => e.scope !== "field");
      dl.replaceChildren(h("h2", { text: "Download" }),
        h("p", { class: "note", text: "the field's maps (from its recordings)" }), exportButtons(fieldEx, { field_id: id }, "downloads-field"),
        h("p", { class: "note", text: "its passes" + (season ? ` in ${season}` : "") + " (from the database)" }),
        exportButtons(selEx, { field_id: id, since, until }));
      const layer = layers.find(l => l.name === state.layer);
      if (!layer || !okIn(layer, state.mode)) {
        cellsGroup.clearLayers(); outlineGroup.clearLayers();
        status.textContent = state.mode === "surface" ? "no surface for this field" : "no layer with values for this field";
        return;
      }
      const surface = state.mode === "surface";
      status.textContent = surface ? `making the field's maps from its recordings (the first time takes a while)…` : "loading " + layer.label + "…";
      mapEl.dataset.layer = "";
      const [fc, ol] = await Promise.all([
        surface ? api(`/fields/${id}/surfaces/${layer.name}`) : api(`/fields/${id}/layers/${layer.name}`, { since, until }),
        state.outlines ? api(`/fields/${id}/outlines`, { since, until }) : Promise.resolve(null),
      ]);
      if (mine !== seq) return;
      cellsGroup.clearLayers(); outlineGroup.clearLayers();
      const gj = surface ? drawSurface(m, fc, layer, cellsGroup) : drawCells(m, fc, layer, cellsGroup);
      if (ol) {
        L.geoJSON(ol, {
          style: { color: "#1d2327", weight: 1.5, opacity: 0.8, dashArray: "4 3" },
          onEachFeature: (feat, l) => {
            const p = feat.properties;
            l.bindTooltip(`pass ${p.id} (#${p.number}) · ${utc(p.start_utc)} · ${p.work_mode}`, { sticky: true });
            l.on("click", () => { location.hash = `#/pass/${p.id}`; });
          },
        }).addTo(outlineGroup);
      }
      if (surface && fc.kind === "zones") zoneLegend(m, fc);
      else if (surface) m._legend.set(Object.assign({}, layer, { unit: fc.unit, percent: false }), fc.range, `${fc.grid_m} m grid`);
      else m._legend.set(layer, fc.range, fc.unplaced ? `${fc.unplaced} cells without a position` : "");
      if (!fitted && fc.features.length) { m.fitBounds(gj.getBounds(), { padding: [20, 20] }); fitted = true; }
      if (fc.outside_boundary) status.dataset.clipped = fc.outside_boundary;
      status.textContent = surface ? `${fc.count} grid squares of ${fc.grid_m} m · ${fc.method}`
        : `${fc.count} cells · ${layer.label}` + (fc.unplaced ? ` · ${fc.unplaced} without a position, not drawn` : "");
      mapEl.dataset.layer = layer.name;
      mapEl.dataset.show = state.mode;
      mapEl.dataset.cells = fc.features.length;
    }
    await go();
    view.append(h("h2", { text: "Passes on this field" }));
    const tableBox = h("div");
    view.append(tableBox);
    await passTable(tableBox, { field_id: id }, false);
  }

  // the pass table: filters and sorts like the API (the API does the work)
  const COLS = [
    ["", "pick"], ["id", "id"], ["tractor", "tractor"], ["field", "field"], ["start (UTC)", "t_start_ns"], ["min", "duration_s"],
    ["m", "distance_m"], ["ha", "area_ha"], ["mode", "work_mode"], ["hitch", null], ["set mm", "set_depth_mm"],
    ["depth mm", "depth_mm_mean"], ["Fx kN", "fx_kn_mean"], ["slip r %", "slip_rear_mean"], ["L/ha", "fuel_l_ha"],
    ["in band %", "in_band_share"], ["SR kN", "soil_resistance_kn"], ["faults", "faults"],
  ];

  function cell(p, key) {
    switch (key) {
      case "pick": {
        const c = h("input", { type: "checkbox", checked: picked.has(p.id), "aria-label": "pick pass " + p.id, dataset: { testid: "pick-" + p.id } });
        c.addEventListener("click", ev => ev.stopPropagation());
        c.addEventListener("change", () => { if (c.checked) picked.add(p.id); else picked.delete(p.id); savePicked(); });
        return h("td", {}, c);
      }
      case "field": return h("td", { class: "l", text: p.field || "–" });
      case "tractor": return h("td", { class: "l", text: p.tractor || "–", dataset: { testid: "tractor" } });
      case "t_start_ns": return h("td", { class: "l", text: utc(p.start_utc) });
      case "duration_s": return h("td", { text: num(p.duration_s / 60, 1) });
      case "distance_m": return h("td", { text: num(p.distance_m, 0) });
      case "area_ha": return h("td", { text: num(p.area_ha, 3) });
      case "work_mode": return h("td", { class: "l", text: p.work_mode });
      case null: return h("td", { class: "l", text: p.hitch });
      case "set_depth_mm": case "depth_mm_mean": return h("td", { text: num(p[key], 0) });
      case "slip_rear_mean": case "in_band_share": return h("td", { text: pct(p[key]) });
      case "faults": case "id": return h("td", { text: p[key] });
      default: return h("td", { text: num(p[key], 1) });
    }
  }

  async function passTable(box, fixed, withFilters, q) {
    q = q || new URLSearchParams();
    const st = { sort: q.get("sort") || "t_start_ns", order: q.get("order") || "asc", offset: +(q.get("offset") || 0), limit: 100 };
    const filters = {};
    for (const k of ["field_id", "tractor", "since", "until", "mode", "hitch", "set_depth_min_mm", "set_depth_max_mm", "depth_min_mm", "depth_max_mm"]) {
      if (q.get(k)) filters[k] = q.get(k);
    }
    Object.assign(filters, fixed);
    box.innerHTML = "";
    if (withFilters) {
      const [fields, tractors] = await Promise.all([api("/fields"), api("/tractors")]);
      const form = h("form", { class: "filters card", dataset: { testid: "filters" } });
      const inp = (name, label, type, extra) => h("label", {}, label,
        h("input", Object.assign({ name, type: type || "text", value: filters[name] || "" }, extra || {})));
      const sel = (name, label, opts) => h("label", {}, label, h("select", { name },
        opts.map(([v, t]) => h("option", { value: v, text: t, selected: String(filters[name] || "") === String(v) }))));
      form.append(
        sel("field_id", "field", [["", "all"], ...fields.map(f => [f.id, f.label])]),
        sel("tractor", "tractor", [["", "all"], ...tractors.map(t => [t.tractor, t.tractor])]),
        inp("since", "from (UTC)", "date"), inp("until", "before (UTC)", "date"),
        sel("mode", "work mode", [["", "all"], ["depth", "depth"], ["fuel", "fuel"], ["work-rate", "work-rate"]]),
        sel("hitch", "hitch", [["", "all"], ["tlog", "tlog"], ["position", "position"], ["draught", "draught"], ["mixed", "mixed"], ["unknown", "unknown"]]),
        inp("set_depth_min_mm", "set depth ≥ mm", "number", { min: 0, max: 2000, step: "any" }),
        inp("set_depth_max_mm", "set depth ≤ mm", "number", { min: 0, max: 2000, step: "any" }),
        inp("depth_min_mm", "depth ≥ mm", "number", { step: "any" }), inp("depth_max_mm", "depth ≤ mm", "number", { step: "any" }),
        h("button", { type: "submit", dataset: { testid: "apply-filters" } }, "Filter"));
      form.addEventListener("submit", ev => {
        ev.preventDefault();
        const p = new URLSearchParams();
        for (const [k, v] of new FormData(form)) if (v) p.set(k, v);
        p.set("sort", st.sort); p.set("order", st.order);
        location.hash = "#/passes?" + p.toString();
      });
      box.append(form);
    }
    const info = h("p", { class: "note" });
    const wrap = h("div", { class: "table-wrap" });
    const pager = h("div", { class: "pager" });
    const actions = h("div", { class: "row" },
      h("button", { dataset: { testid: "compare-picked" }, onclick: () => {
        if (picked.size < 2) { showError(new Error("pick two or more passes to compare (the boxes in the first column)")); return; }
        location.hash = "#/compare?ids=" + [...picked].join(",");
      } }, "Compare picked passes"),
      h("button", { class: "ghost", onclick: () => { picked.clear(); savePicked(); render(); } }, "Clear picks"));
    box.append(info, wrap, pager, actions);

    async function load() {
      const params = Object.assign({}, filters, { sort: st.sort, order: st.order, limit: st.limit, offset: st.offset });
      const r = await api("/passes", params);
      const thead = h("tr", {}, COLS.map(([title, key]) => {
        const sortable = key && key !== "pick";
        const th = h("th", { class: (sortable ? "sortable " : "") + (key === st.sort ? "sorted " + st.order : "") +
          (["tractor", "field", "t_start_ns", "work_mode", null].includes(key) ? " l" : ""), text: title, dataset: { sort: key || "" } });
        if (sortable) th.addEventListener("click", () => {
          if (st.sort === key) st.order = st.order === "asc" ? "desc" : "asc"; else { st.sort = key; st.order = "asc"; }
          st.offset = 0;
          if (withFilters) {
            const p = new URLSearchParams(location.hash.split("?")[1] || "");
            p.set("sort", st.sort); p.set("order", st.order); p.delete("offset");
            history.replaceState(null, "", "#/passes?" + p.toString());
          }
          load().catch(showError);
        });
        return th;
      }));
      const rows = r.passes.map(p => {
        const tr = h("tr", { class: "clickable", dataset: { testid: "pass-row", id: p.id } }, COLS.map(([, key]) => cell(p, key)));
        tr.addEventListener("click", () => { location.hash = `#/pass/${p.id}`; });
        return tr;
      });
      wrap.replaceChildren(h("table", { dataset: { testid: "pass-table" } }, h("thead", {}, thead), h("tbody", {}, rows)));
      info.textContent = r.total ? `${r.total} passes; ${r.offset + 1}–${r.offset + r.passes.length} shown` : "no passes match";
      pager.replaceChildren(
        h("button", { class: "ghost", disabled: st.offset === 0, onclick: () => { st.offset = Math.max(0, st.offset - st.limit); load().catch(showError); } }, "‹ previous"),
        h("button", { class: "ghost", disabled: st.offset + st.limit >= r.total, onclick: () => { st.offset += st.limit; load().catch(showError); } }, "next ›"));
    }
    await load();
  }

  function ago(iso) {
    if (!iso) return "never";
    const s = Math.max(0, (Date.now() - Date.parse(iso)) / 1000);
    return s < 120 ? `${s.toFixed(0)} s ago` : s < 7200 ? `${(s / 60).toFixed(0)} min ago` : `${(s / 3600).toFixed(1)} h ago`;
  }

  // the fleet: what the office knows of each tractor (as `tlog fleet status` says), and its newest pass
  async function viewFleet() {
    const [tractors, info] = await Promise.all([api("/tractors"), api("/info")]);
    view.append(h("h1", { text: "Tractors" }));
    if (!info.office) view.append(h("p", { class: "note", text: "Not an office database: each tractor's passes only (the link and the sync are known at the office)." }));
    if (!tractors.length) { view.append(h("p", { class: "note", text: "No tractor has passes here yet." })); return; }
    const n = v => v === null || v === undefined ? "?" : String(v);
    const head = h("tr", {}, ["tractor", "link", "last seen", "files waiting", "MB waiting", "passes waiting", "passes", "newest pass", "files held", "live missing"]
      .map((t, i) => h("th", { class: i === 0 || i === 1 || i === 7 ? "l" : "", text: t })));
    const rows = tractors.map(t => {
      const o = t.office || {};
      const np = t.newest_pass;
      const link = np ? h("a", { href: `#/pass/${np.id}`, text: `${np.field || "(no field)"} #${np.number}, ended ${utc(np.end_utc)}` }) : "–";
      return h("tr", { dataset: { testid: "tractor-row", tractor: t.tractor } },
        h("td", { class: "l" }, h("a", { href: `#/passes?tractor=${encodeURIComponent(t.tractor)}`, text: t.tractor })),
        h("td", { class: "l", text: t.office ? o.link + (o.link_downs ? ` (${o.link_downs} drops)` : "") : "–" }),
        h("td", { text: t.office ? ago(o.last_seen_utc) : "–" }),
        h("td", { text: t.office ? n(o.pending_files) : "–" }),
        h("td", { text: t.office ? (o.pending_bytes === null ? "?" : (o.pending_bytes / 1e6).toFixed(1)) : "–" }),
        h("td", { text: t.office ? n(o.pending_passes) : "–" }),
        h("td", { text: t.passes }),
        h("td", { class: "l" }, link),
        h("td", { text: t.office ? o.files : "–" }),
        h("td", { text: t.office ? o.live_missing : "–" }));
    });
    view.append(h("div", { class: "table-wrap" }, h("table", { dataset: { testid: "fleet-table" } }, h("thead", {}, head), h("tbody", {}, rows))));
  }

  async function viewPasses(q) {
    view.append(h("h1", { text: "Passes" }));
    const box = h("div");
    view.append(box);
    await passTable(box, {}, true, q);
  }

  const SUMMARY = [
    ["pass", [["tractor", "tractor", "t"], ["field", "field", "t"], ["pass in session", "number", "t"], ["start (UTC)", "start_utc", "utc"], ["end (UTC)", "end_utc", "utc"],
      ["duration", "duration_s", "s"], ["distance", "distance_m", "m"], ["area", "area_ha", "ha"], ["mean speed", "speed_mean_m_s", "m/s"],
      ["hitch", "hitch", "t"], ["ended by", "ended_by", "t"], ["file", "file", "t"]]],
    ["depth", [["work mode", "work_mode", "t"], ["set depth", "set_depth_mm", "mm"], ["band", "band", "band"],
      ["depth (controller)", "depth_mm_mean", "mm"], ["AID mean", "aid_mm_mean", "mm"], ["AID std", "aid_mm_std", "mm"],
      ["IID mean", "iid_mm_mean", "mm"], ["inside the band", "in_band_share", "%"]]],
    ["draught and power", [["Fx mean", "fx_kn_mean", "kN"], ["Fx std", "fx_kn_std", "kN"], ["Fx max", "fx_kn_max", "kN"],
      ["specific draught", "specific_draught_kn_m", "kN/m"], ["soil resistance", "soil_resistance_kn", "kN"],
      ["drawbar power", "dbp_kw_mean", "kW"], ["drawbar energy", "drawbar_energy_kwh", "kWh"], ["PDE", "pde_mean", "%"]]],
    ["slip and fuel", [["rear slip", "slip_rear_mean", "%"], ["front slip", "slip_front_mean", "%"], ["fuel", "fuel_l", "L"],
      ["fuel per hectare", "fuel_l_ha", "L/ha"], ["drawbar kWh/L", "drawbar_kwh_l", "kWh/L"], ["work rate", "work_rate_ha_h", "ha/h"],
      ["faults", "faults", "t"], ["fault inputs", "fault_names", "t"]]],
  ];

  function summaryValue(s, key, unit) {
    const v = s[key];
    if (unit === "t") return v === null || v === undefined || v === "" ? "–" : String(v);
    if (unit === "utc") return utc(v);
    if (unit === "band") return s.band_lo_mm === null ? "–" : `${num(s.band_lo_mm, 0)}–${num(s.band_hi_mm, 0)} mm`;
    if (unit === "%") return pct(v) + " %";
    const d = unit === "ha" ? 3 : unit === "mm" || unit === "m" || unit === "s" ? 0 : 2;
    return num(v, d) + " " + unit;
  }

  async function viewPass(id) {
    const d = await api(`/passes/${id}`, { points: 600 });
    const s = d.summary;
    view.append(h("h1", {}, `Pass ${s.id}`, h("span", { class: "muted", text: ` · ${s.field || "(no field)"} · ${utc(s.start_utc)} · ${s.work_mode}` })));
    const page = h("div", { class: "pass-page" });
    const charts = h("div", { class: "charts", dataset: { testid: "charts" } });
    const side = h("div", { class: "panel" });
    page.append(charts, side);
    view.append(page);
    const ser = d.series;
    if (ser.available) {
      const x = ser.distance_m;
      TlogChart.line(charts, { title: "Depth against its band", testid: "chart-depth", x, xLabel: "m along the pass", yLabel: "mm", unit: "mm",
        band: { lo: ser.band_lo_mm, hi: ser.band_hi_mm, label: `${s.work_mode} band`, color: "#2b6d3f" },
        envelope: { lo: ser.depth_mm_min, hi: ser.depth_mm_max },
        series: [{ y: ser.depth_mm, label: "depth (controller)", color: "#1b4f9c", width: 2 },
          { y: ser.aid_mm, label: "depth wheel", color: "#e07b00", width: 1.2 },
          { y: ser.iid_mm, label: "predicted", color: "#7a7a7a", width: 1.2, dash: "4 3" },
          { y: ser.set_depth_mm, label: "set", color: "#2b6d3f", width: 1, dash: "2 2" }] });
      TlogChart.line(charts, { title: "Draught", testid: "chart-draught", x, xLabel: "m along the pass", yLabel: "kN", unit: "kN",
        envelope: { lo: ser.fx_kn_min, hi: ser.fx_kn_max }, series: [{ y: ser.fx_kn, label: "Fx", color: "#9c2f1b", width: 2 }] });
      TlogChart.line(charts, { title: "Wheel slip", testid: "chart-slip", x, xLabel: "m along the pass", yLabel: "%", percent: true,
        series: [{ y: ser.slip_rear, label: "rear", color: "#5b3a9c", width: 2 }, { y: ser.slip_front, label: "front", color: "#c080d0", width: 1.4 }] });
      TlogChart.line(charts, { title: "Fuel", testid: "chart-fuel", x, xLabel: "m along the pass", yLabel: "L/h", unit: "L/h",
        series: [{ y: ser.fuel_l_h, label: "fuel rate", color: "#0e7c7b", width: 2 }] });
      charts.append(h("p", { class: "note", text: `${ser.samples} controller samples (50 Hz) from ${ser.files.join(", ")}${ser.copy === "synced" ? " (the office's synced copy)" : ser.copy === "live" ? " (the office's live recording)" : ""}, shown as ${ser.points} points (mean per point; shaded: min–max)` }));
    } else {
      charts.append(h("div", { class: "card", dataset: { testid: "no-series" } }, h("h2", { text: "No time series" }), h("p", { text: ser.reason })));
    }
    const mapCard = h("div", { class: "card" }, h("h2", { text: "Cells (depth)" }));
    const mapEl = h("div", { class: "map small", dataset: { testid: "pass-map" } });
    mapCard.append(mapEl);
    charts.append(mapCard);

    const sum = h("div", { class: "card summary", dataset: { testid: "summary" } });
    for (const [title, rows] of SUMMARY) {
      sum.append(h("h2", { text: title }), h("table", {}, h("tbody", {}, rows.map(([label, key, unit]) =>
        h("tr", {}, h("td", { text: label }), h("td", { text: summaryValue(s, key, unit) }))))));
    }
    const pickBtn = h("button", { class: picked.has(s.id) ? "ghost" : "", dataset: { testid: "pick-this" }, onclick: () => {
      if (picked.has(s.id)) picked.delete(s.id); else picked.add(s.id);
      savePicked(); pickBtn.textContent = picked.has(s.id) ? "Picked for comparison ✓" : "Pick for comparison";
    } }, picked.has(s.id) ? "Picked for comparison ✓" : "Pick for comparison");
    const exports = await api("/exports");
    side.append(h("div", { class: "card" }, h("div", { class: "row" }, pickBtn,
      h("a", { class: "btn ghost", href: "#/compare" }, "Compare…")), h("h2", { text: "Download this pass" }), exportButtons(exports.filter(e => e.scope !== "field"), { pass_id: s.id })), sum);

    const m = newMap(mapEl);
    const fc = await api(`/passes/${id}/cells`, { layer: "depth" });
    const layer = { name: "depth", label: "depth", unit: "mm", diverging: false, percent: false };
    const gj = drawCells(m, fc, layer, m);
    m._legend.set(layer, fc.range, "");
    // the pass's track (the GNSS antenna's path, simplified to 0.1 m) over its cells
    const track = (s.track_wkt || "").replace(/^LINESTRING\(|\)$/g, "").split(",").filter(Boolean)
      .map(p => p.trim().split(/\s+/).map(Number)).map(([lon, lat]) => [lat, lon]);
    if (track.length >= 2) {
      const line = L.polyline(track, { color: "#222", weight: 2, dashArray: "5 4" }).addTo(m);
      line.bindTooltip(`track: ${track.length} points`);
      mapEl.dataset.track = track.length;
    }
    if (fc.features.length) m.fitBounds(gj.getBounds(), { padding: [10, 10] });
    else mapEl.replaceChildren(h("p", { class: "note", text: "this pass has no GNSS position: no cells on the map" }));
  }

  async function viewCompare(q) {
    let ids = (q.get("ids") || "").split(",").filter(Boolean).map(Number);
    if (!ids.length && !q.get("field_id")) ids = [...picked];
    view.append(h("h1", { text: "Compare" }));
    if (q.get("field_id")) return compareSeasons(q);
    if (ids.length < 2) {
      view.append(h("p", { class: "note", text: "Pick two or more passes in a pass table (the boxes in its first column), or compare two seasons from a field's page." }));
      return;
    }
    const d = await api("/compare", { ids });
    const page = h("div", { class: "compare-page" });
    const left = h("div", { class: "panel" }), right = h("div", { class: "panel" });
    page.append(left, right);
    view.append(page);
    const head = h("tr", {}, h("th", { class: "l", text: "" }), d.passes.map((p, i) =>
      h("th", {}, h("a", { href: `#/pass/${p.id}`, text: `pass ${p.id}` }), h("div", { class: "muted", text: `${p.field || "–"} · ${utc(p.start_utc)}` }), i ? "" : h("div", { class: "muted", text: "(reference)" }))));
    const body = d.rows.map(r => h("tr", {}, h("td", { class: "l", text: r.label + (r.unit && r.unit !== "fraction" ? ` (${r.unit})` : r.unit === "fraction" ? " (%)" : "") }),
      r.values.map((v, i) => {
        const f = x => (r.unit === "fraction" ? pct(x) : num(x, Math.abs(x) >= 100 ? 0 : 2));
        const dd = r.diff[i];
        return h("td", {}, f(v), i && dd !== null ? h("div", { class: dd > 0 ? "diff-pos" : dd < 0 ? "diff-neg" : "muted", text: (dd > 0 ? "+" : "") + f(dd) }) : "");
      })));
    left.append(h("div", { class: "table-wrap", dataset: { testid: "compare-table" } }, h("table", {}, h("thead", {}, head), h("tbody", {}, body))));
    const a = h("select", { dataset: { testid: "diff-a" } }, ids.map((x, i) => h("option", { value: x, text: "A: pass " + x, selected: i === 0 })));
    const b = h("select", { dataset: { testid: "diff-b" } }, ids.map((x, i) => h("option", { value: x, text: "B: pass " + x, selected: i === 1 })));
    await differencePanel(right, () => ({ a: [a.value], b: [b.value] }), [a, b], q.get("layer"));
  }

  async function compareSeasons(q) {
    const id = q.get("field_id");
    const d = await api(`/fields/${id}`);
    const page = h("div", { class: "compare-page" });
    const left = h("div", { class: "panel" }), right = h("div", { class: "panel" });
    page.append(left, right);
    view.append(page);
    const a = h("select", { dataset: { testid: "diff-a" } }, d.seasons.map(y => h("option", { value: y, text: "A: " + y, selected: String(y) === q.get("a_year") })));
    const b = h("select", { dataset: { testid: "diff-b" } }, d.seasons.map(y => h("option", { value: y, text: "B: " + y, selected: String(y) === q.get("b_year") })));
    const table = h("div");
    left.append(h("h2", { text: `${d.field.label}: two seasons` }), table);
    async function summaries() {
      const rows = [];
      for (const y of [a.value, b.value]) {
        const sn = (d.field.seasons || []).find(x => String(x.season) === String(y)) || {};
        const r = await api("/passes", { field_id: id, since: sn.start_utc || `${y}-01-01`, until: sn.end_utc || `${+y + 1}-01-01`, limit: 5000 });
        const m = k => { const v = r.passes.map(p => p[k]).filter(x => x !== null); return v.length ? v.reduce((s, x) => s + x, 0) / v.length : null; };
        rows.push({ y, n: r.total, area: r.passes.reduce((s, p) => s + (p.area_ha || 0), 0), fx: m("fx_kn_mean"), depth: m("depth_mm_mean"), sr: m("soil_resistance_kn"), fuel: m("fuel_l_ha"), slip: m("slip_rear_mean") });
      }
      const lines = [["passes", "n", 0], ["area (ha)", "area", 2], ["draught Fx (kN, mean of passes)", "fx", 1], ["depth (mm)", "depth", 0],
        ["soil resistance (kN)", "sr", 1], ["fuel (L/ha)", "fuel", 1], ["rear slip (%)", "slip", "%"]];
      table.replaceChildren(h("div", { class: "table-wrap", dataset: { testid: "compare-table" } }, h("table", {},
        h("thead", {}, h("tr", {}, h("th", { class: "l" }), rows.map(r => h("th", { text: r.y })))),
        h("tbody", {}, lines.map(([label, k, dd]) => h("tr", {}, h("td", { class: "l", text: label }), rows.map(r => h("td", { text: dd === "%" ? pct(r[k]) : num(r[k], dd) }))))))));
    }
    await summaries();
    a.addEventListener("change", () => summaries().catch(showError));
    b.addEventListener("change", () => summaries().catch(showError));
    await seasonPanel(right, id, [a, b], q.get("layer"));
  }

  // two seasons of a field: both kriged on one grid; only differences beyond their combined error coloured
  async function seasonPanel(box, id, selects, layerName) {
    const info = await api("/info");
    const layers = info.layers.filter(l => l.available);
    const sel = h("select", { dataset: { testid: "diff-layer" } }, layers.map(l => h("option", { value: l.name, text: l.label, selected: l.name === layerName })));
    const stats = h("p", { class: "note", dataset: { testid: "diff-stats" } });
    const method = h("p", { class: "note muted", dataset: { testid: "diff-method" } });
    const mapEl = h("div", { class: "map", dataset: { testid: "diff-map" } });
    box.append(h("div", { class: "card" }, h("h2", { text: "Difference map (B − A)" }), h("div", { class: "row" }, ...selects, sel), stats, method), mapEl);
    const m = newMap(mapEl);
    const group = L.layerGroup().addTo(m);
    async function go() {
      const [a, b] = selects;
      const layer = layers.find(l => l.name === sel.value) || layers[0];
      mapEl.dataset.squares = "";
      const fc = await api(`/fields/${id}/seasons/difference`, { layer: layer.name, a: a.value, b: b.value });
      group.clearLayers();
      const dl = { name: "diff", label: `${layer.label}: B − A beyond the error`, unit: layer.unit, diverging: true, percent: layer.percent };
      const [lo, hi] = fc.range || [-1, 1];
      const gj = L.geoJSON(fc, {
        style: f => f.properties.significant ? { stroke: false, fillOpacity: 0.9, fillColor: colour(f.properties.diff, lo, hi, true) }
          : { stroke: false, fillOpacity: 0.35, fillColor: "#bdbdbd" },
        onEachFeature: (f, l) => { const p = f.properties; l.bindTooltip(`<b>B − A ${fmtValue(p.diff, dl)}</b> ± ${fmtValue(p.stderr, dl)}`
          + (p.significant ? "" : " (within the error: not coloured)")
          + `<br>A ${fmtValue(p.a, dl)} ± ${fmtValue(p.stderr_a, dl)}<br>B ${fmtValue(p.b, dl)} ± ${fmtValue(p.stderr_b, dl)}`, { sticky: true, className: "cell-tip" }); },
      }).addTo(group);
      m._legend.set(dl, fc.range, "grey: within the combined error");
      stats.textContent = fc.nodes ? `${fc.a} → ${fc.b}: ${fc.nodes} squares of ${fc.grid_m} m both seasons worked`
        + (fc.clipped ? " inside the boundary" : "") + `; ${fc.significant_nodes} differ by more than ${fc.z === 1 ? "" : fc.z + " × "}their combined error`
        + (fc.mean_significant_diff !== null ? ` (mean ${fmtValue(fc.mean_significant_diff, dl)})` : "") : "the two seasons do not cover the same ground";
      method.textContent = `A: ${fc.method_a}. B: ${fc.method_b}.`;
      mapEl.dataset.squares = fc.features.length;
      mapEl.dataset.significant = fc.significant_nodes;
      if (fc.features.length) m.fitBounds(gj.getBounds(), { padding: [20, 20] });
    }
    for (const e of [...selects, sel]) e.addEventListener("change", () => go().catch(showError));
    await go();
  }

  async function differencePanel(box, sets, selects, layerName) {
    const info = await api("/info");
    const layers = info.layers.filter(l => l.available);
    const sel = h("select", { dataset: { testid: "diff-layer" } }, layers.map(l => h("option", { value: l.name, text: l.label, selected: l.name === layerName })));
    const grid = h("select", {}, [2, 5, 10, 20].map(g => h("option", { value: g, text: `${g} m squares`, selected: g === 5 })));
    const stats = h("p", { class: "note", dataset: { testid: "diff-stats" } });
    const mapEl = h("div", { class: "map", dataset: { testid: "diff-map" } });
    box.append(h("div", { class: "card" }, h("h2", { text: "Difference map (B − A)" }), h("div", { class: "row" }, ...selects, sel, grid), stats), mapEl);
    const m = newMap(mapEl);
    const group = L.layerGroup().addTo(m);
    async function go() {
      const layer = layers.find(l => l.name === sel.value) || layers[0];
      const fc = await api("/compare/difference", Object.assign({ layer: layer.name, grid_m: grid.value }, sets()));
      group.clearLayers();
      const dl = { name: "diff", label: `${layer.label}: B − A`, unit: layer.unit, diverging: true, percent: layer.percent };
      const [lo, hi] = fc.range || [-1, 1];
      const gj = L.geoJSON(fc, {
        style: f => ({ stroke: false, fillOpacity: 0.9, fillColor: colour(f.properties.diff, lo, hi, true) }),
        onEachFeature: (f, l) => { const p = f.properties; l.bindTooltip(`<b>B − A ${fmtValue(p.diff, dl)}</b><br>A ${fmtValue(p.a, dl)} (${p.cells_a} cells)<br>B ${fmtValue(p.b, dl)} (${p.cells_b} cells)`, { sticky: true, className: "cell-tip" }); },
      }).addTo(group);
      m._legend.set(dl, fc.range, "");
      const s = fc.stats || {};
      stats.textContent = s.shared_squares ? `${fc.a} → ${fc.b}: ${s.shared_squares} squares both cover; mean difference ${fmtValue(s.mean_diff, dl)} (sd ${fmtValue(s.std_diff, dl)})`
        : "the two sets do not cover the same ground: nothing to difference";
      mapEl.dataset.squares = fc.features.length;
      if (fc.features.length) m.fitBounds(gj.getBounds(), { padding: [20, 20] });
    }
    for (const e of [...selects, sel, grid]) e.addEventListener("change", () => go().catch(showError));
    await go();
  }

  // --- routing ------------------------------------------------------------------------------------

  async function render() {
    banner.hidden = true;
    if (map) { map.remove(); map = null; }
    view.replaceChildren();
    view.dataset.ready = "0";
    const [path, query] = (location.hash.replace(/^#/, "") || "/").split("?");
    const q = new URLSearchParams(query || "");
    const parts = path.split("/").filter(Boolean);
    view.dataset.route = parts[0] || "fields";
    document.querySelectorAll("nav a").forEach(a => a.classList.toggle("active",
      a.dataset.nav === (parts[0] === "field" || !parts[0] ? "fields" : parts[0] === "pass" ? "passes" : parts[0])));
    try {
      if (!parts.length) await viewFields();
      else if (parts[0] === "field" && parts[1]) await viewField(parts[1], q);
      else if (parts[0] === "passes") await viewPasses(q);
      else if (parts[0] === "fleet") await viewFleet();
      else if (parts[0] === "pass" && parts[1]) await viewPass(parts[1]);
      else if (parts[0] === "compare") await viewCompare(q);
      else view.append(h("p", { text: "No such page. " }, h("a", { href: "#/", text: "Fields" })));
    } catch (e) {
      showError(e);
    }
    view.dataset.ready = "1";
  }

  window.addEventListener("hashchange", render);
  savePicked();
  api("/info").then(i => { const w = document.getElementById("where");
    w.textContent = `${i.database.split("/").pop()} · tlog ${i.tlog_version}`;
    w.title = i.database; }).catch(() => {});
  render();
})();
