// The start page: events (upload, list, quick look), setups (forms, TOML, new versions),
// the batch runner and the live job list.

import { api, asList, uploadForm } from "./api.js";
import { $, $all, el, fmt, fmtBytes, fmtDuration, initTokenWidget, parseTime, parseToml,
  plotRegistry, status, toToml } from "./util.js";
import { plotError, timePlot } from "./plots.js";
import { createJobsFeed, pagerElement } from "./jobs_list.js";
import { openMappingDialog, statusBadge, statusCell } from "./mapping.js";
import { deleteEventConfirmed, deleteJobButton, renderStorageCard } from "./housekeeping.js";
import { scaleMountArrays, setTomlName, variantName } from "./variants.js";
import { initMountTools, refreshMountGeometry } from "./mount_layout.js";

const SETUP_KINDS = {
  vehicles: { url: "/api/vehicles", label: "vehicle" },
  powertrains: { url: "/api/powertrains", label: "powertrain" },
  params: { url: "/api/drivefile-params", label: "processing parameters" },
};

const PRESETS = ["accurate", "thesis"];   // drive-file presets of vmast.config.params

const state = {
  events: [], setups: { vehicles: [], powertrains: [], params: [] },
  kind: "vehicles", current: null, lastEdited: "form", files: [],
  jobs: new Map(), selected: [], pollTimer: null,
};
const reg = plotRegistry();
reg.progress = {};   // job id -> distinct progress fractions seen (read by the browser test)

// ---------------------------------------------------------------- normalisation of API rows

export function eventInfo(ev) {
  const channels = asList(ev.channels).map((c) => (typeof c === "string" ? { id: c, name: c } : c));
  const rate = ev.rate_hz ?? ev.rate ?? ev.fs ?? channels[0]?.rate ?? channels[0]?.rate_hz ?? null;
  let duration = ev.duration ?? ev.duration_s ?? null;
  if (duration == null && channels[0]?.samples && rate) duration = channels[0].samples / rate;
  return { id: ev.id, name: ev.name || `event ${ev.id}`, channels, rate, duration,
    created: ev.created_at ?? ev.created ?? null, status: ev.status, reasons: ev.reasons || [], raw: ev };
}

function chId(c) { return String(c.name ?? c.id); }

/** The setup's content: the TOML as written (no defaults added) if it reads, else the JSON. */
function setupConfig(item) {
  if (!item) return {};
  if (typeof item.toml === "string") { try { return parseToml(item.toml); } catch (e) { /* below */ } }
  for (const k of ["data", "config", "content"]) {
    if (item[k] && typeof item[k] === "object" && !Array.isArray(item[k])) return item[k];
  }
  return {};
}

function setupName(item) {
  const cfg = setupConfig(item);
  return item.name || cfg.name || `${item.id}`;
}

/** "#7 PF 2.4 basic v2": id, name and, for later versions, the version of its family. */
function setupLabel(item) {
  return `#${item.id} ${setupName(item)}${item.version > 1 ? ` v${item.version}` : ""}`;
}

// ---------------------------------------------------------------- events

async function loadEvents() {
  status($("#events-status"), "Loading events…");
  try {
    state.events = asList(await api("/api/events"), "events").map(eventInfo);
    status($("#events-status"), state.events.length ? "" : "No events yet: drop DAC or RPC III files above.");
  } catch (e) {
    status($("#events-status"), `Could not load the events: ${e.message}`, "error");
  }
  renderEvents();
  renderRunLists();
}

function renderEvents() {
  const tbody = $("#events-table tbody");
  tbody.innerHTML = "";
  for (const ev of state.events) {
    const details = el("tr", { class: "details", hidden: true },
      el("td", { colspan: 8 }, channelTable(ev)));
    const toggle = el("button", { type: "button", class: "link", "aria-label": "show channels",
      onclick: () => { details.hidden = !details.hidden; toggle.textContent = details.hidden ? "▸" : "▾"; } }, "▸");
    tbody.appendChild(el("tr", { dataset: { eventId: ev.id } },
      el("td", {}, toggle),
      el("td", {}, el("a", { href: `/events/${ev.id}`, title: "event page: quality checks, channels" }, el("strong", {}, ev.name))),
      el("td", {}, statusCell(ev, { onMap: mapChannels })),
      el("td", {}, `${ev.channels.length}: ${ev.channels.slice(0, 9).map((c) => `${chId(c)} [${c.units ?? ""}]`).join(", ")}${ev.channels.length > 9 ? " …" : ""}`),
      el("td", { class: "num" }, fmt(ev.rate)),
      el("td", { class: "num" }, fmt(ev.duration)),
      el("td", { class: "small" }, ev.created ? new Date(parseTime(ev.created)).toLocaleString() : ""),
      el("td", {}, el("button", { type: "button", class: "link danger", onclick: () => deleteEvent(ev) }, "delete"))));
    tbody.appendChild(details);
  }
  // quick look selectors
  const sel = $("#ql-event");
  const keep = sel.value;
  sel.innerHTML = "";
  for (const ev of state.events) sel.appendChild(el("option", { value: ev.id }, ev.name));
  if (keep && state.events.some((e) => String(e.id) === keep)) sel.value = keep;
  fillQuickChannels();
  // a first look without asking: the first channel of the newest event
  const ql = $("#ql-plot");
  if (!ql.data && ql.dataset.rendered !== "pending" && state.events.length) {
    const ev = state.events[state.events.length - 1];
    if (ev.channels.length) quickLook(ev.id, chId(ev.channels[0]));
  }
}

