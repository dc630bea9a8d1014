"""Time for the results page of a 200 s event to draw all its plots, in headless Chromium.

Starts the real service (``vmast serve`` on a free port, temporary data directory, two
workers), uploads a synthetic 200 s, 9-channel event at 512 Hz with the PF 2.4 vehicle and
powertrain, runs a ``full`` job, then opens ``/jobs/{id}`` repeatedly in Debian's Chromium and
reads ``window.vmast.readyAt`` — the page's own mark, set when every figure has been drawn —
which is measured from the start of navigation. The first load (cold code cache) is reported
apart; the median is over the warm loads. Target (issue 7): ≤ 2 s.

Usage: ``.venv/bin/python bench/bench_dashboard.py [--runs 7] [--duration 200]``
"""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import signal
import socket
import statistics
import subprocess
import sys
import tempfile
import time
import urllib.request
from collections.abc import Iterator
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
CHROMIUM = os.environ.get("VMAST_CHROMIUM", "/usr/bin/chromium")
CHROMIUM_ARGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-background-networking",
                 "--disable-component-update", "--disable-sync", "--no-first-run"]


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@contextlib.contextmanager
def serve(data_dir: Path, workers: int, *, start_s: float = 120.0) -> Iterator[str]:
    """``vmast serve`` on a free port with ``data_dir`` and ``workers`` worker processes (the
    caller's ``VMAST_*`` settings left out), its log beside ``data_dir``; yields its base URL
    once ``/api/health`` answers, and stops it (SIGTERM, then SIGKILL) on leaving."""
    port = free_port()
    base = f"http://127.0.0.1:{port}"
    env = {k: v for k, v in os.environ.items() if not k.startswith("VMAST_")}
    log = open(data_dir.parent / "serve.log", "wb")  # noqa: SIM115
    proc = subprocess.Popen([sys.executable, "-m", "vmast.cli", "serve", "--port", str(port),
                             "--data-dir", str(data_dir), "--workers", str(workers),
                             "--log-level", "warning"], cwd=ROOT, env=env, stdout=log,
                            stderr=subprocess.STDOUT, start_new_session=True)
    try:
        deadline = time.monotonic() + start_s
        while True:
            try:
                if request(base + "/api/health")["status"] == "ok":
                    break
            except OSError:
                pass
            if proc.poll() is not None:
                raise SystemExit(f"vmast serve exited with status {proc.returncode}: see {log.name}")
            if time.monotonic() > deadline:
                raise SystemExit(f"vmast serve did not answer /api/health in {start_s:.0f} s")
            time.sleep(0.2)
        yield base
    finally:
        stop_session(proc, 30.0)
        log.close()


def stop_session(proc: subprocess.Popen, grace_s: float) -> None:
    """Stop a process started with ``start_new_session=True`` and everything it started
    (its workers): SIGTERM to its process group, SIGKILL after ``grace_s`` seconds."""
    os.killpg(proc.pid, signal.SIGTERM)
    try:
        proc.wait(grace_s)
    except subprocess.TimeoutExpired:
        os.killpg(proc.pid, signal.SIGKILL)


def until(page, expr: str, what: str, *, seconds: float = 120.0, poll_s: float = 0.01):
    """Poll ``expr`` in ``page`` until it is neither null nor false; return it. (The results
    page's CSP refuses Playwright's ``wait_for_function``, which evaluates strings with
    ``eval``; ``page.evaluate`` runs through the DevTools protocol, outside the CSP.)"""
    t_end = time.monotonic() + seconds
    while True:
        v = page.evaluate(expr)
        if v is not None and v is not False:
            return v
        if time.monotonic() > t_end:
            raise SystemExit(f"{what} did not finish drawing in {seconds:.0f} s")
        time.sleep(poll_s)


def request(url: str, data: bytes | None = None, ctype: str | None = None) -> dict:
    req = urllib.request.Request(url, data=data, method="POST" if data is not None else "GET")
    if ctype:
        req.add_header("Content-Type", ctype)
    with urllib.request.urlopen(req, timeout=60) as r:
        return json.loads(r.read())


def multipart(files: list[tuple[str, bytes]]) -> tuple[bytes, str]:
    boundary = "vmastbench7f3a9"
    parts = []
    for name, data in files:
        parts.append(f'--{boundary}\r\nContent-Disposition: form-data; name="files"; '
                     f'filename="{name}"\r\nContent-Type: application/octet-stream\r\n\r\n'
                     .encode() + data + b"\r\n")
    parts.append(f"--{boundary}--\r\n".encode())
    return b"".join(parts), f"multipart/form-data; boundary={boundary}"


