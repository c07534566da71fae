// plot.js: dependency-free canvas plots for the lab dashboard (ES2020 module, no build step).
// LinePlot draws time series (fixed or live/windowed); PathPlot draws 2-D paths at equal axis scale.
// The canvas's CSS size decides the plot size: give it one (e.g. width:100%; height:100% inside a
// sized parent). Both classes redraw on parent resize and devicePixelRatio changes.

const THEME = { bg: '#ffffff', fg: '#333', grid: '#e6e6e6', muted: '#999',
  font: '12px system-ui, sans-serif', bold: 'bold 12px system-ui, sans-serif' };
const PAD = 8, ROW = 18;        // outer padding and header (title / legend) row height, CSS px
const fin = Number.isFinite;   // false for null, undefined, NaN and ±Infinity: all of them are gaps
// The 200k-point loops inline the same test as `v !== null && v - v === 0` (true only for finite
// numbers): a call per sample is what makes the first, not yet optimised, draw slow.

/** A 1/2/5 × 10^n step near raw (round=true, for a target density) or the smallest one >= raw
 *  (round=false, to step up when labels collide). */
function niceStep(raw, round = false) {
  if (!(raw > 0) || !fin(raw)) return 1;
  const mag = 10 ** Math.floor(Math.log10(raw)), n = raw / mag, [a, b, c] = round ? [1.5, 3, 7] : [1, 2, 5];
  return (n <= a + 1e-9 ? 1 : n <= b + 1e-9 ? 2 : n <= c + 1e-9 ? 5 : 10) * mag;
}

/** Multiples of step inside [a, b]; computed as i*step so rounding errors do not accumulate. */
function ticks(a, b, step) {
  const out = [], i1 = Math.floor(b / step + 1e-9);
  for (let i = Math.ceil(a / step - 1e-9); i <= i1 && out.length < 200; i++) out.push(i * step);
  return out;
}

/** Exponential form without '+' or trailing zeros: 0.0012 -> "1.2e-3". */
function expStr(v, sig) {
  const [m, e] = v.toExponential(Math.max(0, sig - 1)).split('e');
  return (m.includes('.') ? m.replace(/\.?0+$/, '') : m) + 'e' + Number(e);
}

/** Tick labels for one axis, one format for all of them: fixed decimals derived from the step
 *  (so 0.1, 0.2, 0.3 never print as 0.30000000000000004), switching to exponent form only when
 *  the fixed labels get long (> 6 chars) and exponent form is actually shorter. */
function fmtTicks(vals, step) {
  const ls = Math.floor(Math.log10(step) + 1e-9), dec = Math.max(0, Math.min(20, -ls)), zero = v => Math.abs(v) < step / 2;
  const fixed = vals.map(v => (zero(v) ? 0 : v).toFixed(dec));
  const flen = Math.max(0, ...fixed.map(s => s.length));
  if (flen <= 6) return fixed;
  const exp = vals.map(v => zero(v) ? '0'
    : expStr(v, Math.min(15, Math.max(1, Math.floor(Math.log10(Math.abs(v)) + 1e-9) - ls + 1))));
  return Math.max(...exp.map(s => s.length)) < flen ? exp : fixed;
}

/** A single value for the legend: 4 significant digits via toPrecision, exponent only for extremes. */
function fmtVal(v) {
  if (!fin(v)) return '–';
  const a = Math.abs(v);
  return a && (a >= 1e6 || a < 1e-3) ? expStr(v, 4) : String(Number(v.toPrecision(4)));
}

/** [a, b] widened by pad×span on each side; a zero or inverted span becomes ±5% of |a| (or ±0.5). */
function span(a, b, pad) {
  const d = b > a ? (b - a) * pad : Math.abs(a) * 0.05 || 0.5;
  return b > a ? [a - d, b + d] : [a - d, a + d];
}

/** Array-like input as something with .slice/.length (typed arrays stay typed: cheap copies). */
const arr = a => (Array.isArray(a) || ArrayBuffer.isView(a) ? a : Array.from(a || []));

/** Path builder that turns gaps into moveTo and remembers isolated samples, which a stroke alone
 *  would not show (a one-point segment has no length), so they can be drawn as dots. */