function channelTable(ev) {
  return el("table", { class: "grid inner" },
    el("thead", {}, el("tr", {}, ["Channel", "Title", "Units", "Samples", "Rate [Hz]", "File"].map((h) => el("th", {}, h)))),
    el("tbody", {}, ev.channels.map((c) => el("tr", {},
      el("td", {}, el("button", { type: "button", class: "link", onclick: () => quickLook(ev.id, chId(c)) }, chId(c))),
      el("td", {}, c.title ?? c.name ?? ""),
      el("td", {}, c.units ?? ""),
      el("td", { class: "num" }, c.samples ?? c.n ?? ""),
      el("td", { class: "num" }, fmt(c.rate ?? c.rate_hz ?? ev.rate)),
      el("td", { class: "small" }, c.source ?? c.file ?? "")))));
}

function fillQuickChannels() {
  const ev = state.events.find((e) => String(e.id) === $("#ql-event").value);
  const sel = $("#ql-channel");
  sel.innerHTML = "";
  if (!ev) return;
  for (const c of ev.channels) sel.appendChild(el("option", { value: chId(c) }, `${chId(c)} [${c.units ?? ""}]`));
}

async function quickLook(eventId, channel) {
  $("#ql-event").value = String(eventId);
  fillQuickChannels();
  $("#ql-channel").value = channel;
  const div = $("#ql-plot");
  div.dataset.rendered = "pending";
  if (div.data) window.Plotly.purge(div);
  div.innerHTML = "";
  div.appendChild(el("p", { class: "loading" }, `Loading channel ${channel}…`));
  const ev = state.events.find((e) => String(e.id) === String(eventId));
  const c = ev?.channels.find((x) => chId(x) === channel);
  try {
    await timePlot(div, [{ url: `/api/events/${eventId}/channels/${encodeURIComponent(channel)}`,
      label: channel, color: "#1f5fa8", units: c?.units }],
    { title: `${ev?.name ?? ""} · channel ${channel}`, ytitle: c?.units ? `[${c.units}]` : "", height: 260, id: "ql-plot" });
  } catch (e) {
    plotError(div, `Could not load channel ${channel}: ${e.message}`);
  }
}

async function deleteEvent(ev) {
  const done = await deleteEventConfirmed(ev, $("#events-status"));
  if (done) await refreshAfterDelete(done, "#events-status");
}

async function refreshAfterDelete(message, where = "#global-status") {
  state.jobs.clear();
  await Promise.all([loadEvents(), pollJobs()]);
  await renderStorage();
  if (message) status($(where), message, "ok");
}

function renderStorage() {
  storageSig = storageSignature();
  return renderStorageCard({ events: state.events, jobs: Array.from(state.jobs.values()), onChange: refreshAfterDelete });
}

/** The channel-mapping dialog (mapping.js); saving adds a vehicle version and refreshes. */
async function mapChannels(raw) {
  const ev = state.events.find((e) => e.id === raw.id) || eventInfo(raw);
  await openMappingDialog(ev, { vehicles: state.setups.vehicles, vehicleId: $("#run-vehicle").value || null,
    onSaved: async (created) => {
      await loadSetups("vehicles");
      renderRunLists();
      $("#run-vehicle").value = String(created.id);
      await loadEvents();
      const box = $(`#run-events input[value="${ev.id}"]`);
      if (box) box.checked = true;
      updateRunCount();
      status($("#events-status"), `Event ${ev.name} mapped: vehicle #${created.id} ${created.name} v${created.version}.`, "ok");
    } });
}

/** Uploads, new setups and mappings from colleagues or the API appear while the page is open. */
// what the storage card shows depends on: the events, and the jobs that have finished
let storageSig = "";
function storageSignature() {
  const done = Array.from(state.jobs.values()).filter((j) => !["queued", "running"].includes(j.status));
  return JSON.stringify([state.events.map((e) => e.id), done.map((j) => [j.id, j.status])]);
}

async function refreshInputs() {
  const sig = (list) => JSON.stringify(list.map((x) => [x.id, x.status ?? x.version ?? "", x.name]));
  try {
    const events = asList(await api("/api/events"), "events").map(eventInfo);
    if (sig(events) !== sig(state.events)) { state.events = events; renderEvents(); renderRunLists(); }
    let changed = false;
    for (const kind of Object.keys(SETUP_KINDS)) {
      const items = asList(await api(SETUP_KINDS[kind].url), kind);
      if (sig(items) !== sig(state.setups[kind])) { state.setups[kind] = items; changed = true; }
    }
    if (changed) { refreshSetupOptions(); renderRunLists(); }
    // uploads and finished jobs (here or elsewhere) change the disk use: the card follows
    if (storageSignature() !== storageSig) await renderStorage();
  } catch (e) { /* the next poll tries again; pollJobs reports errors */ }
}

/** New setups in the select without rebuilding the form being edited. */
function refreshSetupOptions() {
  const sel = $("#setup-select");
  const keep = sel.value;
  const items = state.setups[state.kind];
  if (!keep) { renderSetupSelect(); return; }
  sel.innerHTML = "";
  for (const it of items) sel.appendChild(el("option", { value: it.id }, setupLabel(it)));
  sel.value = keep;
}

// files holding a whole event (uploaded alone): RPC III, MAT, CSV
function isRpc(name) { return /\.(rsp|drv|tim|rpc|mat|csv)$/i.test(name); }

