"""Accuracy against synthetic events with known truth (issue 3 targets).

60 s at 512 Hz, noise, bias, tone and drift on, 0.05 mm flexibility. The metric is
:func:`vmast.synthetic.accuracy` (drive 2–50 Hz, angles 1–15 Hz band-passed RMS error).
The ``thesis`` figures are recorded in docs/drivefile.md; here they are only checked to
stay in the range the issue describes, so that a change that silently "fixes" the thesis
recipe (which must stay the thesis recipe) is noticed.
"""

from __future__ import annotations

import json

import numpy as np
import pytest

from vmast.config import params_for_preset
from vmast.drivefile import make_drive_file
from vmast.synthetic import accuracy, make_event
from vmast.synthetic.accuracy import TARGETS

CASES = {
    "1deg": dict(rotation_deg=1.0),
    "3deg": dict(rotation_deg=3.0),
    "1deg_dc": dict(rotation_deg=1.0, dc_coupled=True),
    "3deg_dc": dict(rotation_deg=3.0, dc_coupled=True),
    "1deg_gyro": dict(rotation_deg=1.0, gyro=True),
}


@pytest.fixture(scope="module", params=list(CASES))
def case(request):
    ev = make_event(duration_s=60.0, fs_hz=512.0, flex_mm=0.05, noise=True, seed=7,
                    **CASES[request.param])
    res = make_drive_file(ev.event, ev.vehicle, preset="accurate")
    return request.param, ev, res


def test_accurate_meets_targets(case) -> None:
    name, ev, res = case
    acc = accuracy(res.drive, res.arrays["euler"], ev)
    d, e = acc["drive"], acc["euler"]
    assert d["mean"] <= TARGETS["drive_mean"] == 0.01, (name, d)
    assert d["worst"] <= TARGETS["drive_worst"] == 0.02, (name, d)
    assert e["roll"] <= 0.01 and e["pitch"] <= 0.01 and e["yaw"] <= 0.03, (name, e)
    assert acc["distance_change_mm"]["max_result"] <= 1.0, (name, acc["distance_change_mm"])
    # the wording: any accelerometer-to-accelerometer distance (the report's figure)
    assert res.report["max_relative_displacement_mm"] <= 1.0, (name, res.report[
        "relative_displacement_mm"])
    assert acc["meets_targets"]["all"]
    # the report agrees: no warnings, gravity compensation and gyro use as the event says
    assert res.report["warnings"] == []
    assert res.report["gravity_compensation"] is ev.vehicle.input.dc_coupled
    assert res.report["gyro_used"] is (ev.vehicle.gyro is not None)
    assert res.report["max_euler_deg"]["roll"] == pytest.approx(
        float(np.max(np.abs(ev.truth_euler["roll"].data))), rel=0.02)


def test_thesis_recipe_error_as_documented(case) -> None:
    name, ev, _ = case
    if name == "1deg_gyro":
        pytest.skip("the thesis recipe has no gyro channels")
    res = make_drive_file(ev.event, ev.vehicle, preset="thesis")
    acc = accuracy(res.drive, res.arrays["euler"], ev)
    # issue 3: "about 9 %" in the drive and 12–16 % in the Euler angles
    assert 0.04 < acc["drive"]["mean"] < 0.15, acc["drive"]
    assert all(0.08 < acc["euler"][k] < 0.2 for k in ("roll", "pitch", "yaw")), acc["euler"]
    # ... while its Eq. 4.9 error looks excellent: why it is only a weak measure
    assert res.report["thesis_error"] < 0.1


def test_flexibility_recovered(case) -> None:
    """The flexibility is observable only outside the rigid-motion subspace.

    Of the 3N flexible components, the 6 that look like rigid motion are absorbed by the
    rigid fit (and carried correctly as rigid motion); the rest is what can be recovered:
    the estimate must match ``(I − M M⁺)`` applied to the true flexibility.
    """
    name, ev, res = case
    from vmast.drivefile.rigid import rigid_fit
    from vmast.synthetic import band_rms_error
    fit = rigid_fit(ev.motion.accel_r)
    proj = np.eye(9) - fit.matrix @ fit.pinv
    observable = ev.truth_flex.to_array() @ proj.T
    err = band_rms_error(res.arrays["flex"].to_array(ev.truth_flex.names), observable,
                         (10.0, 40.0), ev.event.fs)
    assert np.max(err) < 0.05, (name, err)


def test_report_is_json(case) -> None:
    _, ev, res = case
    text = json.dumps(res.report, allow_nan=False)
    back = json.loads(text)
    for key in ("thesis_error", "rigid_fit", "scale_factors", "max_euler_deg",
                "relative_displacement_mm", "max_relative_displacement_mm", "warnings",
                "params", "version", "inputs"):
        assert key in back
    assert set(back["rigid_fit"]) == {f"{a}_{x}" for a in "ABC" for x in "xyz"}
    assert back["params"]["preset"] == "accurate"
    assert all(len(i["sha256"]) == 64 for i in back["inputs"])


def test_centripetal_and_dc_rate_matter() -> None:
    """Switching off a correction of the accurate preset makes the 3° result worse."""
    ev = make_event(duration_s=30.0, rotation_deg=3.0, seed=3)
    base = accuracy(*_run(ev), ev)
    no_cent = accuracy(*_run(ev, centripetal_iterations=0), ev)
    assert no_cent["drive"]["mean"] > 2 * base["drive"]["mean"]
    # DC-coupled readings with the first sample zeroed (the thesis's "offset"): without
    # gravity compensation the tilt·g term is integrated as if it were translation
    dc = make_event(duration_s=30.0, rotation_deg=1.0, seed=3, dc_coupled=True)
    with_g = accuracy(*_run(dc, initial_processing="offset"), dc)
    no_g = accuracy(*_run(dc, initial_processing="offset", gravity_compensation="off"), dc)
    assert with_g["drive"]["mean"] < 0.01
    assert no_g["drive"]["mean"] > 5 * with_g["drive"]["mean"]


def _run(ev, **over):
    res = make_drive_file(ev.event, ev.vehicle, params_for_preset("accurate", **over))
    return res.drive, res.arrays["euler"]
