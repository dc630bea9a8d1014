// Results of one job (/jobs/{id}): every figure is a section of one printable page.

import { api, asList, download } from "./api.js";
import { jobStorageBox } from "./housekeeping.js";
import { $, el, fmt, fmtDuration, fmtLocalTime, initTokenWidget, parseTime, plotRegistry, status } from "./util.js";
import { COLORS, PLOT_CONFIG, baseLayout, fetchFull, linkZoom, loadPlotly, plotBox, plotError,
  plotlyReady, plotText, registerPlot, seriesStats, timePlot, drawPlot,
  sizedNewPlot } from "./plots.js";
import { rainflow, rainflowMatrix, rangeHistogram } from "./rainflow.js";
import { renderDriveFileReport } from "./drivefile_report.js";
import { perMountPlot } from "./small_multiples.js";
import { damageEquivalentLoad } from "./compare_model.js";
import { untilJobDone } from "./live.js";
import { firstRead, jobId } from "./job_first_read.js";

/* global Plotly */

const G = 9806.65;                       // mm/s² per g
const AXES = ["x", "y", "z"];
const reg = plotRegistry();
const chUrl = (group, ch) => `/api/jobs/${jobId}/channels/${group}/${encodeURIComponent(ch)}`;

let result = null;
let job = null;

// ---------------------------------------------------------------- result accessors

/** Channel names of a stored group, from the result's group list, else the expected names. */
function groupChannels(group, fallback = []) {
  const g = result?.groups?.[group] ?? result?.arrays?.[group] ?? result?.channels?.[group];
  let list = null;
  if (Array.isArray(g)) list = g;
  else if (g && Array.isArray(g.channels)) list = g.channels;
  if (!list && Array.isArray(result?.results)) {
    const row = result.results.find((r) => r.group === group);
    if (row?.meta?.channels) list = row.meta.channels;
  }
  if (!list) return fallback.map((name) => ({ name, units: "" }));
  return list.map((c) => (typeof c === "string" ? { name: c, units: "" } : { name: c.name ?? c.id, units: c.units ?? "" }));
}

function hasGroup(group) {
  if (result?.groups) return group in result.groups;
  if (Array.isArray(result?.results)) return result.results.some((r) => r.group === group);
  return true;
}

const summary = () => result?.summary ?? result ?? {};
const report = () => summary().drivefile ?? result?.drivefile ?? {};
const fatigue = () => summary().fatigue ?? result?.fatigue ?? {};
const fatigueRows = () => asList(fatigue().table ?? fatigue(), "table");
const modesOf = () => summary().modes ?? result?.modes ?? null;

// ---------------------------------------------------------------- page scaffolding

function section(id, title, intro) {
  const s = el("section", { id, class: "card figure" },
    el("h2", {}, title), intro ? el("p", { class: "small" }, intro) : null);
  $("#sections").appendChild(s);
  return s;
}

function numbersTable(rows, cols) {
  return el("table", { class: "grid numbers" },
    el("thead", {}, el("tr", {}, cols.map((c) => el("th", { class: c.num ? "num" : "" }, c.label)))),
    el("tbody", {}, rows.map((r) => el("tr", {}, cols.map((c) => el("td", { class: c.num ? "num" : "" },
      c.num ? (c.fixed != null && typeof r[c.key] === "number" ? r[c.key].toFixed(c.fixed) : fmt(r[c.key], c.digits ?? 4))
        : String(r[c.key] ?? "")))))));
}

/** Max/min of what was plotted (envelopes keep the extremes exact); RMS from the server or full data. */
function statsRows(plot, { units } = {}) {
  const frows = new Map(fatigueRows().map((r) => [r.channel, r]));
  const shakeStats = summary().shaking?.channels ?? {};
  return plot.series.map(({ spec, series }) => {
    const f = frows.get(spec.channel);
    const sc = spec.scale ?? 1;
    const group = spec.group ?? decodeURIComponent(spec.url.split("/channels/")[1].split("/")[0]);
    const ss = group === "loads" || group === "motion" ? shakeStats[spec.channel] : null;
    const s = series.stats || (ss ? { max: ss.max * sc, min: ss.min * sc, rms: ss.rms * sc } : {});
    let mx = -Infinity, mn = Infinity;
    for (const v of series.y) { if (v > mx) mx = v; if (v < mn) mn = v; }
    const rms = s.rms ?? f?.rms ?? (series.envelope ? null : seriesStats(series.y).rms);
    const u = units ?? spec.units ?? series.units;
    return { channel: u ? `${spec.label} [${u}]` : spec.label, units: u, max: s.max ?? mx,
      min: s.min ?? mn, rms, pd: f?.pseudo_damage };
  });
}

const STAT_COLS = [{ key: "channel", label: "Channel [units]" },
  { key: "max", label: "Max", num: true }, { key: "min", label: "Min", num: true }, { key: "rms", label: "RMS", num: true }];

