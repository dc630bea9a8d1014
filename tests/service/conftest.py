"""Real-worker tests: ``vmast serve`` as a subprocess, real Celery worker processes.

``start_service`` launches ``python -m vmast.cli serve`` on a free port with a temporary
data directory and short heartbeat timings (a lost worker is noticed in seconds), waits
until the API answers and the wanted number of workers write heartbeats, and on teardown
stops it with SIGTERM and checks that no worker process is left behind.

PostgreSQL + Redis (``pg_redis_env``) use a fresh database and an otherwise empty Redis
database number per run, dropped / flushed afterwards; absent servers skip (or fail under
``VMAST_REQUIRE_SERVICES=1``).
"""

from __future__ import annotations

import os
import subprocess
import sys
import uuid
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

from tests.conftest import PG_ADMIN, pg_available, require_or_skip, temporary_pg_database  # noqa: E402
from tests.service.helpers import (  # noqa: E402
    HEARTBEAT_S,
    PF24,
    STALE_AFTER_S,
    Service,
    free_port,
)

REDIS_HOST, REDIS_PORT = "127.0.0.1", 6379


def launch(tmp_dir: Path, *, workers: int = 2, env: dict[str, str] | None = None,
           args: list[str] | None = None, wait: bool = True) -> Service:
    """Start ``vmast serve`` with a data directory in ``tmp_dir``; wait for its workers."""
    tmp_dir.mkdir(parents=True, exist_ok=True)
    data_dir = tmp_dir / "data"
    port = free_port()
    full_env = {k: v for k, v in os.environ.items() if not k.startswith("VMAST_")}
    full_env.update({"VMAST_HEARTBEAT_S": str(HEARTBEAT_S),
                     "VMAST_STALE_AFTER_S": str(STALE_AFTER_S),
                     "VMAST_MAX_ATTEMPTS": "3", "PYTHONUNBUFFERED": "1"})
    full_env.update(env or {})
    log = tmp_dir / "serve.log"
    with open(log, "wb") as fh:
        proc = subprocess.Popen(
            [sys.executable, "-m", "vmast.cli", "serve", "--port", str(port),
             "--data-dir", str(data_dir), "--workers", str(workers),
             "--log-level", "warning", *(args or [])],
            cwd=tmp_dir, env=full_env, stdout=fh, stderr=subprocess.STDOUT)
    svc = Service(proc, f"http://127.0.0.1:{port}", data_dir, log)
    if wait:
        try:
            svc.wait_workers(workers)
        except BaseException:
            svc.proc.kill()
            raise
    return svc


@pytest.fixture
def start_service(tmp_path):
    """``start_service(workers=2, env={...}, args=[...])`` → a running :class:`Service`."""
    started: list[Service] = []

    def start(**kwargs) -> Service:
        svc = launch(tmp_path / f"svc{len(started)}", **kwargs)
        started.append(svc)
        return svc

    yield start
    errors = []
    for svc in started:
        try:
            svc.stop()
        except AssertionError as e:
            errors.append(str(e))
    assert not errors, "\n".join(errors)


@pytest.fixture(scope="module")
def sqlite_service(tmp_path_factory):
    """One ``vmast serve --demo`` (SQLite + filesystem broker, two workers) per module."""
    svc = launch(tmp_path_factory.mktemp("sqlite-service"), args=["--demo"])
    yield svc
    svc.stop()


@pytest.fixture(scope="session")
def event_factory(tmp_path_factory):
    """``event_factory(duration_s, seed)`` → (folder, name) of a synthetic PF 2.4 event."""
    from vmast.config import load_vehicle
    from vmast.synthetic import make_event, write_event

    vehicle = load_vehicle(PF24 / "vehicle.toml")
    cache: dict[tuple[float, int], tuple[Path, str]] = {}

    def make(duration_s: float = 10.0, seed: int = 0) -> tuple[Path, str]:
        key = (float(duration_s), int(seed))
        if key not in cache:
            name = f"syn{int(duration_s)}s{seed}"
            folder = tmp_path_factory.mktemp(name)
            write_event(folder, make_event(duration_s=duration_s, seed=seed, vehicle=vehicle),
                        name=name)
            cache[key] = (folder, name)
        return cache[key]

    return make


# -- PostgreSQL + Redis -------------------------------------------------------------------

def _redis():
    try:
        import redis

        r = redis.Redis(host=REDIS_HOST, port=REDIS_PORT, socket_connect_timeout=2)
        r.ping()
        return r
    except Exception:
        return None


@pytest.fixture
def pg_redis_env():
    """``VMAST_DATABASE_URL`` / ``VMAST_BROKER_URL`` of a fresh database and Redis db."""
    require_or_skip(pg_available(), f"PostgreSQL at {PG_ADMIN}")
    r0 = _redis()
    require_or_skip(r0 is not None, f"Redis at {REDIS_HOST}:{REDIS_PORT}")
    import redis

    # a Redis database number nobody uses: claim an empty one with a marker key
    marker = f"vmast-test-claim:{uuid.uuid4().hex}"
    db = None
    for n in range(15, 0, -1):
        r = redis.Redis(host=REDIS_HOST, port=REDIS_PORT, db=n)
        if r.dbsize() == 0 and r.set(marker, "1", nx=True, ex=3600) and r.dbsize() == 1:
            db = n
            break
    require_or_skip(db is not None, "an empty Redis database number (1-15)")
    try:
        with temporary_pg_database("vmast_svc") as url:
            yield {"VMAST_DATABASE_URL": url,
                   "VMAST_BROKER_URL": f"redis://{REDIS_HOST}:{REDIS_PORT}/{db}"}
    finally:
        redis.Redis(host=REDIS_HOST, port=REDIS_PORT, db=db).flushdb()
