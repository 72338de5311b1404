// The one WebSocket to the bridge (/ws?token=…). The bridge sends a heartbeat every 250 ms,
// and the page pings it as often; a second without any frame means the link is gone, so the
// socket is closed and opened afresh. Frames in go to the handlers given to `open` (the first,
// `hello`, names the role and the source this socket's joystick goes under); commands out go
// through `send(topic, payload)`, addressed to the chair the page is showing. `linkUp()` says
// whether the link is live (open, and heard within the last second): the rider's stick is
// streamed only then, so a link gone quiet stops the stream at once (controls.js).

import { state } from "./state.js";

let ws = null;
let token = "";
// What this page asked the bridge for (the heavy binary streams: `cloud`, `depth`); sent on
// every connect, since a new socket starts with none.
let options = {};
let handlers = { onText() {}, onBinary() {}, onLink() {} };

/**
 * Opens the socket with `tok` and keeps it open. `h.onText(frame)` gets each JSON frame,
 * `h.onBinary(arrayBuffer)` each binary one, `h.onLink(up)` each change of the link.
 */
export function open(tok, h) {
  token = tok;
  handlers = { ...handlers, ...h };
  setInterval(heartbeat, 250);
  connect();
}

function connect() {
  const scheme = location.protocol === "https:" ? "wss" : "ws";
  ws = new WebSocket(`${scheme}://${location.host}/ws?token=${encodeURIComponent(token)}`);
  ws.binaryType = "arraybuffer";
  ws.onopen = () => {
    state.lastFrame = performance.now();
    if (Object.keys(options).length) ws.send(JSON.stringify({ type: "options", ...options }));
  };
  ws.onmessage = (m) => {
    state.lastFrame = performance.now();
    setConnected(true);
    if (typeof m.data === "string") handlers.onText(JSON.parse(m.data)); else handlers.onBinary(m.data);
  };
  ws.onclose = () => setConnected(false);
}

function setConnected(up) {
  if (up === state.connected) return;
  state.connected = up;
  handlers.onLink(up);
}

// Heartbeats come every 250 ms: a second of silence means the link is gone.
function heartbeat() {
  if (performance.now() - state.lastFrame > 1000) {
    setConnected(false);
    if (ws && ws.readyState <= 1) ws.close();
    if (!ws || ws.readyState === 3) connect();
  } else if (ws && ws.readyState === 1) {
    ws.send(JSON.stringify({ type: "ping" }));
  }
}

/**
 * True while the socket is open, the bridge was heard within the last second and nothing is
 * queued unsent (a backed-up socket would deliver the stick late, all at once).
 */
export function linkUp() {
  return Boolean(ws && ws.readyState === 1 && state.connected && performance.now() - state.lastFrame <= 1000
    && ws.bufferedAmount < 1024);
}

/** Sends a command to the shown chair; false when there is no link or no chair. */
export function send(topic, payload) {
  if (!ws || ws.readyState !== 1 || !state.chair) return false;
  ws.send(JSON.stringify({ type: "cmd", chair: state.chair, topic, payload }));
  return true;
}

/** Asks the bridge for the binary streams in `opts` (e.g. `{ depth: true }`), now and on every reconnect. */
export function setOptions(opts) {
  options = { ...options, ...opts };
  if (ws && ws.readyState === 1) ws.send(JSON.stringify({ type: "options", ...options }));
}

/** Drops the socket; the heartbeat opens a new one, and the bridge sends everything again. */
export function reconnect() {
  if (ws) ws.close();
}
