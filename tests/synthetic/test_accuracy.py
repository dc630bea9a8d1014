"""The error metric against truth (the one definition shared with the drive-file tests)."""

from __future__ import annotations

import numpy as np
import pytest

from vmast.errors import InputError
from vmast.io import ChannelSet
from vmast.synthetic import accuracy, make_event


@pytest.fixture(scope="module")
def ev():
    return make_event(duration_s=20.0, seed=4, noise=False)


def _like(cs, data):
    return ChannelSet.from_array(data, cs.names, "mm", cs.dt)


def test_truth_scores_zero(ev):
    acc = accuracy(ev.truth_drive, ev.truth_euler, ev)
    assert acc["drive"]["mean"] == 0.0 and acc["drive"]["worst"] == 0.0
    assert acc["euler"]["roll"] == acc["euler"]["pitch"] == acc["euler"]["yaw"] == 0.0
    assert acc["meets_targets"]["all"]
    assert acc["distance_change_mm"]["max_result"] == acc["distance_change_mm"]["max_truth"]
    assert 0.0 < acc["distance_change_mm"]["max_truth"] < 0.2


def test_scaled_result_gives_the_scale_error(ev):
    # a result 3 % too large everywhere has a 3 % error on every channel
    d = ev.truth_drive.to_array()
    acc = accuracy(_like(ev.truth_drive, 1.03 * d), None, ev)
    for v in acc["drive"]["per_channel"].values():
        assert v == pytest.approx(0.03, rel=1e-9)
    assert acc["euler"] is None
    assert acc["meets_targets"]["drive_mean"] is False


def test_out_of_band_errors_do_not_count(ev):
    d = ev.truth_drive.to_array()
    t = np.arange(d.shape[0]) * ev.truth_drive.dt
    # an offset, a trend, a slow drift (0.05 Hz, 5 mm) and a 150 Hz ripple faded in and out
    # like the motion are outside 2–50 Hz (the odd edge extension keeps the slow errors out)
    w = np.clip(np.minimum(t, t[-1] - t) / 2.0, 0.0, 1.0)
    bad = (d + 3.0 + 0.1 * t[:, None] + 5.0 * np.sin(2 * np.pi * 0.05 * t + 1.0)[:, None]
           + 0.5 * (w * np.sin(2 * np.pi * 150 * t))[:, None])
    acc = accuracy(_like(ev.truth_drive, bad), None, ev)
    assert acc["drive"]["worst"] < 0.001
    # the same ripple at 10 Hz counts in full
    bad10 = d + 0.5 * np.sin(2 * np.pi * 10 * t)[:, None]
    acc10 = accuracy(_like(ev.truth_drive, bad10), None, ev)
    rms_t = np.sqrt(np.mean(band_like(ev, d) ** 2, axis=0))
    np.testing.assert_allclose(list(acc10["drive"]["per_channel"].values()),
                               0.5 / np.sqrt(2) / rms_t, rtol=0.02)


def band_like(ev, d):
    from vmast.synthetic.accuracy import _bandpass
    return _bandpass(d, (2.0, 50.0), ev.truth_drive.fs, 4, "band")


def test_distance_change_of_a_stretched_frame(ev):
    # move mount B 2 mm further from A along y: AB distance change ≈ +2 mm
    d = ev.truth_drive.to_array().copy()
    d[:, 4] += 2.0
    acc = accuracy(_like(ev.truth_drive, d), None, ev)
    assert acc["distance_change_mm"]["result"]["AB"] == pytest.approx(2.0, abs=0.1)
    assert acc["meets_targets"]["distance_change_mm"] is False


def test_euler_error(ev):
    e = ev.truth_euler.to_array()
    res = ChannelSet.from_array(e * [1.0, 0.99, 1.02], ev.truth_euler.names, "deg",
                                ev.truth_euler.dt)
    acc = accuracy(ev.truth_drive, res, ev)
    assert acc["euler"]["roll"] == 0.0
    assert acc["euler"]["pitch"] == pytest.approx(0.01, rel=1e-9)
    assert acc["euler"]["yaw"] == pytest.approx(0.02, rel=1e-9)
    assert acc["meets_targets"]["yaw"] and acc["meets_targets"]["roll"]


def test_zero_truth_channel_is_none():
    ev = make_event(duration_s=10.0, rotation_deg=(1.0, 1.0, 0.0), seed=1, noise=False)
    acc = accuracy(ev.truth_drive, ev.truth_euler, ev)
    assert acc["euler"]["yaw"] is None
    assert acc["meets_targets"]["yaw"] is False


def test_mismatched_result_is_refused(ev):
    with pytest.raises(InputError, match="C_z"):
        accuracy(ev.truth_drive.select(ev.truth_drive.names[:-1]), None, ev)
    short = ChannelSet.from_array(ev.truth_drive.to_array()[:100], ev.truth_drive.names, "mm",
                                  ev.truth_drive.dt)
    with pytest.raises(InputError, match="samples"):
        accuracy(short, None, ev)
    with pytest.raises(InputError, match="Nyquist"):
        accuracy(ev.truth_drive, None, ev, drive_band_hz=(2.0, 300.0))
