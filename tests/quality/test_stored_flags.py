"""Flags found before (e.g. stored at upload) stand in for a new check of the same samples:
:func:`vmast.quality.report_from_flags` gives :func:`check_channels`' report, and
``make_drive_file(..., known_quality=)`` the drive file of a fresh check."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from vmast.config import load_vehicle, params_for_preset
from vmast.drivefile import make_drive_file
from vmast.io import Channel
from vmast.quality import check_channel, check_channels, check_key, report_from_flags
from vmast.synthetic import make_event

PF24 = Path(__file__).resolve().parents[2] / "examples" / "pf24"


@pytest.mark.parametrize("qa", ["warn", "repair"])
def test_report_from_flags_equals_the_check(qa):
    se = make_event(duration_s=6.0, fs_hz=256.0, seed=2,
                    vehicle=load_vehicle(PF24 / "vehicle.toml"))
    vehicle = se.vehicle
    chans = []
    for c in se.event.channels:
        d = c.data.copy()
        if c.name == "2":
            d[300] += 20 * d.std()
        if c.name == "5":
            d[100:103] = np.nan
        chans.append(Channel(c.name, "g", c.dt, d))
    known = {c.name: json.loads(json.dumps([f.to_dict() for f in check_channel(c)]))
             for c in chans}
    assert report_from_flags(chans, known).to_dict() == check_channels(chans).to_dict()
    assert [f["kind"] for f in known["5"]] == ["non_finite"] and known["2"]
    # a size that to_dict() wrote as None (not finite) comes back as such
    odd = {**known, "2": [{**known["2"][0], "size": None}]}
    f2 = [f for f in report_from_flags(chans, odd).to_dict()["flags"] if f["channel"] == "2"]
    assert f2[0]["size"] is None
    good = [Channel(c.name, "g", c.dt, np.nan_to_num(c.data)) for c in chans]
    known = {c.name: [f.to_dict() for f in check_channel(c)] for c in good}
    p = params_for_preset("accurate", qa=qa)
    a = make_drive_file(good, vehicle, p, known_quality=known)
    b = make_drive_file(good, vehicle, p)
    assert a.report["quality"] == b.report["quality"] and a.report["quality"]["flags"]
    for x, y in zip(a.drive.channels, b.drive.channels, strict=True):
        np.testing.assert_array_equal(x.data, y.data)


def test_the_key_names_the_detectors_and_their_defaults():
    k = check_key()
    assert isinstance(k, str) and len(k) == 32 and check_key() == k
