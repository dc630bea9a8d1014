// Plotting helpers: channel envelopes sized to the plot, full resolution on zoom, linked zoom.
//
// A long trace is first fetched as a min/max envelope of at most `max_points` points (about two
// per horizontal pixel). When the user zooms (plotly_relayout), the visible window is fetched
// again (t_start/t_end) at full resolution, or as an envelope of the same size if it still holds
// more samples than pixels, so what is on screen is always exact to the pixel. Traces with many points on
// screen use WebGL (scattergl) when the browser has it; envelopes stay SVG (crisp in print).

import { api } from "./api.js";
import { fetchChannelsBinary } from "./channel_binary.js";
import { plotRegistry } from "./util.js";

/* global Plotly */

export const GL_THRESHOLD = 6000;     // points per trace above which WebGL is used
const fullCache = new Map();          // url -> Promise<series>

/**
 * Draw (``Plotly.react``, or ``Plotly.newPlot`` with ``fresh``) with the plot div's CSS height
 * set to the layout's first, so that plots keep their height when resized. A plot drawn with
 * a layout height but no width is autosized by Plotly's responsive resize — plotly.js 4 from a
 * ResizeObserver on the div (the scrollbar appearing, a wider window, a linked zoom), earlier
 * versions on the window's resize event — which deletes the layout's height and measures the
 * div instead; a div only as tall as its CSS (`.plot`'s min-height) made every such plot
 * 120 px tall. Every plot of the pages is drawn through here.
 */
export function drawPlot(div, data, layout, config = PLOT_CONFIG, { fresh = false } = {}) {
  const el = typeof div === "string" ? document.getElementById(div) : div;
  if (el && layout && layout.height && !layout.width) el.style.height = `${layout.height}px`;
  return fresh ? Plotly.newPlot(el, data, layout, config) : Plotly.react(el, data, layout, config);
}

/** {@link drawPlot} by ``Plotly.newPlot`` (a plot drawn anew, not updated). */
export const sizedNewPlot = (div, data, layout, config = PLOT_CONFIG) =>
  drawPlot(div, data, layout, config, { fresh: true });

let plotlyPromise = null;
/**
 * Plotly, once plotly.min.js has run; everything that draws awaits this first.
 *
 * A page names the script with id "plotly-js", either as a deferred `<script>` placed after
 * the page's module (it runs once the document is parsed), or as a `<link rel="preload">`
 * (the results page): the file downloads at once, but runs only once asked for — by
 * {@link loadPlotly} at once, else one task after the first caller here — so that the
 * page's API requests are on the wire before the ~1 s of evaluating plotly.min.js holds the
 * main thread (their answers arrive meanwhile).
 */
export function plotlyReady() { return startPlotly(false); }

/**
 * Start running a preloaded plotly.min.js now. The browser compiles it off the main thread
 * first (a few hundred ms for its 4.8 MB) and runs it in a later task: a caller that sends
 * its requests in this task (e.g. {@link timePlot}'s first reads, sent at the end of the
 * task that calls it) has them out before Plotly runs, and the compiling overlaps its work.
 */
export function loadPlotly() { return startPlotly(true); }

function startPlotly(now) {
  if (window.Plotly) return Promise.resolve(window.Plotly);
  if (!plotlyPromise) {
    plotlyPromise = new Promise((resolve, reject) => {
      const tag = document.getElementById("plotly-js");
      const done = () => (window.Plotly ? resolve(window.Plotly) : reject(new Error("plotly.min.js did not load")));
      const failed = () => reject(new Error("plotly.min.js could not be loaded from /static/vendor/"));
      if (tag && tag.tagName === "LINK") {
        const insert = () => {
          const s = document.createElement("script");
          s.src = tag.href;
          s.addEventListener("load", done, { once: true });
          s.addEventListener("error", failed, { once: true });
          document.head.appendChild(s);
        };
        if (now) insert();
        else setTimeout(insert, 0);   // after the channel reads' flush (also a 0 ms timer, queued earlier)
        return;
      }
      if (!tag) { window.addEventListener("load", done, { once: true }); return; }
      tag.addEventListener("load", done, { once: true });
      tag.addEventListener("error", failed, { once: true });
      window.addEventListener("load", done, { once: true });
    });
  }
  return plotlyPromise;
}

