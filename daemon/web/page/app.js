/* handscand monitoring page: fills index.html from the daemon, live.
 * Endpoints (same origin): GET /api/me (401: go to /login), GET /api/events (Server-Sent Events,
 * one Status JSON per message), GET /api/thumb/<i> and GET /api/camera/<i> (JPEG, 503 before the
 * first frame), GET /api/sessions and GET /api/ratetest (every 10 s), POST /api/control/{start,stop,rate,trigger}
 * (operators only) and POST /logout, both with the X-CSRF-Token header.
 * The JSON is protobuf's mapping: 64-bit counters arrive as strings and are shown verbatim.
 * Chart.js (window.Chart, from /chart.js) is optional. No inline styles (CSP). ASCII only. */
'use strict';

const HISTORY = 600;          // chart samples kept: 10 min at 1 per second
const WARN_WINDOW_MS = 5000;  // a warning counter rising within this makes a camera WARN
const WARN_COUNTERS = ['incomplete', 'timeouts', 'underruns', 'late', 'dropped', 'missing_in_sets',
  'malformed'];
const TILE_DROPS = ['incomplete', 'timeouts', 'underruns', 'dropped', 'malformed'];
const CAMERA_COUNTERS = ['completed', 'incomplete', 'timeouts', 'underruns', 'late', 'dropped',
  'reconnects', 'missing_in_sets', 'malformed', 'packets_received', 'packets_missing',
  'resend_requests', 'packets_resent'];
const DROP_KEYS = ['camera', 'assembler', 'stage', 'store', 'subscriber'];
const SESSION_COUNTERS = { triggers: 'triggers', complete: 'complete', partial: 'partial',
  processed: 'processed', recorded: 'recorded', 'store-dropped': 'store_dropped' };
const COLORS = ['#1565c0', '#c62828', '#2e7d32', '#f9a825', '#6a1b9a', '#00838f', '#ef6c00',
  '#5d4037', '#ad1457', '#455a64'];
const RANK = { OK: 0, WARN: 1, FAIL: 2 };
const DASH = '\u2014';
const BLANK = 'data:image/gif;base64,R0lGODlhAQABAIAAAAAAAP///yH5BAEAAAAALAAAAAABAAEAAAIBRAA7';  // 1x1, clear

const $ = (id) => document.getElementById(id);

let me = null;          // /api/me
let last = null;        // the last Status
let statusCount = 0;
let source = null;      // the EventSource
let lastMessageAt = 0;
let tiles = [];         // one per camera, see makeTile()
let imageCounter = 0;   // cache buster for the JPEGs
let detail = null;      // the open camera detail: {index, chart, pending, loaded, idleFailed}
let charts = null;      // the 10-minute charts, null without Chart.js

// The 10-minute history, one sample per second.
const ring = { labels: [], rate: [], fps: [], backlog: [], drops: {}, latency: new Map() };
DROP_KEYS.forEach((k) => { ring.drops[k] = []; });

// ---------------------------------------------------------------------------------- helpers

