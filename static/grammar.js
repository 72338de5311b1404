// The voice and typed-command grammar, and nothing else: no DOM, no page state, so node can
// import it and test it on its own (tests/browser/grammar.test.mjs). `parse(text,
// destinations)` turns what a rider said or typed into one action:
//
//   {action: "estop"}                         "stop", "halt", "emergency" — anywhere in it
//   {action: "goal", destination: "end"}      "go to end", "take me to the kitchen", "end"
//   {action: "mode", mode: "shared"}          "shared mode", "manual", "autonomous mode"
//   {action: "cancel"}                        "cancel", "cancel the goal"
//   {action: "resume"}                        "resume", "go on", "continue"
//   {action: "unknown", reply: "…"}           anything else, answered in words
//
// Every result carries `reply`, a plain sentence to show (and read out) to the rider. Safety
// first: a stop word anywhere in the utterance wins over whatever else was heard ("go to the
// kitchen, no, stop!" stops). Nothing is guessed: a destination must match one of
// `destinations` exactly, ignoring case, spaces and punctuation (and a leading "the"); an
// unknown one is answered with the names there are, never mapped onto the nearest.

// The stop words, in every form a recogniser may write them ("e-stop" is read as "e stop").
const STOP_WORDS = /\b(?:stop|stops|stopped|stopping|halt|halts|halted|halting|emergency|estop|e stop|freeze)\b/;
// Polite and filler words that change nothing ("please go to the end now").
const FILLER = /\b(?:please|now|thanks|thank you|ok|okay|hey|could you|can you|would you|will you|i want to|i would like to|id like to|lets|just)\b/g;
const MODES = { manual: "manual", shared: "shared", autonomous: "autonomous", auto: "autonomous", automatic: "autonomous" };
const VERBS = "(?:go|drive|take me|bring me|move|head|navigate|get me|ride|roll)(?: me)?(?: over)?";
const GOAL_VERBS = new RegExp(`^${VERBS}(?: (?:to|towards|toward|for))?(?: the)? (.+)$`);
const GOING_TO = new RegExp(`^${VERBS} (?:to|towards|toward)(?: the)? (.+)$`);

/** Lower case, punctuation and runs of spaces to one space, trimmed. */
export function normalise(text) {
  return String(text ?? "").toLowerCase().normalize("NFKD").replace(/[\u0300-\u036f]/g, "")
    .replace(/['’]/g, "'").replace(/[^a-z0-9' ]+/g, " ").replace(/\s+/g, " ").trim();
}

// A destination's name as it is matched: normalised, apostrophes and a leading "the" dropped.
const key = (name) => normalise(name).replace(/'/g, "").replace(/^the /, "");

/** True when the utterance holds a stop word (the e-stop is engaged, whatever else it says). */
export function saysStop(text) {
  return STOP_WORDS.test(normalise(text));
}

const list = (names) => names.length ? names.join(", ") : "none";

/**
 * What `text` asks for, given the chair's destination names: an action object with `reply`
 * (see the header). Pure: same input, same answer.
 */
export function parse(text, destinations = []) {
  const names = (destinations || []).filter((d) => typeof d === "string");
  const heard = normalise(text);
  if (saysStop(text)) return { action: "estop", reply: "Stopping: E-STOP engaged." };
  if (!heard) return { action: "unknown", reply: "I did not hear a command. Say, for example, \"go to end\" or \"stop\"." };
  // As heard, and without the filler words: a destination may itself hold one ("now").
  const plain = heard.replace(/'/g, "");
  const said = plain.replace(FILLER, " ").replace(/\s+/g, " ").trim();
  const forms = [...new Set([plain, said])];
  const matches = (re) => forms.map((f) => f.match(re)).find(Boolean);

  if (matches(/^(?:cancel|cancel (?:the |my |this )?(?:goal|trip|destination|route)|never mind|forget it)$/)) {
    return { action: "cancel", reply: "Goal cancelled." };
  }
  if (matches(/^(?:resume|continue|go on|carry on|keep going|resume (?:the |my )?(?:goal|trip))$/)) {
    return { action: "resume", reply: "Going on toward the goal." };
  }
  const mode = matches(/^(?:(?:switch|change|go|set)(?: it)? (?:to|into) |use |mode )?(?:the )?(manual|shared|autonomous|auto|automatic)(?: mode| driving| control)?$/);
  if (mode) {
    const m = MODES[mode[1]];
    return { action: "mode", mode: m, reply: `${m[0].toUpperCase()}${m.slice(1)} mode.` };
  }

  // A destination: after a verb of going ("go to …", "take me to the …"), or its name alone.
  const byName = new Map(names.map((n) => [key(n), n]));
  for (const f of forms) {
    const verb = f.match(GOAL_VERBS);
    for (const wanted of verb ? [verb[1], f] : [f]) {
      if (byName.has(key(wanted))) {
        const destination = byName.get(key(wanted));
        return { action: "goal", destination, reply: `Going to ${destination}.` };
      }
    }
  }
  // "go to …" with a name that is not one: said so, with the names there are.
  const verb = matches(GOING_TO);
  if (verb) {
    return { action: "unknown", reply: `There is no destination called "${verb[1]}"; destinations: ${list(names)}.` };
  }
  return {
    action: "unknown",
    reply: `I did not understand "${String(text).trim()}". Say, for example, "go to ${names[0] ?? "end"}", "shared mode", "cancel", "resume" or "stop".`,
  };
}
