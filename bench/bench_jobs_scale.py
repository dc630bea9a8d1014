"""100 000 jobs on PostgreSQL: job-list page latency at any depth, and SSE push delay.

Targets (issue 15): ``GET /api/jobs/page`` p95 < 100 ms at any page depth (first page,
middle, last; with and without filters); a progress change reaches an SSE client ≤ 1 s.

A throw-away PostgreSQL database gets 100 000 jobs (10 events, 20 designs, 100 batches,
mixed statuses) by bulk insert; the API runs as a real uvicorn process on it
(``uvicorn backend.app:create_app --factory``). Page latencies are measured from this
process over HTTP (keep-alive), ``--repeat`` times per case; the SSE delay is the time from
the commit of a progress change (as a worker writes it) to its event arriving on an open
``/api/jobs/stream`` (all jobs, and one job).

    .venv/bin/python bench/bench_jobs_scale.py [--jobs 100000] [--repeat 50]
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

from bench_dashboard import free_port

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

PG_ADMIN = os.environ.get("VMAST_TEST_PG_ADMIN", "postgresql://postgres@127.0.0.1:5432/test")


def _fill(url: str, n_jobs: int) -> dict:
    from sqlalchemy import create_engine, insert

    from backend.models import Base, Batch, Event, Job, Setup, utcnow

    eng = create_engine(url)
    Base.metadata.create_all(eng)
    now = utcnow()
    statuses = ["succeeded"] * 7 + ["failed", "cancelled", "queued"]
    with eng.begin() as c:
        c.execute(insert(Event), [dict(name=f"lap_cpg{i:03d}", kind="dac", n_samples=1,
                                       rate_hz=512, duration_s=1, array_path="x",
                                       content_hash="h", created_at=now) for i in range(10)])
        c.execute(insert(Setup), [dict(kind="powertrain", name=f"design {i}", version=1,
                                       toml="", content_hash="h", used=True, created_at=now)
                                  for i in range(20)])
        c.execute(insert(Batch), [dict(kind="full", options={}, created_at=now)
                                  for _ in range(100)])
        ev = [r[0] for r in c.exec_driver_sql("SELECT id FROM events ORDER BY id")]
        pt = [r[0] for r in c.exec_driver_sql("SELECT id FROM setups ORDER BY id")]
        ba = [r[0] for r in c.exec_driver_sql("SELECT id FROM batches ORDER BY id")]
        rows = []
        for i in range(n_jobs):
            st = statuses[i % len(statuses)]
            rows.append(dict(kind="full", batch_id=ba[i * len(ba) // n_jobs],
                             event_id=ev[i % len(ev)], powertrain_id=pt[(i // 10) % len(pt)],
                             options={"fatigue": {"k": 5.0}}, status=st,
                             progress=1.0 if st == "succeeded" else 0.0, message=st,
                             attempts=1, created_at=now, started_at=now,
                             finished_at=None if st == "queued" else now))
            if len(rows) == 10_000:
                c.execute(insert(Job), rows)
                rows = []
        if rows:
            c.execute(insert(Job), rows)
        c.execute(insert(Job), [dict(kind="full", batch_id=ba[-1], event_id=ev[0],
                                     powertrain_id=pt[0], options={}, status="running",
                                     progress=0.1, message="running", attempts=1,
                                     created_at=now, started_at=now, heartbeat_at=now)])
        running = c.exec_driver_sql("SELECT max(id) FROM jobs").scalar()
    # what autovacuum does to a table that has been written: statistics and the visibility
    # map (index-only scans for the counts)
    with eng.connect().execution_options(isolation_level="AUTOCOMMIT") as c:
        c.exec_driver_sql("VACUUM ANALYZE jobs")
    eng.dispose()
    return {"events": ev, "powertrains": pt, "batches": ba, "running": running}


def _pct(xs: list[float], p: float) -> float:
    xs = sorted(xs)
    return xs[min(len(xs) - 1, int(round(p / 100 * (len(xs) - 1))))]


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--jobs", type=int, default=100_000)
    ap.add_argument("--repeat", type=int, default=50)
    args = ap.parse_args()

    import httpx
    import psycopg

    name = f"vmast_bench_{os.getpid()}"
    with psycopg.connect(PG_ADMIN, autocommit=True) as c:
        c.execute(f'CREATE DATABASE "{name}"')
    url = PG_ADMIN.rsplit("/", 1)[0].replace("postgresql://", "postgresql+psycopg://") + \
        f"/{name}"
    proc = None
    try:
        t = time.perf_counter()
        ids = _fill(url, args.jobs)
        print(f"filled {args.jobs} jobs in {time.perf_counter() - t:.1f} s")
        port = free_port()
        tmp = tempfile.mkdtemp(prefix="vmast-bench-jobs-")
        env = {k: v for k, v in os.environ.items() if not k.startswith("VMAST_")}
        env.update({"VMAST_DATA_DIR": tmp, "VMAST_DATABASE_URL": url})
        proc = subprocess.Popen([sys.executable, "-m", "uvicorn", "backend.app:create_app",
                                 "--factory", "--host", "127.0.0.1", "--port", str(port),
                                 "--log-level", "warning"], cwd=ROOT, env=env)
        base = f"http://127.0.0.1:{port}"
        client = httpx.Client(base_url=base, timeout=30)
        for _ in range(300):
            try:
                client.get("/api/health")
                break
            except httpx.TransportError:
                time.sleep(0.1)

        # cursors at depth: first page, the middle, the last page
        max_id = ids["running"]
        cases = {
            "first page": {},
            "middle (cursor = id 50 000)": {"cursor": max_id // 2},
            "last page (cursor = id 60)": {"cursor": 60},
            "first page + counts": {"counts": "true"},
            "status=failed, middle": {"status": "failed", "cursor": max_id // 2},
            "batch_id, last page of the batch": {"batch_id": ids["batches"][50],
                                                 "cursor": max_id // 2 + 60},
            "event_id, middle": {"event_id": ids["events"][3], "cursor": max_id // 2},
            "powertrain_id (design), last page": {"powertrain_id": ids["powertrains"][7],
                                                  "cursor": 200},
            "batch_id + status + counts": {"batch_id": ids["batches"][10],
                                           "status": "succeeded", "counts": "true"},
        }
        print(f"GET /api/jobs/page?limit=50 on {args.jobs} jobs (PostgreSQL), "
              f"{args.repeat} requests each:")
        worst = 0.0
        for label, params in cases.items():
            q = {"limit": 50, **params}
            r = client.get("/api/jobs/page", params=q)
            assert r.status_code == 200, r.text
            n = len(r.json()["items"])
            lat = []
            for _ in range(args.repeat):
                t = time.perf_counter()
                r = client.get("/api/jobs/page", params=q)
                lat.append((time.perf_counter() - t) * 1000)
                assert r.status_code == 200
            p95 = _pct(lat, 95)
            worst = max(worst, p95)
            print(f"  {label:38s} {n:3d} rows  median {statistics.median(lat):6.1f} ms  "
                  f"p95 {p95:6.1f} ms")
        # the same pages without HTTP: the query and the rows (in this process)
        from backend.db import session_factory
        from backend.services.job_list import JobFilter, job_counts, job_page
        from backend.settings import get_settings

        sf = session_factory(get_settings(data_dir=tmp, database_url=url))
        print("  in-process job_page() (query + slim rows, no HTTP):")
        for label, params in cases.items():
            p = dict(params)
            cursor = p.pop("cursor", None)
            with_counts = p.pop("counts", None) is not None
            flt = JobFilter.parse(**p)
            lat = []
            with sf() as s_:
                for _ in range(args.repeat):
                    t = time.perf_counter()
                    job_page(s_, flt, limit=50, cursor=cursor)
                    if with_counts:
                        job_counts(s_, flt)
                    lat.append((time.perf_counter() - t) * 1000)
            print(f"    {label:36s} median {statistics.median(lat):6.1f} ms  "
                  f"p95 {_pct(lat, 95):6.1f} ms")
        floor = []
        for _ in range(args.repeat):
            t = time.perf_counter()
            client.get("/static/favicon.svg")
            floor.append((time.perf_counter() - t) * 1000)
        print(f"  yardstick: a static file over the same HTTP: median "
              f"{statistics.median(floor):.1f} ms, p95 {_pct(floor, 95):.1f} ms")
        t = time.perf_counter()
        r = client.get("/api/jobs", params={"limit": 10_000}, timeout=300)
        print(f"  (old GET /api/jobs?limit=10000: {len(r.json())} full rows, "
              f"{len(r.content) / 2**20:.1f} MB, {time.perf_counter() - t:.2f} s)")

        # SSE: progress change → event on the stream
        from sqlalchemy import create_engine, text

        eng = create_engine(url)
        delays: dict[str, list[float]] = {"all jobs": [], "one job": []}
        got: dict[str, list[tuple[float, dict]]] = {k: [] for k in delays}
        cond = threading.Condition()

        def reader(key: str, path: str) -> None:
            try:
                _read(key, path)
            except httpx.HTTPError:  # the server stops at the end of the bench
                pass

        def _read(key: str, path: str) -> None:
            with httpx.Client(base_url=base, timeout=None) as c, c.stream("GET", path) as r:
                ev, data = "", ""
                for line in r.iter_lines():
                    if line.startswith("event: "):
                        ev = line[7:]
                    elif line.startswith("data: "):
                        data = line[6:]
                    elif line == "" and data:
                        if ev == "job":
                            with cond:
                                got[key].append((time.monotonic(), json.loads(data)))
                                cond.notify_all()
                        ev, data = "", ""

        jid = ids["running"]
        for key, path in (("all jobs", "/api/jobs/stream"),
                          ("one job", f"/api/jobs/stream?job_id={jid}")):
            threading.Thread(target=reader, args=(key, path), daemon=True).start()
        time.sleep(1.5)
        n_sse = 20
        for k in range(n_sse):
            msg = f"bench step {k}"
            with eng.begin() as c:
                c.execute(text("UPDATE jobs SET progress = :p, message = :m, "
                               "heartbeat_at = now() WHERE id = :id"),
                          {"p": 0.1 + 0.04 * k, "m": msg, "id": jid})
            t0 = time.monotonic()
            for key in delays:
                deadline = t0 + 5
                with cond:
                    while True:
                        hit = [t for t, d in got[key] if d["message"] == msg]
                        if hit:
                            delays[key].append(hit[0] - t0)
                            break
                        assert time.monotonic() < deadline, f"SSE {key}: no event for {msg}"
                        cond.wait(0.05)
            time.sleep(0.3)
        eng.dispose()
        for key, d in delays.items():
            print(f"SSE {key:9s}: progress change → event, median {statistics.median(d):.2f} s, "
                  f"max {max(d):.2f} s over {n_sse} changes")
        print(f"worst page p95 {worst:.1f} ms (target < 100 ms); SSE max "
              f"{max(max(d) for d in delays.values()):.2f} s (target ≤ 1 s); load average "
              f"{os.getloadavg()[0]:.2f}")
        client.close()
    finally:
        if proc is not None:
            proc.terminate()
            try:
                proc.wait(timeout=5)
            except subprocess.TimeoutExpired:  # open SSE streams hold a graceful stop
                proc.kill()
                proc.wait(timeout=10)
        from backend.db import dispose_engines

        dispose_engines()
        with psycopg.connect(PG_ADMIN, autocommit=True) as c:
            c.execute(f'DROP DATABASE IF EXISTS "{name}" WITH (FORCE)')
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
