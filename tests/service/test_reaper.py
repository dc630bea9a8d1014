"""The reaper and the dispatcher against a real database and the real filesystem broker.

No worker process here: job rows are put into the states a lost worker leaves behind, and
the broker's queue is read back to see exactly what was published.
"""

from __future__ import annotations

import os
import threading
from datetime import timedelta

import pytest
from sqlalchemy import select

from backend import dispatch, reaper
from backend.db import create_all, session_scope
from backend.models import Job, utcnow
from backend.services.jobs import claim_job
from backend.settings import get_settings
from tests.conftest import temporary_pg_database

STALE = 2.0
@pytest.fixture(scope="module")
def pg_url():
    with temporary_pg_database("vmast_reaper") as url:
        yield url


@pytest.fixture(params=["sqlite", "postgres"])
def settings(request, tmp_path, monkeypatch):
    for k in list(os.environ):
        if k.startswith("VMAST_"):
            monkeypatch.delenv(k)
    over = {"data_dir": tmp_path / "data", "heartbeat_s": 0.2, "stale_after_s": STALE,
            "max_attempts": 3}
    if request.param == "postgres":
        over["database_url"] = request.getfixturevalue("pg_url")
    s = get_settings(**over)
    s.ensure_dirs()
    create_all(s)
    if request.param == "postgres":
        from sqlalchemy import text

        from backend.db import get_engine
        from backend.models import Base

        with get_engine(s).begin() as c:
            names = ", ".join(f'"{t.name}"' for t in Base.metadata.sorted_tables)
            c.execute(text(f"TRUNCATE {names} RESTART IDENTITY CASCADE"))
    yield s
    dispatch.reset_apps()


def _add(settings, **values) -> int:
    with session_scope(settings) as s:
        job = Job(kind="full", **values)
        s.add(job)
        s.flush()
        return job.id


def _job(settings, job_id: int) -> Job:
    with session_scope(settings) as s:
        return s.get(Job, job_id)


def _ago(seconds: float):
    return utcnow() - timedelta(seconds=seconds)


def test_stale_running_job_is_requeued_and_published(settings):
    lost = _add(settings, status="running", attempts=1, worker_id="host:111",
                heartbeat_at=_ago(10 * STALE), started_at=_ago(10 * STALE))
    fresh = _add(settings, status="running", attempts=1, worker_id="host:222",
                 heartbeat_at=utcnow(), started_at=_ago(10 * STALE))
    done = [_add(settings, status=st, attempts=1, heartbeat_at=_ago(10 * STALE))
            for st in ("succeeded", "failed", "cancelled")]
    assert dispatch.queue_size(settings) == 0

    report = reaper.reap(settings)
    assert report.requeued == [lost] and report.failed == [] and report.republished == []
    assert dispatch.queue_size(settings) == 1
    job = _job(settings, lost)
    assert job.status == "queued" and job.worker_id is None and job.attempts == 1
    assert "host:111" in job.message and "lost" in job.message
    assert _job(settings, fresh).status == "running"
    assert [_job(settings, j).status for j in done] == ["succeeded", "failed", "cancelled"]

    # the next worker claims it (second attempt); a second pass changes nothing
    assert claim_job(settings, lost, worker_id="host:333")
    assert _job(settings, lost).attempts == 2
    assert reaper.reap_stale(settings) == []
    assert dispatch.queue_size(settings) == 1


def test_job_out_of_attempts_fails_with_a_message(settings):
    job_id = _add(settings, status="running", attempts=3, worker_id="host:9",
                  heartbeat_at=_ago(10 * STALE), started_at=_ago(20 * STALE))
    report = reaper.reap(settings)
    assert report.failed == [job_id] and report.enqueued == []
    job = _job(settings, job_id)
    assert job.status == "failed" and job.finished_at is not None
    assert "worker lost 3 times" in job.error
    assert dispatch.queue_size(settings) == 0
    assert not claim_job(settings, job_id, worker_id="host:10")


def test_running_job_without_heartbeat_counts_from_its_start(settings):
    job_id = _add(settings, status="running", attempts=1, worker_id="h:1", heartbeat_at=None,
                  started_at=_ago(10 * STALE))
    young = _add(settings, status="running", attempts=1, worker_id="h:2", heartbeat_at=None,
                 started_at=utcnow())
    assert reaper.reap(settings).requeued == [job_id]
    assert _job(settings, young).status == "running"


def test_queued_job_that_lost_its_message_is_republished_once(settings):
    old = _add(settings, status="queued", created_at=_ago(10 * STALE))
    young = _add(settings, status="queued", created_at=utcnow())
    dispatch.enqueue(settings, [young])           # the young job's message is in the broker
    assert dispatch.queue_size(settings) == 1

    report = reaper.reap(settings)
    assert report.republished == [old] and report.requeued == []
    assert dispatch.queue_size(settings) == 2
    assert reaper.reap(settings).enqueued == []   # its message is there now
    assert dispatch.queue_size(settings) == 2


