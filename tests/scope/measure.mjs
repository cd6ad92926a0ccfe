// measure: the scope's targets, measured by hand (docs/scope.md), not part of make test.
//
//   node tests/scope/measure.mjs rate [RUNS]        first sample and page updates a second,
//                                                  over RUNS lockstep runs (default 3) and one
//                                                  realtime run at 1 kHz
//   node tests/scope/measure.mjs overruns [SECS] [HZ]
//                                                  one realtime run of SECS (default 80) at HZ
//                                                  frames (default 10000); hil scope running and
//                                                  a page connected in every other 10 s segment
//                                                  (in the others no scope, the page waiting to
//                                                  reconnect); the overrun rate of each segment
//                                                  from run.lcm's overrun events
//   node tests/scope/measure.mjs memory [SECS]      one lockstep run of SECS bench seconds
//                                                  (default 600) with the page open: memory of
//                                                  the page and of hil scope every 30 s
//
// Everything on 127.0.0.1, port 0, an LCM port and instance named after this process.
// Prints what it measured, and the machine's load, which on a shared machine is part of
// the result.
import { spawn, spawnSync } from 'node:child_process';
import { createRequire } from 'node:module';
import fs from 'node:fs';
import os from 'node:os';
import path from 'node:path';

const BUILD = process.env.HIL_BUILD || 'build';
const HIL = path.resolve(BUILD, 'bin/hil');
const { chromium } = createRequire(path.resolve(BUILD, 'npm') + '/')('playwright-core');
const INSTANCE = `meas${process.pid}`;
process.env.LCM_DEFAULT_URL = `udpm://239.255.76.67:${20000 + (process.pid % 20000)}?ttl=0`;
const T = fs.mkdtempSync(path.join(os.tmpdir(), 'hil-scope-measure-'));
const sleep = ms => new Promise(r => setTimeout(r, ms));
const load = () => os.loadavg().map(x => x.toFixed(1)).join(' ');
const mode = process.argv[2] || 'rate';

const children = new Set();
process.on('exit', () => { for (const c of children) c.kill('SIGKILL'); });
for (const sig of ['SIGINT', 'SIGTERM']) process.on(sig, () => process.exit(1));
function start(args, stdio = ['ignore', 'pipe', 'pipe']) {
  const p = spawn(HIL, args, { stdio });
  children.add(p);
  p.on('exit', () => children.delete(p));
  p.err = ''; p.out = '';
  if (p.stderr) p.stderr.on('data', d => { p.err += d; });
  if (p.stdout) p.stdout.on('data', d => { p.out += d; });
  p.done = new Promise(r => p.on('exit', c => r(c)));
  return p;
}
async function scope(port = 0) {
  const p = start(['scope', '--listen', `127.0.0.1:${port}`, '--instance', INSTANCE, '--runs', T, '--ready-fd', '3'],
                  ['ignore', 'pipe', 'pipe', 'pipe']);
  let line = '';
  p.stdio[3].on('data', d => { line += d; });
  while (!line.includes('\n')) { if (p.exitCode !== null) throw new Error(p.err); await sleep(20); }
  p.url = line.trim();
  return p;
}
const browser = await chromium.launch({ executablePath: '/usr/bin/chromium',
  args: ['--no-sandbox', '--disable-gpu', '--disable-quic', '--no-first-run', '--disable-background-networking',
         '--disable-component-update', '--disable-sync'] });
const newPage = () => browser.newPage({ viewport: { width: 1500, height: 1000 } });
function stats(a) {
  const s = [...a].sort((x, y) => x - y);
  return { n: s.length, min: s[0], median: s[Math.floor(s.length / 2)], p90: s[Math.floor(s.length * 0.9)], max: s[s.length - 1] };
}