let webgl = null;
export function hasWebGL() {
  if (webgl !== null) return webgl;
  try {
    const c = document.createElement("canvas");
    webgl = !!(window.WebGLRenderingContext && (c.getContext("webgl") || c.getContext("experimental-webgl")));
  } catch (e) { webgl = false; }
  return webgl;
}

export const COLORS = ["#1f5fa8", "#d9822b", "#2a9d5c", "#c0392b", "#7b4fa8", "#7f6b00",
  "#d45d9a", "#5a6b7b", "#17a2b8"];

export const PLOT_CONFIG = { responsive: true, displaylogo: false,
  modeBarButtonsToRemove: ["lasso2d", "select2d"] };

/**
 * Text for Plotly. Plotly renders a subset of HTML in titles, legends, tick labels and hover
 * text (an `<a href>` in an event name would become a link), so every name that comes from a
 * file or a user goes through this: `<`, `>` and `&` become entities, which Plotly shows as
 * the characters themselves.
 */
export function plotText(s) {
  return String(s ?? "").replace(/&/g, "&amp;").replace(/</g, "&lt;").replace(/>/g, "&gt;");
}

/** Left and right margins of {@link baseLayout} [px]: the plot area is the div less these. */
export const PLOT_MARGIN = { l: 72, r: 24 };

export function baseLayout(extra = {}) {
  if (extra.title && typeof extra.title.text === "string") {
    extra = { ...extra, title: { ...extra.title, text: plotText(extra.title.text) } };
  }
  return readableAxes({
    // wide enough for the usual tick labels and axis titles (and the last x tick label, which
    // overhangs the right edge): automargin then has nothing to push and Plotly draws once,
    // not a second time with grown margins (a quarter of the drawing time of the results page)
    margin: { ...PLOT_MARGIN, t: 44, b: 48 },
    font: { family: "system-ui, -apple-system, Segoe UI, Roboto, sans-serif", size: 12 },
    paper_bgcolor: "#fff", plot_bgcolor: "#fff",
    legend: { orientation: "h", x: 1, xanchor: "right", y: 1.0, yanchor: "bottom" },
    hovermode: "x",
    ...extra,
  });
}

/**
 * Every axis grows its margin to fit its tick labels and title (no clipped axis titles), and
 * log axes label their ticks as numbers (1, 10, 100, 10⁻⁵), not SI letters such as "100μ".
 * Tick labels are not checked one by one for overflowing the plot's box ("allow": with the
 * margins fitting them, none does; the check measures every label, a forced layout each).
 */
export function readableAxes(layout) {
  for (const [k, ax] of Object.entries(layout)) {
    if (!/^[xy]axis\d*$/.test(k) || !ax || typeof ax !== "object") continue;
    if (ax.automargin === undefined) ax.automargin = true;
    if (ax.ticklabeloverflow === undefined) ax.ticklabeloverflow = "allow";
    if (ax.type === "log" && ax.exponentformat === undefined) {
      ax.exponentformat = "power";
      ax.showexponent = "all";
    }
  }
  if (!layout.xaxis) layout.xaxis = { automargin: true, ticklabeloverflow: "allow" };
  if (!layout.yaxis) layout.yaxis = { automargin: true, ticklabeloverflow: "allow" };
  return layout;
}

/**
 * Points to ask for: about one per pixel of the plot area (the div's width less the left and
 * right margins, times `fraction` for one of several panels side by side) — the min and the
 * max of one bucket per 2 px, so the band a dense signal fills is as tall as the samples'
 * and the screen shows all there is; more points only cost reading, parsing and drawing time.
 */
export function pointsFor(div, fraction = 1, margin = PLOT_MARGIN) {
  const w = Math.max(300, (div && div.clientWidth) || 800);
  const area = Math.max(100, w - (margin.l ?? PLOT_MARGIN.l) - (margin.r ?? PLOT_MARGIN.r)) * fraction;
  return Math.min(4000, Math.max(200, 2 * Math.round(area / 2)));
}

function arr(x) { return x == null ? null : Array.from(x); }

/**
 * Normalise a channel payload from the API into {t, y, units, name, envelope, stats, n, dt}.
 * Accepts {t|time|x, y|data|values} or {t, min, max} envelopes or {data, dt, t0}.
 */