async function figure(sec, id, label, specs, opts = {}) {
  const wrap = el("div", { class: "fig-row" });
  sec.appendChild(wrap);
  const div = plotBox(wrap, id, label);
  const side = el("div", { class: "fig-numbers" });
  wrap.appendChild(side);
  // the numbers beside the plot are built as soon as its series are in (before it is drawn)
  const numbers = (p) => {
    const rows = statsRows(p, opts.statsOpts);
    // one unit for all rows: say it once in the header
    const units = Array.from(new Set(rows.map((r) => r.units)));
    let cols = STAT_COLS;
    if (units.length === 1) {
      rows.forEach((r, i) => { r.channel = p.series[i].spec.label; });
      cols = [{ key: "channel", label: units[0] ? `Channel [${units[0]}]` : "Channel" }, ...STAT_COLS.slice(1)];
    }
    side.appendChild(numbersTable(rows, opts.withDamage ? [...cols, { key: "pd", label: "Pseudo-damage", num: true, digits: 3 }] : cols));
    if (p.failures?.length) side.appendChild(el("p", { class: "error" }, `Not available: ${p.failures.map((f) => f.spec.label).join(", ")}`));
  };
  try {
    return await timePlot(div, specs, { ...opts, onSeries: numbers });
  } catch (e) {
    plotError(div, `Could not draw ${label}: ${e.message}`);
    return null;
  }
}

// ---------------------------------------------------------------- sections

/** The drive-file report's section, in its place now; its contents from `fill()`. */
function reportSection() {
  const sec = section("drivefile-report", "Drive-file report",
    "How well the rigid-body fit reproduces the measured accelerations, and what it found.");
  return { fill: () => reportFacts(sec) };
}

function reportFacts(sec) {
  const r = report();
  renderDriveFileReport(sec, r);   // labelled quantities, limits, pass / warn (drivefile_report.js)
  if (r.thesis_error_note) sec.appendChild(el("p", { class: "small" }, `Thesis error: ${r.thesis_error_note}`));
  if (r.params) sec.appendChild(el("details", {}, el("summary", {}, "Processing parameters used"),
    el("p", { class: "small mono" }, Object.entries(r.params).map(([k, v]) => `${k} = ${Array.isArray(v) ? v.join(", ") : v}`).join(" · "))));
  const warnings = asList(r.warnings);
  if (warnings.length) sec.appendChild(el("ul", { class: "warnings" }, warnings.map((w) => el("li", {}, typeof w === "string" ? w : JSON.stringify(w)))));
}

/** Per-panel fit numbers from the drive-file report (rigid_fit per channel). */
function fitNumbers(ch) {
  const r = report();
  for (const k of ["rigid_fit", "fit", "per_channel", "channels"]) {
    const d = r[k];
    if (d && typeof d === "object" && !Array.isArray(d) && d[ch]) return d[ch];
    if (Array.isArray(d)) { const row = d.find((x) => x.channel === ch || x.name === ch); if (row) return row; }
  }
  return null;
}

const FIT_LABELS = { correlation: "r", residual_ratio: "resid", reproduced_rms_ratio: "RMS ratio", rms_ratio: "rigid RMS ratio" };

function fitText(fit) {
  if (!fit) return "";
  const keys = Object.keys(FIT_LABELS).filter((k) => typeof fit[k] === "number");
  const use = keys.length ? keys.slice(0, 3) : Object.keys(fit).filter((k) => typeof fit[k] === "number").slice(0, 3);
  return use.map((k) => `${FIT_LABELS[k] ?? k} ${fmt(fit[k], 4)}`).join(" · ");
}

async function correlationGrid() {
  if (!hasGroup("accel_measured")) return;
  const sec = section("correlation", "Correlation: measured vs rigid-regenerated vs reproduced accelerations [g]",
    "Rows: accelerometers A, B, C; columns: x, y, z. Numbers per panel: the fit of the reproduced to the measured signal. "
    + "Shown: a 2 s window around the largest measured peak (double-click a panel for the whole record); the residual is measured − rigid.");
  const div = plotBox(sec, "plot-correlation", "the 3×3 correlation plot");
  div.classList.add("tall");
  const specs = [];
  const groups = [["accel_measured", "measured", COLORS[0]], ["accel_rigid", "rigid-regenerated", COLORS[1]],
    ["accel_reproduced", "reproduced", COLORS[2]], ["accel_residual", "residual (measured − rigid)", COLORS[3]]];
  const layout = { grid: { rows: 3, columns: 3, pattern: "independent" }, showlegend: true, annotations: [],
    legend: { orientation: "h", x: 0, xanchor: "left", y: -0.11, yanchor: "top" } };
  ["A", "B", "C"].forEach((acc, r) => AXES.forEach((ax, c) => {
    const k = r * 3 + c + 1;
    const ch = `${acc}_${ax}`;
    const xa = k === 1 ? "x" : `x${k}`, ya = k === 1 ? "y" : `y${k}`;
    groups.forEach(([g, label, color], gi) => {
      if (!hasGroup(g)) return;
      specs.push({ url: chUrl(g, ch), label, channel: ch, color, xaxis: xa, yaxis: ya, group: g,
        legendgroup: label, showlegend: k === 1, dash: gi === 1 ? "dot" : (gi === 3 ? "dash" : undefined),
        // measured: a wide light band underneath; rigid dotted and reproduced thin on top, so a
        // close fit still shows all three
        width: gi === 0 ? 5 : (gi === 1 ? 2 : 1), opacity: gi === 0 ? 0.35 : 1 });
    });
    layout[`xaxis${k === 1 ? "" : k}`] = { title: r === 2 ? { text: "time [s]" } : undefined, matches: k === 1 ? undefined : "x" };
    layout[`yaxis${k === 1 ? "" : k}`] = { title: c === 0 ? { text: `${acc} [g]` } : undefined };
    const fit = fitNumbers(ch);
    const txt = fitText(fit);
    layout.annotations.push({ text: `<b>${plotText(ch)}</b>${txt ? " " + plotText(txt) : ""}`, xref: `${xa} domain`, yref: `${ya} domain`,
      x: 0.01, y: 1.0, xanchor: "left", yanchor: "bottom", showarrow: false, font: { size: 11 } });
  }));
  try {
    // opens on 2 s around the largest measured peak, so the three lines can be told apart:
    // the window's samples are read before the first draw (one draw, not the whole record
    // and then the window); double-click shows the whole record
    const p = await timePlot(div, specs, { layout: { ...layout, margin: { l: 64, r: 16, t: 30, b: 110 } }, height: 740,
      pointsFraction: 1 / 3, id: "plot-correlation", sharedX: true, openOn: peakWindow,
      onSeries: (got) => sec.appendChild(el("div", { class: "table-scroll wide" }, fitTable(got))) });
    if (p.range) div.dataset.window = `${p.range[0].toFixed(3)},${p.range[1].toFixed(3)}`;
  } catch (e) { plotError(div, `Could not draw the correlation plot: ${e.message}`); }
}

