// test_scope: hil scope in a real browser (Debian's chromium, driven by playwright-core;
// an implementation of the page's web platform we did not write) during real bench runs.
//
// Each case prints "ok - NAME" or "not ok - NAME" with what failed; the last line is
// "N passed, N failed". Measured figures (first sample after the bench started, page
// updates a second) are printed as "# ..." lines: the machine is shared, so they are
// reported here and measured by hand (docs/scope.md), not asserted beyond sanity.
//
// Everything runs on 127.0.0.1 with ports the kernel picks (port 0, read back), on an
// LCM multicast port and a bench instance named after this process, so that tests of
// other people on the same machine do not meet these. Only processes started here are
// stopped, by their pid.
//
// HIL_SCOPE_SHOTS=DIR also writes the screenshots of docs/ (scope-live.png, scope-runs.png,
// scope-xy.png).
import { spawn, spawnSync } from 'node:child_process';
import { createRequire } from 'node:module';
import fs from 'node:fs';
import http from 'node:http';
import net from 'node:net';
import os from 'node:os';
import path from 'node:path';
import crypto from 'node:crypto';

const BUILD = process.env.HIL_BUILD || 'build';
const HIL = path.resolve(BUILD, 'bin/hil');
const require = createRequire(path.resolve(BUILD, 'npm') + '/');
const { chromium } = require('playwright-core');
const SHOTS = process.env.HIL_SCOPE_SHOTS || '';

const INSTANCE = `scope${process.pid}`;
process.env.LCM_DEFAULT_URL = `udpm://239.255.76.67:${20000 + (process.pid % 20000)}?ttl=0`;
const T = fs.mkdtempSync(path.join(os.tmpdir(), 'hil-scope-test-'));
const RUNS = path.join(T, 'runs');
fs.mkdirSync(RUNS);

let passed = 0, failed = 0;
const children = new Set();
function report(name, errors) {
  if (!errors.length) { console.log(`ok - ${name}`); passed++; }
  else { console.log(`not ok - ${name}`); for (const e of errors) console.log(`    ${e}`); failed++; }
}
async function kase(name, fn) {
  const errs = [];
  const check = (cond, msg) => { if (!cond) errs.push(msg); };
  try { await fn(check); } catch (e) { errs.push(`threw: ${e.stack || e}`); }
  report(name, errs);
  return errs.length === 0;
}
const note = s => console.log(`# ${s}`);
const sleep = ms => new Promise(r => setTimeout(r, ms));

