// The live page's script: one WebSocket carries the state (JSON, ten times a second, with the
// plot points since the last one) and the frames (binary: meta length u32, capture-to-sent age
// f64 in ms, overlay JSON, JPEG). window.servoView counts what was painted, for tests.
"use strict";

const $ = (id) => document.getElementById(id);
const token = new URLSearchParams(location.search).get("token");
const view = (window.servoView = {
  frames: 0, states: 0, plotUpdates: 0, lastAgeMs: null, visionRestarts: null,
  lastCommand: null, connected: false,
});

// ---- plots ---------------------------------------------------------------------------------
const WINDOW_S = 60;
const cols = { t: [], mm: [], deg: [], tmm: [], tdeg: [], step: [], lstep: [], total: [], ltotal: [] };
let lastT = -Infinity;
let limits = null;

function plot(el, title, series) {
  const width = Math.max(300, Math.floor(($(el).parentElement.clientWidth - 32) / 2));
  const opts = {
    title, width, height: 200,
    scales: { x: { time: false } },
    series: [{ label: "t (s)" }].concat(series),
    axes: [{}, { size: 50 }],
  };
  return new uPlot(opts, [[]].concat(series.map(() => [])), $(el));
}
const plots = {
  mm: plot("plot-mm", "pose error (mm)", [
    { label: "measured", stroke: "#1565c0", width: 1.5 },
    { label: "true (simulation)", stroke: "#2e7d32", width: 1.5 }]),
  deg: plot("plot-deg", "pose error (deg)", [
    { label: "measured", stroke: "#1565c0", width: 1.5 },
    { label: "true (simulation)", stroke: "#2e7d32", width: 1.5 }]),
  step: plot("plot-step", "correction per tick (mm)", [
    { label: "step", stroke: "#6a1b9a", width: 1.5 },
    { label: "limit", stroke: "#c62828", dash: [6, 4] }]),
  total: plot("plot-total", "accumulated correction (mm)", [
    { label: "total", stroke: "#6a1b9a", width: 1.5 },
    { label: "limit", stroke: "#c62828", dash: [6, 4] }]),
};

function addPoints(points) {
  for (const p of points) {
    const t = p[1];
    if (!(t > lastT)) continue;
    lastT = t;
    cols.t.push(t); cols.mm.push(p[2]); cols.deg.push(p[3]); cols.tmm.push(p[4]);
    cols.tdeg.push(p[5]); cols.step.push(p[6]); cols.total.push(p[8]);
    cols.lstep.push(limits ? limits.step_mm : null);
    cols.ltotal.push(limits ? limits.total_mm : null);
  }
  let cut = 0;
  while (cut < cols.t.length && cols.t[cut] < lastT - WINDOW_S) cut++;
  if (cut > 0) for (const k in cols) cols[k].splice(0, cut);
}

function redraw() {
  plots.mm.setData([cols.t, cols.mm, cols.tmm]);
  plots.deg.setData([cols.t, cols.deg, cols.tdeg]);
  plots.step.setData([cols.t, cols.step, cols.lstep]);
  plots.total.setData([cols.t, cols.total, cols.ltotal]);
  view.plotUpdates++;
}

// ---- state ---------------------------------------------------------------------------------
const f = (v, d = 2) => (v === null || v === undefined ? "-" : Number(v).toFixed(d));
function badge(id, text, cls) { const e = $(id); e.textContent = text; e.className = "badge " + cls; }
function rows(id, header, list) {
  $(id).innerHTML = header + list.map((r) => "<tr>" + r.map((c) => "<td>" + c + "</td>").join("") + "</tr>").join("");
}