/** 2 s around the largest |measured| value of the whole record, or null for a short record
 * (known as soon as the measured group is in, before the other groups). */
async function peakWindow(specs, reads) {
  const measured = await Promise.all(reads.filter((_, i) => specs[i].group === "accel_measured"));
  let best = null;
  for (const series of measured) {
    series.y.forEach((v, i) => { if (best == null || Math.abs(v) > best[0]) best = [Math.abs(v), series.t[i]]; });
  }
  const t = measured[0]?.t ?? [];
  if (!best || !t.length || t[t.length - 1] - t[0] <= 4) return null;
  const lo = Math.max(t[0], Math.min(best[1] - 1, t[t.length - 1] - 2));
  return [lo, lo + 2];
}

function fitTable(p) {
  // extremes per channel and group, and the report's fit numbers when present
  const rows = [];
  for (const acc of ["A", "B", "C"]) for (const ax of AXES) {
    const ch = `${acc}_${ax}`;
    const row = { channel: ch };
    for (const { spec, series } of p.series.filter((s) => s.spec.channel === ch)) {
      let m = 0; for (const v of series.y) m = Math.max(m, Math.abs(v));
      row[`peak_${spec.group}`] = m;
      if (series.stats?.rms != null) row[`rms_${spec.group}`] = series.stats.rms;
    }
    const fit = fitNumbers(ch) || {};
    for (const [k, v] of Object.entries(fit)) if (typeof v === "number") row[`fit_${k}`] = v;
    rows.push(row);
  }
  const keys = Array.from(new Set(rows.flatMap((r) => Object.keys(r)))).filter((k) => k !== "channel");
  const label = (k) => (k.startsWith("fit_") ? (FIT_LABELS[k.slice(4)] ?? k.slice(4))
    : k.replace(/^peak_accel_/, "|peak| ").replace(/^rms_accel_/, "RMS ")).replace(/_/g, " ");
  const unit = (k) => (k.startsWith("peak") || k.startsWith("rms") ? " [g]" : "");
  return numbersTable(rows, [{ key: "channel", label: "Channel" }, ...keys.map((k) => ({ key: k, label: label(k) + unit(k), num: true }))]);
}

async function eulerSection() {
  if (!hasGroup("euler") && !hasGroup("motion")) return [];
  const sec = section("euler", "Euler angles: chassis and powertrain [deg]",
    "Left: chassis (from the rigid fit of the accelerometers). Right: powertrain on its mounts. Zoom is linked.");
  const both = hasGroup("euler") && hasGroup("motion");
  if (!both) sec.querySelector("h2").textContent = `Euler angles: ${hasGroup("euler") ? "chassis" : "powertrain"} [deg]`;
  if (!both) sec.querySelector("p").textContent = hasGroup("euler") ? "Chassis, from the rigid fit of the accelerometers."
    : "Powertrain on its mounts (this job has no drive-file report, so no chassis angles).";
  const row = el("div", { class: both ? "side-by-side" : "" });
  sec.appendChild(row);
  const a = el("div", {}), b = el("div", {});
  row.append(a, b);
  const names = ["roll", "pitch", "yaw"];
  const plots = await Promise.all([
    hasGroup("euler") ? figure(a, "plot-euler-chassis", "chassis Euler angles",
      names.map((n, i) => ({ url: chUrl("euler", n), label: `chassis ${n}`, channel: n, color: COLORS[i], units: "deg" })),
      { title: "chassis", ytitle: "[deg]", height: 280 }) : null,
    hasGroup("motion") ? figure(b, "plot-euler-powertrain", "powertrain Euler angles",
      names.map((n, i) => ({ url: chUrl("motion", n), label: `powertrain ${n}`, channel: n, color: COLORS[i], units: "deg" })),
      { title: "powertrain", ytitle: "[deg]", height: 280 }) : null,
  ]);
  linkZoom(plots.filter(Boolean));
  return plots;
}

function relativeLimit() {
  const r = report();
  const rel = r.relative_displacement ?? r.relative ?? {};
  const cand = [rel.limit_mm, rel.limit, r.relative_limit_mm, r.flex_limit_mm, r.params?.relative_limit_mm,
    r.params?.flex_limit_mm];
  return cand.find((x) => typeof x === "number") ?? null;
}

