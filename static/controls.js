// What a person can press. The rider's: the mode buttons, the destinations, cancel, Resume
// (after an e-stop release), tap the map for a goal (hold, then drag for its heading), the
// destinations' markers on the map, the on-screen joystick (pointer or arrow keys) and a
// physical gamepad, streamed as the rider's input link (20 Hz, the resting stick included,
// while the page is visible and connected: see setupRider). The E-STOP, for
// the rider and the caregiver: it only ever engages; releasing is a separate two-step
// control (Release E-STOP…, then a confirm shown for 5 s). Set position, for the rider and
// the caregiver: the next tap or drag on the map says where the chair is (cmd/initial_pose)
// instead of giving a goal; Escape cancels it. Who rides, for the caregiver: a rider's id
// (cmd/rider) and a two-step reset of their learned blend. The chair selector, for everyone.
// Buttons show what the robot's status says, not what was pressed.

import { state, switchChair } from "./state.js";
import { send, reconnect, linkUp } from "./socket.js";
import { canvas, onMapPose, onPlacePick, setDragAims } from "./mapview.js";

const $ = (id) => document.getElementById(id);
const CONFIRM_MS = 5000;
let confirmTimer = 0;
// Set position: armed for the next tap, and whether the last one sent still waits for the
// robot's `relocalised` (for 5 s), so that an event replayed to a new page, or the robot
// finding the chair by itself, confirms nothing.
const PLACE_ANSWER_MS = 5000;
let placing = false;
let awaiting = false;
let answerTimer = 0;
let noteTimer = 0;

/** Wires the controls the page still has (app.js removed the others for the role). */
export function setupControls(role) {
  if (role === "rider") setupRider();
  if (role === "caregiver") setupRiderProfile();
  if (role !== "viewer") setupMap(role);
  // The E-STOP never releases, whatever the last status said.
  const estop = $("estop");
  if (estop) estop.onclick = () => { hideConfirm(); send("cmd/estop", { engaged: true }); };
  // Releasing takes two presses on two different buttons, the second within 5 s.
  if ($("estop-release")) {
    $("estop-release").onclick = () => {
      clearTimeout(confirmTimer);
      $("estop-confirm").hidden = false;
      $("estop-release").setAttribute("aria-expanded", "true");
      confirmTimer = setTimeout(hideConfirm, CONFIRM_MS);
    };
    $("estop-confirm").onclick = () => { if (send("cmd/estop", { engaged: false })) hideConfirm(); };
  }
  // Another chair: start afresh, and reconnect so the bridge sends its map and state again.
  $("chair").onchange = (e) => {
    switchChair(e.target.value);
    reconnect();
  };
}

function hideConfirm() {
  clearTimeout(confirmTimer);
  const confirm = $("estop-confirm"), release = $("estop-release");
  if (!confirm) return;
  if (document.activeElement === confirm) release.focus(); // keep the keyboard's place
  confirm.hidden = true;
  release.setAttribute("aria-expanded", "false");
}

// Who rides (the caregiver's): Set rider sends cmd/rider; resetting their blend takes two
// presses, the second within 5 s, and names the rider the status says rides.
let resetTimer = 0;
function setupRiderProfile() {
  const form = $("rider-form"), reset = $("rider-reset"), confirm = $("rider-reset-confirm");
  const hideReset = () => {
    clearTimeout(resetTimer);
    if (document.activeElement === confirm) reset.focus();
    confirm.hidden = true;
    reset.setAttribute("aria-expanded", "false");
  };
  form.onsubmit = (e) => {
    e.preventDefault();
    const rider = $("rider-id").value.trim();
    const say = $("rider-say");
    if (!/^[A-Za-z0-9._-]{1,64}$/.test(rider)) { say.textContent = "A rider is 1 to 64 letters, digits, '-', '_' or '.': not set."; return; }
    say.textContent = send("cmd/rider", { rider }) ? `Sent: ${rider} rides.` : "Not connected: rider not set.";
  };
  reset.onclick = () => {
    clearTimeout(resetTimer);
    confirm.hidden = false;
    confirm.textContent = `Yes, reset ${reset.dataset.rider}'s blending`;
    reset.setAttribute("aria-expanded", "true");
    resetTimer = setTimeout(hideReset, CONFIRM_MS);
  };
  confirm.onclick = () => {
    if (send("cmd/rider", { rider: reset.dataset.rider, reset: true })) hideReset();
  };
}

