// The drive-file report on the job page: labelled quantities with units, the limit each is
// checked against and pass / warn, in the order an engineer reads them (input, event
// quality, rigid fit, rotations, rigidity, drive file, plausibility). Raw keys stay in the
// result JSON.

import { el, fmt } from "./util.js";
import { qualitySummary, qualityTable } from "./quality.js";

function check(ok) {
  if (ok == null) return el("td", { class: "check" }, "");
  return el("td", { class: `check ${ok ? "pass" : "warn"}`, dataset: { check: ok ? "pass" : "warn" } }, ok ? "pass" : "warn");
}

function maxEntry(obj) {
  let best = null;
  for (const [k, v] of Object.entries(obj || {})) if (typeof v === "number" && (best == null || Math.abs(v) > Math.abs(best[1]))) best = [k, v];
  return best;
}

/** Rows [{group, label, value, unit, limit, ok}] of a drive-file report. */
export function reportRows(r) {
  const p = r.params || {};
  const rows = [];
  const add = (group, label, value, unit = "", limit = "", ok = null) => rows.push({ group, label, value, unit, limit, ok });
  add("Input", "Event", r.event || "–");
  add("Input", "Vehicle", r.vehicle || "–");
  add("Input", "Preset", r.preset || p.preset || "–");
  add("Input", "Samples", r.n_samples != null ? String(r.n_samples) : "–");
  add("Input", "Sample rate", fmt(r.fs_hz), "Hz");
  add("Input", "Duration", fmt(r.duration_s), "s");
  add("Input", "Gravity compensation", r.gravity_compensation ? "on" : "off");
  add("Input", "Angular rate from gyros", r.gyro_used ? "yes" : "no");
  const q = r.quality;
  if (q) {
    const left = (q.flags || []).filter((f) => !f.repaired);
    add("Event quality", "Quality check (qa)", q.mode || "warn");
    add("Event quality", "Faults found", qualitySummary(q.flags), "", "none", (q.flags || []).length === 0);
    if ((q.repairs || []).length) add("Event quality", "Repaired by interpolation", `${q.repairs.length} (${q.repairs.reduce((s, x) => s + x.samples, 0)} samples)`, "", "≤ 20 ms each", null);
    if ((q.flags || []).length) add("Event quality", "Faults left in the data", String(left.length), "", "0", left.length === 0);
  }
  const fit = Object.values(r.rigid_fit || {});
  if (fit.length) {
    const worstResid = Math.max(...fit.map((f) => f.residual_ratio ?? 0));
    const worstName = Object.entries(r.rigid_fit).find(([, f]) => f.residual_ratio === worstResid)?.[0] ?? "";
    const minCorr = Math.min(...fit.map((f) => f.correlation ?? 1));
    add("Rigid fit", `Largest residual (${worstName})`, fmt(100 * worstResid, 3), "% of measured RMS", "≤ 50 %", worstResid <= 0.5);
    add("Rigid fit", "Lowest correlation measured / rigid", fmt(minCorr, 4), "–", "", null);
  }
  if (r.rigid_fit_condition != null) add("Rigid fit", "Condition number of the fit", fmt(r.rigid_fit_condition, 4), "–", "", null);
  const lim = p.small_rotation_limit_deg ?? 10;
  for (const [k, v] of Object.entries(r.max_euler_deg || {})) {
    add("Rotations", `Largest ${k}`, fmt(v, 4), "deg", `≤ ${fmt(lim)} deg (small rotations)`, v <= lim);
  }
  const rl = r.relative_limit_mm ?? p.relative_limit_mm;
  if (r.max_relative_displacement_mm != null) {
    const worst = maxEntry(r.relative_displacement_mm);
    add("Rigidity", `Largest change of an accelerometer distance${worst ? ` (${worst[0]})` : ""}`,
      fmt(r.max_relative_displacement_mm, 4), "mm", rl != null ? `≤ ${fmt(rl)} mm` : "", rl != null ? r.max_relative_displacement_mm <= rl : null);
  }
  const d = maxEntry(r.max_drive_mm);
  if (d) add("Drive file", `Largest displacement (${d[0]})`, fmt(d[1], 4), "mm");
  if (r.flex_window != null) add("Drive file", "Flexibility running-mean window", String(r.flex_window), "samples");
  const sf = Object.entries(r.scale_factors || {}).filter(([, v]) => v != null && Math.abs(v - 1) > 1e-12);
  if (sf.length) add("Drive file", "RMS scale factors (Eq. 4.6–4.7)", sf.map(([k, v]) => `${k} ${fmt(v, 4)}`).join(", "), "–");
  if (r.thesis_error != null) add("Plausibility", "Thesis error, Eq. 4.9 (RMS only: not an accuracy measure)", fmt(r.thesis_error, 4), "–");
  if (r.elapsed_s != null) add("Run", "Computing time", fmt(r.elapsed_s, 3), "s");
  if (r.version) add("Run", "VMAST version", r.version);
  return rows;
}

/** The report as a table (and the quality flags below it) appended to `sec`. */
export function renderDriveFileReport(sec, r) {
  const rows = reportRows(r);
  let group = null;
  const body = el("tbody", {});
  for (const row of rows) {
    if (row.group !== group) {
      group = row.group;
      body.appendChild(el("tr", { class: "group" }, el("th", { colspan: 5 }, group)));
    }
    body.appendChild(el("tr", { dataset: { quantity: row.label } },
      el("td", {}, row.label), el("td", { class: "num" }, row.value), el("td", {}, row.unit),
      el("td", { class: "small" }, row.limit), check(row.ok)));
  }
  sec.appendChild(el("div", { class: "table-scroll report-table" }, el("table", { class: "grid", id: "drivefile-quantities" },
    el("thead", {}, el("tr", {}, ["Quantity", "Value", "Unit", "Limit", "Check"].map((h, i) => el("th", { class: i === 1 ? "num" : "" }, h)))),
    body)));
  const q = r.quality;
  if (q && (q.flags || []).length) {
    sec.appendChild(el("h3", {}, "Event quality flags"));
    sec.appendChild(qualityTable(q.flags, { showRepaired: (q.repairs || []).length > 0 }));
  }
  return rows;
}