function start(args, opts = {}) {
  const p = spawn(HIL, args, { stdio: opts.stdio || ['ignore', 'pipe', 'pipe'], ...opts });
  children.add(p);
  p.out = ''; p.err = '';
  if (p.stdout) p.stdout.on('data', d => { p.out += d; });
  if (p.stderr) p.stderr.on('data', d => { p.err += d; });
  p.done = new Promise(r => p.on('exit', (code, sig) => { children.delete(p); r(code === null ? 128 : code); }));
  return p;
}
async function waitFor(fn, ms, what) {
  const t0 = Date.now();
  for (;;) {
    const v = await fn();
    if (v) return v;
    if (Date.now() - t0 > ms) throw new Error(`timed out after ${ms} ms waiting for ${what}`);
    await sleep(50);
  }
}
async function within(p, ms, what) {
  const code = await Promise.race([p.done, sleep(ms).then(() => 'timeout')]);
  if (code === 'timeout') { p.kill('SIGKILL'); throw new Error(`${what} did not end within ${ms} ms:\n${p.err}`); }
  return code;
}
function get(url, headers = {}) {
  return new Promise((resolve, reject) => {
    const u = new URL(url);
    const req = http.request({ host: u.hostname, port: u.port, path: u.pathname + u.search, headers }, res => {
      let body = '';
      res.on('data', d => { body += d; });
      res.on('end', () => resolve({ status: res.statusCode, headers: res.headers, body }));
    });
    req.on('error', reject);
    req.end();
  });
}
// A request written byte for byte on a socket (node's HTTP client checks and fixes some
// headers; this sends two Host lines or none as well): the status code, 0 when the
// server closed the connection without an answer.
function rawStatus(url, lines) {
  return new Promise(resolve => {
    const u = new URL(url);
    const sock = net.connect(+u.port, u.hostname);
    let data = '', done = false;
    const fin = v => { if (!done) { done = true; sock.destroy(); resolve(v); } };
    sock.setTimeout(5000, () => fin(-1));
    sock.on('data', d => { data += d; const m = /^HTTP\/1\.[01] (\d{3})/.exec(data); if (m) fin(+m[1]); });
    sock.on('error', () => fin(0));
    sock.on('close', () => fin(0));
    sock.write(lines.join('\r\n') + '\r\n\r\n');
  });
}
// A WebSocket handshake by hand (node 20 has no WebSocket client): the status code.
function wsHandshake(url, origin, extra = '') {
  return new Promise((resolve, reject) => {
    const u = new URL(url);
    const headers = { Connection: 'Upgrade', Upgrade: 'websocket', 'Sec-WebSocket-Version': '13',
      'Sec-WebSocket-Key': crypto.randomBytes(16).toString('base64'), 'Sec-WebSocket-Protocol': 'hil-scope' };
    if (origin) headers.Origin = origin;
    const req = http.request({ host: u.hostname, port: u.port, path: '/ws' + extra, headers });
    req.on('upgrade', (res, sock) => { sock.destroy(); resolve(res.statusCode); });
    req.on('response', res => { res.resume(); resolve(res.statusCode); });
    req.on('error', () => resolve(0));
    req.setTimeout(5000, () => { req.destroy(); resolve(-1); });
    req.end();
  });
}
// `hil scope` alone: its URL from --ready-fd.
async function startScope(extra = []) {
  const p = start(['scope', '--listen', '127.0.0.1:0', '--instance', INSTANCE, '--runs', RUNS,
                   '--ready-fd', '3', ...extra], { stdio: ['ignore', 'pipe', 'pipe', 'pipe'] });
  let line = '';
  p.stdio[3].on('data', d => { line += d; });
  await waitFor(() => line.includes('\n') || p.exitCode !== null, 10000, 'hil scope to listen');
  if (!line.includes('\n')) throw new Error(`hil scope did not start:\n${p.out}${p.err}`);
  p.url = line.trim();
  p.base = p.url.replace(/\?.*$/, '');
  return p;
}
function logEvents(lcm) {
  const r = spawnSync(HIL, ['log', 'export', lcm, '--channels', 'event'], { encoding: 'utf8', maxBuffer: 1 << 28 });
  const rows = [];
  for (const line of r.stdout.split('\n').slice(1)) {
    const m = /^(\d+),[^,]*,"(.*)"$/.exec(line);
    if (m && m[2]) rows.push({ tick: +m[1], text: m[2] });
  }
  return rows;
}
function summary(dir) { return JSON.parse(fs.readFileSync(path.join(dir, 'summary.json'), 'utf8')); }
const same = (a, b) => fs.readFileSync(a).equals(fs.readFileSync(b));

const browser = await chromium.launch({ executablePath: '/usr/bin/chromium',
  args: ['--no-sandbox', '--disable-gpu', '--disable-quic', '--no-first-run', '--disable-background-networking',
         '--disable-component-update', '--disable-sync'] });
const pageErrors = [];
async function newPage(w = 1500, h = 1000) {
  const p = await browser.newPage({ viewport: { width: w, height: h } });
  p.on('pageerror', e => pageErrors.push(e.message));
  return p;
}

// A lockstep run is as fast as the machine allows (4-5x real time on this machine), so
// the runs here are long in bench time to last some seconds of wall time.
// The default scenario, longer, so that a collision pressed on the page (in the wall
// time the page, the scope and faultd take) still meets a moving reference and the
// following-error limit before the run ends.
const MOVE = ['--set', 'motion.distance_m=0.05', '--set', 'bench.duration_s=12'];
// The live page's run: 20 s of bench time, 4-10 s of wall time, for the page's draws
// to be counted with a margin.
const LIVE = ['--set', 'motion.distance_m=0.05', '--set', 'bench.duration_s=20'];
const scope = await startScope();

