// Frame times of the caregiver's map at building scale, in headless Chromium: a 5 M-cell
// floor plan (125 m × 100 m at 5 cm) imported as the chair's map, the page opened, the map
// dragged and wheel-zoomed as a person would for 240 frames. Prints the time from the page's
// load to the map drawn, the frame intervals while panning and zooming (median, p95, max),
// and one draw of the map by tiles against one draw of it as a single image, at the fitted
// view and zoomed in 8 times; a screenshot of the page goes to target/browser-artifacts/.
// A measurement, not a test: `node tests/browser/bench-map.mjs` after
// `cargo build --release` (CONAV_BIN names another binary).

import { spawnSync } from "node:child_process";
import { mkdtempSync, rmSync, writeFileSync } from "node:fs";
import { tmpdir } from "node:os";
import { join } from "node:path";
import { artifacts, bin, launchBrowser, startSim, stopSim } from "./support.mjs";

const RES = 0.05, W = 2500, H = 2000; // 125 m × 100 m

// Corridors 2.4 m wide every 12 m each way, rooms of 6 m with 1.2 m doors, as
// `conav_robot::planning::floors::building` draws them.
function wall(x, y) {
  const at = (v, p) => v % p < 0.15;
  const corridor = (v) => v % 12 >= 0.15 && v % 12 < 2.55;
  if (x < 0.15 || y < 0.15 || x > W * RES - 0.15 || y > H * RES - 0.15) return true;
  const room = (at(x, 6) && !(y % 12 >= 2.55 && y % 12 < 3.75)) || (at(y, 6) && !(x % 12 >= 2.55 && x % 12 < 3.75));
  return !(corridor(x) || corridor(y)) && (room || (at(x - 2.55, 12) && !(y % 6 >= 3 && y % 6 < 4.2)));
}

const dir = mkdtempSync(join(tmpdir(), "conav-bench-map-"));
const px = Buffer.alloc(W * H, 254);
for (let cy = 0; cy < H; cy++) for (let cx = 0; cx < W; cx++) {
  if (wall(cx * RES, cy * RES)) px[(H - 1 - cy) * W + cx] = 0; // the image's top row is the map's last
}
writeFileSync(join(dir, "plan.pgm"), Buffer.concat([Buffer.from(`P5\n${W} ${H}\n255\n`), px]));
const yaml = join(dir, "plan.yaml"), places = join(dir, "places.toml"), db = join(dir, "plan.db");
writeFileSync(yaml, "image: plan.pgm\nresolution: 0.05\norigin: [0.0, 0.0, 0.0]\nnegate: 0\noccupied_thresh: 0.65\nfree_thresh: 0.196\n");
writeFileSync(places, '[[destination]]\nname = "start"\npose = { x = 1.35, y = 1.35, theta = 0.0 }\n');
const imported = spawnSync(bin, ["map", "import", yaml, "--out", db, "--destinations", places], { encoding: "utf8" });
if (imported.status !== 0) throw new Error(imported.stderr);

const sim = await startSim(["--world", yaml, "--destinations", places, "--map", db, "--listen", "tcp/127.0.0.1:0"], 120000);
const browser = await launchBrowser();
try {
  const page = await browser.newPage({ viewport: { width: 1280, height: 800 } });
  let mapBytes = 0; // the compressed map frames' size as they came over the socket
  page.on("websocket", (ws) => ws.on("framereceived", ({ payload }) => {
    if (typeof payload !== "string" && payload[0] === 2) mapBytes = Math.max(mapBytes, payload.length);
  }));
  const opened = Date.now();
  await page.goto(sim.urls.caregiver);
  await page.waitForFunction(() => window.conav?.gridImage && window.conav.drawn?.tiles > 0, undefined, { timeout: 120000 });
  const drawnAfter = Date.now() - opened;
  await page.screenshot({ path: join(artifacts, "bench-map.png") });
  // Frame intervals while a person drags the map about and wheels in and out.
  await page.evaluate(() => {
    window.frames_ = [];
    const tick = (t) => { window.frames_.push(t); if (window.frames_.length < 400) requestAnimationFrame(tick); };
    requestAnimationFrame(tick);
  });
  const box = await page.locator("#map").boundingBox();
  const [cx, cy] = [box.x + box.width / 2, box.y + box.height / 2];
  await page.mouse.move(cx, cy);
  for (let k = 0; k < 240; k++) {
    if (k % 60 < 30) {
      if (k % 60 === 0) await page.mouse.down();
      await page.mouse.move(cx + 200 * Math.sin(k / 10), cy + 120 * Math.cos(k / 10));
      if (k % 60 === 29) await page.mouse.up();
    } else {
      await page.mouse.wheel(0, k % 120 < 90 ? -60 : 60);
    }
  }
  const frames = await page.evaluate(() => window.frames_.slice(1).map((t, i) => t - window.frames_[i]));
  frames.sort((a, b) => a - b);
  const q = (p) => frames[Math.min(frames.length - 1, Math.floor(p * frames.length))];
  // One draw by tiles and one of the same map as a single image, at the view's scale.
  const draw = await page.evaluate(async () => {
    const { drawMapImage } = await import("/static/mapimage.js");
    const { mapView, toPx } = await import("/static/mapview.js");
    const g = window.conav.grid, image = window.conav.gridImage, v = mapView();
    const c = document.createElement("canvas");
    c.width = 1280; c.height = 800;
    const ctx = c.getContext("2d");
    const [left, top] = toPx(g.ox, g.oy + g.h * g.res);
    const whole = document.createElement("canvas");
    whole.width = g.w; whole.height = g.h;
    for (const t of image.tiles) whole.getContext("2d").drawImage(t.canvas, t.x, g.h - t.y - t.h);
    const time = (f) => { const t0 = performance.now(); for (let i = 0; i < 50; i++) f(); ctx.getImageData(0, 0, 1, 1); return (performance.now() - t0) / 50; };
    // At the fitted view (the whole map in sight) and zoomed in 8 times about the middle.
    return [1, 8].map((zoom) => {
      const px = g.res * v.scale * zoom;
      const l = 640 - (640 - left) * zoom, t = 400 - (400 - top) * zoom;
      return {
        scale: v.scale * zoom,
        tiles: time(() => drawMapImage(ctx, image, l, t, px)),
        drawn: drawMapImage(ctx, image, l, t, px),
        single: time(() => { ctx.imageSmoothingEnabled = false; ctx.drawImage(whole, l, t, g.w * px, g.h * px); }),
        count: image.tiles.length,
      };
    });
  });
  console.log(`map ${W} x ${H} cells (${(W * H / 1e6).toFixed(1)} M): ${(mapBytes / 1e3).toFixed(0)} kB over the socket, drawn ${drawnAfter} ms after the page opened`);
  console.log(`frame intervals over ${frames.length} frames of dragging and zooming: median ${q(0.5).toFixed(1)} ms, p95 ${q(0.95).toFixed(1)} ms, max ${frames[frames.length - 1].toFixed(1)} ms`);
  for (const d of draw) {
    console.log(`one draw at ${d.scale.toFixed(1)} px/m: ${d.tiles.toFixed(2)} ms by tiles (${d.drawn} of ${d.count} in view), ${d.single.toFixed(2)} ms as one image`);
  }
} finally {
  await browser.close();
  await stopSim(sim);
  rmSync(dir, { recursive: true, force: true });
}