function makePen(ctx) {
  let on = false, seg = 0, lx = 0, ly = 0; const dots = [];
  return {
    dots,
    pt(px, py) { if (on) ctx.lineTo(px, py); else { ctx.moveTo(px, py); on = true; } seg++; lx = px; ly = py; },
    gap() { if (seg === 1) dots.push(lx, ly); on = false; seg = 0; },
  };
}

/** Stroke a prepared path in the series' style, then its isolated dots. */
function strokeSeries(ctx, s, dots) {
  ctx.strokeStyle = ctx.fillStyle = s.color; ctx.lineWidth = s.width; ctx.lineJoin = ctx.lineCap = 'round';
  ctx.setLineDash(s.dash); ctx.stroke(); ctx.setLineDash([]);
  ctx.beginPath();
  const r = Math.max(1.5, s.width);
  for (let i = 0; i < dots.length; i += 2) { ctx.moveTo(dots[i] + r, dots[i + 1]); ctx.arc(dots[i], dots[i + 1], r, 0, 2 * Math.PI); }
  ctx.fill();
}

/** t shortened with an ellipsis to fit maxW px, so long labels never spill into their neighbours. */
function fitText(ctx, t, maxW) {
  if (ctx.measureText(t).width <= maxW) return t;
  while (t && ctx.measureText(t + '…').width > maxW) t = t.slice(0, -1);
  return t + '…';
}

/** Filled circle with a white rim, so a marker stays visible on top of its own line. */
function dot(ctx, px, py, r, color) {
  ctx.beginPath(); ctx.arc(px, py, r, 0, 2 * Math.PI);
  ctx.fillStyle = color; ctx.fill(); ctx.lineWidth = 1.5; ctx.strokeStyle = '#fff'; ctx.stroke();
}

/** Index of the sample whose x is nearest to x (binary search when x is ascending), or -1. */
function nearest(xa, n, sorted, x) {
  if (!n) return -1;
  if (sorted) {
    let lo = 0, hi = n - 1;
    while (hi - lo > 1) { const m = (lo + hi) >> 1; if (xa[m] < x) lo = m; else hi = m; }
    return Math.abs(xa[lo] - x) <= Math.abs(xa[hi] - x) ? lo : hi;
  }
  let best = -1, bd = Infinity;
  for (let i = 0; i < n; i++) { const d = fin(xa[i]) ? Math.abs(xa[i] - x) : Infinity; if (d < bd) { bd = d; best = i; } }
  return best;
}

/** Shared machinery for both plot kinds: canvas sizing (devicePixelRatio, ResizeObserver),
 *  redraw coalescing, the header (title + legend), margins, nice ticks, grid and axis labels.
 *  Subclasses supply _view (data ranges), _legendValues and _drawData. Not exported on purpose:
 *  the public surface is LinePlot and PathPlot only. */
class BasePlot {
  constructor(canvas, opts = {}) {
    this.canvas = canvas; this.ctx = canvas.getContext('2d');
    this.opts = { title: '', xLabel: '', yLabel: '', ...opts };
    this.series = (opts.series || []).map((s, i) => ({
      label: s.label ?? `series ${i + 1}`, color: s.color || '#1f77b4',
      width: s.width > 0 ? s.width : 1.5, dash: Array.isArray(s.dash) ? s.dash : [],
    }));
    this._raf = 0; this._drawn = '';
    // Draw synchronously in the observer callback (after layout, before paint): resizing the
    // canvas clears it, and waiting for the next animation frame would flash an empty panel.
    // Skip it when the size is what was last drawn (the first observation, right after a draw).
    const onResize = () => { if (this._sizeKey() !== this._drawn) this.draw(); };
    this._ro = typeof ResizeObserver === 'function' ? new ResizeObserver(onResize) : null;
    this._ro?.observe(canvas.parentElement || canvas);
    this._watchDpr();
  }

  /** Moving the window to a screen with another devicePixelRatio resizes nothing in CSS px, so
   *  the observer stays silent; a resolution media query catches it (re-armed for each new dpr). */
  _watchDpr() {
    if (typeof matchMedia !== 'function') return;
    this._mq = matchMedia(`(resolution: ${window.devicePixelRatio || 1}dppx)`);
    this._onDpr = () => { this._mq.removeEventListener('change', this._onDpr); this._watchDpr(); this._schedule(); };
    this._mq.addEventListener('change', this._onDpr);
  }
  _sizeKey(c = this.canvas) { return `${c.clientWidth}x${c.clientHeight}@${window.devicePixelRatio || 1}`; }
  _changed() { this._stats = null; this._schedule(); }

