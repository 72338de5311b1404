// The web UI in real headless Chromium (Debian's chromium package), against `conav sim`.
// The app's ES modules are served, the event vocabulary generated from the protocol crate.
// Rider: the chair is drawn; picking `end` reaches the robot; dragging the joystick drives
// it and the page says the rider holds the stick; E-STOP engages, and pressing it again
// never releases: only Release E-STOP… and its confirm do; after a release in autonomous the
// chair stays stopped until Resume. Caregiver: the trajectories are drawn, the rider's share
// is the robot's, there are no drive controls (only the E-STOP and its release), and an
// E-STOP shows in the alert list under its label. Set position: a chair the robot reports
// lost is warned of in plain words, and the rider sets it back on the map (press where it
// is, drag the way it faces); the caregiver may too, by keyboard and a tap, and Escape
// cancels; a viewer may not. The position line gives the map fit. The tests share one
// `conav sim`, so each starts from a state it sets (and leaves the chair placed where it
// is). Screenshots of the views go to target/browser-artifacts/.

import { test, before, after } from "node:test";
import assert from "node:assert/strict";
import { join } from "node:path";
import { artifacts, launchBrowser, startSim, stopSim } from "./support.mjs";

let sim, browser;
const urls = {};

before(async () => {
  sim = await startSim(["--listen", "tcp/127.0.0.1:0", "--http", "127.0.0.1:0", "--chair", "web"], 20000);
  Object.assign(urls, sim.urls);
  browser = await launchBrowser();
});

after(async () => {
  if (browser) await browser.close();
  await stopSim(sim);
});

const until = (page, fn, arg, timeout = 10000) => page.waitForFunction(fn, arg, { timeout, polling: 50 });

// Releasing the E-STOP takes two presses: Release E-STOP…, then the confirm it shows.
async function release(page) {
  await page.click("#estop-release");
  await page.click("#estop-confirm");
  await until(page, () => window.conav.status.estop === false);
}

// Every command the page sends, kept in `window.sent`: an init script (`addInitScript`) that
// wraps the page's WebSocket before any of the app's modules run. The rider's stick, which
// the page streams at 20 Hz all the while (cmd/joy), is left out.
function recordCommands() {
  window.sent = [];
  const send = WebSocket.prototype.send;
  WebSocket.prototype.send = function (data) {
    const f = typeof data === "string" ? JSON.parse(data) : null;
    if (f?.type === "cmd" && f.topic !== "cmd/joy") window.sent.push(f);
    return send.call(this, data);
  };
}

// A rider page on a chair in a known state: E-STOP released, no goal under way, manual.
// `init`, if given, is run in the page before its own scripts (recordCommands).
async function freshRider(init) {
  const rider = await browser.newPage({ viewport: { width: 1024, height: 768 } });
  if (init) await rider.addInitScript(init);
  await rider.goto(urls.rider);
  await until(rider, () => window.conav.status != null && window.conav.connected);
  if (await rider.evaluate(() => window.conav.status.estop)) await release(rider);
  if (await rider.evaluate(() => window.conav.status.goal?.state === "active")) {
    await rider.click("#cancel");
    await until(rider, () => window.conav.status.goal?.state !== "active");
  }
  await rider.click('[data-mode="manual"]');
  await until(rider, () => window.conav.status.mode === "manual");
  return rider;
}

test("a wrong token gets 401", async () => {
  const res = await fetch(urls.rider.replace(/token=\w+/, "token=wrong"));
  assert.equal(res.status, 401);
});

const MODULES = ["app.js", "socket.js", "codec.js", "state.js", "mapview.js", "mapimage.js", "controls.js", "alerts.js", "vocabulary.js"];

test("the app's modules are served as JavaScript, the event vocabulary from the protocol", async () => {
  const rider = new URL(urls.rider);
  const token = rider.searchParams.get("token");
  for (const name of MODULES) {
    const res = await fetch(`${rider.origin}/static/${name}?token=${token}`);
    assert.equal(res.status, 200, name);
    assert.match(res.headers.get("content-type") ?? "", /^text\/javascript\b/, name);
    await res.arrayBuffer();
  }
  assert.equal((await fetch(`${rider.origin}/static/nothing.js?token=${token}`)).status, 404);

  const page = await browser.newPage();
  await page.goto(urls.viewer);
  const kinds = await page.evaluate(() => import("/static/vocabulary.js").then((m) => Object.keys(m.EVENT_KINDS)));
  for (const k of ["no_progress", "goal_failed", "command_rejected", "mode_refused", "localisation_lost", "relocalised"]) {
    assert.ok(kinds.includes(k), `vocabulary.js lacks ${k}: ${kinds}`);
  }
  await page.close();
});