export function normalizeSeries(p) {
  if (!p || typeof p !== "object") throw new Error("empty channel payload");
  const units = p.units ?? p.unit ?? "";
  const name = p.name ?? p.channel ?? p.id ?? "";
  let t = arr(p.t ?? p.time ?? p.x);
  let y = arr(p.y ?? p.values ?? p.data ?? p.value);
  const lo = arr(p.min ?? p.ymin ?? p.lower);
  const hi = arr(p.max ?? p.ymax ?? p.upper);
  if ((!y || !y.length) && lo && hi && Array.isArray(lo)) {
    // interleave min and max at each bucket so one line traces the band
    const tt = t || lo.map((_, i) => (p.t0 || 0) + i * (p.dt || 1));
    t = []; y = [];
    for (let i = 0; i < lo.length; i++) {
      t.push(tt[i], tt[i]); y.push(lo[i], hi[i]);
    }
  }
  if (!y) throw new Error(`channel ${name}: no data in the answer`);
  if (!t) {
    const dt = p.dt ?? (p.rate ? 1 / p.rate : (p.fs ? 1 / p.fs : 1));
    const t0 = p.t0 ?? 0;
    t = y.map((_, i) => t0 + i * dt);
  }
  return {
    t, y, units, name,
    envelope: !!(p.envelope ?? p.decimated ?? (p.n && p.n > y.length)),
    n: p.n ?? p.samples ?? y.length,
    dt: p.dt ?? (t.length > 1 ? t[1] - t[0] : null),
    stats: p.stats ?? null,
    raw: p,
  };
}

const JOB_CHANNEL = /^(\/api\/jobs\/[^/]+\/channels\/[^/?]+)\/([^/?]+)$/;

// Channel reads of one job result group with the same query (points, window), asked for in
// the same turn of the event loop — the plots of a page as they start, the panels of a linked
// zoom — go out as one request, `/api/jobs/{id}/channels/{group}?names=a,b,…&<query>`, its
// answer in binary (`&format=binary`, channel_binary.js).
// If that request fails (a channel a plot asks for does not exist), each channel is asked
// for on its own, so that only the missing one fails.
const pendingReads = new Map();   // base + "?" + query -> {base, query, names: Map(name -> callbacks)}

function flushReads(key) {
  const p = pendingReads.get(key);
  pendingReads.delete(key);
  const settle = (cbs, pr) => pr.then((c) => cbs.forEach(([res]) => res(c)), (e) => cbs.forEach(([, rej]) => rej(e)));
  const names = [...p.names.keys()];
  const one = (n) => api(`${p.base}/${encodeURIComponent(n)}?${p.query}`).then(normalizeSeries);
  // float64 arrays behind a JSON header (channel_binary.js): the same numbers as JSON
  fetchChannelsBinary(`${p.base}?names=${encodeURIComponent(names.join(","))}&${p.query}`).then((r) => {
    const got = new Map(r.channels.map((c) => [c.name, c]));
    for (const [n, cbs] of p.names) {
      settle(cbs, got.has(n) ? Promise.resolve(normalizeSeries(got.get(n))) : one(n));
    }
  }, () => { for (const [n, cbs] of p.names) settle(cbs, one(n)); });
}

/** One channel of a job result group, read together with the others asked for now (in this
 * turn of the event loop; `soon`: in this task, before tasks already queued — such as other
 * plots' drawing — run). */
function groupRead(base, name, query, soon = false) {
  const key = `${base}?${query}`;
  let p = pendingReads.get(key);
  if (!p) {
    p = { base, query, names: new Map() };
    pendingReads.set(key, p);
    if (soon) queueMicrotask(() => flushReads(key));
    else setTimeout(() => flushReads(key), 0);
  }
  return new Promise((resolve, reject) => {
    if (!p.names.has(name)) p.names.set(name, []);
    p.names.get(name).push([resolve, reject]);
  });
}

/** A channel at `url` with the query `params`: through {@link groupRead} when it is a job
 * result channel, else on its own. */
function readChannel(url, params, soon = false) {
  const m = JOB_CHANNEL.exec(url);
  const name = m ? decodeURIComponent(m[2]) : "";
  const query = new URLSearchParams(params).toString();
  if (!m || name.includes(",")) return api(`${url}${url.includes("?") ? "&" : "?"}${query}`).then(normalizeSeries);
  return groupRead(m[1], name, query, soon);
}

