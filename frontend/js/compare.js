// Design comparison (/compare?job_ids=1,2,…): grouped bars of pseudo-damage per mount force
// channel across designs and events (log axis), ratios to a chosen baseline, sim vs test.

import { api } from "./api.js";
import { $, el, fmt, initTokenWidget, plotRegistry, status } from "./util.js";
import { COLORS, PLOT_CONFIG, baseLayout, plotlyReady, registerPlot } from "./plots.js";
import { normalizeCompare } from "./compare_model.js";

/* global Plotly */

const reg = plotRegistry();
let data = null;       // {jobs: [{id, label}], rows: [{channel, job_id, ...numbers}], simtest: [...]}

function channelsOf(rows) {
  const seen = [];
  for (const r of rows) if (!seen.includes(r.channel)) seen.push(r.channel);
  return seen;
}

function value(ch, jid, key) {
  const r = data.rows.find((x) => x.channel === ch && x.job_id === jid);
  return r ? r[key] : null;
}

function jobLabel(j, i) { return `#${j.id} ${j.label || ""}`.trim() || `job ${i + 1}`; }

async function draw() {
  await plotlyReady();
  const metric = $("#metric").value;
  const baseline = $("#baseline").value;
  const chans = channelsOf(data.rows);
  const log = metric === "pseudo_damage" || metric === "rms";
  const mlabel = $("#metric").selectedOptions[0].textContent;
  $("#damage-title").textContent = `${mlabel[0].toUpperCase()}${mlabel.slice(1)} per mount force channel`;
  const traces = data.jobs.map((j, i) => ({
    type: "bar", name: jobLabel(j, i), x: chans, y: chans.map((c) => {
      const v = value(c, j.id, metric);
      return metric === "min" && v != null ? Math.abs(v) : v;
    }),
    marker: { color: COLORS[i % COLORS.length] },
    hovertemplate: `%{x}: %{y:.4g}<extra>${jobLabel(j, i)}</extra>`,
  }));
  await Plotly.react("plot-damage", traces, baseLayout({ barmode: "group", height: 420, hovermode: "closest",
    yaxis: { type: log ? "log" : "linear", title: { text: metric === "pseudo_damage" ? "pseudo-damage [-] (log)" : `${metric}${metric === "min" ? " (magnitude)" : ""} [N]` } },
    xaxis: { title: { text: "mount force channel" } }, legend: { orientation: "h", y: -0.25 } }), PLOT_CONFIG);
  registerPlot("plot-damage", $("#plot-damage"));

  // ratios to the chosen baseline (computed here so any job can be the baseline)
  const others = data.jobs.filter((j) => j.id !== baseline);
  const ratio = (c, jid) => {
    const b = value(c, baseline, metric), v = value(c, jid, metric);
    return b && v != null ? v / b : null;
  };
  const rtr = others.map((j) => ({ type: "bar", name: jobLabel(j, data.jobs.indexOf(j)), x: chans, y: chans.map((c) => ratio(c, j.id)),
    marker: { color: COLORS[data.jobs.indexOf(j) % COLORS.length] }, text: chans.map((c) => fmt(ratio(c, j.id), 3)), textposition: "outside", textangle: others.length > 2 ? -90 : 0, cliponaxis: false }));
  // value labels never overlap: rotated when many bars share a group, hidden when they still do not fit
  await Plotly.react("plot-ratios", rtr, baseLayout({ barmode: "group", height: 380, hovermode: "closest",
    uniformtext: { mode: "hide", minsize: 9 },
    yaxis: { type: "log", title: { text: `ratio to #${baseline} [-] (log)` } },
    shapes: [{ type: "line", xref: "paper", x0: 0, x1: 1, y0: 1, y1: 1, line: { color: "#333", dash: "dash", width: 1 } }],
    legend: { orientation: "h", y: -0.25 } }), PLOT_CONFIG);
  registerPlot("plot-ratios", $("#plot-ratios"));

  const tbl = el("table", { class: "grid numbers" },
    el("thead", {}, el("tr", {}, el("th", {}, "Channel"), data.jobs.map((j, i) => el("th", { class: "num" }, jobLabel(j, i))),
      others.map((j) => el("th", { class: "num" }, `ratio #${j.id}/#${baseline}`)))),
    el("tbody", {}, chans.map((c) => el("tr", {}, el("td", {}, c),
      data.jobs.map((j) => el("td", { class: "num" }, fmt(value(c, j.id, metric)))),
      others.map((j) => el("td", { class: "num" }, fmt(ratio(c, j.id))))))));
  $("#ratio-table").innerHTML = "";
  $("#ratio-table").appendChild(tbl);
}

