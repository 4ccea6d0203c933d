/* tlog serve: small SVG line charts (no library). TlogChart.line(container, options) draws one chart:
   lines over x (gaps where a value is null), an optional band (shaded between lo and hi), an optional
   envelope (min..max per point), axes with round ticks, and a readout that follows the pointer. */
"use strict";
(function () {
  const NS = "http://www.w3.org/2000/svg";
  const W = 760, H = 210, M = { l: 52, r: 12, t: 10, b: 34 };

  function el(name, attrs, parent) {
    const e = document.createElementNS(NS, name);
    for (const k in attrs) e.setAttribute(k, attrs[k]);
    if (parent) parent.appendChild(e);
    return e;
  }

  function niceStep(span, n) {
    const raw = span / Math.max(1, n);
    const p = Math.pow(10, Math.floor(Math.log10(raw)));
    for (const f of [1, 2, 2.5, 5, 10]) if (f * p >= raw) return f * p;
    return 10 * p;
  }

  function ticks(lo, hi, n) {
    if (!(hi > lo)) { hi = lo + 1; }
    const s = niceStep(hi - lo, n);
    const out = [];
    for (let v = Math.ceil(lo / s) * s; v <= hi + 1e-9 * s; v += s) out.push(Math.abs(v) < 1e-12 ? 0 : v);
    return out;
  }

  function extent(arrays) {
    let lo = Infinity, hi = -Infinity;
    for (const a of arrays) for (const v of a || []) if (v !== null && isFinite(v)) { if (v < lo) lo = v; if (v > hi) hi = v; }
    if (lo === Infinity) return [0, 1];
    if (hi === lo) { lo -= 1; hi += 1; }
    const pad = (hi - lo) * 0.06;
    return [lo - pad, hi + pad];
  }

  function pathOf(xs, ys, sx, sy) {
    let d = "", pen = false;
    for (let i = 0; i < xs.length; i++) {
      const x = xs[i], y = ys[i];
      if (x === null || y === null || !isFinite(x) || !isFinite(y)) { pen = false; continue; }
      d += (pen ? "L" : "M") + sx(x).toFixed(1) + " " + sy(y).toFixed(1);
      pen = true;
    }
    return d;
  }

  function areaOf(xs, lo, hi, sx, sy) {
    // one polygon per run of points where both lo and hi are known
    let d = "", run = [];
    const flush = () => {
      if (run.length > 1) {
        d += "M" + run.map(i => sx(xs[i]).toFixed(1) + " " + sy(hi[i]).toFixed(1)).join("L");
        d += "L" + run.slice().reverse().map(i => sx(xs[i]).toFixed(1) + " " + sy(lo[i]).toFixed(1)).join("L") + "Z";
      }
      run = [];
    };
    for (let i = 0; i < xs.length; i++) {
      if ([xs[i], lo[i], hi[i]].some(v => v === null || !isFinite(v))) { flush(); continue; }
      run.push(i);
    }
    flush();
    return d;
  }

  function fmt(v, pct) {
    if (v === null || v === undefined || !isFinite(v)) return "–";
    if (pct) return (100 * v).toFixed(1) + " %";
    const a = Math.abs(v);
    return a >= 100 ? v.toFixed(0) : a >= 10 ? v.toFixed(1) : v.toFixed(2);
  }

  function tickText(v, all, scale) {
    // as many decimals as the tick step needs
    const step = all.length > 1 ? Math.abs(all[1] - all[0]) * scale : 1;
    const d = step >= 1 ? 0 : Math.min(4, Math.ceil(-Math.log10(step) - 1e-9));
    return v.toFixed(d);
  }

  function line(container, o) {
    const box = document.createElement("div");
    box.className = "chart";
    if (o.testid) box.dataset.testid = o.testid;
    const h = document.createElement("h3");
    h.textContent = o.title;
    box.appendChild(h);
    const svg = el("svg", { viewBox: `0 0 ${W} ${H}`, role: "img", "aria-label": o.title });
    box.appendChild(svg);
    const readout = document.createElement("div");
    readout.className = "readout";
    box.appendChild(readout);
    container.appendChild(box);

    const xs = o.x;
    const scale = o.percent ? 100 : 1;
    const all = o.series.map(s => s.y);
    if (o.band) all.push(o.band.lo, o.band.hi);
    if (o.envelope) all.push(o.envelope.lo, o.envelope.hi);
    const [ylo, yhi] = extent(all);
    const known = xs.filter(x => x !== null && isFinite(x));
    const xmin = known.length ? Math.min(...known) : 0, xmax = known.length ? Math.max(...known) : 1;
    const sx = x => M.l + (x - xmin) / Math.max(1e-9, xmax - xmin) * (W - M.l - M.r);
    const sy = y => H - M.b - (y - ylo) / (yhi - ylo) * (H - M.t - M.b);

    const g = el("g", { "font-size": "11", fill: "#5f6b73" }, svg);
    const yt = ticks(ylo, yhi, 4), xt = ticks(xmin, xmax, 8);
    for (const t of yt) {
      el("line", { x1: M.l, x2: W - M.r, y1: sy(t), y2: sy(t), stroke: "#e3e8eb" }, g);
      el("text", { x: M.l - 6, y: sy(t) + 4, "text-anchor": "end" }, g).textContent = tickText(t * scale, yt, scale);
    }
    for (const t of xt) {
      el("line", { x1: sx(t), x2: sx(t), y1: H - M.b, y2: H - M.b + 4, stroke: "#888" }, g);
      el("text", { x: sx(t), y: H - M.b + 16, "text-anchor": "middle" }, g).textContent = tickText(t, xt, 1);
    }
    el("line", { x1: M.l, x2: W - M.r, y1: H - M.b, y2: H - M.b, stroke: "#888" }, g);
    el("text", { x: W - M.r, y: H - 4, "text-anchor": "end" }, g).textContent = o.xLabel || "";
    el("text", { x: 8, y: M.t + 2, transform: `rotate(-90 8 ${M.t + 2})`, "text-anchor": "end" }, g).textContent = o.yLabel || "";

    if (o.band) {
      el("path", { d: areaOf(xs, o.band.lo, o.band.hi, sx, sy), fill: o.band.color || "#2b6d3f", "fill-opacity": 0.14,
        stroke: "none", "data-role": "band" }, svg);
    }
    if (o.envelope) {
      el("path", { d: areaOf(xs, o.envelope.lo, o.envelope.hi, sx, sy), fill: o.envelope.color || "#777",
        "fill-opacity": 0.18, stroke: "none", "data-role": "envelope" }, svg);
    }
    for (const s of o.series) {
      el("path", { d: pathOf(xs, s.y, sx, sy), fill: "none", stroke: s.color, "stroke-width": s.width || 1.6,
        "stroke-dasharray": s.dash || "", "data-role": "line", "data-label": s.label }, svg);
    }
    // legend
    let lx = M.l + 6;
    const lg = el("g", { "font-size": "11" }, svg);
    const items = o.series.map(s => [s.label, s.color, false]);
    if (o.band) items.push([o.band.label || "band", o.band.color || "#2b6d3f", true]);
    for (const [label, color, area] of items) {
      if (area) el("rect", { x: lx, y: M.t + 2, width: 14, height: 9, fill: color, "fill-opacity": 0.25 }, lg);
      else el("line", { x1: lx, x2: lx + 14, y1: M.t + 7, y2: M.t + 7, stroke: color, "stroke-width": 2 }, lg);
      const t = el("text", { x: lx + 18, y: M.t + 11, fill: "#1d2327" }, lg);
      t.textContent = label;
      lx += 26 + label.length * 6.2;
    }

    const cursor = el("line", { y1: M.t, y2: H - M.b, stroke: "#333", "stroke-dasharray": "3 3", visibility: "hidden" }, svg);
    const move = ev => {
      const r = svg.getBoundingClientRect();
      const px = (ev.clientX - r.left) / r.width * W;
      let best = -1, bd = Infinity;
      for (let i = 0; i < xs.length; i++) {
        if (xs[i] === null) continue;
        const d = Math.abs(sx(xs[i]) - px);
        if (d < bd) { bd = d; best = i; }
      }
      if (best < 0) return;
      cursor.setAttribute("x1", sx(xs[best])); cursor.setAttribute("x2", sx(xs[best]));
      cursor.setAttribute("visibility", "visible");
      const parts = [`${o.xLabel || "x"} ${fmt(xs[best], false)}`];
      for (const s of o.series) parts.push(`${s.label} ${fmt(s.y[best], o.percent)}${o.percent ? "" : " " + (o.unit || "")}`);
      if (o.band) parts.push(`band ${fmt(o.band.lo[best])}–${fmt(o.band.hi[best])} ${o.unit || ""}`);
      readout.textContent = parts.join(" · ");
    };
    svg.addEventListener("pointermove", move);
    svg.addEventListener("pointerdown", move);
    svg.addEventListener("pointerleave", () => cursor.setAttribute("visibility", "hidden"));
    return box;
  }

  window.TlogChart = { line, ticks, fmt };
})();