def prepare(base: str, duration_s: float) -> int:
    """Upload the event and setups, run a full job; return its id."""
    from vmast.config import load_vehicle
    from vmast.io.dac import dac_bytes
    from vmast.synthetic import make_event

    pf24 = ROOT / "examples" / "pf24"
    ev = make_event(duration_s=duration_s, fs_hz=512.0, seed=3,
                    vehicle=load_vehicle(pf24 / "vehicle.toml")).event
    body, ctype = multipart([(f"bench_{c.name}.dac", dac_bytes(c)) for c in ev.channels])
    event = request(base + "/api/events", body, ctype)
    veh = request(base + "/api/vehicles", (pf24 / "vehicle.toml").read_bytes(), "application/toml")
    pt = request(base + "/api/powertrains", (pf24 / "powertrain.toml").read_bytes(),
                 "application/toml")
    job = request(base + "/api/jobs", json.dumps({
        "kind": "full", "event_ids": [event["id"]], "vehicle_id": veh["id"],
        "powertrain_ids": [pt["id"]]}).encode(), "application/json")["jobs"][0]
    t_end = time.monotonic() + 600
    while time.monotonic() < t_end:
        j = request(f"{base}/api/jobs/{job['id']}")
        if j["status"] in ("succeeded", "failed", "cancelled"):
            if j["status"] != "succeeded":
                raise SystemExit(f"the benchmark job {job['id']} {j['status']}: {j['error']}")
            return int(job["id"])
        time.sleep(0.5)
    raise SystemExit("the benchmark job did not finish in 10 minutes")


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=7, help="warm page loads to time (default 7)")
    ap.add_argument("--duration", type=float, default=200.0, help="event length [s]")
    ap.add_argument("--width", type=int, default=1280, help="viewport width [px]")
    args = ap.parse_args()
    if not Path(CHROMIUM).exists():
        raise SystemExit(f"{CHROMIUM} not found: apt-get install chromium")
    from playwright.sync_api import sync_playwright

    with tempfile.TemporaryDirectory() as tmp, serve(Path(tmp) / "data", 2) as base:
        job_id = prepare(base, args.duration)
        times, cold = [], None
        api_first: list[float] = []
        api_last: list[float] = []
        draws: list[float] = []
        n_api = 0
        with sync_playwright() as pw:
            browser = pw.chromium.launch(executable_path=CHROMIUM, args=CHROMIUM_ARGS)
            page = browser.new_page(viewport={"width": args.width, "height": 800})
            errors: list[str] = []
            page.on("console", lambda m: errors.append(m.text) if m.type == "error" else None)
            for i in range(args.runs + 1):
                page.goto(f"{base}/jobs/{job_id}")
                until(page, "window.vmast && window.vmast.ready", "the results page", poll_s=0.02)
                r = page.evaluate("""({t: window.vmast.readyAt,
                    n: Object.keys(window.vmast.plots).length,
                    failed: document.querySelectorAll('.plot[data-rendered="error"]').length,
                    api: performance.getEntriesByType('resource')
                      .filter(e => e.name.includes('/api/')).map(e => [e.startTime, e.responseEnd]),
                    draw: Object.values(window.vmast.plots).reduce((s, p) => s + (p.drawMs || 0), 0)})""")
                if r["failed"]:
                    raise SystemExit(f"{r['failed']} figure(s) failed to draw")
                ms = float(r["t"])
                if i == 0:
                    cold = ms
                else:
                    times.append(ms)
                    api_first.append(min(a[0] for a in r["api"]))
                    api_last.append(max(a[1] for a in r["api"]))
                    draws.append(r["draw"])
                    n_api = len(r["api"])
            browser.close()
        if errors:
            print(f"console errors: {errors[:5]}")
    load = os.getloadavg()
    print(f"results page of a {args.duration:g} s, 9-channel event at 512 Hz "
          f"({r['n']} plots, viewport {args.width}x800), navigation start → all plots drawn:")
    print(f"  median {statistics.median(times) / 1000:.2f} s over {len(times)} warm loads "
          f"(min {min(times) / 1000:.2f} s, max {max(times) / 1000:.2f} s); "
          f"first (cold) load {cold / 1000:.2f} s")
    med = statistics.median
    print(f"  breakdown (medians): first API call at {med(api_first) / 1000:.2f} s, last of "
          f"{n_api} API answers at {med(api_last) / 1000:.2f} s, Plotly drawing "
          f"{med(draws) / 1000:.2f} s in total")
    print(f"  target ≤ 2 s; load average {load[0]:.1f} {load[1]:.1f} {load[2]:.1f} on "
          f"{os.cpu_count()} cores")
    return 0


if __name__ == "__main__":
    sys.exit(main())
