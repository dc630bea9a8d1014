"""The issue-15 input limits on the routers added after the first hardening: studies,
schedules, event checks (quality / mapping), mount tests and fits, housekeeping (usage and
deletion). Each input is a 422 naming the field, against SQLite and PostgreSQL, with
nothing stored: ids beyond 2**31 - 1 in paths, queries and bodies, bodies nested deeper
than 64 levels (JSON and TOML, also TOML carried in a JSON string), NaN / Infinity in
JSON, NUL characters in names."""

from __future__ import annotations

from pathlib import Path

import pytest

from tests.backend.factories import sine_dac_files, upload_event

BIG = [2**31, 2**63, 2**64 + 5]
TOML = {"Content-Type": "application/toml"}
JSON = {"Content-Type": "application/json"}
TESTS = Path(__file__).resolve().parents[2] / "examples" / "mount-tests"

STUDY = """\
name = "guards"
powertrain = "PF 2.4 basic"
[[variables]]
path = "mounts.A.stiffness_n_per_mm[2]"
min = 1000.0
max = 4000.0
[sampling]
method = "grid"
points = 2
[[objectives]]
kind = "frequency"
mode = 1
target_hz = 17.5
"""

SCHEDULE = """\
name = "duty"
equivalent_cycles = 2.0e6
[[events]]
event = "ev1"
repeats = 10.0
"""


def _detail(r) -> str:
    assert r.status_code == 422, (r.status_code, r.text)
    return r.json()["detail"]


def _deep(depth: int) -> str:
    return "[" * depth + "1" + "]" * depth


def _deep_toml(depth: int) -> str:
    return "deep = " + _deep(depth) + "\n"


# --- ids in paths -----------------------------------------------------------------------

PATH_ROUTES = [
    ("GET", "/api/studies/{big}", "study_id"),
    ("GET", "/api/studies/{big}/designs", "study_id"),
    ("GET", "/api/studies/{big}/best/1.toml", "study_id"),
    ("GET", "/api/studies/1/best/{big}.toml", "n"),
    ("POST", "/api/studies/{big}/cancel", "study_id"),
    ("GET", "/api/schedules/{big}", "setup_id"),
    ("PUT", "/api/schedules/{big}", "setup_id"),
    ("GET", "/api/events/{big}/quality", "event_id"),
    ("GET", "/api/events/{big}/mapping", "event_id"),
    ("POST", "/api/events/{big}/mapping", "event_id"),
    ("GET", "/api/mount-tests/{big}", "test_id"),
    ("POST", "/api/mount-tests/{big}/fits", "test_id"),
    ("GET", "/api/mount-fits/{big}", "job_id"),
    ("POST", "/api/mount-fits/{big}/insert", "job_id"),
    ("GET", "/api/jobs/{big}/usage", "job_id"),
    ("DELETE", "/api/jobs/{big}", "job_id"),
    ("GET", "/api/batches/{big}/usage", "batch_id"),
    ("DELETE", "/api/batches/{big}", "batch_id"),
    ("GET", "/api/events/{big}/usage", "event_id"),
]

_VALID_BODY = {
    "/api/events/{big}/mapping": {"vehicle_id": 1, "accelerometers": {}},
    "/api/mount-tests/{big}/fits": {},
    "/api/mount-fits/{big}/insert": {"powertrain_id": 1},
}


@pytest.mark.parametrize("big", BIG)
@pytest.mark.parametrize(("method", "path", "field"), PATH_ROUTES,
                         ids=[f"{m} {p}" for m, p, _ in PATH_ROUTES])
def test_huge_ids_in_paths(client, method, path, field, big):
    kw = {}
    if method == "PUT":
        kw = {"content": SCHEDULE, "headers": TOML}
    elif method == "POST" and path in _VALID_BODY:
        kw = {"json": _VALID_BODY[path]}
    d = _detail(client.request(method, path.format(big=big), **kw))
    assert field in d and str(big) in d, d


# --- ids in queries and bodies ----------------------------------------------------------

