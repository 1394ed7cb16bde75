// kneetune serve: the clinic's page, a client of the JSON and WebSocket API (docs/clinic.md).
"use strict";

const $ = id => document.getElementById(id);
const PHASES = ["STF", "STE", "SWF", "SWE"];
const deg = v => v * 180 / Math.PI;
const LIVE = ["building", "running", "paused", "safe"];
const params = new URLSearchParams(location.search);
const TOKEN = window.KT_TOKEN;
const CLIENT = params.get("client") || sessionStorage.getItem("kt-client") ||
  ("browser-" + Math.random().toString(16).slice(2, 8));
sessionStorage.setItem("kt-client", CLIENT);
const OBSERVER_ONLY = params.get("role") === "observer";

// what tests and benchmarks read: cycles received and drawn, gaps in the update sequence, latencies
const kt = window.kt = {client: CLIENT, session: null, state: null, controller: null, received: 0, drawn: 0,
  gaps: 0, seqs: new Set(), lastSeq: -1, latencies: [], received_latencies: [], draw_costs: [], errors: [], ws: null};

async function api(method, path, body) {
  const r = await fetch(path, {method, headers: {"Authorization": "Bearer " + TOKEN, "X-Kneetune-Client": CLIENT,
    "Content-Type": "application/json"}, body: body === undefined ? undefined : JSON.stringify(body)});
  let data = null;
  try { data = await r.json(); } catch (e) { data = null; }
  if (!r.ok) {
    const msg = (data && data.detail) ? data.detail : r.statusText;
    const err = new Error(typeof msg === "string" ? msg : JSON.stringify(msg)); err.status = r.status; throw err;
  }
  return data;
}
function showError(e) { $("error").textContent = e ? (e.status ? e.status + ": " : "") + e.message : ""; if (e) kt.errors.push({status: e.status, message: e.message}); }

// -- form --------------------------------------------------------------------------------------
let OPTIONS = null;
function fill(sel, values, chosen) {
  sel.innerHTML = "";
  for (const v of values) { const o = document.createElement("option"); o.value = o.textContent = v; sel.appendChild(o); }
  if (chosen !== undefined) sel.value = chosen;
}
function customTarget() {
  const phases = {};
  PHASES.forEach((p, m) => { phases[p] = {peak_deg: parseFloat($("cp" + m).value), duration_s: parseFloat($("cd" + m).value)}; });
  return phases;
}
function request() {
  const num = id => { const v = $(id).value; return v === "" ? undefined : Number(v); };
  const kind = $("target").value;
  const target = kind === "normative" ? {kind, speed: $("norm-speed").value} : kind === "custom" ? {kind, phases: customTarget()} : {kind};
  let tunerConfig = {};
  const txt = $("tuner-config").value.trim();
  if (txt) tunerConfig = JSON.parse(txt);
  const body = {plant: $("plant").value, subject: $("subject").value, tuner: $("tuner").value, tuner_config: tunerConfig,
    target, pace: $("pace").value, speed: num("speed"), noise: $("noise").value, seed: num("seed"),
    protocol: {max_cycles: num("max-cycles"), cycles_per_update: num("cpu"), success_window: num("win"), success_required: num("req")}};
  if (num("mass") !== undefined) body.mass_kg = num("mass");
  if (num("height") !== undefined) body.height_m = num("height");
  if (body.plant === "leg") body.leg = $("leg").value;
  return body;
}
function formVisibility() {
  $("leg-row").style.display = $("plant").value === "leg" ? "" : "none";
  $("speed-row").style.display = $("target").value === "normative" ? "" : "none";
  $("custom").style.display = $("target").value === "custom" ? "" : "none";
}
async function previewTarget() {
  formVisibility();
  if (kt.session && LIVE.includes(kt.state)) return;
  const kind = $("target").value;
  const q = new URLSearchParams({subject: $("subject").value, kind: kind === "custom" ? "nominal" : kind, speed: $("norm-speed").value});
  try {
    const t = await api("GET", "/api/target?" + q.toString());
    if (kind === "custom" && $("cp0").value === "") {
      t.peak_deg.forEach((v, m) => { $("cp" + m).value = v.toFixed(1); $("cd" + m).value = t.duration_s[m].toFixed(3); });
    }
    if (kind === "custom") { t.peak_deg = PHASES.map((_, m) => parseFloat($("cp" + m).value)); t.duration_s = PHASES.map((_, m) => parseFloat($("cd" + m).value)); t.cycle_s = t.duration_s.reduce((a, b) => a + b, 0); }
    view.target = t; view.profile = null; schedule();
  } catch (e) { showError(e); }
}