await kase('hil scope on loopback: serves the pages, uPlot and its info; refuses every Host but ' +
           'its own names with its port (hostile forms on a raw socket too), a foreign Origin or ' +
           'its own host over another scheme, and paths out of the runs folder', async check => {
  const a = await get(scope.base);
  check(a.status === 200 && a.body.includes('hil scope'), `GET / ${a.status}`);
  check(a.headers['x-frame-options'] === 'DENY' && /frame-ancestors 'none'/.test(a.headers['content-security-policy'] || ''),
        `not to be framed: ${a.headers['x-frame-options']} / ${a.headers['content-security-policy']}`);
  const u = await get(scope.base + 'uplot/uPlot.iife.min.js');
  check(u.status === 200 && u.body.length > 10000, `uPlot ${u.status} ${u.body.length} bytes`);
  // With the URL's token the page may inject; without it, on loopback, it may only
  // watch: another local user reaches this port too.
  const i = await get(scope.url.replace(/\/\?/, '/api/info?'));
  const info = JSON.parse(i.body);
  check(info.instance === INSTANCE && info.control === true && info.token_required === true,
        `info with the token ${i.body}`);
  const i0 = await get(scope.base + 'api/info');
  const info0 = i0.status === 200 ? JSON.parse(i0.body) : {};
  check(i0.status === 200 && info0.control === false, `info without the token: ${i0.status} ${i0.body}`);
  const evil = await get(scope.base, { Host: 'attacker.example:80' });
  check(evil.status === 403, `a rebinding Host: ${evil.status}`);
  const rebind = await get(scope.base, { Host: '127.attacker.example' });
  check(rebind.status === 403, `a name that starts like 127.: ${rebind.status}`);
  const host = new URL(scope.base).host, P = new URL(scope.base).port;
  // Exactly the names the server answers to, with its port: every other form is refused.
  const get1 = (hostLines, path = '/') =>
    rawStatus(scope.base, [`GET ${path} HTTP/1.1`, ...hostLines.map(h => `Host: ${h}`), 'Connection: close']);
  for (const h of [`127.0.0.1:${P}`, `localhost:${P}`])
    check(await get1([h]) === 200, `Host ${h} refused`);
  for (const h of [`127.0.0.1:${P}@attacker.example`, `user@127.0.0.1:${P}`, `127.0.0.1.:${P}`,
                   `localhost.:${P}`, `LOCALHOST:${P}`, `127.0.0.1:${P}:${P}`, '127.0.0.1:',
                   '127.0.0.1', `[::1]:${P}`, `127.1:${P}`, `127.0.0.2:${P}`, `127.0.0.1:0${P}`]) {
    const st = await get1([h]);
    check(st === 403, `Host ${h}: ${st}`);
  }
  for (const hs of [[`127.0.0.1:${P}`, 'attacker.example'], ['attacker.example', `127.0.0.1:${P}`], []]) {
    const st = await get1(hs);
    check(st !== 200 && st > 0, `Host lines ${JSON.stringify(hs)}: ${st}`);
  }
  check(await wsHandshake(scope.base, `http://${host}`) === 101, 'the page\'s own origin connects');
  const foreign = await wsHandshake(scope.base, 'http://attacker.example');
  check(foreign !== 101, `another site's page: ${foreign}`);
  // The page's own host over another scheme, with a path, or under another name.
  for (const o of [`https://${host}`, `ws://${host}`, `http://${host}/`, `http://localhost:${P}`, 'null']) {
    const st = await wsHandshake(scope.base, o);
    check(st !== 101, `Origin ${o}: ${st}`);
  }
  const out = await get(scope.base + 'files/%2e%2e/%2e%2e/etc/passwd');
  check(out.status === 403 || out.status === 404, `../ out of the runs folder: ${out.status}`);
  check(!out.body.includes('root:'), 'not /etc/passwd');
});

// ---- the live page during a run ----
const page = await newPage();
await page.goto(scope.url);
await waitFor(() => page.evaluate(() => window.hilScope && hilScope.messages() >= 1), 15000, 'the page\'s hello');
const CLEAN_SCOPE = path.join(RUNS, 'clean-with-scope');
let upsSeen = [];
await kase('live page during a lockstep run: samples arrive and are drawn on all three charts; ' +
           'the last figures are summary.json\'s', async check => {
  const spawned = Date.now();
  const run = start(['run', 'scenarios/default.ini', '--out', CLEAN_SCOPE, '--instance', INSTANCE, ...LIVE]);
  let benchStart = null;
  run.stderr.on('data', () => { if (benchStart === null && run.err.includes(`bench '${INSTANCE}' running`)) benchStart = Date.now(); });
  const sampler = setInterval(async () => {
    try { upsSeen.push(await page.evaluate(() => hilScope.updatesPerSecond())); } catch (e) { /* closing */ }
  }, 250);
  const code = await within(run, 120000, 'hil run');
  clearInterval(sampler);
  check(code === 0, `hil run exit ${code}: ${run.err}`);
  await sleep(500); // the last telemetry
  const st = await page.evaluate(() => ({ n: hilScope.samples(), pts: hilScope.pointsDrawn(), first: hilScope.firstSampleWallMs(),
    fig: hilScope.figures(), draws: hilScope.draws(), run: hilScope.run(),
    px: [hilScope.tracePixels(0, 2), hilScope.tracePixels(1, 1), hilScope.tracePixels(2, 1)] }));
  /* LCM over UDP may drop a datagram; the scope itself must not (it did: LCM's queue
     of 30 messages a channel overflowed while a page loaded). */
  check(st.n >= 970, `${st.n} samples (20 s at 50 Hz telemetry is 1000)`);
  note(`${st.n} samples on the live page of 1000 (20 s at 50 Hz)`);
  check(st.pts.every(p => p > 50), `points on the charts ${st.pts}`);
  check(st.px.every(p => p > 30), `pixels of the table position, following error and command traces: ${st.px}`);
  check(st.run.frame_hz === 10000 && st.run.mode === 'lockstep', `run ${JSON.stringify(st.run)}`);
  const s = summary(CLEAN_SCOPE);
  check(st.fig && Math.abs(st.fig.fe_peak_um - s.fe_peak_um) < 1e-3 && Math.abs(st.fig.fe_rms_um - s.fe_rms_um) < 1e-3 &&
        st.fig.killed === false && st.fig.tick === s.ticks - 1,
        `figures ${JSON.stringify(st.fig)} against summary fe_peak ${s.fe_peak_um} rms ${s.fe_rms_um} ticks ${s.ticks}`);
  check(benchStart !== null && st.first !== null, 'times of the bench start and the first sample');
  const lat = st.first - benchStart, fromSpawn = st.first - spawned;
  check(fromSpawn < 10000, `first sample ${fromSpawn} ms after hil run was started`);
  upsSeen.sort((a, b) => a - b);
  const med = upsSeen[Math.floor(upsSeen.length / 2)], max = upsSeen[upsSeen.length - 1];
  note(`first sample on the page ${fromSpawn} ms after hil run was started, ${lat} ms after it said ` +
       `the bench was running (target 1000 ms)`);
  note(`page updates a second while the run went on: median ${med}, max ${max} of ${upsSeen.length} ` +
       `readings (target 30; load average ${os.loadavg()[0].toFixed(1)} on ${os.cpus().length} cores)`);
  check(st.draws > 20, `${st.draws} draws`);
});

