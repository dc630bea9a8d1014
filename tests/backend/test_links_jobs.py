"""Torque rods through the service: a full job with the torque-rod vehicle and powertrain
carries the rod's chassis point R in the stored drive and the rod's loads in the results, and
a shake job from that stored drive (drive_job_ids) shakes the rod again."""

from __future__ import annotations

from backend.services.jobs import run_job
from tests.backend.factories import PF24, synthetic_dac_files, upload_event

TOML = {"Content-Type": "application/toml"}


def _post(client, kind, path):
    r = client.post(f"/api/{kind}", content=path.read_text(), headers=TOML)
    assert r.status_code == 201, r.text
    return r.json()["id"]


def test_full_and_shake_jobs_with_a_torque_rod(client, settings):
    veh = _post(client, "vehicles", PF24 / "vehicle-torque-rod.toml")
    pt = _post(client, "powertrains", PF24 / "powertrain-torque-rod.toml")
    ev = upload_event(client, synthetic_dac_files(name="rod", duration_s=4.0, fs_hz=256.0))
    assert ev.status_code == 201, ev.text
    r = client.post("/api/jobs", json={"kind": "full", "event_ids": [ev.json()["id"]],
                                       "vehicle_id": veh, "powertrain_ids": [pt]})
    assert r.status_code == 202, r.text
    job = r.json()["jobs"][0]
    run_job(settings, job["id"], worker_id="test-worker")
    j = client.get(f"/api/jobs/{job['id']}").json()
    assert j["status"] == "succeeded", j["error"]
    groups = {g["group"]: [c["name"] for c in g["channels"]] for g in j["results"]}
    assert groups["drive"] == ["A_x", "A_y", "A_z", "B_x", "B_y", "B_z", "R_x", "R_y", "R_z"]
    assert {"F_R", "L_R", "F_A_z", "Fg_A_z"} <= set(groups["loads"])
    res = client.get(f"/api/jobs/{job['id']}/result").json()
    assert "R" in res["shaking"]["static_equilibrium"]["link_force_n"]
    # shake again from the stored drive file
    r = client.post("/api/jobs", json={"kind": "shake", "drive_job_ids": [job["id"]],
                                       "powertrain_ids": [pt]})
    assert r.status_code == 202, r.text
    job2 = r.json()["jobs"][0]
    run_job(settings, job2["id"], worker_id="test-worker")
    j2 = client.get(f"/api/jobs/{job2['id']}").json()
    assert j2["status"] == "succeeded", j2["error"]
    assert "F_R" in {c["name"] for g in j2["results"] if g["group"] == "loads"
                     for c in g["channels"]}


def test_full_job_refuses_a_rod_without_its_chassis_point(client, settings):
    veh = _post(client, "vehicles", PF24 / "vehicle.toml")          # no [locations.R]
    pt = _post(client, "powertrains", PF24 / "powertrain-torque-rod.toml")
    ev = upload_event(client, synthetic_dac_files(name="rod2", duration_s=5.0, fs_hz=256.0))
    r = client.post("/api/jobs", json={"kind": "full", "event_ids": [ev.json()["id"]],
                                       "vehicle_id": veh, "powertrain_ids": [pt]})
    assert r.status_code in (400, 422), r.text
    assert "locations.R" in r.text and "links.R.chassis_point" in r.text