/** The rider's blend as the status says it (the caregiver's page). */
function showBlend(b) {
  const out = $("blend"), reset = $("rider-reset");
  if (!out) return;
  if (!b) { out.textContent = "No rider named: every rider blends alike."; reset.disabled = true; return; }
  const learned = b.blend.overrides === 0 ? "the chair's fixed blend" : `learned from ${b.blend.overrides} override${b.blend.overrides === 1 ? "" : "s"}`;
  const text = `${b.rider}: λ ${b.blend.lambda.toFixed(3)}, window ${b.blend.window_s.toFixed(2)} s, ${learned}` +
    (b.learning ? "." : " (learning is off on this chair: every rider blends with the fixed one).");
  if (out.textContent !== text) out.textContent = text;
  reset.disabled = false;
  reset.dataset.rider = b.rider;
}

/** Fills the chair selector, the shown chair selected. */
export function showChairs(chairs) {
  $("chair").replaceChildren(...chairs.map((c) => new Option(c, c, false, c === state.chair)));
}

/** Brings the E-STOP and its release, Resume, the modes and the destinations in line with a status. */
export function showControls(s) {
  const estop = $("estop");
  if (estop) { estop.setAttribute("aria-pressed", String(s.estop)); estop.textContent = s.estop ? "E-STOP ON" : "E-STOP"; }
  if ($("estop-release")) {
    $("estop-release").hidden = !s.estop;
    if (!s.estop) hideConfirm();
  }
  showBlend(s.blend);
  if ($("resume")) $("resume").hidden = !(s.awaiting_resume && s.goal && s.goal.state === "active");
  document.querySelectorAll("[data-mode]").forEach((b) => b.setAttribute("aria-pressed", String(b.dataset.mode === s.mode)));
  const dests = $("dests");
  const names = (s.places ?? []).map((p) => p.name);
  if (dests && names.length && dests.childElementCount !== names.length) {
    dests.replaceChildren(...names.map((name) => {
      const b = document.createElement("button");
      b.type = "button"; b.textContent = name; b.dataset.destination = name;
      b.onclick = () => send("cmd/goal", { destination: name });
      return b;
    }));
  }
}

// One gesture on the map, two uses: while Set position is on, where the chair is (then it
// turns itself off); otherwise the rider's goal. The caregiver's map does only the first.
function setupMap(role) {
  onMapPose((pose) => {
    if (placing) place(pose);
    else if (role === "rider") send("cmd/goal", { pose });
  });
  $("setpos").onclick = () => arm(!placing);
  // Escape cancels from anywhere on the page, so a keyboard user is never stuck armed.
  document.addEventListener("keydown", (e) => {
    if (e.key === "Escape" && placing) { arm(false); note("Set position cancelled", CONFIRM_MS); }
  });
}

function arm(on) {
  placing = on;
  setDragAims(on); // a drag from the press gives the chair's heading, not a pan
  if (on) forgetPlacement(); // a new placement: the last one's answer no longer matters
  $("setpos").setAttribute("aria-pressed", String(on));
  canvas.classList.toggle("placing", on);
  note(on ? "Tap the map where the chair is; drag the way it faces. Escape cancels." : "");
}

function place(pose) {
  arm(false);
  if (!send("cmd/initial_pose", { pose })) { note("not connected: position not set", CONFIRM_MS); return; }
  awaiting = true;
  note("setting position…");
  answerTimer = setTimeout(() => {
    forgetPlacement();
    note("the chair did not confirm the position", CONFIRM_MS);
  }, PLACE_ANSWER_MS);
}

function forgetPlacement() {
  awaiting = false;
  clearTimeout(answerTimer);
}

/** The robot's `relocalised` event: "position set", when it answers this page's Set position. */
export function positionFound() {
  if (!awaiting) return;
  forgetPlacement();
  note("position set", CONFIRM_MS);
}

// The line beside Set position, cleared `ms` later (0: kept until the next).
function note(text, ms = 0) {
  clearTimeout(noteTimer);
  $("setpos-note").textContent = text;
  if (ms) noteTimer = setTimeout(() => note(""), ms);
}

/** Set position stands out while the chair is lost, which is when it is needed. */
export function showPlacing(lost) {
  const button = $("setpos");
  if (button) button.classList.toggle("urgent", lost);
}

