"""The quality flags found at upload stand in for the drive file's own check in every job on
the event (``backend.services.pipeline.stored_quality``): the same report, one check."""

from __future__ import annotations

import numpy as np

import vmast.quality
from backend.db import session_scope
from backend.models import Event
from backend.services.jobs import _inputs, load_event_channelset, run_job
from backend.services.pipeline import _drivefile, stored_quality
from tests.backend.factories import dac_bytes_of, pf24_texts, synthetic_event, upload_event
from vmast.config import load_vehicle
from vmast.drivefile import make_drive_file
from vmast.io import Channel


def _faulty_files():
    """The synthetic PF 2.4 event with two spikes and a drop-out on channels 2 and 7."""
    se = synthetic_event(duration_s=6.0, fs_hz=256.0, seed=2)
    out = []
    for c in se.event.channels:
        data = c.data.copy()
        if c.name == "2":
            data[300] += 20 * data.std()
            data[900] -= 20 * data.std()
        if c.name == "7":
            data[500:540] = data[500]
        out.append((f"faulty_{c.name}.dac", dac_bytes_of(Channel(c.name, "g", c.dt, data))))
    return out, se.vehicle


def test_upload_flags_stand_in_for_the_check_of_each_job(client, settings, pf24, monkeypatch):
    files, _ = _faulty_files()
    ev = upload_event(client, files).json()
    with session_scope(settings) as s:
        cs = load_event_channelset(settings, s, s.get(Event, ev["id"]))
    known = stored_quality(cs)
    assert known is not None and sorted(known) == sorted(c.name for c in cs.channels)
    assert sum(len(v) for v in known.values()) >= 2, known
    fresh = make_drive_file(cs, load_vehicle("pf24", text=pf24_texts()[0]))
    r = client.post("/api/jobs", json={"kind": "drivefile", "event_ids": [ev["id"]],
                                       "vehicle_id": pf24["vehicle_id"]})
    assert r.status_code == 202, r.text
    jid = r.json()["jobs"][0]["id"]
    # the job's drive file does not look for faults again ...
    def no_check(*a, **k):
        raise AssertionError("the drive file checked the event again")
    monkeypatch.setattr(vmast.quality, "check_channels", no_check)
    got = _drivefile(_inputs(settings, jid), lambda f, m: None)
    # ... and reports what a fresh check reports, flags, counts and settings alike
    assert got.report["quality"] == fresh.report["quality"]
    assert got.report["quality"]["counts"] == fresh.report["quality"]["counts"] != {}
    assert got.report["warnings"] == fresh.report["warnings"]
    for a, b in zip(got.drive.channels, fresh.drive.channels, strict=True):
        np.testing.assert_array_equal(a.data, b.data)
    run_job(settings, jid, worker_id="w")
    assert client.get(f"/api/jobs/{jid}").json()["status"] == "succeeded"


def test_flags_of_another_check_are_found_again(client, settings):
    files, _ = _faulty_files()
    ev = upload_event(client, files).json()
    with session_scope(settings) as s:
        cs = load_event_channelset(settings, s, s.get(Event, ev["id"]))
    assert stored_quality(cs) is not None
    # flags stored by another version of the detectors (or before keys existed): not used
    cs.channels[0].meta["quality_key"] = "another check"
    assert stored_quality(cs) is None
    del cs.channels[0].meta["quality_key"]
    assert stored_quality(cs) is None
