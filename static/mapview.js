// The map canvas: its view (pan and zoom), turning a decoded grid into an image, and drawing
// every animation frame the map, the trail, the paths, the scan, the destinations, the goal
// and the chair. `toPx` and `toWorld` convert between map metres and canvas pixels (device
// pixels) for the current view; `onMapPose` turns a tap on the map into a pose there (the
// rider's goal, and Set position, both use it), `onPlacePick` a tap on a destination's
// marker into that destination.
//
// The view. On first load the whole known map fits the canvas (and again on Fit, and on a
// resize while the view was not moved). + and − zoom about the centre (about the chair while
// following it); "Follow the chair" (aria-pressed) keeps the chair in the middle at the
// zoom chosen, until the map is panned or Fit is pressed. On the focused map the arrow keys
// pan and + / − zoom.
//
// The gestures, one scheme for mouse, pen and touch:
//   - a tap (press and release without moving): a goal there, facing the chair's heading
//     (or, while Set position is on, the chair's position there);
//   - press, hold still for half a second (a ring shows), then drag: the same, facing the
//     way of the drag (more than 30 cm of it); while Set position is on the drag gives the
//     heading at once, with no hold;
//   - drag (moving at once, one finger or the mouse): pans the map; it sends nothing;
//   - pinch (two fingers), or the mouse wheel: zooms about the fingers or the pointer;
//   - a tap on a destination's marker (a labelled button on the rider's map): that
//     destination as the goal, as its button in the panel does.
// So nothing moves the chair unless the rider meant a goal: a pan never sends one.

import { state } from "./state.js";
import { drawMapImage } from "./mapimage.js";

export const canvas = document.getElementById("map");
const ctx = canvas.getContext("2d");
const $ = (id) => document.getElementById(id);

const HOLD_MS = 500;       // press this long without moving, then drag: a heading
const SLOP_PX = 8;         // CSS px a press may wander and still be a tap
const FOOTPRINT = [0.87, 0.64]; // m, length × width (docs/protocol.md), unless status says
const MAX_SCALE = 400;     // CSS px per metre at the closest

let view = { scale: 20, x0: 0, y0: 0 };
let follow = false;
let moved = false;         // the person panned or zoomed since the last fit
let fittedTo = null;       // the grid image the view was last fitted to
let size = [0, 0];
let onPose = null, onPlace = null, dragAims = false;
let gesture = null;        // the press under way: { id, x, y, t, mode, ex, ey, held }
const pointers = new Map();
let pinch = null;

/** Map metres to canvas pixels. */
export const toPx = (x, y) => [(x - view.x0) * view.scale, (view.y0 - y) * view.scale];
/** Canvas pixels to map metres. */
export const toWorld = (px, py) => [px / view.scale + view.x0, view.y0 - py / view.scale];
/** The view now: `scale` (canvas px per metre), the map point at the top left, `follow`. */
export const mapView = () => ({ ...view, follow, moved });

// The known part of the map (cells not unknown), in metres, or the whole grid, or null.
function mapBounds() {
  const g = state.grid, b = state.gridImage?.bounds;
  if (!g) return null;
  if (!b) return { x0: g.ox, y0: g.oy, x1: g.ox + g.w * g.res, y1: g.oy + g.h * g.res };
  return { x0: g.ox + b.minX * g.res, y0: g.oy + b.minY * g.res, x1: g.ox + (b.maxX + 1) * g.res, y1: g.oy + (b.maxY + 1) * g.res };
}

/** Fits the whole known map (with a small margin), and stops following the chair. */
export function fitMap() {
  const b = mapBounds();
  setFollow(false);
  moved = false;
  fittedTo = state.gridImage;
  if (!b || !canvas.width || !canvas.height) return;
  const m = 0.4, w = b.x1 - b.x0 + 2 * m, h = b.y1 - b.y0 + 2 * m;
  const scale = Math.min(canvas.width / w, canvas.height / h);
  view = { scale, x0: (b.x0 + b.x1) / 2 - canvas.width / scale / 2, y0: (b.y0 + b.y1) / 2 + canvas.height / scale / 2 };
}