async function flexSection() {
  if (!hasGroup("flex") && !hasGroup("relative")) return;
  const sec = section("flex", "Flexible displacements and relative displacement between accelerometers [mm]",
    "What the rigid body cannot explain. The relative displacement between accelerometer pairs is drawn against its limit.");
  const flexCh = groupChannels("flex", ["A_x", "A_y", "A_z", "B_x", "B_y", "B_z", "C_x", "C_y", "C_z"]);
  const relCh = groupChannels("relative", ["AB", "AC", "BC"]);
  const limit = relativeLimit();
  const shapes = limit != null ? [limit, -limit].map((y) => ({ type: "line", xref: "paper", x0: 0, x1: 1, y0: y, y1: y,
    line: { color: "#c0392b", dash: "dash", width: 1 } })) : [];
  const plots = await Promise.all([
    hasGroup("flex") ? figure(sec, "plot-flex", "flexible displacements", flexCh.map((c, i) => ({ url: chUrl("flex", c.name),
      label: c.name, channel: c.name, color: COLORS[i % COLORS.length], units: c.units || "mm" })), { ytitle: "flexible [mm]", height: 300 }) : null,
    hasGroup("relative") ? figure(sec, "plot-relative", "relative displacements", relCh.map((c, i) => ({ url: chUrl("relative", c.name),
      label: c.name, channel: c.name, color: COLORS[i], units: c.units || "mm" })),
    { ytitle: "relative [mm]", height: 280, layout: { shapes, annotations: limit != null ? [{ text: `limit ±${fmt(limit)} mm`, xref: "paper", x: 1, y: limit, xanchor: "right", yanchor: "bottom", showarrow: false, font: { color: "#c0392b", size: 11 } }] : [] } }) : null,
  ]);
  linkZoom(plots.filter(Boolean));
}

async function driveSection() {
  if (!hasGroup("drive")) return;
  const sec = section("drive", "Drive file: displacements of the shaker attachment points [mm]",
    "Global frame, x rearward, y to the right, z up. Download it below in RPC III, MAT, CSV or DAC.");
  const chs = groupChannels("drive", ["A_x", "A_y", "A_z", "B_x", "B_y", "B_z", "C_x", "C_y", "C_z"]);
  await figure(sec, "plot-drive", "the drive file", chs.map((c, i) => ({ url: chUrl("drive", c.name), label: c.name,
    channel: c.name, color: COLORS[i % COLORS.length], units: c.units || "mm" })), { ytitle: "[mm]", height: 320 });
}

async function mountAccSection() {
  if (!hasGroup("motion")) return;
  const all = groupChannels("motion", []);
  let acc = all.filter((c) => /^acc_/.test(c.name));
  if (!all.length) acc = ["A", "B", "C"].flatMap((m) => AXES.map((a) => ({ name: `acc_${m}_${a}`, units: "mm/s^2" })));
  if (!acc.length) return;
  const sec = section("mount-acc", "Powertrain accelerations at the mount points [g]",
    "From the shaking simulation, converted from mm/s² to g.");
  await figure(sec, "plot-mount-acc", "mount-point accelerations", acc.map((c, i) => ({ url: chUrl("motion", c.name),
    label: c.name.replace(/^acc_/, ""), channel: c.name, color: COLORS[i % COLORS.length], units: "g", scale: 1 / G })),
  { ytitle: "[g]", height: 300, statsOpts: { units: "g" } });
}

function loadChannels() {
  const all = groupChannels("loads", []);
  // torque rods ([links]): F_<rod> [N] and L_<rod> [mm], plotted beside the mounts
  const rods = new Set(Object.keys(summary()?.shaking?.static_equilibrium?.link_force_n || {}));
  const isRod = (c) => rods.has(c.name.replace(/^[FL]_/, ""));
  const forces = all.filter((c) => /^F_/.test(c.name) && !isRod(c));
  const defl = all.filter((c) => /^defl_/.test(c.name));
  const rodForces = all.filter((c) => /^F_/.test(c.name) && isRod(c));
  const rodLengths = all.filter((c) => /^L_/.test(c.name) && isRod(c));
  if (all.length) return { forces, defl, rodForces, rodLengths };
  const f = fatigueRows().map((r) => ({ name: r.channel, units: r.units || "N" }));
  return { forces: f, defl: f.map((c) => ({ name: c.name.replace(/^F_/, "defl_"), units: "mm" })) };
}

/** Which mounts carry dynamic (Maxwell, slip, hydro) models: "A z: 2 Maxwell, hydro; …". */
function dynamicMountsNote(dyn) {
  const parts = Object.entries(dyn || {}).flatMap(([m, axes]) => Object.entries(axes).map(([a, d]) => `${m} ${a}: ${d}`));
  return el("p", { class: "small", id: "dynamic-mounts" }, parts.length
    ? `Dynamic mounts (mount-frame axes; other axes static springs and dashpots): ${parts.join("; ")}.`
    : "All mounts static: springs (or force–deflection curves) and dashpots, no dynamic models.");
}

