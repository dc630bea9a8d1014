"""Fitting synthetic bushing tests generated from known parameters (ground truth written here
from the equations, independently of the project's model code), with measurement noise."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from vmast.mounts.data import TestTable, parse_sine_test, sine_test_point, table_from_files
from vmast.mounts.fit import fit_mount

RUBBER = {"k": 400.0, "maxwell": [(300.0, 1.2), (150.0, 0.08)], "slip": [(400.0, 25.0),
                                                                        (200.0, 60.0)]}
HYDRO = {"k": 800.0, "maxwell": [(300.0, 1.2)], "slip": [], "hydro": (200.0, 30.0, 0.5)}


def truth(params, f, A):
    """K* [N/mm] of the sine test x = A sin ωt: linear branches + Jenkins describing functions."""
    w = 2 * np.pi * np.asarray(f, float)
    A = np.asarray(A, float)
    K = params["k"] + 0j * w
    for k, c in params["maxwell"]:
        tau = c / k
        K = K + k * 1j * w * tau / (1 + 1j * w * tau)
    for k, fj in params["slip"]:
        sliding = k * A > fj
        r = np.where(sliding, fj / (k * A), 1.0)
        beta = np.arccos(1 - 2 * r)
        Kj = np.where(sliding, k / np.pi * (beta - 0.5 * np.sin(2 * beta))
                      + 1j * 4 * fj / (np.pi * A) * (1 - r), k)
        K = K + Kj
    if params.get("hydro"):
        kh, mh, ch = params["hydro"]
        num = -mh * w**2 + 1j * w * ch * 1e3
        K = K + kh * num / (kh * 1e3 + num)
    return K


def synthetic_table(params, freqs, amps, *, noise=(0.005, 0.2), seed=1):
    rng = np.random.default_rng(seed)
    F, A = (g.ravel() for g in np.meshgrid(freqs, amps))
    K = truth(params, F, A)
    mag = np.abs(K) * (1 + noise[0] * rng.standard_normal(F.size))
    delta = np.degrees(np.angle(K)) + noise[1] * rng.standard_normal(F.size)
    return TestTable("synthetic.csv", F, A, mag, delta, None, np.arange(2, F.size + 2),
                     ("synthetic.csv",) * F.size)


FREQS = np.geomspace(1.0, 100.0, 10)


def test_fit_recovers_rubber_and_predicts_held_out_amplitude():
    table = synthetic_table(RUBBER, FREQS, [0.1, 0.3, 0.5, 1.0])
    res = fit_mount(table, n_maxwell=3, n_slip=2, holdout_amplitude_mm=0.3)
    assert res.report["fitted_points"] == 30
    fg = np.geomspace(1.0, 100.0, 400)
    for a in (0.1, 0.5, 1.0):                      # fitted amplitudes, everywhere in the band
        Kt, Km = truth(RUBBER, fg, a), res.model.harmonic_stiffness(fg, np.full_like(fg, a))
        assert np.max(np.abs(np.abs(Km) / np.abs(Kt) - 1)) < 0.02
        assert np.max(np.abs(np.degrees(np.angle(Km) - np.angle(Kt)))) < 0.5
    Kt, Km = truth(RUBBER, fg, 0.3), res.model.harmonic_stiffness(fg, np.full_like(fg, 0.3))
    assert np.max(np.abs(np.abs(Km) / np.abs(Kt) - 1)) < 0.05     # held out
    assert np.max(np.abs(np.degrees(np.angle(Km) - np.angle(Kt)))) < 2.0
    held = res.report["heldout_errors"]["overall"]
    assert held["points"] == 10 and abs(held["worst_stiffness_error_pct"]) < 5.0
    # the report's errors come from the virtual rig and include per-amplitude levels
    assert [p["amplitude_mm"] for p in res.report["errors"]["per_amplitude"]] == [0.1, 0.5, 1.0]
    assert all("sim_stiffness_n_per_mm" in r for r in res.report["rows"])
    for r in res.report["rows"]:
        assert r["loop_energy_n_mm"] == pytest.approx(r["harmonic_energy_n_mm"], rel=5e-3)


def test_fit_hydromount_loss_peak():
    table = synthetic_table(HYDRO, np.geomspace(1.0, 100.0, 12), [0.1, 0.5, 1.0])
    res = fit_mount(table, n_maxwell=2, hydro=True)
    assert res.model.hydro is not None
    fg = np.linspace(1.0, 100.0, 99001)
    dt = np.degrees(np.angle(truth(HYDRO, fg, 0.5)))
    dm = np.degrees(np.angle(res.model.complex_stiffness(fg)))
    assert abs(fg[np.argmax(dm)] - fg[np.argmax(dt)]) < 0.5
    assert abs(dm.max() - dt.max()) < 2.0
    assert np.max(np.abs(np.abs(res.model.complex_stiffness(fg)) / np.abs(truth(HYDRO, fg, 0.5))
                         - 1)) < 0.02


def test_fit_with_fixed_static_rate():
    params = {"k": 400.0, "maxwell": [(300.0, 1.2)], "slip": []}
    table = synthetic_table(params, FREQS, [0.5], noise=(0.0, 0.0))
    res = fit_mount(table, n_maxwell=1, static_rate_n_per_mm=400.0, simulate=False)
    assert res.model.static_rate_n_per_mm == 400.0
    (k, c), = res.model.maxwell
    assert k == pytest.approx(300.0, rel=1e-4) and c == pytest.approx(1.2, rel=1e-4)


def _sine_history(f, A, *, k=400.0, kmx=300.0, cmx=1.2, fs_per_cycle=200, cycles=12,
                  seed=0):
    """Force of a spring + Maxwell branch under x = A sin ωt, by solve_ivp (independent)."""
    w = 2 * np.pi * f
    t = np.arange(cycles * fs_per_cycle) / (fs_per_cycle * f)
    sol = solve_ivp(lambda s, F: kmx * A * w * np.cos(w * s) - F / (cmx / kmx), (0, t[-1]), [0.0],
                    t_eval=t, rtol=1e-10, atol=1e-10)
    x = A * np.sin(w * t)
    force = k * x + sol.y[0] + 150.0                         # 150 N preload
    rng = np.random.default_rng(seed)
    force += 0.002 * np.ptp(force) * rng.standard_normal(t.size)
    lines = ["time_s, displacement_mm, force_n"]
    lines += [f"{a:.8f}, {b:.8f}, {c:.6f}" for a, b, c in zip(t, x, force, strict=True)]
    return "\n".join(lines) + "\n"


def test_sine_test_first_harmonic():
    for f, A in ((2.0, 0.5), (37.0, 0.2)):
        pt = sine_test_point(parse_sine_test(_sine_history(f, A), source="p.csv"))
        w = 2 * math.pi * f
        tau = 1.2 / 300.0
        K = 400.0 + 300.0 * 1j * w * tau / (1 + 1j * w * tau)
        assert pt["frequency_hz"] == pytest.approx(f, rel=1e-5)
        assert pt["amplitude_mm"] == pytest.approx(A, rel=1e-4)
        assert pt["stiffness_n_per_mm"] == pytest.approx(abs(K), rel=2e-3)
        assert pt["loss_angle_deg"] == pytest.approx(math.degrees(np.angle(K)), abs=0.1)
        assert pt["preload_n"] == pytest.approx(150.0, abs=1.0)


def test_fit_from_sine_test_files():
    files = [(f"p{i}.csv", _sine_history(f, 0.5, seed=i).encode())
             for i, f in enumerate((1.0, 3.0, 10.0, 30.0, 80.0))]
    table = table_from_files(files)
    assert len(table) == 5 and table.row_sources[2] == "p2.csv"
    res = fit_mount(table, n_maxwell=1, simulate=False)
    (k, c), = res.model.maxwell
    assert k == pytest.approx(300.0, rel=0.02) and c == pytest.approx(1.2, rel=0.02)
