"""The chain at the speed limit (issue 16): every row of its table as a ratio to a yardstick.

Because machines differ, each figure is divided by ``Y``, measured in the same run:
``Y`` = 10 × ``scipy.signal.sosfiltfilt`` (order-4 Butterworth band-pass 1–50 Hz, second-order
sections) over a 102,400 × 9 float64 array, median of 7. Rows (200 s event, 512 Hz, 9 channels):

* ``drive``     — ``make_drive_file`` with the ``accurate`` preset (target ≤ 0.9 Y);
* ``shake``     — whole ``shake()`` call on that event's drive file, PF 2.4 basic ``accurate``
  (≤ 1.35 Y), PF 2.4 nonlinear ``accurate`` (≤ 2.7 Y), basic ``heun`` (≤ 0.27 Y);
* ``compile``   — a fresh process with an empty ``NUMBA_CACHE_DIR``: import and the first
  ``shake()`` of each method (0.5 s drive, PF 2.4 basic), i.e. what a fresh install pays before
  any warm-up (≤ 45 Y): with the shaking kernels compiled ahead of time at install (``vmast
  aot``, which ``python3 dev.py`` runs; the row says when the module is missing), and, for
  comparison, with everything compiled at run time (``VMAST_AOT=0``); a second process on
  each now-filled cache is reported alongside;
* ``page``      — the results page of a 30 s ``full`` job, cold (a freshly launched headless
  Chromium per load, empty HTTP and code caches) until every plot has its data
  (``window.vmast.readyAt`` from navigation start), against the floor: a static page on the
  same origin loading the same ``plotly.min.js`` and drawing as many plots of 600 points, in
  the same browser the same way (≤ 1.25 × the floor);
* ``batch``     — 15 events of 200 s uploaded to ``vmast serve`` with its two embedded workers
  and a ``full`` job each: first upload to the last result fetched (≤ 35 Y).

Y is measured again after every row: each row's ratio is printed both to the Y of the run's
start (the targets' definition) and to the mean of the two Ys measured right before and after
it (the shared host's speed drifts by tens of per cent within a minute); the "met" column
says "yes" only when both ratios meet the target. Each measurement is
pinned to one thread (the targets are "one core"), warmed up once
(except ``compile`` and the cold page, which measure exactly the cold case). The ratio of
wall times is the one the targets name; the in-process rows also print the ratio of CPU
times (``time.process_time``, against Y's CPU time), the fairer figure on a shared, loaded
machine. Run:

    .venv/bin/python bench/bench_speed.py [--only drive,shake,compile,page,batch] [--repeat 7]
"""

from __future__ import annotations

import os

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "NUMBA_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import argparse  # noqa: E402
import json  # noqa: E402
import statistics  # noqa: E402
import subprocess  # noqa: E402
import sys  # noqa: E402
import tempfile  # noqa: E402
import time  # noqa: E402
from collections.abc import Callable  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402
from scipy.signal import butter, sosfiltfilt  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "bench"))
PF24 = ROOT / "examples" / "pf24"

#: targets as multiples of Y (the page: of its floor)
TARGETS = {
    "drive file, accurate": 0.9,
    "shake, accurate, PF 2.4 basic": 1.35,
    "shake, accurate, PF 2.4 nonlinear": 2.7,
    "shake, heun, PF 2.4 basic": 0.27,
    "compile from an empty cache": 45.0,
    "batch of 15 × 200 s full jobs, 2 workers": 35.0,
}
PAGE_TARGET = 1.25

class _Rows(list):
    """The measured rows; each is also printed as soon as it is measured, and remembers the
    yardstick measured just before it (``YS``); one is measured after it too (:func:`mark`)."""

    def append(self, row) -> None:
        super().append((*row, len(YS) - 1))
        print("measured:", " | ".join(f"{v:.3f}" if isinstance(v, float) else str(v)
                                      for v in row), flush=True)
        mark()


#: Y (wall, CPU) measured at the start, between the rows and at the end: the machine's speed
#: drifts by tens of per cent within a minute here (shared host), so each row is also divided
#: by the mean of the two Ys measured right before and after it
YS: list[tuple[float, float]] = []


def mark() -> None:
    YS.append((yardstick(), CPU["Y"]))


ROWS: list[tuple[str, float, float | None, str]] = _Rows()   # (name, wall, CPU [s], detail)
CPU: dict[str, float] = {}      # median CPU times of the last median_time call, by name


def median_time(fn: Callable[[], object], repeat: int, name: str = "") -> tuple[float, list[float]]:
    times, cpu = [], []
    for _ in range(repeat):
        t, c = time.perf_counter(), time.process_time()
        fn()
        times.append(time.perf_counter() - t)
        cpu.append(time.process_time() - c)
    CPU[name] = statistics.median(cpu)
    return statistics.median(times), times


