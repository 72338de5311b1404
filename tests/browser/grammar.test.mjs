// The voice and typed-command grammar (static/grammar.js) on its own, in node: no browser,
// no chair. What it accepts (goals, modes, cancel, resume, the e-stop) and what it refuses
// (unknown phrases, unknown destinations: answered in words, never guessed), and that a stop
// word anywhere in an utterance wins over everything else in it.

import { test } from "node:test";
import assert from "node:assert/strict";
import { parse, saysStop, normalise } from "../../static/grammar.js";

const DESTS = ["end", "start", "training", "Kitchen", "Room 2"];

test("goals: going to a destination, in several ways of saying it", () => {
  for (const [said, destination] of [
    ["go to end", "end"],
    ["Go to the end.", "end"],
    ["take me to the kitchen", "Kitchen"],
    ["Take me to the KITCHEN!", "Kitchen"],
    ["please drive to training now", "training"],
    ["head for start", "start"],
    ["navigate to room 2", "Room 2"],
    ["  go   to    room-2 ", "Room 2"],
    ["end", "end"],
    ["kitchen", "Kitchen"],
  ]) {
    const r = parse(said, DESTS);
    assert.equal(r.action, "goal", `${said}: ${JSON.stringify(r)}`);
    assert.equal(r.destination, destination, said);
    assert.match(r.reply, new RegExp(destination));
  }
});

test("modes, cancel and resume", () => {
  for (const [said, mode] of [["shared mode", "shared"], ["manual", "manual"], ["autonomous mode", "autonomous"],
    ["switch to shared mode", "shared"], ["Autonomous", "autonomous"], ["use manual driving", "manual"], ["auto", "autonomous"]]) {
    assert.deepEqual({ ...parse(said, DESTS), reply: undefined }, { action: "mode", mode, reply: undefined }, said);
  }
  for (const said of ["cancel", "Cancel the goal", "cancel goal please", "never mind"]) {
    assert.equal(parse(said, DESTS).action, "cancel", said);
  }
  for (const said of ["resume", "Resume!", "go on", "continue", "carry on"]) {
    assert.equal(parse(said, DESTS).action, "resume", said);
  }
});

test("a stop word anywhere engages the e-stop, whatever else was said", () => {
  for (const said of ["stop", "STOP!", "halt", "emergency", "Emergency stop", "e-stop", "go to end, no, stop",
    "take me to the kitchen and then stop", "shared mode halt", "cancel — stop stop", "stopping", "please stop now",
    "stop go to end", "resume stop"]) {
    const r = parse(said, DESTS);
    assert.equal(r.action, "estop", `${said}: ${JSON.stringify(r)}`);
    assert.ok(saysStop(said), said);
    assert.match(r.reply, /E-STOP/);
  }
  // ... and only those: no e-stop from words that merely contain the letters.
  for (const said of ["go to start", "stopwatch", "halter"]) assert.equal(saysStop(said), false, said);
  // A destination named with a stop word still stops (safety first).
  assert.equal(parse("go to bus stop", ["bus stop"]).action, "estop");
});

test("unknown destinations are answered with the names there are, never guessed", () => {
  for (const said of ["go to the bathroom", "take me to kitchn", "go to en", "go to ends", "take me to room 3"]) {
    const r = parse(said, DESTS);
    assert.equal(r.action, "unknown", `${said}: ${JSON.stringify(r)}`);
    assert.equal(r.destination, undefined, said);
    assert.match(r.reply, /^There is no destination called ".+"; destinations: end, start, training, Kitchen, Room 2\.$/, said);
  }
  assert.match(parse("go to end", []).reply, /destinations: none/);
});

test("phrases it does not know are answered in words", () => {
  for (const said of ["hello", "go faster", "turn left", "what is the time", "kitchen sink", "mode", "go"]) {
    const r = parse(said, DESTS);
    assert.equal(r.action, "unknown", `${said}: ${JSON.stringify(r)}`);
    assert.match(r.reply, /^I did not understand ".*"\./, said);
  }
  assert.equal(parse("", DESTS).action, "unknown");
  assert.equal(parse("   ", DESTS).action, "unknown");
  assert.equal(parse(undefined, DESTS).action, "unknown");
});

test("pure: the same words give the same answer, and the inputs are left alone", () => {
  const dests = [...DESTS];
  assert.deepEqual(parse("go to end", dests), parse("go to end", dests));
  assert.deepEqual(dests, DESTS);
  assert.equal(normalise("  Go,  to   THE end! "), "go to the end");
});
