// optrack dashboard: one ES module, no framework and no build step. Everything it shows comes
// from the public API (/v1, docs/api.md); with an API token configured it sends
// `Authorization: Bearer` on every /v1 request, the plots and the event streams included
// (fetch, not <img src> or EventSource, which cannot carry the header).

const $ = (sel) => document.querySelector(sel);
const TOKEN_KEY = 'optrack.token';
const POLL_MS = 1000;

const state = {
  token: localStorage.getItem(TOKEN_KEY) || '',
  selected: null,          // {type: 'job' | 'path', id, kind}
  selectedJobState: null,  // last seen state of the selected job (re-render on change)
  jobs: [],
  firstPoll: true,         // on the first load, show the newest finished job
  paths: [],
  plans: [],
  detailAbort: null,       // aborts the selected item's requests and streams
  objectUrls: [],
};

// ---- HTTP ----------------------------------------------------------------------------------

class ApiError extends Error {
  constructor(status, problem) {
    super(problem && (problem.detail || problem.title) ? `${problem.title}: ${problem.detail || ''}` : `HTTP ${status}`);
    this.status = status;
    this.problem = problem;
  }
}

function headers(extra = {}) {
  const h = {...extra};
  if (state.token) h.Authorization = `Bearer ${state.token}`;
  return h;
}

async function request(method, path, body, signal) {
  const init = {method, headers: headers(body === undefined ? {} : {'Content-Type': 'application/json'}), signal};
  if (body !== undefined) init.body = JSON.stringify(body);
  const res = await fetch(path, init);
  if (res.status === 401) showTokenBar(true);
  const type = res.headers.get('Content-Type') || '';
  const data = type.includes('json') ? await res.json() : await res.text();
  if (!res.ok) throw new ApiError(res.status, typeof data === 'object' ? data : null);
  return data;
}
const get = (path, signal) => request('GET', path, undefined, signal);
const post = (path, body) => request('POST', path, body);

// Server-Sent Events over fetch (so that the token goes along): yields {event, data}.
async function* events(path, signal) {
  const res = await fetch(path, {headers: headers({Accept: 'text/event-stream'}), signal});
  if (!res.ok) throw new ApiError(res.status, await res.json().catch(() => null));
  const reader = res.body.pipeThrough(new TextDecoderStream()).getReader();
  let buffer = '';
  for (;;) {
    const {value, done} = await reader.read();
    if (done) return;
    buffer += value.replace(/\r\n/g, '\n');
    let end;
    while ((end = buffer.indexOf('\n\n')) >= 0) {
      const frame = buffer.slice(0, end);
      buffer = buffer.slice(end + 2);
      let event = 'message';
      let data = '';
      for (const line of frame.split('\n')) {
        if (line.startsWith('event:')) event = line.slice(6).trim();
        else if (line.startsWith('data:')) data += line.slice(5).trim();
      }
      if (data) yield {event, data: JSON.parse(data)};
    }
  }
}

// ---- small DOM helpers (text only: names and messages come from users) -----------------------

function el(tag, attrs = {}, ...children) {
  const e = document.createElement(tag);
  for (const [k, v] of Object.entries(attrs)) {
    if (k === 'class') e.className = v;
    else if (k === 'text') e.textContent = v;
    else if (k.startsWith('on')) e.addEventListener(k.slice(2), v);
    else e.setAttribute(k, v);
  }
  for (const c of children) if (c !== null && c !== undefined) e.append(c);
  return e;
}

function say(text, kind = 'info') {
  const m = $('#message');
  m.textContent = text;
  m.className = kind;
  m.hidden = !text;
}

function showTokenBar(show) {
  const bar = $('#token-bar');
  const was_hidden = bar.hidden;
  bar.hidden = !show;
  if (show && was_hidden) $('#token').focus();  // once, not on every refused poll
}

function fmt(x) {
  if (x === null || x === undefined) return '—';
  if (typeof x === 'number') {
    if (!Number.isFinite(x)) return String(x);
    if (Number.isInteger(x)) return String(x);
    const a = Math.abs(x);
    return a !== 0 && (a < 1e-3 || a >= 1e5) ? x.toExponential(3) : x.toPrecision(4);
  }
  if (Array.isArray(x)) return x.map(fmt).join(', ');
  if (typeof x === 'object') return JSON.stringify(x);
  return String(x);
}