async function bushingSection() {
  if (!hasGroup("loads")) return;
  const { forces, defl, rodForces = [], rodLengths = [] } = loadChannels();
  const sec = section("bushings", "Bushing deflections [mm] and loads [N]", "Zoom in one and the other follows.");
  sec.appendChild(dynamicMountsNote(summary().shaking?.dynamic_mounts));
  // small multiples: one panel per mount (x, y, z), one shared time axis (small_multiples.js)
  const d = perMountPlot(defl, "defl_", (n) => chUrl("loads", n), "deflection", "mm");
  const f = perMountPlot(forces, "F_", (n) => chUrl("loads", n), "force", "N");
  const plots = await Promise.all([
    figure(sec, "plot-deflections", "bushing deflections", d.specs, { layout: d.layout, height: d.height, sharedX: true }),
    figure(sec, "plot-loads", "bushing loads", f.specs, { layout: f.layout, height: f.height, sharedX: true, withDamage: true }),
    ...(rodForces.length ? [
      figure(sec, "plot-rod-lengths", "torque-rod length changes", rodLengths.map((c, i) => ({ url: chUrl("loads", c.name),
        label: `rod ${c.name.replace(/^L_/, "")}`, channel: c.name, color: COLORS[(i + 4) % COLORS.length], units: c.units || "mm" })),
      { ytitle: "length change L − L0 [mm]", height: 260 }),
      figure(sec, "plot-rod-loads", "torque-rod loads", rodForces.map((c, i) => ({ url: chUrl("loads", c.name),
        label: `rod ${c.name.replace(/^F_/, "")}`, channel: c.name, color: COLORS[(i + 4) % COLORS.length], units: c.units || "N" })),
      { ytitle: "axial force, tension + [N]", height: 260, withDamage: true }),
    ] : []),
  ]);
  linkZoom(plots.filter(Boolean));
}

async function rainflowSection() {
  if (!hasGroup("loads")) return;
  const { forces } = loadChannels();
  if (!forces.length) return;
  const sec = section("rainflow", "Rainflow count per load channel",
    "Cycle ranges of the selected mount force (ASTM E1049 rainflow, residue and gate as in the fatigue settings).");
  const sel = el("select", { id: "rainflow-channel", "aria-label": "load channel" }, forces.map((c) => el("option", { value: c.name }, c.name)));
  const mode = el("select", { id: "rainflow-mode", "aria-label": "histogram or matrix" },
    el("option", { value: "hist" }, "range histogram"), el("option", { value: "matrix" }, "range × mean matrix"));
  sec.appendChild(el("div", { class: "row no-print" }, el("label", {}, "Channel ", sel), el("label", {}, "Show ", mode)));
  const div = plotBox(sec, "plot-rainflow", "the rainflow count");
  const draw = async () => {
    const ch = sel.value;
    div.dataset.rendered = "false";
    try {
      // the server's count (same settings as the fatigue table), else counted here from the samples
      const srv = fatigue().rainflow?.[ch];
      let cycles = null, units = srv?.units || "N";
      if (!srv) {
        const full = await fetchFull(chUrl("loads", ch));
        cycles = rainflow(full.y);
        units = full.units || units;
      }
      const mids = (e) => e.slice(1).map((x, i) => (x + e[i]) / 2);
      let traces, layout;
      if (srv && mode.value === "hist") {
        const c = mids(srv.range_edges);
        traces = [{ type: "bar", x: c, y: srv.range_counts, width: (srv.range_edges[1] - srv.range_edges[0]) * 0.95,
          name: ch, marker: { color: COLORS[0] } }];
        layout = { xaxis: { title: { text: `range [${units}]` } }, yaxis: { title: { text: "cycles" }, type: "log" } };
      } else if (srv) {
        const m = srv.matrix;
        traces = [{ type: "heatmap", x: mids(m.mean_edges), y: mids(m.range_edges),
          z: m.counts.map((row) => row.map((v) => (v > 0 ? v : null))), colorscale: "Viridis", colorbar: { title: { text: "cycles" } } }];
        layout = { xaxis: { title: { text: `mean [${units}]` } }, yaxis: { title: { text: `range [${units}]` } } };
      } else if (mode.value === "hist") {
        const h = rangeHistogram(cycles);
        traces = [{ type: "bar", x: h.centers, y: h.counts, width: h.width * 0.95, name: ch, marker: { color: COLORS[0] } }];
        layout = { xaxis: { title: { text: `range [${units}]` } }, yaxis: { title: { text: "cycles" }, type: "log" } };
      } else {
        const m = rainflowMatrix(cycles);
        traces = [{ type: "heatmap", x: m.means, y: m.ranges, z: m.z, colorscale: "Viridis", colorbar: { title: { text: "cycles" } } }];
        layout = { xaxis: { title: { text: `mean [${units}]` } }, yaxis: { title: { text: `range [${units}]` } } };
      }
      await plotlyReady();
      div.querySelectorAll(".loading").forEach((n) => n.remove());
      await drawPlot(div, traces, baseLayout({ ...layout, height: 300, title: { text: ch, x: 0, font: { size: 13 } }, hovermode: "closest" }), PLOT_CONFIG);
      registerPlot("plot-rainflow", div);
    } catch (e) { plotError(div, `Could not count ${ch}: ${e.message}`); }
  };
  sel.addEventListener("change", draw);
  mode.addEventListener("change", draw);
  await draw();
}

