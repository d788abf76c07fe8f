// The dashboard in headless Chromium against a real optrackd (issue P11 item 3).
//   node tests/browser/dashboard.mjs OPTRACKD [SCREENSHOT_DIR]
// Starts optrackd on a free loopback port with a fresh database and an API token, runs the
// pipeline (identify, optimise, track) through the API, then drives the page as a user would:
// the token prompt, every plot of each resource rendered, a job's state changing without a
// reload, a real-time tracking session's live telemetry, the e-stop latching the robot and the
// reset. Any console error or page error fails the test. Exit 0 on success.
import {spawn} from 'node:child_process';
import {mkdtempSync, mkdirSync, rmSync} from 'node:fs';
import {tmpdir} from 'node:os';
import {join} from 'node:path';
import {createInterface} from 'node:readline';
import {chromium} from 'playwright-core';

const [optrackd, shots] = process.argv.slice(2);
if (!optrackd) {
  console.error('usage: dashboard.mjs OPTRACKD [SCREENSHOT_DIR]');
  process.exit(2);
}
const TOKEN = 'browser-test-token-1234';
const work = mkdtempSync(join(tmpdir(), 'optrack-browser-'));
if (shots) mkdirSync(shots, {recursive: true});
let failures = 0;
const check = (ok, what) => {
  console.log(`${ok ? 'ok  ' : 'FAIL'} ${what}`);
  if (!ok) failures += 1;
};

// ---- the server -------------------------------------------------------------------------------
const server = spawn(optrackd, ['--port', '0', '--db', join(work, 'db.sqlite'), '--workers', '2'],
  {stdio: ['ignore', 'pipe', 'pipe'], env: {...process.env, OPTRACK_API_TOKEN: TOKEN}});
let serverLog = '';
server.stderr.on('data', (d) => { serverLog = (serverLog + d).slice(-20000); });
const base = await new Promise((resolve, reject) => {
  const rl = createInterface({input: server.stdout});
  rl.once('line', (line) => {
    const m = line.match(/http:\/\/[0-9.:]+/);
    m ? resolve(m[0]) : reject(new Error(`unexpected first line: ${line}`));
  });
  server.once('exit', (code) => reject(new Error(`optrackd exited with ${code}: ${serverLog}`)));
});

async function api(method, path, body) {
  const res = await fetch(base + path, {method, headers: {Authorization: `Bearer ${TOKEN}`, ...(body ? {'Content-Type': 'application/json'} : {})},
    body: body ? JSON.stringify(body) : undefined});
  const data = await res.json();
  if (!res.ok) throw new Error(`${method} ${path}: ${res.status} ${JSON.stringify(data)}`);
  return data;
}
async function finished(id) {
  for (;;) {
    const j = await api('GET', `/v1/jobs/${id}?wait=30`);
    if (j.done) return j;
  }
}