function onState(s) {
  view.states++;
  limits = s.limits;
  $("system").textContent = s.system;
  $("t").textContent = f(s.t_s, 1);
  badge("alter", "ALTER " + s.alter, {running: "ok", ended: "bad"}[s.alter_state] || "warn");
  badge("armed", s.armed ? "ARMED" : "DISARMED", s.armed ? "warn" : "off");
  badge("hold", "HOLD", s.hold ? "warn" : "off");
  badge("clip", "CLIP", s.clip ? "warn" : "off");
  badge("outlier", "OUTLIER", s.outlier ? "warn" : "off");
  badge("armlimit", "ARM LIMIT", s.arm_limit ? "warn" : "off");
  badge("vision", "vision " + s.vision, s.vision === "up" ? "ok" : "bad");
  $("vision-restarts").textContent = s.vision_restarts;
  view.visionRestarts = s.vision_restarts;
  $("hold-reason").textContent = s.hold ? "HOLD: " + s.hold_reason : "";
  const n = s.newest, L = s.limits;
  rows("newest", "<tr><th></th><th>mm</th><th>deg</th></tr>", [
    ['<span title="from control\'s telemetry: the distance of the measured pose from the desired one, as the true error is">pose error, measured (telemetry)</span>', f(n.err_mm), f(n.err_deg, 3)],
    ["pose error, true" + (s.truth ? "" : " (no ground truth)"), f(n.true_mm), f(n.true_deg, 3)],
    ["correction this tick", f(n.step_mm, 3), f(n.step_deg, 4)],
    ["per-tick limit (safety.max_step_*)", f(L.step_mm), f(L.step_deg)],
    ["accumulated correction", f(n.total_mm), f(n.total_deg, 3)],
    ["total limit (safety.max_total_*)", f(L.total_mm), f(L.total_deg)],
  ]);
  const c = s.counters, l = s.link;
  rows("counters", "", [
    ["pages open on this server", s.pages],
    ["ALTER ticks seen", c.ticks], ["missed replies", c.missed_replies],
    ["late reply now", l.late_now ? "yes" : "no"],
    ["simulated VAL II: ALTER on", l.sim_alter_on === null ? "- (real VAL II)" : (l.sim_alter_on ? "yes" : "no")],
    ["simulated VAL II: consecutive misses", l.sim_consecutive_misses ?? "-"],
    ["pose samples", c.pose_samples], ["rejected frames", c.rejected_frames],
    ["frames the camera's driver dropped", c.camera_dropped],
    ["ticks holding", c.hold_ticks], ["ticks clipped", c.clip_ticks],
    ["ticks with an outlier", c.outlier_ticks], ["ticks cut at the arm's limits", c.arm_limit_ticks],
  ]);
  const h = l.host;
  rows("hostlink", "", h ? [
    ["requests / replies", h.requests + " / " + h.replies],
    ["late replies (host's clock)", h.late_replies], ["misses the controller reported", h.missed_reported],
    ["NAKs sent / received", h.naks_sent + " / " + h.naks_received], ["CRC errors", h.crc_errors],
    ["retransmits", h.retransmits], ["duplicates / out of sequence", h.duplicates + " / " + h.out_of_sequence],
    ["resyncs / link restarts", h.resyncs + " / " + h.link_restarts],
    ["protocol errors", h.protocol_errors], ["ALTER ends", h.alter_ends],
  ] : [["control's counters", "none yet"]]);
  rows("latency", "<tr><th>what</th><th>p50</th><th>p99</th><th>max</th><th>n</th></tr>",
    s.latency_ms.map((r) => ['<span title="' + r.what + '">' + r.name + "</span>", f(r.p50, 3), f(r.p99, 3), f(r.max, 3), r.count]));
  rows("processes", "<tr><th>process</th><th>pid</th><th>restarts</th></tr>",
    s.processes.map((p) => [p.name, p.pid ?? "down", p.restarts]));
  addPoints(s.points);
  redraw();
}

// ---- frames --------------------------------------------------------------------------------
const canvas = $("image"), ctx = canvas.getContext("2d");
let painting = false;

