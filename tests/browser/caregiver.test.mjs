// The caregiver's side in real headless Chromium (Debian's chromium package), against
// `conav sim`. The overview: two simulated chairs on one Zenoh network (the second a
// headless `conav sim` connected to the first's endpoint, which serves the UI) each get a
// card; both driving autonomously to `end`, the E-STOP on chair b's card stops b alone
// (only one command goes, to b), b's card comes first with the alarm, and a drives on; a
// viewer's overview has no E-STOP, and a rider may not open it. The session log: a chair
// driven to `training` has its trip in the table, and the CSV the page links to gives the
// distance and the time the page itself saw (the pose path and the status stamps from the
// goal under way to reached) within 5 %. The live plots have data after a few seconds.
// Who rides: the caregiver names a rider and resets the blend learned for them; nothing of
// the panel shows around the E-STOP.
// Every sim is started by the test that needs it and stopped after; screenshots go to
// target/browser-artifacts/.

import { test, after } from "node:test";
import assert from "node:assert/strict";
import { join } from "node:path";
import { mkdtempSync, readFileSync, writeFileSync } from "node:fs";
import { tmpdir } from "node:os";
import { artifacts, launchBrowser, startSim as start, stopSim } from "./support.mjs";

// Every sim started here, stopped at the end whatever happened.
const sims = new Set();
function startSim(args) {
  const started = start(args);
  started.then((sim) => { sims.add(sim); sim.proc.on("exit", () => sims.delete(sim)); }, () => {});
  return started;
}
let browserPromise = null;

const browser = () => (browserPromise ??= launchBrowser(["--autoplay-policy=no-user-gesture-required"]));

after(async () => {
  if (browserPromise) await (await browserPromise).close();
  for (const sim of sims) await stopSim(sim);
});

// Waits for `fn` in the page; on a timeout, says what was awaited and what the page knew.
async function until(page, fn, arg, timeout = 10000) {
  try {
    return await page.waitForFunction(fn, arg, { timeout, polling: 50 });
  } catch (e) {
    const known = await page.evaluate(() => JSON.stringify(window.conavOverview
      ? [...window.conavOverview.cards.values()].map((c) => ({ chair: c.id, alarm: c.alarm, last: c.last, status: c.status && {
        stamp: c.status.stamp, mode: c.status.mode, estop: c.status.estop, v: c.status.command.v, goal: c.status.goal?.state, waiting: c.status.waiting } }))
      : window.conav?.status)).catch(() => "?");
    throw new Error(`${e.message}\n  awaiting: ${fn.toString().replace(/\s+/g, " ")}\n  page: ${known}`);
  }
}
const overviewUrl = (url) => url.replace(/\/(caregiver|viewer|rider)\?/, "/overview?");

// Every command the page sends, kept in `window.sent` (an init script, before the page's own).
function recordCommands() {
  window.sent = [];
  const send = WebSocket.prototype.send;
  WebSocket.prototype.send = function (data) {
    const f = typeof data === "string" ? JSON.parse(data) : null;
    if (f?.type === "cmd") window.sent.push(f);
    return send.call(this, data);
  };
}

// Sends rider commands to any chair from `page` (of the UI's origin) on a socket of its own
// with the rider's token, as a rider device would: `cmds` is [[chair, topic, payload], ...].
async function riderSend(page, riderUrl, cmds) {
  const token = new URL(riderUrl).searchParams.get("token");
  await page.evaluate(([token, cmds]) => new Promise((resolve, reject) => {
    const ws = new WebSocket(`ws://${location.host}/ws?token=${token}`);
    const errors = [];
    ws.onmessage = (m) => { const f = JSON.parse(m.data); if (f.type === "error") errors.push(f.message); };
    ws.onerror = () => reject(new Error("rider socket failed"));
    ws.onopen = () => {
      for (const [chair, topic, payload] of cmds) ws.send(JSON.stringify({ type: "cmd", chair, topic, payload }));
      // Give the bridge a moment to answer with errors, if any.
      setTimeout(() => { ws.close(); errors.length ? reject(new Error(errors.join("; "))) : resolve(); }, 500);
    };
  }), [token, cmds]);
}