test("rider and caregiver views in a real browser", async () => {
  const rider = await browser.newPage({ viewport: { width: 1024, height: 768 } });
  await rider.goto(urls.rider);
  await until(rider, () => window.conav.drawn.chair && window.conav.gridImage);
  assert.equal(await rider.textContent("#conn"), "connected");

  // Pick the `end` destination: the robot's status reports the goal back.
  await rider.click('[data-destination="end"]');
  await until(rider, () => window.conav.status?.goal?.destination === "end" && window.conav.status.goal.state === "active");

  // Shared mode, then drag the on-screen joystick forward: cmd/joy arrives (the rider's
  // share η rises on the robot) and the chair moves.
  await rider.click('[data-mode="shared"]');
  await until(rider, () => window.conav.status?.mode === "shared");
  const pad = await rider.locator("#joy").boundingBox();
  const [cx, cy] = [pad.x + pad.width / 2, pad.y + pad.height / 2];
  await rider.mouse.move(cx, cy);
  await rider.mouse.down();
  await rider.mouse.move(cx, cy - pad.height * 0.4, { steps: 5 });
  await until(rider, () => window.conav.status && window.conav.status.eta > 0.3 && !window.conav.status.joystick_timeout);
  // The robot names this page's socket (from the bridge's hello) as the stick's holder.
  assert.match(await rider.evaluate(() => window.conav.source ?? ""), /\S/, "no source from the hello frame");
  await until(rider, () => document.getElementById("holder").textContent === "you");
  const x0 = await rider.evaluate(() => window.conav.status.pose.x);

  // The caregiver sees the shared controller's paths, and cannot drive.
  const care = await browser.newPage({ viewport: { width: 1024, height: 768 } });
  await care.goto(urls.caregiver);
  await until(care, () => window.conav.drawn.chair && window.conav.local?.user?.length > 0 && window.conav.drawn.paths >= 4);
  assert.equal(await care.locator("#joy").count(), 0);
  assert.equal(await care.locator("[data-mode]").count(), 0);
  assert.equal(await care.locator("[data-destination]").count(), 0);
  assert.equal(await care.locator("#estop").count(), 1);
  assert.equal(await care.locator("#estop-release").count(), 1);
  assert.equal(await care.locator("#estop-confirm").count(), 1);
  assert.equal(await care.locator("#resume").count(), 0);
  assert.equal(await care.locator("#holder").count(), 0);
  // "Rider control" is the robot's own figure, not one the page works out.
  await until(care, () => typeof window.conav.status?.rider_share === "number"
    && document.getElementById("control").textContent === `${Math.round(100 * window.conav.status.rider_share)} %`);
  await care.screenshot({ path: join(artifacts, "caregiver.png") });

  await until(rider, (x) => window.conav.status.pose.x > x + 0.05, x0);
  await rider.mouse.up();

  // E-STOP: engaged on the robot, and plain to see.
  await rider.click("#estop");
  await until(rider, () => window.conav.status?.estop === true);
  assert.equal(await rider.getAttribute("#estop", "aria-pressed"), "true");
  await rider.screenshot({ path: join(artifacts, "rider.png") });
  await until(care, () => window.conav.status?.estop === true);
});

test("the caregiver reads an E-STOP under its label from vocabulary.js", async () => {
  const rider = await browser.newPage({ viewport: { width: 1024, height: 768 } });
  const care = await browser.newPage({ viewport: { width: 1024, height: 768 } });
  await rider.goto(urls.rider);
  await care.goto(urls.caregiver);
  await until(rider, () => window.conav.status != null);
  await until(care, () => window.conav.status != null);
  const label = await care.evaluate(() => import("/static/vocabulary.js").then((m) => m.EVENT_KINDS.estop.label));
  assert.equal(label, "emergency stop");
  // The test before may have left the E-STOP engaged: start from released.
  if (await rider.evaluate(() => window.conav.status.estop)) await release(rider);
  await until(care, () => window.conav.status.estop === false);

  // The bridge replays recent events to a new page, so look only at the alerts after now.
  // Every event is one item of #alerts, the newest first.
  const seen = await care.evaluate(() => window.conav.events.length);
  await rider.click("#estop");
  await until(rider, () => window.conav.status.estop === true);
  await until(care, ([n, label]) => [...document.querySelectorAll("#alerts li")]
    .slice(0, window.conav.events.length - n)
    .some((li) => li.textContent.includes(`· ${label}: `)), [seen, label]);
  await care.screenshot({ path: join(artifacts, "caregiver-alerts.png") });

  // The caregiver may release it too, with the same two presses.
  await release(care);
  await until(rider, () => window.conav.status.estop === false);
  await rider.close();
  await care.close();
});

