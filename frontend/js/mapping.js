// Event status badges and the channel-mapping dialog: accelerometers A, B, C × x, y, z, each
// a channel (by title and id), a polarity and units, suggested from titles and ids; saving
// stores a new version of the chosen vehicle setup (POST /api/events/{id}/mapping).

import { api } from "./api.js";
import { $, el, status } from "./util.js";

const UNITS = ["g", "m/s^2", "mm/s^2"];
export const RUNNABLE = new Set(["ready"]);

/** The status badge of an event, with its reasons as the tooltip. */
export function statusBadge(ev) {
  const st = ev.status || "unknown";
  const cls = st === "ready" ? "succeeded" : (st === "drive file" ? "running" : (st === "needs mapping" ? "queued" : "failed"));
  return el("span", { class: `badge ${cls} event-status`, title: (ev.reasons || []).join("\n"), dataset: { status: st } }, st);
}

/** Status, reasons and (when it helps) a "map channels…" button, for the events table. */
export function statusCell(ev, { onMap } = {}) {
  const raw = ev.raw || ev;
  const st = raw.status || "unknown";
  const cell = el("div", { class: "status-cell" }, statusBadge(raw));
  for (const r of raw.reasons || []) cell.appendChild(el("div", { class: "small reason" }, r));
  if (onMap && (st === "needs mapping" || st === "ready")) {
    cell.appendChild(el("button", { type: "button", class: "link map-btn", onclick: () => onMap(raw) },
      st === "ready" ? "channel map…" : "map channels…"));
  }
  return cell;
}

function channelLabel(c) {
  const title = c.title && c.title !== c.id ? `${c.title} (${c.id})` : c.id;
  return `${title} [${c.units || "no units"}]`;
}

/**
 * Open the mapping dialog for an event. vehicles: [{id, name, version}]; vehicleId: the one
 * to start from; onSaved(createdSetup) after a successful save.
 */