async function fatigueSection() {
  const rows = fatigueRows();
  if (!rows.length) return;
  const f = fatigue();
  const settings = f.settings ?? rows[0]?.settings ?? {};
  const nEq = f.equivalent_cycles ?? 1e6;
  for (const r of rows) r.del = r.del ?? damageEquivalentLoad(r.pseudo_damage, settings, nEq);
  const sec = section("fatigue", "Fatigue: pseudo-damage and damage-equivalent load per mount force channel",
    `Settings: ${Object.entries(settings).map(([k, v]) => `${k} = ${v}`).join(", ") || "defaults"}. `
    + `DEL: the constant ${settings.measure === "amplitude" ? "amplitude" : "range"} doing this event's damage in N_eq = ${fmt(nEq, 3)} cycles.`);
  const div = plotBox(sec, "plot-fatigue", "fatigue bars");
  const side = el("div", {});
  sec.appendChild(side);
  await plotlyReady();
  div.querySelectorAll(".loading").forEach((n) => n.remove());
  await sizedNewPlot(div, [{ type: "bar", x: rows.map((r) => r.channel), y: rows.map((r) => r.pseudo_damage),
    marker: { color: COLORS[0] }, name: "pseudo-damage", text: rows.map((r) => fmt(r.pseudo_damage, 3)), textposition: "outside" }],
  baseLayout({ height: 300, yaxis: { type: "log", title: { text: "pseudo-damage [-]" } }, hovermode: "closest" }), PLOT_CONFIG);
  registerPlot("plot-fatigue", div);
  const ftable = side.appendChild(numbersTable(rows, [{ key: "channel", label: "Channel" }, { key: "units", label: "Units" },
    { key: "cycles", label: "Cycles", num: true }, { key: "max_range", label: "Max range", num: true },
    { key: "del", label: `DEL [${rows[0]?.units || "N"}] (N_eq ${fmt(nEq, 3)})`, num: true },
    { key: "pseudo_damage", label: "Pseudo-damage [-]", num: true }, { key: "rms", label: "RMS", num: true },
    { key: "max", label: "Max", num: true }, { key: "min", label: "Min", num: true }]));
  ftable.id = "fatigue-table";
  const corr = asList(f.correlation).map((c) => ({ ...c, simName: chName(c.sim), testName: chName(c.test) }));
  if (corr.length) {
    const keys = ["pseudo_damage_ratio", "rms_ratio", "max_ratio", "min_ratio", "max_range_ratio", "nrmse", "correlation"]
      .filter((k) => corr.some((c) => typeof c[k] === "number"));
    sec.appendChild(el("h3", {}, "Simulation vs test"));
    sec.appendChild(numbersTable(corr, [{ key: "simName", label: "Simulated" }, { key: "testName", label: "Measured channel" },
      ...keys.map((k) => ({ key: k, label: k.replace(/_/g, " "), num: true }))])).id = "simtest-table";
    await plotlyReady();
    for (const [i, c] of corr.entries()) {
      if (!c.psd && !c.histogram) continue;
      const div = plotBox(sec, `plot-simtest-${i}`, `simulation vs test ${c.simName}`);
      div.querySelectorAll(".loading").forEach((n) => n.remove());
      const traces = [];
      if (c.psd) {
        traces.push({ type: "scatter", mode: "lines", x: c.psd.frequency_hz, y: c.psd.sim, name: `${c.simName} simulated`, line: { color: COLORS[0], width: 1 } });
        traces.push({ type: "scatter", mode: "lines", x: c.psd.frequency_hz, y: c.psd.test, name: `channel ${c.testName} measured`, line: { color: COLORS[1], width: 1 } });
      }
      if (c.histogram) {
        const e = c.histogram.range_edges;
        traces.push({ type: "scatter", mode: "lines", line: { shape: "hv", color: COLORS[0] }, x: e.slice(0, -1), y: c.histogram.sim_exceedance, xaxis: "x2", yaxis: "y2", showlegend: false, name: "simulated" });
        traces.push({ type: "scatter", mode: "lines", line: { shape: "hv", color: COLORS[1] }, x: e.slice(0, -1), y: c.histogram.test_exceedance, xaxis: "x2", yaxis: "y2", showlegend: false, name: "measured" });
      }
      const units = c.histogram?.units || "N";
      await sizedNewPlot(div, traces, baseLayout({ height: 300, hovermode: "closest", grid: { rows: 1, columns: 2, pattern: "independent" },
        xaxis: { type: "log", title: { text: "frequency [Hz]" } }, yaxis: { type: "log", title: { text: `PSD [${c.psd?.units || ""}]` } },
        xaxis2: { title: { text: `range [${units}]` } }, yaxis2: { type: "log", title: { text: "cycles ≥ range" } },
        title: { text: `${c.simName} vs channel ${c.testName}`, x: 0, font: { size: 13 } } }), PLOT_CONFIG);
      registerPlot(div.id, div);
    }
  }
}

/** A channel named by a string or by a fatigue row ({channel, …}). */
function chName(x) { return x && typeof x === "object" ? (x.channel ?? x.name ?? "") : (x ?? ""); }