test("the E-STOP button never releases", async () => {
  const rider = await freshRider();
  assert.equal(await rider.isVisible("#estop-release"), false, "Release E-STOP… shown while not engaged");
  await rider.click("#estop");
  await until(rider, () => window.conav.status.estop === true);
  // Pressed again (it pulses while engaged, which Playwright takes for "not stable"), and
  // whatever the page last heard, it only ever asks to engage.
  await rider.click("#estop", { force: true });
  await rider.click("#estop", { force: true });
  await rider.waitForTimeout(1000);
  assert.equal(await rider.evaluate(() => window.conav.status.estop), true, "a press of the E-STOP released it");
  assert.equal(await rider.getAttribute("#estop", "aria-pressed"), "true");
  assert.equal(await rider.textContent("#estop"), "E-STOP ON");

  // The confirm is shown only after Release E-STOP…, and for 5 s.
  assert.equal(await rider.isVisible("#estop-confirm"), false);
  await rider.click("#estop-release");
  assert.equal(await rider.isVisible("#estop-confirm"), true);
  const t0 = Date.now();
  await until(rider, () => document.getElementById("estop-confirm").hidden, undefined, 7000);
  assert.ok(Date.now() - t0 > 4000, `the confirm hid after ${Date.now() - t0} ms`);
  assert.equal(await rider.evaluate(() => window.conav.status.estop), true);
  // Both are buttons, big enough to press with little strength.
  await rider.click("#estop-release");
  for (const id of ["#estop-release", "#estop-confirm"]) {
    assert.equal(await rider.locator(id).evaluate((e) => e.tagName), "BUTTON", id);
    assert.ok((await rider.locator(id).boundingBox()).height >= 48, `${id} under 48 px`);
  }
  await rider.click("#estop-confirm");
  await until(rider, () => window.conav.status.estop === false);
  assert.equal(await rider.isVisible("#estop-release"), false);
  assert.equal(await rider.isVisible("#estop-confirm"), false);
  await rider.close();
});

test("after a release in autonomous the chair stays stopped until Resume", async () => {
  const rider = await freshRider();
  await rider.waitForTimeout(2500); // the robot learns the gyro bias at rest (2 s, simulated)
  await rider.click('[data-mode="autonomous"]');
  await until(rider, () => window.conav.status.mode === "autonomous");
  await rider.click('[data-destination="end"]');
  await until(rider, () => window.conav.status.command.v > 0.2, undefined, 15000);

  await rider.click("#estop");
  await until(rider, () => window.conav.status.estop === true);
  await release(rider);
  await until(rider, () => window.conav.status.estop === false && window.conav.status.awaiting_resume === true);
  // The robot's own words for why it waits (state/status `waiting`).
  await until(rider, () => document.getElementById("hint").textContent === "stopped: press Resume to go on");
  // Held stopped: no plan-driven motion without a Resume.
  // Sampled for 1.5 s (a loaded machine fires fewer of the 50 ms timers: the span counts).
  const [span, vs] = await rider.evaluate(() => new Promise((resolve) => {
    const vs = [];
    const t0 = performance.now();
    const t = setInterval(() => vs.push(window.conav.status.command.v), 50);
    setTimeout(() => { clearInterval(t); resolve([performance.now() - t0, vs]); }, 1500);
  }));
  assert.ok(span >= 1400 && vs.length >= 5, `sampled ${vs.length} times over ${span} ms`);
  assert.ok(vs.every((v) => Math.abs(v) < 0.01), `moved before Resume: ${vs}`);

  await rider.click("#resume");
  await until(rider, () => window.conav.status.command.v > 0.1, undefined, 10000);
  assert.equal(await rider.isVisible("#resume"), false);
  await rider.click("#cancel");
  await rider.click('[data-mode="manual"]');
  await until(rider, () => window.conav.status.mode === "manual");
  await rider.close();
});