// The unit a figure's key names (docs/formats.md: _s, _m, _N, _rad, ...).
function unitOf(key) {
  const units = [['_ms', 'ms'], ['_s', 's'], ['_m', 'm'], ['_N', 'N'], ['_rad', 'rad'], ['_kg', 'kg']];
  for (const [suffix, unit] of units) if (key.endsWith(suffix)) return unit;
  if (key.endsWith('fraction')) return '(share)';
  return '';
}

// A figure with its unit; lengths below 10 cm in mm, as an engineer reads a deviation.
function withUnit(key, x) {
  const unit = unitOf(key);
  if (typeof x !== 'number' || !unit) return fmt(x);
  if (unit === 'm' && Math.abs(x) < 0.1) return `${fmt(1000 * x)} mm`;
  return `${fmt(x)} ${unit}`;
}

function figuresTable(obj, keys) {
  const t = el('table', {class: 'figures'});
  for (const k of keys) {
    if (!(k in obj)) continue;
    t.append(el('tr', {}, el('td', {text: k}), el('td', {text: withUnit(k, obj[k])})));
  }
  return t;
}

function shortId(id) { return id.slice(0, 8); }

function jobLabel(j) {
  const s = j.summary || {};
  const short = (x) => (typeof x === 'number' ? x.toPrecision(3) : fmt(x));
  if (j.kind === 'optimisation' && s.traverse_time_s !== undefined) return `optimisation · T ${short(s.traverse_time_s)} s`;
  if (j.kind === 'tracking' && s.figures && s.figures.traverse_time_s !== undefined) {
    return `tracking · ${short(s.figures.traverse_time_s)} s`;
  }
  if (j.kind === 'tracking' && typeof s.traverse_time_s === 'number') return `tracking · ${short(s.traverse_time_s)} s`;
  if (s.status) return `${j.kind} · ${s.status}`;
  return j.kind;
}

// ---- lists -----------------------------------------------------------------------------------

function renderJobs() {
  const ul = $('#jobs');
  ul.replaceChildren(...state.jobs.map((j) => {
    const li = el('li', {'data-id': j.id, 'data-state': j.state, onclick: () => select({type: 'job', id: j.id, kind: j.kind})},
      el('span', {class: 'name', text: `${shortId(j.id)} ${jobLabel(j)}`, title: j.id}),
      el('span', {class: `state state-${j.state}`, text: j.done ? j.state
        : `${j.state}${j.progress ? ` ${Math.round(100 * (j.progress.fraction || 0))} %` : ''}`}));
    if (state.selected && state.selected.id === j.id) li.classList.add('selected');
    return li;
  }));
}

function renderPaths() {
  const ul = $('#paths');
  ul.replaceChildren(...state.paths.map((p) => {
    const li = el('li', {'data-id': p.id, onclick: () => select({type: 'path', id: p.id})},
      el('span', {class: 'name', text: p.name || shortId(p.id), title: p.id}),
      el('span', {class: 'state', text: `${p.sample_count} × ${p.dof}`}));
    if (state.selected && state.selected.type === 'path' && state.selected.id === p.id) li.classList.add('selected');
    return li;
  }));
  fillSelect($('#path-select'), state.paths.map((p) => [p.id, `${p.name || 'path'} (${shortId(p.id)})`]));
}

function fillSelect(select, options) {
  const keep = select.value;
  select.replaceChildren(...options.map(([v, label]) => el('option', {value: v, text: label})));
  if (options.some(([v]) => v === keep)) select.value = keep;
}