function modalSection() {
  const m = modesOf();
  if (!m) return;
  const sec = section("modes", "Rigid-body modes of the powertrain on its mounts",
    "Natural frequencies, damping and the share of kinetic energy in each direction (decoupling).");
  const dirs = m.directions ?? ["x", "y", "z", "rx", "ry", "rz"];
  const list = asList(m.modes).length ? asList(m.modes)
    : asList(m.frequencies_hz ?? m.frequencies).map((f, i) => ({ mode: i + 1, frequency_hz: f }));
  const rows = list.map((md, i) => {
    const r = { mode: md.mode ?? i + 1, f: md.frequency_hz ?? md.frequency, zeta: md.damping_ratio,
      dominant: md.dominant ?? "", decoupling: md.decoupling_percent, tra: md.tra_angle_deg };
    const e = md.energy_percent ?? md.energy ?? {};
    dirs.forEach((d, j) => { r[`e${j}`] = Array.isArray(e) ? e[j] : e[d]; });
    return r;
  });
  rows.forEach((r) => { r.note = r.zeta != null && r.zeta >= 1 ? "overdamped (ζ ≥ 1): no oscillation" : ""; });
  sec.appendChild(numbersTable(rows, [{ key: "mode", label: "Mode" }, { key: "f", label: "Undamped natural frequency [Hz]", num: true, fixed: 2 },
    { key: "zeta", label: "Damping ratio ζ [-]", num: true, fixed: 3 }, { key: "note", label: "Note" }, { key: "dominant", label: "Dominant" },
    { key: "decoupling", label: "Decoupling [%]", num: true, fixed: 1 },
    ...dirs.map((d, j) => ({ key: `e${j}`, label: `${d} [%]`, num: true, fixed: 1 })),
    { key: "tra", label: "Angle to TRA [deg]", num: true, fixed: 1 }]));
  const tra = m.torque_roll_axis;
  if (tra && typeof tra === "object") {
    sec.appendChild(el("p", { class: "small" }, `Torque-roll axis direction (${asList(tra.direction).map((x) => fmt(x, 3)).join(", ")}); `
      + `closest mode ${tra.closest_mode ?? "–"} at ${fmt(tra.angle_deg, 3)} deg.`));
  }
}

function downloadsBox() {
  const box = $("#downloads");
  box.innerHTML = "";
  box.appendChild(el("h3", {}, "Downloads"));
  const whats = [["drive", "Drive file"], ["loads", "Mount loads"], ["motion", "Powertrain motion"]];
  const formats = [["rsp", "RPC III"], ["mat", "MAT"], ["csv", "CSV"], ["dac", "DAC (zip)"]];
  const tbl = el("table", { class: "grid" });
  for (const [what, label] of whats) {
    if (!hasGroup(what)) continue;
    tbl.appendChild(el("tr", {}, el("th", {}, label), formats.map(([f, fl]) => el("td", {},
      el("a", { href: `/api/jobs/${jobId}/download?what=${what}&format=${f}`, class: "dl", dataset: { what, format: f },
        onclick: (e) => { e.preventDefault(); download(e.currentTarget.getAttribute("href"), `job${jobId}_${what}.${f === "dac" ? "zip" : f}`).catch((err) => status($("#job-status"), `Download failed: ${err.message}`, "error")); } }, fl)))));
  }
  box.appendChild(tbl);
  box.appendChild(el("p", { class: "small" }, el("a", { href: `/api/jobs/${jobId}/result`, target: "_blank", rel: "noopener" }, "result as JSON")));
}

// ---------------------------------------------------------------- the job itself

function facts(j, names) {
  const dl = $("#job-facts");
  dl.innerHTML = "";
  const start = parseTime(j.started_at), end = parseTime(j.finished_at);
  const items = [["Status", j.status], ["Kind", j.kind], ["Event", names.event], ["Vehicle", names.vehicle],
    ["Powertrain", names.powertrain], ["Parameters", names.params], ["Batch", j.batch_id],
    ["Started", start ? fmtLocalTime(start) : null], ["Elapsed", start ? fmtDuration(((end ?? Date.now()) - start) / 1000) : null],
    ["Attempts", j.attempts], ["Worker", j.worker_id]];
  for (const [k, v] of items) if (v != null && v !== "") dl.append(el("dt", {}, k), el("dd", {}, String(v)));
}

/**
 * The names of the job's inputs. The job row carries the event's, the vehicle's and the
 * powertrain's (`event_name`, …); the parameter set's, and any a server without them does
 * not send, are asked for (once `after` has settled: the plots' reads go first). `known`:
 * only what the job row has, no request (the parameter set then left out).
 */
async function names(j, { after = null, known = false } = {}) {
  const get = async (url) => { await after; try { return await api(url); } catch (e) { return null; } };
  const one = (name, id, url) => {
    if (id == null) return null;
    if (name !== undefined) return name != null ? { name, id } : null;   // null: the row is gone
    return known ? undefined : get(url);
  };
  const [ev, veh, pt, par] = await Promise.all([
    one(j.event_name, j.event_id, `/api/events/${j.event_id}`),
    one(j.vehicle_name, j.vehicle_id, `/api/vehicles/${j.vehicle_id}`),
    one(j.powertrain_name, j.powertrain_id, `/api/powertrains/${j.powertrain_id}`),
    one(undefined, j.params_id, `/api/drivefile-params/${j.params_id}`)]);
  const n = (x, id) => (x === undefined ? null : x ? `${x.name ?? ""} (#${x.id ?? id})` : (id != null ? `#${id}` : null));
  return { event: n(ev, j.event_id), vehicle: n(veh, j.vehicle_id), powertrain: n(pt, j.powertrain_id),
    params: j.params_id != null ? n(par, j.params_id) : (j.kind === "shake" ? null : (j.options?.preset ? `preset ${j.options.preset}` : "default preset")) };
}