test("the overview shows every chair, and a card's E-STOP stops that chair alone", { timeout: 180000 }, async () => {
  const env = ["--listen", "tcp/127.0.0.1:0"];
  const a = await startSim(["--chair", "a", ...env, "--http", "127.0.0.1:0"]);
  const b = await startSim(["--chair", "b", "--headless", ...env, "--connect", a.endpoint]);
  const br = await browser();
  const page = await br.newPage({ viewport: { width: 1280, height: 800 } });
  try {
    // A rider may not open the overview.
    assert.equal((await fetch(overviewUrl(a.urls.rider))).status, 403);

    await page.addInitScript(recordCommands);
    await page.goto(overviewUrl(a.urls.caregiver));
    await until(page, () => ["a", "b"].every((id) => window.conavOverview.cards.get(id)?.status
      && window.conavOverview.cards.get(id).drawn), undefined, 30000);
    assert.deepEqual(await page.$$eval("#cards > li.card", (els) => els.map((e) => e.dataset.chair).sort()), ["a", "b"]);
    for (const id of ["a", "b"]) {
      const card = page.locator(`li.card[data-chair="${id}"]`);
      assert.equal(await card.locator("h2 .title").textContent(), `Chair ${id}`);
      assert.equal(await card.locator(".estop-card").count(), 1, `card ${id} has no E-STOP`);
      assert.equal(await card.locator(".estop-card").getAttribute("aria-pressed"), "false");
      assert.match(await card.locator(".open").getAttribute("href"), /^\/caregiver\?token=\w+/);
    }
    assert.equal(await page.getAttribute("#mute", "aria-pressed"), "false");

    // Both autonomous to `end`, once each robot has learnt its gyro's bias at rest (2 s).
    await until(page, () => ["a", "b"].every((id) => window.conavOverview.cards.get(id).status.stamp > 2.5), undefined, 20000);
    await riderSend(page, a.urls.rider, ["a", "b"].flatMap((id) => [
      [id, "cmd/mode", { mode: "autonomous" }], [id, "cmd/goal", { destination: "end" }],
    ]));
    await until(page, () => ["a", "b"].every((id) => {
      const s = window.conavOverview.cards.get(id).status;
      return s.mode === "autonomous" && s.goal?.state === "active" && s.command.v > 0.2;
    }), undefined, 30000);
    for (const id of ["a", "b"]) {
      const card = page.locator(`li.card[data-chair="${id}"]`);
      assert.equal(await card.locator(".mode").textContent(), "autonomous");
      assert.match(await card.locator(".goal").textContent(), /^end: active, \d+\.\d m to go$/);
      assert.match(await card.locator(".share").textContent(), /^rider 0 %, chair 100 %$/);
    }
    const beeps = await page.evaluate(() => window.conavOverview.beeps);

    // The E-STOP on b's card: one command, to b.
    await page.evaluate(() => { window.sent = []; });
    await page.click('li.card[data-chair="b"] .estop-card');
    await until(page, () => {
      const s = window.conavOverview.cards.get("b").status;
      return s.estop === true && Math.abs(s.command.v) < 0.01;
    }, undefined, 10000);
    assert.deepEqual(await page.evaluate(() => window.sent), [{ type: "cmd", chair: "b", topic: "cmd/estop", payload: { engaged: true } }]);
    const x0 = await page.evaluate(() => window.conavOverview.cards.get("a").status.pose.x);
    // b stays stopped; a is not stopped and keeps driving on.
    await until(page, (x0) => {
      const s = window.conavOverview.cards.get("a").status;
      return s.command.v > 0.2 && s.pose.x > x0 + 0.5;
    }, x0, 10000);
    const [sa, sb] = await page.evaluate(() => ["a", "b"].map((id) => window.conavOverview.cards.get(id).status));
    assert.equal(sa.estop, false, "chair a was stopped too");
    assert.equal(sa.goal.state, "active");
    assert.equal(sb.estop, true);
    assert.ok(Math.abs(sb.command.v) < 0.01, `chair b moves at ${sb.command.v} m/s`);

    // b's card: pressed, first, highlighted, its alert said, a beep; a's unchanged.
    const bCard = page.locator('li.card[data-chair="b"]');
    await until(page, () => document.querySelector("#cards > li.card").dataset.chair === "b"
      && document.querySelector('li.card[data-chair="b"]').classList.contains("alarm"), undefined, 10000);
    assert.equal(await bCard.locator(".estop-card").getAttribute("aria-pressed"), "true");
    assert.equal(await bCard.locator(".badge").textContent(), "E-STOP ON");
    assert.match(await bCard.locator(".last").textContent(), /^emergency stop: /);
    assert.match(await page.textContent("#banner"), /^Chair b — emergency stop: /);
    assert.equal(await bCard.locator(".ack").isVisible(), true);
    assert.ok(await page.evaluate(() => window.conavOverview.beeps) > beeps, "no beep for the E-STOP");
    const aCard = page.locator('li.card[data-chair="a"]');
    assert.equal(await aCard.locator(".estop-card").getAttribute("aria-pressed"), "false");
    assert.equal(await aCard.evaluate((e) => e.classList.contains("alarm")), false);
    await page.screenshot({ path: join(artifacts, "overview-estop.png") });

    // Acknowledged, the highlight goes; muted (the toggle says so), alarms stay silent.
    await bCard.locator(".ack").click();
    assert.equal(await bCard.evaluate((e) => e.classList.contains("alarm")), false);
    await page.click("#mute");
    assert.equal(await page.getAttribute("#mute", "aria-pressed"), "true");

    // A viewer sees both chairs and has no E-STOP.
    const viewer = await br.newPage({ viewport: { width: 1280, height: 800 } });
    await viewer.goto(overviewUrl(a.urls.viewer));
    await until(viewer, () => window.conavOverview.cards.size === 2
      && [...window.conavOverview.cards.values()].every((c) => c.status), undefined, 10000);
    assert.equal(await viewer.locator("li.card").count(), 2);
    assert.equal(await viewer.locator(".estop-card").count(), 0, "a viewer has an E-STOP");
    assert.match(await viewer.locator(".open").first().getAttribute("href"), /^\/viewer\?token=/);
    await viewer.close();

    // The caregiver's page of chair a, switched to chair b: the session's figures count from
    // b's first status (what b did since), not from when the page opened on a.
    const care = await br.newPage({ viewport: { width: 1280, height: 800 } });
    await care.goto(a.urls.caregiver);
    await until(care, () => window.conav.status && Number.parseInt(document.getElementById("time").textContent, 10) >= 3, undefined, 15000);
    assert.match(await care.textContent("#dist"), /^\d+\.\d m$/);
    await until(care, () => [...document.getElementById("chair").options].some((o) => o.value === "b"), undefined, 10000);
    await care.selectOption("#chair", "b");
    await until(care, () => window.conav.chair === "b" && window.conav.status?.estop === true, undefined, 10000);
    const session = await care.evaluate(() => ({ dist: document.getElementById("dist").textContent, time: document.getElementById("time").textContent }));
    assert.equal(session.dist, "0.0 m", "chair b stands stopped");
    assert.ok(Number.parseInt(session.time, 10) <= 2, `b's session time: ${session.time}`);
    await care.close();

    // Chair b leaves the network: its card goes, and the page says its link is lost.
    await stopSim(b);
    await until(page, () => !document.querySelector('li.card[data-chair="b"]') && window.conavOverview.cards.size === 1, undefined, 15000);
    assert.match(await page.textContent("#banner"), /^Chair b — link lost: the chair left the network/);
    assert.equal(await page.textContent("#count"), "1 chair");
  } finally {
    await page.close();
    await stopSim(b);
    await stopSim(a);
  }
});

