"""The measured step of ``accurate`` (issue 16): half the rule's ETDRK4 steps are kept only
when halving them changes no output on the event's most active windows by more than
``ETD_CHECK_TOL`` of its AC RMS; the estimate is checked against the whole drive run again
at twice the steps."""

from __future__ import annotations

import importlib

import numpy as np
import pytest
from shaking_helpers import EX, NAMES, random_drive

from vmast.config import load_powertrain
from vmast.io import ChannelSet
from vmast.shaking import build_model, shake
from vmast.shaking.model import linearise, static_equilibrium
from vmast.shaking.simulate import ETD_CHECK_TOL, ETD_CHECK_WINDOWS, _drive_frame, auto_etd_substeps


def _max_change(a, b):
    """Largest |a − b| of any channel relative to that channel's AC RMS, and the channel."""
    worst, name = 0.0, None
    for cs_a, cs_b in ((a.loads, b.loads), (a.motion, b.motion)):
        for k in cs_a.names:
            x, y = cs_a[k].data, cs_b[k].data
            ac = np.sqrt(np.mean((x - x.mean()) ** 2))
            if ac > 0.0 and np.max(np.abs(x - y)) / ac > worst:
                worst, name = float(np.max(np.abs(x - y)) / ac), k
    return worst, name


def _quiet_with_a_burst(seconds=20.0, at=0.63, seed=1):
    """A 0.3 mm RMS road-like drive with one 6 mm bump 63 % of the way through."""
    d = random_drive(seconds, rms_mm=0.3, band_hz=30.0, seed=seed).to_array()
    i0 = int(d.shape[0] * at)
    d[i0:i0 + 200] += 6.0 * np.hanning(200)[:, None] * np.sign(np.arange(9) - 3.5)[None]
    return ChannelSet.from_array(d, NAMES, "mm", 1.0 / 512.0, name="burst"), i0 / 512.0


def test_on_a_short_drive_the_estimate_is_the_halving_change(pf24):
    """Windows that cover a 3 s drive: the check's estimate is the change that running the
    whole drive at twice the steps makes (the mount system forgets within milliseconds)."""
    drive = random_drive(3.0, rms_mm=2.0, band_hz=30.0, seed=11)
    res = shake(drive, pf24)
    c = res.summary["settings"]["step_check"]
    assert c["substeps_tried"] == 1 and c["checked_against"] == 2
    true, name = _max_change(shake(drive, pf24, substeps=1), shake(drive, pf24, substeps=2))
    assert 0.8 * true <= c["max_change_of_ac_rms"] <= 1.2 * true, (c, true, name)
    # 5e-5 of the AC RMS: within the convergence test's 1e-4, but not with ten times margin,
    # so the rule's two steps were run, exactly as without the check
    assert ETD_CHECK_TOL < true < 1e-4
    assert not c["kept"] and res.summary["settings"]["substeps_per_sample"] == 2
    ref = shake(drive, pf24, substeps=2)
    for cs, cr in ((res.loads, ref.loads), (res.motion, ref.motion)):
        for k in cs.names:
            assert np.array_equal(cs[k].data, cr[k].data), k


def test_a_long_quiet_drive_keeps_half_the_steps_and_the_check_finds_its_bump(pf24):
    drive, t_bump = _quiet_with_a_burst()
    res = shake(drive, pf24)
    s = res.summary["settings"]
    c = s["step_check"]
    assert c["kept"] and s["substeps_per_sample"] == 1 == c["substeps_tried"]
    # the eight most active windows, the largest deflection's and the drive's last (unless
    # they are among them)
    assert ETD_CHECK_WINDOWS <= c["windows"] <= ETD_CHECK_WINDOWS + 2
    assert 0.25 <= c["window_s"] <= 4.0
    # the whole drive again at twice the steps: the change the check estimated from its
    # eight windows (a fifth of the drive), which include the bump
    one = shake(drive, pf24, substeps=1)
    true, _ = _max_change(one, shake(drive, pf24, substeps=2))
    assert 0.7 * true <= c["max_change_of_ac_rms"] <= true * 1.05, (c, true)
    assert c["max_change_of_ac_rms"] <= ETD_CHECK_TOL and true <= 2 * ETD_CHECK_TOL
    # what was kept is the run at one step, bit for bit
    for cs, cr in ((res.loads, one.loads), (res.motion, one.motion)):
        for k in cs.names:
            assert np.array_equal(cs[k].data, cr[k].data), k


def test_the_check_looks_where_the_motion_is_roughest(pf24):
    """Without the bump the same drive's windows lie elsewhere; with it one of them covers
    the bump (a window is 20 decay times of the mount system, 0.36 s for PF 2.4)."""
    drive, t_bump = _quiet_with_a_burst()
    c = shake(drive, pf24).summary["settings"]["step_check"]
    starts = np.array(c["window_starts_s"])
    assert np.any((starts <= t_bump + 0.2) & (t_bump < starts + c["window_s"]))