// A counter as the JSON has it ("1234" or 1234), as decimal text.
function int(v) {
  if (v === undefined || v === null || v === '') return '0';
  return typeof v === 'string' ? v : String(Math.round(Number(v)));
}
function num(v) { const n = Number(v); return Number.isFinite(n) ? n : 0; }
function fix(v, digits) { return num(v).toFixed(digits); }
// The exact sum of some counters of `obj`, as decimal text.
function sum(obj, keys) {
  try { return keys.reduce((a, k) => a + BigInt(int(obj[k])), 0n).toString(); }
  catch (e) { return String(keys.reduce((a, k) => a + num(obj[k]), 0)); }
}
function setText(node, text) {
  const e = typeof node === 'string' ? $(node) : node;
  if (e && e.textContent !== text) e.textContent = text;
}
function el(tag, attrs, ...children) {
  const e = document.createElement(tag);
  for (const [k, v] of Object.entries(attrs || {})) {
    if (k === 'class') e.className = v;
    else if (k === 'text') e.textContent = v;
    else e.setAttribute(k, v);
  }
  e.append(...children);
  return e;
}
function pad2(n) { return String(n).padStart(2, '0'); }
function duration(seconds) {
  const s = Math.max(0, Math.floor(num(seconds)));
  const h = Math.floor(s / 3600), m = Math.floor((s % 3600) / 60), r = s % 60;
  if (h) return `${h} h ${pad2(m)} min ${pad2(r)} s`;
  return m ? `${m} min ${pad2(r)} s` : `${r} s`;
}
function untilFull(freeGb, mbPerS) {
  if (!(num(mbPerS) > 0)) return DASH;
  const s = num(freeGb) * 1000 / num(mbPerS);
  return s < 3600 ? `${Math.round(s / 60)} min` : `${(s / 3600).toFixed(1)} h`;
}
function enumName(v, prefix) { return String(v || '').replace(prefix, '').toLowerCase(); }
function push(arr, v) {
  arr.push(v);
  if (arr.length > HISTORY) arr.splice(0, arr.length - HISTORY);
}
function clockLabel() {
  const d = new Date();
  return `${pad2(d.getHours())}:${pad2(d.getMinutes())}:${pad2(d.getSeconds())}`;
}

// POST JSON with the CSRF token; never throws: {ok, data} or {ok: false, message}.
async function post(path, body) {
  try {
    const res = await fetch(path, {
      method: 'POST',
      credentials: 'same-origin',
      headers: { 'Content-Type': 'application/json', 'X-CSRF-Token': (me && me.csrf) || '' },
      body: JSON.stringify(body || {}),
    });
    let data = {};
    try { data = await res.json(); } catch (e) { /* no JSON body */ }
    if (!res.ok) return { ok: false, message: (data && data.error) || `HTTP ${res.status}` };
    return { ok: true, data };
  } catch (e) {
    return { ok: false, message: `cannot reach the daemon (${e.message})` };
  }
}

// ------------------------------------------------------------------------------- start, SSE

async function init() {
  try {
    const res = await fetch('/api/me', { credentials: 'same-origin', cache: 'no-store' });
    if (res.status === 401) { location.replace('/login'); return; }
    if (!res.ok) throw new Error(`HTTP ${res.status}`);
    me = await res.json();
  } catch (e) {
    setText('who', 'cannot reach the daemon, retrying...');
    setTimeout(init, 3000);
    return;
  }
  setText('who', `${me.name} (${me.role})`);
  $('signout').hidden = !me.tokens;
  if (me.role === 'operator') buildControls();
  setupCharts();
  connect();
  loadSessions();
  setInterval(loadSessions, 10000);
  loadRatetest();
  setInterval(loadRatetest, 10000);
  setInterval(refreshThumbs, 500);
  setInterval(refreshDetailImage, 1000);
  setInterval(sample, 1000);
  setInterval(checkLink, 1000);
}

function connect() {
  if (typeof window.EventSource === 'undefined') {
    setText('link', 'This browser has no EventSource: no live status.');
    return;
  }
  source = new EventSource('/api/events');
  source.onopen = checkLink;
  source.onmessage = (ev) => {
    let s;
    try { s = JSON.parse(ev.data); } catch (e) { return; }
    lastMessageAt = Date.now();
    showLink(true);
    update(s);
  };
  // The newest set's markers, for view3d.js.
  source.addEventListener('markers', (ev) => {
    window.dispatchEvent(new CustomEvent('handscan-markers', { detail: ev.data }));
  });
  source.onerror = () => {
    showLink(false);
    if (source && source.readyState === EventSource.CLOSED) {  // given up: signed out?
      source.close();
      source = null;
      setTimeout(recheck, 3000);
    }
  };
}

async function recheck() {
  try {
    const res = await fetch('/api/me', { credentials: 'same-origin', cache: 'no-store' });
    if (res.status === 401) { location.replace('/login'); return; }
  } catch (e) { /* still down: reconnect anyway */ }
  connect();
}

function showLink(up) { $('link').classList.toggle('down', !up); }
function checkLink() {
  showLink(!!source && source.readyState === EventSource.OPEN && Date.now() - lastMessageAt < 3000);
}

