// CoNav browser app: one WebSocket to the bridge; the map, the chair, the scan, the paths;
// the rider's controls (mode, destinations, tap-to-goal, joystick, gamepad); the caregiver's
// alerts and session figures; the E-STOP for both. Plain ES module, no build step.

const role = document.body.dataset.role;
const token = new URLSearchParams(location.search).get("token") || "";
const $ = (id) => document.getElementById(id);

// What the page knows. Exposed for tests and for developers poking at it in the console.
const state = {
  connected: false, lastFrame: 0, chairs: [], chair: null,
  grid: null, gridImage: null, status: null, scan: null, global: null, local: null,
  trail: [], events: [], sentJoy: 0, drawn: { chair: false, paths: 0 },
  started: null, distance: 0, etaSum: 0, etaTime: 0, lastProgress: null,
};
window.conav = state;

// Controls exist only where the role may use them.
if (role !== "rider") document.querySelectorAll(".rider-only").forEach((e) => e.remove());
if (role !== "caregiver") document.querySelectorAll(".caregiver-only").forEach((e) => e.remove());
if (role === "viewer") $("estop").remove();

// ---- the socket ----------------------------------------------------------------------
let ws = null;
function connect() {
  const scheme = location.protocol === "https:" ? "wss" : "ws";
  ws = new WebSocket(`${scheme}://${location.host}/ws?token=${encodeURIComponent(token)}`);
  ws.binaryType = "arraybuffer";
  ws.onopen = () => { state.lastFrame = performance.now(); };
  ws.onmessage = (m) => {
    state.lastFrame = performance.now();
    setConnected(true);
    if (typeof m.data === "string") onText(JSON.parse(m.data)); else onBinary(m.data);
  };
  ws.onclose = () => setConnected(false);
}
function setConnected(up) {
  if (up === state.connected) return;
  state.connected = up;
  $("conn").textContent = up ? "connected" : "disconnected";
  $("conn").className = "conn " + (up ? "good" : "bad");
  if (!up) addAlert({ kind: "connection_lost", severity: "critical", message: "connection to the chair lost", stamp: null });
}
// Heartbeats come every 250 ms: a second of silence means the link is gone.
setInterval(() => {
  if (performance.now() - state.lastFrame > 1000) {
    setConnected(false);
    if (ws && ws.readyState <= 1) ws.close();
    if (!ws || ws.readyState === 3) connect();
  } else if (ws && ws.readyState === 1) {
    ws.send(JSON.stringify({ type: "ping" }));
  }
}, 250);

function send(topic, payload) {
  if (!ws || ws.readyState !== 1 || !state.chair) return false;
  ws.send(JSON.stringify({ type: "cmd", chair: state.chair, topic, payload }));
  return true;
}

// ---- frames in -----------------------------------------------------------------------
function onText(f) {
  if (f.type === "chairs") {
    state.chairs = f.chairs;
    if (!state.chair || !f.chairs.includes(state.chair)) state.chair = f.chairs[0] || null;
    const sel = $("chair");
    sel.replaceChildren(...f.chairs.map((c) => new Option(c, c, false, c === state.chair)));
  } else if (f.type === "sample") {
    state.chair ??= f.chair;
    if (f.chair === state.chair) onSample(f.topic, f.payload);
  } else if (f.type === "error") {
    addAlert({ kind: "refused", severity: "warning", message: `refused (${f.code}): ${f.message}`, stamp: null });
  }
}

function onSample(topic, p) {
  if (topic === "state/status") onStatus(p);
  else if (topic === "sensor/scan") state.scan = p;
  else if (topic === "plan/global") state.global = p;
  else if (topic === "plan/local") state.local = p;
  else if (topic.startsWith("event/")) addAlert(p);
}