def yardstick(repeat: int = 7) -> float:
    """Y: 10 × sosfiltfilt (order-4 Butterworth band-pass, SOS) over 102,400 × 9, median of 7."""
    sos = butter(4, [1.0, 50.0], btype="band", fs=512.0, output="sos")
    x = np.random.default_rng(0).standard_normal((102_400, 9))
    sosfiltfilt(sos, x, axis=0)

    def ten() -> None:
        for _ in range(10):
            sosfiltfilt(sos, x, axis=0)
    med, _ = median_time(ten, repeat, "Y")
    return med


def _verdict(first: float, beside: float, target: float) -> str:
    """Met or not against the run's first Y and against the Ys measured right before and
    after the row: "yes" only when both meet the target (a host whose speed drifts makes the
    two differ; the first Y of a process is often the slowest of the run)."""
    if first <= target and beside <= target:
        return "yes"
    if first > target and beside > target:
        return "NO"
    return "against the first Y only" if first <= target else "against the Ys beside it only"


def spread(times: list[float]) -> str:
    return f"min {min(times):.3f}, max {max(times):.3f}, n={len(times)}"


def bench_drive_and_shake(repeat: int, only: set[str]) -> None:
    from vmast.config import load_powertrain, load_vehicle
    from vmast.drivefile import make_drive_file
    from vmast.shaking import shake
    from vmast.synthetic import make_event

    ev = make_event(duration_s=200.0, fs_hz=512.0, seed=0,
                    vehicle=load_vehicle(PF24 / "vehicle.toml"))
    res = make_drive_file(ev.event, ev.vehicle, preset="accurate")    # warm-up
    if "drive" in only:
        med, times = median_time(lambda: make_drive_file(ev.event, ev.vehicle,
                                                         preset="accurate"), repeat, "drive")
        ROWS.append(("drive file, accurate", med, CPU["drive"], spread(times)))
    if "shake" not in only:
        return
    drive = res.drive
    for label, fname, method in (("shake, accurate, PF 2.4 basic", "powertrain.toml", "accurate"),
                                 ("shake, accurate, PF 2.4 nonlinear",
                                  "powertrain-nonlinear.toml", "accurate"),
                                 ("shake, heun, PF 2.4 basic", "powertrain.toml", "heun")):
        pt = load_powertrain(PF24 / fname)
        r = shake(drive, pt, method=method)                              # warm-up
        loop = []

        def one(pt=pt, method=method, loop=loop) -> None:
            loop.append(shake(drive, pt, method=method).summary["runtime_s"])
        med, times = median_time(one, repeat, label)
        ROWS.append((label, med, CPU[label], f"time loop {statistics.median(loop):.3f} s, "
                                 f"{r.summary['settings']['substeps_per_sample']} step(s) per "
                                 f"sample; {spread(times)}"))


_COLD = r"""
import json, sys, time
w0 = time.perf_counter(); c0 = time.process_time()
sys.path.insert(0, {root!r}); sys.path.insert(0, {bench!r})
from vmast.config import load_powertrain
from vmast.shaking import shake, _aot
import bench_shake
w1 = time.perf_counter()
pt = load_powertrain({pt!r})
d = bench_shake.drive(0.5)
shake(d, pt)
w2 = time.perf_counter()
shake(d, pt, method="heun")
w3 = time.perf_counter()
print(json.dumps({{"import": w1 - w0, "accurate": w2 - w1, "heun": w3 - w2,
                  "total": w3 - w0, "cpu": time.process_time() - c0, "aot": _aot.loaded()}}))
"""


def bench_compile() -> None:
    """A fresh process on an empty kernel cache: with the ahead-of-time module of this
    source version when ``vmast aot`` built it (``python3 dev.py`` does, at install), and
    without it (``VMAST_AOT=0``: everything compiled at run time), each followed by a
    second process on the cache the first one filled."""
    code = _COLD.format(root=str(ROOT), bench=str(ROOT / "bench"),
                        pt=str(PF24 / "powertrain.toml"))
    runs = {}
    for aot in ("1", "0"):
        with tempfile.TemporaryDirectory(prefix="vmast-numba-") as tmp:
            env = dict(os.environ, NUMBA_CACHE_DIR=tmp, VMAST_AOT=aot)
            for k in range(2):      # 1: empty cache; 2: the cache the first one filled
                out = subprocess.run([sys.executable, "-c", code], cwd=ROOT, env=env,
                                     check=True, capture_output=True, text=True).stdout
                runs[aot, k] = json.loads(out.strip().splitlines()[-1])
    cold, warm = runs["1", 0], runs["1", 1]
    jit, jit_warm = runs["0", 0], runs["0", 1]
    mode = ("ahead-of-time module (vmast aot)" if cold["aot"] else
            "no ahead-of-time module: run `vmast aot` (python3 dev.py does)")
    ROWS.append(("compile from an empty cache", cold["total"], cold["cpu"],
                 f"{mode}: import {cold['import']:.2f} s + first accurate "
                 f"{cold['accurate']:.2f} s + first heun {cold['heun']:.2f} s; on the filled "
                 f"cache {warm['total']:.2f} s; everything compiled at run time (VMAST_AOT=0): "
                 f"{jit['total']:.2f} s (import {jit['import']:.2f} + accurate "
                 f"{jit['accurate']:.2f} + heun {jit['heun']:.2f} s), on its filled cache "
                 f"{jit_warm['total']:.2f} s"))