  /** Stop observing resizes and drop any pending frame; call when the panel is removed, since the
   *  observer would otherwise keep the plot (and its data) alive. */
  destroy() {
    this._ro?.disconnect(); this._mq?.removeEventListener('change', this._onDpr); cancelAnimationFrame(this._raf); this._raf = 0;
  }

  /** Ask for a redraw on the next animation frame; many calls before that frame cost one draw. */
  _schedule() { if (!this._raf) this._raf = requestAnimationFrame(() => { this._raf = 0; this.draw(); }); }

  /** Match the backing store to the CSS content size (clientWidth/Height: a CSS border must not
   *  stretch the drawing) × devicePixelRatio. If the canvas has no CSS size of its own, growing
   *  the backing store would grow the element too (and loop via the observer), so in that case
   *  its current CSS size is pinned. */
  _fit() {
    const c = this.canvas, dpr = window.devicePixelRatio || 1, w = c.clientWidth, h = c.clientHeight;
    const bw = Math.max(1, Math.round(w * dpr)), bh = Math.max(1, Math.round(h * dpr));
    if (c.width !== bw || c.height !== bh) {
      c.width = bw; c.height = bh;
      if (c.clientWidth !== w) c.style.width = `${w}px`;
      if (c.clientHeight !== h) c.style.height = `${h}px`;
    }
    this._drawn = `${w}x${h}@${dpr}`;
    return { W: w, H: h, dpr };
  }

  /** Title top-left; legend items right-aligned, wrapping onto further rows when they do not fit
   *  beside the title, so the legend never covers data. Returns the header height. */
  _header(ctx, W) {
    const vals = this._legendValues();
    ctx.textBaseline = 'middle'; ctx.textAlign = 'left'; ctx.fillStyle = THEME.fg; ctx.font = THEME.bold;
    const title = fitText(ctx, this.opts.title || '', W - 2 * PAD), tw = title ? ctx.measureText(title).width : 0;
    ctx.fillText(title, PAD, PAD + ROW / 2 - 2);
    ctx.font = THEME.font;
    const rows = []; let cur = [], cw = 0;
    this.series.forEach((s, i) => {
      const text = vals ? `${s.label}: ${vals[i]}` : s.label;
      const w = 22 + ctx.measureText(text).width, add = (cur.length ? 14 : 0) + w;
      const max = W - 2 * PAD - (rows.length || !tw ? 0 : tw + 20);
      if ((cur.length || !rows.length) && cw + add > max) { rows.push([cur, cw]); cur = []; cw = 0; }   // row 0 may stay title-only
      cw += (cur.length ? 14 : 0) + w; cur.push({ s, text, w });
    });
    if (cur.length) rows.push([cur, cw]);
    rows.forEach(([items, rw], r) => {
      let x = W - PAD - rw; const y = PAD + r * ROW + ROW / 2 - 2;
      for (const { s, text, w } of items) {
        ctx.beginPath(); ctx.moveTo(x, y); ctx.lineTo(x + 16, y);
        ctx.strokeStyle = s.color; ctx.lineWidth = Math.min(4, Math.max(2, s.width));
        ctx.setLineDash(s.dash); ctx.lineCap = 'butt'; ctx.stroke(); ctx.setLineDash([]);
        ctx.fillStyle = THEME.fg; ctx.fillText(text, x + 22, y); x += w + 14;
      }
    });
    return PAD + Math.max(title || rows.length ? 1 : 0, rows.length) * ROW;
  }

