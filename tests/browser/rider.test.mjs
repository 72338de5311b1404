// The rider's page in real headless Chromium (Debian's chromium package), against a
// `conav sim` run fast (--speed 4, or CONAV_SIM_SPEED). The page is the rider's input device:
// it streams the stick at 20 Hz, at rest included, in every mode, so shared driving follows
// the plan hands-off to `end` with no collision; hidden, it stops streaming and the robot's
// watchdog stops the chair within a second; a gamepad is streamed instead while connected,
// and its disconnect stops the stream. The robot's waiting reason is shown in its words.
// Switch scanning picks a mode and `end` with keys alone; "stop" typed in the voice box
// engages the E-STOP. On a phone upright the E-STOP and the joystick are in view without
// scrolling, over a map at least a third of the screen. The map fits, zooms, pans without
// sending a goal, follows the chair, and a destination's marker sends it.
// The tests share one sim, so each starts from a state it sets and closes its pages.
// Screenshots go to target/browser-artifacts/.

import { test, before, after } from "node:test";
import assert from "node:assert/strict";
import { join } from "node:path";
import { artifacts, launchBrowser, startSim, stopSim } from "./support.mjs";

const SPEED = process.env.CONAV_SIM_SPEED || "4";

let sim, browser;
const urls = {};

before(async () => {
  sim = await startSim(["--listen", "tcp/127.0.0.1:0", "--http", "127.0.0.1:0", "--chair", "web", "--speed", SPEED]);
  Object.assign(urls, sim.urls);
  browser = await launchBrowser();
});

after(async () => {
  if (browser) await browser.close();
  await stopSim(sim);
});

// Waits for `fn` in the page; on a timeout, says what the chair's status was then (a
// starved machine shows here as a joystick timeout or a goal held, not as a bare timeout).
async function until(page, fn, arg, timeout = 15000) {
  try {
    return await page.waitForFunction(fn, arg, { timeout, polling: 50 });
  } catch (e) {
    const known = await page.evaluate(() => {
      const s = window.conav?.status;
      return JSON.stringify(s && { mode: s.mode, goal: s.goal, command: s.command, safety: s.safety,
        joystick_timeout: s.joystick_timeout, hint: document.getElementById("hint")?.textContent });
    }).catch(() => "(the page did not answer)");
    throw new Error(`${e.message}; the status then: ${known}`);
  }
}

// Every command the page sends, kept in `window.sent` with the page's clock (`at`, ms): an
// init script that wraps the page's WebSocket before any of the app's modules run.
function recordCommands() {
  window.sent = [];
  const send = WebSocket.prototype.send;
  WebSocket.prototype.send = function (data) {
    const f = typeof data === "string" ? JSON.parse(data) : null;
    if (f?.type === "cmd") window.sent.push({ ...f, at: performance.now() });
    return send.call(this, data);
  };
}

// A gamepad the test plugs in and out: `window.fakePad` is what navigator.getGamepads() lists.
function fakeGamepad() {
  window.fakePad = null;
  navigator.getGamepads = () => [window.fakePad];
}

// Releasing the E-STOP takes two presses: Release E-STOP…, then the confirm it shows.
async function release(page) {
  await page.click("#estop-release");
  await page.click("#estop-confirm");
  await until(page, () => window.conav.status.estop === false);
}

// A rider page on a chair in a known state: E-STOP released, no goal under way, manual.
async function freshRider({ viewport = { width: 1280, height: 800 }, init = [], ...opts } = {}) {
  const page = await browser.newPage({ viewport, ...opts });
  for (const f of init) await page.addInitScript(f);
  await page.goto(urls.rider);
  await until(page, () => window.conav.status != null && window.conav.connected && window.conav.gridImage, undefined, 30000);
  if (await page.evaluate(() => window.conav.status.estop)) await release(page);
  if (await page.evaluate(() => window.conav.status.goal?.state === "active")) {
    await page.click("#cancel");
    await until(page, () => window.conav.status.goal?.state !== "active");
  }
  await page.click('[data-mode="manual"]');
  await until(page, () => window.conav.status.mode === "manual");
  return page;
}

// Runs `fn` with a fresh rider page, closed afterwards whatever happens.
async function withRider(opts, fn) {
  const page = await freshRider(opts);
  try { return await fn(page); } finally { await page.close(); }
}