// Where a point of the map (metres) is on the screen, in the page's view of the moment.
async function onScreen(page, x, y) {
  const box = await page.locator("#map").boundingBox();
  const [px, py] = await page.evaluate(([x, y]) => import("/static/mapview.js")
    .then((m) => m.toPx(x, y).map((v) => v / devicePixelRatio)), [x, y]);
  return [box.x + px, box.y + py];
}

const angleBetween = (a, b) => Math.abs(Math.atan2(Math.sin(a - b), Math.cos(a - b)));

test("a lost chair is set back on its map by the rider: press where it is, drag the way it faces", async () => {
  const rider = await freshRider(recordCommands);
  await until(rider, () => window.conav.gridImage && window.conav.pose && !window.conav.pose.lost
    && Math.abs(window.conav.status.command.v) < 0.01);
  const truth = await rider.evaluate(() => window.conav.pose.pose);
  // Told it faces a quarter turn off, the scan no longer fits the map: the robot says the
  // chair is lost, and the page says so in plain words, Set position standing out.
  await rider.evaluate((p) => import("/static/socket.js").then((m) => m.send("cmd/initial_pose", { pose: p })),
    { ...truth, theta: truth.theta + Math.PI / 2 });
  await until(rider, () => window.conav.pose.lost === true && !document.getElementById("lost").hidden);
  assert.equal(await rider.textContent("#lost"), "Position lost — the chair has stopped. Set its position on the map.");
  assert.equal(await rider.textContent("#position"), "lost");
  assert.ok(await rider.locator("#setpos").evaluate((b) => b.classList.contains("urgent")), "Set position not highlighted");
  await rider.screenshot({ path: join(artifacts, "rider-lost.png") });

  // Armed, a press where the chair really is and a drag the way it really faces: one
  // cmd/initial_pose there (and no goal), and the toggle is off again.
  const seen = await rider.evaluate(() => window.conav.events.length);
  // Every text the alert line shows from here on: it holds the latest event only, and on a
  // loaded machine the next one (a re-plan, say) may replace it between two looks.
  await rider.evaluate(() => {
    window.alertTexts = [];
    const line = document.getElementById("alert");
    new MutationObserver(() => window.alertTexts.push(line.textContent))
      .observe(line, { childList: true, characterData: true, subtree: true });
  });
  await rider.click("#setpos");
  assert.equal(await rider.getAttribute("#setpos", "aria-pressed"), "true");
  await rider.evaluate(() => { window.sent = []; });
  const [sx, sy] = await onScreen(rider, truth.x, truth.y);
  await rider.mouse.move(sx, sy);
  await rider.mouse.down();
  await rider.mouse.move(sx + 80 * Math.cos(truth.theta), sy - 80 * Math.sin(truth.theta), { steps: 5 });
  await rider.mouse.up();
  await until(rider, () => window.sent.length > 0);
  const sent = await rider.evaluate(() => window.sent);
  assert.deepEqual(sent.map((f) => f.topic), ["cmd/initial_pose"]);
  const { x, y, theta } = sent[0].payload.pose;
  assert.ok([x, y, theta].every(Number.isFinite), `not finite: ${JSON.stringify(sent[0])}`);
  assert.ok(Math.hypot(x - truth.x, y - truth.y) < 0.1, `set at (${x}, ${y}), pressed at (${truth.x}, ${truth.y})`);
  assert.ok(angleBetween(theta, truth.theta) < 0.1, `set facing ${theta}, dragged along ${truth.theta}`);
  assert.equal(sent[0].chair, await rider.evaluate(() => window.conav.chair));
  assert.equal(await rider.getAttribute("#setpos", "aria-pressed"), "false");

  // The robot answers with `relocalised`: "position set" beside the button, the event in the
  // alert line under its label, and the chair on the map again where it was set.
  const label = await rider.evaluate(() => import("/static/vocabulary.js").then((m) => m.EVENT_KINDS.relocalised.label));
  await until(rider, () => document.getElementById("setpos-note").textContent === "position set", undefined, 5000);
  await until(rider, ([n, label]) => window.conav.events.slice(n).some((e) => e.kind === "relocalised")
    && window.alertTexts.some((t) => t.startsWith(`${label}: position set to`)), [seen, label]);
  await until(rider, ([x, y, theta]) => {
    const p = window.conav.pose;
    const turn = Math.abs(Math.atan2(Math.sin(p.pose.theta - theta), Math.cos(p.pose.theta - theta)));
    return !p.lost && Math.hypot(p.pose.x - x, p.pose.y - y) < 0.2 && turn < 0.15;
  }, [x, y, theta], 20000);
  await until(rider, () => document.getElementById("lost").hidden
    && !document.getElementById("setpos").classList.contains("urgent"));
  assert.match(await rider.textContent("#position"), /^on the map \(\d+ %\)$/);
  await rider.close();
});

