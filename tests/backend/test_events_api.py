"""Events: upload, list, channel data (full and envelope), delete, and every bad input."""

from __future__ import annotations

import threading

import numpy as np
import pytest

from tests.backend.factories import (
    dac_bytes_of,
    drive_rpc3_file,
    sine_dac_files,
    synthetic_dac_files,
    upload_event,
)
from vmast.io.channel import Channel


def test_upload_dac_event_and_read_it_back(client, settings):
    files = sine_dac_files(name="lap_cpg010", n=1000, fs_hz=500.0)
    r = upload_event(client, files)
    assert r.status_code == 201, r.text
    ev = r.json()
    assert ev["name"] == "lap_cpg010"
    assert [c["name"] for c in ev["channels"]] == [str(k) for k in range(1, 10)]
    assert ev["channels"][0]["samples"] == 1000
    assert ev["channels"][0]["rate"] == pytest.approx(500.0)
    assert ev["duration_s"] == pytest.approx(2.0)
    assert ev["channels"][2]["units"] == "g"
    assert ev["channels"][2]["source"] == "lap_cpg010_3.dac"

    assert [e["id"] for e in client.get("/api/events").json()] == [ev["id"]]
    one = client.get(f"/api/events/{ev['id']}").json()
    assert one["channels"] == ev["channels"]

    full = client.get(f"/api/events/{ev['id']}/channels/3").json()
    assert full["envelope"] is False and full["samples"] == 1000
    t = np.arange(1000) / 500.0
    expected = 0.3 * np.sin(2 * np.pi * 4 * t)
    np.testing.assert_allclose(full["y"], expected.astype(np.float32), rtol=0, atol=1e-7)
    np.testing.assert_allclose(full["t"], t, atol=1e-12)


def test_channel_envelope_keeps_peaks(client):
    n = 20_000
    y = np.zeros(n)
    y[12_345] = 7.0
    y[3_000] = -5.0
    files = [(f"spike_{k}.dac", dac_bytes_of(Channel(name=str(k), units="g", dt=1e-3, data=y)))
             for k in (1, 2)]
    ev = upload_event(client, files).json()
    env = client.get(f"/api/events/{ev['id']}/channels/1", params={"max_points": 200}).json()
    assert env["envelope"] is True
    assert len(env["y"]) <= 200
    assert max(env["y"]) == pytest.approx(7.0) and min(env["y"]) == pytest.approx(-5.0)
    assert env["t"][int(np.argmax(env["y"]))] == pytest.approx(12.345)
    assert env["stats"]["max"] == 7.0 and env["stats"]["min"] == -5.0
    assert env["stats"]["rms"] == pytest.approx(np.sqrt((49 + 25) / n))
    assert np.all(np.diff(env["t"]) > 0)
    # a zoom window at full resolution
    win = client.get(f"/api/events/{ev['id']}/channels/1",
                     params={"t_start": 12.3, "t_end": 12.4}).json()
    assert win["envelope"] is False
    assert win["t"][0] == pytest.approx(12.3) and win["t"][-1] == pytest.approx(12.4)
    assert max(win["y"]) == pytest.approx(7.0)


def test_upload_rpc3_event(client):
    fn, data = drive_rpc3_file(n=1024)
    r = upload_event(client, [(fn, data)], name="my drive")
    assert r.status_code == 201, r.text
    ev = r.json()
    assert ev["kind"] == "rpc3" and ev["name"] == "my drive"
    assert [c["name"] for c in ev["channels"]] == [f"{a}_{x}" for a in "ABC" for x in "xyz"]
    assert ev["channels"][0]["units"] == "mm"


