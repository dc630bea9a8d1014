// Design study page (/studies/{id}; /studies lists and submits): progress, the best design
// and its modes against the baseline, objective-vs-variable scatter plots, the Pareto front of
// two objectives, parallel coordinates, "open in compare" for the best designs' jobs.

import { api } from "./api.js";
import { $, el, fmt, fmtDuration, initTokenWidget, plotRegistry, status } from "./util.js";
import { COLORS, PLOT_CONFIG, baseLayout, hasWebGL, plotlyReady, registerPlot, drawPlot } from "./plots.js";

/* global Plotly */

const reg = plotRegistry();
const FINAL = ["succeeded", "failed", "cancelled"];
const DIRS = { x: "x", y: "y", z: "z", rx: "roll", ry: "pitch", rz: "yaw" };

/** Units of a powertrain value from its key (mounts.A.stiffness_n_per_mm[2] → N/mm). */
export function unitsOf(path) {
  const key = String(path).replace(/\[\d+\]$/, "").split(".").pop();
  const table = [
    [/_n_mm_s_per_deg$/, "N·mm·s/deg"], [/_n_mm_per_deg$/, "N·mm/deg"],
    [/_n_s_per_mm$/, "N·s/mm"], [/_n_per_mm$/, "N/mm"], [/_kg_mm2$/, "kg·mm²"],
    [/_mm$/, "mm"], [/_deg$/, "deg"], [/_kg$/, "kg"], [/_n$/, "N"], [/_m_per_s2$/, "m/s²"],
  ];
  if (/^(xx|yy|zz|xy|yz|xz)$/.test(key) && String(path).includes("inertia")) return "kg·mm²";
  for (const [re, u] of table) if (re.test(key)) return u;
  return "-";
}

function studyId() {
  const m = location.pathname.match(/\/studies\/(\d+)/);
  return m ? Number(m[1]) : null;
}

let doc = null;      // study.json
let info = null;     // GET /api/studies/{id}

function objLabel(o) { return `${o.label} [${o.units}]`; }
function varLabel(v) { return `${v.path} [${unitsOf(v.path)}]`; }

function renderFacts() {
  const s = info.study || {};
  const facts = [
    ["Status", info.status], ["Powertrain", `setup ${info.powertrain_id}`],
    ["Variables", (s.variables || []).length], ["Sampling", s.sampling ? `${s.sampling.method}, ${s.sampling.points} points` : "–"],
    ["Optimiser", s.optimise ? `${s.optimise.method}, ${s.optimise.generations} generations × ${s.optimise.population}` : "none"],
    ["Objectives", (s.objectives || []).map((o) => o.kind).join(", ")],
    ["Constraints", (s.constraints || []).map((c) => c.kind).join(", ") || "none"],
    ["Elapsed", fmtDuration(info.elapsed_s)],
  ];
  if (info.batch_id != null) facts.push(["Stage-2 batch", `batch ${info.batch_id}`]);
  const dl = $("#study-facts");
  dl.innerHTML = "";
  for (const [k, v] of facts) dl.append(el("dt", {}, k), el("dd", {}, String(v)));
}

function renderProgress() {
  const p = $("#study-progress");
  p.className = `progress ${info.status}`;
  $(".bar", p).style.width = `${Math.round(100 * info.progress)}%`;
  $(".label", p).textContent = `${Math.round(100 * info.progress)} % — ${info.message}`;
  $("#study-title").textContent = `Study ${info.id}: ${info.name}`;
  $("#study-subtitle").textContent = `seed ${info.study?.seed ?? 0}; created ${info.created_at || ""}`;
  const kind = info.status === "failed" ? "error" : info.status === "succeeded" ? "ok" : "info";
  const text = info.status === "failed" ? `Failed: ${info.error}` : info.status === "succeeded"
    ? (doc ? doc.summary.message : info.message) : `${info.status}: ${info.message}`;
  status($("#study-status"), text, kind);
  $("#cancel-btn").hidden = FINAL.includes(info.status);
  renderFacts();
}

function designColor(d, bestSet) {
  if (bestSet.has(d.index)) return "#d9822b";
  return d.feasible ? COLORS[0] : "#b8c0c8";
}

