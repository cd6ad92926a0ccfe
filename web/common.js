// hil scope: what the live page and the runs page share: event kinds and their marks,
// colours, number formatting, chart construction on uPlot, and a bounded min/max
// decimator. No network here.
'use strict';

const HIL = {};

// msg/flags.h, enum hil_event_code
HIL.EV = {
  1: 'fault', 2: 'kill', 3: 'overrun', 4: 'restart', 5: 'tap lost', 6: 'end stop',
  7: 'drive', 8: 'I/O', 9: 'overspeed', 10: 'info', 11: 'resumed',
};

// How each event is marked on the traces: colour, dash, whether it gets a label.
HIL.markStyle = function (ev) {
  switch (ev.code) {
    case 1: return ev.on ? {c: '#d62728', dash: [], w: 2, label: true}
                         : {c: '#d62728', dash: [5, 4], w: 1.5, label: true};
    case 2: return {c: '#111111', dash: [], w: 2.5, label: true};
    case 3: return {c: '#8c8c8c', dash: [2, 3], w: 1, label: false};
    case 4: case 11: return {c: '#ff7f0e', dash: [], w: 1.5, label: true};
    case 5: return {c: '#8c8c8c', dash: [2, 3], w: 1, label: false};
    case 6: return {c: '#9467bd', dash: [], w: 2, label: true};
    case 7: return {c: '#2ca02c', dash: [3, 3], w: 1, label: false};
    case 8: case 9: return {c: '#1f77b4', dash: [2, 3], w: 1, label: false};
    default: return null; // info: in the list only
  }
};

// A short label for a mark: "collision on", "killed", "plantd restarted".
HIL.markLabel = function (ev) {
  const t = ev.text || '';
  let m;
  if (ev.code === 1 && (m = /^manual (\w+) (on|off)/.exec(t))) return m[1] + ' ' + m[2] + ' (manual)';
  if (ev.code === 1 && (m = /^fault \S+ \((\w+)\) (on|off)/.exec(t))) return m[1] + ' ' + m[2];
  if (ev.code === 2) return 'loop killed';
  if (ev.code === 4) return (t.split(' ')[0] || ev.source) + ' restarted';
  if (ev.code === 11) return ev.source + ' resumed';
  if (ev.code === 6) return 'end stop';
  return HIL.EV[ev.code] || 'event';
};

HIL.fmt = function (v, digits) {
  if (v === null || v === undefined || !isFinite(v)) return '–';
  const a = Math.abs(v);
  if (a !== 0 && (a >= 1e6 || a < 1e-3)) return v.toExponential(Math.max(1, digits - 1));
  return v.toFixed(digits);
};

// Colours for runs on one axis (Tableau 10, readable on white).
HIL.palette = ['#1f77b4', '#d62728', '#2ca02c', '#ff7f0e', '#9467bd', '#8c564b', '#e377c2',
  '#17becf', '#7f7f7f', '#bcbd22'];

// uPlot draws event marks with this plugin: vertical lines across the plot area at the
// events' times, labels on the charts that ask for them (without overlapping).
HIL.marksPlugin = function (getMarks, withLabels) {
  return {
    hooks: {
      draw: [u => {
        const marks = getMarks();
        if (!marks || !marks.length) return;
        const ctx = u.ctx, b = u.bbox, dpr = devicePixelRatio || 1;
        const xmin = u.scales.x.min, xmax = u.scales.x.max;
        ctx.save();
        ctx.beginPath();
        ctx.rect(b.left, b.top, b.width, b.height);
        ctx.clip();
        const rowEnd = [-1e9, -1e9]; // where the last label of each row ends
        ctx.font = `${Math.round(11 * dpr)}px system-ui, sans-serif`;
        ctx.textAlign = 'left'; // uPlot leaves its axis alignment behind
        for (const m of marks) {
          if (m.t < xmin || m.t > xmax) continue;
          const st = m.style;
          const x = Math.round(u.valToPos(m.t, 'x', true)) + 0.5;
          ctx.strokeStyle = st.c;
          ctx.lineWidth = st.w * dpr;
          ctx.setLineDash(st.dash.map(d => d * dpr));
          ctx.beginPath();
          ctx.moveTo(x, b.top);
          ctx.lineTo(x, b.top + b.height);
          ctx.stroke();
          if (withLabels && st.label) {
            const text = m.label;
            const w = ctx.measureText(text).width + 8 * dpr;
            // Two rows of labels; one that would overlap both is left to the list.
            const row = x > rowEnd[0] ? 0 : x > rowEnd[1] ? 1 : -1;
            if (row < 0) continue;
            rowEnd[row] = x + w;
            const y = b.top + (4 + row * 15) * dpr;
            ctx.setLineDash([]);
            ctx.fillStyle = 'rgba(255,255,255,0.88)';
            ctx.fillRect(x + 2 * dpr, y, w - 4 * dpr, 13 * dpr);
            ctx.fillStyle = st.c;
            ctx.textBaseline = 'top';
            ctx.fillText(text, x + 4 * dpr, y + 1 * dpr);
          }
        }
        ctx.restore();
      }],
    },
  };
};