// ---------------------------------------------------------------------------- live update

function update(s) {
  last = s;
  statusCount += 1;
  setText('daemon', `handscand ${s.daemon_version || ''}`);
  const up = $('uptime');
  setText(up, duration(s.uptime_s));
  up.dataset.seconds = String(num(s.uptime_s));
  setText('holder', s.control_holder || 'nobody');
  updateSession(s);
  updateDrops(s);
  updateStore(s);
  const worst = updateCameras(s);
  const overall = (s.store && s.store.failure) ? 'FAIL' : worst;
  const o = $('overall');
  setText(o, overall);
  o.className = overall.toLowerCase();
  if (detail) updateDetail();
  document.body.dataset.statusTime = String(s.time_unix_ns === undefined ? '' : s.time_unix_ns);
  document.body.dataset.statusCount = String(statusCount);
}

function updateSession(s) {
  const x = s.session;
  setText('session-rate', fix(s.trigger_rate_hz, 1));
  setText('session-name', x ? (x.name || '') : DASH);
  const state = $('session-state');
  const name = x ? enumName(x.state, 'SESSION_STATE_') : '';
  setText(state, x ? name : DASH);
  state.className = name;
  setText('session-elapsed', x ? fix(x.duration_s, 1) : DASH);
  for (const [id, key] of Object.entries(SESSION_COUNTERS)) setText(id, x ? int(x[key]) : DASH);
  setText('session-error', (x && x.error) || '');
  const losses = (x && Array.isArray(x.losses)) ? x.losses : [];
  const list = $('losses');
  if (list.dataset.key !== losses.join('\n')) {
    list.dataset.key = losses.join('\n');
    list.replaceChildren(...losses.map((l) => el('li', { text: l })));
  }
}

function updateDrops(s) {
  const d = s.drops || {};
  DROP_KEYS.forEach((k) => setText(`drop-${k}`, int(d[k])));
  const l = s.trigger_lateness || {};
  setText('late-p50', fix(l.p50_us, 0));
  setText('late-p99', fix(l.p99_us, 0));
  setText('late-max', fix(l.max_us, 0));
  setText('late-count', int(l.count));
}

function updateStore(s) {
  const st = s.store || {};
  setText('store-recording', st.recording ? 'yes' : 'no');
  setText('store-recorded', int(st.recorded));
  setText('store-backlog', `${int(st.backlog_sets)} sets, ${fix(st.backlog_mb, 1)} MB`);
  setText('store-mbps', fix(st.mb_per_s, 1));
  setText('store-compression', num(st.compression) > 0 ? fix(st.compression, 2) : DASH);
  setText('store-failure', st.failure || '');
  const roots = Array.isArray(st.roots) ? st.roots : [];
  const body = $('store-roots').tBodies[0];
  if (body.rows.length !== roots.length) {
    body.replaceChildren(...roots.map(() => el('tr', {}, el('td'), el('td', { class: 'n' }),
      el('td', { class: 'n' }))));
  }
  roots.forEach((r, i) => {
    const cells = body.rows[i].cells;
    setText(cells[0], r.path || '');
    setText(cells[1], fix(r.free_gb, 1));
    setText(cells[2], untilFull(r.free_gb, st.mb_per_s));
  });
}

// ----------------------------------------------------------------------------------- cameras

function makeTile(c, i) {
  const t = {
    name: c.name || `camera ${i}`,
    img: el('img', { class: 'thumb', alt: c.name || `camera ${i}`, src: BLANK }),
    nameEl: el('span', { class: 'name', text: c.name || `camera ${i}` }),
    fps: el('span', { class: 'fps' }),
    drops: el('span', { class: 'drops' }),
    misses: el('span', { class: 'misses' }),
    recent: [],                                // [{t, v: WARN_COUNTERS values}] of the last 5 s
    hist: { labels: [], fps: [], drops: [] },  // 10 minutes, 1 sample per second
    state: 'OK', pending: false, loaded: false, idleFailed: false,
  };
  t.div = el('div', { class: 'camera', 'data-index': String(i), 'data-name': c.name || '',
    'data-state': 'OK', tabindex: '0', role: 'button' },
  t.img,
  el('div', { class: 'line' }, t.nameEl, el('span', { class: 'lbl' }, t.fps, ' fps')),
  el('div', { class: 'line' },
    el('span', { class: 'lbl', title: 'timeouts + underruns + dropped + malformed' }, 'drops ', t.drops),
    el('span', { class: 'lbl', title: 'frame sets that left without this camera' }, 'miss ', t.misses)));
  t.div.addEventListener('click', () => openDetail(i));
  t.div.addEventListener('keydown', (ev) => { if (ev.key === 'Enter') openDetail(i); });
  return t;
}