async function waitForJob() {
  const bar = $("#job-progress");
  const show = (j) => {
    const p = Math.min(1, Number(j.progress) || 0);
    bar.hidden = false;
    $(".bar", bar).style.width = `${(100 * p).toFixed(1)}%`;
    bar.dataset.value = (100 * p).toFixed(1);
    $(".label", bar).textContent = `${(100 * p).toFixed(0)} % · ${j.message ?? j.status}`;
    status($("#job-status"), `Job is ${j.status}: the results appear here when it is done.`);
  };
  // with its result when it has succeeded: the job and the result in one round trip, sent
  // before this module had loaded (job_first_read.js); a refusal for want of a token is asked
  // again, now that the token box listens for it
  job = await firstRead.catch((e) => (e.status === 401 ? api(`/api/jobs/${jobId}?include=result`) : Promise.reject(e)));
  if (!FINAL_STATUSES.has(job.status)) {
    show(job);
    await untilJobDone(jobId, show);  // pushed by the progress stream (polling ≥ 2 s if down)
    job = await api(`/api/jobs/${jobId}?include=result`);
  }
  bar.hidden = true;
  return job;
}

const FINAL_STATUSES = new Set(["succeeded", "failed", "cancelled"]);

async function start() {
  reg.startAt = performance.now();
  initTokenWidget();
  $("#print-btn").addEventListener("click", () => window.print());
  const resizeAll = () => { if (window.Plotly) { document.querySelectorAll(".js-plotly-plot").forEach((d) => Plotly.Plots.resize(d)); } };
  window.addEventListener("beforeprint", () => { document.querySelectorAll("details").forEach((d) => { d.open = true; }); resizeAll(); });
  window.addEventListener("afterprint", resizeAll);
  $("#job-title").textContent = `Job #${jobId}`;
  document.title = `VMAST — job ${jobId}`;
  // style and lay out the page skeleton now, while the job is on its way, so that the
  // sections' first layout (their plots' widths) is only the sections
  void $("#sections").clientWidth;
  try {
    await waitForJob();
  } catch (e) {
    status($("#job-status"), `Could not load job ${jobId}: ${e.message}`, "error");
    reg.ready = true;
    return;
  }
  // the page will draw: plotly.min.js (preloaded) is compiled while the sections are built
  // below; it runs after this task, which ends with the plots' reads sent (timePlot)
  if (job.status === "succeeded") loadPlotly().catch(() => {});   // (a failure: each plot says so)
  // the names of the inputs and the result are independent: fetch them together
  // (a server without ?include=result: the result on its own)
  const resultP = job.status !== "succeeded" ? null : (job.result ? Promise.resolve({ r: job.result })
    : api(`/api/jobs/${jobId}/result`).then((r) => ({ r }), (e) => ({ e })));
  // the facts box: at once with the names the job row carries, again when the rest have
  // come — asked for, as the disk use, once the plots have their data (`plotsDone`)
  let plotsDone = null;
  const plotsDrawn = new Promise((resolve) => { plotsDone = resolve; });
  let allNames = false;
  const showFacts = (nm, all = true) => {
    if (allNames) return;
    allNames = all;
    facts(job, nm);
    $("#job-subtitle").textContent = [nm.event, nm.powertrain].filter(Boolean).join(" · ");
  };
  const succeeded = job.status === "succeeded";
  if (succeeded) names(job, { known: true }).then((nm) => showFacts(nm, false));
  const namesP = names(job, { after: succeeded ? plotsDrawn : null }).then(showFacts);
  if (succeeded) plotsDrawn.then(() => jobStorageBox(jobId, job));
  else jobStorageBox(jobId, job);
  if (!succeeded) {
    status($("#job-status"), job.status === "failed" ? `This job failed: ${job.error || job.message || "no message"}` : `This job was ${job.status}.`, "error");
    await namesP;
    reg.ready = true;
    return;
  }
  status($("#job-status"), "Loading the results…");
  const got = await resultP;
  if (got.e) {
    status($("#job-status"), `Could not load the results: ${got.e.message}`, "error");
    plotsDone();
    reg.ready = true;
    return;
  }
  result = got.r;
  result.groups = Object.fromEntries(asList(job.results).map((r) => [r.group, r]));
  const reportSec = report() && Object.keys(report()).length ? reportSection() : null;
  // sections in reading order; their plots load in parallel
  const tasks = [correlationGrid(), eulerSection(), flexSection(), driveSection(), mountAccSection(),
    bushingSection(), rainflowSection(), fatigueSection()].map((t) => t.catch((e) => console.warn(e)));
  // the plots ask for their channels first (the timers that send their reads are set as the
  // plots resume, before this resumes); the tables without a plot are built after that,
  // while the answers and plotly.min.js are on their way
  await null;
  await new Promise((resolve) => { setTimeout(resolve, 0); });
  downloadsBox();
  reportSec?.fill();
  modalSection();
  await Promise.all(tasks);
  const failed = document.querySelectorAll('.plot[data-rendered="error"]').length;
  status($("#job-status"), failed ? `${failed} figure(s) could not be drawn; see the messages in their sections.` : "", failed ? "error" : "ok");
  reg.ready = true;
  reg.readyAt = performance.now();
  plotsDone();
  await namesP.catch((e) => console.warn(e));
  reg.factsReady = true;
}

start();