// One chart: x in seconds, one or two y scales with units in the axis labels.
// series: [{label, color, scale, width, dash, digits}], scales: {key: {label, side}}
HIL.chart = function (el, title, series, scales, opts) {
  const axes = [{label: 'time [s]', labelSize: 18, size: 40, grid: {stroke: '#e6e6e6'},
                 ticks: {stroke: '#cccccc'}}];
  for (const [key, sc] of Object.entries(scales)) {
    // With two y axes each axis takes the colour of its series, so that which line
    // belongs to which axis can be seen.
    const own = Object.keys(scales).length > 1 ? (series.find(s => s.scale === key) || {}).color : undefined;
    const ax = {scale: key, label: sc.label, side: sc.side === 'right' ? 1 : 3, size: 64,
                labelSize: 18, grid: {show: sc.side !== 'right', stroke: '#e6e6e6'},
                ticks: {stroke: '#cccccc'}};
    if (own) ax.stroke = own; // an undefined stroke would override uPlot's default
    axes.push(ax);
  }
  const uscales = {x: {time: false, range: (u, min, max) => opts.xRange(u, min, max)}};
  // 6 % of the span above and below: a trace at its extreme stays off the axis.
  const pad = (u, min, max) => {
    if (min === null || max === null || !isFinite(min) || !isFinite(max)) return [0, 1];
    const d = max - min, p = d > 0 ? 0.06 * d : Math.max(Math.abs(max) * 0.06, 1e-9);
    return [min - p, max + p];
  };
  for (const key of Object.keys(scales)) uscales[key] = {auto: true, range: pad};
  const o = {
    title, width: el.clientWidth || 800, height: opts.height || 230,
    scales: uscales, axes,
    series: [{label: 't [s]', value: (u, v) => v == null ? '–' : v.toFixed(4)}].concat(
      series.map(s => ({label: s.label, stroke: s.color, width: s.width || 1.5, scale: s.scale,
                        dash: s.dash, spanGaps: !!opts.spanGaps, points: {show: false},
                        value: (u, v) => v == null ? '–' : HIL.fmt(v, s.digits ?? 3)}))),
    cursor: {sync: {key: opts.sync || 'hil'}, drag: {x: true, y: false, setScale: false}},
    legend: {live: true},
    plugins: [HIL.marksPlugin(opts.marks, opts.labels)],
    hooks: {draw: [u => opts.onDraw && opts.onDraw(u)],
            setSelect: [u => { if (u.select.width > 4 && opts.onZoom) {
              opts.onZoom(u.posToVal(u.select.left, 'x'), u.posToVal(u.select.left + u.select.width, 'x'));
              u.setSelect({left: 0, width: 0, top: 0, height: 0}, false); } }]},
  };
  return new uPlot(o, [[]].concat(series.map(() => [])), el);
};

