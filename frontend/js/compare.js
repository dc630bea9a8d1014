// Design comparison (/compare?batch_id=…&schedule_id=…&baseline_design=…, or ?job_ids=…):
// jobs paired by event, each design against the baseline design on the same event, and the
// damage-equivalent load (DEL) over a duty-cycle schedule. The numbers come from
// GET /api/compare (backend/services/compare.py); compare_model.js shapes them for the page.

import { api, asList } from "./api.js";
import { $, $all, el, fmt, initTokenWidget, plotRegistry, status } from "./util.js";
import { COLORS, PLOT_CONFIG, baseLayout, plotText, plotlyReady, registerPlot, drawPlot,
  sizedNewPlot } from "./plots.js";
import { normalizeCompare, pairedModel } from "./compare_model.js";

/* global Plotly */

const reg = plotRegistry();
const state = { jobs: [], schedules: [], model: null, raw: null, query: {} };

const IMPLIED = "";   // the schedule option "each event once"

// ---------------------------------------------------------------- choosing what to compare

function batchesOf(jobs) {
  const by = new Map();
  for (const j of jobs) {
    if (j.batch_id == null || j.kind === "drivefile") continue;
    const b = by.get(j.batch_id) || { id: j.batch_id, jobs: [] };
    b.jobs.push(j);
    by.set(j.batch_id, b);
  }
  return Array.from(by.values()).sort((a, b) => b.id - a.id);
}

function fillBatches() {
  const sel = $("#batch");
  sel.innerHTML = "";
  sel.appendChild(el("option", { value: "" }, "— choose a batch —"));
  for (const b of batchesOf(state.jobs)) {
    const ok = b.jobs.filter((j) => j.status === "succeeded").length;
    const evs = new Set(b.jobs.map((j) => j.event_id)).size;
    const pts = new Set(b.jobs.map((j) => j.powertrain_id)).size;
    sel.appendChild(el("option", { value: b.id, disabled: ok === 0 },
      `batch ${b.id}: ${ok}/${b.jobs.length} jobs done (${evs} event${evs === 1 ? "" : "s"} × ${pts} design${pts === 1 ? "" : "s"})`));
  }
  const want = state.query.batch_id;
  if (want && !Array.from(sel.options).some((o) => o.value === want)) {
    sel.appendChild(el("option", { value: want }, `batches ${want.split(",").join(", ")}`));
  }
  if (want) sel.value = want;
}

function fillJobList(names) {
  const box = $("#job-list");
  box.innerHTML = "";
  const picked = new Set((state.query.job_ids || "").split(",").filter(Boolean));
  const done = state.jobs.filter((j) => j.status === "succeeded" && j.kind !== "drivefile").sort((a, b) => b.id - a.id);
  if (!done.length) box.appendChild(el("p", { class: "small" }, "No finished jobs with mount loads yet."));
  for (const j of done) {
    box.appendChild(el("label", { class: "check" }, el("input", { type: "checkbox", value: j.id, checked: picked.has(String(j.id)) }),
      ` #${j.id} `, el("span", { class: "small" }, `${names.events.get(j.event_id) ?? `event ${j.event_id}`} · ${names.pts.get(j.powertrain_id) ?? `powertrain ${j.powertrain_id}`} · batch ${j.batch_id ?? "–"}`)));
  }
}

function fillSchedules() {
  const sel = $("#schedule");
  const keep = state.query.schedule_id ?? sel.value;
  sel.innerHTML = "";
  sel.appendChild(el("option", { value: IMPLIED }, "each event once"));
  for (const s of state.schedules) {
    const n = asList(s.data?.events).length;
    sel.appendChild(el("option", { value: s.id }, `#${s.id} ${s.name}${s.version > 1 ? ` v${s.version}` : ""} (${n} event${n === 1 ? "" : "s"})`));
  }
  sel.value = keep && state.schedules.some((s) => String(s.id) === String(keep)) ? String(keep) : IMPLIED;
}

function fillBaseline(model) {
  const sel = $("#baseline");
  sel.innerHTML = "";
  const seen = new Set();
  for (const c of model.columns) {
    if (seen.has(c.design.powertrain_id)) continue;
    seen.add(c.design.powertrain_id);
    sel.appendChild(el("option", { value: c.design.powertrain_id }, c.design.label));
  }
  sel.value = String(state.raw.baseline_design ?? "");
}