  /** Redraw now. Cancels a pending scheduled frame, since this draw already shows everything. */
  draw() {
    if (this._raf) { cancelAnimationFrame(this._raf); this._raf = 0; }
    const { W, H, dpr } = this._fit(), ctx = this.ctx, o = this.opts;
    if (W < 2 || H < 2) return;                       // hidden (display:none) or not laid out yet
    ctx.setTransform(dpr, 0, 0, dpr, 0, 0); ctx.lineCap = 'butt'; ctx.setLineDash([]);
    ctx.fillStyle = THEME.bg; ctx.fillRect(0, 0, W, H);
    const top = this._header(ctx, W) + 6, bottom = H - (o.xLabel ? 40 : 24);
    const width = s => ctx.measureText(s).width;
    // Left margin depends on y label widths, which (for PathPlot) depend on the plot width: iterate.
    let left = 48, L, v, xt, xl, yt, yl;
    for (let pass = 0; pass < 3; pass++) {
      L = { l: left, t: top, r: Math.max(left + 1, W - 16), b: Math.max(top + 1, bottom) };
      L.w = L.r - L.l; L.h = L.b - L.t;
      v = this._view(L); const ppx = L.w / (v.x1 - v.x0), ppy = L.h / (v.y1 - v.y0);
      let sx = v.step || niceStep((v.x1 - v.x0) / Math.max(1, L.w / 70), true);
      for (let k = 0; k < 8; k++) {                   // widen the x step until labels do not touch
        xt = ticks(v.x0, v.x1, sx); xl = fmtTicks(xt, sx);
        if (sx * ppx >= Math.max(0, ...xl.map(width)) + 14) break; sx = niceStep(sx * 1.01);
      }
      let sy = v.step ? sx : niceStep((v.y1 - v.y0) / Math.max(1, L.h / 40), true);
      if (v.step) while (sy * ppy < 20) sy = niceStep(sy * 1.01);
      yt = ticks(v.y0, v.y1, sy); yl = fmtTicks(yt, sy);
      const need = Math.ceil(PAD + (o.yLabel ? 18 : 0) + Math.max(0, ...yl.map(width)) + 7);
      if (need === left) break; left = need;
    }
    const X = x => L.l + (x - v.x0) * L.w / (v.x1 - v.x0), Y = y => L.b - (y - v.y0) * L.h / (v.y1 - v.y0);
    const lw = Math.max(1, Math.round(dpr)), snap = p => (Math.round(p * dpr) + (lw % 2 ? 0.5 : 0)) / dpr;
    ctx.lineWidth = lw / dpr; ctx.strokeStyle = THEME.grid; ctx.beginPath();
    for (const t of xt) { const p = snap(X(t)); ctx.moveTo(p, L.t); ctx.lineTo(p, L.b); }
    for (const t of yt) { const p = snap(Y(t)); ctx.moveTo(L.l, p); ctx.lineTo(L.r, p); }
    ctx.stroke(); ctx.strokeStyle = THEME.fg; ctx.beginPath();
    ctx.moveTo(snap(L.l), L.t); ctx.lineTo(snap(L.l), snap(L.b)); ctx.lineTo(L.r, snap(L.b)); ctx.stroke();
    ctx.fillStyle = THEME.fg; ctx.textAlign = 'center'; ctx.textBaseline = 'top';
    xt.forEach((t, i) => { const hw = width(xl[i]) / 2; ctx.fillText(xl[i], Math.min(W - 2 - hw, Math.max(2 + hw, X(t))), L.b + 5); });
    ctx.textAlign = 'right'; ctx.textBaseline = 'middle';
    yt.forEach((t, i) => ctx.fillText(yl[i], L.l - 7, Y(t)));
    ctx.textAlign = 'center';
    if (o.xLabel) {
      const t = fitText(ctx, o.xLabel, W - 2 * PAD), hw = width(t) / 2;
      ctx.textBaseline = 'bottom'; ctx.fillText(t, Math.min(W - PAD - hw, Math.max(PAD + hw, L.l + L.w / 2)), H - 5);
    }
    if (o.yLabel) {
      ctx.save(); ctx.translate(PAD + 6, L.t + L.h / 2); ctx.rotate(-Math.PI / 2);
      ctx.textBaseline = 'middle'; ctx.fillText(fitText(ctx, o.yLabel, L.h + 10), 0, 0); ctx.restore();
    }
    if (v.empty) { ctx.fillStyle = THEME.muted; ctx.textBaseline = 'middle'; ctx.fillText('no data', L.l + L.w / 2, L.t + L.h / 2); }
    ctx.save(); ctx.beginPath(); ctx.rect(L.l, L.t - 4, L.w + 4, L.h + 4); ctx.clip();   // some room for line caps
    this._drawData(ctx, L, v, dpr); ctx.restore();
  }
}

/** Time-series plot: shared or per-series x, gaps for null/NaN, optional live window, cursor
 *  readout, and min/max-per-pixel decimation so 10^5+ point series redraw in a few ms. */
