"""Service benchmark: upload + ``full`` job wall time, and worker-pool throughput.

Starts ``vmast serve`` (SQLite + filesystem broker, the embedded defaults) in a temporary
data directory and measures, through the public API:

1. a 200 s, 9-channel synthetic event at 512 Hz: upload, then a ``full`` job (drive file →
   shaking → fatigue) to its result — median over ``--repeats`` runs of the whole wall time,
   split into upload, queue latency (submit → a worker starts), compute (the job's own
   ``elapsed_s``) and the rest (result fetch, polling). Target: at most 3 s plus the compute.
2. a batch of ``--batch`` (15) such events with one worker and with two, in ``--rounds``
   alternating rounds: jobs per minute and the median ratio (target ≥ 1.7×; each job is
   single-threaded, so the machine needs two free cores for that).

Each worker runs a warm-up job first (numba compilation is not the service's cost).

    .venv/bin/python bench/bench_service.py [--repeats 5] [--batch 15] [--rounds 2]
"""

from __future__ import annotations

import argparse
import os
import signal
import statistics
import subprocess
import sys
import tempfile
import time
from datetime import datetime
from pathlib import Path

import httpx
from bench_dashboard import free_port

ROOT = Path(__file__).resolve().parents[1]
PF24 = ROOT / "examples" / "pf24"


class Server:
    def __init__(self, data_dir: Path, workers: int) -> None:
        self.port = free_port()
        env = {k: v for k, v in os.environ.items() if not k.startswith("VMAST_")}
        self.log = open(data_dir.parent / f"serve-{workers}.log", "wb")  # noqa: SIM115
        self.proc = subprocess.Popen(
            [sys.executable, "-m", "vmast.cli", "serve", "--port", str(self.port),
             "--data-dir", str(data_dir), "--workers", str(workers), "--log-level", "warning"],
            env=env, stdout=self.log, stderr=subprocess.STDOUT)
        self.client = httpx.Client(base_url=f"http://127.0.0.1:{self.port}", timeout=120.0)
        deadline = time.monotonic() + 180
        while time.monotonic() < deadline:
            try:
                h = self.client.get("/api/health").json()
                if h["workers"] >= workers and len(h["worker_pids"]) >= workers:
                    break
            except Exception:
                pass
            if self.proc.poll() is not None:
                raise SystemExit(f"vmast serve exited: see {self.log.name}")
            time.sleep(0.2)
        else:
            raise SystemExit("workers did not come up within 180 s")
        ids = []
        for kind, fname in (("vehicles", "vehicle.toml"), ("powertrains", "powertrain.toml")):
            r = self.client.post(f"/api/{kind}", content=(PF24 / fname).read_bytes(),
                                 headers={"Content-Type": "application/toml"})
            r.raise_for_status()
            ids.append(r.json()["id"])
        self.vehicle_id, self.powertrain_id = ids

    def upload(self, files: list[Path], name: str) -> int:
        r = self.client.post("/api/events", data={"name": name},
                             files=[("files", (p.name, p.read_bytes(), "application/octet-stream"))
                                    for p in files])
        r.raise_for_status()
        return int(r.json()["id"])

    def submit(self, event_ids: list[int]) -> list[int]:
        r = self.client.post("/api/jobs", json={"kind": "full", "event_ids": event_ids,
                                                "vehicle_id": self.vehicle_id,
                                                "powertrain_ids": [self.powertrain_id]})
        r.raise_for_status()
        return [int(j["id"]) for j in r.json()["jobs"]]

    def wait(self, job_ids: list[int], *, poll_s: float = 0.05) -> list[dict]:
        pending = set(job_ids)
        done: dict[int, dict] = {}
        while pending:
            for jid in list(pending):
                j = self.client.get(f"/api/jobs/{jid}").json()
                if j["status"] in ("succeeded", "failed", "cancelled"):
                    if j["status"] != "succeeded":
                        raise SystemExit(f"job {jid} {j['status']}: {j['error']}")
                    done[jid] = j
                    pending.discard(jid)
            if pending:
                time.sleep(poll_s)
        return [done[j] for j in job_ids]

    def stop(self) -> None:
        self.client.close()
        self.proc.send_signal(signal.SIGTERM)
        try:
            self.proc.wait(timeout=60)
        except subprocess.TimeoutExpired:
            self.proc.kill()
        self.log.close()

    def wait_batch(self, batch_id: int, n: int, *, poll_s: float = 0.25) -> list[dict]:
        """Wait for a batch with one request per poll (the API must not steal the CPU the
        workers are measured on)."""
        while True:
            jobs = self.client.get("/api/jobs", params={"batch_id": batch_id}).json()
            bad = [j for j in jobs if j["status"] in ("failed", "cancelled")]
            if bad:
                raise SystemExit(f"job {bad[0]['id']} {bad[0]['status']}: {bad[0]['error']}")
            if len(jobs) == n and all(j["status"] == "succeeded" for j in jobs):
                return jobs
            time.sleep(poll_s)