function queryString() {
  const q = new URLSearchParams();
  for (const [k, v] of Object.entries(state.query)) if (v !== undefined && v !== null && v !== "") q.set(k, v);
  return q.toString();
}

// ---------------------------------------------------------------- drawing

/**
 * A plot's height [px], also set on its div: Plotly's responsive resize re-sizes a plot to its
 * div, so the div must carry the height (else a window resize shrinks it to the CSS minimum).
 */
function sized(id, height) {
  document.getElementById(id).style.height = `${height}px`;
  return height;
}

const units = (m, ch) => m.channels.find((c) => c.channel === ch)?.units || "N";

function columnsTable(m) {
  const t = $("#columns-table");
  t.innerHTML = "";
  t.appendChild(el("thead", {}, el("tr", {}, ["Column", "Design (version)", "Derived from", "Parameter set", "Vehicle", "Compared as"].map((h) => el("th", {}, h)))));
  t.appendChild(el("tbody", {}, m.columns.map((c, i) => el("tr", { dataset: { column: c.key } },
    el("td", {}, el("span", { class: "swatch", style: `background:${COLORS[i % COLORS.length]}` }), ` ${i + 1}`),
    el("td", {}, c.design.label),
    el("td", {}, c.design.derived_from_id != null ? `#${c.design.derived_from_id}` : "–"),
    el("td", {}, c.parameterSet), el("td", {}, c.vehicle),
    el("td", {}, c.baseline ? "baseline" : (c.baselineLabel ? `design varies vs ${c.baselineLabel}` : "no baseline in this group"))))));
}

function delTable(m) {
  const t = $("#del-table");
  t.innerHTML = "";
  t.appendChild(el("thead", {},
    el("tr", {}, el("th", { rowspan: 2 }, "Channel"), m.delRows.map((r) => el("th", { colspan: 2, class: "num" }, r.label))),
    el("tr", {}, m.delRows.flatMap((r) => [el("th", { class: "num" }, `DEL [${units(m, m.channels[0]?.channel)}]`),
      el("th", { class: "num" }, r.baseline ? "baseline" : "ratio")]))));
  t.appendChild(el("tbody", {}, m.channels.map((c) => el("tr", { dataset: { channel: c.channel } }, el("td", {}, `${c.channel} [${c.units}]`),
    m.delRows.flatMap((r) => {
      const cell = r.cells[c.channel];
      return [el("td", { class: "num", dataset: { del: cell?.del ?? "" } }, fmt(cell?.del)),
        el("td", { class: "num" }, r.baseline ? "1" : fmt(cell?.ratio, 3))];
    })))));
}

async function delPlot(m) {
  const nEq = m.schedule?.equivalent_cycles ?? 1e6;
  const chans = m.channels.map((c) => c.channel);
  const nBars = chans.length * m.delRows.length;
  const traces = m.delRows.map((r, i) => ({
    type: "bar", name: plotText(r.label), x: chans, y: chans.map((c) => r.cells[c]?.del ?? null),
    marker: { color: COLORS[i % COLORS.length] },
    text: chans.map((c) => (r.baseline ? "" : (r.cells[c]?.ratio != null ? `×${fmt(r.cells[c].ratio, 3)}` : ""))),
    // many narrow bars: vertical labels (they fit the bar's width); none where nothing fits
    textposition: "outside", cliponaxis: false, textfont: { size: 11 }, textangle: nBars > 24 ? -90 : 0,
    constraintext: nBars > 24 ? "none" : "both",
    hovertemplate: `%{x}: DEL %{y:.4g} ${units(m, chans[0])}<extra>${plotText(r.label)}</extra>`,
  }));
  await drawPlot("plot-del", traces, baseLayout({
    barmode: "group", height: sized("plot-del", 420), hovermode: "closest", bargap: 0.25,
    uniformtext: { minsize: 9, mode: "hide" },
    margin: { l: 70, r: 20, t: nBars > 24 ? 50 : 30, b: 60 },
    yaxis: { title: { text: `DEL [${units(m, chans[0])}] (range, N_eq = ${fmt(nEq, 3)})` }, automargin: true, rangemode: "tozero" },
    xaxis: { title: { text: "mount force channel" }, automargin: true },
    legend: { orientation: "h", x: 0, y: 1.02, yanchor: "bottom" },
  }), PLOT_CONFIG);
  $("#plot-del").dataset.bars = String(nBars);
  registerPlot("plot-del", $("#plot-del"));
}