export class LinePlot extends BasePlot {
  /** canvas: HTMLCanvasElement that the plot fills (its CSS size decides the plot size).
   *  opts: { title, xLabel, yLabel, series: [{label, color, width?, dash?}], yMin?, yMax?, window? }.
   *  yMin/yMax pin the y range (for comparable panels); otherwise it follows the data with 5%
   *  padding. window (> 0) keeps only the last `window` points per series, for live telemetry. */
  constructor(canvas, opts = {}) { super(canvas, opts); this._cursor = null; this.clear(); }

  /** Replace all data (copies the inputs, so the caller may reuse its buffers).
   *  xs: number[] | Float64Array. ys: one entry per series, either an array aligned with xs
   *  or {x, y} when that series has its own x values. null/NaN values make gaps. */
  setData(xs, ys = []) {
    xs = arr(xs);
    const w = this._win(), drop = Math.max(0, xs.length - w);
    this._xs = xs.slice(drop);
    this._ys = this.series.map((_, i) => {
      const s = ys[i];
      if (s && !Array.isArray(s) && !ArrayBuffer.isView(s) && s.x && s.y) {
        const x = arr(s.x), y = arr(s.y), n = Math.min(x.length, y.length), d = Math.max(0, n - w);
        return { x: x.slice(d, n), y: y.slice(d, n) };
      }
      let y = arr(s).slice(drop, xs.length);
      if (y.length < this._xs.length) { y = Array.from(y); while (y.length < this._xs.length) y.push(null); }
      return { x: null, y };
    });
    this._changed();
  }

  /** Live mode: add one x and one y per series (missing or null = gap), dropping the oldest
   *  points beyond `window`. Without a window the data grows without bound. */
  append(x, yValues = []) {
    const w = this._win(), push = (a, val) => {
      if (!Array.isArray(a)) a = Array.from(a);       // typed arrays from setData cannot grow
      a.push(val); if (a.length > w) a.splice(0, a.length - w);
      return a;
    };
    this._xs = push(this._xs, x);
    this._ys.forEach((s, i) => { if (s.x) s.x = push(s.x, x); s.y = push(s.y, yValues[i] ?? null); });
    this._changed();
  }

  /** Clear all data (the axes and "no data" stay, so the panel keeps its place in the layout). */
  clear() { this._xs = []; this._ys = this.series.map(() => ({ x: null, y: [] })); this._changed(); }

  /** Draw a vertical cursor line at x (null removes it) and show each series' value at the
   *  nearest sample in the legend, e.g. to follow the replay time or the mouse. */
  setCursor(x) { this._cursor = fin(x) ? x : null; this._schedule(); }

  /** The data as it is now, for tests: {xs, ys, cursor} as plain-array copies; a series with its own x
   *  comes back as {x, y}. null stays null, NaN stays NaN. */
  snapshot() {
    const A = Array.from;
    return { xs: A(this._xs), ys: this._ys.map(s => (s.x ? { x: A(s.x), y: A(s.y) } : A(s.y))), cursor: this._cursor };
  }
  _win() { return this.opts.window > 0 ? Math.floor(this.opts.window) : Infinity; }

  /** Ranges and x-sortedness per series, cached until the data changes (cursor moves reuse it). */
  _getStats() {
    if (this._stats) return this._stats;
    let x0 = Infinity, x1 = -Infinity, y0 = Infinity, y1 = -Infinity; const per = this._ys.map(s => {
      const xa = s.x || this._xs, ya = s.y, n = Math.min(xa.length, ya.length);
      let sorted = true, prev = -Infinity;
      for (let i = 0; i < n; i++) {
        const x = xa[i], y = ya[i];
        if (x === null || x - x !== 0) { sorted = false; continue; }
        if (x < prev) sorted = false;
        prev = x;
        if (y === null || y - y !== 0) continue;
        if (x < x0) x0 = x; if (x > x1) x1 = x; if (y < y0) y0 = y; if (y > y1) y1 = y;
      }
      return { xa, ya, n, sorted };
    });
    return (this._stats = { per, x0, x1, y0, y1, empty: !(x0 <= x1) });
  }

  _view() {
    const st = this._getStats(), o = this.opts;
    let [x0, x1] = st.empty ? [0, 1] : span(st.x0, st.x1, 0);
    let [y0, y1] = st.empty ? [0, 1] : span(st.y0, st.y1, 0.05);
    if (fin(o.yMin)) y0 = o.yMin; if (fin(o.yMax)) y1 = o.yMax;
    if (!(y1 > y0)) [y0, y1] = span(fin(o.yMin) ? y0 : y1, -Infinity, 0);
    return { x0, x1, y0, y1, empty: st.empty };
  }

