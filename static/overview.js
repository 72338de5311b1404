// The overview (/overview?token=…): every chair on the network at a glance, for a caregiver
// or a viewer. One card a chair, appearing and disappearing with the bridge's chair list:
// its mode, speed, goal, who drives (η, the rider's share this cycle, and the joystick's
// holder), what it waits for, its last alert and a small map with its pose; a caregiver's
// card also has that chair's own E-STOP, which only ever engages (releasing is done in the
// chair's detailed view). A critical alert (an e-stop, a collision, a sensor or the
// localisation lost, the controller failing, the rider's link lost while the chair moves, a
// chair silent or gone, this page's own link lost) brings the card first and highlights it
// until acknowledged, with a beep (WebAudio) and a vibration where the device has them;
// Mute (remembered on this device) silences both. Events the bridge replays from before
// this page looked (older than the chair's status) are shown, not sounded.
// The page's own socket is here, not socket.js's: that one sends to the one chair a page
// shows, this one to each card's. `window.conavOverview` is the page's state, for the
// browser tests and the console.

import { applyWindow, decodeFrame, decodeGrid, decodeWindow, inflateFrame, isDeflated } from "./codec.js";
import { drawMapImage, mapThumb } from "./mapimage.js";
import { EVENT_KINDS } from "./vocabulary.js";

const role = document.body.dataset.role;
const token = new URLSearchParams(location.search).get("token") || "";
const $ = (id) => document.getElementById(id);
const STALE_MS = 4000;     // a chair in the list with no status this long: its link is lost
const REPLAY_S = 2;        // an event this much older than the chair's status is history
const MUTE_KEY = "conav.overview.muted";

export const overview = {
  role, connected: false, lastFrame: 0, chairs: [], cards: new Map(), alarms: [], beeps: 0, muted: false,
};
window.conavOverview = overview;

// Which events sound the alarm. An e-stop release is a warning (and no alarm); a joystick
// timeout is one only when the chair was moving or on its way (the rider letting go of a
// resting chair's stick is not).
const ALARM_KINDS = new Set(["estop", "collision", "sensor_timeout", "localisation_lost", "solver_fallback", "joystick_timeout"]);
function isAlarm(e, c) {
  if (e.kind === "estop") return e.severity === "critical";
  if (e.kind === "joystick_timeout") {
    const s = c.status;
    return e.severity === "critical" || Boolean(s && (Math.abs(s.command.v) > 0.05 || Math.abs(s.command.w) > 0.1
      || s.mode === "autonomous" || s.goal?.state === "active"));
  }
  return ALARM_KINDS.has(e.kind) || e.severity === "critical";
}
const labelOf = (kind) => EVENT_KINDS[kind]?.label ?? kind.replaceAll("_", " ");

// ---- the socket ------------------------------------------------------------------------

let ws = null;

function connect() {
  const scheme = location.protocol === "https:" ? "wss" : "ws";
  ws = new WebSocket(`${scheme}://${location.host}/ws?token=${encodeURIComponent(token)}`);
  ws.binaryType = "arraybuffer";
  ws.onopen = () => { overview.lastFrame = performance.now(); };
  ws.onmessage = (m) => {
    overview.lastFrame = performance.now();
    setConnected(true);
    if (typeof m.data === "string") onText(JSON.parse(m.data)); else onBinary(m.data);
  };
  ws.onclose = () => setConnected(false);
}

// The bridge sends a heartbeat every 250 ms; a second of silence means the link is gone.
setInterval(() => {
  if (performance.now() - overview.lastFrame > 1000) {
    setConnected(false);
    if (ws && ws.readyState <= 1) ws.close();
    if (!ws || ws.readyState === 3) connect();
  } else if (ws && ws.readyState === 1) {
    ws.send(JSON.stringify({ type: "ping" }));
  }
}, 250);

function setConnected(up) {
  if (up === overview.connected) return;
  overview.connected = up;
  $("conn").textContent = up ? "connected" : "disconnected";
  $("conn").className = "conn " + (up ? "good" : "bad");
  if (up) {
    // Fresh from the bridge: every chair's status counts from now.
    for (const c of overview.cards.values()) c.statusAt = performance.now();
    if (banner.kind === "connection_lost") showBanner(null);
  } else if (overview.lastFrame) {
    raise(null, { kind: "connection_lost", severity: "critical", message: "this page lost its connection to the chairs" });
  }
}