async function eventPlots(m) {
  const box = $("#event-plots");
  for (const d of $all(".plot", box)) if (d.data) Plotly.purge(d);
  box.innerHTML = "";
  const chans = m.channels.map((c) => c.channel);
  // every figure first, so that the grid has its final columns before Plotly measures them
  const figs = m.events.map((ev, i) => {
    const id = `plot-event-${i}`;
    const fig = el("figure", { class: "multiple", dataset: { event: ev.event } },
      el("figcaption", {}, el("strong", {}, ev.label), ev.baselineLabel ? ` — DEL ratio to ${ev.baselineLabel}` : " — no baseline design here"),
      el("div", { id, class: "plot" }));
    box.appendChild(fig);
    return { ev, id, fig };
  });
  const colorOf = (key) => COLORS[m.columns.findIndex((c) => c.key === key) % COLORS.length];
  for (const { ev, id, fig } of figs) {
    if (!ev.ratios.length) {
      fig.appendChild(el("p", { class: "small" }, "Only the baseline design ran this event."));
      continue;
    }
    const traces = ev.ratios.map((r) => ({
      type: "bar", name: plotText(r.label), x: chans, y: chans.map((c) => r.values[c]),
      // labels inside the bar top: clear of the dashed line at 1 and of the neighbours
      marker: { color: colorOf(r.key) }, text: chans.map((c) => fmt(r.values[c], 3)),
      textposition: "inside", insidetextanchor: "end", textangle: 0, textfont: { size: 10, color: "#fff" },
      hovertemplate: `${plotText(ev.event)} · %{x}: %{y:.4g}<extra>${plotText(r.label)}</extra>`,
    }));
    const ys = traces.flatMap((t) => t.y).filter((v) => typeof v === "number");
    const top = Math.max(1.2, ...ys) * 1.15;
    await sizedNewPlot(id, traces, baseLayout({
      barmode: "group", height: sized(id, 300), hovermode: "closest", showlegend: ev.ratios.length > 1,
      uniformtext: { minsize: 8, mode: "hide" }, margin: { l: 64, r: 12, t: 16, b: 56 },
      yaxis: { title: { text: "DEL ratio to baseline [-]" }, range: [0, top], automargin: true },
      xaxis: { title: { text: "mount force channel" }, automargin: true },
      shapes: [{ type: "line", xref: "paper", x0: 0, x1: 1, y0: 1, y1: 1, layer: "below", line: { color: "#333", dash: "dash", width: 1 } }],
    }), PLOT_CONFIG);
    registerPlot(id, $(`#${id}`));
  }
}

