// Mount geometry on the powertrain form: mount frames (axes_deg), coupled 3×3 rate matrices,
// torque rods ([links]), and a 3-D plot of the layout (mount axes, rods, centre of mass) so that
// an engineer can check the geometry at a glance. Conventions: docs/shaking.md — global frame
// x rearward, y right, z up [mm]; axes_deg = [yaw, pitch, roll] (ZYX), R_PM = Rz·Ry·Rx.

import { $, el } from "./util.js";
import { PLOT_CONFIG, baseLayout, plotError, plotlyReady, drawPlot } from "./plots.js";

const AXIS_COLORS = ["#c0392b", "#2a9d5c", "#1f5fa8"];   // mount x, y, z
const DEG = Math.PI / 180;
export const AXIS_MM = 120;   // drawn length of a mount axis [mm]

/** R_PM = Rz(yaw)·Ry(pitch)·Rx(roll) for axes_deg = [yaw, pitch, roll] [deg] (rows of 3). */
export function mountRotation(axesDeg = [0, 0, 0]) {
  const [y, p, r] = axesDeg.map((a) => Number(a) * DEG);
  const cy = Math.cos(y), sy = Math.sin(y), cp = Math.cos(p), sp = Math.sin(p), cr = Math.cos(r), sr = Math.sin(r);
  return [
    [cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
    [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
    [-sp, cp * sr, cp * cr],
  ];
}

/** Plotly traces of the layout: mounts (points, labels, their x/y/z axes), rods, CM. */
export function layoutTraces(cfg, { axisLength = AXIS_MM } = {}) {
  const traces = [];
  const mounts = Object.entries(cfg.mounts || {}).filter(([, m]) => Array.isArray(m?.location_mm));
  traces.push({ type: "scatter3d", mode: "markers+text", name: "mounts",
    x: mounts.map(([, m]) => m.location_mm[0]), y: mounts.map(([, m]) => m.location_mm[1]),
    z: mounts.map(([, m]) => m.location_mm[2]), text: mounts.map(([n]) => n), textposition: "top center",
    marker: { size: 5, color: "#333" }, hovertemplate: "mount %{text}<br>%{x}, %{y}, %{z} mm<extra></extra>" });
  for (let a = 0; a < 3; a++) {
    const xs = [], ys = [], zs = [], txt = [];
    for (const [n, m] of mounts) {
      const R = mountRotation(m.axes_deg || [0, 0, 0]);
      const p = m.location_mm;
      xs.push(p[0], p[0] + axisLength * R[0][a], null);
      ys.push(p[1], p[1] + axisLength * R[1][a], null);
      zs.push(p[2], p[2] + axisLength * R[2][a], null);
      txt.push(n, n, "");
    }
    traces.push({ type: "scatter3d", mode: "lines", name: `mount ${"xyz"[a]} axis`, x: xs, y: ys, z: zs,
      text: txt, line: { color: AXIS_COLORS[a], width: 6 }, hovertemplate: `mount %{text} ${"xyz"[a]} axis<extra></extra>` });
  }
  const links = Object.entries(cfg.links || {}).filter(([, l]) => Array.isArray(l?.chassis_mm) && Array.isArray(l?.powertrain_mm));
  if (links.length) {
    const xs = [], ys = [], zs = [], txt = [];
    for (const [n, l] of links) {
      xs.push(l.powertrain_mm[0], l.chassis_mm[0], null);
      ys.push(l.powertrain_mm[1], l.chassis_mm[1], null);
      zs.push(l.powertrain_mm[2], l.chassis_mm[2], null);
      txt.push(`${n} powertrain end`, `${n} chassis end (${l.chassis_point ?? "?"})`, "");
    }
    traces.push({ type: "scatter3d", mode: "lines+markers", name: "torque rods", x: xs, y: ys, z: zs, text: txt,
      line: { color: "#7b4fa8", width: 10 }, marker: { size: 4, color: "#7b4fa8", symbol: "diamond" },
      hovertemplate: "%{text}<br>%{x}, %{y}, %{z} mm<extra></extra>" });
  }
  if (Array.isArray(cfg.cm_mm)) {
    traces.push({ type: "scatter3d", mode: "markers+text", name: "centre of mass", x: [cfg.cm_mm[0]], y: [cfg.cm_mm[1]],
      z: [cfg.cm_mm[2]], text: ["CM"], textposition: "bottom center", marker: { size: 6, color: "#d9822b", symbol: "cross" },
      hovertemplate: "centre of mass<br>%{x}, %{y}, %{z} mm<extra></extra>" });
  }
  return traces;
}

/** Draw (or redraw) the layout of a powertrain configuration into div. */
export async function drawMountLayout(div, cfg) {
  if (!div) return;
  try {
    await plotlyReady();
    const traces = layoutTraces(cfg);
    const ax = (t) => ({ title: { text: t }, zeroline: false });
    const layout = baseLayout({ height: 520, margin: { l: 0, r: 0, t: 34, b: 0 },
      title: { text: `Mount layout [mm], global frame (x rearward, y right, z up): mount axes x/y/z red/green/blue (${AXIS_MM} mm), torque rods purple`, font: { size: 13 } },
      scene: { aspectmode: "data", xaxis: ax("x [mm]"), yaxis: ax("y [mm]"), zaxis: ax("z [mm]"),
        domain: { x: [0, 1], y: [0.06, 1] }, camera: { eye: { x: -1.5, y: -1.5, z: 0.95 } } },
      legend: { orientation: "h", y: -0.02 }, hovermode: "closest" });
    await drawPlot(div, traces, layout, PLOT_CONFIG);
    div.dataset.rendered = "ok";
    div.dataset.traces = String(traces.length);
  } catch (e) {
    plotError(div, `Could not draw the mount layout: ${e.message}`);
  }
}

/** The geometry edits: each takes the form's configuration and returns the edited one. */
export const EDITS = {
  incline(cfg, m) {
    if (!cfg.mounts?.[m]) return cfg;
    if (!Array.isArray(cfg.mounts[m].axes_deg)) cfg.mounts[m].axes_deg = [0, 0, 0];
    return cfg;
  },
  couple(cfg, m) {
    const b = cfg.mounts?.[m];
    if (!b || b.curve) return cfg;                      // matrices do not go with curves
    const diag = (v) => [0, 1, 2].map((i) => [0, 1, 2].map((j) => (i === j ? Number(v?.[i] ?? 0) : 0)));
    if (Array.isArray(b.stiffness_n_per_mm)) { b.stiffness_matrix_n_per_mm = diag(b.stiffness_n_per_mm); delete b.stiffness_n_per_mm; }
    if (Array.isArray(b.damping_n_s_per_mm)) { b.damping_matrix_n_s_per_mm = diag(b.damping_n_s_per_mm); delete b.damping_n_s_per_mm; }
    return cfg;
  },
  /** Replace a mount by a torque rod whose chassis end is the mount's location (it follows the
   *  mount's drive channels) and whose powertrain end is 150 mm towards the centre of mass. */
  rod(cfg, m) {
    const b = cfg.mounts?.[m];
    if (!b || Object.keys(cfg.mounts).length < 2) return cfg;
    const c = b.location_mm.map(Number);
    const cm = (cfg.cm_mm || c).map(Number);
    const d = cm.map((x, i) => x - c[i]);
    const n = Math.hypot(...d) || 1;
    const pe = c.map((x, i) => Number((x + 150 * d[i] / n).toFixed(1)));
    cfg.links = cfg.links || {};
    let name = `rod_${m}`;
    while (cfg.links[name] || cfg.mounts[name]) name += "_";
    cfg.links[name] = { chassis_point: m, chassis_mm: c, powertrain_mm: pe, stiffness_n_per_mm: 800.0, damping_n_s_per_mm: 2.0 };
    delete cfg.mounts[m];
    return cfg;
  },
};

/**
 * The tools row (mount select + buttons) for the powertrain form.
 * ``readForm()`` gives the form's configuration, ``apply(cfg, message)`` rebuilds the form.
 */
export function initMountTools(box, { readForm, apply }) {
  if (!box) return;
  box.innerHTML = "";
  const sel = el("select", { id: "geometry-mount", "aria-label": "mount for the geometry edits" });
  const run = (what, message) => () => {
    const m = sel.value;
    if (!m) return;
    const cfg = EDITS[what](readForm(), m);
    apply(cfg, message(m));
  };
  box.append(
    el("span", {}, "Mount geometry:"), sel,
    el("button", { type: "button", id: "geometry-incline", onclick: run("incline", (m) => `Mount ${m}: set its axes (axes_deg = [yaw, pitch, roll] in degrees, ZYX).`) }, "Incline axes"),
    el("button", { type: "button", id: "geometry-couple", onclick: run("couple", (m) => `Mount ${m}: rates as symmetric 3×3 matrices (mount frame); edit the off-diagonal terms.`) }, "Coupled 3×3 rates"),
    el("button", { type: "button", id: "geometry-rod", onclick: run("rod", (m) => `Mount ${m} replaced by a torque rod following its drive channels ${m}_x, ${m}_y, ${m}_z; check the rod's ends.`) }, "Replace by torque rod"),
  );
}

/** Refresh the tools' mount list and the layout plot from a configuration. */
export function refreshMountGeometry(cfg) {
  const sel = $("#geometry-mount");
  if (sel) {
    const keep = sel.value;
    sel.innerHTML = "";
    for (const m of Object.keys(cfg.mounts || {})) sel.appendChild(el("option", { value: m }, m));
    if (keep && cfg.mounts?.[keep]) sel.value = keep;
  }
  const div = $("#mount-layout");
  if (div && !div.closest("[hidden]")) drawMountLayout(div, cfg);
}
