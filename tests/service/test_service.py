"""The service with real worker processes: ``vmast serve`` + Celery workers, end to end.

(a) SQLite + filesystem broker: the demo and an uploaded event run as ``full`` jobs;
(b) a worker SIGKILLed mid-job: the job still ends ``succeeded``, once, with one result set;
(c) a batch of 15 events through two workers;
(d) the main flow again against PostgreSQL + Redis.
"""

from __future__ import annotations

import hashlib
import os
import signal
import sqlite3
import subprocess
import sys
import time

import pytest

from tests.service.helpers import STALE_AFTER_S, _alive, _children

RESULT_GROUPS = {"drive", "loads", "motion", "summary"}


def _check_full_result(svc, job: dict) -> None:
    assert job["status"] == "succeeded", (job, svc.logs())
    assert job["progress"] == pytest.approx(1.0)
    assert job["error"] is None
    groups = {r["group"] for r in job["results"]}
    assert {"drive", "loads", "motion"} <= groups, groups
    r = svc.client.get(f"/api/jobs/{job['id']}/result")
    assert r.status_code == 200, r.text
    res = r.json()
    assert res["job_id"] == job["id"] and res["kind"] == "full"
    assert {"drivefile", "shaking", "fatigue"} <= set(res), sorted(res)
    table = res["fatigue"]["table"]
    assert table and all(row["pseudo_damage"] > 0 and row["cycles"] > 0 for row in table), table
    loads = next(x for x in job["results"] if x["group"] == "loads")
    force = next(c["name"] for c in loads["channels"] if c["name"].startswith("F_"))
    r = svc.client.get(f"/api/jobs/{job['id']}/channels/loads/{force}", params={"max_points": 200})
    assert r.status_code == 200, r.text


def _worker_pid(job: dict) -> int:
    wid = job["worker_id"]
    assert wid and ":" in wid, job
    return int(wid.rsplit(":", 1)[1])


def _result_rows(svc, job_id: int) -> list[tuple[str, str, str, str]]:
    with sqlite3.connect(svc.data_dir / "vmast.db") as c:
        return c.execute('SELECT "group", format, path, content_hash FROM results '
                         'WHERE job_id = ?', (job_id,)).fetchall()


def _assert_complete(path, digest: str) -> None:
    """A stored file is whole: a JSON file's SHA-256 is ``digest``; a container's header
    hashes to ``digest`` (what names it) and every segment to its hash in the header."""
    data = path.read_bytes()
    if path.suffix != ".vcg":
        assert hashlib.sha256(data).hexdigest() == digest, path
        return
    from backend.store.chunked import GroupReader

    hlen = int.from_bytes(data[8:12], "little")
    assert hashlib.sha256(data[12:12 + hlen]).hexdigest() == digest, path
    r = GroupReader(lambda a, n: data[a:a + n], name=str(path), header_sha256=digest,
                    header_len=hlen)
    assert r.verify() == len(data) - 12 - hlen, path


def test_refuses_public_host_without_token(tmp_path):
    env = {k: v for k, v in os.environ.items() if not k.startswith("VMAST_")}
    out = subprocess.run([sys.executable, "-m", "vmast.cli", "serve", "--host", "0.0.0.0",
                          "--data-dir", str(tmp_path / "d")], env=env, capture_output=True,
                         text=True, timeout=120)
    assert out.returncode == 2
    assert "VMAST_API_TOKEN" in out.stderr
    assert not (tmp_path / "d").exists(), "nothing may be created before the refusal"


def test_sqlite_filesystem_demo_and_full_job(sqlite_service, event_factory):
    svc = sqlite_service
    h = svc.health()
    assert h["status"] == "ok" and h["database"] == "ok" and h["broker"].startswith("ok")
    assert h["workers"] == 2 and len(h["worker_pids"]) == 2
    assert set(h["worker_pids"]) <= set(_children(svc.proc.pid)), \
        "worker_pids are not processes of this server"

    folder, name = event_factory(10.0, seed=1)
    event_id = svc.upload_event(folder, name)
    (job_id,) = svc.submit([event_id])
    (job,) = svc.wait_jobs([job_id], timeout=180)
    _check_full_result(svc, job)
    assert job["attempts"] == 1
    assert _worker_pid(job) in h["worker_pids"]

    # the demo: a synthetic event with the PF 2.4 setups, queued at start-up
    deadline = time.monotonic() + 120
    demo: list[dict] = []
    while time.monotonic() < deadline and not demo:
        events = [e["id"] for e in svc.client.get("/api/events").json()
                  if e["name"].startswith("demo")]
        demo = [j for j in svc.client.get("/api/jobs").json()
                if j["event_id"] in events and j["status"] == "succeeded"]
        time.sleep(0.3)
    assert demo, "the --demo job did not succeed:\n" + svc.logs()
    _check_full_result(svc, demo[0])