function onStatus(s) {
  const prev = state.status;
  state.status = s;
  state.started ??= s.stamp;
  const last = state.trail[state.trail.length - 1];
  if (!last || Math.hypot(s.pose.x - last.x, s.pose.y - last.y) > 0.05) {
    if (last) state.distance += Math.hypot(s.pose.x - last.x, s.pose.y - last.y);
    state.trail.push({ x: s.pose.x, y: s.pose.y });
    if (state.trail.length > 5000) state.trail.shift();
  }
  if (prev && s.mode === "shared") { state.etaSum += s.eta * (s.stamp - prev.stamp); state.etaTime += s.stamp - prev.stamp; }
  $("mode").textContent = s.mode;
  $("speed").textContent = `${Math.abs(s.command.v).toFixed(2)} m/s`;
  $("eta").value = s.eta;
  $("safety").textContent = s.safety;
  const g = s.goal;
  if (g) {
    const speed = Math.max(Math.abs(s.command.v), 0.1);
    $("goal").textContent = g.state === "active"
      ? `${g.destination || "point"}: ${g.remaining_m.toFixed(1)} m, about ${Math.round(g.remaining_m / speed)} s`
      : `${g.destination || "point"}: ${g.state}${g.reason ? " (" + g.reason + ")" : ""}`;
    watchProgress(s);
  } else $("goal").textContent = "none";
  const estop = $("estop");
  if (estop) { estop.setAttribute("aria-pressed", String(s.estop)); estop.textContent = s.estop ? "E-STOP ON" : "E-STOP"; }
  document.querySelectorAll("[data-mode]").forEach((b) => b.setAttribute("aria-pressed", String(b.dataset.mode === s.mode)));
  const dests = $("dests");
  if (dests && s.destinations && dests.childElementCount !== s.destinations.length) {
    dests.replaceChildren(...s.destinations.map((name) => {
      const b = document.createElement("button");
      b.type = "button"; b.textContent = name; b.dataset.destination = name;
      b.onclick = () => send("cmd/goal", { destination: name });
      return b;
    }));
  }
  if ($("dist")) {
    $("dist").textContent = `${state.distance.toFixed(1)} m`;
    $("time").textContent = `${Math.round(s.stamp - state.started)} s`;
    $("control").textContent = `${Math.round(100 * (state.etaTime > 0 ? state.etaSum / state.etaTime : 0))} %`;
  }
}

// "Stuck": an active goal that has not come 0.2 m closer in 10 s.
function watchProgress(s) {
  const g = s.goal;
  if (g.state !== "active") { state.lastProgress = null; return; }
  const lp = state.lastProgress;
  if (!lp || g.remaining_m < lp.remaining - 0.2) state.lastProgress = { remaining: g.remaining_m, stamp: s.stamp, told: false };
  else if (s.stamp - lp.stamp > 10 && !lp.told) {
    lp.told = true;
    addAlert({ kind: "stuck", severity: "warning", message: `no progress toward the goal for ${Math.round(s.stamp - lp.stamp)} s`, stamp: s.stamp });
  }
}

const PLAIN = {
  collision: "the chair touched something", safety_stop: "stopped: something is very close",
  solver_fallback: "the controller failed: braking", goal_reached: "goal reached", replanned: "new path around an obstacle",
  estop: "emergency stop", joystick_timeout: "joystick silent: stopped", sensor_timeout: "a sensor went silent: stopped",
};
function addAlert(e) {
  state.events.push(e);
  const text = `${PLAIN[e.kind] || e.kind}: ${e.message}`;
  const alert = $("alert");
  if (alert) alert.textContent = e.severity === "info" ? "" : text;
  const list = $("alerts");
  if (list) {
    const li = document.createElement("li");
    li.className = e.severity;
    li.textContent = `${e.stamp != null ? e.stamp.toFixed(1) + " s" : new Date().toLocaleTimeString()} · ${text}`;
    list.prepend(li);
  }
}

// The map arrives as a binary frame: 1, u16 name length, "<chair>/map/grid", conav.grid.v1.
function onBinary(buf) {
  const view = new DataView(buf);
  if (view.getUint8(0) !== 1) return;
  const n = view.getUint16(1, true);
  const name = new TextDecoder().decode(new Uint8Array(buf, 3, n));
  const [chair, ...rest] = name.split("/");
  state.chair ??= chair;
  if (chair !== state.chair || rest.join("/") !== "map/grid") return;
  const g = new DataView(buf, 3 + n);
  const res = g.getFloat32(16, true), w = g.getUint32(20, true), h = g.getUint32(24, true);
  const ox = g.getFloat32(28, true), oy = g.getFloat32(32, true);
  const cells = new Uint8Array(buf, 3 + n + 40, w * h);
  const img = new ImageData(w, h);
  for (let y = 0; y < h; y++) for (let x = 0; x < w; x++) {
    const c = cells[y * w + x], i = ((h - 1 - y) * w + x) * 4; // row 0 is the bottom
    const v = c === 255 ? 160 : c >= 50 ? 30 : 245;
    img.data[i] = img.data[i + 1] = img.data[i + 2] = v; img.data[i + 3] = 255;
  }
  const off = document.createElement("canvas");
  off.width = w; off.height = h;
  off.getContext("2d").putImageData(img, 0, 0);
  state.grid = { res, w, h, ox, oy }; state.gridImage = off;
}

