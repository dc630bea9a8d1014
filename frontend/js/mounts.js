// Mount fits page: upload bushing tests, fit a dynamic mount model as a job, see the fit plot and
// its errors, put the fitted model into a powertrain design (new version or new design).

import { api, asList, uploadForm } from "./api.js";
import { baseLayout, PLOT_CONFIG, plotlyReady, sizedNewPlot } from "./plots.js";
import { $, el, fmt, initTokenWidget, plotRegistry, status } from "./util.js";

const reg = plotRegistry();
let tests = [];
let selected = null;     // mount test id
let fitJob = null;       // succeeded mount_fit job id
let fit = null;          // its summary

function testRow(t) {
  const radio = el("input", { type: "radio", name: "mt-pick", value: String(t.id), "aria-label": `use test ${t.name}` });
  radio.checked = t.id === selected;
  radio.addEventListener("change", () => { selected = t.id; $("#fit-run").disabled = false; });
  const fr = t.frequency_range_hz || [];
  return el("tr", { "data-id": String(t.id) },
    el("td", {}, radio), el("td", {}, t.name),
    el("td", { class: "num" }, String(t.points)),
    el("td", {}, asList(t.amplitudes_mm).map((a) => fmt(a, 3)).join(", ")),
    el("td", {}, fr.length ? `${fmt(fr[0], 3)} – ${fmt(fr[1], 3)}` : ""),
    el("td", { class: "small" }, asList(t.files).map((f) => f.source).join(", ")));
}

async function loadTests() {
  tests = asList(await api("/api/mount-tests"));
  const body = $("#mt-table tbody");
  body.replaceChildren(...tests.map(testRow));
  if (!tests.length) body.appendChild(el("tr", {}, el("td", { colspan: "6", class: "small" }, "No bushing tests yet: upload one above.")));
  $("#fit-run").disabled = selected === null;
}

async function upload() {
  const files = $("#mt-files").files;
  if (!files.length) { status($("#mt-status"), "Choose a test table or sine-test CSV files first.", "error"); return; }
  const fd = new FormData();
  for (const f of files) fd.append("files", f, f.name);
  const name = $("#mt-name").value.trim();
  if (name) fd.append("name", name);
  status($("#mt-status"), "Uploading and checking…");
  try {
    const t = await uploadForm("/api/mount-tests", fd);
    selected = t.id;
    status($("#mt-status"), `Stored “${t.name}”: ${t.points} points at ${asList(t.amplitudes_mm).length} amplitude(s).`, "ok");
    await loadTests();
  } catch (e) {
    status($("#mt-status"), `Not stored: ${e.message}`, "error");
  }
}

function numberOrNull(id) {
  const v = $(id).value.trim();
  return v === "" ? null : Number(v);
}

async function runFit() {
  if (selected === null) return;
  const body = {
    axis: $("#fit-axis").value, mount: $("#fit-mount").value.trim() || "A",
    maxwell: Number($("#fit-maxwell").value), slip: Number($("#fit-slip").value),
    hydro: $("#fit-hydro").checked, static_rate_n_per_mm: numberOrNull("#fit-static"),
    holdout_amplitude_mm: numberOrNull("#fit-holdout"),
  };
  $("#fit-run").disabled = true;
  status($("#fit-status"), "Queueing the fit…");
  try {
    const r = await api(`/api/mount-tests/${selected}/fits`, { method: "POST", json: body });
    await follow(r.job.id);
  } catch (e) {
    status($("#fit-status"), `The fit could not be started: ${e.message}`, "error");
  } finally {
    $("#fit-run").disabled = false;
  }
}

async function follow(jobId) {
  const bar = $("#fit-progress");
  bar.hidden = false;
  for (;;) {
    const j = await api(`/api/jobs/${jobId}`);
    $(".bar", bar).style.width = `${Math.round(100 * (j.progress || 0))}%`;
    $(".label", bar).textContent = `job ${jobId}: ${j.message || j.status}`;
    if (j.status === "succeeded") break;
    if (["failed", "cancelled"].includes(j.status)) {
      bar.hidden = true;
      status($("#fit-status"), `Fit job ${jobId} ${j.status}: ${j.error || j.message}`, "error");
      return;
    }
    await new Promise((res) => setTimeout(res, 400));
  }
  bar.hidden = true;
  status($("#fit-status"), `Fit job ${jobId} done.`, "ok");
  await showFit(jobId);
}

function errorRows(label, errs) {
  return asList(errs && errs.per_amplitude).map((a) => el("tr", {},
    el("td", {}, label), el("td", { class: "num" }, fmt(a.amplitude_mm, 3)), el("td", { class: "num" }, String(a.points)),
    el("td", { class: "num" }, a.rms_stiffness_error_pct.toFixed(3)), el("td", { class: "num" }, a.worst_stiffness_error_pct.toFixed(3)),
    el("td", { class: "num" }, a.rms_loss_angle_error_deg.toFixed(3)), el("td", { class: "num" }, a.worst_loss_angle_error_deg.toFixed(3))));
}