async function drawScatter() {
  await plotlyReady();
  const k = Number($("#scatter-objective").value || 0);
  const o = doc.settings.objectives[k];
  const grid = $("#scatter-grid");
  const best = new Set(doc.best);
  const vars = doc.settings.variables;
  grid.innerHTML = "";
  const ds = doc.designs.filter((d) => d.objectives[k] != null);
  // all boxes first, so that every plot is drawn at its final width in the grid
  const divs = vars.map((_, i) => el("div", { id: `plot-scatter-${i}`, class: "plot small-plot" }));
  grid.append(...divs);
  for (let i = 0; i < vars.length; i++) {
    const v = vars[i];
    const div = divs[i];
    const traces = [
      { type: "scatter", mode: "markers", name: "designs",
        x: ds.map((d) => d.variables[v.path]), y: ds.map((d) => d.objectives[k]),
        text: ds.map((d) => `design ${d.index}${d.feasible ? "" : " (infeasible)"}`),
        marker: { size: 7, color: ds.map((d) => designColor(d, best)), line: { width: 0 } },
        hovertemplate: "%{text}<br>%{x:.5g} → %{y:.5g}<extra></extra>" },
      { type: "scatter", mode: "markers", name: "best",
        x: doc.best.map((b) => doc.designs[b].variables[v.path]), y: doc.best.map((b) => doc.designs[b].objectives[k]),
        marker: { size: 14, symbol: "star", color: "#d9822b", line: { color: "#333", width: 1 } },
        hovertemplate: "best: %{x:.5g} → %{y:.5g}<extra></extra>" },
    ];
    const b = doc.baseline;
    if (b && b.objectives[k] != null) {
      traces.push({ type: "scatter", mode: "markers", name: "baseline", x: [b.variables[v.path]], y: [b.objectives[k]],
        marker: { size: 11, symbol: "diamond", color: "#2a9d5c", line: { color: "#333", width: 1 } },
        hovertemplate: "baseline: %{x:.5g} → %{y:.5g}<extra></extra>" });
    }
    await drawPlot(div, traces, baseLayout({ height: 300, hovermode: "closest", showlegend: false,
      margin: { l: 64, r: 12, t: 30, b: 50 },
      title: { text: `${o.label} vs ${v.path}`, font: { size: 12 } },
      xaxis: { title: { text: varLabel(v) }, type: v.scale === "log" ? "log" : "linear" },
      yaxis: { title: { text: objLabel(o) } } }), PLOT_CONFIG);
    registerPlot(`plot-scatter-${i}`, div);
  }
}

async function drawPareto() {
  const n = doc.settings.objectives.length;
  if (n < 2) return;
  $("#pareto-card").hidden = false;
  await plotlyReady();
  const i = Number($("#pareto-x").value), j = Number($("#pareto-y").value);
  const oi = doc.settings.objectives[i], oj = doc.settings.objectives[j];
  const ok = doc.designs.filter((d) => d.objectives[i] != null && d.objectives[j] != null);
  // the non-dominated set of these two objectives among the feasible designs
  const feas = ok.filter((d) => d.feasible);
  const front = feas.filter((a) => !feas.some((b) => b.objectives[i] <= a.objectives[i] && b.objectives[j] <= a.objectives[j]
    && (b.objectives[i] < a.objectives[i] || b.objectives[j] < a.objectives[j])))
    .sort((a, b) => a.objectives[i] - b.objectives[i]);
  const traces = [
    { type: "scatter", mode: "markers", name: "designs", x: ok.map((d) => d.objectives[i]), y: ok.map((d) => d.objectives[j]),
      text: ok.map((d) => `design ${d.index}${d.feasible ? "" : " (infeasible)"}`),
      marker: { size: 6, color: ok.map((d) => (d.feasible ? COLORS[0] : "#b8c0c8")) },
      hovertemplate: "%{text}<br>%{x:.5g}, %{y:.5g}<extra></extra>" },
    { type: "scatter", mode: "lines+markers", name: "Pareto front", x: front.map((d) => d.objectives[i]), y: front.map((d) => d.objectives[j]),
      text: front.map((d) => `design ${d.index}`), line: { shape: "hv", color: "#d9822b" },
      marker: { size: 9, color: "#d9822b" }, hovertemplate: "%{text}<br>%{x:.5g}, %{y:.5g}<extra>Pareto</extra>" },
  ];
  await drawPlot("plot-pareto", traces, baseLayout({ height: 420, hovermode: "closest",
    xaxis: { title: { text: objLabel(oi) } }, yaxis: { title: { text: objLabel(oj) } } }), PLOT_CONFIG);
  registerPlot("plot-pareto", $("#plot-pareto"));
}

