"""Event status at upload, quality flags and the channel-mapping endpoints."""

from __future__ import annotations

import numpy as np

from tests.backend.factories import dac_bytes_of, upload_event
from vmast.io import Channel
from vmast.synthetic import make_event

TITLES = ["LHF acc x", "LHF acc y", "LHF acc z", "RHF acc x", "RHF acc y", "RHF acc z",
          "Subframe rear X", "Subframe rear Y", "Subframe rear Z"]


def titled_files(*, spike_at: int | None = None):
    """A synthetic event whose channel ids are the titles (``lap_LHF-acc-x.dac`` …)."""
    se = make_event(duration_s=8.0, seed=4)
    out = []
    for t, c in zip(TITLES, se.event.channels, strict=True):
        data = c.data.copy()
        if spike_at is not None and t == "RHF acc y":
            data[spike_at] += 15 * data.std()
        out.append((f"lap_{t.replace(' ', '-')}.dac", dac_bytes_of(Channel(t, "g", c.dt, data))))
    return out


def test_real_wheel_forces_are_not_accelerations(client, pf24, real_data_dir):
    paths = sorted(real_data_dir.glob("kerb_*.dac"))
    ev = upload_event(client, [(p.name, p.read_bytes()) for p in paths]).json()
    assert ev["status"] == "not accelerations"
    assert ev["reasons"] == ["6 channels in N (forces): not accelerations; a drive file needs 9 "
                             "acceleration channels in g, m/s² or mm/s²"]
    listed = next(e for e in client.get("/api/events").json() if e["id"] == ev["id"])
    assert listed["status"] == "not accelerations"


def test_map_titled_channels_to_a_new_vehicle_version(client, pf24):
    ev = upload_event(client, titled_files(spike_at=2000)).json()
    assert ev["status"] == "needs mapping", ev
    vid = pf24["vehicle_id"]
    prop = client.get(f"/api/events/{ev['id']}/mapping", params={"vehicle_id": vid}).json()
    assert prop["suggestion"]["basis"] == "titles" and prop["suggestion"]["missing"] == []
    assert prop["current"]["A"]["channels"] == ["1", "2", "3"] and prop["current_problems"]
    acc = {k: {"channels": v["channels"], "polarity": v["polarity"], "units": v["units"]}
           for k, v in prop["suggestion"]["accelerometers"].items()}
    bad = {**acc, "A": {**acc["A"], "channels": ["LHF-acc-x", "nope", "LHF-acc-z"]}}
    r = client.post(f"/api/events/{ev['id']}/mapping", json={"vehicle_id": vid,
                                                             "accelerometers": bad})
    assert r.status_code == 422 and "'nope' (A y)" in r.json()["detail"]
    r = client.post(f"/api/events/{ev['id']}/mapping",
                    json={"vehicle_id": vid, "accelerometers": acc, "name": "PF 2.4 lab map"})
    assert r.status_code == 201, r.text
    new = r.json()
    assert new["parent_id"] == vid and new["version"] == 2 and new["name"] == "PF 2.4 lab map"
    assert new["data"]["accelerometers"]["C"]["channels"] == ["Subframe-rear-X",
                                                              "Subframe-rear-Y",
                                                              "Subframe-rear-Z"]
    again = client.get(f"/api/events/{ev['id']}").json()
    assert again["status"] == "ready" and again["vehicle_ids"] == [new["id"]]
    # the spike on "RHF acc y" is flagged at its time
    q = client.get(f"/api/events/{ev['id']}/quality").json()
    assert q["counts"] == {"spike": 1}
    (f,) = q["flags"]
    assert f["channel"] == "RHF-acc-y" and f["start_s"] == 2000 / 512.0 and f["units"] == "g"
    # a drive-file job with the mapped vehicle is accepted
    r = client.post("/api/jobs", json={"kind": "drivefile", "event_ids": [ev["id"]],
                                       "vehicle_id": new["id"]})
    assert r.status_code == 202, r.text


def test_quality_of_a_clean_event_is_empty(client):
    se = make_event(duration_s=8.0, seed=5)
    files = [(f"clean_{c.name}.dac", dac_bytes_of(c)) for c in se.event.channels]
    ev = upload_event(client, files).json()
    q = client.get(f"/api/events/{ev['id']}/quality").json()
    assert q["flags"] == [] and np.isclose(q["duration_s"], 8.0)


def test_upload_errors_say_what_was_expected_first(client):
    cases = [("lap_1.bin", b"hello world, not a time history " * 40,
              "lap_1.bin: not a DAC, RPC III, MAT or CSV file (the upload takes DAC files"),
             ("notes.txt", b"hello world, not a time history " * 40,
              "notes.txt: not a CSV file: "),
             ("lap_a.dac", b"\x89PNG\r\n" + b"0" * 900,
              "lap_a.dac: not a DAC file: unknown DAC byte-order"),
             ("b.rsp", b"garbage" * 100, "b.rsp: not an RPC III file: the first header keyword")]
    for name, data, start in cases:
        r = upload_event(client, [(name, data)])
        detail = r.json()["detail"]
        assert r.status_code == 422 and detail.startswith(start), detail
        assert detail.count(name) == 1, detail
    assert client.get("/api/events").json() == []


def test_vehicle_configs_parse_each_stored_version_once(client, pf24, settings):
    """The stored vehicles are parsed once per process, not on every upload and event list;
    a row whose TOML changed (an unused version may be edited) is parsed again, and one
    that does not load is skipped every time."""
    from backend.db import session_factory
    from backend.models import Setup
    from backend.services.event_checks import vehicle_configs

    vid = pf24["vehicle_id"]
    with session_factory(settings)() as s:
        first = vehicle_configs(s)[vid][1]
        assert vehicle_configs(s)[vid][1] is first
        row = s.get(Setup, vid)
        row.toml = row.toml.replace(f'name = "{first.name}"', 'name = "PF 2.4 renamed"', 1)
        s.add(Setup(kind="vehicle", name="broken", toml="[oops", content_hash="0" * 64))
        s.commit()
        again = vehicle_configs(s)
        assert again[vid][1] is not first and again[vid][1].name == "PF 2.4 renamed"
        assert len(again) == 1 and vehicle_configs(s)[vid][1] is again[vid][1]
