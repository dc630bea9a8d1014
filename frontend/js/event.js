// The event page: status and reasons, quality flags (table and marks on the channel plot),
// the channel list with ids and titles, and the channel-mapping dialog.

import { api, asList } from "./api.js";
import { $, el, fmt, initTokenWidget, plotRegistry, status } from "./util.js";
import { plotError, timePlot } from "./plots.js";
import { markFlags, qualitySummary, qualityTable } from "./quality.js";
import { openMappingDialog, statusCell } from "./mapping.js";

const reg = plotRegistry();
const eventId = Number(window.location.pathname.split("/").filter(Boolean).pop());
const state = { ev: null, flags: [], vehicles: [] };

function channelRows(ev) {
  const count = {};
  for (const f of state.flags) count[f.channel] = (count[f.channel] || 0) + 1;
  return el("div", { class: "table-scroll" }, el("table", { class: "grid" },
    el("thead", {}, el("tr", {}, ["Id", "Title", "Units", "Samples", "Rate [Hz]", "File", "Flags"].map((h, i) => el("th", { class: i === 3 || i === 4 || i === 6 ? "num" : "" }, h)))),
    el("tbody", {}, ev.channels.map((c) => el("tr", { dataset: { channel: c.name } },
      el("td", {}, el("button", { type: "button", class: "link", onclick: () => showChannel(c.name) }, c.name)),
      el("td", {}, c.title || ""), el("td", {}, c.units || ""),
      el("td", { class: "num" }, String(c.samples)), el("td", { class: "num" }, fmt(c.rate)),
      el("td", { class: "small" }, c.source || ""), el("td", { class: "num" }, String(count[c.name] || 0)))))));
}

async function showChannel(name) {
  $("#ev-channel").value = name;
  const div = $("#ev-plot");
  if (div.data) window.Plotly.purge(div);
  div.innerHTML = "";
  div.appendChild(el("p", { class: "loading" }, `Loading channel ${name}…`));
  const c = state.ev.channels.find((x) => x.name === name);
  try {
    await timePlot(div, [{ url: `/api/events/${eventId}/channels/${encodeURIComponent(name)}`, label: c.title || name, color: "#1f5fa8", units: c.units }],
      { title: `${state.ev.name} · ${c.title && c.title !== name ? `${c.title} (${name})` : name}`, ytitle: `${c.title || name} [${c.units || "-"}]`, height: 320, id: "ev-plot" });
    await markFlags(div, state.flags, name);
    reg.plots["ev-plot"].channel = name;
  } catch (e) { plotError(div, `Could not load channel ${name}: ${e.message}`); }
}

async function loadEvent() {
  state.ev = await api(`/api/events/${eventId}`);
  const ev = state.ev;
  document.title = `VMAST — event ${ev.name}`;
  $("#event-title").textContent = `Event ${ev.name}`;
  $("#event-subtitle").textContent = `#${ev.id} · ${ev.kind.toUpperCase()} · ${ev.channels.length} channels · ${fmt(ev.rate_hz)} Hz · ${fmt(ev.duration_s)} s`;
  const box = $("#event-status");
  box.innerHTML = "";
  box.appendChild(statusCell(ev));
  $("#map-btn").hidden = !(ev.status === "needs mapping" || ev.status === "ready");
}

async function loadQualityFlags() {
  try {
    const q = await api(`/api/events/${eventId}/quality`);
    state.flags = q.flags || [];
    status($("#quality-summary"), qualitySummary(state.flags), state.flags.length ? "info" : "ok");
  } catch (e) {
    state.flags = [];
    status($("#quality-summary"), `Could not check the event: ${e.message}`, "error");
  }
  const box = $("#quality-flags");
  box.innerHTML = "";
  box.appendChild(qualityTable(state.flags, { onPick: (f) => showChannel(f.channel) }));
}

async function start() {
  initTokenWidget();
  try {
    await loadEvent();
  } catch (e) {
    status($("#event-msg"), `Could not load event ${eventId}: ${e.message}`, "error");
    reg.ready = true;
    return;
  }
  await loadQualityFlags();
  const sel = $("#ev-channel");
  for (const c of state.ev.channels) sel.appendChild(el("option", { value: c.name }, c.title && c.title !== c.name ? `${c.title} (${c.name}) [${c.units}]` : `${c.name} [${c.units}]`));
  sel.addEventListener("change", () => showChannel(sel.value));
  $("#ev-channel-table").appendChild(channelRows(state.ev));
  $("#map-btn").addEventListener("click", async () => {
    state.vehicles = asList(await api("/api/vehicles"), "vehicles");
    await openMappingDialog(state.ev, { vehicles: state.vehicles,
      vehicleId: state.vehicles.length ? state.vehicles[state.vehicles.length - 1].id : null,
      onSaved: async (created) => { await loadEvent(); status($("#event-msg"), `Saved as vehicle #${created.id}: the event is now ${state.ev.status}.`, "ok"); } });
  });
  const first = state.flags.length ? state.flags[0].channel : state.ev.channels[0]?.name;
  if (first) await showChannel(first);
  reg.ready = true;
}

start();