await kase('a one-axis bench shows no X-Y view: the page that drew the run has no further axis\'s ' +
           'samples, the view is hidden and takes no room', async check => {
  const st = await page.evaluate(() => ({ xy: hilScope.xy(), shown: hilScope.xyShown(), n2: hilScope.samples2(),
    hidden: document.getElementById('xy').hidden, width: document.getElementById('xy').offsetWidth,
    n: hilScope.samples() }));
  check(st.n >= 970, `the run was drawn: ${st.n} samples`);
  check(st.xy === null && !st.shown && st.n2 === 0 && st.hidden && st.width === 0,
        `X-Y view ${JSON.stringify(st)}`);
});

await kase('lockstep results are unchanged with the scope and a page attached: run.lcm is ' +
           'byte-identical to a run without them', async check => {
  const dir = path.join(RUNS, 'clean');
  const run = start(['run', 'scenarios/default.ini', '--out', dir, '--instance', INSTANCE, '--quiet', ...LIVE]);
  const code = await within(run, 120000, 'hil run');
  check(code === 0, `exit ${code}: ${run.err}`);
  check(same(path.join(dir, 'run.lcm'), path.join(CLEAN_SCOPE, 'run.lcm')), 'run.lcm differs');
});

// ---- two axes: the X-Y view ----
// The ISO 230-4 circular test of scenarios/contour/circle.ini, small and short: R 10 mm
// at 3000 mm/min, clockwise then counter-clockwise, 8 s of bench time.
const XY_DIR = path.join(RUNS, 'xy-circle');
const XY_RUN = ['--set', 'motion.radius_mm=10', '--set', 'motion.feed_mm_min=3000', '--set', 'bench.duration_s=8'];
await kase('two axes through hil run --scope: the page shows the X-Y view beside the time plots with ' +
           'samples of both axes (the commanded and the table\'s path, the radial deviation in both ' +
           'directions drawn); the centre is the references\' rest before the motion, R the scenario\'s ' +
           '10 mm; every deviation on the page agrees with hil run\'s own ballbar.dat (hil/xy.c at the ' +
           'full rate) at its angle to 0.5 um', async check => {
  const run = start(['run', 'scenarios/contour/circle.ini', '--out', XY_DIR, '--instance', INSTANCE, '--quiet',
                     '--scope', '127.0.0.1:0', ...XY_RUN]);
  const url = await waitFor(() => (/hil: scope: (\S+)/.exec(run.err) || [])[1], 15000, 'the scope URL from hil run');
  const p = await newPage(1500, 1150);
  await p.goto(url);
  const ups = [];
  const sampler = setInterval(async () => {
    try { ups.push(await p.evaluate(() => [hilScope.updatesPerSecond(), hilScope.drawMs(), hilScope.xy() && hilScope.xy().draw_ms])); } catch (e) { /* closing */ }
  }, 250);
  await waitFor(() => p.evaluate(() => window.hilScope && hilScope.figures() && hilScope.figures().tick >= 79999), 120000,
                'the last figures of the run');
  clearInterval(sampler);
  const code = await within(run, 120000, 'hil run --scope');
  check(code === 0, `exit ${code}: ${run.err}`);
  await p.evaluate(() => hilScope.setWindow(0)); // the whole run in the window
  await waitFor(() => p.evaluate(() => hilScope.xy() && hilScope.xy().pairs >= hilScope.samples2() - 2), 10000,
                'the whole run in the X-Y view');
  const C = await p.evaluate(() => HIL.XY_COLORS);
  const st = await p.evaluate(c => ({ xy: hilScope.xy(), shown: hilScope.xyShown(), n: hilScope.samples(),
    n2: hilScope.samples2(), attr: Object.assign({}, document.getElementById('xy').dataset),
    pts: hilScope.xyPoints(), chartPx: hilScope.tracePixels(0, 2),
    px: { table: hilScope.xyPixels('path', c.table), ref: hilScope.xyPixels('path', c.ref),
          cw: hilScope.xyPixels('polar', c.cw), ccw: hilScope.xyPixels('polar', c.ccw) } }), C);
  const xy = st.xy || {};
  check(st.shown && st.xy, `the X-Y view shown: ${JSON.stringify(st.xy)}`);
  check(st.n >= 390 && st.n2 >= 390, `samples of the first axis ${st.n} and of axis y ${st.n2} (8 s at 50 Hz: 400)`);
  check(xy.axis2 === 'y' && xy.pairs >= Math.min(st.n, st.n2) - 2 && +st.attr.pairs === xy.pairs &&
        +st.attr.samples2 === st.n2 && +st.attr.polar === xy.polar,
        `pairs ${xy.pairs}, DOM ${JSON.stringify(st.attr)}`);
  check(st.px.table > 100 && st.px.ref > 50, `path pixels: table ${st.px.table}, commanded ${st.px.ref}`);
  check(st.px.cw > 50 && st.px.ccw > 50, `polar pixels: CW ${st.px.cw}, CCW ${st.px.ccw}`);
  check(st.chartPx > 30, `the time plots still drawn: ${st.chartPx} pixels of the table position`);
  // The centre: the first axis's reference at rest as hil log export (LCM's C decoders) reads it.
  const csv = spawnSync(HIL, ['log', 'export', path.join(XY_DIR, 'run.lcm'), '--channels', 'ctrl'],
                        { encoding: 'utf8', maxBuffer: 1 << 28 }).stdout.split('\n');
  const iref = csv[0].split(',').indexOf('ctrl.x_ref_m');
  const x0 = parseFloat(csv[2].split(',')[iref]) * 1e3; // tick 1: the drive enabled, at rest
  check(xy.from === 'start' && xy.centre_mm && Math.abs(xy.centre_mm[0] - x0) < 1e-9 && Math.abs(xy.r_nominal_mm - 10) < 1e-6,
        `centre ${xy.centre_mm} mm (${xy.from}; x at rest ${x0} mm), R ${xy.r_nominal_mm} mm`);
  check(xy.um_per_div > 0 && xy.gain > 0 && Math.abs(xy.gain - 10e3 / xy.um_per_div / 4) < 1e-3 * xy.gain,
        `scale ${xy.um_per_div} um/div, x ${xy.gain}`);
  // Each deviation the page drew against the bench's ballbar (0.1-degree bins of every
  // frame's table position, hil/xy.c and contour/circle.c), interpolated at its angle.
  const dat = fs.readFileSync(path.join(XY_DIR, 'ballbar.dat'), 'utf8').split('\n')
    .filter(l => l && l[0] !== '#').map(l => l.trim().split(/\s+/).map(Number));
  const N = dat.length - 1; // the first bin again at the end
  const at = (col, deg) => { const k = deg / (360 / N), i = Math.floor(k), f = k - i;
    return dat[i % N][col] * (1 - f) + dat[(i + 1) % N][col] * f; };
  let worst = 0, bad = 0;
  const dirs = new Set();
  for (const [tick, deg, dev, dir] of st.pts) {
    const e = Math.abs(dev - at(dir < 0 ? 1 : 2, deg));
    dirs.add(dir);
    worst = Math.max(worst, e);
    if (e > 0.5 && bad++ < 5) check(false, `tick ${tick} at ${deg.toFixed(2)} deg: page ${dev.toFixed(3)} um, ` +
                                    `ballbar.dat ${at(dir < 0 ? 1 : 2, deg).toFixed(3)} um`);
  }
  /* 1.26 s a circle at 50 Hz: about 63 samples each way on the circle. */
  check(st.pts.length >= 110 && dirs.size === 2, `${st.pts.length} pairs on the circle, directions ${[...dirs]}`);
  const s = summary(XY_DIR);
  check(xy.dev_max_um <= Math.max(s['iso230.cw.F_max_um'], s['iso230.ccw.F_max_um']) + 0.5 &&
        xy.dev_min_um >= Math.min(s['iso230.cw.F_min_um'], s['iso230.ccw.F_min_um']) - 0.5,
        `page ${xy.dev_min_um} .. ${xy.dev_max_um} um within summary.json's F ${s['iso230.cw.F_min_um']} .. ${s['iso230.cw.F_max_um']} um`);
  note(`X-Y view: ${st.pts.length} deviations on the circle against ballbar.dat, worst ${worst.toFixed(3)} um; ` +
       `${xy.um_per_div} um/div, x ${xy.gain.toFixed(1)}; page ${xy.dev_min_um.toFixed(2)} .. ${xy.dev_max_um.toFixed(2)} um, ` +
       `summary F ${s['iso230.cw.F_min_um'].toFixed(2)} .. ${s['iso230.cw.F_max_um'].toFixed(2)} um (CW)`);
  const med = i => { const v = ups.map(r => r[i]).filter(x => typeof x === 'number').sort((a, b) => a - b);
                     return v.length ? v[v.length >> 1] : NaN; };
  const u = ups.map(v => v[0]).sort((a, b) => a - b);
  note(`page updates a second with two axes while the run went on: median ${u[u.length >> 1]}, max ${u[u.length - 1]} ` +
       `of ${u.length} readings; the page's script ${med(1).toFixed(1)} ms a redraw, the X-Y view's part ` +
       `${med(2).toFixed(1)} ms (load average ${os.loadavg()[0].toFixed(1)} on ${os.cpus().length} cores)`);
  await p.close();
  // The test's own scope heard the same bench (same LCM, same instance): its page too.
  const main = await page.evaluate(() => hilScope.xy());
  check(main && main.axis2 === 'y' && main.samples2 >= 390, `the other page: ${JSON.stringify(main)}`);
  if (SHOTS) { // from the page that stays connected, the whole run in the window
    await page.setViewportSize({ width: 1500, height: 1150 });
    await page.evaluate(() => hilScope.setWindow(0));
    await sleep(800);
    await page.screenshot({ path: path.join(SHOTS, 'scope-xy.png') });
    await page.setViewportSize({ width: 1500, height: 1000 });
    await page.evaluate(() => hilScope.setWindow(10));
  }
});