// A destination's pose, from the status's `places`.
const placeOf = (page, name) => page.evaluate((n) => window.conav.status.places?.find((p) => p.name === n)?.pose, name);

// The chair at least `m` metres from `name`: driven toward `other` by the test (through the
// page's socket, not its controls) when it is nearer.
async function awayFrom(page, name, other, m) {
  const p = await placeOf(page, name);
  assert.ok(p, `no place ${name} in the status`);
  const far = (p) => page.evaluate(([p, m]) => Math.hypot(window.conav.status.pose.x - p.x, window.conav.status.pose.y - p.y) >= m, [p, m]);
  if (await far([p, m])) return;
  // Shared, the page streaming the resting stick: the plan drives (autonomous would hold the
  // chair for a Resume after any gap in the stream, which a loaded test machine can cause).
  await page.evaluate((o) => import("/static/socket.js").then((s) => { s.send("cmd/mode", { mode: "shared" }); s.send("cmd/goal", { destination: o }); }), other);
  await until(page, ([p, m]) => Math.hypot(window.conav.status.pose.x - p.x, window.conav.status.pose.y - p.y) >= m, [p, m], 60000);
  await page.click("#cancel");
  await page.click('[data-mode="manual"]');
  await until(page, () => window.conav.status.mode === "manual" && window.conav.status.goal?.state !== "active");
}

const inside = (b, w, h) => b && b.x >= 0 && b.y >= 0 && b.x + b.width <= w && b.y + b.height <= h;

// The element at the middle of `sel`'s box is `sel` itself (or inside it): nothing covers it.
const uncovered = (page, sel) => page.evaluate((sel) => {
  const e = document.querySelector(sel), r = e.getBoundingClientRect();
  const hit = document.elementFromPoint(r.left + r.width / 2, r.top + r.height / 2);
  return e === hit || e.contains(hit);
}, sel);

test("phone upright: the E-STOP and the joystick in view without scrolling, the map a third of the screen", async () => {
  await withRider({ viewport: { width: 390, height: 844 }, deviceScaleFactor: 2, isMobile: true, hasTouch: true }, async (phone) => {
    await until(phone, () => window.conav.drawn.chair);
    for (const sel of ["#estop", "#joy"]) {
      const b = await phone.locator(sel).boundingBox();
      assert.ok(inside(b, 390, 844), `${sel} not fully in view: ${JSON.stringify(b)}`);
      assert.ok(await uncovered(phone, sel), `${sel} is covered`);
    }
    const map = await phone.locator("#map").boundingBox();
    assert.ok(map.height >= 844 / 3, `the map is ${map.height} px high`);
    assert.ok(inside(map, 390, 844), `the map is not in view: ${JSON.stringify(map)}`);
    const scroll = await phone.evaluate(() => ({ y: scrollY, h: document.documentElement.scrollHeight, w: document.documentElement.scrollWidth }));
    assert.equal(scroll.y, 0);
    assert.ok(scroll.h <= 844 && scroll.w <= 390, `the page scrolls: ${JSON.stringify(scroll)}`);
    // The E-STOP and the joystick are apart, and big enough for a weak hand.
    const [e, j] = [await phone.locator("#estop").boundingBox(), await phone.locator("#joy").boundingBox()];
    assert.ok(j.x + j.width <= e.x || e.x + e.width <= j.x, "the E-STOP and the joystick overlap");
    assert.ok(e.width >= 96 && j.width >= 120, `too small: E-STOP ${e.width}, joystick ${j.width}`);
    await phone.screenshot({ path: join(artifacts, "rider-phone.png") });
  });
  await withRider({ viewport: { width: 1280, height: 800 } }, async (tablet) => {
    await until(tablet, () => window.conav.drawn.chair);
    for (const sel of ["#estop", "#joy", "#map", "#dests", "#hint"]) {
      assert.ok(inside(await tablet.locator(sel).boundingBox(), 1280, 800), `${sel} not in view on the tablet`);
    }
    for (const sel of ["#estop", "#joy"]) assert.ok(await uncovered(tablet, sel), `${sel} is covered`);
    await tablet.screenshot({ path: join(artifacts, "rider-tablet.png") });
  });
});