export async function openMappingDialog(ev, { vehicles = [], vehicleId = null, onSaved } = {}) {
  let dlg = $("#mapping-dialog");
  if (dlg) dlg.remove();
  dlg = el("dialog", { id: "mapping-dialog", class: "mapping-dialog", "aria-label": `channel map of ${ev.name}` });
  document.body.appendChild(dlg);
  const stat = el("p", { class: "status", hidden: true });
  const vehSel = el("select", { id: "map-vehicle", "aria-label": "vehicle" },
    vehicles.map((v) => el("option", { value: v.id }, `#${v.id} ${v.name}${v.version > 1 ? ` v${v.version}` : ""}`)));
  if (!vehicles.length) vehSel.appendChild(el("option", { value: "" }, "no vehicle yet: add one under Setups"));
  if (vehicleId) vehSel.value = String(vehicleId);
  const nameIn = el("input", { id: "map-name", type: "text", size: 30 });
  const body = el("tbody", {});
  const basis = el("p", { class: "small", id: "map-basis" });
  const save = el("button", { type: "button", class: "primary", id: "map-save" }, "Save as new vehicle version");
  const suggestBtn = el("button", { type: "button", id: "map-suggest" }, "Suggest from titles and ids");
  dlg.append(
    el("h2", {}, `Channel map · ${ev.name}`),
    el("p", { class: "small" }, "Pick the channel of each accelerometer axis. The vehicle's geometry (locations, mounts) is kept; the map is saved as a new version of it, so jobs already run stay reproducible."),
    el("div", { class: "row" }, el("label", {}, "Vehicle ", vehSel), el("label", {}, "Name of the new version ", nameIn)),
    basis,
    el("div", { class: "table-scroll" }, el("table", { class: "grid mapping-table" },
      el("thead", {}, el("tr", {}, ["Accelerometer", "Axis", "Channel (title and id)", "Polarity", "Units"].map((h) => el("th", {}, h)))),
      body)),
    stat,
    el("div", { class: "row" }, suggestBtn, save, el("button", { type: "button", id: "map-cancel", onclick: () => dlg.close() }, "Cancel")));
  let prop = null;

  function rows(names) {
    body.innerHTML = "";
    for (const a of names) {
      ["x", "y", "z"].forEach((axis, i) => {
        const chSel = el("select", { dataset: { acc: a, axis: String(i), role: "channel" }, "aria-label": `${a} ${axis} channel` },
          el("option", { value: "" }, "— pick a channel —"),
          prop.channels.map((c) => el("option", { value: c.id, disabled: !c.acceleration }, channelLabel(c))));
        chSel.addEventListener("change", () => {
          const c = prop.channels.find((x) => x.id === chSel.value);
          if (c?.acceleration_units) unitSel.value = c.acceleration_units;
        });
        const polSel = el("select", { dataset: { acc: a, axis: String(i), role: "polarity" }, "aria-label": `${a} ${axis} polarity` },
          el("option", { value: "1" }, "+1"), el("option", { value: "-1" }, "−1 (inverted)"));
        const unitSel = el("select", { dataset: { acc: a, axis: String(i), role: "units" }, "aria-label": `${a} ${axis} units` },
          UNITS.map((u) => el("option", { value: u }, u)));
        body.appendChild(el("tr", {}, el("td", {}, i === 0 ? el("strong", {}, a) : ""), el("td", {}, axis),
          el("td", {}, chSel), el("td", {}, polSel), el("td", {}, unitSel)));
      });
    }
  }

  function fill(map) {
    for (const [a, m] of Object.entries(map || {})) {
      (m.channels || []).forEach((cid, i) => {
        const sel = body.querySelector(`select[data-acc="${a}"][data-axis="${i}"][data-role=channel]`);
        if (sel && prop.channels.some((c) => c.id === cid)) sel.value = cid;
        const pol = body.querySelector(`select[data-acc="${a}"][data-axis="${i}"][data-role=polarity]`);
        if (pol && m.polarity) pol.value = String(m.polarity[i]);
        const u = body.querySelector(`select[data-acc="${a}"][data-axis="${i}"][data-role=units]`);
        if (u && m.units && UNITS.includes(m.units[i])) u.value = m.units[i];
      });
    }
  }

  function suggest() {
    const s = prop.suggestion;
    fill(s.accelerometers);
    const miss = s.missing.length ? ` No channel found for ${s.missing.join(", ")}.` : "";
    basis.textContent = `Suggested from ${s.basis}.${miss}${s.notes.length ? " " + s.notes.join(" ") : ""}`;
  }

  async function load() {
    status(stat, "Loading the channels…");
    const q = vehSel.value ? `?vehicle_id=${vehSel.value}` : "";
    prop = await api(`/api/events/${ev.id}/mapping${q}`);
    rows(prop.accelerometers);
    const v = vehicles.find((x) => String(x.id) === vehSel.value);
    nameIn.value = `${v ? v.name : "vehicle"} · ${ev.name} channels`;
    // start from the vehicle's own map where it fits the event, else from the suggestion
    if (prop.current && !prop.current_problems.length) {
      fill(prop.current);
      basis.textContent = "The vehicle's current map fits this event.";
    } else {
      suggest();
    }
    status(stat, prop.current_problems.length ? `The vehicle's current map does not fit: ${prop.current_problems.join("; ")}` : "", "info");
    save.disabled = !vehSel.value;
  }

  function readMap() {
    const out = {};
    for (const a of prop.accelerometers) {
      const get = (role) => [0, 1, 2].map((i) => body.querySelector(`select[data-acc="${a}"][data-axis="${i}"][data-role=${role}]`).value);
      out[a] = { channels: get("channel"), polarity: get("polarity").map(Number), units: get("units") };
    }
    return out;
  }

  suggestBtn.addEventListener("click", suggest);
  vehSel.addEventListener("change", () => load().catch((e) => status(stat, e.message, "error")));
  save.addEventListener("click", async () => {
    const map = readMap();
    const empty = Object.entries(map).flatMap(([a, m]) => m.channels.map((c, i) => (c ? null : `${a} ${"xyz"[i]}`))).filter(Boolean);
    if (empty.length) { status(stat, `Pick a channel for ${empty.join(", ")}.`, "error"); return; }
    status(stat, "Saving…");
    save.disabled = true;
    try {
      const created = await api(`/api/events/${ev.id}/mapping`, { method: "POST",
        json: { vehicle_id: Number(vehSel.value), accelerometers: map, name: nameIn.value.trim() || null } });
      status(stat, `Saved as vehicle #${created.id} (${created.name} v${created.version}).`, "ok");
      dlg.dataset.saved = String(created.id);
      if (onSaved) await onSaved(created);
      dlg.close();
    } catch (e) {
      status(stat, `Not saved: ${e.message}`, "error");
    } finally { save.disabled = false; }
  });
  dlg.showModal();
  try { await load(); } catch (e) { status(stat, `Could not load the channels: ${e.message}`, "error"); }
  dlg.dataset.ready = "true";
  return dlg;
}