/** Sends a command to `chair`; false when there is no link. */
function send(chair, topic, payload) {
  if (!ws || ws.readyState !== 1) return false;
  ws.send(JSON.stringify({ type: "cmd", chair, topic, payload }));
  return true;
}

function onText(f) {
  if (f.type === "chairs") showChairs(f.chairs);
  else if (f.type === "sample") onSample(f.chair, f.topic, f.payload);
  else if (f.type === "error") showBanner({ kind: "refused", text: `refused (${f.code}): ${f.message}` });
}

// What came for a chair before the chair list named it (the bridge sends each slot's latest
// in the order they changed, so a map published long ago comes before a newer list).
const early = new Map();
const recordOf = (id) => overview.cards.get(id) ?? early.get(id) ?? early.set(id, { id, early: true }).get(id);

let maps = Promise.resolve(); // compressed maps inflated in the order they came
function onBinary(buf) {
  if (isDeflated(buf)) {
    maps = maps.then(() => inflateFrame(buf)).then(onBinary, (e) => console.error(`a map frame: ${e.message}`));
    return;
  }
  const frame = decodeFrame(buf);
  if (!frame || frame.topic !== "map/grid") return;
  const c = recordOf(frame.chair);
  const win = decodeWindow(buf, frame.body);
  if (win) {
    // The small map is light: made again whole from the changed cells.
    if (!c.cells || !applyWindow(c.cells, win)) return;
    c.gridImage = mapThumb(c.cells);
    c.dirty = true;
    return;
  }
  const grid = decodeGrid(buf, frame.body);
  if (!grid) return;
  c.cells = grid;
  c.grid = { res: grid.res, w: grid.w, h: grid.h, ox: grid.ox, oy: grid.oy };
  c.gridImage = mapThumb(grid);
  c.dirty = true;
}

function onSample(chair, topic, p) {
  const c = recordOf(chair);
  if (c.early) { c[topic.startsWith("event/") ? "event" : topic] = p; return; } // kept for its card
  if (topic === "state/status") onStatus(c, p);
  else if (topic === "state/pose") { c.pose = p; c.dirty = true; }
  else if (topic === "plan/global") { c.global = p; c.dirty = true; }
  else if (topic === "state/tracks") { c.tracks = p; c.dirty = true; }
  else if (topic.startsWith("event/")) onEvent(c, p);
}

// ---- the cards -------------------------------------------------------------------------

function showChairs(chairs) {
  overview.chairs = chairs;
  for (const [id, c] of overview.cards) {
    if (chairs.includes(id)) continue;
    c.el.remove();
    overview.cards.delete(id);
    raise(null, { kind: "link_lost", severity: "critical", chair: id, message: "the chair left the network (its card is gone)" });
  }
  for (const id of chairs) if (!overview.cards.has(id)) overview.cards.set(id, makeCard(id));
  for (const id of early.keys()) if (!chairs.includes(id)) early.delete(id);
  const n = chairs.length;
  $("count").textContent = n === 0 ? "no chairs" : n === 1 ? "1 chair" : `${n} chairs`;
  $("empty").hidden = n > 0;
}

function makeCard(id) {
  const el = $("card").content.firstElementChild.cloneNode(true);
  const q = (sel) => el.querySelector(sel);
  el.dataset.chair = id;
  el.setAttribute("aria-labelledby", `title-${id}`);
  q(".title").id = `title-${id}`;
  q(".title").textContent = `Chair ${id}`;
  q(".minimap").setAttribute("aria-label", `Map of chair ${id}: no map yet`);
  q(".eta").setAttribute("aria-label", `Chair ${id}: the rider's share of the driving`);
  q(".open").href = detailUrl(id);
  const hidden = document.createElement("span");
  hidden.className = "sr-only";
  hidden.textContent = ` of chair ${id}`;
  q(".open").replaceChildren("Detailed view", hidden);
  const estop = q(".estop-card");
  if (role === "caregiver") {
    q(".chairname").textContent = ` chair ${id}`;
    estop.onclick = () => {
      // Only ever engages; what the robot says, not the press, turns the button on.
      note(c, send(id, "cmd/estop", { engaged: true }) ? "E-STOP sent" : "not connected: E-STOP NOT sent");
    };
  } else estop.remove();
  q(".ack").onclick = () => acknowledge(c);
  const c = { id, el, q, status: null, pose: null, grid: null, gridImage: null, global: null, last: null,
    seen: new Set(), alarm: false, stale: false, statusAt: performance.now(), dirty: true, text: {} };
  $("cards").append(el);
  const before = early.get(id);
  early.delete(id);
  if (before) {
    Object.assign(c, { grid: before.grid ?? null, gridImage: before.gridImage ?? null, cells: before.cells ?? null,
      global: before["plan/global"] ?? null, pose: before["state/pose"] ?? null });
    if (before["state/status"]) onStatus(c, before["state/status"]);
    if (before.event) onEvent(c, before.event); // the latest; sounded only if recent
  }
  return c;
}