// -- live data -----------------------------------------------------------------------------------
const view = {rows: [], series: null, target: null, profile: null, limits: null, setup: null, pending: []};
function emptySeries() {
  const n = k => Array.from({length: k}, () => []);
  return {xs: [], peak: n(4), dur: n(4), K: n(8), B: n(8), th: n(8)};
}
view.series = emptySeries();
function val(a, j, f) { const v = a ? a[j] : null; return v === null || v === undefined ? null : (f ? f(v) : v); }
function addSeries(r) {
  const S = view.series;
  S.xs.push(r.cycle);
  for (let m = 0; m < 4; m++) {
    S.peak[m].push(val(r.peak_error_deg, m)); S.dur[m].push(val(r.duration_error_pct, m));
    S.K[m].push(val(r.impedance, 3 * m)); S.B[m].push(val(r.impedance, 3 * m + 1)); S.th[m].push(val(r.impedance, 3 * m + 2, deg));
    S.K[m + 4].push(val(r.rendered, 3 * m)); S.B[m + 4].push(val(r.rendered, 3 * m + 1)); S.th[m + 4].push(val(r.rendered, 3 * m + 2, deg));
  }
}
const charts = {};
function makeCharts() {
  const four = (dash, suffix) => PHASES.map((p, m) => ({name: p + (suffix || ""), color: KT_COLORS[m], dash}));
  charts.profile = new LineChart($("c-profile"), {title: "knee angle of the last cycle over the target [deg]", xlabel: "% gait cycle", xrange: [0, 100],
    series: [{name: "target", color: "#000", dash: [6, 4]}, {name: "last cycle", color: "#1f77b4", width: 2.4}]});
  charts.peak = new LineChart($("c-peak"), {title: "peak error [deg] (tolerance band)", xlabel: "gait cycles", series: four()});
  charts.dur = new LineChart($("c-dur"), {title: "duration error [% of cycle] (tolerance band)", xlabel: "gait cycles", series: four()});
  charts.K = new LineChart($("c-K"), {title: "K [N m/rad]: commanded, rendered dashed", xlabel: "gait cycles", series: [...four(), ...four([4, 3], "")].map((s, i) => i >= 4 ? {color: s.color, dash: s.dash} : s)});
  charts.B = new LineChart($("c-B"), {title: "B [N m s/rad]: commanded, rendered dashed", xlabel: "gait cycles", series: [...four(), ...four([4, 3])].map((s, i) => i >= 4 ? {color: s.color, dash: s.dash} : s)});
  charts.th = new LineChart($("c-th"), {title: "theta_e [deg]: commanded, rendered dashed", xlabel: "gait cycles", series: [...four(), ...four([4, 3])].map((s, i) => i >= 4 ? {color: s.color, dash: s.dash} : s)});
  dragHandles(charts.profile);
}
// draw at once when the last drawing is not recent (a cycle's latency is otherwise mostly waiting for a frame);
// drawing takes at most a quarter of the page's time, however long the session (messages that come meanwhile
// are drawn together)
let timer = null, lastDraw = -1e9, lastCost = 0;
const MIN_DRAW_INTERVAL_MS = 40;
function schedule() {
  if (timer !== null) return;
  const wait = lastDraw + Math.max(MIN_DRAW_INTERVAL_MS, 3 * lastCost) - performance.now();
  if (wait <= 0) drawAll(); else timer = setTimeout(drawAll, wait);
}
function drawAll() {
  timer = null;
  const t0 = performance.now();
  const S = view.series, xs = S.xs;
  const t = view.target;
  // profile over the target and its tolerance band
  const px = Array.from({length: 101}, (_, i) => i);
  const tgt = t && t.profile_deg ? t.profile_deg : px.map(() => null);
  const last = view.profile || px.map(() => null);
  let extra = null;
  if (t && t.profile_deg) extra = {bandX: px, bandLo: t.profile_deg.map(v => v - t.tolerance_peak_deg), bandHi: t.profile_deg.map(v => v + t.tolerance_peak_deg)};
  charts.profile.handles = [];
  if (t) {
    let acc = 0;
    t.peak_deg.forEach((p, m) => { acc += t.duration_s[m]; charts.profile.handles.push({x: 100 * acc / t.cycle_s, y: p, color: KT_COLORS[m], label: PHASES[m]}); });
  }
  charts.profile.draw(px, [tgt, last], extra);
  const tolPeak = t ? t.tolerance_peak_deg : 1.5;
  const tolDur = t ? 100 * t.tolerance_duration_s[0] / t.cycle_s : 2;
  charts.peak.o.band = [-tolPeak, tolPeak]; charts.dur.o.band = [-tolDur, tolDur];
  charts.peak.draw(xs, S.peak);
  charts.dur.draw(xs, S.dur);
  charts.K.draw(xs, S.K); charts.B.draw(xs, S.B); charts.th.draw(xs, S.th);
  // the latency of each update drawn in this frame: end of its cycle in the plant -> drawn here
  const now = performance.timeOrigin + performance.now();
  for (const r of view.pending) { if (r.live) { kt.latencies.push(now - 1000 * r.t_end); if (kt.latencies.length > 100000) kt.latencies.shift(); } }
  kt.drawn += view.pending.length; view.pending = [];
  lastDraw = performance.now(); lastCost = lastDraw - t0;
  kt.draw_costs.push(lastCost); if (kt.draw_costs.length > 100000) kt.draw_costs.shift();
}
function addRow(row, live) {
  if (kt.seqs.has(row.seq)) return;
  if (kt.lastSeq >= 0 && row.seq > kt.lastSeq + 1) kt.gaps += row.seq - kt.lastSeq - 1;
  kt.seqs.add(row.seq); kt.lastSeq = Math.max(kt.lastSeq, row.seq); kt.received += 1;
  view.rows.push(row); addSeries(row);
  view.pending.push({t_end: row.t_end, live});
}
function setStatus(s) {
  if (!s) return;
  kt.state = s.state;
  $("state").textContent = s.id + ": " + s.state + (s.error ? " (" + s.error + ")" : "");
  $("cycles").textContent = s.cycles; $("resets").textContent = s.resets; $("falls").textContent = s.falls;
  if (s.phases) phaseBoxes(s.phases);
  if (s.leg && s.leg.rate_hz) legTiming(s.leg);
  $("report-link").href = `/api/sessions/${s.id}/report?token=${TOKEN}`;
  $("report-link").style.visibility = ["stopped", "finished"].includes(s.state) ? "visible" : "hidden";
  buttons();
}
function legTiming(l) {
  $("leg-timing").textContent = `leg loop ${l.rate_hz ? l.rate_hz.toFixed(1) : "-"} Hz, p99 period ${l.period_p99_ms ? l.period_p99_ms.toFixed(2) : "-"} ms, late ticks ${l.late_ticks}, watchdog trips ${(l.watchdog_trips || []).length}`;
}
function phaseBoxes(ph) {
  const el = $("phases"); el.innerHTML = "";
  for (const p of PHASES) {
    const v = ph[p] || {}; const d = document.createElement("div");
    d.className = "phase" + (v.inside ? " inside" : "") + (v.converged ? " converged" : "") + (v.reset ? " reset" : "");
    d.textContent = `${p}: ${v.converged ? "converged" : v.inside ? "inside" : "outside"}${v.reset ? ", reset" : ""}`;
    d.id = "phase-" + p; el.appendChild(d);
  }
}
function addEvent(ev) {
  const tr = document.createElement("tr");
  for (const v of [ev.t, ev.client, ev.action, ev.cycle]) { const td = document.createElement("td"); td.textContent = v; tr.appendChild(td); }
  $("events").tBodies[0].prepend(tr);
}
function setup(s) {
  if (!s || !s.target) return;
  view.setup = s; view.target = s.target; view.limits = [s.limits_low, s.limits_high]; editLimits();
}
function editLimits() {
  if (!view.limits) return;
  const m = PHASES.indexOf($("e-phase").value), j = ["K", "B", "theta_e"].indexOf($("e-param").value);
  let lo = view.limits[0][3 * m + j], hi = view.limits[1][3 * m + j];
  if (j === 2) { lo = deg(lo); hi = deg(hi); }
  $("e-limits").textContent = `limits [${lo.toPrecision(4)}, ${hi.toPrecision(4)}]`;
  $("e-value").min = lo; $("e-value").max = hi;
}
function connect(id) {
  if (kt.ws) { kt.ws.onclose = null; kt.ws.close(); }
  kt.session = id; view.rows = []; view.series = emptySeries(); view.pending = []; kt.seqs = new Set(); kt.lastSeq = -1; kt.received = 0;
  $("events").tBodies[0].innerHTML = "";
  const proto = location.protocol === "https:" ? "wss" : "ws";
  const ws = kt.ws = new WebSocket(`${proto}://${location.host}/api/sessions/${id}/stream?token=${TOKEN}&client=${CLIENT}`);
  ws.onopen = () => { $("conn").textContent = "live"; };
  ws.onclose = () => { $("conn").textContent = "offline"; if (kt.session === id && LIVE.includes(kt.state)) setTimeout(() => connect(id), 1000); };
  ws.onmessage = ev => {
    const m = JSON.parse(ev.data);
    if (m.type === "hello") {
      setStatus(m.status); setup(m.setup);
      for (const r of m.history) addRow(r, false);
      for (const e of m.events) addEvent(e);
    } else if (m.type === "setup") { setup(m.setup);
    } else if (m.type === "cycle") {
      kt.received_latencies.push(performance.timeOrigin + performance.now() - 1000 * m.row.t_end);
      if (kt.received_latencies.length > 100000) kt.received_latencies.shift();
      addRow(m.row, true); view.profile = m.live.profile_deg || view.profile;
      $("cycles").textContent = m.row.cycle; $("resets").textContent = m.row.resets; $("falls").textContent = m.row.falls;
      phaseBoxes(m.live.phases); if (m.live.leg) legTiming(m.live.leg);
      diagnostics(m.live.diagnostics);
    } else if (m.type === "state") { setStatus(m.status); refreshSessions();
    } else if (m.type === "event") { addEvent(m.event); }
    schedule();
  };
}
function diagnostics(d) {
  if (!d) return;
  let s = "";
  if (d.uncertainty) s += "model uncertainty per parameter (1 = prior): " + d.uncertainty.map(v => v.toFixed(2)).join(" ") + "\n";
  if (d.stats && Object.keys(d.stats).length) s += "tuner: " + JSON.stringify(d.stats);
  $("diag").textContent = s;
}

