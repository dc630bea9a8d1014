"""Design-study stage 2 through the service (docs/studies.md).

Starts ``vmast serve`` with two embedded workers (SQLite + filesystem broker), uploads
``--events`` (15) synthetic PF 2.4 events of ``--duration`` (200) s, and submits a study of
``--designs`` (20) Latin-hypercube designs over the vertical rates of the three mounts with a
DEL objective over a schedule of all the events. Measures the study's wall time from submit
to finished (stage 1 is milliseconds; the rest is stage 2: one drive-file job per event, one
shake job per design — and the baseline — and event, all through the job queue) and checks
that exactly one drive file per event was computed. Target: <= 5 min.

Each worker first runs a warm-up job (numba compilation is not the study's cost).

    .venv/bin/python bench/bench_study_service.py [--designs 20] [--events 15] [--duration 200]
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "bench"))

from bench_service import Server, make_events, warm_up  # noqa: E402


def study_request(vehicle_id: int, powertrain_id: int, event_ids: dict[str, int],
                  designs: int) -> dict:
    study = f"""
name = "bench stage 2"
seed = 3
[sampling]
method = "lhs"
points = {designs}
[[objectives]]
kind = "del"
channel = "F_A_z"
[[objectives]]
kind = "frequency"
mode = 1
target_hz = 17.0
""" + "".join(f"""
[[variables]]
path = "mounts.{m}.stiffness_n_per_mm[2]"
min = 1000.0
max = 3000.0
""" for m in "ABC")
    return {"study": study, "powertrain_id": powertrain_id, "vehicle_id": vehicle_id,
            "schedule": {"name": "bench life", "events": [
                {"event": n, "repeats": 100.0 + i} for i, n in enumerate(event_ids)]},
            "events": event_ids}


def cpu_seconds(pids: list[int]) -> float:
    """utime + stime of the processes [s] (Linux /proc)."""
    tick = os.sysconf("SC_CLK_TCK")
    total = 0.0
    for pid in pids:
        try:
            f = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
            total += (int(f[11]) + int(f[12])) / tick
        except OSError:
            pass
    return total


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--designs", type=int, default=20)
    ap.add_argument("--events", type=int, default=15)
    ap.add_argument("--duration", type=float, default=200.0)
    args = ap.parse_args()
    print(f"cpus: {os.cpu_count()}, load average: "
          f"{' '.join(f'{x:.2f}' for x in os.getloadavg())}")
    with tempfile.TemporaryDirectory(prefix="vmast-bench-study-") as tmp:
        tmp_p = Path(tmp)
        print(f"generating {args.events} synthetic events of {args.duration:.0f} s")
        events = make_events(tmp_p / "events", args.events, args.duration)
        srv = Server(tmp_p / "data", workers=2)
        try:
            warm_up(srv, events, 2)
            ids = {name: srv.upload(files, name) for files, name in events}
            req = study_request(srv.vehicle_id, srv.powertrain_id, ids, args.designs)
            pids = [int(p) for p in srv.client.get("/api/health").json()["worker_pids"]]
            api_pid = srv.proc.pid
            cpu0, api0 = cpu_seconds(pids), cpu_seconds([api_pid])
            t0 = time.perf_counter()
            r = srv.client.post("/api/studies", json=req)
            r.raise_for_status()
            sid = r.json()["id"]
            while True:
                st = srv.client.get(f"/api/studies/{sid}").json()
                if st["status"] in ("succeeded", "failed", "cancelled"):
                    break
                time.sleep(0.5)
            wall = time.perf_counter() - t0
            cpu = cpu_seconds(pids) - cpu0
            api_cpu = cpu_seconds([api_pid]) - api0
            if st["status"] != "succeeded":
                raise SystemExit(f"study {st['status']}: {st['error']}")
            jobs = srv.client.get("/api/jobs", params={"batch_id": st["batch_id"]}).json()
            drive = [j for j in jobs if j["kind"] == "drivefile"]
            shake = [j for j in jobs if j["kind"] == "shake"]
            per_event = {}
            for j in drive:
                per_event[j["event_id"]] = per_event.get(j["event_id"], 0) + 1
            once = sorted(per_event) == sorted(ids.values()) and set(per_event.values()) == {1}
            doc = srv.client.get(f"/api/studies/{sid}/designs").json()
            n2 = sum(d["del"] is not None for d in doc["designs"])
            workers = {j["worker_id"] for j in jobs}
            shake_s = sorted(j["elapsed_s"] for j in shake)
            print(f"study: {len(doc['designs'])} designs, {n2} through stage 2 (+ baseline), "
                  f"{args.events} events of {args.duration:.0f} s")
            print(f"jobs: {len(drive)} drivefile (once per event: {'yes' if once else 'NO'}), "
                  f"{len(shake)} shake, on {len(workers)} workers; shake job median "
                  f"{shake_s[len(shake_s) // 2]:.2f} s")
            print(f"stage 2 wall time (submit to finished): {wall:.1f} s = {wall / 60:.2f} min;"
                  f" target <= 5 min: {'PASS' if wall <= 300 and once else 'FAIL'}")
            print(f"CPU time: workers {cpu:.1f} s (both), API process (runner, stage 1, "
                  f"DEL combination) {api_cpu:.1f} s; on two free cores the workers' share "
                  f"is {cpu / 2:.1f} s = {cpu / 120:.2f} min of wall time")
            print(f"load average: {' '.join(f'{x:.2f}' for x in os.getloadavg())}")
        finally:
            srv.stop()
    return 0


if __name__ == "__main__":
    sys.exit(main())
