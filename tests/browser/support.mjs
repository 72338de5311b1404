// What every browser test file shares: where the binary and the artifacts are, starting
// and stopping `conav sim` (its Zenoh endpoint and its UI's URLs by role, read from the
// owner-only file its stdout names), and launching Debian's Chromium headless.

import { spawn } from "node:child_process";
import { mkdirSync, readFileSync, statSync } from "node:fs";
import { dirname, join } from "node:path";
import { fileURLToPath } from "node:url";
import { chromium } from "playwright-core";

export const root = join(dirname(fileURLToPath(import.meta.url)), "..", "..");
export const bin = process.env.CONAV_BIN || join(root, "target", "release", "conav");
export const artifacts = join(root, "target", "browser-artifacts");
mkdirSync(artifacts, { recursive: true });

// The web UI's URLs by role, from what `conav sim` printed: with its stdout not a terminal it
// prints `conav ui: URLs in FILE`, and that owner-only file holds `conav ui: ROLE URL` lines
// (the tokens never reach a log). Null until that line has been printed.
export function uiUrls(out) {
  const m = out.match(/conav ui: URLs in (\S+)/);
  if (!m) return null;
  if ((statSync(m[1]).mode & 0o777) !== 0o600) throw new Error(`${m[1]} is readable by others`);
  const urls = {};
  for (const l of readFileSync(m[1], "utf8").matchAll(/conav ui: (\w+)\s+(http:\S+)/g)) urls[l[1]] = l[2];
  return urls;
}

// Starts `conav sim` with `args`; resolves with the process, its Zenoh endpoint and, unless
// headless, the UI's URLs by role (rider, caregiver, viewer). Rejects, saying what it
// printed, if that takes more than `timeout` ms or the process ends.
export function startSim(args, timeout = 30000) {
  const headless = args.includes("--headless");
  const proc = spawn(bin, ["sim", ...args], { stdio: ["ignore", "pipe", "inherit"], env: { ...process.env, RUST_LOG: "error" } });
  return new Promise((resolve, reject) => {
    let out = "";
    const urls = {};
    let endpoint = null;
    const timer = setTimeout(() => reject(new Error(`conav sim ${args.join(" ")} printed no endpoint/URLs: ${out}`)), timeout);
    proc.stdout.on("data", (d) => {
      out += d;
      endpoint ??= /conav sim: chair \S+ in .* listening on (\S+)/.exec(out)?.[1] ?? null;
      Object.assign(urls, uiUrls(out) ?? {});
      if (endpoint && (headless || (urls.rider && urls.caregiver && urls.viewer))) {
        clearTimeout(timer);
        resolve({ proc, endpoint, urls });
      }
    });
    proc.on("exit", (code) => reject(new Error(`conav sim exited with ${code}: ${out}`)));
    proc.on("error", (e) => reject(new Error(`cannot start ${bin}: ${e.message} (build it with cargo build --release, or set CONAV_BIN)`)));
  });
}

// Stops a sim `startSim` gave; resolves once it has exited.
export function stopSim(sim) {
  if (!sim || sim.proc.exitCode !== null || sim.proc.signalCode !== null) return Promise.resolve();
  return new Promise((resolve) => { sim.proc.once("exit", resolve); sim.proc.kill(); });
}

// Headless Chromium (Debian's, or CHROMIUM), with nothing reaching out to the network.
export function launchBrowser(extraArgs = []) {
  return chromium.launch({
    executablePath: process.env.CHROMIUM || "/usr/bin/chromium",
    args: ["--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run", "--disable-background-networking",
      "--disable-component-update", "--disable-sync", ...extraArgs],
  });
}