test("the caregiver may set the position too, by keyboard and a tap, and Escape cancels; a viewer may not", async () => {
  const viewer = await browser.newPage();
  await viewer.goto(urls.viewer);
  await until(viewer, () => window.conav.pose != null);
  assert.equal(await viewer.locator("#setpos, #setpos-note").count(), 0, "a viewer may set the position");
  await viewer.close();

  const care = await browser.newPage({ viewport: { width: 1024, height: 768 } });
  await care.addInitScript(recordCommands);
  await care.goto(urls.caregiver);
  await until(care, () => window.conav.gridImage && window.conav.status && window.conav.pose && window.conav.connected);
  // Set position is reached with Tab alone, armed with Enter, and Escape disarms it.
  for (let i = 0; i < 30 && await care.evaluate(() => document.activeElement?.id) !== "setpos"; i++) {
    await care.keyboard.press("Tab");
  }
  assert.equal(await care.evaluate(() => document.activeElement?.id), "setpos", "Set position not reached with Tab");
  await care.keyboard.press("Enter");
  assert.equal(await care.getAttribute("#setpos", "aria-pressed"), "true");
  assert.match(await care.textContent("#setpos-note"), /Escape cancels/);
  await care.keyboard.press("Escape");
  assert.equal(await care.getAttribute("#setpos", "aria-pressed"), "false");
  // Disarmed, a tap on the caregiver's map sends nothing: no position, and no goal either.
  const { x, y, theta } = await care.evaluate(() => window.conav.status.pose);
  const [sx, sy] = await onScreen(care, x, y);
  await care.mouse.click(sx, sy);
  await care.waitForTimeout(300);
  assert.deepEqual(await care.evaluate(() => window.sent), []);

  // Armed, a plain tap where the chair is sets it there, keeping the heading it has.
  await care.click("#setpos");
  await care.mouse.click(sx, sy);
  await until(care, () => window.sent.length > 0);
  const sent = await care.evaluate(() => window.sent);
  assert.deepEqual(sent.map((f) => f.topic), ["cmd/initial_pose"]);
  const p = sent[0].payload.pose;
  assert.ok(Math.hypot(p.x - x, p.y - y) < 0.1 && angleBetween(p.theta, theta) < 0.05, `set at ${JSON.stringify(p)}`);
  await until(care, () => document.getElementById("setpos-note").textContent === "position set", undefined, 5000);
  assert.equal(await care.getAttribute("#setpos", "aria-pressed"), "false");
  await care.close();
});

test("the position line gives the share of the scan on the map", async () => {
  for (const role of ["rider", "caregiver"]) {
    const page = await browser.newPage();
    await page.goto(urls[role]);
    await until(page, () => typeof window.conav.pose?.map_fit === "number" && !window.conav.pose.lost
      && document.getElementById("position").textContent === `on the map (${Math.round(100 * window.conav.pose.map_fit)} %)`);
    assert.match(await page.textContent("#position"), /^on the map \(\d+ %\)$/, role);
    assert.equal(await page.isVisible("#lost"), false, `${role}: lost shown while on the map`);
    await page.close();
  }
});

test("the page notices a lost link within a second", async () => {
  const page = await browser.newPage();
  await page.goto(urls.viewer);
  await until(page, () => window.conav.connected);
  assert.equal(await page.locator("#estop").count(), 0, "a viewer has no E-STOP");
  assert.equal(await page.locator("#estop-release, #estop-confirm, #resume").count(), 0, "a viewer releases nothing");
  sim.proc.kill("SIGSTOP"); // the server freezes: no close frame, just silence
  const t0 = Date.now();
  await until(page, () => !window.conav.connected, undefined, 3000);
  sim.proc.kill("SIGCONT");
  assert.ok(Date.now() - t0 <= 1500, `noticed after ${Date.now() - t0} ms`);
  await until(page, () => window.conav.connected, undefined, 5000);
});