function setFiles(files) {
  const list = Array.from(files || []);
  state.files = list;
  const st = $("#upload-status");
  const rpc = list.filter((f) => isRpc(f.name));
  let problem = "";
  if (rpc.length && list.length > 1) problem = "An RPC III, MAT or CSV file holds a whole event: upload one RPC III file alone (or one MAT or CSV file), or many DAC files.";
  $("#upload-files").textContent = list.length
    ? `${list.length} file${list.length > 1 ? "s" : ""}, ${fmtBytes(list.reduce((s, f) => s + f.size, 0))}: ${list.slice(0, 12).map((f) => f.name).join(", ")}${list.length > 12 ? " …" : ""}`
    : "";
  status(st, problem, problem ? "error" : "info");
  $("#upload-btn").disabled = !list.length || !!problem;
  if (list.length && !problem && !$("#event-name").value) {
    // lap_cpg010_10.dac -> lap_cpg010 (the event name is the file name without the channel id)
    const stem = list[0].name.replace(/\.[^.]+$/, "");
    $("#event-name").placeholder = rpc.length ? stem : stem.replace(/_[^_]+$/, "");
  }
}

async function upload() {
  if (!state.files.length) return;
  const fd = new FormData();
  for (const f of state.files) fd.append("files", f, f.name);
  const name = $("#event-name").value.trim();
  if (name) fd.append("name", name);
  const prog = $("#upload-progress");
  prog.hidden = false;
  setBar(prog, 0, "uploading…");
  reg.uploadProgress = [];
  $("#upload-btn").disabled = true;
  status($("#upload-status"), `Uploading ${state.files.length} file(s)…`);
  try {
    const ev = eventInfo(await uploadForm("/api/events", fd, (f, loaded, total) => {
      reg.uploadProgress.push(f);
      setBar(prog, f, f < 1 ? `${fmtBytes(loaded)} of ${fmtBytes(total)}` : "parsing on the server…");
    }));
    setBar(prog, 1, "done");
    state.files = [];
    $("#file-input").value = "";
    $("#event-name").value = "";
    await loadEvents();
    // an event that cannot run is listed with its reason, not ticked
    const bad = ev.status === "not accelerations" || ev.status === "cannot run";
    status($("#upload-status"), `Event ${ev.name}: ${ev.channels.length} channels, ${fmt(ev.rate)} Hz, ${fmt(ev.duration)} s`
      + `${ev.status ? ` — ${ev.status}${ev.reasons.length ? ": " + ev.reasons.join("; ") : ""}` : "."}`, bad ? "error" : "ok");
    const box = $(`#run-events input[value="${ev.id}"]`);
    if (box) box.checked = ev.status === "ready";
    updateRunCount();
    if (ev.channels.length) quickLook(ev.id, chId(ev.channels[0]));
  } catch (e) {
    setBar(prog, 0, "failed");
    status($("#upload-status"), `Upload refused: ${e.message}`, "error");
    $("#upload-btn").disabled = false;
  }
}

function setBar(node, fraction, label) {
  const pct = Math.max(0, Math.min(100, 100 * (fraction || 0)));
  $(".bar", node).style.width = `${pct.toFixed(1)}%`;
  node.dataset.value = pct.toFixed(1);
  $(".label", node).textContent = `${pct.toFixed(0)} %${label ? " · " + label : ""}`;
}

function initDropzone() {
  const dz = $("#dropzone");
  const input = $("#file-input");
  input.addEventListener("change", () => setFiles(input.files));
  ["dragenter", "dragover"].forEach((t) => dz.addEventListener(t, (e) => { e.preventDefault(); dz.classList.add("over"); }));
  ["dragleave", "drop"].forEach((t) => dz.addEventListener(t, (e) => { e.preventDefault(); dz.classList.remove("over"); }));
  dz.addEventListener("drop", (e) => setFiles(e.dataTransfer.files));
  $("#upload-btn").addEventListener("click", upload);
  $("#ql-event").addEventListener("change", () => { fillQuickChannels(); const c = $("#ql-channel").value; if (c) quickLook($("#ql-event").value, c); });
  $("#ql-channel").addEventListener("change", () => quickLook($("#ql-event").value, $("#ql-channel").value));
}

// ---------------------------------------------------------------- setups

async function loadSetups(kind) {
  try {
    state.setups[kind] = asList(await api(SETUP_KINDS[kind].url), kind);
  } catch (e) {
    state.setups[kind] = [];
    if (kind === state.kind) status($("#setup-status"), `Could not load ${SETUP_KINDS[kind].label}s: ${e.message}`, "error");
  }
}

async function loadAllSetups() {
  await Promise.all([...Object.keys(SETUP_KINDS).map(loadSetups), loadParamKeys().catch(() => null)]);
  renderSetupSelect();
  renderRunLists();
  renderJobs();   // the jobs table names vehicles, designs and parameter sets
}

function renderSetupSelect(selectId) {
  const sel = $("#setup-select");
  const items = state.setups[state.kind];
  sel.innerHTML = "";
  if (!items.length) sel.appendChild(el("option", { value: "" }, `no ${SETUP_KINDS[state.kind].label} yet: load a TOML file`));
  for (const it of items) sel.appendChild(el("option", { value: it.id }, setupLabel(it)));
  if (selectId != null) sel.value = String(selectId);
  else if (items.length) sel.value = String(items[items.length - 1].id);
  showSetup(sel.value);
}