  /** Nearest sample per series to the cursor, computed once per draw (legend + dots use it). */
  _legendValues() {
    if (this._cursor === null) { this._hits = null; return null; }
    const st = this._getStats();
    this._hits = st.per.map(p => nearest(p.xa, p.n, p.sorted, this._cursor));
    return this._hits.map((i, k) => (i < 0 ? '–' : fmtVal(st.per[k].ya[i])));
  }

  _drawData(ctx, L, v, dpr) {
    const kx = L.w / (v.x1 - v.x0), ky = L.h / (v.y1 - v.y0), ox = L.l - v.x0 * kx, oy = L.b + v.y0 * ky;
    const st = this._getStats();
    st.per.forEach(({ xa, ya, n }, si) => {
      const s = this.series[si], pen = makePen(ctx);
      ctx.beginPath();
      if (n <= 2 * L.w * dpr) {
        for (let i = 0; i < n; i++) {
          const x = xa[i], y = ya[i];
          if (x !== null && y !== null && x - x + y - y === 0) pen.pt(ox + x * kx, oy - y * ky); else pen.gap();
        }
      } else {
        // One device-pixel column at a time: emit first, min, max, last (min/max in sample
        // order), which keeps spikes and the line's shape while bounding work per column.
        let col = NaN, cnt = 0, fx = 0, fy = 0, ax = 0, ay = 0, ai = 0, bx = 0, by = 0, bi = 0, lx = 0, ly = 0;
        const flush = () => {
          if (cnt) pen.pt(fx, fy);
          if (cnt > 1) { if (ai < bi) { pen.pt(ax, ay); pen.pt(bx, by); } else { pen.pt(bx, by); pen.pt(ax, ay); } pen.pt(lx, ly); }
          cnt = 0;
        };
        for (let i = 0; i < n; i++) {
          const x = xa[i], y = ya[i];
          if (x === null || y === null || x - x + y - y !== 0) { flush(); pen.gap(); col = NaN; continue; }
          const px = ox + x * kx, py = oy - y * ky, c = (px * dpr) | 0;   // px >= 0: | 0 is floor
          if (c !== col) { flush(); col = c; cnt = 1; fx = ax = bx = lx = px; fy = ay = by = ly = py; ai = bi = i; continue; }
          cnt++; lx = px; ly = py;
          if (py < ay) { ay = py; ax = px; ai = i; }
          if (py > by) { by = py; bx = px; bi = i; }
        }
        flush();
      }
      pen.gap(); strokeSeries(ctx, s, pen.dots);
    });
    if (this._cursor === null) return;
    const cx = ox + this._cursor * kx;
    if (cx >= L.l - 0.5 && cx <= L.r + 0.5) {
      ctx.beginPath(); ctx.moveTo(cx, L.t); ctx.lineTo(cx, L.b);
      ctx.strokeStyle = THEME.fg; ctx.lineWidth = 1; ctx.setLineDash([4, 3]); ctx.stroke(); ctx.setLineDash([]);
    }
    (this._hits || []).forEach((i, k) => {
      const { xa, ya } = st.per[k];
      if (i >= 0 && fin(xa[i]) && fin(ya[i])) dot(ctx, ox + xa[i] * kx, oy - ya[i] * ky, 3.5, this.series[k].color);
    });
  }
}

/** Normalize one PathPlot series: [[x, y], ...] (null entries = gaps) or {x: [...], y: [...]}. */
function toXY(p) {
  if (!p) return { x: [], y: [] };
  const n = Math.min(p.x?.length ?? 0, p.y?.length ?? 0);
  if (!Array.isArray(p) && p.x && p.y) return { x: arr(p.x).slice(0, n), y: arr(p.y).slice(0, n) };
  const pts = arr(p), x = new Array(pts.length), y = new Array(pts.length);
  for (let i = 0; i < pts.length; i++) { x[i] = pts[i] ? pts[i][0] : null; y[i] = pts[i] ? pts[i][1] : null; }
  return { x, y };
}

/** 2-D path plot with equal axis scales (a circle looks round) and one shared grid step, for
 *  "actual paths over the desired path"; markers show where each trial is at the replay time. */