test("shared, `end`, no touch at all: the streamed resting stick lets the plan drive the chair there, with no collision", async () => {
  await withRider({ init: [recordCommands] }, async (rider) => {
    const t0 = await rider.evaluate(() => window.conav.status.stamp);
    await awayFrom(rider, "end", "start", 15);
    await rider.click('[data-mode="shared"]');
    await until(rider, () => window.conav.status.mode === "shared");
    const start = await rider.evaluate(() => ({ n: window.sent.length, at: performance.now(), stamp: window.conav.status.stamp }));
    await rider.click('[data-destination="end"]');
    await until(rider, () => window.conav.status.goal?.destination === "end" && window.conav.status.goal.state === "active");
    // Under way, and the goal line gives a time while it moves.
    await until(rider, () => window.conav.status.command.v > 0.2, undefined, 30000);
    await until(rider, () => /^end: [\d.]+ m, ETA (about \d+ s|—)$/.test(document.getElementById("goal").textContent));
    await until(rider, () => window.conav.status.goal?.destination === "end" && window.conav.status.goal.state !== "active", undefined, 240000);
    const end = await rider.evaluate(() => ({ status: window.conav.status, at: performance.now(), goal: document.getElementById("goal").textContent }));
    assert.equal(end.status.goal.state, "reached", JSON.stringify(end.status.goal));
    assert.equal(end.goal, "end: reached");
    const events = await rider.evaluate((t) => window.conav.events.filter((e) => e.stamp != null && e.stamp >= t), t0);
    const collisions = events.filter((e) => e.kind === "collision");
    assert.deepEqual(collisions, [], "collisions on the way");
    // Hands-off: every sample streamed was the stick at rest, about 20 a second.
    const joy = await rider.evaluate((n) => window.sent.slice(n).filter((f) => f.topic === "cmd/joy"), start.n);
    assert.ok(joy.every((f) => f.payload.forward === 0 && f.payload.turn === 0), "the stick was not at rest");
    const rate = joy.length / ((end.at - start.at) / 1000);
    assert.ok(rate > 10 && rate < 26, `streamed at ${rate.toFixed(1)} Hz`); // 20 Hz, less on a starved machine
    const timeouts = events.filter((e) => e.kind === "joystick_timeout").length;
    console.log(`# reached end in ${(end.status.stamp - start.stamp).toFixed(1)} s simulated, ${((end.at - start.at) / 1000).toFixed(1)} s wall; ${joy.length} samples at ${rate.toFixed(1)} Hz; ${timeouts} joystick timeouts`);
    await rider.click('[data-mode="manual"]');
  });
});

