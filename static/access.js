// Access for riders who use neither a pointer nor the joystick: switch scanning and voice,
// on the rider's page (index.html's "Switch access" and "Voice" sections).
//
// Switch access. A switch is a key: Space or Enter (sip-and-puff and head switches present
// themselves as such keys), or a gamepad's button A or B. With "Switch access" on:
//   - one switch: the highlight moves by itself through the items, one each dwell (the
//     number box, 1.5 s at first); pressing any switch chooses the highlighted one;
//   - two switches: Space (or button A) moves the highlight on, Enter (or button B) chooses.
// The items, in order: the E-STOP (first, so it is never far), Release E-STOP… and its
// confirm while the E-STOP is on, Resume while it is shown, the destinations, the three
// modes and Cancel goal. Choosing one is pressing its button (a destination is sent as the
// goal in the current mode; the E-STOP engages), and the highlight starts again from the
// E-STOP (after Release E-STOP… it goes to the confirm). Escape turns switch access off. Only
// while it is on are Space and Enter taken from the page (never from a text box); off, they
// press the focused button as ever. The settings are kept in this browser (localStorage).
//
// Voice. The text box "Say or type a command" and, where the browser has speech
// recognition, the Speak button go through the same parser (grammar.js); the answer is
// shown in words in a live region. A stop word heard anywhere, even in a result the
// recogniser has not settled yet, engages the E-STOP at once.

import { state } from "./state.js";
import { send } from "./socket.js";
import { parse, saysStop } from "./grammar.js";

const $ = (id) => document.getElementById(id);
const PREFS = "conav.access";
const DEBOUNCE_MS = 250; // a second press this soon after the last is a tremor, not a choice

const scan = { on: false, switches: 1, dwell: 1.5, current: null, timer: 0, last: 0 };
// For the tests and for people poking at the page: what scanning does now.
state.switches = scan;

/** Wires switch access and voice (the rider's page only). */
export function setupAccess() {
  if ($("scan-toggle")) setupScanning();
  if ($("voice-form")) setupVoice();
}

// ---- Switch access ----------------------------------------------------------------------

function setupScanning() {
  const saved = load();
  scan.switches = saved.switches === 2 ? 2 : 1;
  scan.dwell = clampDwell(saved.dwell ?? 1.5);
  $("scan-switches").value = String(scan.switches);
  $("scan-dwell").value = String(scan.dwell);
  $("scan-toggle").onclick = () => setOn(!scan.on);
  $("scan-switches").onchange = (e) => { scan.switches = e.target.value === "2" ? 2 : 1; save(); restart(); };
  $("scan-dwell").onchange = (e) => {
    scan.dwell = clampDwell(Number(e.target.value));
    e.target.value = String(scan.dwell);
    save(); restart();
  };
  window.addEventListener("keydown", onKey, true);
  window.addEventListener("keyup", onKeyUp, true);
  document.addEventListener("visibilitychange", restart);
  setInterval(pollPad, 50);
  setOn(Boolean(saved.on), false);
}

const clampDwell = (v) => (Number.isFinite(v) ? Math.round(Math.max(0.5, Math.min(10, v)) * 10) / 10 : 1.5);

function load() {
  try { return JSON.parse(localStorage.getItem(PREFS) || "{}") || {}; } catch { return {}; }
}

function save() {
  try { localStorage.setItem(PREFS, JSON.stringify({ on: scan.on, switches: scan.switches, dwell: scan.dwell })); } catch { /* private mode */ }
}

function setOn(on, announce = true) {
  scan.on = on;
  $("scan-toggle").setAttribute("aria-pressed", String(on)); // its name stays; pressed is on
  document.body.classList.toggle("scanning", on);
  save();
  if (!on) highlight(null);
  if (announce || on) say(on ? (scan.switches === 1 ? "Switch access on: press the switch when the item you want is highlighted." : "Switch access on: Space moves, Enter chooses.") : "Switch access off.");
  restart();
}

// The items to scan, in order: those shown now.
export function scanItems() {
  const els = [$("estop"), $("estop-release"), $("estop-confirm"), $("resume"),
    ...document.querySelectorAll("#dests button"), ...document.querySelectorAll("[data-mode]"), $("cancel")];
  return els.filter((e) => e && e.isConnected && !e.hidden && !e.disabled && e.getClientRects().length > 0);
}

function highlight(el) {
  if (scan.current && scan.current !== el) scan.current.classList.remove("scan-hl");
  scan.current = el;
  if (!el) return;
  el.classList.add("scan-hl");
  if (el.scrollIntoView && getComputedStyle(el).position !== "fixed") el.scrollIntoView({ block: "nearest", inline: "nearest" });
}

function step() {
  const items = scanItems();
  if (!items.length) { highlight(null); return; }
  const i = items.indexOf(scan.current);
  highlight(items[(i + 1) % items.length]);
}

// Starts the highlight again from the first item, moving each dwell in one-switch mode.
function restart(from = null) {
  clearTimeout(scan.timer);
  if (!scan.on) return;
  const items = scanItems();
  highlight(from && items.includes(from) ? from : items[0] || null);
  if (scan.switches === 1) tickLater();
}

function tickLater() {
  clearTimeout(scan.timer);
  scan.timer = setTimeout(() => {
    if (!scan.on) return;
    if (document.visibilityState === "visible") step();
    tickLater();
  }, scan.dwell * 1000);
}

