"""Inputs that gave 500 (issue 15): each is a 422 naming the field, against SQLite and
PostgreSQL, with nothing stored."""

from __future__ import annotations

import json

import pytest

from tests.backend.factories import sine_dac_files, upload_event

BIG = [2**31, 2**63, 2**64 + 5]


def _detail(r) -> str:
    assert r.status_code == 422, (r.status_code, r.text)
    return r.json()["detail"]


@pytest.fixture
def event_id(client):
    r = upload_event(client, sine_dac_files(n=256, n_channels=2))
    assert r.status_code == 201, r.text
    return r.json()["id"]


@pytest.mark.parametrize("field", ["t_start", "t_end"])
@pytest.mark.parametrize("value", ["nan", "NaN", "inf", "-inf"])
def test_non_finite_window(client, event_id, field, value):
    d = _detail(client.get(f"/api/events/{event_id}/channels/1?{field}={value}"))
    assert field in d and "finite" in d


@pytest.mark.parametrize("big", BIG)
def test_huge_ids_in_paths(client, big):
    for path, field in ((f"/api/jobs/{big}", "job_id"), (f"/api/events/{big}", "event_id"),
                        (f"/api/vehicles/{big}", "setup_id"),
                        (f"/api/jobs/{big}/result", "job_id"),
                        (f"/api/events/{big}/channels/1", "event_id")):
        d = _detail(client.get(path))
        assert field in d and str(big) in d, (path, d)
    assert "job_id" in _detail(client.post(f"/api/jobs/{big}/cancel"))
    assert "event_id" in _detail(client.delete(f"/api/events/{big}"))


@pytest.mark.parametrize("big", BIG)
def test_huge_ids_in_queries_and_bodies(client, pf24, big):
    assert "batch_id" in _detail(client.get(f"/api/jobs?batch_id={big}"))
    assert "job_ids" in _detail(client.get(f"/api/compare?job_ids=1,{big}"))
    assert "parent_id" in _detail(client.post(f"/api/vehicles?parent_id={big}",
                                              content="x", headers={"Content-Type":
                                                                    "application/toml"}))
    for body, field in (({"event_ids": [big], "vehicle_id": pf24["vehicle_id"],
                          "powertrain_ids": [pf24["powertrain_id"]]}, "event_ids"),
                        ({"event_ids": [1], "vehicle_id": big,
                          "powertrain_ids": [pf24["powertrain_id"]]}, "vehicle_id"),
                        ({"kind": "shake", "drive_job_ids": [big],
                          "powertrain_ids": [pf24["powertrain_id"]]}, "drive_job_ids")):
        assert field in _detail(client.post("/api/jobs", json=body))
    assert client.get("/api/jobs").json() == []


def _nested_json(depth: int) -> str:
    return '{"name": "x", "deep": ' + "[" * depth + "1" + "]" * depth + "}"


@pytest.mark.parametrize("depth", [500, 5000, 100_000])
def test_deeply_nested_json_setup(client, depth):
    d = _detail(client.post("/api/vehicles", content=_nested_json(depth),
                            headers={"Content-Type": "application/json"}))
    assert "nest" in d
    assert client.get("/api/vehicles").json() == []


@pytest.mark.parametrize("depth", [500, 5000])
def test_deeply_nested_toml_setup(client, depth):
    toml = 'name = "x"\ndeep = ' + "[" * depth + "1" + "]" * depth + "\n"
    d = _detail(client.post("/api/vehicles", content=toml,
                            headers={"Content-Type": "application/toml"}))
    assert "nest" in d
    toml = 'name = "x"\ndeep = ' + "{a = " * depth + "1" + "}" * depth + "\n"
    assert "nest" in _detail(client.post("/api/vehicles", content=toml,
                                         headers={"Content-Type": "application/toml"}))


@pytest.mark.parametrize("depth", [500, 5000])
def test_deeply_nested_job_body(client, depth):
    body = '{"options": {"measured_loads": ' + "[" * depth + "]" * depth + "}}"
    d = _detail(client.post("/api/jobs", content=body,
                            headers={"Content-Type": "application/json"}))
    assert "nest" in d or "measured_loads" in d


@pytest.mark.parametrize("token", ["NaN", "Infinity", "-Infinity", "1e999"])
@pytest.mark.parametrize("key", ["k", "ref", "gate"])
def test_non_finite_job_options(client, pf24, event_id, token, key):
    body = (f'{{"event_ids": [{event_id}], "vehicle_id": {pf24["vehicle_id"]}, '
            f'"powertrain_ids": [{pf24["powertrain_id"]}], '
            f'"options": {{"fatigue": {{"{key}": {token}}}}}}}')
    d = _detail(client.post("/api/jobs", content=body,
                            headers={"Content-Type": "application/json"}))
    assert f"options.fatigue.{key}" in d and "finite" in d
    assert client.get("/api/jobs").json() == []