test("a hidden page stops streaming, and the chair stops within a second; shown again, it streams again", async () => {
  await withRider({ init: [recordCommands] }, async (rider) => {
    await awayFrom(rider, "start", "end", 6);
    await rider.click('[data-mode="shared"]');
    await until(rider, () => window.conav.status.mode === "shared");
    await rider.click('[data-destination="start"]');
    await until(rider, () => window.conav.status.goal?.state === "active" && window.conav.status.command.v > 0.2, undefined, 30000);
    assert.equal(await rider.evaluate(() => window.conav.stream.on), true);
    const hidden = await rider.evaluate(() => {
      const at = { stamp: window.conav.status.stamp, n: window.sent.length };
      // Every status as it arrives, so that the first one stopped is known exactly, however
      // late this test's polling comes round on a loaded machine.
      let status = window.conav.status;
      window.statuses = [];
      Object.defineProperty(window.conav, "status", {
        configurable: true, enumerable: true, get: () => status,
        set: (s) => { status = s; window.statuses.push({ stamp: s.stamp, v: s.command.v }); },
      });
      Object.defineProperty(document, "visibilityState", { value: "hidden", configurable: true });
      Object.defineProperty(document, "hidden", { value: true, configurable: true });
      document.dispatchEvent(new Event("visibilitychange"));
      return at;
    });
    // Stopped: the command the robot sends the drive falls to zero within a second of
    // simulated time (the status stamps), the watchdog's 0.5 s included.
    await until(rider, (t) => window.conav.status.stamp > t && Math.abs(window.conav.status.command.v) < 0.01, hidden.stamp, 10000);
    const stopped = await rider.evaluate((t) => window.statuses.find((s) => s.stamp > t && Math.abs(s.v) < 0.01), hidden.stamp);
    console.log(`# stopped ${(stopped.stamp - hidden.stamp).toFixed(2)} s after the page hid`);
    assert.ok(stopped.stamp - hidden.stamp <= 1.0, `stopped ${(stopped.stamp - hidden.stamp).toFixed(2)} s after the page hid`);
    // Not a sample since, and the page and the robot say why.
    await rider.waitForTimeout(300);
    const after = await rider.evaluate((n) => window.sent.slice(n).filter((f) => f.topic === "cmd/joy").length, hidden.n);
    assert.equal(after, 0, "cmd/joy streamed while hidden");
    assert.equal(await rider.evaluate(() => window.conav.stream.on), false);
    assert.match(await rider.textContent("#stream"), /not sent: the page is hidden/);
    await until(rider, () => window.conav.status.waiting === "waiting for the rider's joystick"
      && document.getElementById("hint").textContent === "waiting for the rider's joystick");
    assert.match(await rider.textContent("#goal"), /^start: [\d.]+ m, ETA —$/);
    // The caregiver's view of the chair says the same.
    const care = await browser.newPage({ viewport: { width: 1280, height: 800 } });
    await care.goto(urls.caregiver);
    await until(care, () => document.getElementById("hint").textContent === "waiting for the rider's joystick");
    await care.close();
    // Held still while hidden.
    const held = await rider.evaluate(() => new Promise((r) => { const vs = []; const t = setInterval(() => vs.push(window.conav.status.command.v), 50); setTimeout(() => { clearInterval(t); r(vs); }, 600); }));
    assert.ok(held.every((v) => Math.abs(v) < 0.01), `moved while hidden: ${held}`);

    // Shown again: the stream and the plan's driving go on.
    const n = await rider.evaluate(() => {
      Object.defineProperty(document, "visibilityState", { value: "visible", configurable: true });
      Object.defineProperty(document, "hidden", { value: false, configurable: true });
      document.dispatchEvent(new Event("visibilitychange"));
      return window.sent.length;
    });
    await until(rider, (n) => window.sent.slice(n).filter((f) => f.topic === "cmd/joy").length >= 5, n);
    await until(rider, () => window.conav.status.command.v > 0.1 && !window.conav.status.waiting, undefined, 20000);
    await rider.click("#cancel");
    await rider.click('[data-mode="manual"]');
  });
});