# --------------------------------------------------------------------------- page

FLOOR_HTML = """<!doctype html><html><head><meta charset="utf-8"><title>floor</title>
<script src="/static/vendor/plotly.min.js"></script></head><body>
<script>
const N = %(n)d, P = 600;
const t = new Float64Array(P).map((_, i) => i * 0.05);
const root = document.body;
for (let k = 0; k < N; k++) {
  const div = document.createElement('div');
  div.style.height = '320px';
  root.appendChild(div);
  const y = new Float64Array(P).map((_, i) => Math.sin(0.1 * i + k) + 0.1 * Math.cos(1.7 * i));
  Plotly.newPlot(div, [{x: t, y: y, type: 'scatter', mode: 'lines'}],
                 {margin: {t: 30}, title: 'plot ' + k, xaxis: {title: 'time [s]'},
                  yaxis: {title: 'value'}}, {responsive: true});
}
window.floorReadyAt = performance.now();
</script></body></html>"""

def _cold_load(pw, url: str, expr: str, width: int, route_html: str | None = None,
               init_script: str | None = None, collect: str | None = None) -> tuple[float, object]:
    """One load of ``url`` in a freshly launched Chromium (empty caches): ``expr``'s value [s]
    (a time from navigation start, in ms in the page) once it is not null, and the value of
    ``collect`` then (or None). ``route_html``: the page served from here instead;
    ``init_script``: run in the page before its own scripts. Console errors fail."""
    from bench_dashboard import CHROMIUM, CHROMIUM_ARGS, until
    browser = pw.chromium.launch(executable_path=CHROMIUM, args=CHROMIUM_ARGS)
    try:
        page = browser.new_page(viewport={"width": width, "height": 800})
        errors: list[str] = []
        page.on("console", lambda m: errors.append(m.text) if m.type == "error" else None)
        if init_script is not None:
            page.add_init_script(init_script)
        if route_html is not None:
            page.route(url, lambda route: route.fulfill(status=200, body=route_html,
                                                        content_type="text/html"))
        page.goto(url)
        v = until(page, expr, url)
        if errors:
            raise SystemExit(f"{url}: console errors {errors[:3]}")
        REQUESTS.append(page.evaluate(
            "performance.getEntriesByType('resource').filter(e => e.name.includes('/api/')).length"))
        return float(v) / 1000.0, (page.evaluate(collect) if collect is not None else None)
    finally:
        browser.close()


def bench_page(repeat: int, width: int = 1280) -> None:
    from bench_dashboard import CHROMIUM, prepare, serve, until
    from playwright.sync_api import sync_playwright
    with tempfile.TemporaryDirectory(prefix="vmast-page-") as tmp, \
            serve(Path(tmp) / "data", 1) as base:
        job_id = prepare(base, 30.0)
        pages, floors = [], []
        n_plots = None
        with sync_playwright() as pw:
            # count the plots the page draws (one warm-up load, also warms the server)
            b = pw.chromium.launch(executable_path=CHROMIUM)
            pg = b.new_page(viewport={"width": width, "height": 800})
            pg.goto(f"{base}/jobs/{job_id}")
            until(pg, "!!(window.vmast && window.vmast.ready)", "the results page", poll_s=0.05)
            n_plots = pg.evaluate("Object.keys(window.vmast.plots).length")
            b.close()
            floor_html = FLOOR_HTML % {"n": n_plots}
            for _ in range(repeat):   # alternate, so that other load hits both alike
                pages.append(_cold_load(
                    pw, f"{base}/jobs/{job_id}",
                    "window.vmast && window.vmast.ready ? window.vmast.readyAt : null", width)[0])
                floors.append(_cold_load(pw, f"{base}/bench-floor",
                                         "window.floorReadyAt ?? null", width,
                                         route_html=floor_html)[0])
    mp, mf = statistics.median(pages), statistics.median(floors)
    api_requests = max(REQUESTS[0::2])      # the page's loads (the floor makes none)
    PAGE[:] = [mp, mf, n_plots, spread(pages) + f"; {api_requests} API requests", spread(floors)]
    print("measured: page", PAGE, flush=True)


