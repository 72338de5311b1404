// The caregiver's live plots (the "Last 60 s" section of the chair view; app.js calls
// `plotStatus` with each state/status of the shown chair): η, the rider's share of the
// blend in that cycle, and the speed |command.v|, over the last 60 s of the robot's clock
// (status stamps, so a slow page or a fast simulation still reads true), on one canvas with
// two labelled panels. Screen readers get the canvas's name and a text summary (the values
// now, the mean and the maximum over the window), refreshed once a second. Another chair
// starts the plots afresh. `window.conavPlots` holds the series, for the browser tests.

import { state } from "./state.js";

const WINDOW_S = 60;
const $ = (id) => document.getElementById(id);

export const plots = { chair: null, series: [], drawn: 0 };
window.conavPlots = plots;

let dirty = false;
let summaryAt = 0;

/** Takes one state/status sample of the shown chair (does nothing where the section is not). */
export function plotStatus(s) {
  if (!$("plots")) return;
  const series = plots.series;
  if (plots.chair !== state.chair) { plots.chair = state.chair; series.length = 0; }
  const last = series[series.length - 1];
  if (last && s.stamp <= last.t) {
    if (s.stamp < last.t - 1) series.length = 0; // the robot's clock went back: a new run
    else return;
  }
  series.push({ t: s.stamp, eta: typeof s.eta === "number" ? s.eta : 0, v: Math.abs(s.command?.v ?? 0) });
  while (series.length && series[0].t < s.stamp - WINDOW_S) series.shift();
  if (!dirty) { dirty = true; requestAnimationFrame(draw); }
}

const COLORS = { eta: "#38bdf8", v: "#86efac", axis: "#94a3b8", text: "#f1f5f9", grid: "#334155", bg: "#0b1220" };

function draw() {
  dirty = false;
  const canvas = $("plots");
  if (!canvas) return;
  const dpr = devicePixelRatio || 1;
  const r = canvas.getBoundingClientRect();
  const W = Math.max(1, Math.round(r.width * dpr)), H = Math.max(1, Math.round(r.height * dpr));
  if (canvas.width !== W || canvas.height !== H) { canvas.width = W; canvas.height = H; }
  const ctx = canvas.getContext("2d");
  ctx.fillStyle = COLORS.bg;
  ctx.fillRect(0, 0, W, H);
  const series = plots.series;
  const now = series.length ? series[series.length - 1].t : 0;
  const vmax = Math.max(1, ...series.map((p) => p.v));
  const font = 11 * dpr;
  ctx.font = `${font}px system-ui, sans-serif`;
  const left = 3.2 * font, right = 0.8 * font, top = 0.6 * font, bottom = 2.6 * font, gap = 1.6 * font;
  const ph = (H - top - bottom - gap) / 2, pw = W - left - right;
  const x = (t) => left + pw * (1 - (now - t) / WINDOW_S);
  const panels = [
    { key: "eta", label: "η (rider's share)", max: 1, ticks: [0, 0.5, 1], fmt: (v) => v.toFixed(1), y0: top },
    { key: "v", label: "speed (m/s)", max: vmax, ticks: [0, vmax / 2, vmax], fmt: (v) => v.toFixed(1), y0: top + ph + gap },
  ];
  for (const p of panels) {
    const y = (v) => p.y0 + ph * (1 - v / p.max);
    // Axes, ticks and labels.
    ctx.strokeStyle = COLORS.grid; ctx.lineWidth = dpr;
    ctx.fillStyle = COLORS.text; ctx.textAlign = "right"; ctx.textBaseline = "middle";
    for (const t of p.ticks) {
      ctx.beginPath(); ctx.moveTo(left, y(t)); ctx.lineTo(left + pw, y(t)); ctx.stroke();
      ctx.fillText(p.fmt(t), left - 0.3 * font, y(t));
    }
    ctx.strokeStyle = COLORS.axis;
    ctx.beginPath(); ctx.moveTo(left, p.y0); ctx.lineTo(left, p.y0 + ph); ctx.lineTo(left + pw, p.y0 + ph); ctx.stroke();
    ctx.textAlign = "left"; ctx.textBaseline = "top"; ctx.fillStyle = COLORS[p.key];
    ctx.fillText(p.label, left + 0.4 * font, p.y0 + 0.1 * font);
    // The series.
    if (series.length > 1) {
      ctx.beginPath(); ctx.strokeStyle = COLORS[p.key]; ctx.lineWidth = 2 * dpr;
      series.forEach((s, i) => { const px = x(s.t), py = y(Math.min(s[p.key], p.max)); i ? ctx.lineTo(px, py) : ctx.moveTo(px, py); });
      ctx.stroke();
    }
  }
  // The time axis: seconds before the latest status.
  ctx.fillStyle = COLORS.text; ctx.textBaseline = "top";
  const yAxis = top + 2 * ph + gap;
  for (const ago of [60, 45, 30, 15, 0]) {
    ctx.textAlign = ago === 60 ? "left" : ago === 0 ? "right" : "center";
    ctx.fillText(ago ? `−${ago}` : "0", x(now - ago), yAxis + 0.3 * font);
  }
  ctx.textAlign = "center";
  ctx.fillText("time (s, robot clock)", left + pw / 2, yAxis + 1.4 * font);
  plots.drawn++;
  summarise();
}

function summarise() {
  const el = $("plots-summary"), series = plots.series;
  if (!el || performance.now() - summaryAt < 1000) return;
  summaryAt = performance.now();
  let text = "No data yet.";
  if (series.length) {
    const last = series[series.length - 1];
    const mean = (k) => series.reduce((a, s) => a + s[k], 0) / series.length;
    const max = (k) => Math.max(...series.map((s) => s[k]));
    const span = Math.round(last.t - series[0].t);
    text = `Now: η ${last.eta.toFixed(2)}, speed ${last.v.toFixed(2)} m/s. `
      + `Last ${span} s: η mean ${mean("eta").toFixed(2)} (max ${max("eta").toFixed(2)}), `
      + `speed mean ${mean("v").toFixed(2)} m/s (max ${max("v").toFixed(2)} m/s).`;
  }
  if (el.textContent !== text) el.textContent = text;
}

window.addEventListener("resize", () => { if (!dirty) { dirty = true; requestAnimationFrame(draw); } });
