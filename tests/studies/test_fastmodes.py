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


def test_dynamic_mounts_use_dynamic_modes():
    """A powertrain with dynamic mounts: the study's modes are vmast.mounts' iterated
    storage-stiffness modes (not the static rates')."""
    from vmast.mounts.modal import dynamic_modes
    from vmast.studies.fastmodes import study_modes

    pt = load_powertrain(EX / "powertrain-hydro.toml")
    got = study_modes(pt)
    np.testing.assert_array_equal(got.frequencies_hz, dynamic_modes(pt).frequencies_hz)
    from vmast.shaking.model import build_model, linearise

    static = modes(pt, linear=linearise(build_model(pt)))  # the static rates' modes
    assert np.max(np.abs(got.frequencies_hz - static.frequencies_hz)) > 0.01


def _geometry_cases() -> dict[str, dict]:
    base = tomllib.loads((EX / "powertrain.toml").read_text())
    inclined = {**base, "mounts": {**base["mounts"],
                                   "A": {**base["mounts"]["A"], "axes_deg": [0.0, 30.0, 0.0],
                                         "stiffness_n_per_mm": [600.0, 400.0, 1500.0]},
                                   "B": {**base["mounts"]["B"], "axes_deg": [20.0, -15.0, 10.0]}}}
    coupled = {**base, "mounts": {**base["mounts"], "B": {
        "location_mm": base["mounts"]["B"]["location_mm"], "axes_deg": [10.0, 0.0, -5.0],
        "stiffness_matrix_n_per_mm": [[700.0, 50.0, 0.0], [50.0, 450.0, 80.0],
                                      [0.0, 80.0, 1600.0]],
        "damping_matrix_n_s_per_mm": [[1.5, 0.2, 0.0], [0.2, 1.5, 0.3], [0.0, 0.3, 1.5]]}}}
    rod = {**base, "mounts": {k: v for k, v in base["mounts"].items() if k != "C"},
           "links": {"R": {"chassis_point": "R", "chassis_mm": [420.0, -60.0, 10.0],
                           "powertrain_mm": [250.0, -60.0, 30.0], "stiffness_n_per_mm": 800.0,
                           "damping_n_s_per_mm": 2.0}}}
    return {"inclined": inclined, "coupled": coupled, "torque rod": rod}


@pytest.mark.parametrize("case", ["inclined", "coupled", "torque rod"])
def test_fast_modes_mount_geometry(case):
    from vmast.studies.fastmodes import _supported

    pt = load_powertrain(_geometry_cases()[case])
    assert _supported(pt)  # evaluated by the fast path itself
    a, b = modes(pt), fast_modes(pt)
    np.testing.assert_allclose(b.frequencies_hz, a.frequencies_hz, rtol=1e-9)
    np.testing.assert_allclose(b.energy_percent, a.energy_percent, atol=1e-7)


def test_mount_angle_as_a_study_variable():
    from vmast.studies import StudyProblem, load_study, run_study

    d = _geometry_cases()["inclined"]
    spec = load_study("s", text="""
[[variables]]
path = "mounts.A.axes_deg[1]"
min = 0.0
max = 45.0
[sampling]
method = "grid"
points = 4
[[objectives]]
kind = "tra_angle"
""")
    res = run_study(StudyProblem(spec, d))
    for des in res.designs:
        pitch = des.values[0]
        cfg = dict(d, mounts={**d["mounts"], "A": {**d["mounts"]["A"],
                                                   "axes_deg": [0.0, pitch, 0.0]}})
        m = modes(load_powertrain(cfg))
        np.testing.assert_allclose(des.modal["frequencies_hz"], m.frequencies_hz, rtol=1e-9)
        assert des.objectives[0] == pytest.approx(float(m.tra_angle_deg[m.tra_closest_mode]),
                                                  abs=1e-6)
    f = [des.modal["frequencies_hz"][0] for des in res.designs]
    assert max(f) - min(f) > 0.1  # the angle matters
