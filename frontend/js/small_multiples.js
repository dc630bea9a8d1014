// Small multiples per mount: one panel per mount with its x, y, z channels, panels stacked
// on one shared time axis (bushing loads and deflections on the job page).

import { COLORS } from "./plots.js";

const AXES = ["x", "y", "z"];
const AXIS_COLORS = [COLORS[0], COLORS[1], COLORS[2]];

/**
 * Specs and layout for timePlot: channels [{name, units}] named `${prefix}${mount}_${axis}`;
 * url(name) gives a channel's data URL; quantity ("force") and unit ("N") title each panel.
 */
export function perMountPlot(channels, prefix, url, quantity, unit) {
  const mounts = [];
  for (const c of channels) {
    const m = c.name.slice(prefix.length).replace(/_[xyz]$/, "");
    if (!mounts.includes(m)) mounts.push(m);
  }
  const specs = [];
  const layout = { grid: { rows: mounts.length, columns: 1, pattern: "coupled", roworder: "top to bottom", ygap: 0.18 },
    showlegend: false, annotations: [], xaxis: { title: { text: "time [s]" }, zeroline: false } };
  mounts.forEach((m, i) => {
    const ya = i === 0 ? "y" : `y${i + 1}`;
    AXES.forEach((ax, j) => {
      const c = channels.find((cc) => cc.name === `${prefix}${m}_${ax}`);
      if (!c) return;
      specs.push({ url: url(c.name), label: `${m}_${ax}`, channel: c.name, color: AXIS_COLORS[j], yaxis: ya, xaxis: "x",
        units: c.units || unit });
    });
    layout[`yaxis${i === 0 ? "" : i + 1}`] = { title: { text: `${m} ${quantity} [${unit}]`, standoff: 6 }, zeroline: true, automargin: true };
    layout.annotations.push({ text: `<b>mount ${m}</b>: ${AXES.map((ax, j) => `<span style="color:${AXIS_COLORS[j]}">— ${ax}</span>`).join("  ")}`,
      xref: "paper", yref: `${ya} domain`, x: 0, y: 1, xanchor: "left", yanchor: "bottom", showarrow: false, font: { size: 11 } });
  });
  return { specs, layout, mounts, height: 60 + 170 * mounts.length };
}