// One sim for the session log and the plots.
let single = null;
const singleSim = () => (single ??= startSim(["--chair", "c", "--listen", "tcp/127.0.0.1:0", "--http", "127.0.0.1:0"]));
after(async () => { if (single) await stopSim(await single); });

// Records every state/status the page's sockets receive into `window.statuses` (init script).
function recordStatuses() {
  window.statuses = [];
  const Base = window.WebSocket;
  window.WebSocket = class extends Base {
    constructor(...args) {
      super(...args);
      this.addEventListener("message", (m) => {
        if (typeof m.data !== "string") return;
        const f = JSON.parse(m.data);
        if (f.type === "sample" && f.topic === "state/status") window.statuses.push(f.payload);
      });
    }
  };
}

function parseCsv(text) {
  const [head, ...rows] = text.trim().split(/\r?\n/);
  const cols = head.split(",");
  return { cols, rows: rows.map((r) => Object.fromEntries(r.split(",").map((v, i) => [cols[i], v]))) };
}

test("the session log's CSV gives a trip's distance and time as the page saw them", { timeout: 180000 }, async (t) => {
  const sim = await singleSim();
  const br = await browser();
  const care = await br.newPage({ viewport: { width: 1280, height: 800 } });
  try {
    await care.addInitScript(recordStatuses);
    await care.goto(sim.urls.caregiver);
    await until(care, () => window.conav.status?.stamp > 2.5 && window.conav.connected, undefined, 20000);
    assert.equal(await care.getAttribute("#trips-csv", "href"), `/trips.csv?chair=c&token=${new URL(sim.urls.caregiver).searchParams.get("token")}`);

    // The rider's commands on a socket of their own, with no joystick stream (a rider page
    // streams its resting stick, and on a busy machine a gap in it holds the chair).
    await riderSend(care, sim.urls.rider, [["c", "cmd/mode", { mode: "autonomous" }], ["c", "cmd/goal", { destination: "training" }]]);
    await until(care, () => window.conav.status.goal?.destination === "training" && window.conav.status.goal.state === "reached",
      undefined, 120000);

    // What the page saw: the path of the pose and the stamps, from under way to reached.
    const seen = await care.evaluate(() => {
      const ss = window.statuses;
      const i0 = ss.findIndex((s) => s.goal?.destination === "training" && s.goal.state === "active");
      const i1 = ss.findIndex((s, i) => i > i0 && s.goal?.destination === "training" && s.goal.state === "reached");
      let d = 0;
      for (let i = i0 + 1; i <= i1; i++) d += Math.hypot(ss[i].pose.x - ss[i - 1].pose.x, ss[i].pose.y - ss[i - 1].pose.y);
      return { i0, i1, n: ss.length, distance: d, time: ss[i1].stamp - ss[i0].stamp };
    });
    assert.ok(seen.i0 >= 0 && seen.i1 > seen.i0 + 10, `statuses: ${JSON.stringify(seen)}`);
    assert.ok(seen.distance > 2.5, `drove only ${seen.distance} m`);

    // The table has the trip (fetched again on the goal's change), under its outcome.
    await until(care, () => window.conavTrips.trips.some((t) => t.destination === "training" && t.outcome === "reached"), undefined, 10000);
    assert.ok(await care.locator("#trips-body tr.reached").count() >= 1);
    assert.match(await care.textContent("#trips-body tr.reached th"), /^training$/);
    await care.screenshot({ path: join(artifacts, "caregiver-trips.png") });

    // The CSV behind the page's link: a download, the contract's header, the trip as seen.
    const csv = await care.evaluate(async () => {
      const res = await fetch(document.getElementById("trips-csv").href);
      return { status: res.status, type: res.headers.get("content-type"), disposition: res.headers.get("content-disposition"), text: await res.text() };
    });
    assert.equal(csv.status, 200, csv.text);
    assert.match(csv.disposition ?? "", /^attachment\b/);
    const { cols, rows } = parseCsv(csv.text);
    assert.deepEqual(cols, ["chair", "destination", "started_s", "ended_s", "outcome", "distance_m", "time_s",
      "rider_control_pct", "collisions", "min_clearance_m"]);
    const trip = rows.find((r) => r.destination === "training" && r.outcome === "reached");
    assert.ok(trip, `no reached trip to training in:\n${csv.text}`);
    assert.equal(trip.chair, "c");
    const distance = Number(trip.distance_m), time = Number(trip.time_s);
    t.diagnostic(`CSV ${distance} m in ${time} s; the page saw ${seen.distance.toFixed(3)} m in ${seen.time.toFixed(2)} s`);
    assert.ok(Math.abs(distance - seen.distance) <= 0.05 * seen.distance,
      `CSV distance ${distance} m, the page saw ${seen.distance.toFixed(3)} m`);
    assert.ok(Math.abs(time - seen.time) <= 0.05 * seen.time, `CSV time ${time} s, the page saw ${seen.time.toFixed(2)} s`);
    assert.equal(Number(trip.collisions), 0);
  } finally {
    await care.close();
  }
});

