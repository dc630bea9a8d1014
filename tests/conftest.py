"""Shared fixtures.

``shared_dir`` / ``real_data_dir`` point at ``../shared`` beside the checkout; tests
that use them skip with a clear message when it is absent (a user's clone has none).
``VMAST_REQUIRE_SERVICES=1`` (set by ``.ci/run``) turns "service not available" skips
(PostgreSQL, Redis, Chromium) into failures, so CI cannot pass by skipping.
"""

from __future__ import annotations

import os
import uuid
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
SHARED = Path(os.environ.get("VMAST_SHARED_DIR", ROOT.parent / "shared"))
EXAMPLES = ROOT / "examples"
#: the PostgreSQL server the tests create their throw-away databases on
PG_ADMIN = os.environ.get("VMAST_TEST_PG_ADMIN", "postgresql://postgres@127.0.0.1:5432/test")


def require_or_skip(ok: bool, what: str) -> None:
    """Skip when ``what`` is unavailable, or fail when services are required (CI)."""
    if ok:
        return
    if os.environ.get("VMAST_REQUIRE_SERVICES") == "1":
        pytest.fail(f"{what} is required here (VMAST_REQUIRE_SERVICES=1) but not available")
    pytest.skip(f"{what} not available")


@pytest.fixture(scope="session")
def shared_dir() -> Path:
    if not (SHARED / "data" / "real").is_dir():
        if os.environ.get("VMAST_REQUIRE_SERVICES") == "1":
            pytest.fail(f"../shared is required in CI but {SHARED} is absent")
        pytest.skip(f"../shared reference data not found at {SHARED} (only present in the "
                    "project's CI and developer checkouts)")
    return SHARED


@pytest.fixture(scope="session")
def real_data_dir(shared_dir: Path) -> Path:
    return shared_dir / "data" / "real"


@pytest.fixture(scope="session")
def pf24_dir() -> Path:
    return EXAMPLES / "pf24"


def pg_available() -> bool:
    """Whether the PostgreSQL server at ``PG_ADMIN`` answers."""
    try:
        import psycopg

        with psycopg.connect(PG_ADMIN, connect_timeout=2):
            return True
    except Exception:
        return False


@contextmanager
def temporary_pg_database(prefix: str) -> Iterator[str]:
    """A fresh PostgreSQL database, as a SQLAlchemy ``postgresql+psycopg://`` URL, dropped
    afterwards. Skips (or fails, with ``VMAST_REQUIRE_SERVICES=1``) without a server."""
    require_or_skip(pg_available(), f"PostgreSQL at {PG_ADMIN}")
    import psycopg

    name = f"{prefix}_{uuid.uuid4().hex[:10]}"
    with psycopg.connect(PG_ADMIN, autocommit=True) as c:
        c.execute(f'CREATE DATABASE "{name}"')
    base = PG_ADMIN.rsplit("/", 1)[0].replace("postgresql://", "postgresql+psycopg://")
    try:
        yield f"{base}/{name}"
    finally:
        from backend.db import dispose_engines

        dispose_engines()  # close pooled connections, or DROP waits for them
        with psycopg.connect(PG_ADMIN, autocommit=True) as c:
            c.execute(f'DROP DATABASE IF EXISTS "{name}" WITH (FORCE)')