async function drawSimTest() {
  const st = data.simtest.length ? data.simtest : data.rows.filter((r) => r.test_pseudo_damage != null || r.sim_vs_test != null);
  if (!st.length) return;
  $("#simtest").hidden = false;
  await plotlyReady();
  const nm = (x) => (x && typeof x === "object" ? (x.channel ?? x.name ?? "") : x);
  const lab = (r) => `${nm(r.sim) ?? r.channel} vs channel ${nm(r.test) ?? "test"}${r.job_id ? ` (#${r.job_id})` : ""}`;
  const keys = ["pseudo_damage_ratio", "rms_ratio", "max_ratio", "min_ratio", "max_range_ratio", "nrmse", "correlation"]
    .filter((k) => st.some((r) => typeof r[k] === "number"));
  const rk = keys.filter((k) => /ratio/.test(k) && k !== "min_ratio");
  await Plotly.react("plot-simtest", rk.map((k, i) => ({ type: "bar", name: k.replace(/_/g, " "), x: st.map(lab), y: st.map((r) => r[k]), marker: { color: COLORS[i % COLORS.length] } })),
    baseLayout({ barmode: "group", height: 340, hovermode: "closest", yaxis: { type: "log", title: { text: "simulation / test [-]" } } }), PLOT_CONFIG);
  registerPlot("plot-simtest", $("#plot-simtest"));
  $("#simtest-table").innerHTML = "";
  $("#simtest-table").appendChild(el("table", { class: "grid numbers" },
    el("thead", {}, el("tr", {}, el("th", {}, "Pair"), keys.map((k) => el("th", { class: "num" }, k.replace(/_/g, " "))))),
    el("tbody", {}, st.map((r) => el("tr", {}, el("td", {}, lab(r)), keys.map((k) => el("td", { class: "num" }, fmt(r[k]))))))));
}

async function load(ids) {
  status($("#compare-status"), `Loading the comparison of jobs ${ids}…`);
  try {
    data = normalizeCompare(await api(`/api/compare?job_ids=${encodeURIComponent(ids)}`));
  } catch (e) {
    status($("#compare-status"), `Could not compare jobs ${ids}: ${e.message}`, "error");
    $("#damage").hidden = true;
    $("#ratios").hidden = true;
    reg.ready = true;
    return;
  }
  $("#damage").hidden = false;
  $("#ratios").hidden = false;
  const sel = $("#baseline");
  sel.innerHTML = "";
  data.jobs.forEach((j, i) => sel.appendChild(el("option", { value: j.id }, jobLabel(j, i))));
  const legend = $("#jobs-legend");
  legend.innerHTML = "";
  legend.appendChild(el("thead", {}, el("tr", {}, ["Job", "Event", "Powertrain design", "Kind"].map((h) => el("th", {}, h)))));
  legend.appendChild(el("tbody", {}, data.jobs.map((j) => el("tr", {},
    el("td", {}, el("a", { href: `/jobs/${j.id}` }, `#${j.id}`)), el("td", {}, j.event || ""), el("td", {}, j.powertrain || ""),
    el("td", {}, j.kind || "")))));
  const s = data.settings;
  $("#settings").textContent = s ? `Fatigue settings: ${Object.entries(s).map(([k, v]) => `${k} = ${v}`).join(", ")}` : "";
  if (!data.rows.length) {
    status($("#compare-status"), "These jobs have no mount force channels to compare (drive-file-only jobs?).", "error");
    reg.ready = true;
    return;
  }
  status($("#compare-status"), "");
  await draw();
  await drawSimTest();
  reg.ready = true;
  reg.readyAt = performance.now();
}

function start() {
  initTokenWidget();
  const ids = new URLSearchParams(window.location.search).get("job_ids") || "";
  $("#job-ids").value = ids;
  $("#load-btn").addEventListener("click", () => {
    const v = $("#job-ids").value.replace(/\s+/g, "");
    window.history.replaceState(null, "", `/compare?job_ids=${v}`);
    load(v);
  });
  $("#baseline").addEventListener("change", draw);
  $("#metric").addEventListener("change", draw);
  if (ids) load(ids);
  else {
    status($("#compare-status"), "Give the ids of finished jobs, e.g. 1,2 (tick them on the start page).");
    $("#damage").hidden = true;
    $("#ratios").hidden = true;
    reg.ready = true;
  }
}

start();