def test_waiting_queued_jobs_with_messages_are_left_alone(settings):
    ids = [_add(settings, status="queued", created_at=_ago(10 * STALE)) for _ in range(4)]
    assert dispatch.enqueue(settings, ids) == ids
    assert reaper.reap(settings).enqueued == []
    assert dispatch.queue_size(settings) == 4


def test_two_reapers_at_once_never_double_queue(settings):
    ids = [_add(settings, status="running", attempts=1, worker_id=f"h:{i}",
                heartbeat_at=_ago(10 * STALE), started_at=_ago(10 * STALE)) for i in range(6)]
    barrier = threading.Barrier(3)
    reports: list[reaper.ReapReport] = []
    errors: list[BaseException] = []

    def run() -> None:
        try:
            barrier.wait()
            reports.append(reaper.reap(settings))
        except BaseException as e:  # pragma: no cover - reported below
            errors.append(e)

    threads = [threading.Thread(target=run) for _ in range(3)]
    for t in threads:
        t.start()
    for t in threads:
        t.join(timeout=60)
    assert not errors, errors
    requeued = sorted(j for r in reports for j in r.requeued)
    assert requeued == ids, "each stale job re-queued by exactly one reaper"
    assert dispatch.queue_size(settings) == len(ids)
    with session_scope(settings) as s:
        assert set(s.scalars(select(Job.status))) == {"queued"}


def test_enqueue_after_commit_publishes_only_committed_jobs(settings):
    with session_scope(settings) as s:
        job = Job(kind="full", status="queued")
        s.add(job)
        s.flush()
        dispatch.enqueue_after_commit(s, settings, [job.id])
        assert dispatch.queue_size(settings) == 0, "published before the commit"
    assert dispatch.queue_size(settings) == 1

    with pytest.raises(RuntimeError), session_scope(settings) as s:
        job = Job(kind="full", status="queued")
        s.add(job)
        s.flush()
        dispatch.enqueue_after_commit(s, settings, [job.id])
        raise RuntimeError("the request failed")
    assert dispatch.queue_size(settings) == 1, "a rolled-back job was published"


def test_failed_publish_is_left_to_the_reaper(settings, monkeypatch):
    job_id = _add(settings, status="queued", created_at=_ago(10 * STALE))
    app = dispatch.celery_app(settings)

    def broken(*a, **k):
        raise ConnectionError("broker down")

    with monkeypatch.context() as m:
        m.setattr(app, "send_task", broken)
        with pytest.raises(dispatch.PublishError, match=rf"jobs \[{job_id}\].*broker down"):
            dispatch.enqueue(settings, [job_id])
        assert reaper.reap(settings).republished == [job_id]  # its publish fails too …
        assert dispatch.queue_size(settings) == 0
    # … and is retried once the stale period has passed again
    with session_scope(settings) as s:
        s.get(Job, job_id).heartbeat_at = _ago(10 * STALE)
    assert reaper.reap(settings).republished == [job_id]
    assert dispatch.queue_size(settings) == 1


def test_reaper_thread_runs_periodically(settings):
    job_id = _add(settings, status="running", attempts=1, worker_id="h:1",
                  heartbeat_at=_ago(10 * STALE), started_at=_ago(10 * STALE))
    t = reaper.ReaperThread(settings, interval_s=0.05).start()
    try:
        import time

        deadline = time.monotonic() + 20
        while _job(settings, job_id).status != "queued" and time.monotonic() < deadline:
            time.sleep(0.05)
    finally:
        t.stop()
    assert _job(settings, job_id).status == "queued"
    assert reaper.reap_interval_s(settings) == pytest.approx(STALE / 3)


def test_queued_job_out_of_attempts_fails(settings):
    job_id = _add(settings, status="queued", attempts=3, created_at=_ago(10 * STALE))
    report = reaper.reap(settings)
    assert report.failed == [job_id] and report.enqueued == []
    job = _job(settings, job_id)
    assert job.status == "failed" and "out of attempts" in job.error


def test_rows_of_long_gone_workers_are_pruned(settings):
    from backend.models import WorkerHeartbeat

    with session_scope(settings) as s:
        s.add_all([WorkerHeartbeat(worker_id="gone:1", pid=1, hostname="gone",
                                   last_seen=_ago(2 * reaper.WORKER_ROW_KEEP_S)),
                   WorkerHeartbeat(worker_id="here:2", pid=2, hostname="here",
                                   last_seen=utcnow())])
    reaper.reap(settings)
    with session_scope(settings) as s:
        assert list(s.scalars(select(WorkerHeartbeat.worker_id))) == ["here:2"]