async function poll() {
  try {
    const ready = await fetch('/readyz').then((r) => r.json()).catch(() => ({status: 'unreachable'}));
    const server = $('#server');
    server.textContent = `server ${ready.status}`;
    server.className = `badge ${ready.status === 'ready' ? 'ok' : 'bad'}`;
    const robot = await get('/v1/robot/state');
    const badge = $('#robot');
    badge.textContent = robot.estop_latched ? 'robot: E-STOP latched'
      : `robot: ${robot.mode}${robot.session ? ` (${robot.session.kind} ${shortId(robot.session.id)})` : ''}`;
    badge.className = `badge ${robot.estop_latched ? 'bad' : robot.mode === 'busy' ? 'run' : 'ok'}`;
    badge.dataset.mode = robot.mode;
    $('#estop').classList.toggle('latched', robot.estop_latched);
    $('#reset').disabled = !robot.estop_latched;
    const jobs = await get('/v1/jobs?order=newest&page_size=30');
    state.jobs = jobs.jobs;
    renderJobs();
    if (state.firstPoll && !state.selected) {
      const newest = state.jobs.find((j) => j.done);
      if (newest) select({type: 'job', id: newest.id, kind: newest.kind});
    }
    state.firstPoll = false;
    const plans = await get('/v1/jobs?order=newest&page_size=30&kind=optimisation&state=succeeded');
    fillSelect($('#plan-select'), plans.jobs.map((j) => [j.id, `${shortId(j.id)} · T ${fmt(j.summary && j.summary.traverse_time_s)} s`]));
    const paths = await get('/v1/paths?order=newest&page_size=30');
    state.paths = paths.paths;
    renderPaths();
    // The selected job changed state: show it again (figures and plots appear when it ends).
    if (state.selected && state.selected.type === 'job') {
      const j = state.jobs.find((x) => x.id === state.selected.id);
      if (j && state.selectedJobState !== null && j.state !== state.selectedJobState) showDetail();
    }
  } catch (e) {
    if (!(e instanceof ApiError && e.status === 401)) say(`Polling failed: ${e.message}`, 'error');
  } finally {
    setTimeout(poll, POLL_MS);
  }
}

// ---- detail ----------------------------------------------------------------------------------

function select(item) {
  state.selected = item;
  state.selectedJobState = null;
  renderJobs();
  renderPaths();
  showDetail();
}

function resetDetail() {
  if (state.detailAbort) state.detailAbort.abort();
  state.detailAbort = new AbortController();
  for (const u of state.objectUrls) URL.revokeObjectURL(u);
  state.objectUrls = [];
  return state.detailAbort.signal;
}

// Every `<name>_svg` link of a resource (its own links and its result's), in the order of the
// paper's figures: the path, the profile before the limits, the speeds before the signals.
const PLOT_ORDER = ['path', 'profile', 'limits', 'speed', 'tcp', 'controls', 'errors', 'lambda'];
function plotLinks(body) {
  const out = [];
  for (const links of [body.links, body.result && body.result.links]) {
    if (!links) continue;
    for (const [k, v] of Object.entries(links)) if (k.endsWith('_svg') && !out.some((o) => o[1] === v)) out.push([k.slice(0, -4), v]);
  }
  const rank = (name) => (PLOT_ORDER.includes(name) ? PLOT_ORDER.indexOf(name) : PLOT_ORDER.length);
  return out.sort((a, b) => rank(a[0]) - rank(b[0]));
}

async function plotFigure(name, url, signal) {
  const fig = el('figure', {'data-plot': name});
  const caption = el('figcaption', {text: `${name} — ${url}`});
  try {
    const res = await fetch(url, {headers: headers({Accept: 'image/svg+xml'}), signal});
    if (!res.ok) throw new ApiError(res.status, await res.json().catch(() => null));
    const blob = await res.blob();
    const u = URL.createObjectURL(blob);
    state.objectUrls.push(u);
    const img = el('img', {alt: name, src: u});
    fig.append(img, caption);
    await img.decode().catch(() => {});
    fig.dataset.loaded = img.naturalWidth > 0 ? 'yes' : 'no';
  } catch (e) {
    if (signal.aborted) return fig;
    fig.dataset.loaded = 'error';
    fig.append(el('p', {class: 'hint', text: `${name}: ${e.message}`}), caption);
  }
  return fig;
}

async function plots(container, body, signal) {
  const links = plotLinks(body);
  if (!links.length) return;
  const box = el('div', {class: 'plots'});
  container.append(el('h3', {text: 'Plots'}), box);
  for (const [name, url] of links) box.append(await plotFigure(name, url, signal));
}

// A download that carries the token: fetch, then save the blob.
function download(label, url, filename) {
  return el('button', {type: 'button', text: label, onclick: async () => {
    try {
      const res = await fetch(url, {headers: headers()});
      if (!res.ok) throw new ApiError(res.status, await res.json().catch(() => null));
      const u = URL.createObjectURL(await res.blob());
      el('a', {href: u, download: filename}).click();
      setTimeout(() => URL.revokeObjectURL(u), 1000);
    } catch (e) { say(`Download failed: ${e.message}`, 'error'); }
  }});
}

