"""The integrators: convergence of ``accurate`` (ETDRK4) and ``rk4``, ``heun`` close to them,
chunking exact."""

from __future__ import annotations

import numpy as np
import pytest
from shaking_helpers import EX, random_drive, zero_drive

from vmast.config import load_powertrain
from vmast.shaking import build_model, shake, simulate
from vmast.shaking.model import state_from_pose, static_equilibrium
from vmast.shaking.simulate import _drive_frame, auto_etd_substeps, auto_substeps


def _max_change(a, b):
    """Largest |a − b| of each channel relative to the channel's AC RMS."""
    worst = {}
    for cs_a, cs_b in ((a.loads, b.loads), (a.motion, b.motion)):
        for k in cs_a.names:
            x, y = cs_a[k].data, cs_b[k].data
            ac = np.sqrt(np.mean((x - x.mean()) ** 2))
            if ac == 0.0:        # e.g. the torque of a bushing without rotational stiffness
                assert np.array_equal(x, y), k
                continue
            worst[k] = np.max(np.abs(x - y)) / ac
    return worst


@pytest.mark.parametrize("file, band", [("powertrain.toml", None),
                                        ("powertrain.toml", 30.0),
                                        ("powertrain-nonlinear.toml", None)])
def test_accurate_converges_halving_the_step_changes_outputs_below_1e4(file, band):
    pt = load_powertrain(EX / file)
    drive = random_drive(3.0, rms_mm=2.0, band_hz=band, seed=11)
    model = build_model(pt)
    for method in ("accurate", "rk4"):
        a = shake(drive, pt, method=method)
        n = a.summary["settings"]["substeps_per_sample"]
        if method == "accurate":
            assert a.summary["settings"]["integrator"].startswith("ETDRK4")
            assert n == auto_etd_substeps(model, drive.dt, _drive_frame(drive, model))
        else:
            assert n == auto_substeps(model, drive.dt)
        b = shake(drive, pt, method=method, substeps=2 * n)
        worst = _max_change(a, b)
        bad = {k: v for k, v in worst.items() if not v <= 1e-4}
        assert not bad, (method, bad)
    # and the check is sensitive: RK4 at two steps per sample is visibly worse
    c = shake(drive, pt, method="rk4", substeps=2)
    assert max(_max_change(c, b).values()) > 1e-4


def test_etd_integrates_the_linear_dynamics_exactly_at_any_step(pf24):
    """At a drive of 1 µm the mount system is linear to ~1e-9: ETDRK4 at one step per sample
    (|λ|h = 1.08 for the fastest, overdamped mode) equals RK4 at 64 steps to 1e-7 of the
    outputs' AC RMS; the nonlinear remainder is what the automatic step is for."""
    drive = random_drive(1.0, rms_mm=1e-3, band_hz=30.0, seed=11)
    ref = shake(drive, pf24, method="rk4", substeps=64)
    one = shake(drive, pf24, substeps=1)
    worst = _max_change(one, ref)
    assert max(worst.values()) < 1e-7, max(worst.items(), key=lambda kv: kv[1])
    # at 2 mm the remainder matters: one step is not 1e-7 any more, and the error falls as h⁴
    drive = random_drive(1.0, rms_mm=2.0, band_hz=30.0, seed=11)
    ref = shake(drive, pf24, method="rk4", substeps=64)
    e1 = max(_max_change(shake(drive, pf24, substeps=1), ref).values())
    e2 = max(_max_change(shake(drive, pf24, substeps=2), ref).values())
    assert e1 > 1e-6 and 10 < e1 / e2 < 24, (e1, e2)


def test_phi_functions_match_their_series():
    from math import factorial

    from vmast.shaking.etd import phi_functions
    rng = np.random.default_rng(3)
    X = rng.normal(size=(5, 5)) * 0.7 - 1.5 * np.eye(5)
    got = phi_functions(X, 4)
    for j in range(5):
        ser = sum(np.linalg.matrix_power(X, k) / factorial(k + j) for k in range(60))
        np.testing.assert_allclose(got[j], ser, rtol=1e-12, atol=1e-14)