def test_worker_killed_mid_job_still_succeeds_once(sqlite_service, event_factory):
    svc = sqlite_service
    pids_before = svc.wait_workers(2)["worker_pids"]
    folder, name = event_factory(90.0, seed=2)  # long enough to be killed while running
    (job_id,) = svc.submit([svc.upload_event(folder, name)])
    batch_id = svc.job(job_id)["batch_id"]

    deadline = time.monotonic() + 120
    job = svc.job(job_id)
    while job["status"] == "queued" and time.monotonic() < deadline:
        time.sleep(0.05)
        job = svc.job(job_id)
    assert job["status"] == "running", (job, svc.logs())
    victim = _worker_pid(job)
    assert victim in svc.health()["worker_pids"]
    os.kill(victim, signal.SIGKILL)
    killed_at = time.monotonic()

    (job,) = svc.wait_jobs([job_id], timeout=180)
    assert job["status"] == "succeeded", (job, svc.logs())
    assert job["attempts"] == 2, job  # the killed attempt and the one that finished
    assert _worker_pid(job) != victim
    # recovered within a few stale periods, not after Redis-like hour-long timeouts
    assert time.monotonic() - killed_at < 20 * STALE_AFTER_S
    _check_full_result(svc, job)

    # exactly one result set, every file complete (content hash matches)
    rows = _result_rows(svc, job_id)
    groups = [g for g, _, _, _ in rows]
    assert len(groups) == len(set(groups)) and RESULT_GROUPS <= set(groups), groups
    stored = [(g, path, digest) for g, fmt, path, digest in rows if fmt != "derived"]
    assert stored and all(path for _, path, _ in stored), rows
    for _group, path, digest in stored:  # derived groups are recomputed on demand, no file
        _assert_complete(svc.data_dir / path, digest)
    batch = svc.client.get("/api/jobs", params={"batch_id": batch_id}).json()
    assert [j["id"] for j in batch] == [job_id], "no job was duplicated"

    # the supervisor replaced the killed worker
    h = svc.wait_workers(2)
    assert victim not in h["worker_pids"] and len(h["worker_pids"]) == 2
    assert set(h["worker_pids"]) != set(pids_before)


def test_batch_of_15_events_through_two_workers(sqlite_service, event_factory):
    svc = sqlite_service
    svc.wait_workers(2)
    event_ids = [svc.upload_event(*event_factory(5.0, seed=100 + i)) for i in range(15)]
    job_ids = svc.submit(event_ids)
    assert len(job_ids) == 15
    jobs = svc.wait_jobs(job_ids, timeout=240)
    bad = [(j["id"], j["status"], j["error"]) for j in jobs if j["status"] != "succeeded"]
    assert not bad, (bad, svc.logs())
    assert all(j["attempts"] == 1 for j in jobs), [j["attempts"] for j in jobs]
    workers = {j["worker_id"] for j in jobs}
    assert len(workers) == 2, f"both workers should have taken jobs: {workers}"
    for j in jobs[:: 7]:
        _check_full_result(svc, j)


def test_workers_die_with_a_killed_server(start_service):
    svc = start_service(workers=1)
    pids = svc.health()["worker_pids"]
    assert len(pids) == 1 and _alive(pids[0])
    svc.proc.kill()  # no chance to stop its workers: they must go by themselves
    svc.proc.wait(timeout=30)
    deadline = time.monotonic() + 30
    while time.monotonic() < deadline and any(_alive(p) for p in pids):
        time.sleep(0.1)
    assert not any(_alive(p) for p in pids), "worker orphaned by a killed server"


@pytest.mark.services
def test_postgres_redis_main_flow(pg_redis_env, start_service, event_factory):
    svc = start_service(env=pg_redis_env)
    h = svc.health()
    assert h["database"] == "ok" and h["broker"] == "ok", h
    assert h["workers"] == 2 and len(h["worker_pids"]) == 2
    folder, name = event_factory(10.0, seed=3)
    ids = svc.submit([svc.upload_event(folder, name), svc.upload_event(folder, name)])
    jobs = svc.wait_jobs(ids, timeout=180)
    for j in jobs:
        _check_full_result(svc, j)
        assert j["attempts"] == 1


@pytest.mark.services
def test_postgres_redis_scale_out_with_standalone_workers(pg_redis_env, start_service,
                                                          event_factory, tmp_path):
    """The cluster shape: the API alone (``--workers 0``) and two ``vmast worker`` processes."""
    svc = start_service(workers=0, env=pg_redis_env)
    env = {k: v for k, v in os.environ.items() if not k.startswith("VMAST_")}
    env.update(pg_redis_env, VMAST_DATA_DIR=str(svc.data_dir), VMAST_HEARTBEAT_S="0.5",
               VMAST_STALE_AFTER_S=str(STALE_AFTER_S))
    workers = []
    try:
        for i in range(2):
            with open(tmp_path / f"worker{i}.log", "wb") as fh:
                workers.append(subprocess.Popen([sys.executable, "-m", "vmast.cli", "worker"],
                                                env=env, stdout=fh, stderr=subprocess.STDOUT))
        deadline = time.monotonic() + 120
        while time.monotonic() < deadline and svc.health()["workers"] < 2:
            time.sleep(0.25)
        h = svc.health()
        assert h["workers"] == 2 and h["worker_pids"] == [], h
        folder, name = event_factory(10.0, seed=4)
        ids = svc.submit([svc.upload_event(folder, name), svc.upload_event(folder, name)])
        jobs = svc.wait_jobs(ids, timeout=180)
        for j in jobs:
            _check_full_result(svc, j)
            assert _worker_pid(j) in {w.pid for w in workers}
    finally:
        for w in workers:
            w.send_signal(signal.SIGTERM)
        for w in workers:
            try:
                w.wait(timeout=60)
            except subprocess.TimeoutExpired:
                w.kill()
    assert [w.returncode for w in workers] == [0, 0]
    deadline = time.monotonic() + 10
    while time.monotonic() < deadline and svc.health()["workers"]:
        time.sleep(0.2)
    assert svc.health()["workers"] == 0, "stopped workers still counted as live"
