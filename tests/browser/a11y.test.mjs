// An accessibility scan of every page of the web UI in real headless Chromium, with axe-core
// (tests/browser/node_modules/axe-core, pinned in package.json): /rider, /caregiver, /viewer
// and /overview (a caregiver's and a viewer's), each at tablet landscape (1280 × 800) and phone portrait (390 × 844), once
// the page is connected and has drawn, against WCAG 2.0, 2.1 and 2.2 A and AA. Then once more
// with the E-STOP engaged (the overview's alarm, the pressed buttons, the chair view's
// release). Any violation fails the test and is printed: the rule, its impact, the elements.
// One `conav sim` for all.

import { test, before, after } from "node:test";
import assert from "node:assert/strict";
import { createRequire } from "node:module";
import { join } from "node:path";
import { artifacts, launchBrowser, startSim, stopSim } from "./support.mjs";

const AXE = createRequire(import.meta.url).resolve("axe-core/axe.min.js");

const TAGS = ["wcag2a", "wcag2aa", "wcag21a", "wcag21aa", "wcag22aa"];
const VIEWPORTS = {
  tablet: { viewport: { width: 1280, height: 800 } },
  phone: { viewport: { width: 390, height: 844 }, deviceScaleFactor: 2, isMobile: true, hasTouch: true },
};

let sim, browser;
const urls = {};

before(async () => {
  sim = await startSim(["--listen", "tcp/127.0.0.1:0", "--http", "127.0.0.1:0", "--chair", "a11y"]);
  Object.assign(urls, sim.urls);
  urls.overview = urls.caregiver.replace("/caregiver?", "/overview?");
  urls["overview-viewer"] = urls.viewer.replace("/viewer?", "/overview?");
  browser = await launchBrowser();
});

after(async () => {
  if (browser) await browser.close();
  await stopSim(sim);
});

const until = (page, fn, arg, timeout = 15000) => page.waitForFunction(fn, arg, { timeout, polling: 100 });

// Connected and drawn: the chair view's map, chair and (caregiver) plots and session log;
// the overview's cards with their maps.
async function ready(page, name) {
  if (name.startsWith("overview")) {
    await until(page, () => window.conavOverview.connected && window.conavOverview.cards.size > 0
      && [...window.conavOverview.cards.values()].every((c) => c.status && c.drawn));
  } else {
    await until(page, () => window.conav.connected && window.conav.gridImage && window.conav.drawn.chair
      && document.getElementById("mode").textContent !== "—");
    if (name === "caregiver") {
      await until(page, () => window.conavPlots.drawn > 0 && (window.conavTrips.fetched > 0 || window.conavTrips.error));
    }
  }
  await page.waitForTimeout(300); // a few more frames: text and styles settle
}

function describe(violations) {
  return violations.map((v) => `${v.id} (${v.impact}): ${v.help}\n  ${v.helpUrl}\n`
    + v.nodes.map((n) => `  - ${n.target.join(" ")}\n      ${(n.failureSummary ?? "").replace(/\n/g, "\n      ")}`).join("\n")).join("\n");
}

async function scan(page) {
  await page.addScriptTag({ path: AXE });
  return page.evaluate((tags) => window.axe.run(document, { runOnly: { type: "tag", values: tags } })
    .then((r) => r.violations.map(({ id, impact, help, helpUrl, nodes }) => ({
      id, impact, help, helpUrl, nodes: nodes.map((n) => ({ target: n.target, failureSummary: n.failureSummary, html: n.html })),
    }))), TAGS);
}

async function check(name, viewport, prepare) {
  const page = await browser.newPage(VIEWPORTS[viewport]);
  try {
    await page.goto(urls[name]);
    await ready(page, name);
    if (prepare) await prepare(page);
    const violations = await scan(page);
    if (violations.length) await page.screenshot({ path: join(artifacts, `a11y-${name}-${viewport}.png`), fullPage: true });
    assert.equal(violations.length, 0, `axe: ${violations.length} violation(s) on ${urls[name].replace(/\?.*/, "")} as ${name} (${viewport}):\n${describe(violations)}`);
  } finally {
    await page.close();
  }
}

for (const viewport of Object.keys(VIEWPORTS)) {
  for (const name of ["rider", "caregiver", "viewer", "overview", "overview-viewer"]) {
    test(`/${name.replace("-viewer", " (viewer)")} at ${viewport} size has no WCAG 2.2 A/AA violations`, { timeout: 60000 }, () => check(name, viewport));
  }
}

test("with the E-STOP engaged, the overview and the chair views have no violations", { timeout: 120000 }, async () => {
  // Engaged from the overview's card, so its alarm (banner, highlight, Acknowledge) is shown.
  await check("overview", "tablet", async (page) => {
    await page.click(".estop-card");
    await until(page, () => document.querySelector("li.card.alarm") && document.getElementById("banner").textContent !== "");
  });
  for (const name of ["rider", "caregiver"]) {
    await check(name, "tablet", async (page) => {
      await until(page, () => window.conav.status?.estop === true && !document.getElementById("estop-release").hidden);
      await page.click("#estop-release"); // the confirm shows too
    });
  }
});