test("the caregiver's live plots have data after a few seconds", { timeout: 60000 }, async () => {
  const sim = await singleSim();
  const br = await browser();
  const care = await br.newPage({ viewport: { width: 1280, height: 800 } });
  try {
    await care.goto(sim.urls.caregiver);
    await until(care, () => {
      const s = window.conavPlots.series;
      return s.length >= 10 && s[s.length - 1].t - s[0].t >= 4 && window.conavPlots.drawn > 0;
    }, undefined, 20000);
    const series = await care.evaluate(() => window.conavPlots.series);
    assert.ok(series.every((p, i) => Number.isFinite(p.eta) && Number.isFinite(p.v) && (i === 0 || p.t > series[i - 1].t)),
      "series not finite or not in time order");
    assert.ok(series[series.length - 1].t - series[0].t <= 60, "more than 60 s kept");
    // The η line is on the canvas (its colour, #38bdf8) toward the right, where the last
    // seconds are (its label is at the left), and the summary gives the values.
    const lit = await care.evaluate(() => {
      const c = document.getElementById("plots");
      const x0 = Math.floor(c.width * 0.75);
      const d = c.getContext("2d").getImageData(x0, 0, c.width - x0, c.height).data;
      let n = 0;
      for (let i = 0; i < d.length; i += 4) if (d[i] === 0x38 && d[i + 1] === 0xbd && d[i + 2] === 0xf8) n++;
      return n;
    });
    assert.ok(lit > 10, `η line drawn with ${lit} pixels`);
    await until(care, () => /^Now: η \d\.\d\d, speed \d\.\d\d m\/s\. Last \d+ s: /.test(document.getElementById("plots-summary").textContent));
    assert.equal(await care.getAttribute("#plots", "role"), "img");
    assert.ok((await care.getAttribute("#plots", "aria-label")).length > 10);
  } finally {
    await care.close();
  }
});