def test_heun_close_to_accurate_on_a_realistic_drive(pf24):
    """The thesis's integrator is usable but not accurate near the bushing modes."""
    drive = random_drive(4.0, rms_mm=2.0, band_hz=30.0, seed=4)
    a = shake(drive, pf24)
    h = shake(drive, pf24, method="heun")
    assert h.summary["method"] == "heun" and h.summary["settings"]["substeps_per_sample"] == 1
    for cs_a, cs_h in ((a.loads, h.loads), (a.motion, h.motion)):
        for k in cs_a.names:
            x, y = cs_a[k].data, cs_h[k].data
            nrms = np.sqrt(np.mean((x - y) ** 2)) / np.sqrt(np.mean((x - x.mean()) ** 2))
            limit = 0.1 if k.startswith(("F_", "defl_", "roll", "pitch", "yaw")) else 0.4
            assert 1e-4 < nrms < limit, (k, nrms)


def test_chunked_time_loop_is_bitwise_identical(pf24):
    model = build_model(pf24)
    drive = random_drive(1.0, seed=8)
    eq = static_equilibrium(model)
    y0 = state_from_pose(model, eq.x, eq.rotvec)
    frame = model.frame0[None] + 1e-3 * drive.to_array().reshape(drive.n, 3, 3)
    for method in ("heun", "accurate", "rk4"):
        one = simulate(model, frame, y0, drive.dt, method=method, substeps=4)
        calls: list[float] = []

        def record(f, m, calls=calls):
            calls.append(f)
        many = simulate(model, frame, y0, drive.dt, method=method, substeps=4,
                        chunk_samples=37, progress=record)
        assert len(calls) > 10 and calls[-1] == 1.0
        assert np.array_equal(one.outputs, many.outputs)


def test_summary_contents(pf24):
    res = shake(zero_drive(0.5), pf24)
    s = res.summary
    assert s["method"] == "accurate" and s["initial_state"] == "static"
    assert s["settings"]["rotational_reference"] == "fixed"
    assert s["settings"]["frame_side_rotation_peak_deg"] is None   # no rotational bushings
    assert set(s["versions"]) >= {"vmast", "numpy", "scipy", "numba"}
    assert set(s["channels"]) == set(res.loads.names) | set(res.motion.names)
    assert s["channels"]["F_A_z"]["units"] == "N"
    eq = s["static_equilibrium"]
    assert eq["newton_iterations"] >= 1 and eq["residual"] < 1e-6
    np.testing.assert_allclose(eq["force_n"]["B"], [res.loads[f"F_B_{a}"].data[0]
                                                    for a in "xyz"], rtol=1e-9)
    import json
    json.dumps(s)  # JSON-able
    assert res.loads.names == [f"{p}_{m}_{a}" for p in ("F", "defl") for m in "ABC"
                               for a in "xyz"]
    assert res.motion.names[:9] == ["roll", "pitch", "yaw", "cm_a_x", "cm_a_y", "cm_a_z",
                                    "cm_alpha_x", "cm_alpha_y", "cm_alpha_z"]
    assert res.motion["cm_alpha_x"].units == "deg/s²" and res.motion["acc_C_z"].units == "mm/s²"


def test_progress_reports_monotonic_fractions(pf24):
    seen: list[tuple[float, str]] = []
    shake(random_drive(2.0), pf24, progress=lambda f, m: seen.append((f, m)))
    fr = [f for f, _ in seen]
    assert fr[0] == 0.0 and fr[-1] == 1.0 and fr == sorted(fr)
    assert any("integrating" in m for _, m in seen)


def test_etd_undeflected_start_on_curves_takes_the_rules_count():
    """From an undeflected start the settling sweeps the nonlinear example's curves far into
    their nonlinear range: `accurate` runs the rule's count there without a check — three
    times what a static start tries first (tests/shaking/test_step_check.py) — and stays well
    within 1e-4 of RK4 at 64 steps per sample."""
    pt = load_powertrain(EX / "powertrain-nonlinear.toml")
    drive = random_drive(2.0, rms_mm=2.0, seed=3)
    static = shake(drive, pt).summary["settings"]["step_check"]
    a = shake(drive, pt, init="undeflected")
    assert a.summary["settings"]["step_check"] is None
    assert a.summary["settings"]["substeps_per_sample"] // 3 == static["substeps_tried"]
    ref = shake(drive, pt, method="rk4", substeps=64, init="undeflected")
    worst = _max_change(a, ref)
    assert max(worst.values()) < 2e-5, max(worst.items(), key=lambda kv: kv[1])