const FIGURES = {
  optimisation: ['status', 'method', 'traverse_time_s', 'pure_time_s', 'solve_time_s', 'grid_points', 'profile_nodes', 'iterations', 'message'],
  identification: ['rms_deviation_m', 'max_deviation_m', 'coverage', 'force_within_10pct_fraction',
    'normal_force_rms_error_N', 'orientation_max_error_rad', 'slide_time_s', 'samples', 'path_samples'],
  tracking: ['status', 'traverse_time_s', 'planned_time_s', 'time_vs_planned', 'max_deviation_m', 'rms_deviation_m',
    'spline_deviation_rms_m', 'tracking_deviation_rms_m', 'flange_deviation_rms_m',
    'lambda_min', 'saturation_fraction', 'max_torque_ratio', 'torque_violations', 'settle_time_s', 'message'],
};

async function showDetail() {
  const signal = resetDetail();
  const box = $('#detail');
  const item = state.selected;
  if (!item) return;
  try {
    if (item.type === 'path') {
      const p = await get(`/v1/paths/${item.id}`, signal);
      box.replaceChildren(el('h2', {text: `Path ${p.name || ''}`}),
        figuresTable(p, ['id', 'source', 'sample_count', 'dof', 'created_at']),
        download('Samples (CSV)', `/v1/paths/${p.id}/samples.csv`, `path-${shortId(p.id)}.csv`));
      return;
    }
    const job = await get(`/v1/jobs/${item.id}`, signal);
    state.selectedJobState = job.state;
    const head = el('h2', {text: `${job.kind} ${shortId(job.id)} · ${job.state}`});
    const parts = [head, figuresTable(job, ['id', 'created_at', 'started_at', 'finished_at', 'attempt'])];
    if (job.links && job.links.cancel) {
      parts.push(el('button', {type: 'button', text: 'Cancel', onclick: () => post(job.links.cancel, {}).catch((e) => say(e.message, 'error'))}));
    }
    if (job.error) parts.push(el('p', {class: 'hint', text: `${job.error.title}: ${job.error.detail || ''}`}));
    box.replaceChildren(...parts);
    const resource = job.links && job.links.resource;
    if (!resource) return;
    const body = await get(resource, signal);
    if (job.kind === 'optimisation' && body.result) {
      box.append(figuresTable(body.result, FIGURES.optimisation));
      if (body.result.max_limit_excess) {
        const m = body.result.max_limit_excess;
        box.append(el('p', {text: `Own check: worst limit excess ${fmt(m.relative)} (${m.kind}, joint ${m.joint + 1}, s ${fmt(m.s)}) over ${m.points} points; ${fmt(m.at_nodes)} at the nodes.`}));
      }
      if (job.state === 'succeeded') {
        box.append(download('Profile (CSV)', `${resource}/profile.csv`, `profile-${shortId(job.id)}.csv`), ' ',
          download('Trajectory (CSV, 4 ms)', `${resource}/trajectory.csv`, `trajectory-${shortId(job.id)}.csv`));
      }
    } else if (job.kind === 'identification' && body.result) {
      const r = body.result;
      box.append(el('p', {text: `Status: ${r.status}${r.path_id ? ` · path ${shortId(r.path_id)}` : ''}`}));
      if (r.figures) box.append(figuresTable(r.figures, FIGURES.identification));
    } else if (job.kind === 'tracking') {
      if (body.figures) box.append(figuresTable(body.figures, FIGURES.tracking));
      if (!job.done) live(box, job.id, signal);
      if (body.links && body.links.stop && !job.done) {
        box.append(el('button', {type: 'button', text: 'Stop (ramp down on the path)', onclick: () => post(body.links.stop, {}).catch((e) => say(e.message, 'error'))}));
      }
    }
    await plots(box, body, signal);
  } catch (e) {
    if (!signal.aborted) box.append(el('p', {class: 'hint', text: `Could not load: ${e.message}`}));
  }
}

// ---- live telemetry of a tracking session ----------------------------------------------------

// Axis ticks at 1, 2 or 5 times a power of ten, covering [lo, hi].
function niceTicks(lo, hi, count = 5) {
  const raw = (hi - lo) / count;
  const mag = 10 ** Math.floor(Math.log10(raw));
  const step = [1, 2, 5, 10].map((m) => m * mag).find((st) => st >= raw);
  const first = Math.floor(lo / step + 1e-9) * step;
  const last = Math.ceil(hi / step - 1e-9) * step;
  const ticks = [];
  for (let k = 0; first + k * step <= last + step * 1e-9; ++k) {
    const v = first + k * step;
    ticks.push(Math.abs(v) < step * 1e-9 ? 0 : v);
  }
  return {ticks, step};
}

