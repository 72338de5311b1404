// Decoding the bridge's binary frames, and nothing else: no DOM, no page state, so it can be
// read (and tried in node) on its own. A binary frame is a 1, a little-endian u16 name
// length, the name "<chair>/<topic>" in UTF-8, then the sample; a frame that starts with a 2
// is laid out the same with its sample zlib-compressed (the map: `inflateFrame`). A map the
// page has may come as the window of it that changed: conav.grid-window.v1 (`decodeWindow`). The map, `<chair>/map/grid`,
// is in the conav.grid.v1 layout: a 40-byte header ("CNGR", resolution f32 at 16, width u32
// at 20, height u32 at 24, origin x and y f32 at 28 and 32) then one byte a cell, row 0 at
// the bottom (0 free to 100 occupied, 255 unknown). The camera's depth, `<chair>/sensor/depth`
// (sent only when asked for), is conav.depth.v1: a 64-byte header ("CNDP", stamp f64 at 8,
// width u32 at 16, height u32 at 20) then a u16 of millimetres a pixel, row 0 at the top.

const FRAME_SAMPLE = 1;
const FRAME_DEFLATED = 2;
const GRID_HEADER = 40;
const GRID_MAGIC = 0x434e4752; // "CNGR", read big-endian
const WINDOW_HEADER = 32;
const WINDOW_MAGIC = 0x434e4757; // "CNGW", read big-endian
const DEPTH_HEADER = 64;
const DEPTH_MAGIC = 0x434e4450; // "CNDP", read big-endian

/**
 * Splits a binary frame (an ArrayBuffer) into `{ chair, topic, body }`, where `body` is the
 * byte offset of the sample in the buffer; `null` for a frame of another type or too short.
 */
export function decodeFrame(buf, deflated = false) {
  if (buf.byteLength < 3) return null;
  const view = new DataView(buf);
  if (view.getUint8(0) !== (deflated ? FRAME_DEFLATED : FRAME_SAMPLE)) return null;
  const n = view.getUint16(1, true);
  if (buf.byteLength < 3 + n) return null;
  const name = new TextDecoder().decode(new Uint8Array(buf, 3, n));
  const [chair, ...rest] = name.split("/");
  return { chair, topic: rest.join("/"), body: 3 + n };
}

/** True for a frame whose sample is compressed: `inflateFrame` makes the plain frame of it. */
export const isDeflated = (buf) => buf.byteLength >= 3 && new DataView(buf).getUint8(0) === FRAME_DEFLATED;

/**
 * The plain frame (an ArrayBuffer, as `decodeFrame` reads it) of a compressed one, inflated
 * by the platform's `DecompressionStream`; rejects a frame cut short or not zlib.
 */
export async function inflateFrame(buf) {
  const head = decodeFrame(buf, true);
  if (!head) throw new Error("a compressed frame cut short");
  const stream = new Blob([new Uint8Array(buf, head.body)]).stream().pipeThrough(new DecompressionStream("deflate"));
  const plain = new Uint8Array(await new Response(stream).arrayBuffer());
  const out = new Uint8Array(head.body + plain.length);
  out.set(new Uint8Array(buf, 0, head.body));
  out[0] = FRAME_SAMPLE;
  out.set(plain, head.body);
  return out.buffer;
}

/**
 * Reads a conav.grid.v1 map starting at byte `offset` of `buf`: `{ stamp, res, w, h, ox, oy, cells }`,
 * `cells` a Uint8Array view of w × h bytes, row by row from the bottom; `null` if it is not a
 * grid or is cut short.
 */
export function decodeGrid(buf, offset = 0) {
  if (buf.byteLength < offset + GRID_HEADER) return null;
  const g = new DataView(buf, offset);
  if (g.getUint32(0, false) !== GRID_MAGIC) return null;
  const stamp = g.getFloat64(8, true);
  const res = g.getFloat32(16, true), w = g.getUint32(20, true), h = g.getUint32(24, true);
  const ox = g.getFloat32(28, true), oy = g.getFloat32(32, true);
  if (buf.byteLength < offset + GRID_HEADER + w * h) return null;
  const cells = new Uint8Array(buf, offset + GRID_HEADER, w * h);
  return { stamp, res, w, h, ox, oy, cells };
}

/**
 * Reads a conav.grid-window.v1 change starting at byte `offset` of `buf`: `{ stamp, x0, y0, w,
 * h, cells }`, the new cells of the map's window from (x0, y0) (from its bottom-left corner),
 * `cells` w × h bytes row by row from the bottom; `null` if it is not a window or is cut short.
 */
export function decodeWindow(buf, offset = 0) {
  if (buf.byteLength < offset + WINDOW_HEADER) return null;
  const g = new DataView(buf, offset);
  if (g.getUint32(0, false) !== WINDOW_MAGIC || g.getUint16(4, true) !== 1) return null;
  const stamp = g.getFloat64(8, true);
  const x0 = g.getUint32(16, true), y0 = g.getUint32(20, true), w = g.getUint32(24, true), h = g.getUint32(28, true);
  if (buf.byteLength !== offset + WINDOW_HEADER + w * h) return null;
  return { stamp, x0, y0, w, h, cells: new Uint8Array(buf, offset + WINDOW_HEADER, w * h) };
}

/**
 * Writes `win` (decodeWindow's) into `grid`'s cells (decodeGrid's, a copy the page owns);
 * false, changing nothing, when the window does not lie inside the grid.
 */
export function applyWindow(grid, win) {
  if (win.x0 + win.w > grid.w || win.y0 + win.h > grid.h) return false;
  for (let y = 0; y < win.h; y++) {
    grid.cells.set(win.cells.subarray(y * win.w, (y + 1) * win.w), (win.y0 + y) * grid.w + win.x0);
  }
  grid.stamp = win.stamp;
  return true;
}

/**
 * Reads a conav.depth.v1 image starting at byte `offset` of `buf`: `{ stamp, w, h, mm }`, `mm`
 * a Uint16Array of w × h millimetres (0: no depth) from the top left; `null` if it is not a
 * depth image or is cut short.
 */
export function decodeDepth(buf, offset = 0) {
  if (buf.byteLength < offset + DEPTH_HEADER) return null;
  const g = new DataView(buf, offset);
  if (g.getUint32(0, false) !== DEPTH_MAGIC) return null;
  const stamp = g.getFloat64(8, true), w = g.getUint32(16, true), h = g.getUint32(20, true);
  const start = offset + DEPTH_HEADER;
  if (w === 0 || h === 0 || buf.byteLength !== start + 2 * w * h) return null;
  // A copy: the pixels may start at an odd offset, and a Uint16Array view needs an even one.
  const mm = new Uint16Array(buf.slice(start, start + 2 * w * h));
  return { stamp, w, h, mm };
}
