// The map canvas: fitting the view to the map (at least 12 m across, following the chair),
// turning a decoded grid into an image, and drawing every animation frame the map, the trail,
// the global and local paths, the scan and the chair. `toPx` and `toWorld` convert between
// map metres and canvas pixels for the current view; `onMapPose` turns a tap or drag on the
// map into a pose there (the rider's goal, and Set position, both use it).

import { state } from "./state.js";

export const canvas = document.getElementById("map");
const ctx = canvas.getContext("2d");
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

/** Map metres to canvas pixels. */
export const toPx = (x, y) => [(x - view.x0) * view.scale, (view.y0 - y) * view.scale];
/** Canvas pixels to map metres. */
export const toWorld = (px, py) => [px / view.scale + view.x0, view.y0 - py / view.scale];

/**
 * Calls `fn({ x, y, theta })` (map metres, radians) for each tap or drag on the map: the
 * press gives the point, a drag of more than 30 cm from it the heading; a plain tap keeps the
 * chair's current heading. Both ends are read in the view at the release, so a view that
 * follows the chair cannot put them in two different frames.
 */
export function onMapPose(fn) {
  let press = null;
  canvas.addEventListener("pointerdown", (e) => {
    // Captured, so a drag that ends off the map (or over a button on it) still ends here.
    canvas.setPointerCapture(e.pointerId);
    press = { x: e.offsetX, y: e.offsetY };
  });
  canvas.addEventListener("pointercancel", () => { press = null; });
  canvas.addEventListener("pointerup", (e) => {
    if (!press) return;
    const [x, y] = toWorld(press.x * devicePixelRatio, press.y * devicePixelRatio);
    const [x2, y2] = toWorld(e.offsetX * devicePixelRatio, e.offsetY * devicePixelRatio);
    press = null;
    const dragged = Math.hypot(x2 - x, y2 - y) > 0.3;
    const theta = dragged ? Math.atan2(y2 - y, x2 - x) : (state.status ? state.status.pose.theta : 0);
    fn({ x, y, theta });
  });
}

/** A decoded grid (codec.js) as an offscreen canvas, one pixel a cell, north up. */
export function gridImage({ w, h, cells }) {
  const img = new ImageData(w, h);
  for (let y = 0; y < h; y++) for (let x = 0; x < w; x++) {
    const c = cells[y * w + x], i = ((h - 1 - y) * w + x) * 4; // row 0 is the bottom
    const v = c === 255 ? 160 : c >= 50 ? 30 : 245;
    img.data[i] = img.data[i + 1] = img.data[i + 2] = v; img.data[i + 3] = 255;
  }
  const off = document.createElement("canvas");
  off.width = w; off.height = h;
  off.getContext("2d").putImageData(img, 0, 0);
  return off;
}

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

/** Draws the map on every animation frame from now on. */
export function startDrawing() {
  requestAnimationFrame(draw);
}
