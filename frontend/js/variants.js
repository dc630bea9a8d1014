// Design variants: edits of a powertrain TOML that keep its comments and layout.
// (No DOM here: unit-tested in Node by tests/frontend/test_js_units.py.)
//
// scaleMountArrays(text, {what, mounts, axes, factor}) multiplies the chosen components of
// `stiffness_n_per_mm` ("stiffness") or `damping_n_s_per_mm` ("damping") of the chosen
// [mounts.<m>] tables, editing only the numbers on those lines; setTomlName(text, name) sets
// the top-level `name`. Everything else — comments, order, blank lines — is left as written.

export const VARIANT_KEYS = { stiffness: "stiffness_n_per_mm", damping: "damping_n_s_per_mm" };
const AXES = ["x", "y", "z"];

function fmtNumber(x) {
  // 12 significant digits, shown as TOML floats (2400.0, not 2400 or 2399.9999999)
  const v = Number(x.toPrecision(12));
  return Number.isInteger(v) ? `${v}.0` : String(v);
}

/** The [table] header of a line, e.g. "mounts.A" for "[mounts.A]   # front left", else null. */
function tableOf(line) {
  const m = /^\s*\[\s*([^\][]+?)\s*\]\s*(#.*)?$/.exec(line);
  return m ? m[1].replace(/\s+/g, "").replace(/"/g, "") : null;
}

/**
 * Scale mount stiffness or damping components in the TOML text.
 * @returns {{text: string, changed: string[], skipped: string[]}} changed: "A.z 2000 → 2400";
 *   skipped: mounts where the key is not a plain 3-vector (curves, missing).
 */
export function scaleMountArrays(text, { what = "stiffness", mounts = [], axes = "xyz", factor = 1 } = {}) {
  const key = VARIANT_KEYS[what];
  if (!key) throw new Error(`unknown variant quantity ${JSON.stringify(what)}: stiffness or damping`);
  if (!Number.isFinite(factor) || factor < 0) throw new Error(`the factor must be a non-negative number, got ${factor}`);
  const want = new Set(mounts);
  const axisIdx = AXES.map((a, i) => (axes.includes(a) ? i : -1)).filter((i) => i >= 0);
  const lines = text.split("\n");
  const changed = [];
  const done = new Set();
  let table = null;
  const re = new RegExp(`^(\\s*${key}\\s*=\\s*\\[)([^\\]]*)(\\].*)$`);
  for (let i = 0; i < lines.length; i++) {
    const t = tableOf(lines[i]);
    if (t !== null) { table = t; continue; }
    const mt = table && /^mounts\.([^.]+)$/.exec(table);
    if (!mt || !want.has(mt[1])) continue;
    const m = re.exec(lines[i]);
    if (!m) continue;
    const parts = m[2].split(",");
    const nums = parts.map((p) => Number(p.trim()));
    if (parts.length !== 3 || nums.some((x) => !Number.isFinite(x))) continue;
    const out = parts.map((p, j) => {
      if (!axisIdx.includes(j)) return p;
      const lead = /^\s*/.exec(p)[0], trail = /\s*$/.exec(p)[0];
      const v = nums[j] * factor;
      changed.push(`${mt[1]}.${AXES[j]} ${nums[j]} → ${Number(v.toPrecision(12))}`);
      return `${lead}${fmtNumber(v)}${trail}`;
    });
    lines[i] = `${m[1]}${out.join(",")}${m[3]}`;
    done.add(mt[1]);
  }
  const skipped = mounts.filter((mnt) => !done.has(mnt));
  return { text: lines.join("\n"), changed, skipped };
}

/** Set (or add) the top-level `name = "…"` of a TOML text, keeping a trailing comment. */
export function setTomlName(text, name) {
  const lines = text.split("\n");
  const q = JSON.stringify(name);
  for (let i = 0; i < lines.length; i++) {
    if (tableOf(lines[i]) !== null) break;        // past the top level
    const m = /^(\s*name\s*=\s*)("(?:[^"\\]|\\.)*"|'[^']*')(.*)$/.exec(lines[i]);
    if (m) { lines[i] = `${m[1]}${q}${m[3]}`; return lines.join("\n"); }
  }
  // no name yet: after the leading comment block
  let at = 0;
  while (at < lines.length && /^\s*(#.*)?$/.test(lines[at]) && lines[at].trim() !== "") at++;
  lines.splice(at, 0, `name = ${q}`);
  return lines.join("\n");
}

/** "PF 2.4 basic, mounts A B z +20 % stiffness". */
export function variantName(base, { what = "stiffness", mounts = [], axes = "xyz", factor = 1 } = {}) {
  const pct = Math.round((factor - 1) * 1000) / 10;
  const ax = axes === "xyz" ? "" : ` ${axes.split("").join(" ")}`;
  return `${base}, mounts ${mounts.join(" ")}${ax} ${pct >= 0 ? "+" : ""}${pct} % ${what}`;
}
