"""Shared fixtures.

``shared_dir`` / ``real_data_dir`` point at ``../shared`` beside the checkout; tests
that use them skip with a clear message when it is absent (a user's clone has none).
``VMAST_REQUIRE_SERVICES=1`` (set by ``.ci/run``) turns "service not available" skips
(PostgreSQL, Redis, Chromium) into failures, so CI cannot pass by skipping.
"""

from __future__ import annotations

import os
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
SHARED = Path(os.environ.get("VMAST_SHARED_DIR", ROOT.parent / "shared"))
EXAMPLES = ROOT / "examples"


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