// -- controls ---------------------------------------------------------------------------------------
function inControl() { return kt.controller === CLIENT; }
function buttons() {
  const ctl = inControl() || (kt.controller === null && !OBSERVER_ONLY);
  const st = kt.state;
  $("start").disabled = !ctl || LIVE.includes(st);
  $("pause").disabled = !ctl || st !== "running";
  $("resume").disabled = !ctl || !["paused", "safe"].includes(st);
  $("stop").disabled = !ctl || !LIVE.includes(st);
  $("safe").disabled = !ctl || !["running", "paused"].includes(st);
  $("accept").disabled = !ctl || !["paused", "safe", "stopped", "finished"].includes(st);
  $("e-apply").disabled = !ctl || !["running", "paused"].includes(st);
  $("role").textContent = inControl() ? "in control (" + CLIENT + ")" : "observer (" + CLIENT + ")" + (kt.controller ? ", control: " + kt.controller : "");
  $("take").style.display = inControl() ? "none" : "";
}
async function command(action) {
  showError(null);
  // the state comes from the stream (a response can be older than the stream's news)
  try { await api("POST", `/api/sessions/${kt.session}/${action}`); } catch (e) { showError(e); }
}
async function refreshControl() {
  try { const c = await api("GET", "/api/control"); kt.controller = c.controller; buttons(); } catch (e) { showError(e); }
}
async function refreshSessions() {
  try {
    const list = await api("GET", "/api/sessions");
    const el = $("sessions"); el.innerHTML = "";
    for (const s of list.slice(-12).reverse()) {
      const d = document.createElement("div");
      const done = ["stopped", "finished"].includes(s.state);
      d.innerHTML = `${s.id} ${s.tuner} ${s.state} ${s.cycles} cycles ` + (done ? `<a href="/api/sessions/${s.id}/report?token=${TOKEN}" download>report</a>` : "");
      el.appendChild(d);
    }
    return list;
  } catch (e) { showError(e); return []; }
}
function dragHandles(chart) {
  let drag = null;
  const c = chart.c;
  const pos = ev => { const r = c.getBoundingClientRect(); return chart.toData(ev.clientX - r.left, ev.clientY - r.top); };
  c.addEventListener("mousedown", ev => {
    if ($("target").value !== "custom" || (kt.session && LIVE.includes(kt.state))) return;
    const p = pos(ev); if (!p) return;
    let best = -1, bd = Infinity;
    chart.handles.forEach((h, m) => { const d = Math.abs(h.x - p.x) / 100 * 6 + Math.abs(h.y - p.y) / 30; if (d < bd) { bd = d; best = m; } });
    if (best >= 0 && bd < 0.5) drag = best;
  });
  window.addEventListener("mouseup", () => { drag = null; });
  c.addEventListener("mousemove", ev => {
    if (drag === null) return;
    const p = pos(ev), t = view.target; if (!p || !t) return;
    $("cp" + drag).value = p.y.toFixed(1);
    if (drag < 3) {  // the boundary between this phase and the next moves; the cycle stays
      const d = PHASES.map((_, m) => parseFloat($("cd" + m).value));
      const start = d.slice(0, drag).reduce((a, b) => a + b, 0), end = start + d[drag] + d[drag + 1];
      const x = Math.min(end - 0.01, Math.max(start + 0.01, p.x / 100 * t.cycle_s));
      $("cd" + drag).value = (x - start).toFixed(3); $("cd" + (drag + 1)).value = (end - x).toFixed(3);
    }
    previewTarget();
  });
}