async function sharesPlots(m) {
  const events = m.scheduleEvents;
  const box = $("#share-plots");
  for (const d of $all(".js-plotly-plot", box)) Plotly.purge(d);
  box.innerHTML = "";
  // one small stacked-bar plot per design column (x: channel, stacked: events)
  const figs = m.columns.map((c, i) => {
    const id = `plot-shares-${i}`;
    const fig = el("figure", { class: "multiple", dataset: { column: c.key } },
      el("figcaption", {}, el("strong", {}, c.label)), el("div", { id, class: "plot" }));
    box.appendChild(fig);
    return { c, id };
  });
  for (const { c, id } of figs) {
    const rows = m.shares.filter((r) => r.key === c.key);
    const traces = events.map((e, i) => ({
      type: "bar", name: e, x: rows.map((r) => r.channel), y: rows.map((r) => r.shares[e] ?? null),
      marker: { color: COLORS[(i + 3) % COLORS.length] }, legendgroup: e,
      hovertemplate: `${e}: %{y:.1f} %<extra>%{x}</extra>`,
    }));
    await sizedNewPlot(id, traces, baseLayout({
      barmode: "stack", height: sized(id, 300), hovermode: "closest",
      margin: { l: 64, r: 12, t: 30, b: 56 },
      yaxis: { title: { text: "share of schedule damage [%]" }, range: [0, 100], automargin: true },
      xaxis: { title: { text: "mount force channel" }, automargin: true },
      legend: { orientation: "h", x: 0, y: 1.02, yanchor: "bottom", traceorder: "normal" },
    }), PLOT_CONFIG);
    registerPlot(id, $(`#${id}`));
  }
  const t = $("#shares-table");
  t.innerHTML = "";
  t.appendChild(el("thead", {}, el("tr", {}, el("th", {}, "Design"), el("th", {}, "Channel"),
    events.map((e) => el("th", { class: "num" }, `${e} [%]`)), el("th", { class: "num" }, "total [%]"))));
  t.appendChild(el("tbody", {}, m.shares.map((r) => el("tr", {}, el("td", {}, r.label), el("td", {}, r.channel),
    events.map((e) => el("td", { class: "num" }, r.shares[e] == null ? "–" : r.shares[e].toFixed(1))),
    el("td", { class: "num", dataset: { total: r.total ?? "" } }, r.total == null ? "–" : r.total.toFixed(1))))));
}

