"""The worker supervisor with stand-in processes, and a standalone ``vmast worker`` that reaps.

The supervisor tests replace the worker command by tiny Python processes, so that restart,
back-off and shutdown are tested in seconds without Celery.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from datetime import timedelta

import pytest

from backend.settings import get_settings
from backend.supervisor import WorkerSupervisor, settings_env
from tests.service.helpers import _alive


class _Stub(WorkerSupervisor):
    def __init__(self, *a, code: str, **k) -> None:
        super().__init__(*a, **k)
        self.code = code

    def command(self) -> list[str]:
        return [sys.executable, "-c", self.code]


@pytest.fixture
def settings(tmp_path, monkeypatch):
    for k in list(os.environ):
        if k.startswith("VMAST_"):
            monkeypatch.delenv(k)
    return get_settings(data_dir=tmp_path / "data", heartbeat_s=0.2, stale_after_s=1.0)


def _wait(cond, timeout: float = 30.0) -> bool:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if cond():
            return True
        time.sleep(0.05)
    return False


def test_dead_worker_is_restarted_and_stop_leaves_nothing(settings):
    sup = _Stub(settings, 2, code="import time; time.sleep(120)", grace_s=5).start()
    try:
        pids = sup.pids()
        assert len(pids) == 2 and all(_alive(p) for p in pids)
        os.kill(pids[0], signal.SIGKILL)
        assert _wait(lambda: len(sup.pids()) == 2 and pids[0] not in sup.pids())
        assert sup.restarts == 1
        assert pids[1] in sup.pids()
    finally:
        now = sup.pids()
        sup.stop()
    assert sup.pids() == []
    assert not [p for p in now if _alive(p)]


def test_worker_that_keeps_dying_is_restarted_with_back_off(settings):
    t0 = time.monotonic()
    sup = _Stub(settings, 1, code="raise SystemExit(3)", grace_s=1).start()
    try:
        assert _wait(lambda: sup.restarts >= 3, timeout=60)
        # restarts after 1 s and 2 s of back-off (then 4 s …); without it, three restarts
        # would take three interpreter start-ups plus 0.6 s of polling
        assert time.monotonic() - t0 >= 3.0
        assert sup.restarts == 3
    finally:
        sup.stop()


def test_worker_ignoring_sigterm_is_killed_after_the_grace_period(settings):
    code = ("import signal, time; signal.signal(signal.SIGTERM, signal.SIG_IGN); "
            "print('up', flush=True); time.sleep(120)")
    sup = _Stub(settings, 1, code=code, grace_s=1.0).start()
    log = settings.data_dir / "logs" / "worker-0.log"
    assert _wait(lambda: log.exists() and "up" in log.read_text())
    (pid,) = sup.pids()
    t0 = time.monotonic()
    sup.stop()
    assert 0.9 < time.monotonic() - t0 < 15
    assert not _alive(pid)


def test_workers_get_the_servers_settings(settings, monkeypatch):
    env = settings_env(settings)
    assert env["VMAST_DATA_DIR"] == str(settings.data_dir.resolve())
    assert env["VMAST_DATABASE_URL"] == settings.database_url
    assert env["VMAST_STALE_AFTER_S"] == "1.0"
    code = ("import os, json; print(json.dumps({k: v for k, v in os.environ.items() "
            "if k.startswith('VMAST_')}), flush=True); import time; time.sleep(60)")
    sup = _Stub(settings, 1, code=code, grace_s=1).start()
    log = settings.data_dir / "logs" / "worker-0.log"
    try:
        assert _wait(lambda: log.exists() and "VMAST_" in log.read_text())
    finally:
        sup.stop()
    import json

    seen = json.loads(log.read_text().splitlines()[0])
    assert seen == env
    for k, v in seen.items():  # a worker builds its settings from exactly this environment
        monkeypatch.setenv(k, v)
    rebuilt = get_settings()
    assert rebuilt.data_dir.resolve() == settings.data_dir.resolve()
    assert (rebuilt.database_url, rebuilt.stale_after_s, rebuilt.heartbeat_s) == \
        (settings.database_url, settings.stale_after_s, settings.heartbeat_s)


def test_standalone_worker_reaps_and_reruns_a_lost_job(settings):
    """``vmast worker`` alone (no serve process) recovers a job whose worker died."""
    from backend.db import create_all, dispose_engines, session_scope
    from backend.models import Job, utcnow

    settings.ensure_dirs()
    create_all(settings)
    old = utcnow() - timedelta(seconds=30)
    with session_scope(settings) as s:
        job = Job(kind="full", status="running", attempts=1, worker_id="elsewhere:1",
                  heartbeat_at=old, started_at=old)
        s.add(job)
        s.flush()
        job_id = job.id
    env = {k: v for k, v in os.environ.items() if not k.startswith("VMAST_")}
    env.update(settings_env(settings))
    log = settings.data_dir / "worker.log"
    with open(log, "wb") as fh:
        proc = subprocess.Popen([sys.executable, "-m", "vmast.cli", "worker"], env=env,
                                stdout=fh, stderr=subprocess.STDOUT)
    try:
        def finished() -> bool:
            with session_scope(settings) as s:
                return s.get(Job, job_id).status in ("succeeded", "failed")

        assert _wait(finished, timeout=120), log.read_text()[-3000:]
        with session_scope(settings) as s:
            job = s.get(Job, job_id)
            # re-queued by this worker's reaper, then run by it (the job has no event, so
            # the pipeline fails, with its own message rather than "worker lost")
            assert job.attempts == 2, (job.status, job.error)
            assert job.worker_id.endswith(f":{proc.pid}")
            assert job.status == "failed" and "lost" not in (job.error or "")
    finally:
        proc.send_signal(signal.SIGTERM)
        try:
            proc.wait(timeout=60)
        except subprocess.TimeoutExpired:
            proc.kill()
            raise
        dispose_engines()
    assert proc.returncode == 0


def test_workers_compute_on_one_thread_each(settings, monkeypatch):
    """Two workers on two cores: each worker's BLAS/OpenMP/numba pools get one thread
    (unless the environment already says otherwise), so they do not oversubscribe."""
    from backend.supervisor import WORKER_THREAD_VARS

    for var in WORKER_THREAD_VARS:
        monkeypatch.delenv(var, raising=False)
    monkeypatch.setenv("MKL_NUM_THREADS", "3")  # an explicit choice wins
    code = ("import os, json; print(json.dumps({k: os.environ.get(k) for k in "
            f"{list(WORKER_THREAD_VARS)!r}}}), flush=True); import time; time.sleep(60)")
    sup = _Stub(settings, 1, code=code, grace_s=1).start()
    log = settings.data_dir / "logs" / "worker-0.log"
    try:
        assert _wait(lambda: log.exists() and "NUM_THREADS" in log.read_text())
    finally:
        sup.stop()
    import json

    seen = json.loads(log.read_text().splitlines()[0])
    assert seen == {"OMP_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1",
                    "MKL_NUM_THREADS": "3", "NUMBA_NUM_THREADS": "1"}
