"""Fixtures of the shaking tests (helpers are in ``shaking_helpers``)."""

from __future__ import annotations

import pytest
from shaking_helpers import EX

from vmast.config import load_powertrain


@pytest.fixture(scope="session")
def pf24():
    return load_powertrain(EX / "powertrain.toml")
