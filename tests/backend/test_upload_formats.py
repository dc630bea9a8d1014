"""Uploads (issue 15): MAT and CSV events are accepted (the core reads them); DAC files of
different events in one upload are refused naming the files, never merged."""

from __future__ import annotations

import numpy as np
import pytest

from tests.backend.factories import sine_dac_files, upload_event
from vmast.io.channel import Channel, ChannelSet


def _event(n: int = 1000, fs: float = 512.0) -> ChannelSet:
    t = np.arange(n) / fs
    return ChannelSet([Channel(name=str(k), units="g", dt=1 / fs, t0=0.0,
                               data=0.1 * k * np.sin(2 * np.pi * (k + 2) * t))
                       for k in range(1, 4)], name="lap")


@pytest.mark.parametrize("fmt", ["mat", "csv"])
def test_mat_and_csv_events_are_accepted(client, tmp_path, fmt):
    from vmast.io import read_timeseries, write_timeseries

    cs = _event()
    p = tmp_path / f"lap_cpg010.{fmt}"
    write_timeseries(p, cs)
    expect = read_timeseries(p)  # what the core reads from the file (CSV: printed digits)
    r = upload_event(client, [(p.name, p.read_bytes())])
    assert r.status_code == 201, r.text
    ev = r.json()
    assert ev["name"] == "lap_cpg010" and ev["kind"] == fmt
    assert [c["name"] for c in ev["channels"]] == [c.name for c in expect.channels]
    assert ev["samples"] == 1000 and ev["rate_hz"] == pytest.approx(512.0)
    for c in expect.channels:
        d = client.get(f"/api/events/{ev['id']}/channels/{c.name}").json()
        np.testing.assert_array_equal(d["y"], c.data)
        assert d["units"] == c.units


def test_a_broken_mat_file_names_the_file(client):
    r = upload_event(client, [("broken.mat", b"MATLAB 5.0 MAT-file" + b"\0" * 200)])
    assert r.status_code == 422
    assert "broken.mat" in r.json()["detail"]
    assert client.get("/api/events").json() == []


def test_a_whole_event_file_goes_alone(client, tmp_path):
    from vmast.io import write_timeseries

    p = tmp_path / "lap.mat"
    write_timeseries(p, _event())
    r = upload_event(client, [(p.name, p.read_bytes()), *sine_dac_files(n_channels=1)])
    assert r.status_code == 422
    assert "lap.mat" in r.json()["detail"] and "alone" in r.json()["detail"]


def test_files_of_different_events_are_refused(client):
    files = sine_dac_files(name="lap_a", n_channels=3) + sine_dac_files(name="lap_b",
                                                                        n_channels=2)
    r = upload_event(client, files)
    assert r.status_code == 422, r.text
    d = r.json()["detail"]
    assert "2 different events" in d
    for fn, _ in files:
        assert fn in d
    assert client.get("/api/events").json() == []
    # one event's files still go
    assert upload_event(client, files[:3]).status_code == 201


def test_refused_upload_leaves_no_files(client, settings):
    good = sine_dac_files(name="lap", n_channels=3)
    bad = [("lap_4.dac", good[0][1][:600])]  # truncated
    r = upload_event(client, good + bad)
    assert r.status_code == 422 and "lap_4.dac" in r.json()["detail"]
    left = [p for p in settings.events_dir.rglob("*") if p.is_file()]
    assert left == [], left