// Who rides: the caregiver names a rider whose blend the chair kept (a riders file), the
// page shows what was learned for them, a reset takes two presses and is kept in the file;
// a rider's page may not name one, and a bad id is answered in words.
test("the caregiver names who rides, sees the blend learned for them, and resets it in two presses", { timeout: 60000 }, async () => {
  const dir = mkdtempSync(join(tmpdir(), "conav-riders-"));
  const file = join(dir, "riders.json");
  writeFileSync(file, JSON.stringify({ format: "conav.riders", version: 1, riders: { anna: { lambda: 0.3, window_s: 2.0, overrides: 9 } } }));
  const sim = await startSim(["--chair", "r", "--riders", file, "--set", "blend.learn.on=true", "--listen", "tcp/127.0.0.1:0", "--http", "127.0.0.1:0"]);
  const br = await browser();
  const care = await br.newPage({ viewport: { width: 1280, height: 800 } });
  try {
    await care.goto(sim.urls.caregiver);
    await until(care, () => window.conav?.status?.stamp > 0);
    // Nothing of the panel shows around the E-STOP (the help under "Who rides" once did,
    // at this size): over its box only the button or the bar it sits on, the panel
    // scrolled to its top and to its end.
    for (const end of [false, true]) {
      const under = await care.evaluate((end) => {
        const aside = document.querySelector("aside");
        aside.scrollTop = end ? aside.scrollHeight : 0;
        const e = document.getElementById("estop"), r = e.getBoundingClientRect();
        const seen = [];
        for (let i = 0; i <= 6; i++) for (let j = 0; j <= 6; j++) {
          const hit = document.elementFromPoint(r.left + (r.width * i) / 6, r.top + (r.height * j) / 6);
          if (hit && hit !== e && !e.contains(hit) && hit !== document.body) seen.push(hit.id || hit.tagName);
        }
        return seen;
      }, end);
      assert.deepEqual(under, [], `scrolled to its ${end ? "end" : "top"}, the panel shows around the E-STOP: ${under}`);
    }
    assert.match(await care.textContent("#blend"), /No rider named/);
    assert.ok(await care.isDisabled("#rider-reset"), "nothing to reset yet");
    await care.fill("#rider-id", "not a name!");
    await care.click("#rider-form button[type=submit]");
    assert.match(await care.textContent("#rider-say"), /1 to 64 letters.*not set/);
    await care.fill("#rider-id", "anna");
    await care.press("#rider-id", "Enter");
    await until(care, () => window.conav.status.blend?.rider === "anna");
    await until(care, () => document.getElementById("blend").textContent === "anna: λ 0.300, window 2.00 s, learned from 9 overrides.");
    await care.click("#rider-reset");
    assert.equal(await care.textContent("#rider-reset-confirm"), "Yes, reset anna's blending");
    await care.click("#rider-reset-confirm");
    await until(care, () => window.conav.status.blend?.blend.overrides === 0);
    assert.equal(await care.textContent("#blend"), "anna: λ 0.150, window 1.00 s, the chair's fixed blend.");
    assert.ok(await care.isHidden("#rider-reset-confirm"));
    const kept = JSON.parse(readFileSync(file, "utf8"));
    assert.deepEqual(kept.riders.anna, { lambda: 0.15, window_s: 1.0, overrides: 0 }, "the reset is kept");
    await assert.rejects(riderSend(care, sim.urls.rider, [["r", "cmd/rider", { rider: "bob" }]]), /may not send cmd\/rider/);
    await care.screenshot({ path: join(artifacts, "caregiver-rider.png") });
  } finally {
    await care.close();
    await stopSim(sim);
  }
});