@pytest.mark.parametrize("kw", [{"substeps": 2}, {"init": "undeflected"},
                                {"method": "rk4"}, {"method": "heun"}])
def test_no_check_where_the_step_is_given_or_not_etd(pf24, kw):
    drive, _ = _quiet_with_a_burst(4.0)
    assert shake(drive, pf24, **kw).summary["settings"]["step_check"] is None


def _rule(drive, pt):
    """The rule's ETDRK4 count as shake() finds it (linearised at the drive's first sample)."""
    model = build_model(pt)
    frame = _drive_frame(drive, model)
    eq = static_equilibrium(model, frame=frame[0])
    return auto_etd_substeps(model, drive.dt, frame, lin=linearise(model, eq, frame=frame[0]))


def test_stiffness_curves_try_a_third_of_the_rule_and_keep_it_on_a_quiet_drive():
    """Curve models are checked too: their rule's count is calibrated on harsh drives (and
    is what an undeflected start runs), a third of it is tried first; on the quiet drive
    with one bump the check keeps it, and what it kept is within the margin of a fine run."""
    pt = load_powertrain(EX / "powertrain-nonlinear.toml")
    drive, _ = _quiet_with_a_burst(4.0)
    res = shake(drive, pt)
    s = res.summary["settings"]
    c = s["step_check"]
    rule = _rule(drive, pt)
    assert c["substeps_tried"] == rule // 3 and c["checked_against"] == 2 * (rule // 3)
    assert c["kept"] and s["substeps_per_sample"] == rule // 3
    true, _ = _max_change(shake(drive, pt, substeps=rule // 3),
                          shake(drive, pt, substeps=2 * (rule // 3)))
    assert 0.7 * true <= c["max_change_of_ac_rms"] <= 1.05 * true, (c, true)
    err, name = _max_change(res, shake(drive, pt, substeps=48))
    assert err <= ETD_CHECK_TOL, (err, name)


@pytest.mark.parametrize("band, seed", [(30.0, 4), (60.0, 11), (60.0, 5)])
def test_stiffness_curves_on_harsh_drives_run_the_rule_and_converge(band, seed):
    """Harsh 2 mm drives like those of the rule's calibration: a third of the rule misses
    the margin, so the rule's count is run. Halving its step changes no output by more than
    a fifth of the convergence test's 1e-4, and it agrees with RK4 at 64 steps per sample as
    closely. (Before the check, curve models ran half of today's rule unchecked: halving
    changed the 60 Hz drive of seed 5 by 1.9e-4, beyond the convergence test; docs/shaking.md.)"""
    pt = load_powertrain(EX / "powertrain-nonlinear.toml")
    drive = random_drive(3.0, rms_mm=2.0, band_hz=band, seed=seed)
    res = shake(drive, pt)
    s = res.summary["settings"]
    c = s["step_check"]
    assert not c["kept"] and c["max_change_of_ac_rms"] > ETD_CHECK_TOL
    rule = _rule(drive, pt)
    assert c["substeps_tried"] == rule // 3 and c["checked_against"] == 2 * c["substeps_tried"]
    n = s["substeps_per_sample"]
    assert n == rule
    halved, name = _max_change(res, shake(drive, pt, substeps=2 * n))
    assert halved <= 2e-5, (halved, name)
    err, name = _max_change(res, shake(drive, pt, method="rk4", substeps=64))
    assert err <= 2e-5, (err, name)


def test_progress_stays_monotonic_with_the_check(pf24):
    seen = []
    drive = random_drive(3.0, rms_mm=2.0, band_hz=30.0, seed=11)   # checked and rejected
    shake(drive, pf24, progress=lambda f, m: seen.append((f, m)))
    fr = [f for f, _ in seen]
    assert fr == sorted(fr) and fr[-1] == 1.0
    assert any("again at 2 steps per sample" in m for _, m in seen)


def test_the_last_window_runs_on_to_the_drives_end(monkeypatch):
    """On short harsh drives the largest error of a step can be in the drive's last samples
    (the drive spline's end conditions). The last window is always checked and runs on to the
    end: trying half the rule on the 60 Hz drive of seed 5, the check's estimate is the
    change that the whole drive run at twice the steps makes (it saw a fifth of it when its
    windows stopped short of the end: 4.6e-6 against 2.1e-5)."""
    monkeypatch.setattr(importlib.import_module("vmast.shaking.simulate"),
                        "ETD_CHECK_DIVISOR_CURVES", 2)
    pt = load_powertrain(EX / "powertrain-nonlinear.toml")
    drive = random_drive(3.0, rms_mm=2.0, band_hz=60.0, seed=5)
    c = shake(drive, pt).summary["settings"]["step_check"]
    n = c["substeps_tried"]
    assert n == _rule(drive, pt) // 2
    assert c["window_starts_s"][-1] + 2 * c["window_s"] > drive.duration
    true, _ = _max_change(shake(drive, pt, substeps=n), shake(drive, pt, substeps=2 * n))
    assert 0.8 * true <= c["max_change_of_ac_rms"] <= 1.05 * true, (c, true)