@pytest.mark.parametrize("big", BIG)
def test_huge_ids_in_queries(client, big):
    ev = upload_event(client, sine_dac_files(n=256, n_channels=3)).json()["id"]
    d = _detail(client.get(f"/api/events/{ev}/mapping?vehicle_id={big}"))
    assert "vehicle_id" in d and str(big) in d
    for q in ("parent_id", "derived_from"):
        d = _detail(client.post(f"/api/schedules?{q}={big}", content=SCHEDULE, headers=TOML))
        assert q in d and str(big) in d
    assert client.get("/api/schedules").json() == []


@pytest.mark.parametrize("big", BIG)
@pytest.mark.parametrize("field", ["powertrain_id", "vehicle_id", "params_id", "schedule_id",
                                   "events"])
def test_huge_ids_in_study_body(client, field, big):
    value = {"ev1": big} if field == "events" else big
    d = _detail(client.post("/api/studies", json={"study": STUDY, field: value}))
    assert field in d and str(big) in d, d
    assert client.get("/api/studies").json() == []


@pytest.mark.parametrize("big", BIG)
def test_huge_ids_in_mapping_and_mount_bodies(client, big):
    ev = upload_event(client, sine_dac_files(n=256, n_channels=3)).json()["id"]
    d = _detail(client.post(f"/api/events/{ev}/mapping",
                            json={"vehicle_id": big, "accelerometers": {}}))
    assert "vehicle_id" in d and str(big) in d
    d = _detail(client.post("/api/mount-fits/1/insert", json={"powertrain_id": big}))
    assert "powertrain_id" in d and str(big) in d


# --- nesting ----------------------------------------------------------------------------

DEPTHS = [500, 5000, 100_000]


@pytest.mark.parametrize("depth", DEPTHS)
def test_deeply_nested_study(client, depth):
    assert "nest" in _detail(client.post("/api/studies", content=STUDY + _deep_toml(depth),
                                         headers=TOML))
    body = '{"study": {"name": "x", "deep": ' + _deep(depth) + "}}"
    assert "nest" in _detail(client.post("/api/studies", content=body, headers=JSON))
    # TOML text inside a JSON string: the JSON is flat, the TOML is not
    for key in ("study", "schedule"):
        body = {"study": STUDY, key: (STUDY if key == "study" else SCHEDULE) + _deep_toml(depth)}
        assert "nest" in _detail(client.post("/api/studies", json=body))
    assert client.get("/api/studies").json() == []


@pytest.mark.parametrize("depth", DEPTHS)
def test_deeply_nested_schedule(client, depth):
    assert "nest" in _detail(client.post("/api/schedules", content=SCHEDULE + _deep_toml(depth),
                                         headers=TOML))
    body = '{"name": "x", "deep": ' + _deep(depth) + "}"
    assert "nest" in _detail(client.post("/api/schedules", content=body, headers=JSON))
    assert client.get("/api/schedules").json() == []


@pytest.mark.parametrize("depth", DEPTHS)
def test_deeply_nested_mapping_and_mount_bodies(client, depth):
    ev = upload_event(client, sine_dac_files(n=256, n_channels=3)).json()["id"]
    for path, body in (
            (f"/api/events/{ev}/mapping",
             '{"vehicle_id": 1, "accelerometers": {"a": ' + _deep(depth) + "}}"),
            ("/api/mount-tests/1/fits", '{"preload_n": ' + _deep(depth) + "}"),
            ("/api/mount-fits/1/insert", '{"powertrain_id": 1, "name": ' + _deep(depth) + "}")):
        d = _detail(client.post(path, content=body, headers=JSON))
        assert "nest" in d, (path, d)


# --- NaN / Infinity ---------------------------------------------------------------------

TOKENS = ["NaN", "Infinity", "-Infinity", "1e999"]


@pytest.mark.parametrize("token", TOKENS)
def test_non_finite_in_study_json(client, token):
    body = ('{"study": {"name": "x", "powertrain": "PF 2.4 basic", "variables": [{"path": '
            '"mounts.A.stiffness_n_per_mm[2]", "min": ' + token + ', "max": 4000.0}], '
            '"sampling": {"method": "grid", "points": 2}, "objectives": [{"kind": '
            '"frequency", "mode": 1, "target_hz": 17.5}]}}')
    d = _detail(client.post("/api/studies", content=body, headers=JSON))
    assert "finite" in d or "NaN" in d or "Infinity" in d, d
    assert client.get("/api/studies").json() == []