test("switch access with keys alone: scanning picks Shared, then `end`, and the chair goes there", async () => {
  await withRider({ init: [recordCommands] }, async (rider) => {
    await awayFrom(rider, "end", "start", 3);
    // No mouse from here on: Tab to Switch access and the dwell, keys to set them.
    await rider.evaluate(() => document.activeElement?.blur());
    for (let i = 0; i < 40 && await rider.evaluate(() => document.activeElement?.id) !== "scan-dwell"; i++) await rider.keyboard.press("Tab");
    assert.equal(await rider.evaluate(() => document.activeElement?.id), "scan-dwell", "the dwell not reached with Tab");
    // A dwell of 2 s: the switch has time to choose even on a loaded machine.
    await rider.keyboard.press("Control+A");
    await rider.keyboard.type("2");
    await rider.keyboard.press("Shift+Tab"); // back to the switch count, then the toggle
    await rider.keyboard.press("Shift+Tab");
    assert.equal(await rider.evaluate(() => document.activeElement?.id), "scan-toggle");
    assert.equal(await rider.evaluate(() => window.conav.switches.dwell), 2);
    await rider.keyboard.press("Enter"); // off: Enter presses the focused button as ever
    assert.equal(await rider.getAttribute("#scan-toggle", "aria-pressed"), "true");

    // The highlight moves by itself, one item a dwell; the switch (Space) chooses.
    const first = await rider.evaluate(() => document.querySelector(".scan-hl")?.id);
    assert.equal(first, "estop", "scanning does not start at the E-STOP");
    await until(rider, () => document.querySelector(".scan-hl")?.dataset.mode === "shared", undefined, 40000);
    await rider.keyboard.press("Space");
    await until(rider, () => window.conav.status.mode === "shared");
    // Space went to scanning, not to the focused toggle.
    assert.equal(await rider.getAttribute("#scan-toggle", "aria-pressed"), "true");
    assert.equal(await rider.evaluate(() => document.querySelectorAll(".scan-hl").length), 1);
    await until(rider, () => document.querySelector(".scan-hl")?.dataset.destination === "end", undefined, 40000);
    await rider.keyboard.press("Space");
    await until(rider, () => window.conav.status.goal?.destination === "end" && window.conav.status.goal.state === "active");
    // The chair goes there: half a metre nearer to `end` (the plan may first turn the chair
    // round, backing as it turns, which on a loaded machine took longer than the wait for
    // a forward speed did).
    const from = await rider.evaluate(() => window.conav.status.goal.remaining_m);
    await until(rider, (m) => window.conav.status.goal?.state === "active"
      && window.conav.status.goal.remaining_m < m - 0.5, from, 45000);
    const goals = await rider.evaluate(() => window.sent.filter((f) => f.topic === "cmd/goal").map((f) => f.payload));
    assert.deepEqual(goals.at(-1), { destination: "end" });
    await rider.screenshot({ path: join(artifacts, "rider-scanning.png") });

    // Two switches: Space moves the highlight (it stays put by itself), Enter chooses.
    await rider.keyboard.press("Escape");
    assert.equal(await rider.getAttribute("#scan-toggle", "aria-pressed"), "false");
    await rider.keyboard.press("Tab"); // the switch count
    assert.equal(await rider.evaluate(() => document.activeElement?.id), "scan-switches");
    await rider.keyboard.press("ArrowDown");
    assert.equal(await rider.evaluate(() => window.conav.switches.switches), 2);
    await rider.keyboard.press("Shift+Tab");
    await rider.keyboard.press("Space"); // off: Space presses the focused button as ever
    assert.equal(await rider.getAttribute("#scan-toggle", "aria-pressed"), "true");
    await rider.waitForTimeout(1500);
    assert.equal(await rider.evaluate(() => document.querySelector(".scan-hl")?.id), "estop", "the highlight moved by itself");
    for (let i = 0; i < 20 && await rider.evaluate(() => document.querySelector(".scan-hl")?.id) !== "cancel"; i++) {
      await rider.keyboard.press("Space");
      await rider.waitForTimeout(300); // past the debounce
    }
    assert.equal(await rider.evaluate(() => document.querySelector(".scan-hl")?.id), "cancel");
    const before = await rider.evaluate(() => window.sent.length);
    await rider.keyboard.press("Enter");
    // (The chair may have reached `end` by now: the cancel is sent all the same.)
    await until(rider, (n) => window.sent.slice(n).some((f) => f.topic === "cmd/goal" && f.payload.cancel === true), before);
    await until(rider, () => window.conav.status.goal?.state !== "active");
    await rider.keyboard.press("Escape");
    assert.equal(await rider.evaluate(() => document.querySelectorAll(".scan-hl").length), 0);
  });
});

test("\"stop\" typed in the voice box engages the E-STOP; unknown words are answered, never guessed", async () => {
  await withRider({ init: [recordCommands] }, async (rider) => {
    const n = await rider.evaluate(() => window.sent.length);
    await rider.focus("#voice-text");
    await rider.keyboard.type("go to the moon");
    await rider.keyboard.press("Enter");
    await until(rider, () => document.getElementById("voice-reply").textContent.startsWith("There is no destination called"));
    assert.match(await rider.textContent("#voice-reply"), /^There is no destination called "moon"; destinations: .*\bend\b/);
    assert.deepEqual(await rider.evaluate((n) => window.sent.slice(n).filter((f) => f.topic !== "cmd/joy"), n), [], "sent a command for an unknown destination");

    await rider.fill("#voice-text", "");
    await rider.keyboard.type("Stop");
    await rider.keyboard.press("Enter");
    await until(rider, () => window.conav.status.estop === true);
    assert.match(await rider.textContent("#voice-reply"), /E-STOP engaged/);
    assert.equal(await rider.getAttribute("#estop", "aria-pressed"), "true");
    await until(rider, () => document.getElementById("hint").textContent === "e-stop engaged");
    // Released with the two-step release, leaving the shared sim as it was.
    await release(rider);
    await until(rider, () => window.conav.status.estop === false);
  });
});

