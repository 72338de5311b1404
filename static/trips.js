// The caregiver's session log (the "Session log" section of the chair view; app.js calls
// `tripsStatus` with each state/status of the shown chair): the shown chair's trips from the
// server's `GET /trips?chair=…&token=…` (`{chair, trips: [{destination, started_s, ended_s,
// outcome, distance_m, time_s, rider_control_pct, collisions, min_clearance_m}]}`), newest
// first, fetched every few seconds and whenever the goal changes (set, reached, given up),
// with a link to the same as CSV (`/trips.csv?chair=…&token=…`). `window.conavTrips` is
// what was last fetched, for the browser tests.

import { state } from "./state.js";

const REFRESH_MS = 3000;
const token = new URLSearchParams(location.search).get("token") || "";
const $ = (id) => document.getElementById(id);

export const trips = { chair: null, trips: [], error: null, fetched: 0 };
window.conavTrips = trips;

let goalKey = null;
let timer = 0;
let inFlight = false;
let again = false;

const query = (chair) => `chair=${encodeURIComponent(chair)}&token=${encodeURIComponent(token)}`;

/** Takes one state/status sample of the shown chair (does nothing where the section is not). */
export function tripsStatus(s) {
  if (!$("trips")) return;
  if (!timer) timer = setInterval(refresh, REFRESH_MS);
  const chair = state.chair;
  if (trips.chair !== chair) {
    Object.assign(trips, { chair, trips: [], error: null });
    goalKey = null;
    $("trips-csv").href = `/trips.csv?${query(chair)}`;
    render();
  }
  // A goal set, reached, given up or cancelled: the log has a new line, or a line changed.
  const g = s.goal;
  const key = g ? `${g.destination ?? ""}|${g.target?.x ?? ""},${g.target?.y ?? ""}|${g.state}` : "";
  if (key !== goalKey) { goalKey = key; refresh(); }
}

async function refresh() {
  const chair = trips.chair;
  if (chair == null) return;
  if (inFlight) { again = true; return; }
  inFlight = true;
  try {
    const res = await fetch(`/trips?${query(chair)}`, { cache: "no-store" });
    if (!res.ok) throw new Error(`HTTP ${res.status}`);
    const body = await res.json();
    if (trips.chair === chair) Object.assign(trips, { trips: Array.isArray(body.trips) ? body.trips : [], error: null, fetched: trips.fetched + 1 });
  } catch (e) {
    if (trips.chair === chair) trips.error = e.message;
  } finally {
    inFlight = false;
    render();
    if (again) { again = false; refresh(); }
  }
}

const num = (v, digits, unit) => (typeof v === "number" && Number.isFinite(v) ? `${v.toFixed(digits)} ${unit}` : "—");
const clock = (s) => {
  if (typeof s !== "number") return "—";
  const m = Math.floor(s / 60), r = Math.floor(s % 60);
  return `${m}:${String(r).padStart(2, "0")}`;
};

function render() {
  const body = $("trips-body");
  if (!body) return;
  const rows = [...trips.trips].reverse().map((t) => {
    const tr = document.createElement("tr");
    tr.className = `trip ${t.outcome}`;
    const cells = [
      t.destination ?? "a point",
      t.outcome,
      clock(t.started_s),
      num(t.distance_m, 1, "m"),
      num(t.time_s, 0, "s"),
      num(t.rider_control_pct, 0, "%"),
      String(t.collisions ?? "—"),
      num(t.min_clearance_m, 2, "m"),
    ];
    cells.forEach((text, i) => {
      const td = document.createElement(i === 0 ? "th" : "td");
      if (i === 0) td.scope = "row";
      td.textContent = text;
      tr.append(td);
    });
    return tr;
  });
  body.replaceChildren(...rows);
  const n = trips.trips.length;
  const text = trips.error ? `session log not available (${trips.error})`
    : n === 0 ? "no trips yet" : n === 1 ? "1 trip" : `${n} trips`;
  if ($("trips-note").textContent !== text) $("trips-note").textContent = text;
  $("trips-caption").textContent = `Trips of chair ${trips.chair ?? "—"}, newest first`;
}