// The detailed view of a chair. The single-chair page shows the first chair unless told
// (its chair selector picks another); `chair=` says which, for the page once it reads it.
function detailUrl(id) {
  const page = role === "caregiver" ? "caregiver" : "viewer";
  return `/${page}?token=${encodeURIComponent(token)}&chair=${encodeURIComponent(id)}`;
}

// Sets a field's text only when it changed (screen readers and layout both notice).
function put(c, sel, text) {
  if (c.text[sel] === text) return;
  c.text[sel] = text;
  c.q(sel).textContent = text;
}

// An e-stop the status stream shows engaging raises the alarm as its event does: a status
// comes five times a second, so one lost event sample does not leave a caregiver unwarned.
// Whichever comes first sounds; the other, within ESTOP_ONCE_MS, only shows.
const ESTOP_ONCE_MS = 3000;
function onStatus(c, s) {
  const engaged = Boolean(s.estop) && c.status !== null && c.status !== undefined && !c.status.estop;
  c.status = s;
  if (engaged && performance.now() - (c.estopRaisedAt ?? -Infinity) > ESTOP_ONCE_MS) {
    c.estopRaisedAt = performance.now();
    showLast(c, `${labelOf("estop")}: e-stop engaged`, true);
    raise(c, { kind: "estop", message: "e-stop engaged", severity: "critical" });
  }
  c.statusAt = performance.now();
  c.dirty = true;
  if (c.stale) {
    c.stale = false;
    c.el.classList.remove("stale");
    showLast(c, "link back: the chair reports again");
  }
  put(c, ".mode", s.mode);
  put(c, ".speed", `${Math.abs(s.command.v).toFixed(2)} m/s`);
  const g = s.goal;
  put(c, ".goal", !g ? "none" : `${g.destination || "a point"}: ${g.state}`
    + (g.state === "active" && typeof g.remaining_m === "number" ? `, ${g.remaining_m.toFixed(1)} m to go` : "")
    + (g.reason ? ` (${g.reason})` : ""));
  const eta = typeof s.eta === "number" ? s.eta : 0;
  c.q(".eta").value = eta;
  put(c, ".share", `rider ${Math.round(100 * eta)} %, chair ${100 - Math.round(100 * eta)} %`);
  put(c, ".owner", s.joystick_owner ?? "nobody");
  const waiting = s.waiting || (s.estop ? "the E-STOP is engaged" : "");
  put(c, ".waiting", waiting);
  c.q(".waitrow").hidden = !waiting;
  const badge = s.estop ? "E-STOP ON" : s.safety === "stop" ? "safety stop" : "";
  put(c, ".badge", badge);
  c.q(".badge").hidden = !badge;
  const estop = c.q(".estop-card");
  if (estop) {
    estop.setAttribute("aria-pressed", String(Boolean(s.estop)));
    put(c, ".label", s.estop ? "E-STOP ON" : "E-STOP");
  }
}

function onEvent(c, e) {
  // The bridge replays its recent events to each new socket: a reconnect brings them again.
  const key = `${e.kind}|${e.stamp}|${e.message}`;
  if (c.seen.has(key)) return;
  c.seen.add(key);
  if (c.seen.size > 400) c.seen.delete(c.seen.values().next().value);
  const text = `${labelOf(e.kind)}: ${e.message}`;
  if (e.severity !== "info" || !c.last) showLast(c, text, e.severity === "critical");
  // Replayed by the bridge from before this page looked: shown, not sounded.
  const fresh = c.status && typeof e.stamp === "number" && e.stamp >= c.status.stamp - REPLAY_S;
  if (fresh && isAlarm(e, c)) {
    if (e.kind === "estop") {
      if (performance.now() - (c.estopRaisedAt ?? -Infinity) <= ESTOP_ONCE_MS) return;
      c.estopRaisedAt = performance.now();
    }
    raise(c, e);
  }
}