async function drawSimTest(ids) {
  const data = normalizeCompare(await api(`/api/compare?job_ids=${ids.join(",")}`));
  const st = data.simtest;
  if (!st.length) return;
  $("#simtest").hidden = false;
  const nm = (x) => (x && typeof x === "object" ? (x.channel ?? x.name ?? "") : x);
  const lab = (r) => plotText(`${nm(r.sim) ?? r.channel} vs channel ${nm(r.test) ?? "test"}${r.job_id ? ` (#${r.job_id})` : ""}`);
  const keys = ["pseudo_damage_ratio", "rms_ratio", "max_ratio", "min_ratio", "max_range_ratio", "nrmse", "correlation"]
    .filter((k) => st.some((r) => typeof r[k] === "number"));
  const rk = keys.filter((k) => /ratio/.test(k) && k !== "min_ratio");
  await drawPlot("plot-simtest", rk.map((k, i) => ({ type: "bar", name: k.replace(/_/g, " "), x: st.map(lab), y: st.map((r) => r[k]), marker: { color: COLORS[i % COLORS.length] } })),
    baseLayout({ barmode: "group", height: sized("plot-simtest", 340), hovermode: "closest", yaxis: { type: "log", title: { text: "simulation / test [-]" }, automargin: true },
      xaxis: { automargin: true } }), PLOT_CONFIG);
  registerPlot("plot-simtest", $("#plot-simtest"));
  const box = $("#simtest-table");
  box.innerHTML = "";
  box.appendChild(el("table", { class: "grid numbers" },
    el("thead", {}, el("tr", {}, el("th", {}, "Pair"), keys.map((k) => el("th", { class: "num" }, k.replace(/_/g, " "))))),
    el("tbody", {}, st.map((r) => el("tr", {}, el("td", {}, lab(r)), keys.map((k) => el("td", { class: "num" }, fmt(r[k]))))))));
}

function showSections(on) {
  for (const id of ["#del", "#per-event", "#shares"]) $(id).hidden = !on;
}

async function load() {
  const qs = queryString();
  window.history.replaceState(null, "", `/compare${qs ? "?" + qs : ""}`);
  if (!state.query.batch_id && !state.query.job_ids) {
    status($("#compare-status"), "Choose a batch (or pick finished jobs) to compare.");
    showSections(false);
    reg.ready = true;
    return;
  }
  status($("#compare-status"), "Comparing…");
  reg.ready = false;
  try {
    state.raw = await api(`/api/compare?${qs}&paired=true`);
  } catch (e) {
    status($("#compare-status"), `Could not compare: ${e.message}`, "error");
    showSections(false);
    reg.ready = true;
    return;
  }
  const m = state.model = pairedModel(state.raw);
  fillBaseline(m);
  const s = m.settings || {};
  const sch = m.schedule || {};
  $("#settings").textContent = `Fatigue settings: k = ${s.k}, ref = ${s.ref} N, ${s.measure}, residue ${s.residue}, gate ${s.gate} N. `
    + `Schedule: ${sch.implied ? "each event once" : `#${sch.id} ${sch.name}${sch.version > 1 ? ` v${sch.version}` : ""}`} `
    + `(${asList(sch.events).map((e) => `${e.event} × ${fmt(e.repeats, 6)}`).join(", ")}; combine ${sch.combine}; N_eq = ${fmt(sch.equivalent_cycles, 3)}).`;
  const notes = [...m.warnings, ...m.skipped.map((x) => `job #${x.job_id} left out: ${x.reason}`)];
  $("#compare-warnings").hidden = !notes.length;
  $("#compare-warnings").textContent = notes.join(" · ");
  columnsTable(m);
  $("#del-note").textContent = `DEL: the constant ${s.measure === "amplitude" ? "amplitude" : "range"} doing the schedule's damage in N_eq = ${fmt(sch.equivalent_cycles, 3)} cycles; `
    + `ratio = design / baseline design under the same vehicle and parameter set (damage ratio = DEL ratio^k, k = ${s.k}).`;
  showSections(true);
  status($("#compare-status"), `${m.columns.length} design column${m.columns.length === 1 ? "" : "s"} × ${m.events.length} event${m.events.length === 1 ? "" : "s"}`
    + `${m.varies.length ? `; varies: ${m.varies.join(", ").replace("parameter_set", "parameter set")}` : ""}.`, "ok");
  await plotlyReady();
  delTable(m);
  await delPlot(m);
  await eventPlots(m);
  await sharesPlots(m);
  const measured = asList(state.raw.jobs).filter((j) => j.measured_loads).map((j) => j.job_id);
  $("#simtest").hidden = true;
  if (measured.length) {
    try { await drawSimTest(asList(state.raw.jobs).map((j) => j.job_id)); } catch (e) { status($("#compare-status"), `Simulation vs test: ${e.message}`, "error"); }
  }
  reg.ready = true;
  reg.readyAt = performance.now();
}

async function loadSchedules() {
  try { state.schedules = asList(await api("/api/schedules")); } catch (e) { state.schedules = []; }
  fillSchedules();
}

async function uploadSchedule(file) {
  const text = await file.text();
  try {
    const created = await api("/api/schedules", { method: "POST", body: text, headers: { "Content-Type": "application/toml" } });
    state.query.schedule_id = String(created.id);
    await loadSchedules();
    await load();
  } catch (e) {
    status($("#compare-status"), `${file.name}: ${e.message}`, "error");
  }
}

async function start() {
  initTokenWidget();
  const q = new URLSearchParams(window.location.search);
  for (const k of ["batch_id", "job_ids", "schedule_id", "baseline_design"]) if (q.get(k)) state.query[k] = q.get(k);
  const [jobs, events, pts] = await Promise.all([
    api("/api/jobs").catch(() => []), api("/api/events").catch(() => []), api("/api/powertrains").catch(() => [])]);
  state.jobs = asList(jobs, "jobs");
  const names = { events: new Map(asList(events, "events").map((e) => [e.id, e.name])),
    pts: new Map(asList(pts).map((p) => [p.id, `${p.name} v${p.version}`])) };
  fillBatches();
  fillJobList(names);
  await loadSchedules();
  $("#batch").addEventListener("change", (e) => {
    state.query = { batch_id: e.target.value, schedule_id: $("#schedule").value };
    load();
  });
  $("#jobs-apply").addEventListener("click", () => {
    const ids = $all("#job-list input:checked").map((i) => i.value);
    state.query = { job_ids: ids.join(","), schedule_id: $("#schedule").value };
    $("#batch").value = "";
    load();
  });
  $("#baseline").addEventListener("change", (e) => { state.query.baseline_design = e.target.value; load(); });
  $("#schedule").addEventListener("change", (e) => { state.query.schedule_id = e.target.value; load(); });
  $("#schedule-file").addEventListener("change", (e) => { const f = e.target.files[0]; if (f) uploadSchedule(f); e.target.value = ""; });
  await load();
}

start();