const limits = () => {
  const b = mapBounds();
  const span = b ? Math.max(b.x1 - b.x0, b.y1 - b.y0, 4) : 40;
  return [Math.min(canvas.width, canvas.height) / span / 2, MAX_SCALE * devicePixelRatio];
};

/** Zooms by `factor` about the canvas point (px, py) (device px; the centre by default). */
export function zoomBy(factor, px = canvas.width / 2, py = canvas.height / 2) {
  const [lo, hi] = limits();
  const scale = Math.max(lo, Math.min(hi, view.scale * factor));
  const [wx, wy] = toWorld(px, py);
  view = { scale, x0: wx - px / scale, y0: wy + py / scale };
  moved = true;
}

// Pans by (dx, dy) device px: the map follows the finger; following the chair stops.
function panBy(dx, dy) {
  view = { ...view, x0: view.x0 - dx / view.scale, y0: view.y0 + dy / view.scale };
  moved = true;
  setFollow(false);
}

/** Follows the chair (keeps it in the middle) or stops; the button says which. */
export function setFollow(on) {
  follow = on;
  const b = $("follow");
  if (b) b.setAttribute("aria-pressed", String(on));
}

function centreOnChair() {
  const s = state.status;
  if (!s) return;
  view = { ...view, x0: s.pose.x - canvas.width / view.scale / 2, y0: s.pose.y + canvas.height / view.scale / 2 };
}

// The canvas keeps its pixels one to one with the screen's; a resize keeps the view's centre
// (or fits again, when the view was never moved).
function resize() {
  const r = canvas.getBoundingClientRect();
  const w = Math.round(r.width * devicePixelRatio), h = Math.round(r.height * devicePixelRatio);
  if (w === size[0] && h === size[1]) return;
  const [cx, cy] = size[0] ? toWorld(size[0] / 2, size[1] / 2) : [0, 0];
  canvas.width = w; canvas.height = h; size = [w, h];
  if (!moved || !fittedTo) fitMap();
  else view = { ...view, x0: cx - w / view.scale / 2, y0: cy + h / view.scale / 2 };
}

/**
 * Calls `fn({ x, y, theta })` (map metres, radians) for each tap on the map, or press, hold
 * and drag (see the header): the press gives the point, a drag of more than 30 cm from it
 * the heading; a plain tap keeps the chair's current heading. Both ends are read in the view
 * at the release, so a view that follows the chair cannot put them in two different frames.
 */
export function onMapPose(fn) { onPose = fn; }

/** While on, a drag from the press gives the heading at once (Set position), not a pan. */
export function setDragAims(on) { dragAims = on; }

/** Calls `fn(name)` when a destination's marker on the map is tapped; the markers become buttons. */
export function onPlacePick(fn) { onPlace = fn; }

