// make soak: a realtime bench at 10 kHz for SOAK_S seconds (default 600) with the live
// scope attached (hil run --scope, a page open in Debian's chromium, headless), sampled
// every SOAK_EVERY_S seconds (default 10) from the kernel (/proc: each process's RSS and
// open descriptors; /dev/shm: the bench's segments) and from the bench itself (hil
// status: every participant's overruns). From minute 2 to the end it fits a line to
// each series and checks:
//   - RSS growth of every process of the bench (hil, its daemons, the scope) under 1 MB;
//   - open descriptors of each, and the bench's segments in /dev/shm, flat;
//   - no trend in the overrun rate per minute: the slope's 95 % interval holds 0, or
//     the slope is not positive.
// Prints the figures as JSON (and writes build/soak/soak.json) and exits 1 when a check
// fails. The run's log (about 2.5 GB) is removed afterwards unless SOAK_KEEP=1.
import { spawn, spawnSync } from 'node:child_process';
import { createRequire } from 'node:module';
import fs from 'node:fs';
import path from 'node:path';

const BUILD = process.env.HIL_BUILD || 'build';
const HIL = path.resolve(BUILD, 'bin/hil');
const require = createRequire(path.resolve(BUILD, 'npm') + '/');
const { chromium } = require('playwright-core');
const SOAK_S = Number(process.env.SOAK_S || 600);
const EVERY_S = Number(process.env.SOAK_EVERY_S || 10);
const FROM_S = Math.min(120, SOAK_S / 5); // minute 2: past the start-up's allocations
const OUT = path.resolve(BUILD, 'soak');
const RUN = path.join(OUT, 'run');
const INSTANCE = `soak${process.pid}`;
const sleep = ms => new Promise(r => setTimeout(r, ms));

fs.mkdirSync(OUT, { recursive: true });
fs.rmSync(RUN, { recursive: true, force: true });

function children(pid) {
  const out = [];
  for (const d of fs.readdirSync('/proc')) {
    if (!/^\d+$/.test(d)) continue;
    let st;
    try { st = fs.readFileSync(`/proc/${d}/stat`, 'utf8'); } catch { continue; }
    const close = st.lastIndexOf(')');
    const comm = st.slice(st.indexOf('(') + 1, close);
    const ppid = Number(st.slice(close + 2).split(' ')[1]);
    if (ppid === pid) out.push({ pid: Number(d), comm });
  }
  return out;
}
function rssKb(pid) {
  try {
    const m = /VmRSS:\s+(\d+) kB/.exec(fs.readFileSync(`/proc/${pid}/status`, 'utf8'));
    return m ? Number(m[1]) : NaN;
  } catch { return NaN; }
}
function fds(pid) {
  try { return fs.readdirSync(`/proc/${pid}/fd`).length; } catch { return NaN; }
}
function segments() {
  return fs.readdirSync('/dev/shm').filter(n => n.startsWith(`hil.${INSTANCE}.`)).length;
}
function overruns() {
  const r = spawnSync(HIL, ['status', '--instance', INSTANCE], { encoding: 'utf8' });
  if (r.status !== 0) return NaN;
  return JSON.parse(r.stdout).participants.reduce((a, p) => a + p.overruns, 0);
}
// Least squares y = a + b x with the 95 % interval of b (t of n - 2 degrees).
function fit(xs, ys) {
  const n = xs.length;
  const mx = xs.reduce((a, b) => a + b, 0) / n, my = ys.reduce((a, b) => a + b, 0) / n;
  let sxx = 0, sxy = 0;
  for (let i = 0; i < n; i++) { sxx += (xs[i] - mx) ** 2; sxy += (xs[i] - mx) * (ys[i] - my); }
  const b = sxy / sxx, a = my - b * mx;
  let sse = 0;
  for (let i = 0; i < n; i++) sse += (ys[i] - a - b * xs[i]) ** 2;
  const se = Math.sqrt(sse / Math.max(n - 2, 1) / sxx);
  const t = [12.71, 4.30, 3.18, 2.78, 2.57, 2.45, 2.36, 2.31, 2.26, 2.23][Math.min(n - 3, 9)] ?? 2.0;
  return { slope: b, lo: b - t * se, hi: b + t * se, n };
}

const hil = spawn(HIL, ['run', 'scenarios/default.ini', '--mode', 'realtime', '--set',
  `bench.duration_s=${SOAK_S}`, '--instance', INSTANCE, '--out', RUN, '--scope=127.0.0.1:0'],
  { stdio: ['ignore', 'pipe', 'pipe'] });
let err = '', out = '';
hil.stderr.on('data', d => { err += d; });
hil.stdout.on('data', d => { out += d; });
const done = new Promise(r => hil.on('exit', c => r(c)));

