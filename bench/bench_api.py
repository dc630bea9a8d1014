"""Service overhead: upload a 200 s, 9-channel DAC event and run a ``full`` job to its result.

Target (issue 6): at most 3 s plus the compute the core benchmarks report. The API runs in a
real uvicorn process (``uvicorn backend.app:create_app --factory``, SQLite, filesystem
broker); the job is executed here by ``backend.services.jobs.run_job`` (what a worker does)
and the pipeline's core calls inside it are timed, so the rest is the service's overhead
(upload parsing and storage, queueing, claiming, loading inputs, progress/heartbeat writes,
writing and committing results, reading the result back).

    .venv/bin/python bench/bench_api.py [--repeat 5] [--duration 200]
"""

from __future__ import annotations

import argparse
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from bench_dashboard import free_port

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--duration", type=float, default=200.0)
    args = ap.parse_args()

    import httpx

    import backend.services.jobs as jobs_mod
    from backend.services.jobs import run_job
    from backend.settings import get_settings
    from tests.backend.factories import pf24_texts, synthetic_dac_files

    files = synthetic_dac_files(name="bench", duration_s=args.duration, fs_hz=512.0)
    vt, pt = pf24_texts()
    core_times: list[float] = []
    real_pipeline = jobs_mod.run_pipeline

    def timed_pipeline(inp, *, progress=None):
        t = time.perf_counter()
        try:
            return real_pipeline(inp, progress=progress)
        finally:
            core_times.append(time.perf_counter() - t)

    jobs_mod.run_pipeline = timed_pipeline
    with tempfile.TemporaryDirectory() as tmp:
        env = {**os.environ, "VMAST_DATA_DIR": tmp}
        port = free_port()
        proc = subprocess.Popen([sys.executable, "-m", "uvicorn", "backend.app:create_app",
                                 "--factory", "--port", str(port), "--log-level", "warning"],
                                cwd=ROOT, env=env)
        try:
            base = f"http://127.0.0.1:{port}"
            c = httpx.Client(base_url=base, timeout=120)
            for _ in range(200):
                try:
                    if c.get("/api/health").status_code == 200:
                        break
                except httpx.TransportError:
                    time.sleep(0.05)
            settings = get_settings(data_dir=tmp)
            h = {"Content-Type": "application/toml"}
            vid = c.post("/api/vehicles", content=vt, headers=h).json()["id"]
            pid = c.post("/api/powertrains", content=pt, headers=h).json()["id"]
            up, total, job_t, core_t = [], [], [], []
            for i in range(args.repeat + 1):  # the first round warms up (numba, imports)
                t0 = time.perf_counter()
                r = c.post("/api/events", files=[("files", (n, b)) for n, b in files],
                           data={"name": f"bench{i}"})
                r.raise_for_status()
                t1 = time.perf_counter()
                jr = c.post("/api/jobs", json={"kind": "full", "event_ids": [r.json()["id"]],
                                               "vehicle_id": vid, "powertrain_ids": [pid]})
                jr.raise_for_status()
                jid = jr.json()["jobs"][0]["id"]
                t2 = time.perf_counter()
                run_job(settings, jid, worker_id="bench")
                t3 = time.perf_counter()
                j = c.get(f"/api/jobs/{jid}").json()
                assert j["status"] == "succeeded", j["error"]
                c.get(f"/api/jobs/{jid}/result").raise_for_status()
                t4 = time.perf_counter()
                core = core_times[-1]
                if i:
                    up.append(t1 - t0)
                    job_t.append(t3 - t2)
                    total.append(t4 - t0)
                    core_t.append(core)
            med = statistics.median
            print(f"event: {len(files)} DAC channels x {args.duration:g} s at 512 Hz "
                  f"({sum(len(b) for _, b in files) / 2**20:.1f} MB); {args.repeat} rounds")
            print(f"upload (parse + store)        median {med(up):.3f} s")
            print(f"run_job full                  median {med(job_t):.3f} s")
            print(f"core compute (the pipeline)   median {med(core_t):.3f} s")
            print(f"upload -> result, total       median {med(total):.3f} s")
            print(f"service overhead              median "
                  f"{med([t - k for t, k in zip(total, core_t, strict=True)]):.3f} s "
                  "(target <= 3 s)")
        finally:
            proc.terminate()
            proc.wait(timeout=10)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