// ---- a manual collision from the page ----
const COLL = path.join(RUNS, 'collision');
await kase('pressing collision on the page kills the loop; the summary says killed and run.lcm ' +
           'has the manual fault at the tick the page was told', async check => {
  const before = await page.evaluate(() => hilScope.run().run_id);
  const run = start(['run', 'scenarios/default.ini', '--out', COLL, '--instance', INSTANCE, '--quiet', ...MOVE]);
  await waitFor(() => page.evaluate(b => hilScope.run().run_id !== b && hilScope.lastTick() >= 3000, before),
                30000, '0.3 s of the new run on the page');
  const pressedAt = await page.evaluate(() => hilScope.lastTick());
  await page.click('#fault-collision-on');
  await waitFor(() => page.evaluate(() => hilScope.faultState().collision && hilScope.faultState().collision.on), 15000,
                'the bench to report the collision on');
  await waitFor(() => page.evaluate(() => hilScope.figures() && hilScope.figures().killed), 20000, 'the kill on the page');
  const code = await within(run, 120000, 'hil run');
  check(code === 0, `exit ${code}: ${run.err}`);
  const s = summary(COLL);
  check(s.killed === true && s.fault_time_s > 0, `summary killed ${s.killed}, fault_time_s ${s.fault_time_s}`);
  await sleep(500);
  const fig = await page.evaluate(() => hilScope.figures());
  check(fig && fig.killed && Math.abs(fig.kill_time_s - s.kill_time_s) < 1e-9 && Math.abs(fig.fe_peak_um - s.fe_peak_um) < 1e-2 &&
        Math.abs(fig.fe_rms_um - s.fe_rms_um) < 1e-2, `page figures ${JSON.stringify(fig)} against the summary`);
  const evs = logEvents(path.join(COLL, 'run.lcm'));
  const man = evs.find(e => e.text.includes('faultd:manual collision on'));
  check(man, `no manual collision event in run.lcm (${evs.map(e => e.text).join(' | ')})`);
  await sleep(500);
  const shown = (await page.evaluate(() => hilScope.events())).find(e => e.text === 'manual collision on');
  check(man && shown && shown.tick === man.tick && Math.abs(s.fault_time_s - man.tick / 10000) < 1e-9,
        `run.lcm tick ${man && man.tick}, page tick ${shown && shown.tick}, summary fault_time_s ${s.fault_time_s}`);
  check(man && man.tick >= pressedAt, `applied at tick ${man && man.tick}, pressed when the page had ${pressedAt}`);
  check(evs.some(e => e.text.includes('loop killed')), 'the kill event');
  note(`collision pressed when the page had tick ${pressedAt}, applied by faultd at tick ${man && man.tick}; ` +
       `killed at ${s.kill_time_s} s`);
  if (SHOTS) {
    await page.evaluate(() => hilScope.setWindow(0));
    await sleep(800);
    await page.screenshot({ path: path.join(SHOTS, 'scope-live.png') });
  }
});