/**
 * Envelopes of a plot's channels, one promise per spec: the channels of one job result group
 * come in one request (`/api/jobs/{id}/channels/{group}?names=…`, shared with the other plots
 * asking at the same time), anything else one by one.
 */
export function fetchEnvelopes(specs, maxPoints, soon = false) {
  return specs.map((s) => readChannel(s.url, { max_points: maxPoints }, soon));
}

/** Every sample of a channel (cached: used for rainflow counting in the page). */
export function fetchFull(url) {
  if (!fullCache.has(url)) {
    const pr = api(url).then(normalizeSeries);
    pr.catch(() => fullCache.delete(url));
    fullCache.set(url, pr);
  }
  return fullCache.get(url);
}

const scaledCache = new WeakMap();
/** The series with y multiplied by `scale` (unit conversion, e.g. mm/s² to g). */
function scaled(series, scale) {
  if (!scale || scale === 1) return series;
  if (!scaledCache.has(series)) scaledCache.set(series, new Map());
  const m = scaledCache.get(series);
  if (!m.has(scale)) {
    const st = series.stats;
    m.set(scale, { ...series, y: series.y.map((v) => v * scale),
      stats: st ? Object.fromEntries(Object.entries(st).map(([k, v]) => [k, typeof v === "number" ? v * Math.abs(scale) : v])) : null });
  }
  return m.get(scale);
}

/** Min/max envelope of (t, y) within [t0, t1] with at most maxPoints points. */
export function envelope(t, y, t0, t1, maxPoints) {
  let i0 = 0, i1 = t.length;
  if (t0 != null) { i0 = lowerBound(t, t0); i0 = Math.max(0, i0 - 1); }
  if (t1 != null) { i1 = Math.min(t.length, lowerBound(t, t1) + 1); }
  const n = i1 - i0;
  if (n <= maxPoints) return { t: t.slice(i0, i1), y: y.slice(i0, i1), exact: true };
  const buckets = Math.max(1, Math.floor(maxPoints / 2));
  const per = n / buckets;
  const tt = [], yy = [];
  for (let b = 0; b < buckets; b++) {
    const a = i0 + Math.floor(b * per), e = Math.min(i1, i0 + Math.floor((b + 1) * per));
    if (e <= a) continue;
    let imin = a, imax = a;
    for (let i = a + 1; i < e; i++) {
      if (y[i] < y[imin]) imin = i;
      if (y[i] > y[imax]) imax = i;
    }
    if (imin <= imax) { tt.push(t[imin], t[imax]); yy.push(y[imin], y[imax]); }
    else { tt.push(t[imax], t[imin]); yy.push(y[imax], y[imin]); }
  }
  return { t: tt, y: yy, exact: false };
}

function lowerBound(a, x) {
  let lo = 0, hi = a.length;
  while (lo < hi) { const m = (lo + hi) >> 1; if (a[m] < x) lo = m + 1; else hi = m; }
  return lo;
}

/** Statistics of a full-resolution series. */
export function seriesStats(y) {
  let mx = -Infinity, mn = Infinity, s2 = 0;
  for (const v of y) { if (v > mx) mx = v; if (v < mn) mn = v; s2 += v * v; }
  return { max: mx, min: mn, rms: y.length ? Math.sqrt(s2 / y.length) : NaN };
}

/** Register a rendered plot (for tests/benchmark: traces, axes, points). */
export function registerPlot(id, div) {
  const reg = plotRegistry();
  const data = div.data || [];
  const points = data.reduce((s, tr) => s + ((tr.y && tr.y.length) || (tr.z && tr.z.length) || 0), 0);
  const axes = Object.keys(div._fullLayout || {}).filter((k) => /^[xy]axis\d*$/.test(k));
  reg.plots[id] = { traces: data.length, points, axes: axes.length, types: data.map((d) => d.type || "scatter"),
    at: performance.now() };
  div.dataset.rendered = "true";
  div.dataset.traces = String(data.length);
  div.dataset.points = String(points);
}