// OK, WARN or FAIL for camera `c`; records its warning counters in t.recent.
function grade(c, s, t, now) {
  const v = WARN_COUNTERS.map((k) => num(c[k]));
  t.recent.push({ t: now, v });
  // Keep the newest sample at or before the window's start as the baseline.
  while (t.recent.length > 1 && now - t.recent[1].t >= WARN_WINDOW_MS) t.recent.shift();
  const running = !!s.session_running, fps = num(c.fps), rate = num(s.trigger_rate_hz);
  if (c.state === 'CAMERA_STATE_LOST' || c.state === 'CAMERA_STATE_CLOSED' || (running && fps === 0)) {
    return 'FAIL';
  }
  if (running && rate > 0 && fps < 0.8 * rate) return 'WARN';
  for (let k = 1; k < t.recent.length; k += 1) {
    const a = t.recent[k - 1].v, b = t.recent[k].v;
    if (b.some((x, j) => x > a[j])) return 'WARN';
  }
  return 'OK';
}

// Updates the camera tiles; returns the worst state.
function updateCameras(s) {
  const cams = Array.isArray(s.cameras) ? s.cameras : [];
  if (tiles.length !== cams.length) {
    if (detail) closeDetail();
    tiles = cams.map(makeTile);
    $('cameras').replaceChildren(...tiles.map((t) => t.div));
  }
  const now = Date.now();
  let worst = 'OK';
  cams.forEach((c, i) => {
    const t = tiles[i];
    if (s.session_running) t.idleFailed = false;
    if (c.name && c.name !== t.name) {  // renamed in place
      t.name = c.name;
      t.div.dataset.name = c.name;
      t.img.alt = c.name;
      setText(t.nameEl, c.name);
    }
    t.state = grade(c, s, t, now);
    if (c.problem && t.state === 'OK') t.state = 'WARN';
    if (t.div.dataset.state !== t.state) t.div.dataset.state = t.state;
    if (t.div.title !== (c.problem || '')) t.div.title = c.problem || '';
    setText(t.fps, fix(c.fps, 1));
    setText(t.drops, sum(c, TILE_DROPS));
    setText(t.misses, int(c.missing_in_sets));
    if (RANK[t.state] > RANK[worst]) worst = t.state;
  });
  updateProblems(s, cams);
  return worst;
}

// What the daemon says is wrong now: the trigger, then each camera, one line each.
function updateProblems(s, cams) {
  const lines = [];
  if (s.trigger_problem) lines.push(`trigger: ${s.trigger_problem}`);
  cams.forEach((c) => { if (c.problem) lines.push(`${c.name}: ${c.problem}`); });
  const ul = $('problems');
  const text = lines.join('\n');
  if (ul.dataset.text === text) return;
  ul.dataset.text = text;
  ul.replaceChildren(...lines.map((l) => {
    const li = document.createElement('li');
    li.textContent = l;
    return li;
  }));
}

// Loads `url` off-screen and calls done(img) on success, fail() otherwise.
function loadImage(url, done, fail) {
  const img = new Image();
  img.onload = () => done(img);
  img.onerror = () => fail();
  img.src = url;
}

// A camera has a new frame to show once it completed one and is not lost or closed: asking
// otherwise may get a 503, which the browser logs in its console however the error is handled.
function hasFrame(i) {
  const c = last && Array.isArray(last.cameras) ? last.cameras[i] : null;
  return !!c && num(c.completed) > 0 && c.state !== 'CAMERA_STATE_LOST' && c.state !== 'CAMERA_STATE_CLOSED';
}