@pytest.mark.parametrize("token", TOKENS)
def test_non_finite_in_schedule_json(client, token):
    body = ('{"name": "x", "equivalent_cycles": 2e6, "events": [{"event": "ev1", '
            '"repeats": ' + token + "}]}")
    d = _detail(client.post("/api/schedules", content=body, headers=JSON))
    assert "finite" in d or "NaN" in d or "Infinity" in d or "repeats" in d, d
    assert client.get("/api/schedules").json() == []


@pytest.mark.parametrize("token", TOKENS)
@pytest.mark.parametrize("field", ["static_rate_n_per_mm", "holdout_amplitude_mm",
                                   "preload_n"])
def test_non_finite_in_fit_options(client, field, token):
    r = client.post("/api/mount-tests", files=[("files", ("rubber-z.csv", (
        TESTS / "rubber-z.csv").read_bytes(), "text/csv"))])
    assert r.status_code == 201, r.text
    tid = r.json()["id"]
    d = _detail(client.post(f"/api/mount-tests/{tid}/fits",
                            content=f'{{"{field}": {token}}}', headers=JSON))
    assert field in d and "finite" in d, d
    assert client.get("/api/mount-fits").json() == []


@pytest.mark.parametrize("token", TOKENS)
def test_non_finite_in_mapping(client, pf24, token):
    ev = upload_event(client, sine_dac_files(n=256, n_channels=3)).json()["id"]
    body = (f'{{"vehicle_id": {pf24["vehicle_id"]}, "accelerometers": {{"a": {{"channels": '
            f'["1", "2", "3"], "polarity": [1, {token}, 1]}}}}}}')
    d = _detail(client.post(f"/api/events/{ev}/mapping", content=body, headers=JSON))
    assert "polarity" in d, d
    assert len(client.get("/api/vehicles").json()) == 1


# --- NUL characters ---------------------------------------------------------------------

def test_nul_in_names(client, pf24):
    d = _detail(client.post("/api/schedules?name=a%00b", content=SCHEDULE, headers=TOML))
    assert "name" in d and "NUL" in d
    d = _detail(client.post("/api/schedules", content=SCHEDULE.replace(
        'name = "duty"', 'name = "du\\u0000ty"'), headers=TOML))
    assert "name" in d and "NUL" in d
    assert client.get("/api/schedules").json() == []

    d = _detail(client.post("/api/studies", content=STUDY.replace(
        'name = "guards"', 'name = "gu\\u0000ards"'), headers=TOML))
    assert "name" in d and "NUL" in d
    assert client.get("/api/studies").json() == []

    r = client.post("/api/mount-tests", files=[("files", ("rubber-z.csv", (
        TESTS / "rubber-z.csv").read_bytes(), "text/csv"))], data={"name": "front\x00z"})
    d = _detail(r)
    assert "name" in d and "NUL" in d
    assert client.get("/api/mount-tests").json() == []

    ev = upload_event(client, sine_dac_files(n=256, n_channels=3)).json()["id"]
    prop = client.get(f"/api/events/{ev}/mapping?vehicle_id={pf24['vehicle_id']}")
    assert prop.status_code == 200, prop.text
    d = _detail(client.post(f"/api/events/{ev}/mapping", json={
        "vehicle_id": pf24["vehicle_id"], "accelerometers": {}, "name": "v\x00two"}))
    assert "name" in d and "NUL" in d
    d = _detail(client.post("/api/mount-fits/1/insert", json={
        "powertrain_id": pf24["powertrain_id"], "name": "p\x00two"}))
    assert "name" in d and "NUL" in d
    d = _detail(client.post("/api/mount-fits/1/insert", json={
        "powertrain_id": pf24["powertrain_id"], "mount": "A\x00"}))
    assert "mount" in d and "NUL" in d
    assert len(client.get("/api/vehicles").json()) == 1
    assert len(client.get("/api/powertrains").json()) == 1


def test_nul_in_fit_mount_name(client):
    r = client.post("/api/mount-tests", files=[("files", ("rubber-z.csv", (
        TESTS / "rubber-z.csv").read_bytes(), "text/csv"))])
    tid = r.json()["id"]
    d = _detail(client.post(f"/api/mount-tests/{tid}/fits", json={"mount": "A\x00"}))
    assert "mount" in d and "NUL" in d
    assert client.get("/api/mount-fits").json() == []