function showLast(c, text, critical = false) {
  c.last = text;
  put(c, ".last", text);
  c.q(".last").classList.toggle("alarmtext", critical);
}

function note(c, text) {
  put(c, ".note", text);
  clearTimeout(c.noteTimer);
  c.noteTimer = setTimeout(() => put(c, ".note", ""), 5000);
}

// ---- alarms ----------------------------------------------------------------------------

const banner = { kind: null };

function showBanner(b) {
  banner.kind = b?.kind ?? null;
  const text = b?.text ?? "";
  if ($("banner").textContent !== text) $("banner").textContent = text;
}

/** A critical alert: on `c`'s card (brought first, highlighted) or the page's (`c` null). */
function raise(c, e) {
  const who = c ? `Chair ${c.id}` : e.chair ? `Chair ${e.chair}` : "Overview";
  const text = `${who} — ${labelOf(e.kind)}: ${e.message}`;
  overview.alarms.push({ chair: c?.id ?? e.chair ?? null, kind: e.kind, message: e.message, at: Date.now() });
  if (overview.alarms.length > 200) overview.alarms.shift();
  if (c) {
    c.alarm = true;
    c.el.classList.add("alarm");
    c.q(".ack").hidden = false;
    const list = $("cards");
    if (list.firstElementChild !== c.el) {
      // Keep the keyboard's place if the moved card holds the focus.
      const focused = c.el.contains(document.activeElement) ? document.activeElement : null;
      list.prepend(c.el);
      focused?.focus();
    }
  }
  showBanner({ kind: e.kind, chair: c?.id, text });
  sound();
}

function acknowledge(c) {
  c.alarm = false;
  c.el.classList.remove("alarm");
  c.q(".ack").hidden = true;
  c.q(".estop-card, .open")?.focus();
  if ($("banner").textContent.startsWith(`Chair ${c.id} — `)) showBanner(null);
}

let audio = null;
let soundedAt = -Infinity;
function sound() {
  if (overview.muted) return;
  overview.beeps++;
  // Several alarms at once (events replayed after a reconnect, say) sound once.
  if (performance.now() - soundedAt < 1000) return;
  soundedAt = performance.now();
  try {
    audio ??= new AudioContext();
    if (audio.state === "suspended") audio.resume();
    const t = audio.currentTime;
    for (const at of [0, 0.25]) {
      const osc = audio.createOscillator(), gain = audio.createGain();
      osc.type = "square";
      osc.frequency.value = 880;
      gain.gain.setValueAtTime(0.0001, t + at);
      gain.gain.exponentialRampToValueAtTime(0.25, t + at + 0.02);
      gain.gain.exponentialRampToValueAtTime(0.0001, t + at + 0.18);
      osc.connect(gain).connect(audio.destination);
      osc.start(t + at);
      osc.stop(t + at + 0.2);
    }
  } catch { /* no WebAudio here */ }
  // Browsers allow a vibration only after the person has touched the page.
  if (navigator.vibrate && (navigator.userActivation?.hasBeenActive ?? true)) {
    try { navigator.vibrate([200, 100, 200]); } catch { /* not allowed */ }
  }
}

function setMuted(on) {
  overview.muted = on;
  $("mute").setAttribute("aria-pressed", String(on));
  try { localStorage.setItem(MUTE_KEY, on ? "1" : "0"); } catch { /* private mode */ }
}
try { setMuted(localStorage.getItem(MUTE_KEY) === "1"); } catch { setMuted(false); }
$("mute").onclick = () => setMuted(!overview.muted);
// Audio may start only after a gesture: any press on the page readies it for the next alarm.
document.addEventListener("pointerdown", () => { try { (audio ??= new AudioContext()).resume(); } catch { /* none */ } }, { once: true });

// A chair still in the list whose status stopped: its link is lost (once per silence; not
// while this page's own link is down, which has its own alarm).
setInterval(() => {
  if (!overview.connected) return;
  const now = performance.now();
  for (const c of overview.cards.values()) {
    if (c.status && !c.stale && now - c.statusAt > STALE_MS) {
      c.stale = true;
      c.el.classList.add("stale");
      showLast(c, `no data from the chair for ${STALE_MS / 1000} s: link lost?`, true);
      raise(c, { kind: "link_lost", severity: "critical", message: `no data from the chair for ${STALE_MS / 1000} s` });
    }
  }
}, 500);

