// The caregiver's camera view: the RGB-D camera's depth image in false colour beside the map
// (red near, through yellow and green, to blue far; black where the camera has no depth). The
// bridge sends depth only to a page that asks for it, so the images flow only while the view
// is open: the button asks for them (socket.js's options) and stops them again.

import { setOptions } from "./socket.js";
import { decodeDepth } from "./codec.js";

const $ = (id) => document.getElementById(id);
// The colour scale's ends (m): nearer is red, farther blue.
const NEAR_M = 0.3, FAR_M = 6.0;
let shown = false;
let lastStamp = null;
// For the tests and for people poking at the page: depth frames received and drawn.
const seen = { received: 0, drawn: 0 };
window.conavDepth = seen;

/** Wires the view's button; does nothing on pages without the view. */
export function setupDepth() {
  const button = $("depth-toggle");
  if (!button) return;
  button.onclick = () => {
    shown = !shown;
    button.setAttribute("aria-pressed", String(shown));
    button.textContent = shown ? "Hide the camera's depth" : "Show the camera's depth";
    $("depth").hidden = !shown;
    $("depth-summary").textContent = shown ? "Waiting for the camera…" : "Camera view off.";
    setOptions({ depth: shown });
  };
}

/** One channel of a hue (0 red … 240 blue) at full saturation, half lightness. */
function hueChannel(h, n) {
  const k = (n + h / 30) % 12;
  return 255 * (0.5 - 0.5 * Math.max(-1, Math.min(k - 3, 9 - k, 1)));
}

/** Draws one `sensor/depth` sample (the frame `buf`, its body at `offset`) if the view is open. */
export function depthFrame(buf, offset) {
  seen.received++;
  if (!shown) return;
  const img = decodeDepth(buf, offset);
  const canvas = $("depth");
  if (!img || !canvas) return;
  if (canvas.width !== img.w || canvas.height !== img.h) {
    canvas.width = img.w;
    canvas.height = img.h;
  }
  const ctx = canvas.getContext("2d");
  const out = ctx.createImageData(img.w, img.h);
  let valid = 0, nearest = Infinity;
  for (let i = 0; i < img.mm.length; i++) {
    const d = img.mm[i] / 1000;
    const o = 4 * i;
    out.data[o + 3] = 255;
    if (d <= 0) continue; // black: no depth
    valid++;
    if (d < nearest) nearest = d;
    const t = Math.max(0, Math.min(1, (d - NEAR_M) / (FAR_M - NEAR_M)));
    const h = 240 * t;
    out.data[o] = hueChannel(h, 0);
    out.data[o + 1] = hueChannel(h, 8);
    out.data[o + 2] = hueChannel(h, 4);
  }
  ctx.putImageData(out, 0, 0);
  seen.drawn++;
  lastStamp = img.stamp;
  const share = Math.round((100 * valid) / img.mm.length);
  const near = Number.isFinite(nearest) ? `, nearest ${nearest.toFixed(2)} m` : "";
  $("depth-summary").textContent = `Depth at ${lastStamp.toFixed(1)} s: ${img.w} × ${img.h}, ${share} % of pixels with depth${near}.`;
}