function setupRider() {
  document.querySelectorAll("[data-mode]").forEach((b) => { b.onclick = () => send("cmd/mode", { mode: b.dataset.mode }); });
  $("cancel").onclick = () => send("cmd/goal", { cancel: true });
  $("resume").onclick = () => send("cmd/goal", { resume: true });
  onPlacePick((name) => send("cmd/goal", { destination: name }));

  // The on-screen joystick: deflected while held (pointer, or the arrow keys while focused),
  // springs back to the centre on release, on losing the focus and when the page hides.
  const pad = $("joy"), knob = pad.querySelector(".knob");
  let stick = null;
  const setStick = (fwd, turn) => {
    stick = { forward: clamp(fwd), turn: clamp(turn) };
    const r = pad.clientWidth / 2 - knob.clientWidth / 2;
    knob.style.transform = `translate(${-stick.turn * r}px, ${-stick.forward * r}px)`;
    pad.setAttribute("aria-valuetext", `forward ${stick.forward.toFixed(1)}, turn ${stick.turn.toFixed(1)}`);
  };
  const centre = () => { stick = null; knob.style.transform = ""; pad.setAttribute("aria-valuetext", "centred"); };
  const release = () => {
    const held = stick != null;
    centre();
    if (held && live()) send("cmd/joy", { forward: 0, turn: 0 }); // at once, not at the next tick
  };
  const fromPointer = (e) => {
    const r = pad.getBoundingClientRect(), half = r.width / 2;
    setStick(-(e.clientY - r.top - half) / half, -(e.clientX - r.left - half) / half);
  };
  pad.addEventListener("pointerdown", (e) => { padGone = false; pad.setPointerCapture(e.pointerId); fromPointer(e); });
  pad.addEventListener("pointermove", (e) => { if (stick) fromPointer(e); });
  pad.addEventListener("pointerup", release);
  pad.addEventListener("pointercancel", release);
  pad.addEventListener("lostpointercapture", release);
  pad.addEventListener("blur", release);
  pad.addEventListener("keydown", (e) => {
    const k = { ArrowUp: [0.5, 0], ArrowDown: [-0.5, 0], ArrowLeft: [0, 0.5], ArrowRight: [0, -0.5] }[e.key];
    if (k) { padGone = false; setStick(k[0], k[1]); e.preventDefault(); }
  });
  pad.addEventListener("keyup", (e) => { if (e.key.startsWith("Arrow")) release(); });

  // The input link: the page is the rider's input device, so while it is open, visible and
  // connected it streams the stick at 20 Hz, at rest included, in every mode. The robot
  // reads the stream's silence as a lost rider (the chair stops: a dead-man), so the stream
  // stops at once when the page hides, freezes or goes away, or the link goes quiet.
  // A gamepad, while one is connected, is streamed instead of the on-screen stick (unless
  // that is held); a gamepad that disconnects stops the stream, until the rider touches the
  // on-screen stick (or a pad connects again): the chair never carries on from a device
  // that is gone.
  let padGone = false, hadPad = false, frozen = false;
  document.addEventListener("freeze", () => { frozen = true; centre(); });
  document.addEventListener("resume", () => { frozen = false; });
  window.addEventListener("pagehide", () => { frozen = true; centre(); });
  window.addEventListener("pageshow", () => { frozen = false; });
  document.addEventListener("visibilitychange", () => { if (document.visibilityState !== "visible") centre(); tick(); });
  const live = () => !frozen && document.visibilityState === "visible" && linkUp();
  const tick = () => {
    const gp = gamepad();
    if (gp) { hadPad = true; padGone = false; } else if (hadPad) { hadPad = false; padGone = true; }
    if (!live()) return streaming(null, frozen || document.visibilityState !== "visible" ? "the page is hidden" : "no link to the chair");
    let sample, source;
    if (stick) [sample, source] = [stick, "screen"];
    else if (gp) [sample, source] = [padSample(gp), "gamepad"];
    else if (padGone) return streaming(null, "the gamepad was disconnected: touch the on-screen joystick to drive from the screen");
    else [sample, source] = [{ forward: 0, turn: 0 }, "screen"];
    if (send("cmd/joy", sample)) { state.sentJoy++; streaming(source); } else streaming(null, "no link to the chair");
  };
  setInterval(tick, JOY_MS);
}

const JOY_MS = 50; // 20 Hz: the robot stops the chair after 0.5 s without a sample
const clamp = (v) => (Number.isFinite(v) ? Math.max(-1, Math.min(1, v)) : 0);

// The first connected gamepad (the study's Xbox controller), or null.
function gamepad() {
  const pads = navigator.getGamepads ? [...navigator.getGamepads()] : [];
  return pads.find((g) => g && g.connected !== false && g.axes && g.axes.length >= 2) || null;
}

// Its left stick as a joystick sample: up is forward, left turns left; under 0.1 is rest.
function padSample(gp) {
  const dead = (v) => (Math.abs(v) < 0.1 ? 0 : clamp(v));
  return { forward: dead(-(gp.axes[1] || 0)), turn: dead(-(gp.axes[0] || 0)) };
}

// What the stream does, in `state.stream` and in plain words on the page.
function streaming(source, why = "") {
  Object.assign(state.stream, { on: Boolean(source), source, why });
  const owner = state.status?.joystick_owner;
  const other = source && owner && state.source && owner !== state.source;
  const text = !source ? `not sent: ${why}`
    : other ? `refused: another device (${owner}) holds the joystick`
    : `sent (${source === "gamepad" ? "gamepad" : "on-screen joystick"})`;
  if ($("stream") && $("stream").textContent !== text) $("stream").textContent = text;
}
