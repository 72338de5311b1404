// CoNav browser app, the entry point: reads the role (from the page) and the token (from the
// URL), keeps only the controls the role may use, opens the socket and routes what arrives to
// the page state, the status panel, the map and the alerts. The status panel also says who
// holds the joystick (the hello frame names this socket's source: `state.source`), what the
// chair waits for (the robot's `waiting`, in its words, at the top of the panel), and how
// well the chair knows where it is on its map (`state/pose`), with a plain warning when it
// does not. The rider's page also has switch access and voice (access.js, grammar.js). The
// pieces are plain ES modules, no build step: socket.js, codec.js, state.js, mapview.js,
// controls.js, alerts.js, access.js, grammar.js, and vocabulary.js, which the server generates.

import { state, recordStatus } from "./state.js";
import { open } from "./socket.js";
import { applyWindow, decodeFrame, decodeGrid, decodeWindow, inflateFrame, isDeflated } from "./codec.js";
import { mapTiles, patchTiles } from "./mapimage.js";
import { startDrawing } from "./mapview.js";
import { setupControls, showChairs, showControls, showPlacing, positionFound } from "./controls.js";
import { addAlert, localAlert } from "./alerts.js";
import { setupAccess } from "./access.js";
// Caregiver-only panels (plots.js, trips.js): each does nothing where its section was removed.
import { plotStatus } from "./plots.js";
import { tripsStatus } from "./trips.js";
import { setupDepth, depthFrame } from "./depthview.js";

const role = document.body.dataset.role;
const token = new URLSearchParams(location.search).get("token") || "";
// `&chair=ID` (as the overview's links give) picks the chair shown first, once it is on the
// network; otherwise the first chair listed.
const wanted = new URLSearchParams(location.search).get("chair");
if (wanted) state.chair = wanted;
const $ = (id) => document.getElementById(id);

// Controls exist only where the role may use them.
if (role !== "rider") document.querySelectorAll(".rider-only").forEach((e) => e.remove());
if (role !== "caregiver") document.querySelectorAll(".caregiver-only").forEach((e) => e.remove());
if (role === "viewer") {
  $("estop").remove(); $("release").remove();
  document.querySelectorAll(".not-viewer").forEach((e) => e.remove());
}

function onLink(up) {
  $("conn").textContent = up ? "connected" : "disconnected";
  $("conn").className = "conn " + (up ? "good" : "bad");
  if (!up) localAlert("connection_lost", "connection to the chair lost");
}

function onText(f) {
  if (f.type === "hello") {
    state.source = f.source ?? null;
  } else if (f.type === "chairs") {
    state.chairs = f.chairs;
    if (!state.chair || !f.chairs.includes(state.chair)) state.chair = f.chairs[0] || null;
    showChairs(f.chairs);
  } else if (f.type === "sample") {
    state.chair ??= f.chair;
    if (f.chair === state.chair) onSample(f.topic, f.payload);
  } else if (f.type === "error") {
    localAlert("refused", `refused (${f.code}): ${f.message}`);
  }
}

function onSample(topic, p) {
  if (topic === "state/status") onStatus(p);
  else if (topic === "state/pose") onPose(p);
  else if (topic === "sensor/scan") state.scan = p;
  else if (topic === "plan/global") state.global = p;
  else if (topic === "plan/local") state.local = p;
  else if (topic === "state/tracks") state.tracks = p;
  else if (topic.startsWith("event/")) {
    addAlert(p);
    if (p.kind === "relocalised") positionFound();
  }
}

// Binary samples: the map, "<chair>/map/grid" (compressed: inflated first, in the order they
// came, since a window changes the map before it), and (when the camera view asked for it)
// the depth image, "<chair>/sensor/depth" (codec.js).
let maps = Promise.resolve();
function onBinary(buf) {
  if (isDeflated(buf)) {
    maps = maps.then(() => inflateFrame(buf)).then(onBinary, (e) => console.error(`a map frame: ${e.message}`));
    return;
  }
  const frame = decodeFrame(buf);
  if (!frame) return;
  state.chair ??= frame.chair;
  if (frame.chair !== state.chair) return;
  if (frame.topic === "sensor/depth") return depthFrame(buf, frame.body);
  if (frame.topic !== "map/grid") return;
  const win = decodeWindow(buf, frame.body);
  if (win) {
    if (!state.mapCells || !applyWindow(state.mapCells, win)) return console.error("a map window for no map the page has");
    state.grid = { ...state.grid, stamp: win.stamp };
    state.drawn.windows = (state.drawn.windows ?? 0) + 1;
    state.drawn.patched = patchTiles(state.gridImage, state.mapCells.cells, win);
    state.gridImage.version = (state.gridImage.version ?? 0) + 1;
    return;
  }
  const grid = decodeGrid(buf, frame.body);
  if (!grid) return;
  const { stamp, res, w, h, ox, oy } = grid;
  state.mapCells = grid; // its cells kept current by the windows that come
  state.grid = { stamp, res, w, h, ox, oy };
  state.gridImage = mapTiles(grid);
}