// Pixels of a colour inside a chart's plot area: evidence that a trace was drawn. A
// pixel counts when it is the colour blended over the white background with at least
// 30 % coverage (antialiased edges of a thin line are such blends); grey grid lines and
// other colours are not.
HIL.colorPixels = function (u, hex) {
  const c = [1, 3, 5].map(i => 255 - parseInt(hex.slice(i, i + 2), 16));
  const cc = c[0] * c[0] + c[1] * c[1] + c[2] * c[2];
  const bb = u.bbox; // a line on the plot area's edge still counts: 3 px beyond it
  const img = u.ctx.getImageData(bb.left, bb.top - 3, bb.width, bb.height + 6).data;
  let n = 0;
  for (let i = 0; i < img.length; i += 4) {
    const p = [255 - img[i], 255 - img[i + 1], 255 - img[i + 2]];
    const a = (p[0] * c[0] + p[1] * c[1] + p[2] * c[2]) / cc;
    if (a < 0.3) continue;
    const r = (p[0] - a * c[0]) ** 2 + (p[1] - a * c[1]) ** 2 + (p[2] - a * c[2]) ** 2;
    if (r / (a * a * cc) < 0.02) n++;
  }
  return n;
};

// A number for a table: integers as they are, others with 6 significant digits.
HIL.fmtAuto = function (v) {
  if (typeof v !== 'number') return v === null ? '–' : String(v);
  if (Number.isInteger(v)) return String(v);
  return String(Number(v.toPrecision(6)));
};

// Min/max decimation into at most maxBuckets buckets of whole ticks, widening the
// buckets (merging pairs) as the data grows: bounded memory for a run of any length,
// every peak kept. add(tick, values) with ticks increasing; columns(hz) gives uPlot
// data: [t, s1, s2, ...] with two points per bucket (its extremes, in their order).
HIL.Decimator = class {
  constructor(nseries, maxBuckets) {
    this.ns = nseries; this.max = maxBuckets || 4096; this.w = 1; this.b = []; this.t0 = null;
    this.count = 0;
  }
  add(tick, vals) {
    if (this.t0 === null) this.t0 = tick;
    let i = Math.floor((tick - this.t0) / this.w);
    while (i >= this.max) { this.merge(); i = Math.floor((tick - this.t0) / this.w); }
    let bk = this.b[i];
    if (!bk) {
      bk = this.b[i] = {t: this.t0 + i * this.w, lo: new Array(this.ns).fill(null),
                        hi: new Array(this.ns).fill(null), tlo: new Array(this.ns).fill(0),
                        thi: new Array(this.ns).fill(0)};
    }
    for (let s = 0; s < this.ns; s++) {
      const v = vals[s];
      if (v === null || v === undefined || !isFinite(v)) continue;
      if (bk.lo[s] === null || v < bk.lo[s]) { bk.lo[s] = v; bk.tlo[s] = tick; }
      if (bk.hi[s] === null || v > bk.hi[s]) { bk.hi[s] = v; bk.thi[s] = tick; }
    }
    this.count++;
  }
  merge() {
    const nb = [];
    for (let i = 0; i < this.b.length; i += 2) {
      const a = this.b[i], c = this.b[i + 1];
      if (!a && !c) continue;
      const j = i / 2;
      if (!a || !c) { nb[j] = a || c; nb[j].t = this.t0 + j * this.w * 2; continue; }
      for (let s = 0; s < this.ns; s++) {
        if (c.lo[s] !== null && (a.lo[s] === null || c.lo[s] < a.lo[s])) { a.lo[s] = c.lo[s]; a.tlo[s] = c.tlo[s]; }
        if (c.hi[s] !== null && (a.hi[s] === null || c.hi[s] > a.hi[s])) { a.hi[s] = c.hi[s]; a.thi[s] = c.thi[s]; }
      }
      nb[j] = a;
    }
    this.b = nb; this.w *= 2;
  }
  columns(hz) {
    const cols = [[]];
    for (let s = 0; s < this.ns; s++) cols.push([]);
    for (const bk of this.b) {
      if (!bk) continue;
      const half = this.w > 1 ? this.w / 2 : 0.5;
      cols[0].push(bk.t / hz, (bk.t + half) / hz);
      for (let s = 0; s < this.ns; s++) {
        const first = bk.tlo[s] <= bk.thi[s];
        cols[s + 1].push(first ? bk.lo[s] : bk.hi[s], first ? bk.hi[s] : bk.lo[s]);
      }
    }
    return cols;
  }
  // The largest |value| of series s: exact, since every bucket keeps its extremes.
  absMax(s) {
    let m = 0;
    for (const bk of this.b) if (bk && bk.lo[s] !== null) m = Math.max(m, Math.abs(bk.lo[s]), Math.abs(bk.hi[s]));
    return m;
  }
};

window.HIL = HIL;