/**
 * A time-series plot of several channels sharing one x axis (or several y axes / subplots).
 * specs: [{url, label, color, yaxis?, xaxis?, dash?, units?}]
 * `openOn(specs, reads)`, given the specs and the promises of their whole-record series, may
 * resolve to a window [t0, t1] to open on: the window's samples are read for every trace as
 * soon as it is known, ahead of other queued work, and the plot is drawn once, already
 * zoomed (double-click: the whole record, from the series kept).
 * `onSeries({series, failures})` is called once the series are in, before the drawing
 * waits for Plotly.
 * Returns {div, series, failures, range, setRange(range), onRange(cb)}.
 */
export async function timePlot(div, specs, { title = "", ytitle = "", layout = {}, id, pointsFraction = 1,
  height = 320, sharedX = false, openOn = null, onSeries = null } = {}) {
  div.classList.add("plot");
  // measure the width after the caller's synchronous work (a page building all its sections
  // at once): one layout for every plot, not one forced per plot as the DOM grows
  await null;
  const maxPts = pointsFor(div, pointsFraction, layout.margin);
  const settled = (p) => p.then((r) => r, (e) => ({ error: e }));
  // sent at the end of this task (a microtask, after the other plots that resume in it have
  // asked for theirs): before a task already queued, such as plotly.min.js running, can hold
  // the main thread
  const reads = fetchEnvelopes(specs, maxPts, true).map((p, i) => p.then((r) => scaled(r, specs[i].scale)));
  const windowed = openOn ? settled(Promise.resolve(openOn(specs, reads)).then((range) => range && {
    range, reads: specs.map((s) => settled(readChannel(s.url, { max_points: maxPts, t_start: range[0], t_end: range[1] }, true)
      .then((r) => scaled(r, s.scale)))) })) : null;
  const results = await Promise.all(reads.map((p, i) => settled(p).then((r) => (r.error ? { ...r, spec: specs[i] } : r))));
  const failures = results.filter((r) => r.error);
  if (failures.length === results.length) throw failures[0].error;
  const kept = [];
  const keptAt = [];
  results.forEach((r, i) => { if (!r.error) { kept.push({ spec: specs[i], series: r }); keptAt.push(i); } });
  // the caller's numbers beside the plot, from the series as soon as they are in: built
  // while plotly.min.js loads, so the plots' drawing lays out a page that is already complete
  if (onSeries) onSeries({ series: kept, failures });
  let range = null;
  let shown = kept.map((k) => k.series);
  const w = windowed ? await windowed : null;
  if (w && !w.error) {
    const got = await Promise.all(w.reads);
    if (keptAt.every((i) => !got[i].error)) { range = w.range; shown = keptAt.map((i) => got[i]); }
  }
  const traces = kept.map(({ spec: s, series: r }, i) => ({
    type: shown[i].y.length > GL_THRESHOLD && hasWebGL() ? "scattergl" : "scatter",
    mode: "lines", x: shown[i].t, y: shown[i].y, name: plotText(s.label),
    // simplify: Plotly's removal of nearly collinear points costs more than it saves on
    // samples that are already about one per pixel (an envelope zigzags: nothing to remove)
    line: { width: s.width ?? 1, color: s.color, dash: s.dash, simplify: false },
    opacity: s.opacity,
    xaxis: s.xaxis, yaxis: s.yaxis,
    legendgroup: s.legendgroup, showlegend: s.showlegend,
    // a converted series (scale, e.g. mm/s² to g) is in the spec's units, not the stored ones
    hovertemplate: `${plotText(s.label)}: %{y:.4g} ${plotText((s.scale && s.scale !== 1 ? s.units : r.units) || s.units || "")}<extra></extra>`,
  }));
  const lay = baseLayout({
    title: title ? { text: title, x: 0, font: { size: 13 } } : undefined,
    height,
    xaxis: { title: { text: "time [s]" }, zeroline: false },
    yaxis: { title: { text: ytitle }, zeroline: true },
    ...layout,
  });
  const ranges = {};   // x axis name -> the window it opens on
  if (range) {
    for (const ax of new Set(kept.map(({ spec }) => xAxisName(spec)))) {
      lay[ax] = { ...(lay[ax] || {}), range: [...range], autorange: false };
      ranges[ax] = [...range];
    }
  }
  await plotlyReady();
  div.querySelectorAll(".loading").forEach((n) => n.remove());
  const t0 = performance.now();
  await sizedNewPlot(div, traces, lay, PLOT_CONFIG);
  registerPlot(id || div.id, div);
  plotRegistry().plots[id || div.id].drawMs = performance.now() - t0;
  div.dataset.zoomed = range ? "true" : "false";
  const ctl = makeZoomController(div, kept, maxPts, sharedX, ranges);
  return { div, series: kept, failures, range, ...ctl };
}

