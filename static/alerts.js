// Alerts: every event the robot raises (`event/<kind>`, the stuck detector `no_progress`
// included) and the page's own (the link lost, a command refused by the bridge). Every role
// reads the latest in the alert line; the caregiver also gets the list of them all,
// newest first. Event labels come from vocabulary.js, which the server generates from
// conav_protocol::EventKind, so the page never lags the robot's vocabulary.

import { EVENT_KINDS } from "./vocabulary.js";
import { state } from "./state.js";

// The page's own alerts, which no robot raises.
const LOCAL_KINDS = {
  connection_lost: { severity: "critical", label: "connection lost" },
  refused: { severity: "warning", label: "refused" },
};

/** Shows an event (`{ kind, severity, message, stamp }`) and keeps it in `state.events`. */
export function addAlert(e) {
  state.events.push(e);
  const label = EVENT_KINDS[e.kind]?.label ?? LOCAL_KINDS[e.kind]?.label ?? e.kind;
  const text = `${label}: ${e.message}`;
  const alert = document.getElementById("alert");
  if (alert) alert.textContent = e.severity === "info" ? "" : text;
  const list = document.getElementById("alerts");
  if (list) {
    const li = document.createElement("li");
    li.className = e.severity;
    li.textContent = `${e.stamp != null ? e.stamp.toFixed(1) + " s" : new Date().toLocaleTimeString()} · ${text}`;
    list.prepend(li);
  }
}

/** Raises one of the page's own alerts (`connection_lost`, `refused`), stamped with the clock. */
export function localAlert(kind, message) {
  addAlert({ kind, severity: LOCAL_KINDS[kind]?.severity ?? "warning", message, stamp: null });
}