function setupGestures() {
  canvas.addEventListener("pointerdown", (e) => {
    if (e.pointerType === "mouse" && e.button !== 0) return;
    // Captured, so a drag that ends off the map (or over a button on it) still ends here.
    canvas.setPointerCapture(e.pointerId);
    pointers.set(e.pointerId, [e.offsetX, e.offsetY]);
    if (pointers.size === 1) {
      gesture = { id: e.pointerId, x: e.offsetX, y: e.offsetY, ex: e.offsetX, ey: e.offsetY, mode: "pending", held: false };
      gesture.timer = setTimeout(() => { if (gesture?.mode === "pending") gesture.held = true; }, HOLD_MS);
    } else if (pointers.size === 2) {
      endGesture(); // a second finger: a pinch, never a goal
      pinch = pinchOf();
    }
  });
  canvas.addEventListener("pointermove", (e) => {
    if (!pointers.has(e.pointerId)) return;
    const [lx, ly] = pointers.get(e.pointerId);
    pointers.set(e.pointerId, [e.offsetX, e.offsetY]);
    if (pinch && pointers.size >= 2) {
      const now = pinchOf(), d = devicePixelRatio;
      panBy((now.mx - pinch.mx) * d, (now.my - pinch.my) * d);
      if (pinch.dist > 0) zoomBy(now.dist / pinch.dist, now.mx * d, now.my * d);
      pinch = now;
      return;
    }
    const g = gesture;
    if (!g || g.id !== e.pointerId) return;
    g.ex = e.offsetX; g.ey = e.offsetY;
    if (g.mode === "pending" && Math.hypot(g.ex - g.x, g.ey - g.y) > SLOP_PX) {
      g.mode = g.held || dragAims ? "aim" : "pan";
      clearTimeout(g.timer);
    }
    if (g.mode === "pan") panBy((e.offsetX - lx) * devicePixelRatio, (e.offsetY - ly) * devicePixelRatio);
  });
  const up = (e, cancelled) => {
    pointers.delete(e.pointerId);
    if (pointers.size < 2) pinch = null;
    const g = gesture;
    if (!g || g.id !== e.pointerId) return;
    endGesture();
    if (cancelled || g.mode === "pan" || !onPose) return;
    const d = devicePixelRatio;
    const [x, y] = toWorld(g.x * d, g.y * d);
    const [x2, y2] = toWorld(e.offsetX * d, e.offsetY * d);
    const dragged = g.mode === "aim" && Math.hypot(x2 - x, y2 - y) > 0.3;
    const theta = dragged ? Math.atan2(y2 - y, x2 - x) : (state.status ? state.status.pose.theta : 0);
    onPose({ x, y, theta });
  };
  canvas.addEventListener("pointerup", (e) => up(e, false));
  canvas.addEventListener("pointercancel", (e) => up(e, true));
  canvas.addEventListener("wheel", (e) => {
    e.preventDefault();
    const d = devicePixelRatio;
    zoomBy(Math.exp(-Math.max(-100, Math.min(100, e.deltaY)) * 0.002), e.offsetX * d, e.offsetY * d);
  }, { passive: false });

  // The keyboard: the focused map pans with the arrows and zooms with + and −.
  canvas.tabIndex = 0;
  canvas.addEventListener("keydown", (e) => {
    const step = Math.min(canvas.width, canvas.height) / 6;
    const pan = { ArrowLeft: [step, 0], ArrowRight: [-step, 0], ArrowUp: [0, step], ArrowDown: [0, -step] }[e.key];
    if (pan) panBy(...pan);
    else if (e.key === "+" || e.key === "=") zoomBy(1.25);
    else if (e.key === "-" || e.key === "_") zoomBy(0.8);
    else return;
    e.preventDefault();
  });

  // The buttons on the map.
  if ($("zoom-in")) $("zoom-in").onclick = () => { zoomBy(1.4); if (follow) centreOnChair(); };
  if ($("zoom-out")) $("zoom-out").onclick = () => { zoomBy(1 / 1.4); if (follow) centreOnChair(); };
  if ($("fit")) $("fit").onclick = () => fitMap();
  if ($("follow")) $("follow").onclick = () => { setFollow(!follow); if (follow) { moved = true; centreOnChair(); } };
}

function endGesture() {
  if (gesture) clearTimeout(gesture.timer);
  gesture = null;
}

function pinchOf() {
  const [a, b] = [...pointers.values()];
  return { dist: Math.hypot(a[0] - b[0], a[1] - b[1]), mx: (a[0] + b[0]) / 2, my: (a[1] + b[1]) / 2 };
}

function path(points, color, width, dash = []) {
  if (!points || points.length < 2) return 0;
  ctx.beginPath(); ctx.setLineDash(dash); ctx.strokeStyle = color; ctx.lineWidth = width;
  points.forEach((p, i) => { const [x, y] = Array.isArray(p) ? toPx(p[0], p[1]) : toPx(p.x, p.y); i ? ctx.lineTo(x, y) : ctx.moveTo(x, y); });
  ctx.stroke(); ctx.setLineDash([]);
  return 1;
}