// ---- drawing -------------------------------------------------------------------------
const canvas = $("map"), ctx = canvas.getContext("2d");
let view = { scale: 20, x0: 0, y0: 0 };
function fit() {
  const r = canvas.getBoundingClientRect();
  canvas.width = r.width * devicePixelRatio; canvas.height = r.height * devicePixelRatio;
  const g = state.grid;
  if (!g) return;
  // At least 12 m across (or the whole map if smaller), following the chair along it.
  const mapW = g.w * g.res, mapH = g.h * g.res;
  const scale = Math.min(canvas.height / mapH, canvas.width / Math.min(mapW, 12));
  const viewW = canvas.width / scale, viewH = canvas.height / scale;
  const cx = state.status ? state.status.pose.x : g.ox + mapW / 2;
  const x0 = viewW >= mapW ? g.ox - (viewW - mapW) / 2 : Math.max(g.ox, Math.min(cx - viewW / 2, g.ox + mapW - viewW));
  view = { scale, x0, y0: g.oy + mapH + Math.max(0, (viewH - mapH) / 2) };
}
const toPx = (x, y) => [(x - view.x0) * view.scale, (view.y0 - y) * view.scale];
const toWorld = (px, py) => [px / view.scale + view.x0, view.y0 - py / view.scale];

function path(points, color, width, dash = []) {
  if (!points || points.length < 2) return 0;
  ctx.beginPath(); ctx.setLineDash(dash); ctx.strokeStyle = color; ctx.lineWidth = width;
  points.forEach((p, i) => { const [x, y] = Array.isArray(p) ? toPx(p[0], p[1]) : toPx(p.x, p.y); i ? ctx.lineTo(x, y) : ctx.moveTo(x, y); });
  ctx.stroke(); ctx.setLineDash([]);
  return 1;
}

function draw() {
  fit();
  ctx.clearRect(0, 0, canvas.width, canvas.height);
  const g = state.grid, s = state.status;
  if (g && state.gridImage) {
    ctx.imageSmoothingEnabled = false;
    const [left, top] = toPx(g.ox, g.oy + g.h * g.res);
    ctx.drawImage(state.gridImage, 0, 0, g.w, g.h, left, top, g.w * g.res * view.scale, g.h * g.res * view.scale);
  }
  let paths = 0;
  paths += path(state.trail, "#64748b", 2);
  if (state.global) paths += path(state.global.points, "#2563eb", 3);
  if (state.local) {
    paths += path(state.local.user, "#ea580c", 3, [6, 4]);     // the rider's predicted path
    paths += path(state.local.global, "#16a34a", 3, [2, 4]);   // the plan's reference
    paths += path(state.local.reference, "#9333ea", 3);        // the blended reference
    paths += path(state.local.predicted, "#dc2626", 2);        // the MPC's prediction
  }
  state.drawn.paths = paths;
  if (s) {
    const { x, y, theta } = s.pose;
    if (state.scan) {
      ctx.fillStyle = "#ef4444";
      state.scan.ranges.forEach((r, i) => {
        if (r == null || r > 30) return;
        const a = theta + state.scan.angle_min + i * state.scan.angle_increment;
        const [px, py] = toPx(x + r * Math.cos(a), y + r * Math.sin(a));
        ctx.fillRect(px - 1.5, py - 1.5, 3, 3);
      });
    }
    const [cx, cy] = toPx(x, y);
    ctx.save(); ctx.translate(cx, cy); ctx.rotate(-theta);
    ctx.fillStyle = s.estop ? "#facc15" : "#0ea5e9"; ctx.strokeStyle = "#0f172a"; ctx.lineWidth = 2;
    ctx.fillRect(-0.435 * view.scale, -0.32 * view.scale, 0.87 * view.scale, 0.64 * view.scale);
    ctx.strokeRect(-0.435 * view.scale, -0.32 * view.scale, 0.87 * view.scale, 0.64 * view.scale);
    ctx.beginPath(); ctx.moveTo(0, 0); ctx.lineTo(0.6 * view.scale, 0); ctx.stroke();
    ctx.restore();
    state.drawn.chair = true;
  }
  requestAnimationFrame(draw);
}
requestAnimationFrame(draw);