/**
 * Parallel coordinates of the feasible designs: Plotly's parcoords where WebGL is available
 * (interactive filtering), else the same picture as SVG lines (each axis scaled to its range,
 * min and max written at its ends), coloured in five bands of the first objective.
 */
async function drawParcoords() {
  const feas = doc.designs.filter((d) => d.feasible);
  if (feas.length < 2) return;
  $("#parcoords-card").hidden = false;
  await plotlyReady();
  // axis names broken after the table keys (mounts.A.<br>stiffness_n_per_mm[2] [N/mm])
  const wrap = (p) => p.replace(/^(.*\.)([^.]+)$/, "$1<br>$2");
  const dims = [
    ...doc.settings.variables.map((v) => ({ label: `${v.path} [${unitsOf(v.path)}]`, tick: `${wrap(v.path)}<br>[${unitsOf(v.path)}]`, values: feas.map((d) => d.variables[v.path]) })),
    ...doc.settings.objectives.map((o, k) => ({ label: `${o.label} [${o.units}]`, tick: `${o.label}<br>[${o.units}]`, values: feas.map((d) => d.objectives[k]) })),
  ];
  const c0 = feas.map((d) => d.objectives[0]);
  const div = $("#plot-parcoords");
  let gl = hasWebGL();
  if (gl) {
    const trace = { type: "parcoords", dimensions: dims,
      line: { color: c0, colorscale: "Viridis", showscale: true,
        colorbar: { title: { text: objLabel(doc.settings.objectives[0]) } } } };
    await drawPlot(div, [trace], baseLayout({ height: 440, margin: { l: 80, r: 90, t: 70, b: 30 } }), PLOT_CONFIG);
    // a context without the extensions parcoords needs: Plotly shows its notice instead
    if (div.querySelector(".no-webgl")) {
      Plotly.purge(div);
      gl = false;
    }
  }
  if (!gl) {
    const lo = dims.map((d) => Math.min(...d.values)), hi = dims.map((d) => Math.max(...d.values));
    const norm = (v, i) => (hi[i] > lo[i] ? (v - lo[i]) / (hi[i] - lo[i]) : 0.5);
    const cmin = Math.min(...c0), cmax = Math.max(...c0);
    const bands = 5, palette = ["#440154", "#3b528b", "#21918c", "#5ec962", "#c9b000"];
    const traces = [];
    for (let b = 0; b < bands; b++) {
      const x = [], y = [], text = [];
      feas.forEach((d, n) => {
        const f = cmax > cmin ? (c0[n] - cmin) / (cmax - cmin) : 0;
        if (Math.min(bands - 1, Math.floor(f * bands)) !== b) return;
        dims.forEach((dim, i) => { x.push(i); y.push(norm(dim.values[n], i)); text.push(`design ${d.index}: ${fmt(dim.values[n], 5)}`); });
        x.push(null); y.push(null); text.push("");
      });
      if (!x.length) continue;
      const lo0 = cmin + (cmax - cmin) * b / bands, hi0 = cmin + (cmax - cmin) * (b + 1) / bands;
      traces.push({ type: "scatter", mode: "lines", x, y, text, line: { color: palette[b], width: 1.2 }, opacity: 0.75,
        name: `${fmt(lo0, 3)} – ${fmt(hi0, 3)}`, hovertemplate: "%{text}<extra></extra>", connectgaps: false });
    }
    const ann = [];
    dims.forEach((d, i) => {
      ann.push({ x: i, y: 1.02, yanchor: "bottom", text: fmt(hi[i], 4), showarrow: false, font: { size: 10 } });
      ann.push({ x: i, y: -0.02, yanchor: "top", text: fmt(lo[i], 4), showarrow: false, font: { size: 10 } });
    });
    await drawPlot(div, traces, baseLayout({ height: 460, hovermode: "closest", annotations: ann,
      margin: { l: 40, r: 40, t: 60, b: 130 },
      legend: { orientation: "h", x: 0, y: 1.12, title: { text: `${objLabel(doc.settings.objectives[0])}:` } },
      xaxis: { tickvals: dims.map((_, i) => i), ticktext: dims.map((d) => d.tick), tickangle: 0,
        range: [-0.45, dims.length - 0.55], showgrid: true, gridcolor: "#888", zeroline: false,
        title: { text: "variable or objective (each axis from its min to its max)", standoff: 22 } },
      yaxis: { range: [-0.12, 1.12], showticklabels: false, zeroline: false, showgrid: false,
        title: { text: "position in range [-]" } } }), PLOT_CONFIG);
  }
  registerPlot("plot-parcoords", div);
}

