"""Where the results page's time above its floor goes (issue 16's page row, docs/operations.md).

Two measurements on a 30 s ``full`` job served by ``vmast serve``:

* **cold loads, phase by phase**: the results page and the floor of ``bench_speed.py`` (a
  static page loading the same ``plotly.min.js`` and drawing as many plots of 600 points),
  alternating, each in a freshly launched headless Chromium: when plotly.min.js has run
  (``window.Plotly`` set) and when every plot has its data, median over the loads;
* **a replay of the page's plots**: the page's ``Plotly.newPlot``/``Plotly.react`` calls are
  captured once (their data, layouts, configs and div sizes), then drawn again in a static
  page on the same origin, in one warm browser, round after round, as they are and in
  variants (without legends, with half the points, without the 3 × 3 correlation grid, without
  automargin, the floor's plots), min and median of the rounds after the first.

Run:

    .venv/bin/python bench/bench_page_replay.py [--loads 5] [--rounds 12]
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "bench"))

#: wraps Plotly's drawing calls as soon as plotly.min.js sets ``window.Plotly``: the time it
#: ran, and each call's arguments (typed arrays as lists) with the size of its div
CAPTURE = r"""
(() => {
  let P; window.__calls = [];
  Object.defineProperty(window, 'Plotly', {configurable: true, get() { return P; }, set(v) {
    P = v; window.__plotlyAt = performance.now();
    for (const name of ['newPlot', 'react']) {
      const f = v[name].bind(v);
      v[name] = function (el, data, layout, cfg) {
        const ser = (o) => JSON.stringify(o ?? null, (k, x) => (ArrayBuffer.isView(x) ? Array.from(x) : x));
        window.__calls.push({id: el.id, w: el.clientWidth, h: el.style.height,
                             data: ser(data), layout: ser(layout), cfg: ser(cfg)});
        return f(el, data, layout, cfg);
      };
    }
  }});
})();
"""

REPLAY_HTML = """<!doctype html><html><head><meta charset="utf-8"><title>replay</title>
<link rel="stylesheet" href="/static/css/app.css">
<script src="/static/vendor/plotly.min.js"></script></head><body></body></html>"""

#: draws the captured calls (window.CALLS) in variant V; resolves with the whole time [ms]
REPLAY = r"""async (V) => {
  document.querySelectorAll('.js-plotly-plot').forEach((d) => { Plotly.purge(d); d.remove(); });
  const t0 = performance.now();
  const drawn = [];
  for (const a of window.CALLS) {
    if (V.nocorr && a.id === 'plot-correlation') continue;
    let data = JSON.parse(a.data), layout = JSON.parse(a.layout) || {}, cfg = JSON.parse(a.cfg) || {};
    if (V.floor) {
      const t = Array.from({length: 600}, (_, i) => i * 0.05);
      data = [{x: t, y: t.map((_, i) => Math.sin(0.1 * i) + 0.1 * Math.cos(1.7 * i)), type: 'scatter', mode: 'lines'}];
      layout = {margin: {t: 30}, title: 'plot', xaxis: {title: 'time [s]'}, yaxis: {title: 'value'}};
      cfg = {responsive: true};
    }
    if (V.nolegend) { layout.showlegend = false; data.forEach((d) => { d.showlegend = false; }); }
    if (V.half) data.forEach((d) => { if (d.type === 'scatter' && d.y && d.y.length > 100) {
      d.x = d.x.filter((_, i) => i % 2 === 0); d.y = d.y.filter((_, i) => i % 2 === 0); } });
    if (V.noautomargin) for (const k of Object.keys(layout)) if (/^[xy]axis/.test(k) && layout[k]) layout[k].automargin = false;
    const div = document.createElement('div');
    div.style.width = a.w + 'px'; div.style.height = a.h || '300px';
    document.body.appendChild(div);
    drawn.push(Plotly.newPlot(div, data, layout, cfg));
  }
  await Promise.all(drawn);
  await new Promise((r) => requestAnimationFrame(() => setTimeout(r, 0)));
  return performance.now() - t0;
}"""

VARIANTS = {
    "as drawn": {},
    "without legends": {"nolegend": True},
    "half the points": {"half": True},
    "without the correlation grid": {"nocorr": True},
    "without automargin": {"noautomargin": True},
    "the floor's plots (1 trace × 600 points each)": {"floor": True},
}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--loads", type=int, default=5, help="cold loads of the page and of the floor")
    ap.add_argument("--rounds", type=int, default=12, help="replay rounds per variant (the first is dropped)")
    ap.add_argument("--width", type=int, default=1280, help="viewport width [px]")
    args = ap.parse_args()
    from bench_dashboard import CHROMIUM, CHROMIUM_ARGS, prepare, serve, until
    from bench_speed import FLOOR_HTML, _cold_load
    from playwright.sync_api import sync_playwright
    if not Path(CHROMIUM).exists():
        raise SystemExit(f"{CHROMIUM} not found: apt-get install chromium")
    page_ready = "window.vmast && window.vmast.ready ? window.vmast.readyAt : null"
    captured = "({at: window.__plotlyAt, calls: window.__calls})"
    with tempfile.TemporaryDirectory(prefix="vmast-replay-") as tmp, \
            serve(Path(tmp) / "data", 1) as base:
        page_url = f"{base}/jobs/{prepare(base, 30.0)}"
        with sync_playwright() as pw:
            def cold(url: str, ready: str, html: str | None = None) -> tuple[float, float, list]:
                """(plotly.min.js has run, ready) [ms from navigation start], Plotly's calls."""
                done, got = _cold_load(pw, url, ready, args.width, route_html=html,
                                       init_script=CAPTURE, collect=captured)
                return float(got["at"]), 1000.0 * done, got["calls"]

            _, _, calls = cold(page_url, page_ready)      # warms the server; the calls
            floor_html = FLOOR_HTML % {"n": len(calls)}
            phases: dict[str, list[tuple[float, float]]] = {"page": [], "floor": []}
            for _ in range(args.loads):
                phases["page"].append(cold(page_url, page_ready)[:2])
                phases["floor"].append(cold(f"{base}/bench-floor", "window.floorReadyAt ?? null",
                                            floor_html)[:2])
            b = pw.chromium.launch(executable_path=CHROMIUM, args=CHROMIUM_ARGS)
            try:
                pg = b.new_page(viewport={"width": args.width, "height": 800})
                pg.route(f"{base}/bench-replay", lambda r: r.fulfill(
                    status=200, body=REPLAY_HTML, content_type="text/html"))
                pg.goto(f"{base}/bench-replay")
                until(pg, "!!window.Plotly", "the replay page")
                pg.evaluate("(c) => { window.CALLS = c; }", calls)
                times: dict[str, list[float]] = {k: [] for k in VARIANTS}
                for r in range(args.rounds):
                    for name, v in VARIANTS.items():
                        t = float(pg.evaluate(REPLAY, v))
                        if r:
                            times[name].append(t)
            finally:
                b.close()
    traces = sum(len(json.loads(c["data"]) or []) for c in calls)
    print(f"\n{len(calls)} plots, {traces} traces; {args.loads} cold loads each, alternating "
          f"(medians, ms from navigation start)\n")
    print("| load | plotly.min.js has run | every plot has its data | drawing after it |")
    print("|---|---:|---:|---:|")
    for k, rows in phases.items():
        at = statistics.median(p for p, _ in rows)
        done = statistics.median(d for _, d in rows)
        drawing = statistics.median(d - p for p, d in rows)
        print(f"| {k} | {at:.0f} | {done:.0f} | {drawing:.0f} |")
    print(f"\nreplay of the page's plots in one warm browser ({args.rounds - 1} rounds after a "
          f"first; ms)\n")
    print("| variant | min | median |")
    print("|---|---:|---:|")
    for name, ts in times.items():
        print(f"| {name} | {min(ts):.0f} | {statistics.median(ts):.0f} |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