async function watchRun(page, args) {
  const before = await page.evaluate(() => hilScope.run().run_id);
  const spawned = Date.now();
  const run = start(['run', 'scenarios/default.ini', '--instance', INSTANCE, ...args]);
  let said = null;
  run.stderr.on('data', () => { if (said === null && run.err.includes('running')) said = Date.now(); });
  const ups = [];
  let moving = false;
  const timer = setInterval(async () => {
    try {
      const v = await page.evaluate(() => [hilScope.updatesPerSecond(), hilScope.run().run_id, hilScope.lastTick()]);
      if (v[1] !== before && v[2] > 5000) moving = true; // past the start-up second
      if (moving && run.exitCode === null) ups.push(v[0]);
    } catch (e) { /* page closing */ }
  }, 250);
  await run.done;
  clearInterval(timer);
  await sleep(300);
  const first = await page.evaluate(() => hilScope.firstSampleWallMs());
  return { fromSpawn: first - spawned, fromRunning: said ? first - said : null, ups };
}

if (mode === 'rate') {
  const n = +(process.argv[3] || 3);
  const sc = await scope();
  const page = await newPage();
  await page.goto(sc.url);
  await page.waitForFunction(() => window.hilScope && hilScope.messages() >= 1);
  const firsts = [], ups = [];
  for (let i = 0; i < n; i++) {
    const r = await watchRun(page, ['--out', path.join(T, `lockstep-${i}`), '--set', 'bench.duration_s=8']);
    firsts.push(r.fromSpawn); ups.push(...r.ups);
    console.log(`lockstep run ${i}: first sample ${r.fromSpawn} ms after hil run started (${r.fromRunning} ms after it said ` +
                `the bench was running); updates/s ${JSON.stringify(stats(r.ups))}; load ${load()}`);
  }
  const rt = await watchRun(page, ['--out', path.join(T, 'rt1k'), '--mode', 'realtime', '--set', 'bench.frame_hz=1000',
                                   '--set', 'bench.plant_hz=80000', '--set', 'bench.duration_s=8']);
  console.log(`realtime 1 kHz: first sample ${rt.fromSpawn} ms after start; updates/s ${JSON.stringify(stats(rt.ups))}; load ${load()}`);
  console.log(`lockstep: first sample ${JSON.stringify(stats(firsts))} ms; updates/s ${JSON.stringify(stats(ups))}`);
  sc.kill('SIGTERM');
} else if (mode === 'overruns') {
  const secs = +(process.argv[3] || 80), hz = +(process.argv[4] || 10000), seg = 10;
  const dir = path.join(T, 'rt');
  // The page is loaded before the run: a realtime bench's SCHED_FIFO daemons leave other
  // processes little CPU. It stays; hil scope comes and goes on the same port.
  let sc = await scope();
  const port = new URL(sc.url).port;
  const page = await newPage();
  await page.goto(sc.url);
  await page.waitForFunction(() => window.hilScope && hilScope.messages() >= 1);
  sc.kill('SIGTERM'); await sc.done; sc = null;
  const run = start(['run', 'scenarios/default.ini', '--out', dir, '--instance', INSTANCE, '--mode', 'realtime', '--quiet',
                     '--set', `bench.frame_hz=${hz}`, '--set', `bench.duration_s=${secs}`,
                     '--set', 'motion.cycles=1000', '--set', 'motion.dwell_s=0.2']);
  const t0 = Date.now();
  const plan = [];
  for (let k = 0; k * seg < secs; k++) plan.push(k % 2 === 1); // off, on, off, on...
  const drawn = [];
  for (const [k, on] of plan.entries()) {
    if (on) { sc = await scope(port); page.evaluate(() => hilScope.reconnect()).catch(() => {}); }
    const d0 = on ? await page.evaluate(() => hilScope.draws()).catch(() => null) : null;
    while (Date.now() - t0 < (k + 1) * seg * 1000 && run.exitCode === null) await sleep(100);
    if (on) drawn.push((await page.evaluate(() => hilScope.draws()).catch(() => null)) - d0);
    if (sc) { sc.kill('SIGTERM'); await sc.done; sc = null; }
  }
  await run.done;
  console.log(`page redraws in the attached segments: ${JSON.stringify(drawn)}`);
  // Overrun events: each participant's count so far at a tick, about once a second.
  const csv = spawnSync(HIL, ['log', 'export', path.join(dir, 'run.lcm'), '--channels', 'event'],
                        { encoding: 'utf8', maxBuffer: 1 << 30 }).stdout.split('\n');
  const series = {};
  for (const l of csv) {
    const m = /^(\d+),[^,]*,"(.*)"$/.exec(l);
    if (!m) continue;
    for (const ev of m[2].split('; ')) {
      const o = /^(\w+):(\d+) ticks finished late so far/.exec(ev);
      if (o) (series[o[1]] = series[o[1]] || []).push([+m[1], +o[2]]);
    }
  }
  const at = (s, tick) => { // the count at tick, linear between the events around it
    let a = [0, 0];
    for (const p of s) { if (p[0] >= tick) return a[1] + (p[1] - a[1]) * (tick - a[0]) / Math.max(1, p[0] - a[0]); a = p; }
    return a[1];
  };
  // Segments start 1 s in: the page's load and the scope's start belong to the segment.
  const sum = { on: [0, 0], off: [0, 0] };
  for (const [k, on] of plan.entries()) {
    const lo = Math.round((k * seg + (k ? 0 : 2)) * hz), hi = Math.round(Math.min(secs, (k + 1) * seg) * hz);
    let late = 0;
    for (const s of Object.values(series)) late += at(s, hi) - at(s, lo);
    const parts = Object.keys(series).length || 4;
    const rate = late / ((hi - lo) * parts);
    sum[on ? 'on' : 'off'][0] += late; sum[on ? 'on' : 'off'][1] += (hi - lo) * parts;
    console.log(`segment ${k} ${on ? 'scope+page' : 'nothing   '} ticks ${lo}..${hi}: ${(100 * rate).toFixed(2)} % of ` +
                `participant ticks late`);
  }
  const s = JSON.parse(fs.readFileSync(path.join(dir, 'summary.json'), 'utf8'));
  console.log(`with the scope and a page: ${(100 * sum.on[0] / sum.on[1]).toFixed(2)} %; without: ` +
              `${(100 * sum.off[0] / sum.off[1]).toFixed(2)} % (participants: ${Object.keys(series).join(' ')}; ` +
              `run total ${s.overruns} overruns, frame latency p99 ${s['rt.frame_latency_p99_us']} us; load ${load()})`);
} else if (mode === 'memory') {
  const secs = +(process.argv[3] || 600);
  const sc = await scope();
  const page = await newPage();
  await page.goto(sc.url);
  await page.waitForFunction(() => window.hilScope && hilScope.messages() >= 1);
  const cdp = await page.context().newCDPSession(page);
  const run = start(['run', 'scenarios/default.ini', '--out', path.join(T, 'long'), '--instance', INSTANCE,
                     '--quiet', '--set', `bench.duration_s=${secs}`, '--set', 'motion.cycles=1000', '--set', 'motion.dwell_s=0.2']);
  const rss = pid => +(/VmRSS:\s+(\d+)/.exec(fs.readFileSync(`/proc/${pid}/status`, 'utf8')) || [0, 0])[1];
  const t0 = Date.now();
  while (run.exitCode === null) {
    await sleep(30000);
    if (run.exitCode !== null) break;
    const heap = await cdp.send('Runtime.getHeapUsage');
    const h = await page.evaluate(() => [hilScope.samples(), hilScope.memory(), hilScope.updatesPerSecond()]);
    console.log(`${((Date.now() - t0) / 1000).toFixed(0)} s: page JS heap ${(heap.usedSize / 1e6).toFixed(1)} MB ` +
                `(of ${(heap.totalSize / 1e6).toFixed(1)}), ${h[0]} samples received, kept ${JSON.stringify(h[1])}, ` +
                `${h[2]} updates/s; hil scope RSS ${(rss(sc.pid) / 1024).toFixed(1)} MB; load ${load()}`);
  }
  await run.done;
  sc.kill('SIGTERM');
}
await browser.close();
fs.rmSync(T, { recursive: true, force: true });
