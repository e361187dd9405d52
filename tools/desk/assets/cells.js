// The desk's page of several cells: asks /api/cells four times a second and keeps one card per
// cell, in the order the desk sorts them. No framework: the page is small and served from the
// binary.
"use strict";

const token = new URLSearchParams(location.search).get("token") || "";
const cards = new Map();
let okSince = null;

function fmt(x, digits) {
  return x === null || x === undefined || Number.isNaN(x) ? "-" : x.toFixed(digits);
}

// Sets a badge's text and its colour class, keeping the class that names it (".up", ...).
function badge(el, text, cls) {
  el.textContent = text;
  el.classList.remove("ok", "warn", "bad", "off");
  el.classList.add(cls);
}

function card(cell) {
  let c = cards.get(cell);
  if (c) return c;
  const node = document.getElementById("card").content.firstElementChild.cloneNode(true);
  node.dataset.cell = cell;
  const q = (s) => node.querySelector(s);
  c = { node, q, frameSeq: 0 };
  node.querySelectorAll("button[data-cmd]").forEach((b) =>
    b.addEventListener("click", () => press(cell, b.dataset.cmd, q(".answer"))));
  cards.set(cell, c);
  return c;
}

async function press(cell, cmd, out) {
  out.textContent = cmd + "...";
  try {
    const r = await fetch(`/api/cells/${encodeURIComponent(cell)}/command/${cmd}`, {
      method: "POST", headers: { "x-servo-token": token } });
    const a = await r.json();
    out.textContent = (a.accepted ? "done: " : "refused: ") + a.message;
  } catch (e) {
    out.textContent = "failed: " + e;
  }
}

function plot(canvas, history) {
  const ctx = canvas.getContext("2d");
  const w = canvas.width, h = canvas.height;
  ctx.clearRect(0, 0, w, h);
  ctx.strokeStyle = "#ddd";
  ctx.beginPath(); ctx.moveTo(0, h - 0.5); ctx.lineTo(w, h - 0.5); ctx.stroke();
  if (history.length < 2) return;
  const span = 20;
  for (const [i, color] of [[1, "#1565c0"], [2, "#c62828"]]) {
    const top = Math.max(1e-3, ...history.map((p) => p[i])) * 1.1;
    ctx.strokeStyle = color;
    ctx.beginPath();
    history.forEach((p, k) => {
      const x = w * (1 + p[0] / span), y = h - (h - 4) * (p[i] / top);
      if (k === 0) ctx.moveTo(x, y); else ctx.lineTo(x, y);
    });
    ctx.stroke();
    ctx.fillStyle = color;
    ctx.fillText(`max ${top.toFixed(2)}`, 4, 12 * i);
  }
}

function show(v) {
  const c = card(v.cell);
  const { q, node } = c;
  const info = v.info, s = v.status, t = v.telemetry;
  node.classList.toggle("down", !v.up);
  q(".name").textContent = info ? info.name : v.cell;
  q(".prefix").textContent = info ? `prefix ${info.service_prefix}` : "";
  q(".where").textContent = info
    ? `cell ${info.cell} on ${info.host}, ${info.robot}, ` +
      (info.allow_commands ? "commands allowed" : "read-only")
    : `cell ${v.cell}`;
  badge(q(".up"), v.up ? "UP" : `DOWN ${fmt(v.since_change_s, 0)} s`, v.up ? "ok" : "bad");
  const armed = s ? s.armed : t && t.armed;
  badge(q(".armed"), armed ? "ARMED" : "DISARMED", armed ? "ok" : "warn");
  badge(q(".hold"), "HOLD", t && t.holding ? "warn" : "off");
  badge(q(".late"), "LATE", t && t.late ? "bad" : "off");
  q(".tick").textContent = t ? t.tick : s ? s.tick : "-";
  q(".missed").textContent = s ? s.missed_replies : "-";
  q(".poses").textContent = s ? s.pose_samples : "-";
  q(".error-now").textContent = t ? `${fmt(t.error_mm, 2)} mm ${fmt(t.error_deg, 3)}°` : "-";
  q(".rate").textContent = t ? `${fmt(t.rate_hz, 0)} /s` : "-";
  q(".age").textContent = t ? `${fmt(t.age_ms_p50, 1)} / ${fmt(t.age_ms_max, 1)} ms` : "-";
  q(".late-replies").textContent = v.link ? v.link.late_replies : "-";
  q(".link-restarts").textContent = v.link ? v.link.link_restarts : "-";
  q(".procs").textContent = s
    ? s.processes.map((p) => `${p.name} ${p.pid === null ? "DOWN" : p.pid}` +
        (p.restarts ? ` (${p.restarts} restarts)` : "")).join(", ")
    : "-";
  plot(q("canvas.plot"), v.history);
  const img = q("img.frame");
  if (v.frame && v.frame.seq !== c.frameSeq) {
    c.frameSeq = v.frame.seq;
    img.hidden = false;
    img.src = `/api/cells/${encodeURIComponent(v.cell)}/frame.jpg?seq=${v.frame.seq}`;
  }
  q(".buttons").hidden = !(info && info.allow_commands);
  const problems = [];
  if (v.status_error) problems.push(v.status_error);
  if (t && v.up && t.since_s > 2) problems.push(`no telemetry for ${fmt(t.since_s, 0)} s`);
  if (v.bad_records) problems.push(`${v.bad_records} unreadable records: ${v.last_bad}`);
  q(".problem").textContent = problems.join("; ");
}

async function refresh() {
  try {
    const r = await fetch("/api/cells", { headers: { "x-servo-token": token } });
    if (!r.ok) throw new Error(`${r.status} ${await r.text()}`);
    const snap = await r.json();
    document.getElementById("host").textContent = snap.host || "-";
    document.getElementById("endpoints").textContent = snap.endpoints.join(", ");
    const main = document.getElementById("cells");
    snap.cells.forEach((v) => {
      show(v);
      main.appendChild(cards.get(v.cell).node);
    });
    const up = snap.cells.filter((v) => v.up).length;
    badge(document.getElementById("count"), `${up} of ${snap.cells.length} cells up`,
      up === snap.cells.length && up > 0 ? "ok" : up ? "warn" : "bad");
    document.getElementById("empty").hidden = snap.cells.length > 0;
    okSince = okSince || Date.now();
    badge(document.getElementById("conn"), "connected", "ok");
  } catch (e) {
    okSince = null;
    badge(document.getElementById("conn"), "no answer from the desk: " + e.message, "bad");
  }
  setTimeout(refresh, 250);
}

refresh();
