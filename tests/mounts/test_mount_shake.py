"""Shaking with dynamic mounts: the example loads and shakes with both integrators, the internal
states join the state vector, limits against the static model (a Maxwell branch with an
enormous τ is a parallel spring, with a tiny τ a dashpot), the relaxed static equilibrium,
step-halving convergence of ``accurate``, modal analysis at each mode's own frequency."""

from __future__ import annotations

import copy
import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "shaking"))
from shaking_helpers import PF24, random_drive, zero_drive  # noqa: E402

from vmast.config import load_powertrain  # noqa: E402
from vmast.mounts.modal import equivalent_powertrain  # noqa: E402
from vmast.shaking import modes, shake  # noqa: E402

EX = Path(__file__).resolve().parents[2] / "examples" / "pf24"
HYDRO = EX / "powertrain-hydro.toml"


def _rel_change(a, b, prefix=("F_", "defl_"), *, about_start=False):
    """Largest |a − b| per load channel relative to its AC RMS (``about_start``: of the
    changes from the first sample, for models whose static equilibria differ)."""
    worst = {}
    for k in a.loads.names:
        if not k.startswith(prefix):
            continue
        x, y = a.loads[k].data, b.loads[k].data
        if about_start:
            x, y = x - x[0], y - y[0]
        ac = np.sqrt(np.mean((x - x.mean()) ** 2))
        worst[k] = float(np.max(np.abs(x - y)) / ac)
    return worst


def _with_dynamic(gravity=None, **axes):
    d = copy.deepcopy(PF24)
    if gravity is not None:
        d["gravity_m_per_s2"] = gravity
    for m in d["mounts"]:
        d["mounts"][m].update(copy.deepcopy(axes))
    return load_powertrain(d)


def test_example_loads_and_shakes_with_both_integrators():
    pt = load_powertrain(HYDRO)
    drive = random_drive(2.0, rms_mm=1.0, band_hz=40.0, seed=3)
    for method in ("accurate", "heun"):
        r = shake(drive, pt, method=method)
        assert r.states.shape == (drive.n, 13 + 9)       # A, B: 1 + 2, C: 2 + 1 states
        assert r.summary["dynamic_mounts"] == {"A": {"z": "1 Maxwell, hydro (gap 0.05 mm)"},
                                               "B": {"z": "1 Maxwell, hydro (gap 0.05 mm)"},
                                               "C": {"z": "2 Maxwell, 1 slip"}}
        for c in r.loads.channels:
            assert np.all(np.isfinite(c.data))
        # slider force never beyond its limit
        assert np.max(np.abs(r.states[:, 13 + 6 + 2])) <= 40.0 + 1e-9


def test_relaxed_static_equilibrium_stays_at_rest():
    pt = load_powertrain(HYDRO)
    r = shake(zero_drive(1.0), pt)
    s = r.summary["static_equilibrium"]
    for m in "ABC":
        f = r.loads[f"F_{m}_z"].data
        assert np.ptp(f) < 1e-6 * max(1.0, abs(f[0]))
        assert f[0] == pytest.approx(s["force_n"][m][2], rel=1e-9, abs=1e-9)
    # Maxwell forces 0, slider unloaded, fluid at rest at the static deflection
    y = r.states[-1]
    assert np.allclose(y[[13, 16, 19, 20, 21]], 0.0, atol=1e-9)
    defl_A = s["deflection_mm"]["A"][2] * 1e-3
    assert y[14] == pytest.approx(defl_A, rel=1e-9) and abs(y[15]) < 1e-9


def _faded(drive):
    """The drive faded in and out (starts and ends at zero: no preload at the start)."""
    from vmast.io import ChannelSet

    arr = drive.to_array()
    fade = np.sin(np.pi * np.arange(arr.shape[0]) / (arr.shape[0] - 1)) ** 2
    return ChannelSet.from_array(arr * fade[:, None], drive.names, "mm", drive.dt, name="faded")


def test_long_relaxation_maxwell_branch_is_a_parallel_spring():
    """τ = 10⁶ s: a spring in parallel. Without gravity and from an undeflected start both
    models start relaxed at the same pose, so the histories must agree to round-off."""
    drive = _faded(random_drive(2.0, rms_mm=1.0, band_hz=30.0, seed=5))
    dyn = _with_dynamic(gravity=0.0, dynamic={"z": {"maxwell": [{"stiffness_n_per_mm": 500.0,
                                                     "damping_n_s_per_mm": 5e8}]}})
    d = copy.deepcopy(PF24)
    d["gravity_m_per_s2"] = 0.0
    for m in d["mounts"]:
        d["mounts"][m]["stiffness_n_per_mm"][2] += 500.0
    stiff = load_powertrain(d)
    # same sub-steps: the comparison is of the force law, not of the step
    a = shake(drive, stiff, substeps=16)
    b = shake(drive, dyn, substeps=16)
    worst = _rel_change(a, b)
    assert max(worst.values()) < 1e-6, worst


def test_short_relaxation_maxwell_branch_is_a_dashpot():
    """τ = 2 µs, far below the step: the exact update stays stable and gives the dashpot."""
    drive = _faded(random_drive(2.0, rms_mm=1.0, band_hz=30.0, seed=6))
    dyn = _with_dynamic(gravity=0.0, dynamic={"z": {"maxwell": [{"stiffness_n_per_mm": 1000.0,
                                                     "damping_n_s_per_mm": 2e-3}]}})
    d = copy.deepcopy(PF24)
    d["gravity_m_per_s2"] = 0.0
    for m in d["mounts"]:
        d["mounts"][m]["damping_n_s_per_mm"][2] += 2e-3
    damped = load_powertrain(d)
    a = shake(drive, damped, substeps=16)
    b = shake(drive, dyn, substeps=16)
    worst = _rel_change(a, b)
    assert max(worst.values()) < 1e-3, worst


@pytest.mark.slow
def test_accurate_converges_with_dynamic_mounts():
    pt = load_powertrain(HYDRO)
    drive = random_drive(3.0, rms_mm=1.0, band_hz=40.0, seed=11)
    a = shake(drive, pt)
    n = a.summary["settings"]["substeps_per_sample"]
    b = shake(drive, pt, substeps=2 * n)
    worst = _rel_change(a, b)
    assert max(worst.values()) <= 1e-4, worst


def test_modes_use_storage_stiffness_at_each_frequency():
    pt = load_powertrain(HYDRO)
    d = modes(pt).to_dict()
    ms = d["mount_stiffness"]
    assert "Re K*(ω)" in ms["method"] and "iterated" in ms["method"] and ms["converged"]
    static = modes(load_powertrain(EX / "powertrain-hydro.toml")).frequencies_hz
    assert len(static) == 6
    for j, f in enumerate(d["frequencies_hz"]):
        # a fixed point: the equivalent at f_j has its j-th mode at f_j
        fj = modes(equivalent_powertrain(pt, f)).frequencies_hz
        assert min(abs(fj - f)) < 1e-5 * f, (j, f, fj)