// Thumbnails: while a session runs, or until a camera's first success (503: keep the old one).
function refreshThumbs() {
  if (!last || document.hidden) return;
  const running = !!last.session_running;
  tiles.forEach((t, i) => {
    if (t.pending || !hasFrame(i) || !(running || (!t.loaded && !t.idleFailed))) return;
    t.pending = true;
    imageCounter += 1;
    loadImage(`/api/thumb/${i}?t=${imageCounter}`, (img) => {
      t.pending = false;
      t.loaded = true;
      img.className = 'thumb';
      img.alt = t.name;
      t.img.replaceWith(img);
      t.img = img;
    }, () => {
      t.pending = false;
      if (!running) t.idleFailed = true;  // no frame and no session: wait for one
    });
  });
}

// ---------------------------------------------------------------------------- camera detail

function openDetail(i) {
  if (detail) closeDetail();
  detail = { index: i, chart: null, pending: false, loaded: false, idleFailed: false };
  $('camera-detail-img').replaceWith(el('img', { id: 'camera-detail-img', alt: 'no frame yet', src: BLANK }));
  const body = $('camera-detail-table').tBodies[0];
  body.replaceChildren(...['role', 'state', 'fps', ...CAMERA_COUNTERS].map((k) =>
    el('tr', { 'data-key': k }, el('th', { text: k.replace(/_/g, ' ') }), el('td'))));
  $('camera-detail').classList.add('open');
  if (window.Chart) {
    detail.chart = lineChart('chart-camera', [dataset('fps', COLORS[0]),
      Object.assign(dataset('drops', COLORS[1]), { yAxisID: 'y1' })], true,
      { y1: { position: 'right', beginAtZero: true, grid: { drawOnChartArea: false } } });
    drawDetailChart();
  }
  updateDetail();
  refreshDetailImage();
  loadSettings(detail);
  $('camera-detail-close').focus();
}

// The camera's settings (GET /api/rig: the rig as the gRPC GetRig gives it).
async function loadSettings(d) {
  const body = $('camera-detail-settings').tBodies[0];
  body.replaceChildren();
  let rig;
  try {
    const res = await fetch('/api/rig', { credentials: 'same-origin', cache: 'no-store' });
    if (!res.ok) return;
    rig = await res.json();
  } catch (e) { return; }
  const c = rig && Array.isArray(rig.cameras) ? rig.cameras[d.index] : null;
  if (!c || detail !== d) return;
  const rows = [['serial', c.serial], ['driver', c.driver], ['size', `${c.width} x ${c.height}`],
    ['pixel format', c.pixel_format], ['exposure (us)', fix(c.exposure_us, 0)],
    ['gain (dB)', fix(c.gain_db, 1)],
    ['white balance r/b', `${fix(c.white_balance_red, 2)} / ${fix(c.white_balance_blue, 2)}`]];
  body.replaceChildren(...rows.map(([k, v]) =>
    el('tr', { 'data-key': k }, el('th', { text: k }), el('td', { text: String(v) }))));
}

function closeDetail() {
  if (!detail) return;
  if (detail.chart) detail.chart.destroy();
  detail = null;
  $('camera-detail').classList.remove('open');
}

function updateDetail() {
  const c = last && Array.isArray(last.cameras) ? last.cameras[detail.index] : null;
  const t = tiles[detail.index];
  if (!c || !t) return;
  setText('camera-detail-title', c.name || `camera ${detail.index}`);
  const info = $('camera-detail-info');
  setText(info, `${enumName(c.role, 'CAMERA_ROLE_')}, ${enumName(c.state, 'CAMERA_STATE_')}: ${t.state}`);
  info.className = t.state.toLowerCase();
  for (const row of $('camera-detail-table').tBodies[0].rows) {
    const k = row.dataset.key;
    let v;
    if (k === 'role') v = enumName(c.role, 'CAMERA_ROLE_');
    else if (k === 'state') v = enumName(c.state, 'CAMERA_STATE_');
    else if (k === 'fps') v = fix(c.fps, 1);
    else v = int(c[k]);
    setText(row.cells[1], v);
  }
}