def test_delete_event(client, settings):
    files = sine_dac_files(n=64)
    ev = upload_event(client, files).json()
    twin = upload_event(client, files[:3]).json()
    again = upload_event(client, files[:3]).json()  # the same samples: one shared container
    assert len(list(settings.events_dir.rglob("*.vcg"))) == 2
    assert client.delete(f"/api/events/{ev['id']}").status_code == 204
    stored = sorted(settings.events_dir.rglob("*.vcg"))
    assert len(stored) == 1  # the event's own container is gone, the shared one stays
    assert client.delete(f"/api/events/{twin['id']}").status_code == 204
    assert sorted(settings.events_dir.rglob("*.vcg")) == stored  # still used by `again`
    assert client.get(f"/api/events/{again['id']}/channels/1").status_code == 200
    assert client.delete(f"/api/events/{again['id']}").status_code == 204
    assert not list(settings.events_dir.rglob("*.vcg"))
    assert client.get(f"/api/events/{ev['id']}").status_code == 404
    assert client.delete(f"/api/events/{ev['id']}").status_code == 404
    assert client.get("/api/events").json() == []


def _assert_nothing_stored(client, settings):
    assert client.get("/api/events").json() == []
    assert not any(p.is_file() for p in settings.events_dir.rglob("*"))


def test_corrupt_dac_is_refused_naming_the_file(client, settings):
    files = sine_dac_files(name="ev", n=256)
    bad = bytearray(files[4][1])
    bad[130:132] = (77).to_bytes(2, "little")  # byte-order code: not a DAC file
    files[4] = ("ev_5.dac", bytes(bad))
    r = upload_event(client, files)
    assert r.status_code == 422
    assert "ev_5.dac" in r.json()["detail"]
    _assert_nothing_stored(client, settings)


def test_truncated_dac_is_refused(client, settings):
    files = sine_dac_files(name="ev", n=256)
    files[8] = ("ev_9.dac", files[8][1][:-100])
    r = upload_event(client, files)
    assert r.status_code == 422
    assert "ev_9.dac" in r.json()["detail"] and "truncated" in r.json()["detail"]
    _assert_nothing_stored(client, settings)


def test_empty_and_garbage_files_are_refused(client, settings):
    r = upload_event(client, [("ev_1.dac", b"")])
    assert r.status_code == 422 and "ev_1.dac" in r.json()["detail"]
    r = upload_event(client, [("ev_1.dac", b"hello world" * 10)])
    assert r.status_code == 422 and "ev_1.dac" in r.json()["detail"]
    _assert_nothing_stored(client, settings)


def test_mismatched_dac_files_are_refused(client, settings):
    a = sine_dac_files(name="ev", n_channels=3, n=512, fs_hz=512.0)
    b = sine_dac_files(name="ev", n_channels=4, n=512, fs_hz=256.0)[3:]  # ev_4 at 256 Hz
    r = upload_event(client, a + b)
    assert r.status_code == 422
    assert "ev_4.dac" in r.json()["detail"] and "256" in r.json()["detail"]
    c = sine_dac_files(name="ev", n_channels=4, n=500)[3:]  # ev_4 with 500 samples
    r = upload_event(client, a + c)
    assert r.status_code == 422
    assert "ev_4.dac" in r.json()["detail"] and "500" in r.json()["detail"]
    r = upload_event(client, a + [("ev_1.dac", a[0][1])])  # the same channel id twice
    assert r.status_code == 422 and "'1'" in r.json()["detail"]
    _assert_nothing_stored(client, settings)


def test_rpc3_with_other_files_and_zip_are_refused(client, settings):
    fn, data = drive_rpc3_file(n=256)
    r = upload_event(client, [(fn, data)] + sine_dac_files(n=256, n_channels=1))
    assert r.status_code == 422 and fn in r.json()["detail"]
    import io
    import zipfile

    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w") as z:
        for n, b in sine_dac_files(n=64, n_channels=2):
            z.writestr(n, b)
    r = upload_event(client, [("event.dac", buf.getvalue())])
    assert r.status_code == 422 and "archive" in r.json()["detail"]
    r = upload_event(client, [])
    assert r.status_code == 422
    _assert_nothing_stored(client, settings)