// ---- the small maps --------------------------------------------------------------------

function drawMap(c) {
  const canvas = c.q(".minimap");
  const r = canvas.getBoundingClientRect();
  const W = Math.max(1, Math.round(r.width * devicePixelRatio)), H = Math.max(1, Math.round(r.height * devicePixelRatio));
  if (canvas.width !== W || canvas.height !== H) { canvas.width = W; canvas.height = H; }
  const ctx = canvas.getContext("2d");
  ctx.clearRect(0, 0, W, H);
  const g = c.grid, pose = c.pose?.pose ?? c.status?.pose;
  if (!g) return false;
  // At least 12 m across (or the whole map), following the chair, as the chair view does.
  const mapW = g.w * g.res, mapH = g.h * g.res;
  const scale = Math.min(H / mapH, W / Math.min(mapW, 12));
  const viewW = W / scale, viewH = H / scale;
  const cx = pose ? pose.x : g.ox + mapW / 2;
  const x0 = viewW >= mapW ? g.ox - (viewW - mapW) / 2 : Math.max(g.ox, Math.min(cx - viewW / 2, g.ox + mapW - viewW));
  const y0 = g.oy + mapH + Math.max(0, (viewH - mapH) / 2);
  const px = (x, y) => [(x - x0) * scale, (y0 - y) * scale];
  const [left, top] = px(g.ox, g.oy + mapH);
  drawMapImage(ctx, c.gridImage, left, top, g.res * scale);
  const pts = c.global?.points;
  if (pts?.length > 1 && c.status?.goal?.state === "active") {
    ctx.beginPath(); ctx.strokeStyle = "#2563eb"; ctx.lineWidth = 2 * devicePixelRatio;
    pts.forEach((p, i) => { const [x, y] = Array.isArray(p) ? px(p[0], p[1]) : px(p.x, p.y); i ? ctx.lineTo(x, y) : ctx.moveTo(x, y); });
    ctx.stroke();
  }
  // People the chair tracks: amber dots of their size.
  c.people = 0;
  for (const t of Array.isArray(c.tracks?.tracks) ? c.tracks.tracks : []) {
    if (!t.person) continue;
    const [tx, ty] = px(t.x, t.y);
    ctx.beginPath(); ctx.arc(tx, ty, Math.max(3 * devicePixelRatio, t.radius_m * scale), 0, 2 * Math.PI);
    ctx.fillStyle = "#d97706"; ctx.fill();
    c.people += 1;
  }
  if (!pose) return true;
  const [x, y] = px(pose.x, pose.y);
  const s = Math.max(scale, 6 * devicePixelRatio); // never smaller than a few pixels
  ctx.save(); ctx.translate(x, y); ctx.rotate(-pose.theta);
  ctx.fillStyle = c.status?.estop ? "#facc15" : "#0ea5e9"; ctx.strokeStyle = "#0f172a"; ctx.lineWidth = 1.5 * devicePixelRatio;
  ctx.fillRect(-0.435 * s, -0.32 * s, 0.87 * s, 0.64 * s);
  ctx.strokeRect(-0.435 * s, -0.32 * s, 0.87 * s, 0.64 * s);
  ctx.beginPath(); ctx.moveTo(0, 0); ctx.lineTo(0.6 * s, 0); ctx.stroke();
  ctx.restore();
  return true;
}

// Each card's map is redrawn when something on it changed, at most 5 times a second.
setInterval(() => {
  for (const c of overview.cards.values()) {
    if (!c.dirty) continue;
    c.dirty = false;
    c.drawn = drawMap(c);
    const pose = c.pose?.pose ?? c.status?.pose;
    const label = !c.grid ? `Map of chair ${c.id}: no map yet`
      : pose ? `Map of chair ${c.id}: the chair at x ${pose.x.toFixed(1)} m, y ${pose.y.toFixed(1)} m` : `Map of chair ${c.id}`;
    if (c.text.map !== label) { c.text.map = label; c.q(".minimap").setAttribute("aria-label", label); }
  }
}, 200);
window.addEventListener("resize", () => { for (const c of overview.cards.values()) c.dirty = true; });

connect();