test("the stick is streamed at 20 Hz in every mode; a gamepad instead while connected; its disconnect stops the stream", async () => {
  await withRider({ init: [recordCommands, fakeGamepad] }, async (rider) => {
    const rate = () => rider.evaluate(() => new Promise((r) => {
      const n = window.sent.length, t0 = performance.now();
      setTimeout(() => {
        const joy = window.sent.slice(n).filter((f) => f.topic === "cmd/joy");
        r({ hz: joy.length / ((performance.now() - t0) / 1000), joy: joy.map((f) => f.payload) });
      }, 1000);
    }));
    for (const mode of ["manual", "shared", "autonomous"]) {
      await rider.click(`[data-mode="${mode}"]`);
      await until(rider, (m) => window.conav.status.mode === m, mode);
      const { hz, joy } = await rate();
      assert.ok(hz > 10 && hz < 26, `${mode}: ${hz.toFixed(1)} Hz`); // 20 Hz, less on a starved machine
      assert.ok(joy.every((p) => p.forward === 0 && p.turn === 0), `${mode}: not at rest`);
    }
    // (Autonomous: the robot ignores the stick, so the pad moves nothing.)
    await rider.evaluate(() => { window.fakePad = { connected: true, axes: [-0.5, -0.6], buttons: [] }; });
    await until(rider, () => window.conav.stream.source === "gamepad");
    const { joy } = await rate();
    // The rate is checked above; here that what streams is the pad (a few frames suffice on
    // a machine starved by a build beside the tests).
    assert.ok(joy.length >= 5 && joy.every((p) => p.forward === 0.6 && p.turn === 0.5),
      `not the pad: ${joy.length} frames, ${JSON.stringify(joy.slice(0, 3))}`);
    assert.match(await rider.textContent("#stream"), /gamepad/);
    await rider.evaluate(() => { window.fakePad = null; });
    await until(rider, () => !window.conav.stream.on);
    const gone = await rate();
    assert.equal(gone.joy.length, 0, "streamed after the gamepad went");
    assert.match(await rider.textContent("#stream"), /gamepad was disconnected/);
    // A touch on the on-screen stick streams it again.
    await rider.locator("#joy").click();
    await until(rider, () => window.conav.stream.on && window.conav.stream.source === "screen");
    await rider.click('[data-mode="manual"]');
    await until(rider, () => window.conav.status.mode === "manual");
  });
});

