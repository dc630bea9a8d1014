// Rainflow counting (ASTM E1049-85 §5.4.4, the three-point stack method) for the histogram
// and matrix plots. The numbers quoted on the page (cycles, pseudo-damage) come from the server;
// this count only draws the picture of the same load history. Residue: half cycles.

/** Turning points of x (plateaus collapsed, first and last samples kept). */
export function reversals(x) {
  const out = [];
  const n = x.length;
  if (n === 0) return out;
  out.push(x[0]);
  let last = x[0];
  let dir = 0;
  for (let i = 1; i < n; i++) {
    const v = x[i];
    if (v === last) continue;
    const d = v > last ? 1 : -1;
    if (dir !== 0 && d !== dir) out.push(last);
    dir = d;
    last = v;
  }
  if (out[out.length - 1] !== last || out.length === 1) out.push(last);
  return out;
}

/** Cycles [{range, mean, count}] with count 1 (full) or 0.5 (half, the residue). */
export function rainflow(x) {
  const cycles = [];
  const stack = [];
  for (const p of reversals(x)) {
    stack.push(p);
    while (stack.length >= 3) {
      const n = stack.length;
      const X = Math.abs(stack[n - 1] - stack[n - 2]);
      const Y = Math.abs(stack[n - 2] - stack[n - 3]);
      if (X < Y) break;
      if (n === 3) {
        cycles.push({ range: Y, mean: (stack[0] + stack[1]) / 2, count: 0.5 });
        stack.shift();
      } else {
        cycles.push({ range: Y, mean: (stack[n - 2] + stack[n - 3]) / 2, count: 1 });
        const last = stack.pop();
        stack.pop();
        stack.pop();
        stack.push(last);
      }
    }
  }
  for (let i = 0; i + 1 < stack.length; i++) {
    cycles.push({ range: Math.abs(stack[i + 1] - stack[i]), mean: (stack[i] + stack[i + 1]) / 2, count: 0.5 });
  }
  return cycles;
}

/** Histogram of cycle ranges: {centers, counts, width}. */
export function rangeHistogram(cycles, nbins = 32) {
  const maxR = cycles.reduce((m, c) => Math.max(m, c.range), 0) || 1;
  const width = maxR / nbins;
  const counts = new Array(nbins).fill(0);
  for (const c of cycles) counts[Math.min(nbins - 1, Math.floor(c.range / width))] += c.count;
  return { centers: counts.map((_, i) => (i + 0.5) * width), counts, width };
}

/** Range × mean matrix: {ranges, means, z (rows: ranges)}. */
export function rainflowMatrix(cycles, nr = 24, nm = 24) {
  const maxR = cycles.reduce((m, c) => Math.max(m, c.range), 0) || 1;
  let lo = Infinity, hi = -Infinity;
  for (const c of cycles) { lo = Math.min(lo, c.mean); hi = Math.max(hi, c.mean); }
  if (!Number.isFinite(lo)) { lo = -1; hi = 1; }
  if (hi === lo) { hi = lo + 1; }
  const wr = maxR / nr, wm = (hi - lo) / nm;
  const z = Array.from({ length: nr }, () => new Array(nm).fill(0));
  for (const c of cycles) {
    const i = Math.min(nr - 1, Math.floor(c.range / wr));
    const j = Math.min(nm - 1, Math.floor((c.mean - lo) / wm));
    z[i][j] += c.count;
  }
  return {
    ranges: z.map((_, i) => (i + 0.5) * wr),
    means: z[0].map((_, j) => lo + (j + 0.5) * wm),
    z: z.map((row) => row.map((v) => (v > 0 ? v : null))),
  };
}
