// kneetune serve: small canvas line charts (no library: see docs/clinic.md for why).
"use strict";

const KT_COLORS = ["#1f77b4", "#d62728", "#2ca02c", "#9467bd", "#ff7f0e", "#8c564b"];

class LineChart {
  // opts: {title, xlabel, ylabel, band: [lo, hi] | null, series: [{name, color, dash}], maxPoints}
  constructor(canvas, opts) {
    this.c = canvas;
    this.o = Object.assign({maxPoints: 600, band: null}, opts);
    this.pad = {l: 48, r: 10, t: 20, b: 28};
    this.handles = [];      // [{x, y, color}] drawn as circles (data units)
    this.drawn = 0;
  }
  resize() {
    const r = this.c.getBoundingClientRect();
    const dpr = window.devicePixelRatio || 1;
    const w = Math.max(100, Math.round(r.width * dpr)), h = Math.max(60, Math.round(r.height * dpr));
    if (this.c.width !== w || this.c.height !== h) { this.c.width = w; this.c.height = h; }
    return dpr;
  }
  // xs: array of x; ys: array (per series) of arrays; bands: [{lo:[], hi:[]}] per x optional
  draw(xs, ys, extra) {
    const dpr = this.resize();
    const g = this.c.getContext("2d");
    const W = this.c.width, H = this.c.height, p = this.pad;
    const L = p.l * dpr, R = W - p.r * dpr, T = p.t * dpr, B = H - p.b * dpr;
    g.clearRect(0, 0, W, H);
    g.font = `${11 * dpr}px sans-serif`;
    // decimate: keep at most maxPoints per series (every k-th point, always the last)
    const n = xs.length, k = Math.max(1, Math.ceil(n / this.o.maxPoints));
    const idx = [];
    for (let i = 0; i < n; i += k) idx.push(i);
    if (n && idx[idx.length - 1] !== n - 1) idx.push(n - 1);
    let xmin = Infinity, xmax = -Infinity, ymin = Infinity, ymax = -Infinity;
    for (const i of idx) { xmin = Math.min(xmin, xs[i]); xmax = Math.max(xmax, xs[i]); }
    for (const s of ys) for (const i of idx) { const v = s[i]; if (v !== null && isFinite(v)) { ymin = Math.min(ymin, v); ymax = Math.max(ymax, v); } }
    const band = this.o.band;
    if (band) { ymin = Math.min(ymin, band[0]); ymax = Math.max(ymax, band[1]); }
    if (extra && extra.bandLo) for (let i = 0; i < extra.bandLo.length; i++) { ymin = Math.min(ymin, extra.bandLo[i]); ymax = Math.max(ymax, extra.bandHi[i]); }
    for (const h of this.handles) { ymin = Math.min(ymin, h.y - 3); ymax = Math.max(ymax, h.y + 3); }
    if (this.o.xrange) { xmin = this.o.xrange[0]; xmax = this.o.xrange[1]; }
    if (!isFinite(xmin)) { xmin = 0; xmax = 1; }
    if (xmax === xmin) xmax = xmin + 1;
    if (!isFinite(ymin)) { ymin = -1; ymax = 1; }
    if (ymax === ymin) { ymin -= 1; ymax += 1; }
    const span = ymax - ymin; ymin -= 0.05 * span; ymax += 0.05 * span;
    const X = x => L + (x - xmin) / (xmax - xmin) * (R - L);
    const Y = y => B - (y - ymin) / (ymax - ymin) * (B - T);
    this.map = {X, Y, xmin, xmax, ymin, ymax, L, R, T, B, dpr};
    // axes and grid
    g.strokeStyle = "#ccc"; g.lineWidth = 1; g.fillStyle = "#444";
    for (let k = 0; k <= 4; k++) {
      const y = ymin + (ymax - ymin) * k / 4, py = Y(y);
      g.beginPath(); g.moveTo(L, py); g.lineTo(R, py); g.stroke();
      g.fillText(y.toPrecision(3), 2 * dpr, py + 4 * dpr);
    }
    g.fillText(xmin.toFixed(0), L, H - 8 * dpr); g.fillText(xmax.toFixed(0), R - 24 * dpr, H - 8 * dpr);
    g.fillText(this.o.xlabel || "", (L + R) / 2 - 20 * dpr, H - 8 * dpr);
    g.font = `bold ${12 * dpr}px sans-serif`; g.fillStyle = "#222";
    g.fillText(this.o.title || "", L, 14 * dpr);
    // tolerance band
    if (band) { g.fillStyle = "rgba(44,160,44,0.15)"; g.fillRect(L, Y(band[1]), R - L, Y(band[0]) - Y(band[1])); }
    if (extra && extra.bandLo) {
      g.fillStyle = "rgba(44,160,44,0.18)"; g.beginPath();
      extra.bandX.forEach((x, i) => { const px = X(x), py = Y(extra.bandHi[i]); i ? g.lineTo(px, py) : g.moveTo(px, py); });
      for (let i = extra.bandX.length - 1; i >= 0; i--) g.lineTo(X(extra.bandX[i]), Y(extra.bandLo[i]));
      g.closePath(); g.fill();
    }
    // series
    ys.forEach((s, j) => {
      const spec = this.o.series[j] || {};
      g.strokeStyle = spec.color || KT_COLORS[j % KT_COLORS.length];
      g.lineWidth = (spec.width || 1.6) * dpr; g.setLineDash(spec.dash ? spec.dash.map(v => v * dpr) : []);
      g.beginPath(); let pen = false;
      for (const i of idx) {
        const v = s[i];
        if (v === null || !isFinite(v)) { pen = false; continue; }
        const px = X(xs[i]), py = Y(v);
        if (pen) g.lineTo(px, py); else { g.moveTo(px, py); pen = true; }
      }
      g.stroke();
    });
    g.setLineDash([]);
    // legend
    let lx = R;
    g.font = `${10 * dpr}px sans-serif`;
    for (let j = this.o.series.length - 1; j >= 0; j--) {
      const spec = this.o.series[j]; if (!spec.name) continue;
      const w = g.measureText(spec.name).width + 18 * dpr; lx -= w;
      g.fillStyle = spec.color || KT_COLORS[j % KT_COLORS.length]; g.fillRect(lx, 6 * dpr, 10 * dpr, 3 * dpr);
      g.fillStyle = "#333"; g.fillText(spec.name, lx + 12 * dpr, 11 * dpr);
    }
    for (const h of this.handles) {
      g.fillStyle = h.color || "#000"; g.beginPath(); g.arc(X(h.x), Y(h.y), 6 * dpr, 0, 2 * Math.PI); g.fill();
      g.fillStyle = "#000"; g.fillText(h.label || "", X(h.x) + 8 * dpr, Y(h.y) - 6 * dpr);
    }
    this.drawn += 1;
  }
  // canvas pixel (CSS px) -> data
  toData(cssX, cssY) {
    const m = this.map; if (!m) return null;
    const x = cssX * m.dpr, y = cssY * m.dpr;
    return {x: m.xmin + (x - m.L) / (m.R - m.L) * (m.xmax - m.xmin), y: m.ymin + (m.B - y) / (m.B - m.T) * (m.ymax - m.ymin)};
  }
}