await kase('after the two-axis run, a one-axis run on the same page hides the X-Y view again', async check => {
  const st = await page.evaluate(() => ({ xy: hilScope.xy(), shown: hilScope.xyShown(), n2: hilScope.samples2(),
    hidden: document.getElementById('xy').hidden, run: hilScope.run() }));
  check(st.xy === null && !st.shown && st.n2 === 0 && st.hidden && st.run.axis2 === null,
        `after the collision run: ${JSON.stringify(st)}`);
});

await kase('hil run --replay-faults repeats the page\'s collision: run.lcm byte-identical', async check => {
  const dir = path.join(RUNS, 'collision-replay');
  const run = start(['run', 'scenarios/default.ini', '--out', dir, '--instance', INSTANCE, '--quiet', ...MOVE,
                     '--replay-faults', path.join(COLL, 'run.lcm')]);
  const code = await within(run, 120000, 'hil run --replay-faults');
  check(code === 0, `exit ${code}: ${run.err}`);
  check(same(path.join(dir, 'run.lcm'), path.join(COLL, 'run.lcm')), 'run.lcm differs from the recorded run');
  check(summary(dir).killed === true, 'killed');
});

await kase('hil run --scope starts a scope for the run: a page that opens late still gets the run ' +
           'from its first tick, and the scope ends with the run', async check => {
  const dir = path.join(RUNS, 'with-run-scope');
  const run = start(['run', 'scenarios/default.ini', '--out', dir, '--instance', INSTANCE, '--quiet',
                     '--scope', '127.0.0.1:0', '--set', 'bench.duration_s=12', '--set', 'motion.distance_m=0.05']);
  const url = await waitFor(() => (/hil: scope: (\S+)/.exec(run.err) || [])[1], 15000, 'the scope URL from hil run');
  const p = await newPage();
  await p.goto(url);
  await waitFor(() => p.evaluate(() => window.hilScope && hilScope.figures() && hilScope.figures().tick >= 119999), 120000,
                'the last figures of the run');
  const st = await p.evaluate(() => ({ first: hilScope.events().length, n: hilScope.samples(), kept: hilScope.kept() }));
  const code = await within(run, 120000, 'hil run --scope');
  check(code === 0, `exit ${code}: ${run.err}`);
  check(st.n >= 580, `${st.n} samples of 600 (12 s at 50 Hz): the history before the page came, too`);
  const after = await get(url).catch(e => ({ status: 'refused' }));
  check(after.status === 'refused', `the scope still answers after the run: ${after.status}`);
  await p.close();
});