let browser;
try {
  // ---- a completed pipeline, through the API ---------------------------------------------------
  const ident = await finished((await api('POST', '/v1/identifications', {bar: 'preset:paper'})).id);
  check(ident.state === 'succeeded', `identification succeeded (${ident.state})`);
  const opt = await finished((await api('POST', '/v1/optimisations', {path_id: ident.id, options: {derivative_weight: 1e-4}})).id);
  check(opt.state === 'succeeded', `weighted optimisation succeeded (${opt.state}, T ${opt.summary && opt.summary.traverse_time_s} s)`);
  const track = await finished((await api('POST', '/v1/tracking-sessions', {optimisation_id: opt.id, disturbances: {inertia_error: 0.2}})).id);
  check(track.state === 'succeeded', `tracking session succeeded (${track.state})`);

  // ---- the page ----------------------------------------------------------------------------------
  browser = await chromium.launch({executablePath: process.env.CHROMIUM || '/usr/bin/chromium',
    args: ['--headless', '--no-sandbox', '--disable-gpu', '--disable-background-networking', '--disable-dev-shm-usage']});
  const page = await browser.newPage({viewport: {width: 1500, height: 1000}});
  let errors = [];
  page.on('console', (m) => { if (m.type() === 'error') errors.push(`console: ${m.text()}`); });
  page.on('pageerror', (e) => errors.push(`page error: ${e.message}`));

  await page.goto(base + '/');
  // No token yet: the /v1 requests are refused and the page asks for one.
  await page.locator('#token-bar').waitFor({state: 'visible', timeout: 10000});
  check(true, 'without a token the page asks for one');
  // Chromium logs each refused request (401) as a console error: expected until the token is set.
  check(errors.every((e) => e.includes('401')), `only 401s before the token (${errors.join(' | ')})`);
  await page.fill('#token', TOKEN);
  await page.click('#token-save');
  errors = [];

  // Lists fill without a reload.
  await page.locator(`#jobs li[data-id="${track.id}"]`).waitFor({timeout: 10000});
  await page.locator(`#paths li[data-id="${ident.id}"]`).waitFor({timeout: 10000});
  check(true, 'jobs and paths listed');
  if (shots) await page.screenshot({path: join(shots, 'dashboard.png')});

  // Every plot of each resource renders (an image with a size, no error figure).
  const resources = [['identification', ident.id, `/v1/identifications/${ident.id}`],
    ['optimisation', opt.id, `/v1/optimisations/${opt.id}`], ['tracking', track.id, `/v1/tracking-sessions/${track.id}`]];
  for (const [kind, id, path] of resources) {
    const body = await api('GET', path);
    const links = new Set();
    for (const l of [body.links, body.result && body.result.links]) {
      for (const [k, v] of Object.entries(l || {})) if (k.endsWith('_svg')) links.add(v);
    }
    check(links.size > 0, `${kind}: the resource links ${links.size} plot(s)`);
    await page.click(`#jobs li[data-id="${id}"]`);
    const figures = page.locator('#detail figure[data-loaded]');
    await page.waitForFunction((n) => document.querySelectorAll('#detail figure[data-loaded]').length >= n, links.size, {timeout: 30000});
    const states = await figures.evaluateAll((fs) => fs.map((f) => [f.dataset.plot, f.dataset.loaded,
      f.querySelector('img') ? f.querySelector('img').naturalWidth : 0]));
    check(states.length === links.size, `${kind}: ${states.length} of ${links.size} plots shown`);
    for (const [name, loaded, width] of states) check(loaded === 'yes' && width > 0, `${kind}: plot ${name} rendered (${width} px wide)`);
    if (shots) {
      await page.screenshot({path: join(shots, `${kind}-detail.png`), fullPage: true});
      const imgs = await figures.all();
      for (const [i, f] of imgs.entries()) await f.screenshot({path: join(shots, `${kind}-${states[i][0]}.png`)});
    }
  }

  // A job's state changes in the list without a reload: the paper's bar at 10 mm/s (the slowest
  // allowed) is a slide of about 50 s simulated, seconds of wall time (the list is polled once a second).
  const seen = new Set();
  const second = await api('POST', '/v1/identifications', {bar: 'preset:paper', speed_m_s: 0.01});
  const row = page.locator(`#jobs li[data-id="${second.id}"]`);
  await row.waitFor({timeout: 10000});
  const deadline = Date.now() + 60000;
  while (Date.now() < deadline) {
    const s = await row.getAttribute('data-state');
    seen.add(s);
    if (s === 'succeeded' || s === 'failed') break;
    await page.waitForTimeout(100);
  }
  check(seen.has('succeeded'), `a new job reached succeeded in the page (${[...seen].join(' → ')})`);
  check([...seen].some((s) => s === 'queued' || s === 'running'), 'its earlier state was shown first');

  // The pipeline's buttons: optimise at 5 % speed (a plan of seconds), track it at real time and
  // watch the live telemetry.
  await page.selectOption('#path-select', ident.id);
  await page.fill('#optimise-form input[name="speed_scale"]', '5');
  await page.fill('#optimise-form input[name="derivative_weight"]', '0');
  await page.click('#optimise');
  const slow = await (async () => {
    for (let k = 0; k < 100; ++k) {
      const jobs = await api('GET', '/v1/jobs?order=newest&page_size=1&kind=optimisation');
      if (jobs.jobs.length && jobs.jobs[0].id !== opt.id) return finished(jobs.jobs[0].id);
      await page.waitForTimeout(100);
    }
    throw new Error('the Optimise button made no job');
  })();
  check(slow.state === 'succeeded' && slow.summary.traverse_time_s > 2, `Optimise at 5 %: T ${slow.summary.traverse_time_s} s`);
  await page.waitForFunction((id) => [...document.querySelectorAll('#plan-select option')].some((o) => o.value === id), slow.id, {timeout: 10000});
  await page.selectOption('#plan-select', slow.id);
  await page.selectOption('#track-form select[name="pace"]', 'realtime');
  await page.click('#track');
  const live = page.locator('#detail .live');
  await live.waitFor({timeout: 10000}).catch(async (e) => {
    throw new Error(`${e.message}; message: ${await page.locator('#message').textContent()}; detail: ${await page.locator('#detail').textContent()}`);
  });
  await page.waitForFunction(() => Number((document.querySelector('#detail .live') || {dataset: {}}).dataset.samples || 0) >= 20, null, {timeout: 30000});
  check(true, 'live telemetry arrives while the session runs');
  const session = await api('GET', '/v1/jobs?order=newest&page_size=1&kind=tracking');
  const sessionRow = page.locator(`#jobs li[data-id="${session.jobs[0].id}"]`);
  check(await sessionRow.getAttribute('data-state') === 'running', 'the list shows the session running');
  if (shots) await page.screenshot({path: join(shots, 'live.png'), fullPage: true});

  // The e-stop button latches the robot (the running session stops), the reset unlatches it.
  await page.click('#estop');
  let robot;
  for (let k = 0; k < 50; ++k) {
    robot = await api('GET', '/v1/robot/state');
    if (robot.estop_latched) break;
    await page.waitForTimeout(100);
  }
  check(robot.estop_latched, 'E-STOP latched the robot');
  await page.locator('#robot', {hasText: 'E-STOP latched'}).waitFor({timeout: 10000});
  // The session's view follows: its heading shows the final state, its figures the e-stop.
  await page.waitForFunction(() => /· (failed|canceled)$/.test(document.querySelector('#detail h2').textContent), null, {timeout: 30000});
  const heading = await page.locator('#detail h2').textContent();
  check(/tracking .* · failed$/.test(heading), `the live session ended by the e-stop (${heading})`);
  await page.locator('#detail table.figures', {hasText: 'estopped'}).waitFor({timeout: 10000});
  check(true, 'its figures say estopped');
  await page.waitForFunction((id) => (document.querySelector(`#jobs li[data-id="${id}"]`) || {dataset: {}}).dataset.state === 'failed',
    session.jobs[0].id, {timeout: 10000});
  check(true, 'and the list shows it failed, without a reload');
  if (shots) await page.screenshot({path: join(shots, 'estop.png'), fullPage: true});
  await page.click('#reset');
  await page.locator('#robot', {hasText: 'robot: idle'}).waitFor({timeout: 10000});
  check(!(await api('GET', '/v1/robot/state')).estop_latched, 'Reset unlatched the e-stop');

  check(errors.length === 0, `no console or page errors after the token${errors.length ? `: ${errors.join(' | ')}` : ''}`);
} catch (e) {
  check(false, `unexpected: ${e.stack || e}`);
} finally {
  if (browser) await browser.close();
  server.kill('SIGTERM');
  await new Promise((r) => server.once('exit', r));
  rmSync(work, {recursive: true, force: true});
}
console.log(failures ? `${failures} failure(s)` : 'all passed');
process.exit(failures ? 1 : 0);