async function showSetup(id) {
  const form = $("#setup-form");
  $("#variant-tools").hidden = state.kind !== "powertrains";
  $("#mount-tools").hidden = $("#mount-layout-box").hidden = state.kind !== "powertrains";
  $("#setup-save-design").hidden = state.kind !== "powertrains";
  $("#preset-tools").hidden = state.kind !== "params";
  status($("#setup-status"), "");
  if (!id) { state.current = null; state.fromFile = false; buildForm({}); $("#setup-toml").value = ""; $("#setup-meta").textContent = ""; return; }
  form.innerHTML = "";
  form.appendChild(el("p", { class: "loading" }, "Loading the setup…"));
  let item = state.setups[state.kind].find((s) => String(s.id) === String(id));
  try { item = await api(`${SETUP_KINDS[state.kind].url}/${id}`); } catch (e) { /* list row is enough */ }
  state.current = item;
  state.fromFile = false;
  const cfg = setupConfig(item);
  buildForm(cfg);
  $("#setup-toml").value = typeof item.toml === "string" ? item.toml : toToml(cfg);
  state.lastEdited = "form";
  $("#setup-name").value = `${setupName(item)} (variant)`;
  const meta = [];
  if (item.created_at) meta.push(`created ${new Date(parseTime(item.created_at)).toLocaleString()}`);
  if (item.parent_id) meta.push(`new version of #${item.parent_id}`);
  if (item.derived_from_id) meta.push(`design derived from #${item.derived_from_id}`);
  if (item.used || item.locked) meta.push("used by jobs (immutable)");
  $("#setup-meta").textContent = meta.join(" · ");
  renderVariantMounts(cfg);
  if (state.kind === "powertrains") refreshMountGeometry(cfg);
}

/** A form for any nested setup object: tables as fieldsets, 3-vectors as three number fields. */
function buildForm(obj) {
  const form = $("#setup-form");
  form.innerHTML = "";
  const walk = (o, path, parent) => {
    for (const [k, v] of Object.entries(o)) {
      const p = [...path, k];
      const key = p.join(".");
      if (v && typeof v === "object" && !Array.isArray(v)) {
        const fs = el("fieldset", {}, el("legend", {}, k));
        walk(v, p, fs);
        parent.appendChild(fs);
      } else if (Array.isArray(v)) {
        const row = el("div", { class: "field" + (Array.isArray(v[0]) ? " matrix" : "") }, el("span", { class: "key" }, k));
        // a 3-vector as three fields; a matrix (array of rows) as a grid of fields
        v.forEach((x, i) => (Array.isArray(x)
          ? row.appendChild(el("span", { class: "matrix-row" }, ...x.map((y, j) => input(y, `${key}[${i}][${j}]`, `${k} ${i + 1},${j + 1}`))))
          : row.appendChild(input(x, `${key}[${i}]`, `${k} ${i + 1}`))));
        parent.appendChild(row);
      } else {
        parent.appendChild(el("label", { class: "field" }, el("span", { class: "key" }, k), input(v, key, k)));
      }
    }
  };
  const input = (v, key, label) => {
    if (v === null) return el("input", { type: "text", value: "", placeholder: "not set", dataset: { key, type: "null" }, "aria-label": label });
    if (typeof v === "boolean") return el("input", { type: "checkbox", dataset: { key, type: "bool" }, checked: v, "aria-label": label });
    if (typeof v === "number") return el("input", { type: "number", step: "any", value: String(v), dataset: { key, type: "num" }, "aria-label": label });
    return el("input", { type: "text", value: v == null ? "" : String(v), dataset: { key, type: "str" }, "aria-label": label });
  };
  if (!Object.keys(obj).length) form.appendChild(el("p", { class: "small" }, "Nothing here yet."));
  walk(obj, [], form);
}

function readForm() {
  const out = {};
  for (const inp of $all("#setup-form input[data-key]")) {
    const key = inp.dataset.key;
    const t = inp.dataset.type;
    if (t === "null" && inp.value === "") continue;   // not set: the server's default applies
    const v = t === "bool" ? inp.checked : (t === "num" ? (inp.value === "" ? null : Number(inp.value)) : inp.value);
    const parts = key.split(".");
    let o = out;
    for (const part of parts.slice(0, -1)) { o[part] = o[part] || {}; o = o[part]; }
    const last = parts[parts.length - 1];
    const m = /^(.*?)\[(\d+)\](?:\[(\d+)\])?$/.exec(last);
    if (m && m[3] !== undefined) { o[m[1]] = o[m[1]] || []; (o[m[1]][Number(m[2])] ||= [])[Number(m[3])] = v; }
    else if (m) { o[m[1]] = o[m[1]] || []; o[m[1]][Number(m[2])] = v; } else o[last] = v;
  }
  return out;
}

function renderVariantMounts(cfg) {
  const box = $("#variant-mounts");
  box.innerHTML = "";
  for (const m of Object.keys(cfg.mounts || {})) {
    box.appendChild(el("label", { class: "chip" }, el("input", { type: "checkbox", value: m, checked: true }), ` ${m}`));
  }
}