@pytest.mark.parametrize("value", ["inf", "nan", "Infinity"])
def test_compare_k_infinity(client, value):
    d = _detail(client.get(f"/api/compare?job_ids=1&k={value}"))
    assert "k" in d and "finite" in d


def test_nan_in_json_setup_body(client, pf24):
    data = client.get(f"/api/vehicles/{pf24['vehicle_id']}").json()["data"]
    raw = json.dumps(data)
    # some number of the vehicle replaced by NaN (JSON has no NaN; Python's parser allows it)
    import re

    raw_nan = re.sub(r'("mass_kg"\s*:\s*)[-0-9.eE+]+', r"\1NaN", raw, count=1)
    if raw_nan == raw:
        raw_nan = raw[:-1] + ', "bad": NaN}'
    d = _detail(client.post("/api/vehicles", content=raw_nan,
                            headers={"Content-Type": "application/json"}))
    assert "NaN" in d
    assert len(client.get("/api/vehicles").json()) == 1


def test_nul_in_names(client, pf24):
    r = upload_event(client, sine_dac_files(n=64, n_channels=1), name="lap\x00one")
    assert "name" in _detail(r) and "NUL" in _detail(r)
    assert client.get("/api/events").json() == []
    from tests.backend.factories import pf24_texts

    vt, _ = pf24_texts()
    h = {"Content-Type": "application/toml"}
    assert "name" in _detail(client.post("/api/vehicles?name=a%00b", content=vt, headers=h))
    import re

    vt_nul = re.sub(r'^name\s*=\s*".*"$', 'name = "pf\\\\u0000x"', vt, count=1, flags=re.M)
    if vt_nul == vt:
        vt_nul = 'name = "pf\\u0000x"\n' + vt
    vt_nul = vt_nul.replace("\\\\u0000", "\\u0000")
    d = _detail(client.post("/api/vehicles", content=vt_nul, headers=h))
    assert "name" in d and "NUL" in d
    assert len(client.get("/api/vehicles").json()) == 1


def test_nul_in_channel_titles_of_an_upload(client):
    """A DAC file whose title holds NUL: stored without it (PostgreSQL refuses NUL)."""
    import numpy as np

    from vmast.io.channel import Channel
    from vmast.io.dac import dac_bytes

    c = Channel(name="bad\x00title", units="g", dt=1 / 512, data=np.sin(np.arange(64.0)))
    r = upload_event(client, [("nul_1.dac", dac_bytes(c))])
    assert r.status_code == 201, r.text
    assert "\\u0000" not in json.dumps(r.json())
    assert r.json()["channels"][0]["title"].startswith("bad")


def test_duplicate_ids_and_batch_limit(make_client):
    from tests.backend.factories import pf24_texts

    client = make_client(max_batch_jobs=3)
    vt, pt = pf24_texts()
    h = {"Content-Type": "application/toml"}
    v = client.post("/api/vehicles", content=vt, headers=h).json()["id"]
    p = [client.post("/api/powertrains", content=pt, headers=h).json()["id"] for _ in range(2)]
    ev = upload_event(client, sine_dac_files(n=256)).json()["id"]
    body = {"event_ids": [ev] * 10_000, "vehicle_id": v, "powertrain_ids": [p[0]]}
    d = _detail(client.post("/api/jobs", json=body))
    assert "event_ids" in d and str(ev) in d and "more than once" in d
    d = _detail(client.post("/api/jobs", json={"event_ids": [ev], "vehicle_id": v,
                                               "powertrain_ids": [p[0], p[1], p[0]]}))
    assert "powertrain_ids" in d and str(p[0]) in d
    ev2 = upload_event(client, sine_dac_files(n=256, name="b")).json()["id"]
    d = _detail(client.post("/api/jobs", json={"event_ids": [ev, ev2], "vehicle_id": v,
                                               "powertrain_ids": p}))
    assert "4 jobs" in d and "VMAST_MAX_BATCH_JOBS" in d
    assert client.get("/api/jobs").json() == []


@pytest.mark.parametrize("token", ["1e999", "-1e999", "1E400"])
def test_overflowing_number_in_json_setup_body(client, pf24, token):
    """A JSON number beyond float64 reads as ±inf in Python: refused like Infinity, by name."""
    data = client.get(f"/api/vehicles/{pf24['vehicle_id']}").json()["data"]
    import re

    raw = re.sub(r'("reference_point_mm"\s*:\s*\[)[-0-9.eE+]+', r"\g<1>" + token,
                 json.dumps(data), count=1)
    assert token in raw
    d = _detail(client.post("/api/vehicles", content=raw,
                            headers={"Content-Type": "application/json"}))
    assert token in d and "finite" in d, d
    assert len(client.get("/api/vehicles").json()) == 1


def test_loads_strict_json_keeps_finite_numbers():
    from backend.validation import loads_strict_json

    assert loads_strict_json('{"a": 1.5e308, "b": -2.5, "c": 3}', "body") == \
        {"a": 1.5e308, "b": -2.5, "c": 3}