function refreshDetailImage() {
  if (!detail || !last || detail.pending || !hasFrame(detail.index)) return;
  if (!(last.session_running || (!detail.loaded && !detail.idleFailed))) return;
  const d = detail, running = !!last.session_running;
  d.pending = true;
  imageCounter += 1;
  loadImage(`/api/camera/${d.index}?t=${imageCounter}`, (img) => {
    d.pending = false;
    if (detail !== d) return;  // closed or another camera meanwhile
    d.loaded = true;
    img.id = 'camera-detail-img';
    img.alt = (tiles[d.index] && tiles[d.index].name) || '';
    $('camera-detail-img').replaceWith(img);
  }, () => {
    d.pending = false;
    if (!running) d.idleFailed = true;
  });
}

function drawDetailChart() {
  const t = tiles[detail.index];
  if (!detail.chart || !t) return;
  const ch = detail.chart;
  ch.data.labels = t.hist.labels.slice();
  ch.data.datasets[0].data = t.hist.fps.slice();
  ch.data.datasets[1].data = t.hist.drops.slice();
  ch.update('none');
}

// ---------------------------------------------------------------------------------- charts

function dataset(label, color) {
  return { label, data: [], borderColor: color, backgroundColor: color, fill: false };
}

function lineChart(canvasId, datasets, legend, scales) {
  const canvas = $(canvasId);
  if (!canvas || !window.Chart) return null;
  return new window.Chart(canvas, {
    type: 'line',
    data: { labels: [], datasets },
    options: {
      animation: false,
      responsive: true,
      maintainAspectRatio: false,
      spanGaps: true,
      elements: { point: { radius: 0 }, line: { borderWidth: 1.5, tension: 0 } },
      interaction: { mode: 'index', intersect: false },
      plugins: { legend: { display: legend, labels: { boxWidth: 10 } } },
      scales: {
        x: { ticks: { maxTicksLimit: 6, maxRotation: 0, autoSkip: true } },
        y: { beginAtZero: true },
        ...(scales || {}),
      },
    },
  });
}

function setupCharts() {
  if (typeof window.Chart === 'undefined') {
    $('chart-note').hidden = false;
    return;
  }
  charts = {
    rate: lineChart('chart-rate', [dataset('Hz', COLORS[0])], false),
    fps: lineChart('chart-fps', [dataset('fps', COLORS[2])], false),
    drops: lineChart('chart-drops', DROP_KEYS.map((k, i) => dataset(k, COLORS[i])), true),
    backlog: lineChart('chart-backlog', [dataset('sets', COLORS[4])], false),
    latency: lineChart('chart-latency', [], true),
  };
}

// Once a second: one sample of everything for the charts.
function sample() {
  if (!last) return;
  const s = last, label = clockLabel();
  const cams = Array.isArray(s.cameras) ? s.cameras : [];
  push(ring.labels, label);
  push(ring.rate, num(s.trigger_rate_hz));
  push(ring.fps, cams.length ? Math.min(...cams.map((c) => num(c.fps))) : null);
  const d = s.drops || {};
  DROP_KEYS.forEach((k) => push(ring.drops[k], num(d[k])));
  push(ring.backlog, num(s.store && s.store.backlog_sets));
  // Stage latency: a new stage's series starts with gaps, a vanished one gets gaps.
  const seen = new Set();
  for (const st of Array.isArray(s.stages) ? s.stages : []) {
    const name = st.stage || '?';
    seen.add(name);
    if (!ring.latency.has(name)) ring.latency.set(name, new Array(ring.labels.length - 1).fill(null));
    push(ring.latency.get(name), num(st.p99_ms));
  }
  for (const [name, a] of ring.latency) {
    if (seen.has(name)) continue;
    push(a, null);
    if (a.every((x) => x === null)) ring.latency.delete(name);
  }
  cams.forEach((c, i) => {
    const t = tiles[i];
    if (!t) return;
    push(t.hist.labels, label);
    push(t.hist.fps, num(c.fps));
    push(t.hist.drops, Number(sum(c, TILE_DROPS)));
  });
  if (!document.hidden) drawCharts();
}

