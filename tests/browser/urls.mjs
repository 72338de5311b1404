// The web UI's URLs by role, from what `conav sim` printed: with its stdout not a terminal it
// prints `conav ui: URLs in FILE`, and that owner-only file holds `conav ui: ROLE URL` lines
// (the tokens never reach a log). Null until that line has been printed.
import { readFileSync, statSync } from "node:fs";

export function uiUrls(out) {
  const m = out.match(/conav ui: URLs in (\S+)/);
  if (!m) return null;
  if ((statSync(m[1]).mode & 0o777) !== 0o600) throw new Error(`${m[1]} is readable by others`);
  const urls = {};
  for (const l of readFileSync(m[1], "utf8").matchAll(/conav ui: (\w+)\s+(http:\S+)/g)) urls[l[1]] = l[2];
  return urls;
}