async function init() {
  $("patient-link").href = `/patient?token=${TOKEN}`;
  $("openapi-link").href = `/openapi.json?token=${TOKEN}`;
  makeCharts();
  OPTIONS = await api("GET", "/api/options");
  fill($("plant"), OPTIONS.plants, "simulator"); fill($("subject"), OPTIONS.subjects, "adult");
  fill($("tuner"), Object.keys(OPTIONS.tuners), "newton"); fill($("target"), OPTIONS.targets, "nominal");
  fill($("norm-speed"), Object.keys(OPTIONS.normative), "adult"); fill($("pace"), OPTIONS.paces, "realtime");
  fill($("noise"), OPTIONS.noise, "none");
  $("tuner").onchange = () => { $("tuner-config").value = ""; };
  for (const id of ["plant", "target", "subject", "norm-speed"]) $(id).onchange = previewTarget;
  for (let m = 0; m < 4; m++) { $("cp" + m).onchange = previewTarget; $("cd" + m).onchange = previewTarget; }
  $("e-phase").onchange = editLimits; $("e-param").onchange = editLimits;
  $("start").onclick = async () => {
    showError(null);
    try { const r = await api("POST", "/api/sessions", request()); await refreshControl(); connect(r.id); } catch (e) { showError(e); }
  };
  for (const a of ["pause", "resume", "stop", "safe", "accept"]) $(a).onclick = () => command(a);
  $("e-apply").onclick = async () => {
    showError(null);
    const body = {phase: $("e-phase").value, parameter: $("e-param").value, value: Number($("e-value").value)};
    try { await api("PATCH", `/api/sessions/${kt.session}/impedance`, body); } catch (e) { showError(e); }
  };
  $("take").onclick = async () => { try { await api("POST", "/api/control", {takeover: true}); await refreshControl(); } catch (e) { showError(e); } };
  await refreshControl();
  if (kt.controller === null && !OBSERVER_ONLY) { try { await api("POST", "/api/control", {}); } catch (e) { showError(e); } await refreshControl(); }
  const list = await refreshSessions();
  const live = list.filter(s => LIVE.includes(s.state));
  if (live.length) connect(live[live.length - 1].id); else previewTarget();
  setInterval(refreshControl, 2000);
  setInterval(() => { if (!kt.session || !LIVE.includes(kt.state)) refreshSessions().then(l => { const lv = l.filter(s => LIVE.includes(s.state)); if (lv.length && lv[lv.length - 1].id !== kt.session) connect(lv[lv.length - 1].id); }); }, 3000);
  buttons();
  window.addEventListener("resize", schedule);
}
init().catch(showError);