// The global plan from the chair onwards: from the plan's point nearest the chair (searched
// along the plan, so a path doubling back is not cut short), the chair's own position first.
function remainingPath(points, pose) {
  if (!points || points.length < 2) return [];
  let best = 0, bestD = Infinity;
  for (let i = 0; i < points.length - 1; i++) {
    const [ax, ay] = points[i], [bx, by] = points[i + 1];
    const dx = bx - ax, dy = by - ay, l2 = dx * dx + dy * dy;
    const t = l2 > 0 ? Math.max(0, Math.min(1, ((pose.x - ax) * dx + (pose.y - ay) * dy) / l2)) : 0;
    const d = Math.hypot(ax + t * dx - pose.x, ay + t * dy - pose.y);
    if (d < bestD) { bestD = d; best = i + 1; }
  }
  return [[pose.x, pose.y], ...points.slice(best)];
}

// An arrow from (x, y) along `theta` (map), `len` px long, in canvas px.
function arrow(x, y, theta, len, color, width = 3) {
  const [px, py] = toPx(x, y);
  ctx.save(); ctx.translate(px, py); ctx.rotate(-theta);
  ctx.strokeStyle = color; ctx.fillStyle = color; ctx.lineWidth = width;
  ctx.beginPath(); ctx.moveTo(0, 0); ctx.lineTo(len - 6, 0); ctx.stroke();
  ctx.beginPath(); ctx.moveTo(len, 0); ctx.lineTo(len - 10, -6); ctx.lineTo(len - 10, 6); ctx.closePath(); ctx.fill();
  ctx.restore();
}

// What the chair tracks (`state/tracks`): a person as an amber disk of their size with an
// arrow to where they will be in a second; anything else that is tracked (it has not been
// seen to walk) as a grey ring. Returns how many people were drawn.
function drawTracks(tracks, d) {
  if (!Array.isArray(tracks?.tracks)) return 0;
  let people = 0;
  for (const t of tracks.tracks) {
    const [px, py] = toPx(t.x, t.y);
    const r = Math.max(5 * d, t.radius_m * view.scale);
    ctx.beginPath(); ctx.arc(px, py, r, 0, 2 * Math.PI);
    if (t.person) {
      ctx.fillStyle = "rgba(217, 119, 6, 0.45)"; ctx.fill();
      ctx.strokeStyle = "#b45309"; ctx.lineWidth = 2 * d; ctx.stroke();
      const speed = Math.hypot(t.vx, t.vy);
      if (speed > 0.1) arrow(t.x, t.y, Math.atan2(t.vy, t.vx), r + speed * view.scale, "#b45309", 3 * d);
      people += 1;
    } else {
      ctx.strokeStyle = "#64748b"; ctx.lineWidth = 2 * d; ctx.stroke();
    }
  }
  return people;
}

// The named destinations: a pin at each; on the rider's map a button above it (a tap sends
// it as the goal; below it when that would cover the one beside it, and kept on the map),
// elsewhere a label drawn above it.
function drawPlaces(places, d) {
  const layer = placeLayer();
  let drawn = 0;
  const above = []; // the labels placed above their pins so far: [left, right] in CSS px
  const shown = places.filter((p) => p && typeof p.name === "string" && p.pose)
    .map((p) => ({ p, at: toPx(p.pose.x, p.pose.y) })).sort((a, b) => a.at[0] - b.at[0]);
  for (const { p, at: [px, py] } of shown) {
    const inside = px >= 0 && py >= 0 && px <= canvas.width && py <= canvas.height;
    ctx.fillStyle = "#7c3aed"; ctx.strokeStyle = "#fff"; ctx.lineWidth = 2 * d;
    ctx.beginPath(); ctx.arc(px, py, 6 * d, 0, 2 * Math.PI); ctx.fill(); ctx.stroke();
    drawn++;
    if (layer) {
      const b = placeButton(layer, p.name);
      b.hidden = !inside;
      if (!inside) continue;
      const w = b.offsetWidth, W = canvas.width / d;
      const left = Math.max(2, Math.min(W - w - 2, px / d - w / 2));
      const clash = above.some(([l, r]) => left < r + 4 && left + w > l - 4);
      if (!clash) above.push([left, left + w]);
      b.style.transform = `translate(${left}px, ${py / d}px) translateY(${clash ? "10px" : "calc(-100% - 10px)"})`;
    } else if (inside) {
      ctx.font = `bold ${14 * d}px system-ui, sans-serif`;
      const w = ctx.measureText(p.name).width;
      ctx.fillStyle = "#3b0764"; ctx.fillRect(px - w / 2 - 4 * d, py - 30 * d, w + 8 * d, 20 * d);
      ctx.fillStyle = "#fff"; ctx.textAlign = "center"; ctx.textBaseline = "middle";
      ctx.fillText(p.name, px, py - 20 * d);
      ctx.textAlign = "start"; ctx.textBaseline = "alphabetic";
    }
  }
  if (layer) for (const b of layer.children) if (!places.some((p) => p?.name === b.dataset.place)) b.remove();
  return drawn;
}