let url;
for (let i = 0; i < 300 && !url; i++) {
  url = (/hil: scope: (\S+)/.exec(err) || [])[1];
  await sleep(100);
}
if (!url) { console.error(`soak: no scope URL from hil run:\n${err}`); process.exit(1); }
const browser = await chromium.launch({ executablePath: '/usr/bin/chromium',
  args: ['--no-sandbox', '--disable-gpu', '--no-first-run', '--disable-background-networking'] });
const page = await browser.newPage({ viewport: { width: 1500, height: 1000 } });
const pageErrors = [];
page.on('pageerror', e => pageErrors.push(e.message));
await page.goto(url);

const samples = []; // {t, procs: {name: {rss, fds}}, shm, overruns}
const t0 = Date.now();
let ended = false;
done.then(() => { ended = true; });
while (!ended) {
  const t = (Date.now() - t0) / 1000;
  const procs = { hil: { rss: rssKb(hil.pid), fds: fds(hil.pid) } };
  for (const c of children(hil.pid))
    procs[c.comm === 'hil' ? 'scope' : c.comm] = { rss: rssKb(c.pid), fds: fds(c.pid) };
  samples.push({ t, procs, shm: segments(), overruns: overruns() });
  const next = t0 + samples.length * EVERY_S * 1000;
  while (!ended && Date.now() < next) await sleep(200);
}
const code = await done;
const drawn = await page.evaluate(() => window.hilScope ? hilScope.samples() : -1).catch(() => -1);
await browser.close();

const win = samples.filter(s => s.t >= FROM_S && s.t <= SOAK_S && Number.isFinite(s.overruns));
const names = [...new Set(win.flatMap(s => Object.keys(s.procs)))];
const report = { soak_s: SOAK_S, every_s: EVERY_S, window_s: [FROM_S, SOAK_S], samples: win.length,
                 hil_exit: code, page_samples: drawn, page_errors: pageErrors.length, processes: {} };
const fails = [];
for (const n of names) {
  const pts = win.filter(s => s.procs[n] && Number.isFinite(s.procs[n].rss));
  if (pts.length < 3) continue;
  const f = fit(pts.map(s => s.t / 60), pts.map(s => s.procs[n].rss));
  const growth = f.slope * (pts[pts.length - 1].t - pts[0].t) / 60;
  const fdv = pts.map(s => s.procs[n].fds);
  report.processes[n] = { rss_start_kb: pts[0].procs[n].rss, rss_end_kb: pts[pts.length - 1].procs[n].rss,
                          rss_slope_kb_per_min: +f.slope.toFixed(2), rss_growth_kb: +growth.toFixed(1),
                          fds_min: Math.min(...fdv), fds_max: Math.max(...fdv) };
  if (growth >= 1024) fails.push(`${n}: RSS grows ${growth.toFixed(0)} kB from minute 2 to the end`);
  if (Math.max(...fdv) !== Math.min(...fdv)) fails.push(`${n}: open descriptors ${Math.min(...fdv)}..${Math.max(...fdv)}`);
}
const shm = win.map(s => s.shm);
report.shm_segments = { min: Math.min(...shm), max: Math.max(...shm) };
if (report.shm_segments.min !== report.shm_segments.max) fails.push(`/dev/shm: ${report.shm_segments.min}..${report.shm_segments.max} segments`);
// Overruns per minute: the counts between samples a minute apart.
const perMin = [];
for (let m = Math.ceil(FROM_S / 60); (m + 1) * 60 <= SOAK_S; m++) {
  const at = x => win.reduce((best, s) => Math.abs(s.t - x) < Math.abs(best.t - x) ? s : best, win[0]);
  const a = at(m * 60), b = at((m + 1) * 60);
  perMin.push({ minute: m, overruns: (b.overruns - a.overruns) * 60 / Math.max(b.t - a.t, 1) });
}
report.overruns_per_minute = perMin.map(p => Math.round(p.overruns));
if (perMin.length >= 3) {
  const f = fit(perMin.map(p => p.minute), perMin.map(p => p.overruns));
  report.overrun_trend_per_min2 = { slope: +f.slope.toFixed(1), ci95: [+f.lo.toFixed(1), +f.hi.toFixed(1)] };
  if (f.lo > 0) fails.push(`overruns per minute rise: slope ${f.slope.toFixed(1)} per minute, 95 % interval ${f.lo.toFixed(1)}..${f.hi.toFixed(1)}`);
}
if (code !== 0) fails.push(`hil run exited ${code}:\n${err.slice(-2000)}`);
if (drawn <= 0) fails.push(`the page drew no samples (${drawn})`);
if (pageErrors.length) fails.push(`page errors: ${pageErrors.join('; ')}`);
report.failures = fails;
fs.writeFileSync(path.join(OUT, 'soak.json'), JSON.stringify(report, null, 2) + '\n');
console.log(JSON.stringify(report, null, 2));
console.log(out.trim());
if (!process.env.SOAK_KEEP) fs.rmSync(path.join(RUN, 'run.lcm'), { force: true });
process.exit(fails.length ? 1 : 0);