def test_path_traversal_names_are_sanitised(client, settings, tmp_path):
    files = sine_dac_files(name="ev", n=64, n_channels=2)
    evil = [("../../../../tmp/evil_1.dac", files[0][1]), ("..\\..\\evil_2.dac", files[1][1])]
    r = upload_event(client, evil)
    assert r.status_code == 201, r.text
    sources = [c["source"] for c in r.json()["channels"]]
    assert sources == ["evil_1.dac", "evil_2.dac"]
    assert not (tmp_path / "evil_1.dac").exists()
    stored = [p for p in settings.data_dir.rglob("*") if p.is_file()]
    assert all(settings.data_dir.resolve() in p.resolve().parents for p in stored)
    # stored under content hashes, never the client's name
    assert not any("evil" in p.name for p in stored)


def test_channel_errors(client):
    ev = upload_event(client, sine_dac_files(n=64, n_channels=2)).json()
    assert client.get(f"/api/events/{ev['id']}/channels/nope").status_code == 404
    assert client.get("/api/events/999/channels/1").status_code == 404
    r = client.get(f"/api/events/{ev['id']}/channels/1", params={"max_points": 1})
    assert r.status_code == 422 and "max_points" in r.json()["detail"]


def test_oversized_upload_is_refused_and_nothing_stored(make_client, make_settings):
    client = make_client(max_upload_mb=0.05)  # 52 kB
    settings = make_settings(max_upload_mb=0.05)
    files = sine_dac_files(n=2000, n_channels=9)  # 9 × 8.5 kB ≈ 77 kB
    r = upload_event(client, files)
    assert r.status_code == 413
    assert "upload limit" in r.json()["detail"]
    _assert_nothing_stored(client, settings)
    # streamed without Content-Length: refused while reading
    body = b"x" * 60_000

    def gen():
        for i in range(0, len(body), 4096):
            yield body[i:i + 4096]

    r = client.post("/api/events", content=gen(),
                    headers={"Content-Type": "multipart/form-data; boundary=zz"})
    assert r.status_code == 413
    # a small upload still works
    assert upload_event(client, sine_dac_files(n=100, n_channels=2)).status_code == 201


def test_concurrent_uploads(client):
    results: list[int] = []
    errors: list[BaseException] = []

    def worker(i: int) -> None:
        try:
            r = upload_event(client, synthetic_dac_files(name=f"ev{i}", duration_s=5.0,
                                                         fs_hz=256.0, seed=i))
            results.append(r.status_code)
        except BaseException as e:  # pragma: no cover - reported below
            errors.append(e)

    threads = [threading.Thread(target=worker, args=(i,)) for i in range(6)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert not errors and results == [201] * 6
    events = client.get("/api/events").json()
    assert sorted(e["name"] for e in events) == [f"ev{i}" for i in range(6)]
    assert all(len(e["channels"]) == 9 for e in events)


def test_badly_formed_upload_requests(client, settings):
    files = sine_dac_files(name="ev", n=64, n_channels=1)
    r = upload_event(client, [("accel.dac", files[0][1])])  # no <event>_<channel id>
    assert r.status_code == 422 and "accel.dac" in r.json()["detail"]
    r = client.post("/api/events", content=files[0][1],
                    headers={"Content-Type": "application/octet-stream"})
    assert r.status_code == 422 and "multipart/form-data" in r.json()["detail"]
    r = client.post("/api/events", files=[("files", files[0])], data={"path": "/etc/passwd"})
    assert r.status_code == 422 and "path" in r.json()["detail"]
    r = client.post("/api/events", files=[("upload", files[0])])
    assert r.status_code == 422
    r = client.post("/api/events", data={"files": "not a file"})
    assert r.status_code == 422 and "files" in r.json()["detail"]
    _assert_nothing_stored(client, settings)