// ---- the runs page ----
await kase('runs page: lists the run directories, overlays two of them on the same axes and ' +
           'draws both; the browser\'s reading of run.lcm agrees with hil log export', async check => {
  const rp = await newPage(1500, 1300);
  await rp.goto(scope.base + 'runs');
  await waitFor(() => rp.evaluate(() => window.hilRuns && hilRuns.ready()), 15000, 'the list');
  const list = await rp.evaluate(() => hilRuns.runs());
  for (const d of ['clean', 'clean-with-scope', 'collision', 'collision-replay', 'with-run-scope'])
    check(list.includes(d), `${d} not listed: ${list}`);
  await rp.evaluate(() => { hilRuns.tick(['clean', 'collision']); return hilRuns.overlay(); });
  const src = await rp.evaluate(() => hilRuns.sources());
  /* clean: 20 s of LIVE, collision: 12 s of MOVE, at 10 kHz. */
  const want = { clean: 200000, collision: 120000 };
  check(src.length === 2 && src.every(s => s.points > 100 && s.samples === want[s.name]),
        `sources ${JSON.stringify(src)}`);
  for (const [i, s] of src.entries()) {
    const px = await rp.evaluate(([c]) => hilRuns.pixels(1, c), [s.color]);
    check(px > 30, `following-error pixels of ${s.name} in its colour ${s.color}: ${px}`);
  }
  // The C side (lcm-gen's decoders, via hil log export) against the page's own reader.
  const csv = spawnSync(HIL, ['log', 'export', path.join(COLL, 'run.lcm'), '--channels', 'ctrl'],
                        { encoding: 'utf8', maxBuffer: 1 << 28 }).stdout.split('\n');
  const ife = csv[0].split(',').indexOf('ctrl.fe_m');
  let feMax = 0;
  for (const l of csv.slice(1)) if (l) feMax = Math.max(feMax, Math.abs(parseFloat(l.split(',')[ife])));
  const mine = src.find(s => s.name === 'collision');
  check(mine && Math.abs(mine.fe_abs_max_um - feMax * 1e6) <= 1e-6 * feMax * 1e6,
        `largest |following error|: page ${mine && mine.fe_abs_max_um} um, hil log export ${feMax * 1e6} um`);
  check(mine && mine.events >= 2, `fault and kill events read: ${mine && mine.events}`);
  if (SHOTS) {
    await rp.evaluate(() => hilRuns.details('collision'));
    await sleep(800);
    await rp.screenshot({ path: path.join(SHOTS, 'scope-runs.png') });
  }
  // A CSV from this computer (hil log export's) opens beside them.
  const csvPath = path.join(T, 'collision-export.csv');
  fs.writeFileSync(csvPath, spawnSync(HIL, ['log', 'export', path.join(COLL, 'run.lcm'), '--channels', 'state,ctrl'],
                                      { encoding: 'utf8', maxBuffer: 1 << 28 }).stdout);
  await rp.setInputFiles('#open', csvPath);
  await waitFor(() => rp.evaluate(() => hilRuns.sources().length === 3), 30000, 'the CSV overlay');
  const c3 = (await rp.evaluate(() => hilRuns.sources()))[2];
  check(c3.kind === 'csv' && Math.abs(c3.fe_abs_max_um - feMax * 1e6) <= 1e-6 * feMax * 1e6,
        `CSV source ${JSON.stringify(c3)}`);
  check((await rp.evaluate(() => hilRuns.charts())) === 4, 'four overlay charts');
  await rp.close();
});