// A small strip chart on a canvas: x and several y series, axes with labels and units.
class StripChart {
  constructor(canvas, {xLabel, yLabel, series, xRange}) {
    Object.assign(this, {canvas, xLabel, yLabel, series, xRange});
    this.x = [];
    this.ys = series.map(() => []);
    this.pending = false;
  }
  push(x, values) {
    this.x.push(x);
    values.forEach((v, i) => this.ys[i].push(v));
    if (!this.pending) { this.pending = true; requestAnimationFrame(() => { this.pending = false; this.draw(); }); }
  }
  draw() {
    const c = this.canvas;
    const dpr = window.devicePixelRatio || 1;
    const w = c.clientWidth;
    const h = c.clientHeight;
    c.width = w * dpr; c.height = h * dpr;
    const g = c.getContext('2d');
    g.scale(dpr, dpr);
    g.clearRect(0, 0, w, h);
    const L = 70, R = 20, T = 28, B = 44;
    const finite = (a) => a.filter(Number.isFinite);
    const xs = finite(this.x);
    const all = this.ys.flatMap(finite);
    if (!xs.length || !all.length) return;
    let [x0, x1] = this.xRange || [Math.min(...xs), Math.max(...xs)];
    if (x1 === x0) x1 = x0 + 1;
    const yt = niceTicks(Math.min(0, ...all), Math.max(...all) || 1);
    const [y0, y1] = [yt.ticks[0], yt.ticks[yt.ticks.length - 1]];
    const xt = niceTicks(x0, x1);
    if (!this.xRange) [x0, x1] = [xt.ticks[0], xt.ticks[xt.ticks.length - 1]];
    const label = (v, step) => (step >= 1 ? v.toFixed(0) : v.toFixed(Math.min(6, Math.ceil(-Math.log10(step)))));
    const px = (x) => L + (x - x0) / (x1 - x0) * (w - L - R);
    const py = (y) => h - B - (y - y0) / (y1 - y0) * (h - T - B);
    g.font = '13px sans-serif';
    g.strokeStyle = '#d0d7de'; g.fillStyle = '#1b1f24'; g.lineWidth = 1;
    for (const yv of yt.ticks) {
      g.beginPath(); g.moveTo(L, py(yv)); g.lineTo(w - R, py(yv)); g.stroke();
      g.textAlign = 'right'; g.fillText(label(yv, yt.step), L - 6, py(yv) + 4);
    }
    for (const xv of xt.ticks) {
      if (xv < x0 - 1e-12 || xv > x1 + 1e-12) continue;
      g.beginPath(); g.moveTo(px(xv), T); g.lineTo(px(xv), h - B); g.stroke();
      g.textAlign = 'center'; g.fillText(label(xv, xt.step), px(xv), h - B + 18);
    }
    g.fillText(this.xLabel, L + (w - L - R) / 2, h - 6);
    g.save(); g.translate(16, T + (h - T - B) / 2); g.rotate(-Math.PI / 2); g.fillText(this.yLabel, 0, 0); g.restore();
    this.series.forEach((s, i) => {
      g.strokeStyle = s.color; g.lineWidth = 2; g.setLineDash(s.dash || []);
      g.beginPath();
      let pen = false;
      this.x.forEach((x, k) => {
        const y = this.ys[i][k];
        if (!Number.isFinite(x) || !Number.isFinite(y)) { pen = false; return; }
        if (pen) g.lineTo(px(x), py(y)); else g.moveTo(px(x), py(y));
        pen = true;
      });
      g.stroke();
      g.setLineDash([]);
      g.fillStyle = s.color; g.textAlign = 'left';
      g.fillText(s.label, L + 10 + i * 190, 18);
    });
  }
}