const xAxisName = (spec) => (spec.xaxis || "x").replace(/^x/, "xaxis");

/** The samples of one kept trace within [t0, t1]: read again when the series is an envelope
 * (every sample, or an envelope if the window still holds too many), else cut here. */
async function windowOf({ spec, series }, [t0, t1], maxPts) {
  if (!series.envelope) return envelope(series.t, series.y, t0, t1, maxPts);
  return scaled(await readChannel(spec.url, { max_points: maxPts, t_start: t0, t_end: t1 }), spec.scale);
}

/** Re-fetch the full channel on zoom; keep a list of linked plots in step. */
function makeZoomController(div, kept, maxPts, sharedX, ranges = {}) {
  const listeners = [];
  let busy = false;
  let seq = 0;
  // ranges: axis name ("xaxis", "xaxis2") -> [t0, t1] or null (the whole record)
  async function refine() {
    const my = ++seq;
    const updates = await Promise.all(kept.map(async (k) => {
      const r = ranges[xAxisName(k.spec)];
      if (!r) return { t: k.series.t, y: k.series.y };
      // the channels of all plots zoomed together come in one request per group
      return windowOf(k, r, maxPts);
    }));
    if (my !== seq) return;
    const x = updates.map((u) => u.t), y = updates.map((u) => u.y);
    const type = updates.map((u) => (u.y.length > GL_THRESHOLD && hasWebGL() ? "scattergl" : "scatter"));
    busy = true;
    try { await Plotly.restyle(div, { x, y, type }); } finally { busy = false; }
    registerPlot(div.id, div);
    div.dataset.zoomed = Object.values(ranges).some(Boolean) ? "true" : "false";
  }
  div.on("plotly_relayout", (ev) => {
    if (busy) return;
    let changed = null;   // the first x axis this event sets
    for (const k of Object.keys(ev)) {
      const m = /^(xaxis\d*)\.(range\[0\]|range|autorange)$/.exec(k);
      if (!m) continue;
      const ax = m[1];
      if (m[2] === "autorange") ranges[ax] = null;
      else if (m[2] === "range") ranges[ax] = ev[k];
      else ranges[ax] = [ev[`${ax}.range[0]`], ev[`${ax}.range[1]`]];
      changed = changed ?? ax;
    }
    if (!changed) return;
    if (sharedX) {   // (not another axis's range: a plot opened on a window has them all set)
      const r = ranges[changed] ?? null;
      for (const { spec } of kept) ranges[xAxisName(spec)] = r;
      ranges.xaxis = r;
    }
    refine().catch((e) => console.warn("zoom refetch failed", e));
    listeners.forEach((fn) => fn(ranges.xaxis || null));
  });
  return {
    onRange(fn) { listeners.push(fn); },
    async setRange(r) {
      ranges.xaxis = r;
      busy = true;
      try {
        await Plotly.relayout(div, r ? { "xaxis.range": r } : { "xaxis.autorange": true });
      } finally { busy = false; }
      await refine();
    },
  };
}

/** Link the x zoom of several timePlot controllers. */
export function linkZoom(plots) {
  plots.forEach((p) => p.onRange((r) => {
    plots.forEach((q) => { if (q !== p) q.setRange(r).catch((e) => console.warn(e)); });
  }));
}

/** Placeholder that says what is loading; replaced by the plot or an error in words. */
export function plotBox(parent, id, label) {
  const box = document.createElement("div");
  box.className = "plot-box";
  const div = document.createElement("div");
  div.id = id;
  div.className = "plot";
  div.dataset.rendered = "false";
  const note = document.createElement("p");
  note.className = "loading";
  note.textContent = `Loading ${label}…`;
  div.appendChild(note);
  box.appendChild(div);
  parent.appendChild(box);
  return div;
}

export function plotError(div, text) {
  div.innerHTML = "";
  const p = document.createElement("p");
  p.className = "error";
  p.textContent = text;
  div.appendChild(p);
  div.dataset.rendered = "error";
}