// The study's corridor with someone pacing across it 1.8 m ahead of the chair (the same
// building, so the survey kept for the corridor serves).
function corridorWithWalker() {
  const dir = mkdtempSync(join(tmpdir(), "conav-walker-"));
  const text = readFileSync(new URL("../../sim/scenarios/corridor.toml", import.meta.url), "utf8");
  const across = Array.from({ length: 12 }, (_, i) => `[1.8, ${i % 2 ? -0.9 : 0.9}]`).join(", ");
  const file = join(dir, "corridor-walker.toml");
  writeFileSync(file, `${text}\n[[walker]]\nname = "someone pacing"\npath = [${across}]\nspeed_mps = 1.0\nstart_s = 1.0\n`);
  return file;
}

test("a person walking in front of the chair is on the caregiver's map as a person, with the way they go", { timeout: 60000 }, async () => {
  const sim = await startSim(["--chair", "w", "--scenario", corridorWithWalker(), "--listen", "tcp/127.0.0.1:0", "--http", "127.0.0.1:0"]);
  const br = await browser();
  const care = await br.newPage({ viewport: { width: 1280, height: 800 } });
  try {
    await care.goto(sim.urls.caregiver);
    await until(care, () => window.conav?.tracks?.tracks.some((t) => t.person) && window.conav.drawn.people >= 1, undefined, 30000);
    const person = await care.evaluate(() => window.conav.tracks.tracks.find((t) => t.person));
    assert.ok(Math.abs(person.x - 1.8) < 0.3 && Math.abs(person.y) < 1.2, `tracked at ${person.x}, ${person.y}`);
    assert.ok(Math.hypot(person.vx, person.vy) > 0.3, `walking: ${person.vx}, ${person.vy}`);
    assert.match(await care.textContent(".legend"), /a person walking/);
    await care.screenshot({ path: join(artifacts, "caregiver-person.png") });
    // The overview's small map of the chair shows them too.
    await care.goto(overviewUrl(sim.urls.caregiver));
    await until(care, () => window.conavOverview.cards.get("w")?.people >= 1, undefined, 20000);
  } finally {
    await care.close();
    await stopSim(sim);
  }
});

