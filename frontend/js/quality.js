// Event quality flags (spikes, drop-outs, clipping, offset jumps, drift, non-finite):
// the table of flags and their marks on a channel plot. Used by the event page and the
// job page's drive-file report.

import { api } from "./api.js";
import { el, fmt } from "./util.js";

export const KIND_LABEL = {
  spike: "spike", dropout: "drop-out", clipping: "clipping", offset_jump: "offset jump",
  drift: "drift", non_finite: "non-finite",
};
const KIND_COLOR = {
  spike: "#c0392b", dropout: "#7b4fa8", clipping: "#d9822b", offset_jump: "#17a2b8",
  drift: "#7f6b00", non_finite: "#5a6b7b",
};

export async function loadQuality(eventId) {
  return api(`/api/events/${eventId}/quality`);
}

/** "3 flags: 2 spikes, 1 drop-out" or "no faults found". */
export function qualitySummary(flags) {
  if (!flags || !flags.length) return "no faults found";
  const counts = {};
  for (const f of flags) counts[f.kind] = (counts[f.kind] || 0) + 1;
  const parts = Object.entries(counts).map(([k, n]) => `${n} ${KIND_LABEL[k] || k}${n > 1 ? "s" : ""}`);
  return `${flags.length} flag${flags.length > 1 ? "s" : ""}: ${parts.join(", ")}`;
}

/** One row per flag: channel, kind, start–end [s], duration [ms], size [units], detail. */
export function qualityTable(flags, { onPick, showRepaired = false } = {}) {
  if (!flags || !flags.length) return el("p", { class: "small ok-text" }, "No faults found: no spikes, drop-outs, clipping, offset jumps, drift or non-finite samples.");
  const head = ["Channel", "Kind", "Start [s]", "End [s]", "Samples", "Size", "Detail"];
  if (showRepaired) head.push("Repaired");
  return el("div", { class: "table-scroll" }, el("table", { class: "grid quality-table" },
    el("thead", {}, el("tr", {}, head.map((h, i) => el("th", { class: i >= 2 && i <= 5 ? "num" : "" }, h)))),
    el("tbody", {}, flags.map((f) => el("tr", { dataset: { kind: f.kind, channel: f.channel } },
      el("td", {}, onPick ? el("button", { type: "button", class: "link", onclick: () => onPick(f) }, f.channel) : f.channel),
      el("td", {}, el("span", { class: "flag-kind", style: `border-color:${KIND_COLOR[f.kind] || "#888"}` }, KIND_LABEL[f.kind] || f.kind)),
      el("td", { class: "num" }, fmt(f.start_s, 5)),
      el("td", { class: "num" }, fmt(f.end_s, 5)),
      el("td", { class: "num" }, String(f.samples)),
      el("td", { class: "num" }, f.kind === "non_finite" ? `${f.samples} samples` : `${fmt(f.size)} ${f.units || ""}`),
      el("td", { class: "small" }, f.detail || ""),
      showRepaired ? el("td", {}, f.repaired ? "yes" : "no") : null)))));
}

/** Plotly shapes marking a channel's flags (a band per flag, at least 2 px wide). */
export function flagShapes(flags, channel) {
  return (flags || []).filter((f) => f.channel === channel).map((f) => ({
    type: "rect", xref: "x", yref: "paper", x0: f.start_s, x1: Math.max(f.end_s, f.start_s),
    y0: 0, y1: 1, fillcolor: KIND_COLOR[f.kind] || "#888", opacity: 0.25,
    line: { color: KIND_COLOR[f.kind] || "#888", width: 2 }, layer: "below",
  }));
}

/** Annotations naming each marked flag above the plot (at most 12, the rest in the table). */
export function flagAnnotations(flags, channel) {
  return (flags || []).filter((f) => f.channel === channel).slice(0, 12).map((f, i) => ({
    x: 0.5 * (f.start_s + f.end_s), xref: "x", y: 1, yref: "paper", yanchor: "bottom",
    text: KIND_LABEL[f.kind] || f.kind, showarrow: false, font: { size: 10, color: KIND_COLOR[f.kind] || "#444" },
    yshift: (i % 2) * 11,
  }));
}

/** Mark the flags of `channel` on an existing Plotly plot. */
export async function markFlags(div, flags, channel) {
  if (!window.Plotly || !div || !div.data) return;
  await window.Plotly.relayout(div, { shapes: flagShapes(flags, channel), annotations: flagAnnotations(flags, channel) });
  div.dataset.flags = String(flagShapes(flags, channel).length);
}