// ---- the rider's controls ------------------------------------------------------------
if (role === "rider") {
  document.querySelectorAll("[data-mode]").forEach((b) => { b.onclick = () => send("cmd/mode", { mode: b.dataset.mode }); });
  $("cancel").onclick = () => send("cmd/goal", { cancel: true });

  // Tap the map for a goal; drag from it to give the heading.
  let press = null;
  canvas.addEventListener("pointerdown", (e) => { press = { x: e.offsetX * devicePixelRatio, y: e.offsetY * devicePixelRatio }; });
  canvas.addEventListener("pointerup", (e) => {
    if (!press) return;
    const [x, y] = toWorld(press.x, press.y);
    const [x2, y2] = toWorld(e.offsetX * devicePixelRatio, e.offsetY * devicePixelRatio);
    const dragged = Math.hypot(x2 - x, y2 - y) > 0.3;
    const theta = dragged ? Math.atan2(y2 - y, x2 - x) : (state.status ? state.status.pose.theta : 0);
    send("cmd/goal", { pose: { x, y, theta } });
    press = null;
  });

  // The on-screen joystick: 20 Hz while held, zero on release, springs back.
  const pad = $("joy"), knob = pad.querySelector(".knob");
  let stick = null;
  const setStick = (fwd, turn) => {
    stick = { forward: Math.max(-1, Math.min(1, fwd)), turn: Math.max(-1, Math.min(1, turn)) };
    const r = pad.clientWidth / 2 - knob.clientWidth / 2;
    knob.style.transform = `translate(${-stick.turn * r}px, ${-stick.forward * r}px)`;
    pad.setAttribute("aria-valuetext", `forward ${stick.forward.toFixed(1)}, turn ${stick.turn.toFixed(1)}`);
  };
  const release = () => {
    stick = null; knob.style.transform = ""; pad.setAttribute("aria-valuetext", "centred");
    send("cmd/joy", { forward: 0, turn: 0 });
  };
  const fromPointer = (e) => {
    const r = pad.getBoundingClientRect(), half = r.width / 2;
    setStick(-(e.clientY - r.top - half) / half, -(e.clientX - r.left - half) / half);
  };
  pad.addEventListener("pointerdown", (e) => { pad.setPointerCapture(e.pointerId); fromPointer(e); });
  pad.addEventListener("pointermove", (e) => { if (stick) fromPointer(e); });
  pad.addEventListener("pointerup", release);
  pad.addEventListener("pointercancel", release);
  pad.addEventListener("keydown", (e) => {
    const k = { ArrowUp: [0.5, 0], ArrowDown: [-0.5, 0], ArrowLeft: [0, 0.5], ArrowRight: [0, -0.5] }[e.key];
    if (k) { setStick(k[0], k[1]); e.preventDefault(); }
  });
  pad.addEventListener("keyup", (e) => { if (e.key.startsWith("Arrow")) release(); });

  // A physical gamepad (the study's Xbox controller): left stick.
  let padActive = false;
  setInterval(() => {
    if (stick) { if (send("cmd/joy", stick)) state.sentJoy++; return; }
    const gp = [...(navigator.getGamepads ? navigator.getGamepads() : [])].find((g) => g);
    if (!gp) return;
    const turn = -(gp.axes[0] || 0), fwd = -(gp.axes[1] || 0);
    const moved = Math.abs(turn) > 0.1 || Math.abs(fwd) > 0.1;
    if (moved || padActive) { send("cmd/joy", moved ? { forward: fwd, turn } : { forward: 0, turn: 0 }); state.sentJoy++; }
    padActive = moved;
  }, 50);
}

// ---- E-STOP (rider and caregiver) -----------------------------------------------------
const estop = $("estop");
if (estop) estop.onclick = () => send("cmd/estop", { engaged: !(state.status && state.status.estop) });
// Another chair: start afresh, and reconnect so the bridge sends its map and state again.
$("chair").onchange = (e) => {
  Object.assign(state, { chair: e.target.value, grid: null, gridImage: null, status: null, scan: null, global: null, local: null, trail: [], distance: 0 });
  if (ws) ws.close();
};

connect();