function drawOverlay(m) {
  const k = canvas.width / m.width;
  ctx.lineWidth = 2;
  if (m.axes) {
    const a = m.axes;
    for (const [end, color] of [[a.x, "#e53935"], [a.y, "#43a047"], [a.z, "#1e88e5"]]) {
      ctx.strokeStyle = color;
      ctx.beginPath(); ctx.moveTo(a.o[0] * k, a.o[1] * k); ctx.lineTo(end[0] * k, end[1] * k); ctx.stroke();
    }
  }
  if (m.ordered && m.dots.length > 1) {
    ctx.strokeStyle = "rgba(255,193,7,0.6)"; ctx.lineWidth = 1;
    ctx.beginPath();
    m.dots.forEach((d, i) => (i ? ctx.lineTo(d[0] * k, d[1] * k) : ctx.moveTo(d[0] * k, d[1] * k)));
    ctx.stroke();
  }
  ctx.font = "11px sans-serif";
  m.dots.forEach((d, i) => {
    ctx.strokeStyle = m.ordered ? "#ffc107" : "#ff5252"; ctx.lineWidth = 2;
    ctx.beginPath(); ctx.arc(d[0] * k, d[1] * k, 5, 0, 2 * Math.PI); ctx.stroke();
    if (m.ordered) { ctx.fillStyle = "#ffeb3b"; ctx.fillText(String(i), d[0] * k + 6, d[1] * k - 6); }
  });
  ctx.fillStyle = "rgba(0,0,0,0.6)"; ctx.fillRect(0, 0, canvas.width, 20);
  ctx.fillStyle = "#fff"; ctx.font = "13px sans-serif";
  ctx.fillText("frame " + m.frame + "  " + m.status + "  RMS " + f(m.rms_px, 3) + " px  dots " + m.dots.length, 6, 15);
}

function onFrame(buf, received) {
  if (painting) return; // the newest frame is enough: skip while one is being decoded
  const dv = new DataView(buf);
  const n = dv.getUint32(0, true), sentAge = dv.getFloat64(4, true);
  const meta = JSON.parse(new TextDecoder().decode(new Uint8Array(buf, 12, n)));
  const blob = new Blob([new Uint8Array(buf, 12 + n)], { type: "image/jpeg" });
  painting = true;
  createImageBitmap(blob).then((bmp) => requestAnimationFrame(() => {
    ctx.drawImage(bmp, 0, 0, canvas.width, canvas.height);
    drawOverlay(meta);
    const paint = performance.now() - received;
    view.frames++;
    view.lastAgeMs = sentAge + paint;
    $("age-total").textContent = f(view.lastAgeMs, 1);
    $("age-sent").textContent = f(sentAge, 1);
    $("age-paint").textContent = f(paint, 1);
    $("frame").textContent = meta.frame;
    $("pose-status").textContent = meta.status;
    $("rms").textContent = f(meta.rms_px, 3);
    painting = false;
  })).catch(() => { painting = false; });
}

// ---- connection and buttons ----------------------------------------------------------------
function connect() {
  const ws = new WebSocket((location.protocol === "https:" ? "wss://" : "ws://") + location.host + "/ws" +
    (token ? "?token=" + encodeURIComponent(token) : ""));
  ws.binaryType = "arraybuffer";
  ws.onopen = () => { view.connected = true; badge("conn", "live", "ok"); };
  ws.onclose = () => { view.connected = false; badge("conn", "disconnected", "bad"); setTimeout(connect, 1000); };
  ws.onmessage = (ev) => {
    if (typeof ev.data === "string") {
      const m = JSON.parse(ev.data);
      if (m.kind === "history") { addPoints(m.points); redraw(); } else if (m.kind === "state") onState(m);
    } else onFrame(ev.data, performance.now());
  };
}

for (const b of document.querySelectorAll("button[data-cmd]")) {
  if (!token) { b.disabled = true; b.title = "open the page with the ?token= the supervisor printed"; }
  b.onclick = async () => {
    const cmd = b.dataset.cmd;
    $("answer").textContent = cmd + ": asking...";
    try {
      const r = await fetch("/api/command/" + cmd, { method: "POST", headers: { "x-servo-token": token || "" } });
      const a = await r.json();
      view.lastCommand = { cmd, accepted: a.accepted, message: a.message };
      $("answer").textContent = cmd + ": " + (a.accepted ? "done: " : "refused: ") + a.message;
    } catch (e) {
      view.lastCommand = { cmd, accepted: false, message: String(e) };
      $("answer").textContent = cmd + ": " + e;
    }
  };
}
if (!token) $("answer").textContent = "buttons need the token: open the URL the supervisor printed";
connect();