function paramRows(rep) {
  const p = rep.parameters;
  const rows = [el("tr", {}, el("td", {}, "static spring"), el("td", { class: "num" }, fmt(p.static_rate_n_per_mm, 5)), el("td", {}, ""), el("td", {}, "")),
    el("tr", {}, el("td", {}, "viscous dashpot"), el("td", { class: "num" }, ""), el("td", {}, `${fmt(p.damping_n_s_per_mm, 4)} N·s/mm`), el("td", {}, ""))];
  asList(p.dynamic && p.dynamic.maxwell).forEach((b, i) => rows.push(el("tr", {}, el("td", {}, `Maxwell ${i + 1}`),
    el("td", { class: "num" }, fmt(b.stiffness_n_per_mm, 5)), el("td", {}, `${fmt(b.damping_n_s_per_mm, 4)} N·s/mm`),
    el("td", {}, `τ ${fmt(rep.relaxation_times_ms[i], 3)} ms`))));
  asList(p.dynamic && p.dynamic.slip).forEach((e, j) => rows.push(el("tr", {}, el("td", {}, `slip ${j + 1}`),
    el("td", { class: "num" }, fmt(e.stiffness_n_per_mm, 5)), el("td", {}, `${fmt(e.max_force_n, 4)} N`),
    el("td", {}, `slips at ${fmt(rep.slip_deflections_mm[j], 3)} mm`))));
  if (p.hydro) rows.push(el("tr", {}, el("td", {}, "hydro (fluid column)"), el("td", { class: "num" }, fmt(p.hydro.stiffness_n_per_mm, 5)),
    el("td", {}, `${fmt(p.hydro.mass_kg, 4)} kg, ${fmt(p.hydro.damping_n_s_per_mm, 4)} N·s/mm`),
    el("td", {}, `${fmt(rep.fluid_natural_frequency_hz, 3)} Hz`)));
  return rows;
}

async function showFit(jobId) {
  fit = await api(`/api/mount-fits/${jobId}`);
  fitJob = jobId;
  const rep = fit.fit;
  $("#fit-result").hidden = false;
  const ov = rep.errors.overall;
  $("#fit-title").textContent = `Job ${jobId} · ${rep.source} · axis ${rep.axis} · ${rep.fitted_points} points fitted · RMS ${ov.rms_stiffness_error_pct.toFixed(2)} % in |K*|, ${ov.rms_loss_angle_error_deg.toFixed(2)}° in δ (${rep.method})`;
  $("#fit-errors tbody").replaceChildren(...errorRows("fit", rep.errors), ...errorRows("held out", rep.heldout_errors));
  $("#fit-params tbody").replaceChildren(...paramRows(rep));
  $("#fit-toml").textContent = fit.toml || "";
  $("#ins-mount").value = rep.mount || "A";
  const Plotly = await plotlyReady();
  const div = $("#fit-plot");
  const layout = baseLayout({ ...fit.figure.layout, hovermode: "closest",
    legend: { orientation: "v", x: 1.01, xanchor: "left", y: 1, yanchor: "top" }, margin: { l: 70, r: 170, t: 60, b: 55 } });
  await sizedNewPlot(div, fit.figure.data, layout, PLOT_CONFIG);
  div.dataset.rendered = "ok";
  reg.plots["fit-plot"] = { traces: fit.figure.data.length };
  await loadDesigns();
}

async function loadDesigns() {
  const pts = asList(await api("/api/powertrains"));
  $("#ins-pt").replaceChildren(...pts.map((p) => el("option", { value: String(p.id) }, `${p.name} v${p.version} (id ${p.id})`)));
}

async function insert() {
  const mode = document.querySelector('input[name="ins-mode"]:checked').value;
  const body = { powertrain_id: Number($("#ins-pt").value), mount: $("#ins-mount").value.trim() || null, mode };
  if (mode === "new" && $("#ins-name").value.trim()) body.name = $("#ins-name").value.trim();
  try {
    const row = await api(`/api/mount-fits/${fitJob}/insert`, { method: "POST", json: body });
    status($("#ins-status"), `Stored powertrain “${row.name}” v${row.version} (id ${row.id}): ${asList(row.changes).join("; ")}.`, "ok");
    await loadDesigns();
  } catch (e) {
    status($("#ins-status"), `Not stored: ${e.message}`, "error");
  }
}

async function start() {
  initTokenWidget();
  $("#mt-upload").addEventListener("click", upload);
  $("#fit-run").addEventListener("click", runFit);
  $("#ins-run").addEventListener("click", insert);
  window.addEventListener("vmast-token", () => loadTests().catch(() => {}));
  try {
    await loadTests();
    const q = new URLSearchParams(location.search).get("job");
    if (q) await showFit(Number(q));
  } catch (e) {
    status($("#mt-status"), `Could not load the bushing tests: ${e.message}`, "error");
  }
  reg.ready = true;
}

start();