function live(box, id, signal) {
  const panel = el('div', {class: 'live', 'data-live': id});
  const status = el('p', {class: 'hint', text: 'Live telemetry (about 50 samples a second)…'});
  const c1 = el('canvas');
  const c2 = el('canvas');
  panel.append(el('h3', {text: 'Live'}), status, c1, c2);
  box.append(panel);
  // Okabe–Ito colours, as in the plots.
  const speed = new StripChart(c1, {xRange: [0, 1], xLabel: 'path coordinate σ [-]', yLabel: 'σ̇ [1/s], λ [-]', series: [
    {label: 'σ̇ tracked [1/s]', color: '#0072B2'}, {label: 'λ (scaling) [-]', color: '#E69F00', dash: [6, 4]}]});
  const dev = new StripChart(c2, {xLabel: 'time t [s]', yLabel: 'deviation [mm]', series: [
    {label: 'TCP deviation from the path [mm]', color: '#D55E00'}]});
  let samples = 0;
  const take = (s) => {
    if (!s || typeof s !== 'object') return;
    speed.push(s.sigma, [s.sigma_dot, s.lambda]);
    dev.push(s.t_s, [1000 * s.deviation_m]);
    samples += 1;
    panel.dataset.samples = String(samples);
    status.textContent = `Live: t ${fmt(s.t_s)} s, σ ${fmt(s.sigma)}, σ̇ ${fmt(s.sigma_dot)} 1/s, λ ${fmt(s.lambda)} — ${samples} samples`;
  };
  (async () => {
    try {
      for await (const {event, data} of events(`/v1/tracking-sessions/${id}/events`, signal)) {
        if (event === 'telemetry') take(data);
        else if (event === 'snapshot') (Array.isArray(data.telemetry) ? data.telemetry : [data.telemetry]).forEach(take);
        else if (event === 'end') { status.textContent = `Ended: ${data.state}`; panel.dataset.ended = data.state; break; }
      }
    } catch (e) {
      if (!signal.aborted) status.textContent = `Live stream failed: ${e.message}`;
    }
  })();
}

// ---- actions ---------------------------------------------------------------------------------

function numberOf(form, name) {
  const v = form.elements[name].value;
  return v === '' ? undefined : Number(v);
}

async function submit(path, body) {
  try {
    const job = await post(path, body);
    say(`Started ${job.kind} ${shortId(job.id)}.`);
    select({type: 'job', id: job.id, kind: job.kind});
  } catch (e) {
    say(`Refused: ${e.message}`, 'error');
  }
}

function wire() {
  $('#token').value = state.token;
  $('#token-toggle').addEventListener('click', () => showTokenBar($('#token-bar').hidden));
  $('#token-save').addEventListener('click', () => {
    state.token = $('#token').value.trim();
    localStorage.setItem(TOKEN_KEY, state.token);
    showTokenBar(false);
    say('Token set.');
  });
  $('#estop').addEventListener('click', async () => {
    try {
      const r = await post('/v1/robot/state:estop');
      const kept = r.estop_stored === 'local' ? ' (kept in this node\'s latch file: the database has not taken it yet)' : '';
      say(`E-stop latched${kept}${r.canceled_queued_jobs ? `; ${r.canceled_queued_jobs} queued session(s) canceled` : ''}.`, 'error');
    } catch (e) { say(`E-stop request failed: ${e.message}`, 'error'); }
  });
  $('#reset').addEventListener('click', async () => {
    try { await post('/v1/robot/state:reset', {}); say('E-stop reset.'); } catch (e) { say(e.message, 'error'); }
  });
  $('#identify-form').addEventListener('submit', (ev) => {
    ev.preventDefault();
    const f = ev.target;
    submit('/v1/identifications', {bar: f.elements.bar.value, force_N: numberOf(f, 'force_N'),
      speed_m_s: numberOf(f, 'speed_m_s'), seed: numberOf(f, 'seed')});
  });
  $('#optimise-form').addEventListener('submit', (ev) => {
    ev.preventDefault();
    const f = ev.target;
    if (!f.elements.path_id.value) { say('No path yet: identify one first.', 'error'); return; }
    const w = numberOf(f, 'derivative_weight');
    const scale = numberOf(f, 'speed_scale');
    const limits = scale !== undefined && scale < 100 ? {limits: {velocity_scale: scale / 100, acceleration_scale: scale / 100}} : {};
    submit('/v1/optimisations', {path_id: f.elements.path_id.value, ...limits, ...(w ? {options: {derivative_weight: w}} : {})});
  });
  $('#track-form').addEventListener('submit', (ev) => {
    ev.preventDefault();
    const f = ev.target;
    if (!f.elements.optimisation_id.value) { say('No succeeded optimisation yet.', 'error'); return; }
    const e = numberOf(f, 'inertia_error');
    submit('/v1/tracking-sessions', {optimisation_id: f.elements.optimisation_id.value, pace: f.elements.pace.value,
      ...(e ? {disturbances: {inertia_error: e}} : {})});
  });
}

wire();
poll();