/** Scale stiffness or damping of the ticked mounts and axes in the TOML text (comments kept). */
function applyVariant() {
  const factor = Number($("#variant-factor").value);
  const opts = { what: $("#variant-what").value, mounts: $all("#variant-mounts input:checked").map((i) => i.value),
    axes: $all("#variant-axes input:checked").map((i) => i.value).join(""), factor };
  if (!opts.mounts.length || !opts.axes) { status($("#setup-status"), "Tick at least one mount and one axis.", "error"); return; }
  let res;
  try { res = scaleMountArrays($("#setup-toml").value, opts); } catch (e) { status($("#setup-status"), e.message, "error"); return; }
  const label = variantName(setupName(state.current || {}) || "powertrain", opts);
  const text = setTomlName(res.text, label);
  $("#setup-toml").value = text;
  buildForm(parseToml(text));
  $("#setup-name").value = label;
  state.lastEdited = "toml";
  const skipped = res.skipped.length ? ` Not changed (no plain ${opts.what} vector): mounts ${res.skipped.join(", ")}.` : "";
  status($("#setup-status"), `${opts.what} × ${factor}: ${res.changed.join(", ") || "nothing"}.${skipped} Save it as a new design (or a new version).`,
    res.changed.length ? "info" : "error");
}

/** Store the edits: as the next version of the same design, or (asDesign) as a new design. */
async function saveSetup(asDesign = false) {
  const kind = state.kind;
  const name = $("#setup-name").value.trim();
  let opts;
  if (state.lastEdited === "toml") {
    let text = $("#setup-toml").value;
    if (name) text = setTomlName(text, name);
    opts = { method: "POST", body: text, headers: { "Content-Type": "application/toml" } };
  } else {
    const cfg = readForm();
    if (name) cfg.name = name;
    opts = { method: "POST", json: cfg };
  }
  const q = new URLSearchParams();
  if (state.current && !state.fromFile) q.set(asDesign ? "derived_from" : "parent_id", state.current.id);
  if (name) q.set("name", name);
  status($("#setup-status"), "Saving…");
  try {
    const created = await api(`${SETUP_KINDS[kind].url}${q.toString() ? "?" + q : ""}`, opts);
    await loadSetups(kind);
    if (kind === "params") await loadParamKeys().catch(() => null);
    renderSetupSelect(created.id);
    renderRunLists();
    if (kind === "powertrains") {
      const box = $(`#run-powertrains input[value="${created.id}"]`);
      if (box) box.checked = true;
      updateRunCount();
    }
    status($("#setup-status"), `Saved as ${SETUP_KINDS[kind].label} #${created.id}`
      + `${created.derived_from_id ? `, a new design derived from #${created.derived_from_id}` : (created.version > 1 ? `, version ${created.version}` : "")}.`, "ok");
  } catch (e) {
    status($("#setup-status"), `Not saved: ${e.message}`, "error");
  }
}

/** A processing-parameters setup that starts from a preset (edit it, then save a new version). */
async function fromPreset(preset) {
  status($("#setup-status"), `Storing the ${preset} preset…`);
  try {
    const created = await api(`${SETUP_KINDS.params.url}?name=${encodeURIComponent(`${preset} preset`)}`,
      { method: "POST", json: { preset } });
    await loadSetups("params");
    await loadParamKeys().catch(() => null);
    renderSetupSelect(created.id);
    renderRunLists();
    status($("#setup-status"), `Stored as processing parameters #${created.id}: edit and save as a new version.`, "ok");
  } catch (e) { status($("#setup-status"), `Not stored: ${e.message}`, "error"); }
}

function initSetups() {
  for (const tab of $all("#setups [role=tab]")) {
    tab.addEventListener("click", () => {
      $all("#setups [role=tab]").forEach((t) => t.setAttribute("aria-selected", String(t === tab)));
      state.kind = tab.dataset.kind;
      renderSetupSelect();
    });
  }
  $("#setup-select").addEventListener("change", (e) => showSetup(e.target.value));
  $("#setup-form").addEventListener("input", () => {
    const cfg = readForm();
    $("#setup-toml").value = toToml(cfg);
    state.lastEdited = "form";
    if (state.kind === "powertrains") refreshMountGeometry(cfg);
  });
  initMountTools($("#mount-tools"), { readForm, apply: (cfg, message) => {
    buildForm(cfg);
    $("#setup-toml").value = toToml(cfg);
    state.lastEdited = "form";
    refreshMountGeometry(cfg);
    status($("#setup-status"), `${message} Save as a new version to keep it.`, "info");
  } });
  $("#setup-form").addEventListener("submit", (e) => e.preventDefault());
  $("#setup-toml").addEventListener("input", () => {
    state.lastEdited = "toml";
    try {
      const cfg = parseToml($("#setup-toml").value);
      buildForm(cfg);
      if (state.kind === "powertrains") refreshMountGeometry(cfg);
      status($("#setup-status"), "");
    } catch (e) { status($("#setup-status"), e.message, "error"); }
  });
  $("#setup-file").addEventListener("change", async (e) => {
    const f = e.target.files[0];
    if (!f) return;
    const text = await f.text();
    $("#setup-toml").value = text;
    state.lastEdited = "toml";
    state.fromFile = true;
    try {
      const cfg = parseToml(text);
      buildForm(cfg);
      renderVariantMounts(cfg);
      if (state.kind === "powertrains") refreshMountGeometry(cfg);
      $("#setup-name").value = cfg.name || f.name.replace(/\.toml$/i, "");
      status($("#setup-status"), `${f.name} loaded: save it to store it.`);
    } catch (err) { status($("#setup-status"), `${f.name}: ${err.message}`, "error"); }
    e.target.value = "";
  });
  $("#variant-apply").addEventListener("click", applyVariant);
  for (const pr of PRESETS) {
    $("#preset-tools").appendChild(el("button", { type: "button", dataset: { preset: pr }, onclick: () => fromPreset(pr) }, pr));
  }
  $("#setup-save").addEventListener("click", () => saveSetup(false));
  $("#setup-save-design").addEventListener("click", () => saveSetup(true));
}

// ---------------------------------------------------------------- run

function renderRunLists() {
  const keepChecked = (sel) => new Set($all(`${sel} input:checked`).map((i) => i.value));
  const evKeep = keepChecked("#run-events");
  const ptKeep = keepChecked("#run-powertrains");
  const evBox = $("#run-events");
  evBox.innerHTML = "";
  if (!state.events.length) evBox.appendChild(el("p", { class: "small" }, "Upload an event first."));
  for (const ev of state.events) {
    evBox.appendChild(el("label", { class: "check" }, el("input", { type: "checkbox", value: ev.id, checked: evKeep.has(String(ev.id)) }),
      ` #${ev.id} ${ev.name} `, el("span", { class: "small" }, `(${ev.channels.length} ch, ${fmt(ev.duration)} s) `), statusBadge(ev)));
  }
  const ptBox = $("#run-powertrains");
  ptBox.innerHTML = "";
  if (!state.setups.powertrains.length) ptBox.appendChild(el("p", { class: "small" }, "Add a powertrain under Setups."));
  for (const pt of state.setups.powertrains) {
    ptBox.appendChild(el("label", { class: "check" }, el("input", { type: "checkbox", value: pt.id, checked: ptKeep.has(String(pt.id)) }),
      ` ${setupLabel(pt)} `, pt.derived_from_id ? el("span", { class: "small" }, `(derived from #${pt.derived_from_id})`) : null));
  }
  const fill = (sel, items, emptyLabel) => {
    const s = $(sel);
    const keep = s.value;
    s.innerHTML = "";
    if (emptyLabel) s.appendChild(el("option", { value: "" }, emptyLabel));
    for (const it of items) s.appendChild(el("option", { value: it.id }, setupLabel(it)));
    if (keep && items.some((i) => String(i.id) === keep)) s.value = keep;
    else if (!emptyLabel && items.length) s.value = String(items[items.length - 1].id);
  };
  fill("#run-vehicle", state.setups.vehicles, state.setups.vehicles.length ? null : "no vehicle yet");
  // drive-file parameters: the default, the built-in presets (options.preset) and stored files;
  // several ticked = one batch per parameter set
  const pbox = $("#run-params");
  const keepP = new Set($all("#run-params input:checked").map((i) => i.value));
  if (!keepP.size) keepP.add("");
  pbox.innerHTML = "";
  const choices = [["", "default preset"], ...PRESETS.map((pr) => [`preset:${pr}`, `preset: ${pr}`]),
    ...state.setups.params.map((it) => [String(it.id), setupLabel(it)])];
  for (const [v, label] of choices) {
    pbox.appendChild(el("label", { class: "check" }, el("input", { type: "checkbox", value: v, checked: keepP.has(v) }), ` ${label}`));
  }
  updateRunCount();
}

/** For shaking-only batches: the drive files of succeeded drive-file/full jobs. */
function renderDriveJobs() {
  const box = $("#run-drivejobs");
  const keep = new Set($all("#run-drivejobs input:checked").map((i) => i.value));
  const jobs = Array.from(state.jobs.values()).filter((j) => j.status === "succeeded" && (j.kind === "drivefile" || j.kind === "full"));
  const sig = jobs.map((j) => j.id).join(",");
  if (box.dataset.sig === sig) return;
  box.dataset.sig = sig;
  box.innerHTML = "";
  if (!jobs.length) box.appendChild(el("p", { class: "small" }, "No finished drive-file jobs yet."));
  for (const j of jobs) {
    box.appendChild(el("label", { class: "check" }, el("input", { type: "checkbox", value: j.id, checked: keep.has(String(j.id)) }),
      ` job #${j.id} `, el("span", { class: "small" }, `(${j.event_name ?? name(state.events, j.event_id)}, ${j.kind})`)));
  }
}

function updateRunCount() {
  const kind = $("#run-kind").value;
  $("#run-drivejobs-box").hidden = kind !== "shake";
  $("#run-vehicle").disabled = kind === "shake";
  $all("#run-params input").forEach((i) => { i.disabled = kind === "shake"; });
  const ne = $all("#run-events input:checked").length + (kind === "shake" ? $all("#run-drivejobs input:checked").length : 0);
  const np = $all("#run-powertrains input:checked").length;
  const ticked = uniqueParamChoices($all("#run-params input:checked").map((i) => i.value));
  const npar = kind === "shake" ? 1 : ticked.pvs.length;
  const n = (kind === "drivefile" ? ne : ne * np) * npar;
  $("#run-count").textContent = `${n} job${n === 1 ? "" : "s"} (${ne} event${ne === 1 ? "" : "s"}`
    + `${kind === "drivefile" ? "" : ` × ${np} design${np === 1 ? "" : "s"}`}`
    + `${kind === "shake" ? "" : ` × ${npar} parameter set${npar === 1 ? "" : "s"}`})`
    + `${kind !== "shake" && ticked.dropped.length ? `; ${ticked.dropped.join(", ")}: the same parameters, run once` : ""}`;
  $("#run-btn").disabled = n === 0 || (kind !== "shake" && !$("#run-vehicle").value);
}

/** choice -> key of the parameters it resolves to (GET /api/parameter-sets). */
async function loadParamKeys() {
  state.paramKeys = new Map(asList(await api("/api/parameter-sets")).map((c) => [c.choice, c.key]));
}

/** The ticked choices without repeats of the same parameters, and what was dropped. */
function uniqueParamChoices(pvs) {
  const keys = state.paramKeys || new Map();
  const first = new Map();
  const out = [];
  const dropped = [];
  for (const pv of pvs) {
    const k = keys.get(pv) ?? `choice:${pv}`;
    if (first.has(k)) dropped.push(`${choiceLabel(pv)} = ${choiceLabel(first.get(k))}`);
    else { first.set(k, pv); out.push(pv); }
  }
  return { pvs: out, dropped };
}

/** The run form's label of a parameter choice ("" = the default preset). */
function choiceLabel(pv) {
  if (pv === "") return "default preset";
  if (pv.startsWith("preset:")) return `preset: ${pv.slice(7)}`;
  const it = state.setups.params.find((x) => String(x.id) === pv);
  return it ? setupLabel(it) : `#${pv}`;
}

async function queueBatch() {
  const kind = $("#run-kind").value;
  const body = {
    kind,
    event_ids: $all("#run-events input:checked").map((i) => Number(i.value)),
    options: {},
  };
  // a shaking-only job needs no vehicle and no drive-file parameters; a drive file no powertrain
  if (kind !== "shake") body.vehicle_id = Number($("#run-vehicle").value);
  if (kind !== "drivefile") body.powertrain_ids = $all("#run-powertrains input:checked").map((i) => Number(i.value));
  if (kind === "shake") body.drive_job_ids = $all("#run-drivejobs input:checked").map((i) => Number(i.value));
  const num = (id) => Number($(id).value);
  body.options.fatigue = { k: num("#opt-k"), ref: num("#opt-ref"), measure: $("#opt-measure").value,
    residue: $("#opt-residue").value, gate: num("#opt-gate") };
  const mapping = $("#opt-measured").value.split(",").map((x) => x.trim()).filter(Boolean);
  if (mapping.length) {
    body.options.measured_loads = {};
    for (const m of mapping) {
      const [sim, test] = m.split("=").map((x) => (x || "").trim());
      if (!sim || !test) { status($("#run-status"), `Measured loads: write simulated=channel, got ${JSON.stringify(m)}`, "error"); return; }
      body.options.measured_loads[sim] = test;
    }
  }
  let pvs = kind === "shake" ? [""] : $all("#run-params input:checked").map((i) => i.value);
  let dedupNote = "";
  if (pvs.length > 1) {
    // choices that resolve to the same parameters ("default preset" = "preset: accurate") run once
    try { await loadParamKeys(); } catch (e) { status($("#run-status"), `Could not check the parameter sets: ${e.message}`, "error"); return; }
    const u = uniqueParamChoices(pvs);
    pvs = u.pvs;
    if (u.dropped.length) dedupNote = ` The same parameters were ticked twice (${u.dropped.join("; ")}): queued once.`;
  }
  status($("#run-status"), "Queuing…");
  $("#run-btn").disabled = true;
  const batches = [];
  let queued = 0;
  try {
    for (const pv of pvs) {
      const b = { ...body, options: { ...body.options } };
      if (pv.startsWith("preset:")) b.options.preset = pv.slice(7);
      else if (pv) b.params_id = Number(pv);
      const res = await api("/api/jobs", { method: "POST", json: b });
      const jobs = asList(res.jobs ?? res, "jobs");
      for (const j of jobs) state.jobs.set(String(j.id), j);
      batches.push(res.batch_id);
      queued += jobs.length;
    }
    status($("#run-status"), `Batch${batches.length > 1 ? "es" : ""} ${batches.join(", ")} queued: ${queued} job${queued === 1 ? "" : "s"}.${dedupNote}`, "ok");
    renderJobs();
    schedulePoll(200);
  } catch (e) {
    status($("#run-status"), `${batches.length ? `Batches ${batches.join(", ")} queued; the next was not: ` : "Not queued: "}${e.message}`, "error");
    renderJobs();
  } finally { updateRunCount(); }
}

function initRun() {
  $("#run").addEventListener("change", updateRunCount);
  $("#run-btn").addEventListener("click", queueBatch);
}

// ---------------------------------------------------------------- jobs

const ACTIVE = new Set(["queued", "running", "pending", "started", "retry"]);

function jobProgress(j) {
  let p = j.progress;
  let msg = j.progress_message ?? j.message ?? "";
  if (p && typeof p === "object") { msg = p.message ?? msg; p = p.fraction ?? p.value ?? 0; }
  p = Number(p) || 0;
  if (p > 1.0001) p /= 100;
  if (j.status === "succeeded") p = 1;
  return { p, msg };
}

function elapsed(j) {
  const start = parseTime(j.started_at ?? j.started);
  if (!start) return null;
  const end = parseTime(j.finished_at ?? j.finished ?? j.ended_at) ?? Date.now();
  return Math.max(0, (end - start) / 1000);
}

function name(list, id) {
  const it = list.find((x) => String(x.id) === String(id));
  return it ? (it.name || setupName(it)) : (id == null ? "–" : `#${id}`);
}

/** "#7 PF 2.4 basic v2" of a setup id (the id alone while the list is loading). */
function setupCell(list, id) {
  if (id == null) return "–";
  const it = list.find((x) => String(x.id) === String(id));
  return it ? setupLabel(it) : `#${id}`;   // only until the refreshed setup list has it
}

/** The drive-file parameters a job ran with, named as the run form names them. */
function parameterSetLabel(j) {
  if (j.kind === "shake") return j.source_job_id != null ? `as job #${j.source_job_id}` : "uploaded drive file";
  if (j.params_id != null) return setupCell(state.setups.params, j.params_id);
  const pr = j.options?.preset;
  return pr ? `${pr} preset` : `${PRESETS[0]} preset (default)`;
}

function renderJobs() {
  const tbody = $("#jobs-table tbody");
  tbody.innerHTML = "";
  const jobs = Array.from(state.jobs.values()).sort((a, b) => Number(b.id) - Number(a.id));
  for (const j of jobs) {
    const { p, msg } = jobProgress(j);
    const id = String(j.id);
    const seen = (reg.progress[id] = reg.progress[id] || []);
    if (!seen.length || seen[seen.length - 1] !== p) seen.push(p);
    reg.statuses = reg.statuses || {};
    const st = (reg.statuses[id] = reg.statuses[id] || []);
    if (st[st.length - 1] !== j.status) st.push(j.status);
    const done = j.status === "succeeded";
    const comparable = done && j.kind !== "drivefile";   // only jobs with mount loads compare
    const box = el("input", { type: "checkbox", value: id, disabled: !comparable, checked: state.selected.includes(id),
      "aria-label": `compare job ${id}`,
      onchange: (e) => {
        if (e.target.checked) state.selected.push(id); else state.selected = state.selected.filter((x) => x !== id);
        $("#compare-btn").disabled = state.selected.length < 1;
      } });
    const evId = j.event_id ?? j.inputs?.event_id;
    const ptId = j.powertrain_id ?? j.inputs?.powertrain_id;
    const bar = el("div", { class: `progress ${j.status}`, dataset: { value: (100 * p).toFixed(1), job: id } },
      el("div", { class: "bar", style: `width:${(100 * p).toFixed(1)}%` }),
      el("span", { class: "label" }, `${(100 * p).toFixed(0)} %${msg ? " · " + msg : ""}`));
    tbody.appendChild(el("tr", { dataset: { jobId: id, status: j.status } },
      el("td", {}, box),
      el("td", {}, el("a", { href: `/jobs/${id}` }, `#${id}`)),
      el("td", { class: "num" }, j.batch_id == null ? "–" : String(j.batch_id)),
      el("td", {}, j.event_name ?? name(state.events, evId)),
      el("td", {}, setupCell(state.setups.vehicles, j.vehicle_id)),
      el("td", {}, setupCell(state.setups.powertrains, ptId)),
      el("td", {}, parameterSetLabel(j)),
      el("td", {}, j.kind ?? ""),
      el("td", {}, el("span", { class: `badge ${j.status}` }, j.status),
        ACTIVE.has(j.status) ? el("button", { type: "button", class: "link danger", title: "cancel this job",
          onclick: () => cancelJob(id) }, "cancel") : deleteJobButton(id, $("#global-status"), refreshAfterDelete)),
      el("td", {}, bar),
      el("td", { class: "num" }, fmtDuration(elapsed(j)))));
    if (j.status === "failed" || (j.error && j.status !== "cancelled")) {
      tbody.appendChild(el("tr", { class: "job-error" }, el("td", {}),
        el("td", { colspan: 10 }, `Job #${id} failed: ${j.error || j.error_text || msg || "no message"}`)));
    }
  }
  $("#jobs-status").hidden = !!jobs.length;
  status($("#jobs-status"), jobs.length ? "" : "No jobs yet.");
}

async function cancelJob(id) {
  try {
    state.jobs.set(id, await api(`/api/jobs/${id}/cancel`, { method: "POST" }));
    renderJobs();
  } catch (e) { status($("#jobs-status"), `Could not cancel job #${id}: ${e.message}`, "error"); }
}

// the jobs shown: one page of the list, kept live by the progress stream (jobs_list.js)
let jobsFeed = null;

function showJobs(rows) {
  state.jobs = new Map(rows.map((j) => [String(j.id), j]));
  renderJobs();
  renderDriveJobs();
  updateRunCount();
}

async function pollJobs() {
  if (!jobsFeed) {
    jobsFeed = createJobsFeed({ pager: pagerElement(), onJobs: showJobs,
      onError: (e) => status($("#jobs-status"), `Could not read the jobs: ${e.message}`, "error") });
    // uploads, setups and mappings made elsewhere: looked for every 5 s (the jobs are pushed)
    setInterval(refreshInputs, 5000);
    await jobsFeed.ready;
  } else {
    await jobsFeed.refresh();
  }
}

function schedulePoll() { if (jobsFeed) jobsFeed.first(); }

function initJobs() {
  $("#compare-btn").addEventListener("click", () => {
    if (state.selected.length) window.location.href = `/compare?job_ids=${state.selected.join(",")}`;
  });
}

// ---------------------------------------------------------------- start

async function start() {
  initTokenWidget();
  initDropzone();
  initSetups();
  initRun();
  initJobs();
  window.addEventListener("vmast-token", () => { loadEvents(); loadAllSetups(); pollJobs(); });
  status($("#global-status"), "Loading events, setups and jobs…");
  await Promise.all([loadEvents(), loadAllSetups(), pollJobs()]);
  await renderStorage();
  status($("#global-status"), "");
  reg.ready = true;
}

start();
