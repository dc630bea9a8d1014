"""The studies' fast modal path equals vmast.shaking.modes (same equations, rounding only)."""

from __future__ import annotations

import tomllib
from pathlib import Path

import numpy as np
import pytest

from vmast.config import load_powertrain
from vmast.shaking import modes
from vmast.studies.fastmodes import fast_modes

EX = Path(__file__).resolve().parents[2] / "examples" / "pf24"


@pytest.mark.parametrize("name", ["powertrain.toml", "powertrain-stiff-front.toml",
                                  "powertrain-nonlinear.toml"])
def test_fast_modes_equal_modes(name):
    pt = load_powertrain(EX / name)
    a, b = modes(pt), fast_modes(pt)
    np.testing.assert_allclose(b.frequencies_hz, a.frequencies_hz, rtol=1e-9, atol=0)
    np.testing.assert_allclose(b.energy_percent, a.energy_percent, rtol=0, atol=1e-7)
    np.testing.assert_allclose(b.shapes, a.shapes, rtol=0, atol=1e-9)
    np.testing.assert_allclose(b.damping_ratio, a.damping_ratio, rtol=1e-9)
    # the TRA angle of a translation-dominated mode is ill-conditioned (a tiny rotation
    # vector's direction); compare it for the rotation-dominated modes
    rot = a.energy_percent[:, 3:].sum(axis=1) >= 50.0
    np.testing.assert_allclose(b.tra_angle_deg[rot], a.tra_angle_deg[rot], rtol=0, atol=1e-6)
    assert b.tra_closest_mode == a.tra_closest_mode
    for k in ("roll_deg", "pitch_deg", "yaw_deg"):
        assert b.equilibrium[k] == pytest.approx(a.equilibrium[k], abs=1e-9)
    np.testing.assert_allclose(b.equilibrium["cm_mm"], a.equilibrium["cm_mm"], atol=1e-9)


def test_fast_modes_random_designs_equal_modes():
    rng = np.random.default_rng(3)
    base = tomllib.loads((EX / "powertrain.toml").read_text())
    for _ in range(8):
        d = dict(base, mounts={m: dict(b, stiffness_n_per_mm=list(rng.uniform(300, 6000, 3)),
                                       rotational_stiffness_n_mm_per_deg=list(
                                           rng.uniform(0, 2e4, 3)),
                                       location_mm=list(np.array(b["location_mm"])
                                                        + rng.uniform(-30, 30, 3)))
                               for m, b in base["mounts"].items()})
        pt = load_powertrain(d)
        np.testing.assert_allclose(fast_modes(pt).frequencies_hz, modes(pt).frequencies_hz,
                                   rtol=1e-9)