test("the caregiver opens the camera's depth beside the map, sent only while it is open", { timeout: 60000 }, async () => {
  const sim = await singleSim();
  const br = await browser();
  const care = await br.newPage({ viewport: { width: 1280, height: 800 } });
  try {
    await care.goto(sim.urls.caregiver);
    await until(care, () => window.conav?.status != null, undefined, 20000);
    // Closed: no depth image comes at all.
    await care.waitForTimeout(1500);
    assert.equal(await care.evaluate(() => window.conavDepth.received), 0, "depth sent unasked");
    assert.equal(await care.isHidden("#depth"), true);
    await care.click("#depth-toggle");
    assert.equal(await care.getAttribute("#depth-toggle", "aria-pressed"), "true");
    await until(care, () => window.conavDepth.drawn >= 3, undefined, 15000);
    assert.match(await care.textContent("#depth-summary"), /^Depth at \d+\.\d s: 168 × 94, \d+ % of pixels with depth, nearest \d\.\d\d m\.$/);
    // False colour: most pixels have depth; the floor just ahead (the bottom rows) is near,
    // so red, and the far corridor (the top rows) is far, toward blue.
    const colours = await care.evaluate(() => {
      const c = document.getElementById("depth");
      const d = c.getContext("2d").getImageData(0, 0, c.width, c.height).data;
      let lit = 0;
      for (let i = 0; i < d.length; i += 4) if (d[i] + d[i + 1] + d[i + 2] > 0) lit++;
      const px = (x, y) => Array.from(c.getContext("2d").getImageData(x, y, 1, 1).data);
      // Blue minus red, summed over a band of rows.
      const blueness = (y0, y1) => {
        let s = 0;
        for (let y = y0; y < y1; y++) for (let x = 0; x < c.width; x += 4) { const p = px(x, y); s += p[2] - p[0]; }
        return s;
      };
      return { lit: lit / (c.width * c.height), bottom: px(c.width >> 1, c.height - 2),
        top: blueness(0, c.height >> 2), low: blueness(c.height - (c.height >> 2), c.height) };
    });
    assert.ok(colours.lit > 0.5, `${colours.lit} of the pixels lit`);
    assert.ok(colours.bottom[0] > 200 && colours.bottom[2] < 80, `near floor is red: ${colours.bottom}`);
    assert.ok(colours.top > colours.low, `far (top) is bluer than near (bottom): ${colours.top} vs ${colours.low}`);
    await care.screenshot({ path: join(artifacts, "caregiver-depth.png") });
    // Closed again: the images stop.
    await care.click("#depth-toggle");
    await care.waitForTimeout(600);
    const before = await care.evaluate(() => window.conavDepth.received);
    await care.waitForTimeout(1500);
    assert.equal(await care.evaluate(() => window.conavDepth.received), before, "depth still sent after closing");
    assert.match(await care.textContent(".camera .legend"), /seen only by the camera/);
  } finally {
    await care.close();
  }
});

test("a map the chair builds as it goes comes as windows of what changed, and the page's map is the one a new page gets", { timeout: 90000 }, async () => {
  // Mapping: the robot takes the grid it builds as its map every 2 s, as it sees more.
  const sim = await startSim(["--mapping", "--listen", "tcp/127.0.0.1:0"]);
  const br = await browser();
  const [a, b] = [await br.newPage(), await br.newPage()];
  try {
    await a.goto(sim.urls.caregiver);
    await until(a, () => window.conav.drawn.windows >= 2 && window.conav.drawn.patched >= 1, undefined, 40000);
    // A page opened now gets the map whole; once both have the same map, cell for cell.
    await b.goto(sim.urls.caregiver);
    const cells = (page) => page.evaluate(() => {
      const m = window.conav.mapCells;
      let h = 2166136261;
      for (const c of m.cells) h = Math.imul(h ^ c, 16777619) >>> 0;
      // And what the page draws: every tile's pixels.
      let drawn = 2166136261;
      for (const t of window.conav.gridImage.tiles) {
        for (const v of t.canvas.getContext("2d").getImageData(0, 0, t.canvas.width, t.canvas.height).data) {
          drawn = Math.imul(drawn ^ v, 16777619) >>> 0;
        }
      }
      return { stamp: m.stamp, w: m.w, h: m.h, hash: h, drawn, windows: window.conav.drawn.windows ?? 0 };
    });
    await until(b, () => window.conav.mapCells != null, undefined, 20000);
    let pair = null;
    for (let tries = 0; tries < 100 && !pair; tries++) {
      const [ma, mb] = [await cells(a), await cells(b)];
      if (ma.stamp === mb.stamp && ma.w === mb.w) pair = [ma, mb];
      else await a.waitForTimeout(100);
    }
    assert.ok(pair, "the two pages never held the same map");
    assert.equal(pair[0].hash, pair[1].hash, `the windows made another map: ${JSON.stringify(pair)}`);
    assert.equal(pair[0].drawn, pair[1].drawn, `the tiles drawn differ: ${JSON.stringify(pair)}`);
    assert.ok(pair[0].windows >= 2, JSON.stringify(pair));
  } finally {
    await a.close();
    await b.close();
    await stopSim(sim);
  }
});