def make_events(folder: Path, n: int, duration_s: float) -> list[tuple[list[Path], str]]:
    from vmast.config import load_vehicle
    from vmast.synthetic import make_event, write_event

    vehicle = load_vehicle(PF24 / "vehicle.toml")
    out = []
    for i in range(n):
        name = f"bench{i:02d}"
        sub = folder / name
        write_event(sub, make_event(duration_s=duration_s, seed=i, vehicle=vehicle), name=name)
        out.append((sorted(sub.glob(f"{name}_*.dac")), name))
    return out


def warm_up(server: Server, events, n_workers: int) -> None:
    files, name = events[0]
    eid = server.upload(files, f"warm-{name}")
    server.wait([j for _ in range(2 * n_workers) for j in server.submit([eid])])


def batch(server: Server, events) -> float:
    ids = [server.upload(files, name) for files, name in events]
    t0 = time.perf_counter()
    r = server.client.post("/api/jobs", json={"kind": "full", "event_ids": ids,
                                              "vehicle_id": server.vehicle_id,
                                              "powertrain_ids": [server.powertrain_id]})
    r.raise_for_status()
    jobs = server.wait_batch(int(r.json()["batch_id"]), len(ids))
    dt = time.perf_counter() - t0
    workers = {j["worker_id"] for j in jobs}
    print(f"    {len(jobs)} jobs in {dt:.1f} s ({60 * len(jobs) / dt:.1f} jobs/min) "
          f"over {len(workers)} worker(s)")
    return len(jobs) / dt


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--batch", type=int, default=15)
    ap.add_argument("--duration", type=float, default=200.0, help="event length [s]")
    ap.add_argument("--rounds", type=int, default=2, help="alternating batch rounds")
    ap.add_argument("--skip-batch", action="store_true")
    args = ap.parse_args()
    print(f"cpus: {os.cpu_count()}, load average: {os.getloadavg()[0]:.2f}")

    with tempfile.TemporaryDirectory(prefix="vmast-bench-") as tmp:
        tmp = Path(tmp)
        n_events = max(args.batch, 1)
        print(f"generating {n_events} synthetic events of {args.duration:.0f} s (9 channels, "
              "512 Hz)")
        events = make_events(tmp / "events", n_events, args.duration)

        one_srv = Server(tmp / "data1", workers=1)
        two_srv: Server | None = None
        try:
            warm_up(one_srv, events, 1)
            print(f"1) upload + full job to its result, {args.duration:.0f} s event, "
                  f"{args.repeats} runs")
            total, upload, latency, compute = [], [], [], []
            for i in range(args.repeats):
                files, name = events[i % len(events)]
                t0 = time.perf_counter()
                eid = one_srv.upload(files, f"single-{i}")
                t1 = time.perf_counter()
                (jid,) = one_srv.submit([eid])
                (job,) = one_srv.wait([jid])
                r = one_srv.client.get(f"/api/jobs/{jid}/result")
                r.raise_for_status()
                t3 = time.perf_counter()
                total.append(t3 - t0)
                upload.append(t1 - t0)
                compute.append(job["elapsed_s"])
                created = datetime.fromisoformat(job["created_at"])
                started = datetime.fromisoformat(job["started_at"])
                latency.append((started - created).total_seconds())
            med = statistics.median
            print(f"    median wall time {med(total):.2f} s = upload {med(upload):.2f} s + "
                  f"queue latency {med(latency):.2f} s + compute {med(compute):.2f} s + rest "
                  f"{med(total) - med(upload) - med(latency) - med(compute):.2f} s")
            print(f"    service overhead (wall - compute) median "
                  f"{med([t - c for t, c in zip(total, compute, strict=True)]):.2f} s "
                  "(target <= 3 s)")
            if args.skip_batch:
                return 0
            # both servers stay up (idle workers only poll), and the batches alternate, so
            # that other load on a shared machine hits both configurations alike
            two_srv = Server(tmp / "data2", workers=2)
            warm_up(two_srv, events, 2)
            print(f"2) batch of {args.batch} events, one vs two workers, {args.rounds} "
                  "alternating rounds")
            rate1, rate2 = [], []
            for r_ in range(args.rounds):
                print(f"   round {r_ + 1}: one worker")
                rate1.append(batch(one_srv, events[:args.batch]))
                print(f"   round {r_ + 1}: two workers")
                rate2.append(batch(two_srv, events[:args.batch]))
            ratios = [b / a for a, b in zip(rate1, rate2, strict=True)]
            print(f"    throughput ratio two/one workers: median {med(ratios):.2f}x "
                  f"(rounds: {', '.join(f'{x:.2f}' for x in ratios)}; target >= 1.7x)")
        finally:
            one_srv.stop()
            if two_srv is not None:
                two_srv.stop()
    return 0


if __name__ == "__main__":
    sys.exit(main())