function compareLink(d) {
  const base = doc.baseline;
  if (!d.jobs?.length || !base?.jobs?.length) return null;
  return `/compare?job_ids=${[...base.jobs, ...d.jobs].join(",")}`;
}

function renderBest() {
  $("#best-card").hidden = false;
  const vars = doc.settings.variables, objs = doc.settings.objectives;
  const setups = doc.service?.best_setups || [];
  if (!doc.best.length) {
    $("#best-title").textContent = "No feasible design";
    $("#best-note").textContent = doc.summary.message;
    $("#best-table").innerHTML = "";
    $("#modal-table").innerHTML = "";
    return;
  }
  $("#best-title").textContent = doc.best.length > 1 ? `Pareto set (${doc.best.length} designs)` : `Best design: ${doc.best[0]}`;
  $("#best-note").textContent = doc.best.some((b) => doc.designs[b].jobs.length)
    ? "Open in compare: the design's shaking jobs beside the baseline's, per event."
    : "Compare needs shaking jobs: a study with a del objective runs them for every design passing stage 1.";
  const rows = [];
  if (doc.baseline) {
    rows.push(el("tr", { class: "baseline" }, el("td", {}, "baseline"),
      vars.map((v) => el("td", { class: "num" }, fmt(doc.baseline.variables[v.path], 6))),
      objs.map((o, k) => el("td", { class: "num" }, fmt(doc.baseline.objectives[k], 5))), el("td", {}, ""), el("td", {}, "")));
  }
  doc.best.slice(0, 50).forEach((b, n) => {
    const d = doc.designs[b];
    const link = compareLink(d);
    const setup = setups[n];
    rows.push(el("tr", {}, el("td", {}, `design ${d.index}${d.source === "optimise" ? " (optimiser)" : ""}`),
      vars.map((v) => el("td", { class: "num" }, fmt(d.variables[v.path], 6))),
      objs.map((o, k) => el("td", { class: "num" }, fmt(d.objectives[k], 5))),
      el("td", {}, setup ? el("a", { href: `/api/studies/${info.id}/best/${n + 1}.toml`, download: `study${info.id}_best_${n + 1}.toml` }, `best_${n + 1}.toml`) : ""),
      el("td", {}, link ? el("a", { href: link, class: "compare-link" }, "open in compare") : el("span", { class: "small" }, "–"))));
  });
  const tbl = el("table", { class: "grid numbers", id: "best-designs" },
    el("thead", {}, el("tr", {}, el("th", {}, "Design"), vars.map((v) => el("th", { class: "num" }, varLabel(v))),
      objs.map((o) => el("th", { class: "num" }, objLabel(o))), el("th", {}, "Powertrain file"), el("th", {}, "Compare"))),
    el("tbody", {}, rows));
  $("#best-table").innerHTML = "";
  $("#best-table").append(tbl);

  const d = doc.designs[doc.best[0]];
  const bm = doc.baseline?.modal;
  if (!d.modal) return;
  const mt = el("table", { class: "grid numbers", id: "modal-best" },
    el("thead", {}, el("tr", {}, el("th", {}, "Mode"), el("th", { class: "num" }, "f best [Hz]"), el("th", { class: "num" }, "f baseline [Hz]"),
      el("th", { class: "num" }, "Δf [Hz]"), el("th", {}, "dominant (best)"), el("th", { class: "num" }, "decoupling best [%]"),
      el("th", { class: "num" }, "decoupling baseline [%]"))),
    el("tbody", {}, d.modal.frequencies_hz.map((f, j) => el("tr", {}, el("td", {}, String(j + 1)),
      el("td", { class: "num" }, fmt(f, 4)), el("td", { class: "num" }, bm ? fmt(bm.frequencies_hz[j], 4) : "–"),
      el("td", { class: "num" }, bm ? fmt(f - bm.frequencies_hz[j], 3) : "–"),
      el("td", {}, DIRS[d.modal.dominant[j]] || d.modal.dominant[j]),
      el("td", { class: "num" }, fmt(d.modal.decoupling_percent[j], 3)),
      el("td", { class: "num" }, bm ? fmt(bm.decoupling_percent[j], 3) : "–")))));
  $("#modal-table").innerHTML = "";
  $("#modal-table").append(mt, el("p", { class: "small" },
    `Torque-roll axis: closest mode ${d.modal.tra_closest_mode} at ${fmt(d.modal.tra_angle_deg, 3)}°` +
    (bm ? ` (baseline: mode ${bm.tra_closest_mode} at ${fmt(bm.tra_angle_deg, 3)}°)` : "")));
}

