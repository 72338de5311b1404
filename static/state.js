// What the page knows: one plain object, shared by every module and exposed as
// `window.conav` for the browser tests and for developers poking at it in the console
// (`source` is the name the bridge gives this socket's joystick, from its hello; `pose` the
// last `state/pose`, how well the chair is placed on its map). It
// also keeps the session's own bookkeeping from the status stream (the trail behind the
// chair, the distance along it, the first stamp seen). `stream` is the rider's input link:
// whether the page streams its stick to the chair now (`on`), from which `source` ("screen"
// or "gamepad"), or `why` not. No DOM here.

export const state = {
  connected: false, lastFrame: 0, source: null, chairs: [], chair: null,
  grid: null, gridImage: null, mapCells: null, status: null, pose: null, scan: null, global: null, local: null,
  tracks: null, trail: [], events: [], sentJoy: 0, drawn: { chair: false, paths: 0 },
  started: null, distance: 0, stream: { on: false, source: null, why: "" },
};
window.conav = state;

/** Takes a `state/status` sample: keeps it, and extends the trail every 5 cm travelled. */
export function recordStatus(s) {
  state.status = s;
  state.started ??= s.stamp;
  const last = state.trail[state.trail.length - 1];
  if (!last || Math.hypot(s.pose.x - last.x, s.pose.y - last.y) > 0.05) {
    if (last) state.distance += Math.hypot(s.pose.x - last.x, s.pose.y - last.y);
    state.trail.push({ x: s.pose.x, y: s.pose.y });
    if (state.trail.length > 5000) state.trail.shift();
  }
}

/** Another chair: forget what was known about the last one (its clock too: the session's
 * figures count from the new chair's first status). */
export function switchChair(chair) {
  Object.assign(state, {
    chair, grid: null, gridImage: null, mapCells: null, status: null, pose: null, scan: null, global: null, local: null,
    tracks: null, trail: [], distance: 0, started: null,
  });
}