function drawCharts() {
  if (detail) drawDetailChart();
  if (!charts) return;
  const fill = (ch, series) => {
    if (!ch) return;
    ch.data.labels = ring.labels.slice();
    series.forEach((arr, i) => { ch.data.datasets[i].data = arr.slice(); });
    ch.update('none');
  };
  fill(charts.rate, [ring.rate]);
  fill(charts.fps, [ring.fps]);
  fill(charts.drops, DROP_KEYS.map((k) => ring.drops[k]));
  fill(charts.backlog, [ring.backlog]);
  const lat = charts.latency;
  if (lat) {
    const names = [...ring.latency.keys()];
    if (lat.data.datasets.map((x) => x.label).join('\n') !== names.join('\n')) {
      lat.data.datasets = names.map((n, i) => dataset(n, COLORS[i % COLORS.length]));
    }
    fill(lat, names.map((n) => ring.latency.get(n)));
  }
}

// ---------------------------------------------------------------------------------- sessions

async function loadSessions() {
  let data;
  try {
    const res = await fetch('/api/sessions', { credentials: 'same-origin', cache: 'no-store' });
    if (res.status === 401) { location.replace('/login'); return; }
    if (!res.ok) return;
    data = await res.json();
  } catch (e) {
    return;  // try again in 10 s
  }
  const list = (data && Array.isArray(data.sessions)) ? data.sessions : [];
  const td = (text, cls) => el('td', cls ? { class: cls, text } : { text });
  const rows = list.map((x) => {
    const state = enumName(x.state, 'SESSION_STATE_');
    const meta = Object.entries(x.metadata || {}).map(([k, v]) => `${k}=${v}`).join(', ');
    return el('tr', { class: `state-${state}` }, td(x.name || ''), td(state),
      td(int(x.triggers), 'n'), td(int(x.complete), 'n'), td(int(x.partial), 'n'),
      td(int(x.recorded), 'n'), td(x.started_by || ''), td(meta));
  });
  if (!rows.length) rows.push(el('tr', {}, el('td', { colspan: '8', class: 'note', text: 'no sessions' })));
  $('sessions').tBodies[0].replaceChildren(...rows);
}

// --------------------------------------------------------------------------------- rate test

let ratetestChart = null;

// The newest rate test's steps (GET /api/ratetest): per step its rate, the sets it completed
// and those it lost (partial, dropped by the store, deadlines missed), as a table and a plot.
async function loadRatetest() {
  let data;
  try {
    const res = await fetch('/api/ratetest', { credentials: 'same-origin', cache: 'no-store' });
    if (res.status === 401) { location.replace('/login'); return; }
    if (!res.ok) return;
    data = await res.json();
  } catch (e) {
    return;  // try again in 10 s
  }
  const steps = (data && Array.isArray(data.sessions)) ? data.sessions : [];
  $('ratetest-note').hidden = steps.length > 0;
  setText('ratetest-name', steps.length ? (steps[0].metadata || {}).ratetest || '' : '');
  const lost = (x) => Number(x.partial || 0) + Number(x.store_dropped || 0) + Number(x.missed_deadlines || 0);
  const td = (text, cls) => el('td', cls ? { class: cls, text } : { text });
  $('ratetest').tBodies[0].replaceChildren(...steps.map((x) => el('tr', { class: lost(x) ? 'lost' : '' },
    td(fix(x.rate_hz, 1), 'n'), td(enumName(x.state, 'SESSION_STATE_')), td(int(x.triggers), 'n'),
    td(int(x.complete), 'n'), td(int(x.partial), 'n'), td(int(x.store_dropped), 'n'),
    td(int(x.missed_deadlines), 'n'), td(String(lost(x)), 'n'))));
  document.body.dataset.ratetestSteps = String(steps.length);
  if (!window.Chart) return;
  const labels = steps.map((x) => fix(x.rate_hz, 1));
  const complete = steps.map((x) => Number(x.complete || 0));
  const lostSets = steps.map(lost);
  if (!ratetestChart) {
    ratetestChart = new window.Chart($('chart-ratetest'), {
      type: 'bar',
      data: { labels, datasets: [
        { label: 'complete sets', data: complete, backgroundColor: COLORS[2] },
        { label: 'sets lost', data: lostSets, backgroundColor: COLORS[1] }] },
      options: { animation: false, responsive: true, maintainAspectRatio: false,
        plugins: { legend: { labels: { boxWidth: 10 } } },
        scales: { x: { title: { display: true, text: 'trigger rate (Hz)' } }, y: { beginAtZero: true } } },
    });
  } else {
    ratetestChart.data.labels = labels;
    ratetestChart.data.datasets[0].data = complete;
    ratetestChart.data.datasets[1].data = lostSets;
    ratetestChart.update();
  }
}