function fillSelect(sel, options, value) {
  sel.innerHTML = "";
  options.forEach((t, i) => sel.append(el("option", { value: String(i), selected: i === value }, t)));
}

async function renderResults() {
  renderBest();
  const objs = doc.settings.objectives;
  fillSelect($("#scatter-objective"), objs.map(objLabel), 0);
  $("#scatter-card").hidden = false;
  if (objs.length >= 2) {
    fillSelect($("#pareto-x"), objs.map(objLabel), 0);
    fillSelect($("#pareto-y"), objs.map(objLabel), 1);
  }
  $("#json-link").hidden = false;
  $("#json-link").href = `/api/studies/${info.id}/designs`;
  await drawScatter();
  await drawPareto();
  await drawParcoords();
}

async function poll(id) {
  for (;;) {
    info = await api(`/api/studies/${id}`);
    if (info.status === "succeeded" && !doc) doc = await api(`/api/studies/${id}/designs`);
    renderProgress();
    if (FINAL.includes(info.status)) break;
    await new Promise((r) => setTimeout(r, 700));
  }
  if (doc) await renderResults();
}

async function showStudy(id) {
  $("#summary").hidden = false;
  $("#cancel-btn").addEventListener("click", async () => {
    try { info = await api(`/api/studies/${id}/cancel`, { method: "POST" }); renderProgress(); } catch (e) { status($("#study-status"), e.message, "error"); }
  });
  $("#scatter-objective").addEventListener("change", () => drawScatter());
  $("#pareto-x").addEventListener("change", () => drawPareto());
  $("#pareto-y").addEventListener("change", () => drawPareto());
  try {
    await poll(id);
  } catch (e) {
    status($("#study-status"), e.message, "error");
  }
}

async function showList() {
  $("#list-card").hidden = false;
  const box = $("#study-list");
  const load = async () => {
    const rows = await api("/api/studies");
    box.innerHTML = "";
    if (!rows.length) { box.append(el("p", { class: "small" }, "No studies yet.")); return; }
    box.append(el("table", { class: "grid" }, el("thead", {}, el("tr", {}, ["Study", "Name", "Status", "Progress", "Message"].map((h) => el("th", {}, h)))),
      el("tbody", {}, rows.map((r) => el("tr", {}, el("td", {}, el("a", { href: `/studies/${r.id}` }, `#${r.id}`)), el("td", {}, r.name),
        el("td", {}, r.status), el("td", { class: "num" }, `${Math.round(100 * r.progress)} %`), el("td", {}, r.message))))));
  };
  $("#submit-btn").addEventListener("click", async () => {
    try {
      const r = await api("/api/studies", { method: "POST", body: $("#study-text").value, headers: { "Content-Type": "application/toml" } });
      location.href = `/studies/${r.id}`;
    } catch (e) { status($("#list-status"), e.message, "error"); }
  });
  try { await load(); } catch (e) { status($("#list-status"), e.message, "error"); }
}

async function main() {
  initTokenWidget();
  const id = studyId();
  reg.pending += 1;
  try {
    if (id == null) await showList(); else await showStudy(id);
  } catch (e) {
    reg.errors.push(String(e));
  } finally {
    reg.pending -= 1;
    reg.ready = true;
  }
}

main();