test("the map: fits on load, zooms, pans without a goal, follows the chair; a marker sends its destination", async () => {
  await withRider({ init: [recordCommands] }, async (rider) => {
    await until(rider, () => window.conav.drawn.chair && window.conav.drawn.places >= 3);
    const view = () => rider.evaluate(() => import("/static/mapview.js").then((m) => m.mapView()));
    const bounds = await rider.evaluate(() => import("/static/mapview.js").then((m) => {
      const g = window.conav.grid, b = window.conav.gridImage.bounds, c = document.getElementById("map");
      const [x0, y0] = m.toPx(g.ox + b.minX * g.res, g.oy + b.minY * g.res);
      const [x1, y1] = m.toPx(g.ox + (b.maxX + 1) * g.res, g.oy + (b.maxY + 1) * g.res);
      return { x0, y0, x1, y1, w: c.width, h: c.height };
    }));
    // The whole known map is on the canvas.
    assert.ok(bounds.x0 >= -1 && bounds.x1 <= bounds.w + 1 && bounds.y1 >= -1 && bounds.y0 <= bounds.h + 1, JSON.stringify(bounds));
    const v0 = await view();
    await rider.click("#zoom-in");
    assert.ok((await view()).scale > v0.scale * 1.2, "+ did not zoom in");
    await rider.click("#zoom-out");
    await rider.click("#zoom-out");
    assert.ok((await view()).scale < v0.scale, "− did not zoom out");
    await rider.click("#fit");
    assert.ok(Math.abs((await view()).scale - v0.scale) < 1e-6, "Fit did not fit again");

    // A drag pans the map and sends nothing.
    await rider.evaluate(() => { window.sent = []; });
    const box = await rider.locator("#map").boundingBox();
    const [mx, my] = [box.x + box.width / 2, box.y + box.height * 0.6];
    await rider.mouse.move(mx, my);
    await rider.mouse.down();
    await rider.mouse.move(mx + 120, my + 40, { steps: 6 });
    await rider.mouse.up();
    const v1 = await view();
    assert.ok(Math.abs((v1.x0 - v0.x0) * v1.scale + 120 * (await rider.evaluate(() => devicePixelRatio))) < 2, `panned ${JSON.stringify([v0, v1])}`);
    await rider.waitForTimeout(200);
    assert.deepEqual(await rider.evaluate(() => window.sent.filter((f) => f.topic !== "cmd/joy")), [], "a pan sent a command");
    // The wheel zooms about the pointer.
    await rider.mouse.move(mx, my);
    await rider.mouse.wheel(0, -300);
    await until(rider, (s) => import("/static/mapview.js").then((m) => m.mapView().scale > s), v1.scale);

    // Follow the chair: pressed, the chair in the middle; a pan lets it go.
    await rider.click("#follow");
    assert.equal(await rider.getAttribute("#follow", "aria-pressed"), "true");
    const centred = await rider.evaluate(() => import("/static/mapview.js").then((m) => new Promise((r) => requestAnimationFrame(() => {
      const c = document.getElementById("map"), p = window.conav.status.pose, [x, y] = m.toPx(p.x, p.y);
      r(Math.hypot(x - c.width / 2, y - c.height / 2) / devicePixelRatio);
    }))));
    assert.ok(centred < 30, `the chair ${centred} px from the middle`);
    await rider.mouse.move(mx, my);
    await rider.mouse.down();
    await rider.mouse.move(mx - 60, my, { steps: 4 });
    await rider.mouse.up();
    assert.equal(await rider.getAttribute("#follow", "aria-pressed"), "false");

    // A tap on a marker: its destination as the goal. Fit first, so all are in view.
    await rider.click("#fit");
    await rider.evaluate(() => { window.sent = []; });
    await rider.click('.place[data-place="training"]');
    await until(rider, () => window.sent.some((f) => f.topic === "cmd/goal"));
    assert.deepEqual(await rider.evaluate(() => window.sent.filter((f) => f.topic === "cmd/goal").map((f) => f.payload)), [{ destination: "training" }]);
    await until(rider, () => window.conav.status.goal?.destination === "training" && window.conav.drawn.goal);
    await rider.screenshot({ path: join(artifacts, "rider-map.png") });

    // A tap on the map: a goal there, facing the chair's way; press, hold still, then drag:
    // facing the drag (up the screen is north, +y).
    const onScreen = async (x, y) => {
      const [px, py] = await rider.evaluate(([x, y]) => import("/static/mapview.js")
        .then((m) => m.toPx(x, y).map((v) => v / devicePixelRatio)), [x, y]);
      return [box.x + px, box.y + py];
    };
    await rider.evaluate(() => { window.sent = []; });
    const [sx, sy] = await onScreen(10, 0.2);
    await rider.mouse.click(sx, sy);
    await until(rider, () => window.sent.some((f) => f.topic === "cmd/goal"));
    let pose = await rider.evaluate(() => window.sent.find((f) => f.topic === "cmd/goal").payload.pose);
    const heading = await rider.evaluate(() => window.conav.status.pose.theta);
    assert.ok(pose && Math.hypot(pose.x - 10, pose.y - 0.2) < 0.15 && Math.abs(pose.theta - heading) < 0.05, `tapped ${JSON.stringify(pose)}`);
    await rider.evaluate(() => { window.sent = []; });
    await rider.mouse.move(sx, sy);
    await rider.mouse.down();
    await rider.waitForTimeout(800);
    await rider.mouse.move(sx, sy - 60, { steps: 5 });
    await rider.mouse.up();
    await until(rider, () => window.sent.some((f) => f.topic === "cmd/goal"));
    pose = await rider.evaluate(() => window.sent.find((f) => f.topic === "cmd/goal").payload.pose);
    assert.ok(pose && Math.hypot(pose.x - 10, pose.y - 0.2) < 0.15 && Math.abs(pose.theta - Math.PI / 2) < 0.1, `held and dragged ${JSON.stringify(pose)}`);
    await rider.click("#cancel");
    await until(rider, () => window.conav.status.goal?.state === "cancelled");
  });
});