// ------------------------------------------------------------------------- operator controls

function buildControls() {
  const row = (label, input) => el('div', { class: 'row' }, el('label', { for: input.id, text: label }), input);
  const button = (id, text) => el('button', { type: 'button', id, text });
  const name = el('input', { type: 'text', id: 'start-name', placeholder: 'session name', autocomplete: 'off' });
  const rate = el('input', { type: 'number', id: 'start-rate', value: '30', min: '0', step: 'any' });
  const dur = el('input', { type: 'number', id: 'start-duration', value: '0', min: '0', step: 'any' });
  const record = el('input', { type: 'checkbox', id: 'start-record', checked: '' });
  const newRate = el('input', { type: 'number', id: 'rate-input', value: '30', min: '0', step: 'any' });
  const start = button('start-btn', 'Start'), stop = button('stop-btn', 'Stop');
  const rateBtn = button('rate-btn', 'Set rate'), trigger = button('trigger-btn', 'Trigger once');
  const box = el('section', { id: 'controls', class: 'panel' },
    el('h2', { text: 'Control' }),
    row('Name', name), row('Rate (Hz)', rate), row('Duration (s, 0 = until stopped)', dur),
    row('Record frames', record),
    el('div', { class: 'buttons' }, start, stop),
    row('New rate (Hz)', newRate), el('div', { class: 'buttons' }, rateBtn, trigger),
    el('p', { id: 'control-message', class: 'message', role: 'status' }));
  $('controls-slot').append(box);

  start.addEventListener('click', () => {
    const r = Number(rate.value), d = Number(dur.value);
    if (!Number.isFinite(r) || r < 0 || !Number.isFinite(d) || d < 0) {
      showControl(false, 'rate and duration must be numbers >= 0');
      return;
    }
    control('start', { name: name.value.trim(), rate_hz: r, duration_s: d, record_frames: record.checked }, start);
  });
  stop.addEventListener('click', () => control('stop', {}, stop));
  rateBtn.addEventListener('click', () => {
    const r = Number(newRate.value);
    if (!Number.isFinite(r) || r < 0) { showControl(false, 'the rate must be a number >= 0'); return; }
    control('rate', { rate_hz: r }, rateBtn);
  });
  trigger.addEventListener('click', () => control('trigger', { count: 1 }, trigger));
}

function showControl(ok, text) {
  const m = $('control-message');
  if (!m) return;
  m.className = ok === null ? 'message' : `message ${ok ? 'ok' : 'fail'}`;
  setText(m, text);
}

async function control(action, body, btn) {
  showControl(null, `${action}...`);
  btn.disabled = true;
  const r = await post(`/api/control/${action}`, body);
  btn.disabled = false;
  if (r.ok) showControl(true, (r.data && r.data.message) || `${action}: done`);
  else showControl(false, r.message);
}

// ------------------------------------------------------------------------------------ wiring

$('signout').addEventListener('click', async () => {
  await post('/logout', {});
  location.replace('/login');
});
$('camera-detail-close').addEventListener('click', closeDetail);
$('camera-detail').addEventListener('click', (ev) => { if (ev.target === ev.currentTarget) closeDetail(); });
document.addEventListener('keydown', (ev) => { if (ev.key === 'Escape') closeDetail(); });
init();
