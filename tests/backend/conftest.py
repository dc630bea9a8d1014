"""Fixtures of the API tests: the whole API against real SQLite and real PostgreSQL.

``db_url`` is parametrised: ``sqlite`` (a fresh database file in a temporary data
directory per test) and ``postgres`` (a fresh database created for the test session on
127.0.0.1:5432 and dropped afterwards; its tables are emptied between tests). PostgreSQL
being absent skips those cases (fails under ``VMAST_REQUIRE_SERVICES=1``).
"""

from __future__ import annotations

import sys
import warnings
from pathlib import Path

import pytest

# ``tests.backend.factories`` and ``tests.conftest`` importable with a bare ``pytest`` too
_ROOT = str(Path(__file__).resolve().parents[2])
if _ROOT not in sys.path:
    sys.path.insert(0, _ROOT)

from tests.conftest import temporary_pg_database  # noqa: E402

warnings.filterwarnings("ignore", message=".*httpx2.*")


def pytest_configure(config):
    # starlette's TestClient on httpx: a deprecation notice, not a problem of ours
    config.addinivalue_line("filterwarnings", "ignore:.*httpx2.*")

@pytest.fixture(scope="session")
def pg_database():
    """A fresh PostgreSQL database for the session; dropped at the end."""
    with temporary_pg_database("vmast_test") as url:
        yield url


@pytest.fixture(params=["sqlite", "postgres"])
def db_url(request, tmp_path):
    if request.param == "sqlite":
        return f"sqlite:///{(tmp_path / 'data' / 'vmast.db').as_posix()}"
    url = request.getfixturevalue("pg_database")
    from sqlalchemy import create_engine, text

    from backend.models import Base

    eng = create_engine(url)
    Base.metadata.create_all(eng)
    with eng.begin() as c:
        # connections a previous test left behind (a server thread still polling, a stream
        # closed late) would make the TRUNCATE wait or deadlock (seen in CI): end them first;
        # the service's pools ping before use and reconnect
        c.execute(text("SELECT pg_terminate_backend(pid) FROM pg_stat_activity "
                       "WHERE datname = current_database() AND pid <> pg_backend_pid()"))
        names = ", ".join(f'"{t.name}"' for t in Base.metadata.sorted_tables)
        c.execute(text(f"TRUNCATE {names} RESTART IDENTITY CASCADE"))
    eng.dispose()
    return url


@pytest.fixture
def make_settings(tmp_path, db_url):
    """``make_settings(**overrides)`` → Settings on a temporary data dir and ``db_url``."""
    from backend.settings import get_settings

    def make(**kw):
        kw.setdefault("data_dir", tmp_path / "data")
        kw.setdefault("database_url", db_url)
        kw.setdefault("heartbeat_s", 0.5)
        kw.setdefault("stale_after_s", 3.0)
        return get_settings(**kw)

    yield make
    from backend.db import dispose_engines

    dispose_engines()


@pytest.fixture
def settings(make_settings):
    return make_settings()


@pytest.fixture
def make_client(make_settings):
    from fastapi.testclient import TestClient

    from backend.app import create_app

    clients = []

    def make(**kw):
        # a loopback Host (TestClient says "testserver", which the Host check refuses)
        c = TestClient(create_app(make_settings(**kw)), base_url="http://127.0.0.1")
        clients.append(c)
        return c

    yield make
    for c in clients:
        c.close()


@pytest.fixture
def client(make_client):
    return make_client()


@pytest.fixture
def pf24(client):
    """Ids of the PF 2.4 vehicle and powertrain posted to the API."""
    from tests.backend.factories import pf24_texts

    vt, pt = pf24_texts()
    h = {"Content-Type": "application/toml"}
    v = client.post("/api/vehicles", content=vt, headers=h)
    p = client.post("/api/powertrains", content=pt, headers=h)
    assert v.status_code == 201, v.text
    assert p.status_code == 201, p.text
    return {"vehicle_id": v.json()["id"], "powertrain_id": p.json()["id"]}