PAGE: list = []
REQUESTS: list[int] = []


# --------------------------------------------------------------------------- batch

def bench_batch(n_events: int = 15) -> None:
    from bench_service import Server, make_events
    with tempfile.TemporaryDirectory(prefix="vmast-batch-") as tmp:
        tmp = Path(tmp)
        events = make_events(tmp / "events", n_events, 200.0)
        srv = Server(tmp / "data", workers=2)     # returns when both workers are live
        try:
            t0 = time.perf_counter()
            ids = [srv.upload(files, name) for files, name in events]
            r = srv.client.post("/api/jobs", json={"kind": "full", "event_ids": ids,
                                                   "vehicle_id": srv.vehicle_id,
                                                   "powertrain_ids": [srv.powertrain_id]})
            r.raise_for_status()
            jobs = srv.wait_batch(int(r.json()["batch_id"]), len(ids), poll_s=0.1)
            last = max(jobs, key=lambda j: j["finished_at"] or "")
            srv.client.get(f"/api/jobs/{last['id']}/result").raise_for_status()
            wall = time.perf_counter() - t0
            t_up = sum(1 for _ in ids)
            compute = statistics.median(j["elapsed_s"] for j in jobs)
        finally:
            srv.stop()
    ROWS.append(("batch of 15 × 200 s full jobs, 2 workers", wall, None,
                 f"{t_up} uploads + jobs, median compute per job {compute:.2f} s"))


# --------------------------------------------------------------------------- main

def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--only", default="drive,shake,compile,page,batch",
                    help="comma-separated rows to run (default: all)")
    ap.add_argument("--repeat", type=int, default=7)
    ap.add_argument("--page-repeat", type=int, default=7)
    args = ap.parse_args()
    only = set(args.only.split(","))
    load0 = os.getloadavg()
    mark()
    Y, Ycpu = YS[0]
    print(f"Y = 10 × sosfiltfilt (order-4 band-pass, SOS) over 102400 × 9: {Y:.3f} s "
          f"(CPU {Ycpu:.3f} s) "
          f"(median of 7); load average {load0[0]:.2f} {load0[1]:.2f} {load0[2]:.2f} on "
          f"{os.cpu_count()} cores", flush=True)
    if only & {"drive", "shake"}:
        bench_drive_and_shake(args.repeat, only)
    if "compile" in only:
        bench_compile()
    if "batch" in only:
        bench_batch()
    if "page" in only:
        bench_page(args.page_repeat)
    Y2 = YS[-1][0]
    load1 = os.getloadavg()
    print(f"\nY again at the end: {Y2:.3f} s; between the rows: "
          f"{', '.join(f'{w:.3f}' for w, _ in YS)} s; load average now {load1[0]:.2f} "
          f"{load1[1]:.2f} {load1[2]:.2f}\n")
    print("| step | median | ratio | target | met | CPU time ratio | ratio to the Ys beside it "
          "| detail |")
    print("|---|---:|---:|---:|---|---:|---:|---|")
    print(f"| yardstick Y | {Y:.3f} s | 1 Y | | | CPU {Ycpu:.3f} s | | end of run: {Y2:.3f} s |")
    for name, med, cpu, detail, iy in ROWS:
        ratio, target = med / Y, TARGETS[name]
        cr = f"{cpu / Ycpu:.2f} Y" if cpu is not None else "—"
        near = 0.5 * (YS[iy][0] + YS[iy + 1][0])
        print(f"| {name} | {med:.3f} s | {ratio:.2f} Y | ≤ {target:g} Y | "
              f"{_verdict(ratio, med / near, target)} | {cr} | {med / near:.2f} Y "
              f"(Y {YS[iy][0]:.3f}/{YS[iy + 1][0]:.3f} s) | {detail} |")
    if PAGE:
        mp, mf, n, sp, sf = PAGE
        ratio = mp / mf
        print(f"| results page cold, 30 s full job ({n} plots) | {mp:.3f} s | {ratio:.2f} × "
              f"floor | ≤ {PAGE_TARGET:g} × floor | {'yes' if ratio <= PAGE_TARGET else 'NO'} | — | — | "
              f"floor (static page, same plotly.min.js, {n} plots × 600 points) {mf:.3f} s "
              f"[{sf}]; page [{sp}] |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