export class PathPlot extends BasePlot {
  /** canvas: HTMLCanvasElement the plot fills. opts: { title, xLabel, yLabel,
   *  series: [{label, color, width?, dash?}] }; series order matches setData/setMarkers. */
  constructor(canvas, opts = {}) {
    super(canvas, opts);
    this._paths = this.series.map(() => ({ x: [], y: [] })); this._markers = this.series.map(() => null); this._changed();
  }

  /** Replace all paths (copied). points: one entry per series, either [[x, y], ...] with null
   *  entries or null/NaN coordinates as gaps, or {x: array, y: array}. */
  setData(points = []) { this._paths = this.series.map((_, i) => toXY(points[i])); this._changed(); }

  /** Mark one point per series (e.g. each trial's position at the replay time); a null entry
   *  (or a null array) hides that marker. Markers are included in the auto range. */
  setMarkers(markers) {
    this._markers = this.series.map((_, i) => { const m = markers?.[i]; return m ? (Array.isArray(m) ? [m[0], m[1]] : [m.x, m.y]) : null; });
    this._changed();
  }

  /** The data as it is now, for tests: {points: per series [[x, y], ...], markers: per series
   *  [x, y] | null} as copies (always the pair form, whichever form setData received). */
  snapshot() {
    return { points: this._paths.map(p => Array.from(p.x, (x, i) => [x, p.y[i]])), markers: this._markers.map(m => (m ? [...m] : null)) };
  }

  _getStats() {
    if (this._stats) return this._stats;
    let x0 = Infinity, x1 = -Infinity, y0 = Infinity, y1 = -Infinity;
    const add = (x, y) => { if (fin(x) && fin(y)) { x0 = Math.min(x0, x); x1 = Math.max(x1, x); y0 = Math.min(y0, y); y1 = Math.max(y1, y); } };
    for (const p of this._paths) for (let i = 0; i < p.x.length; i++) add(p.x[i], p.y[i]);
    for (const m of this._markers) if (m) add(m[0], m[1]);
    return (this._stats = { x0, x1, y0, y1, empty: !(x0 <= x1) });
  }

  /** Fit the padded bounding box at one px-per-unit scale, centring the slack on the other axis. */
  _view(L) {
    const st = this._getStats();
    let { x0, x1, y0, y1 } = st.empty ? { x0: 0, x1: 1, y0: 0, y1: 1 } : st;
    const pad = 0.05 * Math.max(x1 - x0, y1 - y0) || Math.max(Math.abs(x0), Math.abs(y0)) * 0.05 || 0.5;
    x0 -= pad; x1 += pad; y0 -= pad; y1 += pad;
    const k = Math.min(L.w / (x1 - x0), L.h / (y1 - y0));
    const cx = (x0 + x1) / 2, cy = (y0 + y1) / 2, hw = L.w / (2 * k), hh = L.h / (2 * k);
    return { x0: cx - hw, x1: cx + hw, y0: cy - hh, y1: cy + hh, step: niceStep(60 / k, true), empty: st.empty };
  }
  _legendValues() { return null; }

  _drawData(ctx, L, v, dpr) {
    const k = L.w / (v.x1 - v.x0), ox = L.l - v.x0 * k, oy = L.b + v.y0 * k, tol = 0.5 / dpr;
    this._paths.forEach((p, si) => {
      const pen = makePen(ctx); let lx = NaN, ly = NaN, sx = 0, sy = 0, skipped = false;
      ctx.beginPath();
      for (let i = 0; i < p.x.length; i++) {
        const x = p.x[i], y = p.y[i];
        if (!(fin(x) && fin(y))) { if (skipped) pen.pt(sx, sy); skipped = false; pen.gap(); lx = NaN; continue; }
        const px = ox + x * k, py = oy - y * k;
        // Paths are not monotonic in x, so decimate by distance: skip steps under half a device
        // pixel from the last drawn point, but draw the last skipped one before moving on.
        if (Math.abs(px - lx) < tol && Math.abs(py - ly) < tol) { skipped = true; sx = px; sy = py; continue; }
        if (skipped) pen.pt(sx, sy);
        pen.pt(px, py); lx = px; ly = py; skipped = false;
      }
      if (skipped) pen.pt(sx, sy);
      pen.gap(); strokeSeries(ctx, this.series[si], pen.dots);
    });
    this._markers.forEach((m, i) => { if (m && fin(m[0]) && fin(m[1])) dot(ctx, ox + m[0] * k, oy - m[1] * k, 4.5, this.series[i].color); });
  }
}
