"""Bushing tests and mount fits through the API: upload, bad data (422 naming file, row and
column, nothing stored), a ``mount_fit`` job run by ``run_job`` (the real core), the fit
report, and inserting the fitted model into a powertrain as a new version or a new design."""

from __future__ import annotations

import tomllib
from pathlib import Path

from sqlalchemy import func, select

from backend.db import session_scope
from backend.models import MountTest
from backend.services.jobs import run_job

TESTS = Path(__file__).resolve().parents[2] / "examples" / "mount-tests"


def _upload(client, *paths, name=None):
    files = [("files", (p.name, p.read_bytes(), "text/csv")) for p in paths]
    return client.post("/api/mount-tests", files=files, data={"name": name} if name else {})


def test_upload_fit_and_insert(client, settings, pf24):
    r = _upload(client, TESTS / "rubber-z.csv", name="front rubber z")
    assert r.status_code == 201, r.text
    mt = r.json()
    assert mt["points"] == 40 and mt["amplitudes_mm"] == [0.1, 0.3, 0.5, 1.0]
    assert len(mt["rows"]) == 40 and mt["files"][0]["source"] == "rubber-z.csv"
    assert client.get("/api/mount-tests").json()[0]["name"] == "front rubber z"

    r = client.post(f"/api/mount-tests/{mt['id']}/fits",
                    json={"axis": "z", "maxwell": 3, "slip": 2, "holdout_amplitude_mm": 0.3,
                          "mount": "A"})
    assert r.status_code == 202, r.text
    job = r.json()["job"]
    assert job["kind"] == "mount_fit" and job["status"] == "queued"
    run_job(settings, job["id"], worker_id="test-worker")
    j = client.get(f"/api/jobs/{job['id']}").json()
    assert j["status"] == "succeeded", j["error"]
    fit = client.get(f"/api/mount-fits/{job['id']}").json()
    assert fit["kind"] == "mount_fit"
    err = fit["fit"]["errors"]["overall"]
    assert abs(err["worst_stiffness_error_pct"]) < 2 and abs(err["worst_loss_angle_error_deg"]) < 1
    assert fit["fit"]["heldout_errors"]["overall"]["points"] == 10
    assert fit["figure"]["data"] and "loss angle" in fit["figure"]["layout"]["yaxis2"]["title"]["text"]
    assert "slip" in fit["tables"]["mounts"]["A"]["dynamic"]["z"]
    assert client.get("/api/mount-fits").json()[0]["id"] == job["id"]

    # a new version of the PF 2.4 design, mount B
    r = client.post(f"/api/mount-fits/{job['id']}/insert",
                    json={"powertrain_id": pf24["powertrain_id"], "mount": "B"})
    assert r.status_code == 201, r.text
    v2 = r.json()
    assert v2["version"] == 2 and v2["parent_id"] == pf24["powertrain_id"]
    assert "mounts.B.dynamic.z set" in v2["changes"]
    data = tomllib.loads(v2["toml"])
    assert len(data["mounts"]["B"]["dynamic"]["z"]["slip"]) == 2
    assert "dynamic" not in data["mounts"]["A"]
    # a new design
    r = client.post(f"/api/mount-fits/{job['id']}/insert",
                    json={"powertrain_id": pf24["powertrain_id"], "mode": "new",
                          "name": "PF 2.4 fitted A"})
    assert r.status_code == 201, r.text
    new = r.json()
    assert new["version"] == 1 and new["parent_id"] is None and new["name"] == "PF 2.4 fitted A"
    assert client.post(f"/api/mount-fits/{job['id']}/insert",
                       json={"powertrain_id": pf24["powertrain_id"], "mount": "Q"}
                       ).status_code == 422


def test_bad_test_data_is_refused_and_nothing_stored(client, settings, tmp_path):
    bad = tmp_path / "lab.csv"
    bad.write_text("frequency_hz, amplitude_mm, stiffness_n_per_mm, loss_angle_deg\n"
                   "1, 0.5, 500, 5\n2, 0.5, -510, 5\n")
    r = _upload(client, bad)
    assert r.status_code == 422
    assert "lab.csv: row 3, column stiffness_n_per_mm: -510 must be positive" in r.text
    with session_scope(settings) as s:
        assert s.scalar(select(func.count()).select_from(MountTest)) == 0
    assert not (settings.data_dir / "mount-tests").exists() or not any(
        (settings.data_dir / "mount-tests").rglob("*.csv"))


def test_fit_request_checked_before_queueing(client):
    r = _upload(client, TESTS / "hydro-z.csv")
    assert r.status_code == 201, r.text
    mt = r.json()
    r = client.post(f"/api/mount-tests/{mt['id']}/fits", json={"axis": "z", "preload_n": 99.0})
    assert r.status_code == 422 and "column preload_n: no rows at 99 N" in r.text
    r = client.post(f"/api/mount-tests/{mt['id']}/fits", json={"axis": "z", "maxwell": 9})
    assert r.status_code == 422
    r = client.post(f"/api/mount-tests/{mt['id']}/fits", json={"axis": "q"})
    assert r.status_code == 422
    assert client.post("/api/mount-tests/999/fits", json={}).status_code == 404
    assert client.get("/api/mount-fits/999").status_code == 404
