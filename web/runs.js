// hil scope, the runs page: the run directories under hil scope's folder (/api/runs)
// with their summaries and plots, `hil doctor` directories with their residual plots
// before and after each step, and any number of runs (run.lcm, or a CSV such as `hil log
// export`'s or a measured one) overlaid on the same axes.
//
// A run.lcm is read in the browser as a stream (lcmlog.js) and cut to a bounded number
// of min/max buckets as it comes (HIL.Decimator), so a long run opens in bounded memory
// with every peak kept; the same code opens a file from this computer.
//
// window.hilRuns is a hook for tests: the list, ticking, overlaying, what was drawn.
'use strict';

(function () {
  const $ = id => document.getElementById(id);
  const BUCKETS = 3000;
  // The series every source gives, in this order (the decimator's columns).
  const S = {xref: 0, xtable: 1, xmotor: 2, fe: 3, te: 4, u: 5, f: 6};
  const NS = 7;
  let info = null, runs = [], sources = [], charts = [], draws = 0, listed = false;
  const ticked = new Set();

  function esc(s) { return String(s).replace(/[&<>"]/g, c => ({'&': '&amp;', '<': '&lt;', '>': '&gt;', '"': '&quot;'}[c])); }
  const fileUrl = (path, name) => '/files/' + path.split('/').map(encodeURIComponent).join('/') + '/' + encodeURIComponent(name);

  async function load() {
    try {
      info = await (await fetch('/api/info')).json();
      $('folder').textContent = `runs of ${info.runs_dir}`;
      const r = await fetch('/api/runs');
      const body = await r.json();
      if (!r.ok) throw new Error(body.error || r.statusText);
      runs = body;
      $('list-msg').textContent = `${runs.length} run director${runs.length === 1 ? 'y' : 'ies'}`;
      $('list-msg').className = 'msg';
    } catch (e) {
      $('list-msg').textContent = 'cannot list the runs: ' + e.message;
      $('list-msg').className = 'msg bad';
    }
    renderList();
    listed = true;
  }

  function renderList() {
    const f = $('filter').value.trim().toLowerCase();
    const tb = $('runs');
    tb.innerHTML = '';
    for (const r of runs) {
      if (f && !r.path.toLowerCase().includes(f)) continue;
      const s = r.summary || {};
      const tr = document.createElement('tr');
      tr.dataset.path = r.path;
      if (ticked.has(r.path)) tr.className = 'sel';
      const canOverlay = r.files.includes('run.lcm');
      tr.innerHTML = `<td>${canOverlay ? `<input type="checkbox" class="tick"${ticked.has(r.path) ? ' checked' : ''}>` : ''}</td>
        <td>${esc(r.path)} ${r.kinds.filter(k => k !== 'run').map(k => `<span class="kind ${k}">${k}</span>`).join('')}</td>
        <td>${esc(s.mode || '')}</td><td>${esc(s.loop || '')}</td>
        <td class="num">${HIL.fmt(s.fe_peak_um, 2)}</td><td class="num">${HIL.fmt(s.fe_rms_um, 2)}</td>
        <td>${s.killed === true ? '<b style="color:#c62828">killed</b>' : s.killed === false ? 'no' : ''}</td>
        <td class="date">${new Date(r.mtime * 1000).toISOString().slice(0, 16).replace('T', ' ')}</td>`;
      tr.addEventListener('click', e => {
        if (e.target.classList.contains('tick')) {
          if (e.target.checked) ticked.add(r.path); else ticked.delete(r.path);
          tr.className = e.target.checked ? 'sel' : '';
          return;
        }
        showDetails(r);
      });
      tb.appendChild(tr);
    }
  }
  $('filter').addEventListener('input', renderList);

  function kv(obj, keys) {
    return '<table class="kv">' + keys.filter(k => obj[k] !== undefined).map(k =>
      `<tr><td>${esc(k)}</td><td>${typeof obj[k] === 'number' || obj[k] === null ? HIL.fmtAuto(obj[k]) : esc(typeof obj[k] === 'string' ? obj[k] : JSON.stringify(obj[k]))}</td></tr>`).join('') + '</table>';
  }

  function showDetails(r) {
    const d = $('details');
    const pngs = r.files.filter(n => n.endsWith('.png'));
    const others = r.files.filter(n => !n.endsWith('.png'));
    let html = `<h3>${esc(r.path)} ${r.kinds.map(k => `<span class="kind ${k}">${k}</span>`).join('')}</h3>`;
    if (r.summary) html += kv(r.summary, Object.keys(r.summary));
    if (r.doctor) {
      const dj = r.doctor;
      html += `<p><b>hil doctor</b> on ${esc(dj.input || '')}: gap ${HIL.fmt(dj.gap_before, 4)} → ${HIL.fmt(dj.gap_after, 4)} µm
        (floor ${HIL.fmt(dj.gap_floor, 4)} µm); ${esc(dj.stop_reason || '')}</p>`;
      if (dj.steps && dj.steps.length) {
        html += '<table class="kv"><tr><td>step</td><td>effect</td><td>parameters</td><td>gap before → after [µm]</td></tr>' +
          dj.steps.map((s, i) => `<tr><td>${i + 1}</td><td>${esc(s.effect)}</td><td>${esc(JSON.stringify(s.params || {}))}</td>
            <td>${HIL.fmt(i ? dj.steps[i - 1].gap_after : dj.gap_before, 4)} → ${HIL.fmt(s.gap_after, 4)}
            (${HIL.fmt(s.gap_ratio, 1)}×)</td></tr>`).join('') + '</table>';
      } else {
        html += '<p class="msg">no step: nothing was missing from the model</p>';
      }
    }
    if (r.sweep) html += '<p><b>hil sweep</b> of ' + esc(r.sweep.key || '') + '</p>';
    html += '<div class="imgs">' + pngs.map(n => {
      const cap = /^residual_step(\d+)_(.*)\.png$/.exec(n);
      const caption = n === 'residual_time.png' ? 'output error: base model (red) and after every step (blue)'
        : cap ? `step ${cap[1]} (${cap[2]}): before (red) and after (blue)` : n;
      return `<figure><a href="${fileUrl(r.path, n)}" target="_blank"><img src="${fileUrl(r.path, n)}" alt="${esc(n)}" loading="lazy"></a>
        <figcaption>${esc(caption)}</figcaption></figure>`;
    }).join('') + '</div>';
    html += '<p class="small">files: ' + others.map(n => {
      const ov = n.endsWith('.csv') || n === 'run.lcm';
      return `<a href="${fileUrl(r.path, n)}" target="_blank">${esc(n)}</a>${ov ? ` <button class="ov-file" data-name="${esc(n)}">overlay</button>` : ''}`;
    }).join(' · ') + '</p>';
    d.innerHTML = html;
    for (const b of d.querySelectorAll('.ov-file'))
      b.addEventListener('click', () => addSource({path: r.path, name: b.dataset.name}).then(draw));
  }

  // ---- sources: reading a run.lcm or a CSV into a decimator ----

  async function readLcm(stream, name) {
    const dec = new HIL.Decimator(NS, BUCKETS), events = [];
    let hz = 10000, st = null, bench = null;
    const res = await HILLCM.read(stream, info && info.fingerprints, (ch, m) => {
      if (ch === 'state') st = m;
      else if (ch === 'ctrl') {
        if (st && st.tick === m.tick)
          dec.add(m.tick, [m.x_ref_m * 1e3, st.x_table_m * 1e3, st.x_motor_m * 1e3, m.fe_m * 1e6,
            (m.x_ref_m - st.x_table_m) * 1e6, m.u_v, st.f_drive_n]);
        st = null;
      } else if (ch === 'event') {
        if ((m.code === 1 || m.code === 2 || m.code === 4 || m.code === 6) && events.length < 500) events.push(m);
      } else if (ch === 'bench' && !bench) {
        bench = m; if (m.frame_hz > 0) hz = m.frame_hz;
      }
    });
    return {name, dec, hz, events, kind: 'lcm', stats: res};
  }

  // CSV: a time column (t_s, or tick with the bench's rate) and whichever of the known
  // columns it has, with or without hil log export's channel prefixes.
  function readCsv(text, name) {
    const lines = text.split(/\r?\n/).filter(l => l.length);
    if (lines.length < 2) throw new Error(`${name}: no data rows`);
    const head = lines[0].split(',').map(h => h.trim().replace(/^"|"$/g, ''));
    const find = (...names) => { for (const n of names) { const i = head.findIndex(h => h.toLowerCase() === n.toLowerCase()); if (i >= 0) return i; } return -1; };
    const it = find('t_s', 'time_s', 't');
    if (it < 0) throw new Error(`${name}: no t_s column`);
    const col = {
      xref: find('ctrl.x_ref_m', 'x_ref_m'), xtable: find('state.x_table_m', 'x_table_m'),
      xmotor: find('state.x_motor_m', 'x_motor_m'), fe: find('ctrl.fe_m', 'fe_m'),
      u: find('ctrl.u_v', 'cmd.u_v', 'u_v', 'u_V'), f: find('state.f_drive_n', 'f_drive_n'),
    };
    if (Object.values(col).every(i => i < 0)) throw new Error(`${name}: none of the known columns (x_table_m, x_motor_m, x_ref_m, fe_m, u_v, f_drive_n)`);
    const num = (cells, i) => { if (i < 0) return null; const v = parseFloat(cells[i]); return isFinite(v) ? v : null; };
    const t0 = parseFloat(lines[1].split(',')[it]), t1 = lines.length > 2 ? parseFloat(lines[2].split(',')[it]) : t0 + 1e-4;
    const dt = t1 - t0 > 0 ? t1 - t0 : 1e-4, hz = 1 / dt;
    const dec = new HIL.Decimator(NS, BUCKETS);
    for (let k = 1; k < lines.length; k++) {
      const c = lines[k].split(',');
      const t = parseFloat(c[it]);
      if (!isFinite(t)) continue;
      const xref = num(c, col.xref), xt = num(c, col.xtable);
      dec.add(Math.round(t / dt), [xref === null ? null : xref * 1e3, xt === null ? null : xt * 1e3,
        num(c, col.xmotor) === null ? null : num(c, col.xmotor) * 1e3,
        num(c, col.fe) === null ? null : num(c, col.fe) * 1e6,
        xref !== null && xt !== null ? (xref - xt) * 1e6 : null, num(c, col.u), num(c, col.f)]);
    }
    return {name, dec, hz, events: [], kind: 'csv'};
  }

  async function addSource(src) {
    $('overlay-msg').textContent = `reading ${src.file ? src.file.name : src.path + '/' + src.name}…`;
    try {
      let s;
      if (src.file) {
        s = src.file.name.endsWith('.csv') ? readCsv(await src.file.text(), src.file.name)
                                           : await readLcm(src.file.stream(), src.file.name);
      } else {
        const r = await fetch(fileUrl(src.path, src.name));
        if (!r.ok) throw new Error(`${src.path}/${src.name}: ${r.status} ${r.statusText}`);
        const label = src.name === 'run.lcm' ? src.path : src.path + '/' + src.name;
        s = src.name.endsWith('.csv') ? readCsv(await r.text(), label) : await readLcm(r.body, label);
      }
      s.cols = s.dec.columns(s.hz);
      s.color = HIL.palette[sources.length % HIL.palette.length];
      sources.push(s);
      $('overlay-msg').textContent = '';
      return s;
    } catch (e) {
      $('overlay-msg').textContent = e.message;
      $('overlay-msg').className = 'msg bad';
      throw e;
    }
  }

  // ---- drawing the overlay ----

  function draw() {
    for (const c of charts) c.destroy();
    charts = [];
    $('overlay-legend').innerHTML = sources.map(s =>
      `<span><span class="swatch" style="background:${s.color}"></span>${esc(s.name)} <span class="msg">(${s.kind}${s.dec.w > 1 ? `, ${s.dec.w}-tick buckets` : ''})</span></span>`).join('');
    if (!sources.length) return;
    const marks = [];
    for (const s of sources)
      for (const ev of s.events) {
        marks.push({t: ev.tick / s.hz, style: {c: s.color, dash: ev.code === 1 && !ev.on ? [5, 4] : [], w: ev.code === 2 ? 2.5 : 1.5,
          label: ev.code === 1 || ev.code === 2}, label: HIL.markLabel(ev)});
      }
    const opts = {xRange: (u, a, b) => [a, b], marks: () => marks, labels: false, spanGaps: true, sync: 'runs',
                  onDraw: () => draws++, height: 210,
                  onZoom: (a, b) => { for (const c of charts) c.setScale('x', {min: a, max: b}); }};
    const table = idx => uPlot.join(sources.map(s => [s.cols[0]].concat(idx.map(i => s.cols[i + 1]))));
    const defs = [
      ['ov-pos', 'Table position (dashed: reference)', [S.xtable, S.xref], {mm: {label: 'position [mm]'}}, 'mm', 4],
      ['ov-fe', 'Following error', [S.fe], {um: {label: 'following error [µm]'}}, 'um', 2],
      ['ov-te', 'Table error (reference − table)', [S.te], {um: {label: 'table error [µm]'}}, 'um', 2],
      ['ov-u', 'Command voltage', [S.u], {V: {label: 'command [V]'}}, 'V', 3],
    ];
    for (const [id, title, idx, scales, scale, digits] of defs) {
      const series = [];
      for (const s of sources)
        idx.forEach((i, j) => series.push({label: `${s.name}${idx.length > 1 ? (j ? ' ref' : '') : ''}`, color: s.color, scale,
          width: j ? 1 : 1.5, dash: j ? [6, 4] : undefined, digits}));
      $(id).innerHTML = '';
      const u = HIL.chart($(id), title, series, scales, Object.assign({}, opts, {labels: id === 'ov-pos'}));
      u.setData(table(idx));
      charts.push(u);
    }
    for (const c of charts) c.root.addEventListener('dblclick', () => { for (const d of charts) d.setData(d.data); });
  }

  async function overlayTicked() {
    const want = [...ticked].filter(p => !sources.some(s => s.name === p));
    for (const p of want) await addSource({path: p, name: 'run.lcm'});
    draw();
  }
  $('overlay').addEventListener('click', () => overlayTicked());
  $('clear').addEventListener('click', () => { sources = []; draw(); $('overlay-msg').textContent = ''; });
  $('open-btn').addEventListener('click', () => $('open').click());
  $('open').addEventListener('change', async e => {
    for (const f of e.target.files) await addSource({file: f});
    draw();
  });
  window.addEventListener('resize', () => { for (const c of charts) c.setSize({width: c.root.parentElement.clientWidth, height: 210}); });

  load();

  window.hilRuns = {
    ready: () => listed,
    runs: () => runs.map(r => r.path),
    tick: paths => { for (const p of paths) ticked.add(p); renderList(); },
    overlay: () => overlayTicked(),
    openFile: async f => { await addSource({file: f}); draw(); },
    sources: () => sources.map(s => ({name: s.name, kind: s.kind, points: s.cols[0].length, bucket_ticks: s.dec.w,
      samples: s.dec.count, fe_abs_max_um: s.dec.absMax(S.fe), events: s.events.length, color: s.color})),
    draws: () => draws,
    charts: () => charts.length,
    pixels: (chart, color) => HIL.colorPixels(charts[chart], color),
    details: path => showDetails(runs.find(r => r.path === path)),
  };
})();
