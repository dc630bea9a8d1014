"""Where the batch row's seconds go: the batch of ``bench_speed.py --only batch`` with a
per-phase breakdown.

Starts ``vmast serve`` with two workers (as ``bench_speed.bench_batch``), uploads 15 events of
200 s, queues one ``full`` job each, waits for the batch and fetches the last result. Prints
the upload times, the submit, each job's queue latency and run time from the job table, the
gaps between a worker's jobs, and the CPU seconds of the API process and of each worker over
the upload phase and over the rest (from ``/proc``: on a loaded machine the fairer figures).
Linux only (``/proc``).

    .venv/bin/python bench/bench_batch_phases.py [--events 15] [--duration 200]
        [--submit-per-upload]

``--submit-per-upload`` queues each event's job right after its upload instead of one batch
after all uploads (what a client can do to keep the workers busy while it uploads).
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import tempfile
import time
from datetime import datetime
from pathlib import Path

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "NUMBA_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

sys.path.insert(0, str(Path(__file__).resolve().parent))

from bench_service import Server, make_events  # noqa: E402


def _cpu(pid: int) -> float:
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--events", type=int, default=15)
    ap.add_argument("--duration", type=float, default=200.0)
    ap.add_argument("--submit-per-upload", action="store_true")
    args = ap.parse_args()
    with tempfile.TemporaryDirectory(prefix="vmast-phases-") as tmp:
        tmp_p = Path(tmp)
        events = make_events(tmp_p / "events", args.events, args.duration)
        srv = Server(tmp_p / "data", workers=2)
        try:
            load0 = os.getloadavg()
            wpids = srv.client.get("/api/health").json()["worker_pids"]
            pids = {"api": srv.proc.pid, **{f"worker{i}": p for i, p in enumerate(wpids)}}
            c0 = {k: _cpu(p) for k, p in pids.items()}
            t0, w0 = time.perf_counter(), datetime.now().astimezone()
            ups: list[float] = []
            ids: list[int] = []
            jids: list[int] = []
            for files, name in events:
                a = time.perf_counter()
                ids.append(srv.upload(files, name))
                ups.append(time.perf_counter() - a)
                if args.submit_per_upload:
                    jids += srv.submit([ids[-1]])
            t_up = time.perf_counter() - t0
            c1 = {k: _cpu(p) for k, p in pids.items()}
            a = time.perf_counter()
            if args.submit_per_upload:
                jobs, t_sub = srv.wait(jids, poll_s=0.1), 0.0
            else:
                r = srv.client.post("/api/jobs", json={
                    "kind": "full", "event_ids": ids, "vehicle_id": srv.vehicle_id,
                    "powertrain_ids": [srv.powertrain_id]})
                r.raise_for_status()
                t_sub = time.perf_counter() - a
                jobs = srv.wait_batch(int(r.json()["batch_id"]), len(ids), poll_s=0.1)
            last = max(jobs, key=lambda j: j["finished_at"] or "")
            a = time.perf_counter()
            srv.client.get(f"/api/jobs/{last['id']}/result").raise_for_status()
            t_res = time.perf_counter() - a
            wall = time.perf_counter() - t0
            c2 = {k: _cpu(p) for k, p in pids.items()}
        finally:
            srv.stop()
    load1 = os.getloadavg()

    def rel(s: str) -> float:
        return (datetime.fromisoformat(s) - w0).total_seconds()

    print(f"load average {load0[0]:.2f} at the start, {load1[0]:.2f} at the end; "
          f"{os.cpu_count()} cores")
    print(f"wall {wall:.2f} s: uploads {t_up:.2f} s (each: median {statistics.median(ups):.3f} "
          f"s, first {ups[0]:.3f} s, max {max(ups):.3f} s), submit {t_sub:.3f} s, last result "
          f"fetched in {t_res:.3f} s")
    print("CPU over the uploads [s]: " + ", ".join(f"{k} {c1[k] - c0[k]:.2f}" for k in pids))
    print("CPU over the rest [s]:    " + ", ".join(f"{k} {c2[k] - c1[k]:.2f}" for k in pids))
    by_worker: dict[str, list[tuple[float, float]]] = {}
    for j in sorted(jobs, key=lambda j: j["id"]):
        c, s, f = rel(j["created_at"]), rel(j["started_at"]), rel(j["finished_at"])
        by_worker.setdefault(j["worker_id"], []).append((s, f))
        print(f"  job {j['id']:3d} {j['worker_id']}: queued {c:6.2f} started {s:6.2f} "
              f"(latency {s - c:5.2f}) finished {f:6.2f} (run {f - s:5.2f} s)")
    for w, runs in by_worker.items():
        runs.sort()
        gaps = [b[0] - a[1] for a, b in zip(runs[:-1], runs[1:], strict=True)]
        print(f"worker {w}: {len(runs)} jobs, busy {sum(f - s for s, f in runs):.2f} s from "
              f"{runs[0][0]:.2f} to {runs[-1][1]:.2f}; gaps between jobs median "
              f"{statistics.median(gaps) if gaps else 0.0:.3f} s, sum {sum(gaps):.2f} s")
    print(f"median job run time {statistics.median(j['elapsed_s'] for j in jobs):.2f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
