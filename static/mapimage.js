// The map as images a canvas draws. A building's map is millions of cells: one image of it
// is slow to draw at every frame and may pass what a canvas can hold, so the chair view gets
// tiles of 512 × 512 cells, drawn only where they meet the view; the overview's small maps
// get one image at most 1024 pixels a side, each pixel the most occupied of its cells.

const TILE = 512;
// A cell's grey: unknown, occupied (50 % or more), free.
const grey = (c) => (c === 255 ? 160 : c >= 50 ? 30 : 245);

/**
 * A decoded grid (codec.js) as tiles: `{ w, h, bounds, tiles }`, each tile `{ x, y, w, h,
 * canvas }` in cells from the grid's bottom-left corner, its canvas north up. `bounds` is the
 * known cells' (not unknown) extent in cells, or null.
 */
export function mapTiles({ w, h, cells }) {
  const image = { w, h, bounds: null, tiles: [] };
  for (let ty = 0; ty < h; ty += TILE) {
    for (let tx = 0; tx < w; tx += TILE) {
      const tile = { x: tx, y: ty, w: Math.min(TILE, w - tx), h: Math.min(TILE, h - ty), canvas: null };
      paintTile(image, tile, cells);
      image.tiles.push(tile);
    }
  }
  return image;
}

/**
 * Paints again the tiles of `image` that the changed window `win` ({ x0, y0, w, h }, cells)
 * meets, from the grid's `cells` (already changed). Returns how many were painted.
 */
export function patchTiles(image, cells, win) {
  let painted = 0;
  for (const t of image.tiles) {
    if (t.x >= win.x0 + win.w || t.y >= win.y0 + win.h || t.x + t.w <= win.x0 || t.y + t.h <= win.y0) continue;
    paintTile(image, t, cells);
    painted++;
  }
  return painted;
}

// One tile's canvas from the grid's cells, widening the image's known bounds by what it holds.
function paintTile(image, tile, cells) {
  const { x: tx, y: ty, w: tw, h: th } = tile, w = image.w;
  const img = new ImageData(tw, th);
  let { minX, minY, maxX, maxY } = image.bounds ?? { minX: Infinity, minY: Infinity, maxX: -1, maxY: -1 };
  for (let y = 0; y < th; y++) {
    const row = (ty + y) * w + tx, out = (th - 1 - y) * tw; // row 0 is the bottom
    for (let x = 0; x < tw; x++) {
      const c = cells[row + x], i = (out + x) * 4, v = grey(c);
      img.data[i] = img.data[i + 1] = img.data[i + 2] = v; img.data[i + 3] = 255;
      if (c !== 255) {
        if (tx + x < minX) minX = tx + x;
        if (tx + x > maxX) maxX = tx + x;
        if (ty + y < minY) minY = ty + y;
        if (ty + y > maxY) maxY = ty + y;
      }
    }
  }
  image.bounds = maxX >= 0 ? { minX, minY, maxX, maxY } : null;
  tile.canvas = canvasOf(img);
}

/**
 * A decoded grid as one image at most `maxSide` pixels a side (`mapTiles`' shape, one
 * tile): each pixel covers a square of cells and shows the most occupied of them, free where
 * any is free and none occupied, unknown where all are.
 */
export function mapThumb({ w, h, cells }, maxSide = 1024) {
  const step = Math.max(1, Math.ceil(Math.max(w, h) / maxSide));
  const pw = Math.ceil(w / step), ph = Math.ceil(h / step);
  const img = new ImageData(pw, ph);
  for (let py = 0; py < ph; py++) {
    for (let px = 0; px < pw; px++) {
      let c = 255;
      for (let y = py * step; y < Math.min(h, (py + 1) * step); y++) {
        for (let x = px * step; x < Math.min(w, (px + 1) * step); x++) {
          const v = cells[y * w + x];
          if (v !== 255 && (c === 255 || v > c)) c = v;
        }
      }
      const i = ((ph - 1 - py) * pw + px) * 4, v = grey(c);
      img.data[i] = img.data[i + 1] = img.data[i + 2] = v; img.data[i + 3] = 255;
    }
  }
  return { w, h, bounds: null, tiles: [{ x: 0, y: 0, w: pw * step, h: ph * step, canvas: canvasOf(img) }] };
}

function canvasOf(img) {
  const off = document.createElement("canvas");
  off.width = img.width; off.height = img.height;
  off.getContext("2d").putImageData(img, 0, 0);
  return off;
}

/**
 * Draws `image` (mapTiles or mapThumb) on `ctx` with the map's top-left corner at canvas
 * pixel (`left`, `top`), `px` canvas pixels a cell; only the tiles that meet the canvas.
 * Returns how many were drawn.
 */
export function drawMapImage(ctx, image, left, top, px) {
  const W = ctx.canvas.width, H = ctx.canvas.height;
  ctx.imageSmoothingEnabled = false;
  let drawn = 0;
  for (const t of image.tiles) {
    const x = left + t.x * px, y = top + (image.h - t.y - t.h) * px, dw = t.w * px, dh = t.h * px;
    if (x >= W || y >= H || x + dw <= 0 || y + dh <= 0) continue;
    ctx.drawImage(t.canvas, x, y, dw, dh);
    drawn++;
  }
  return drawn;
}