function placeLayer() {
  if (!onPlace) return null;
  let layer = $("places");
  if (!layer) {
    layer = document.createElement("div");
    layer.id = "places"; layer.className = "places";
    canvas.after(layer);
  }
  return layer;
}

function placeButton(layer, name) {
  let b = [...layer.children].find((c) => c.dataset.place === name);
  if (!b) {
    b = document.createElement("button");
    b.type = "button"; b.className = "place"; b.dataset.place = name; b.textContent = name;
    b.setAttribute("aria-label", `Go to ${name} (map marker)`);
    b.tabIndex = -1; // the same destinations are buttons in the panel, in the tab order
    b.onclick = () => onPlace && onPlace(name);
    layer.append(b);
  }
  return b;
}

function drawChair(s, d) {
  const { x, y, theta } = s.pose;
  const [len, wid] = Array.isArray(s.footprint_m) && s.footprint_m.length === 2 ? s.footprint_m : FOOTPRINT;
  const [cx, cy] = toPx(x, y);
  const L = len * view.scale, W = wid * view.scale;
  ctx.save(); ctx.translate(cx, cy); ctx.rotate(-theta);
  // Too small to see when zoomed out: a ring around it, to find it.
  if (L < 18 * d) {
    ctx.strokeStyle = "#0369a1"; ctx.lineWidth = 3 * d;
    ctx.beginPath(); ctx.arc(0, 0, 14 * d, 0, 2 * Math.PI); ctx.stroke();
  }
  ctx.fillStyle = s.estop ? "#facc15" : "#0ea5e9"; ctx.strokeStyle = "#0f172a"; ctx.lineWidth = Math.max(1, 2 * d);
  ctx.fillRect(-L / 2, -W / 2, L, W);
  ctx.strokeRect(-L / 2, -W / 2, L, W);
  // The heading: a wedge on its front half.
  ctx.fillStyle = "#0f172a";
  ctx.beginPath(); ctx.moveTo(L / 2, 0); ctx.lineTo(0, -W / 2.5); ctx.lineTo(0, W / 2.5); ctx.closePath(); ctx.fill();
  ctx.restore();
  arrow(x, y, theta, Math.max(L * 0.9, 22 * d), "#0f172a", 2 * d);
}

// Each animation frame, but drawn only when something drawn changed, and at most every
// FRAME_MS: the page's main thread also streams the rider's stick, which must not wait on a
// busy canvas. A frame that fails (a malformed sample) does not stop the next.
const FRAME_MS = 40;
let lastKey = null, lastAt = -Infinity;
function draw(now) {
  requestAnimationFrame(draw);
  try {
    resize();
    if (state.gridImage && fittedTo !== state.gridImage && !moved) fitMap();
    if (follow) centreOnChair();
    if (now - lastAt < FRAME_MS) return;
    const g = gesture;
    const key = [state.status, state.scan, state.global, state.local, state.tracks, state.gridImage, state.gridImage?.version, state.trail.length,
      view.scale, view.x0, view.y0, size[0], size[1], g ? `${g.mode}${g.held}${g.ex},${g.ey}` : ""];
    if (lastKey && key.every((k, i) => k === lastKey[i])) return;
    lastKey = key; lastAt = now;
    drawFrame();
  } catch (err) { console.error(err); }
}