function onStatus(s) {
  recordStatus(s);
  plotStatus(s); tripsStatus(s); // the caregiver's live plots and session log
  $("mode").textContent = s.mode;
  $("speed").textContent = `${Math.abs(s.command.v).toFixed(2)} m/s`;
  $("eta").value = s.eta;
  $("safety").textContent = s.safety;
  $("goal").textContent = goalText(s);
  showControls(s);
  const owner = s.joystick_owner;
  if ($("holder")) $("holder").textContent = owner == null ? "nobody" : owner === state.source ? "you" : `another device (${owner})`;
  const hint = hintFor(s);
  if ($("hint").textContent !== hint) $("hint").textContent = hint;
  // The caregiver's session figures; the rider's share of the driving is the robot's own.
  if ($("dist")) {
    $("dist").textContent = `${state.distance.toFixed(1)} m`;
    $("time").textContent = `${Math.round(s.stamp - state.started)} s`;
    $("control").textContent = `${Math.round(100 * (s.rider_share ?? 0))} %`;
  }
}

// How well the chair is placed on its map: the share of the scan on the map's walls, or, when
// the localisation has lost it (shared and autonomous driving stop), a warning that says so
// and what to do, with Set position made to stand out.
function onPose(p) {
  state.pose = p;
  const text = positionText(p);
  if ($("position").textContent !== text) $("position").textContent = text;
  const lost = Boolean(p.lost);
  if ($("lost").hidden === lost) $("lost").hidden = !lost;
  showPlacing(lost);
}

function positionText(p) {
  if (p.lost) return "lost";
  if (typeof p.map_fit === "number") return `on the map (${Math.round(100 * p.map_fit)} %)`;
  return "not checked against a map";
}

// The goal line: where to, how far, and the time left at the speed of the moment, which is
// "—" while the chair is stopped (or held: `waiting`), never a made-up hour.
function goalText(s) {
  const g = s.goal;
  if (!g) return "none";
  const name = g.destination || "point";
  if (g.state !== "active") return `${name}: ${g.state}${g.reason ? " (" + g.reason + ")" : ""}`;
  const v = Math.abs(s.command.v);
  const eta = v < 0.05 || s.waiting ? "—" : `about ${Math.round(g.remaining_m / Math.max(v, 0.1))} s`;
  return `${name}: ${g.remaining_m.toFixed(1)} m, ETA ${eta}`;
}

// Why the chair waits, in the robot's own words (`waiting`); the caregiver reads those that
// ask the rider to act as what the chair waits for. A robot that does not say falls back on
// what the page can tell: after an e-stop release, a Resume (shared and autonomous, with a
// goal under way), or the stick at neutral (manual and shared).
const FOR_CAREGIVER = {
  "stopped: press Resume to go on": "stopped: waiting for the rider to press Resume",
  "awaiting neutral after the e-stop: let go of the joystick": "after the e-stop: waiting for the rider to let go of the joystick",
};
function hintFor(s) {
  if (typeof s.waiting === "string" && s.waiting) {
    return role === "rider" ? s.waiting : FOR_CAREGIVER[s.waiting] ?? s.waiting;
  }
  if (s.estop) return "";
  const rider = role === "rider";
  if (s.awaiting_resume && s.goal?.state === "active" && s.mode !== "manual") {
    return rider ? "stopped after the e-stop: press Resume to go on" : "stopped after the e-stop: waiting for the rider to resume";
  }
  if (s.awaiting_neutral && s.mode !== "autonomous") {
    return rider ? "centre the joystick to drive again" : "after the e-stop: waiting for the rider to centre the joystick";
  }
  return "";
}

setupControls(role);
if (role === "rider") setupAccess();
setupDepth();
startDrawing();
open(token, { onText, onBinary, onLink });