// ---- the token ----
await kase('with a token (--token): no page without it; with it the page may inject; ' +
           '--open-view lets others watch but not inject', async check => {
  const sc = await startScope(['--token']);
  check(/\?token=[0-9a-f]{32}$/.test(sc.url), `URL ${sc.url}`);
  const no = await get(sc.base);
  check(no.status === 403, `no token: ${no.status}`);
  const yes = await get(sc.url);
  check(yes.status === 200 && /hilscope=[0-9a-f]{32}/.test(yes.headers['set-cookie'] || ''), `with it: ${yes.status}`);
  const host = new URL(sc.base).host;
  check(await wsHandshake(sc.base, `http://${host}`) !== 101, 'WebSocket without it refused');
  const p = await newPage();
  await p.goto(sc.url);
  await waitFor(() => p.evaluate(() => window.hilScope && hilScope.messages() >= 1), 10000, 'hello');
  check(await p.evaluate(() => hilScope.control()), 'the page with the token may inject');
  await p.close();
  sc.kill('SIGTERM');
  await within(sc, 10000, 'hil scope');
  const ov = await startScope(['--token', '--open-view']);
  const q = await newPage();
  await q.goto(ov.base);
  await waitFor(() => q.evaluate(() => window.hilScope && hilScope.messages() >= 1), 10000, 'hello');
  check(!(await q.evaluate(() => hilScope.control())), 'watching only');
  check(await q.evaluate(() => document.getElementById('fault-collision-on').disabled), 'buttons disabled');
  await q.evaluate(() => hilScope.press('collision', true));
  await waitFor(() => q.evaluate(() => document.getElementById('fault-msg').textContent.includes('only watch')), 10000,
                'the refusal');
  await q.close();
  ov.kill('SIGTERM');
  const oc = await within(ov, 10000, 'hil scope');
  check(oc === 0, `hil scope exit ${oc} on SIGTERM`);
});

await kase('no page errors', async check => check(pageErrors.length === 0, pageErrors.join(' | ')));

await browser.close();
scope.kill('SIGTERM');
await within(scope, 10000, 'hil scope').catch(() => {});
for (const c of children) c.kill('SIGKILL');
if (failed === 0) fs.rmSync(T, { recursive: true, force: true });
else console.log(`# kept ${T}`);
console.log(`${passed} passed, ${failed} failed`);
process.exit(failed ? 1 : 0);