function drawFrame() {
  const d = devicePixelRatio;
  ctx.clearRect(0, 0, canvas.width, canvas.height);
  const g = state.grid, s = state.status;
  if (g && state.gridImage) {
    const [left, top] = toPx(g.ox, g.oy + g.h * g.res);
    state.drawn.tiles = drawMapImage(ctx, state.gridImage, left, top, g.res * view.scale);
  }
  let paths = 0;
  const goal = s?.goal?.state === "active" ? s.goal : null;
  paths += path(state.trail, "#64748b", 2 * d);
  if (state.global) {
    // The plan: the whole of it thin, what is left of it (from the chair on) bold.
    paths += path(state.global.points, goal ? "#93c5fd" : "#2563eb", (goal ? 2 : 3) * d);
    const rest = goal && s ? remainingPath(state.global.points, s.pose) : [];
    if (rest.length >= 2) { path(rest, "#ffffff", 9 * d); path(rest, "#1d4ed8", 5 * d); }
    state.drawn.remaining = rest.length;
  } else state.drawn.remaining = 0;
  if (state.local) {
    paths += path(state.local.user, "#ea580c", 3 * d, [6 * d, 4 * d]);     // the rider's predicted path
    paths += path(state.local.global, "#16a34a", 3 * d, [2 * d, 4 * d]);   // the plan's reference
    paths += path(state.local.reference, "#9333ea", 3 * d);                 // the blended reference
    paths += path(state.local.predicted, "#dc2626", 2 * d);                 // the MPC's prediction
  }
  state.drawn.paths = paths;
  state.drawn.places = drawPlaces(Array.isArray(s?.places) ? s.places : [], d);
  if (goal?.target) {
    // The goal: a ring where it is and an arrow the way the chair will face there.
    const [gx, gy] = toPx(goal.target.x, goal.target.y);
    ctx.strokeStyle = "#15803d"; ctx.lineWidth = 4 * d;
    ctx.beginPath(); ctx.arc(gx, gy, 11 * d, 0, 2 * Math.PI); ctx.stroke();
    arrow(goal.target.x, goal.target.y, goal.target.theta ?? 0, 30 * d, "#15803d", 3 * d);
    state.drawn.goal = true;
  } else state.drawn.goal = false;
  if (s) {
    const { x, y, theta } = s.pose;
    if (Array.isArray(state.scan?.ranges)) {
      ctx.fillStyle = "#dc2626";
      state.scan.ranges.forEach((r, i) => {
        if (r == null || r > 30) return;
        const a = theta + state.scan.angle_min + i * state.scan.angle_increment;
        const [px, py] = toPx(x + r * Math.cos(a), y + r * Math.sin(a));
        ctx.fillRect(px - 1.5 * d, py - 1.5 * d, 3 * d, 3 * d);
      });
      // What only the camera sees (below the LiDAR), and where the floor ends: their own
      // colours, as the caregiver's legend says; in base_link, placed by the pose.
      const [c, sn] = [Math.cos(theta), Math.sin(theta)];
      for (const [list, colour] of [[state.scan.camera, "#7c3aed"], [state.scan.drops, "#c2410c"]]) {
        if (!Array.isArray(list)) continue;
        ctx.fillStyle = colour;
        for (const [bx, by] of list) {
          const [px, py] = toPx(x + c * bx - sn * by, y + sn * bx + c * by);
          ctx.fillRect(px - 2 * d, py - 2 * d, 4 * d, 4 * d);
        }
      }
    }
    state.drawn.people = drawTracks(state.tracks, d);
    drawChair(s, d);
    state.drawn.chair = true;
  }
  // The press under way: a ring once held (drag now for a heading), the heading dragged.
  if (gesture && (gesture.held || gesture.mode === "aim")) {
    const px = gesture.x * d, py = gesture.y * d;
    ctx.strokeStyle = "#b45309"; ctx.lineWidth = 3 * d;
    ctx.beginPath(); ctx.arc(px, py, 16 * d, 0, 2 * Math.PI); ctx.stroke();
    if (gesture.mode === "aim") {
      ctx.beginPath(); ctx.moveTo(px, py); ctx.lineTo(gesture.ex * d, gesture.ey * d); ctx.stroke();
    }
  }
}

/** Draws the map on every animation frame from now on. */
export function startDrawing() {
  setupGestures();
  requestAnimationFrame(draw);
}