// A switch: 1 (Space, button A) or 2 (Enter, button B).
function press(sw) {
  const now = performance.now();
  if (now - scan.last < DEBOUNCE_MS) return;
  scan.last = now;
  if (scan.switches === 2 && sw === 1) { step(); return; }
  choose();
}

function choose() {
  const items = scanItems();
  const el = items.includes(scan.current) ? scan.current : null;
  if (!el) { restart(); return; }
  const name = el.dataset.destination ? `go to ${el.dataset.destination}` : el.textContent.trim();
  el.click();
  say(`Chosen: ${name}.`);
  // After Release E-STOP…, its confirm next (it is shown for 5 s); else from the top.
  restart(el.id === "estop-release" ? $("estop-confirm") : null);
}

const isTextField = (t) => t instanceof HTMLElement && (t.isContentEditable || t.tagName === "TEXTAREA"
  || (t.tagName === "INPUT" && !["button", "submit", "checkbox", "radio", "reset", "range", "color"].includes(t.type))
  || t.tagName === "SELECT");

const switchOf = (e) => (e.key === " " || e.key === "Spacebar" ? 1 : e.key === "Enter" ? 2 : 0);

function onKey(e) {
  if (!scan.on) return;
  if (e.key === "Escape") { setOn(false); return; } // not taken: Escape also cancels Set position
  const sw = switchOf(e);
  if (!sw || isTextField(e.target)) return;
  e.preventDefault(); e.stopPropagation();
  if (!e.repeat) press(sw);
}

// Space presses a focused button on its release: that is taken too while scanning.
function onKeyUp(e) {
  if (!scan.on || !switchOf(e) || isTextField(e.target)) return;
  e.preventDefault(); e.stopPropagation();
}

let padButtons = [false, false];
function pollPad() {
  const pads = navigator.getGamepads ? [...navigator.getGamepads()] : [];
  const gp = pads.find((g) => g && g.connected !== false && g.buttons);
  const now = [0, 1].map((i) => Boolean(gp?.buttons[i]?.pressed));
  if (scan.on) now.forEach((down, i) => { if (down && !padButtons[i]) press(i + 1); });
  padButtons = now;
}

function say(text) {
  if ($("scan-say")) $("scan-say").textContent = text;
}

// ---- Voice --------------------------------------------------------------------------------

function setupVoice() {
  const input = $("voice-text");
  $("voice-form").addEventListener("submit", (e) => {
    e.preventDefault();
    if (!input.value.trim()) { answer("Type a command first, for example \"go to end\" or \"stop\"."); return; }
    act(input.value);
    input.select();
  });
  const SR = window.SpeechRecognition || window.webkitSpeechRecognition;
  const mic = $("voice-mic");
  if (!SR || !mic) return;
  mic.hidden = false;
  let rec = null, stopped = new Set();
  const listening = (on) => {
    mic.setAttribute("aria-pressed", String(on)); // its name stays; pressed is listening
    answer(on ? "Listening… say a command (press Speak again to stop listening)." : "Not listening.");
  };
  mic.onclick = () => {
    if (rec) { rec.stop(); return; }
    rec = new SR();
    rec.lang = document.documentElement.lang || "en";
    rec.continuous = true;
    rec.interimResults = true;
    rec.maxAlternatives = 3;
    stopped = new Set();
    rec.onresult = (ev) => {
      for (let i = ev.resultIndex; i < ev.results.length; i++) {
        const res = ev.results[i];
        const heard = [...res].map((a) => a.transcript);
        // A stop word in any alternative, settled or not: the E-STOP, once per result.
        if (heard.some(saysStop)) {
          if (!stopped.has(i)) { stopped.add(i); input.value = heard.find(saysStop); act("stop"); }
          continue;
        }
        if (res.isFinal) { input.value = heard[0]; act(heard[0]); }
      }
    };
    rec.onerror = (ev) => answer(`The microphone did not work (${ev.error}): type the command instead.`);
    rec.onend = () => { rec = null; listening(false); };
    try { rec.start(); listening(true); } catch (err) { rec = null; answer(`The microphone did not start: ${err.message}`); }
  };
}

/** Carries out one command, typed or spoken, and answers it in words. */
export function act(text) {
  const s = state.status;
  const r = parse(text, (s?.places ?? []).map((p) => p.name));
  let sent = true;
  if (r.action === "estop") sent = send("cmd/estop", { engaged: true });
  else if (r.action === "goal") sent = send("cmd/goal", { destination: r.destination });
  else if (r.action === "mode") sent = send("cmd/mode", { mode: r.mode });
  else if (r.action === "cancel") sent = send("cmd/goal", { cancel: true });
  else if (r.action === "resume") sent = send("cmd/goal", { resume: true });
  if (!sent) {
    answer(r.action === "estop" ? "Not connected to the chair: the E-STOP was NOT sent. Use the chair's own stop." : `Not connected to the chair: nothing was sent (${r.reply})`);
    return r;
  }
  let reply = r.reply;
  if (r.action === "goal" && s?.mode === "manual") reply += " In manual mode you drive: say \"shared mode\" or \"autonomous mode\" for the chair to help.";
  answer(reply);
  return r;
}

function answer(text) {
  const out = $("voice-reply");
  // Said again (the same words): cleared first, so a screen reader reads it again.
  if (out.textContent === text) { out.textContent = ""; setTimeout(() => { out.textContent = text; }, 50); } else out.textContent = text;
}
