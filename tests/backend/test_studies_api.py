"""Design studies through the API: stage 1 in the runner thread, stage 2 as ordinary jobs of
one batch (run here by an in-process worker loop calling the real run_job), drive files
reused, errors naming the key, cancel."""

from __future__ import annotations

import threading
import time
import tomllib

import pytest

from backend.services.jobs import run_job
from tests.backend.factories import PF24, synthetic_dac_files, upload_event
from vmast.config import load_powertrain
from vmast.studies import StudyProblem, load_study, run_study

STUDY = """
name = "api two rates"
powertrain = "PF 2.4 basic"
seed = 4
[[variables]]
path = "mounts.A.stiffness_n_per_mm[2]"
min = 1000.0
max = 4000.0
[[variables]]
path = "mounts.B.stiffness_n_per_mm[2]"
min = 1000.0
max = 4000.0
[sampling]
method = "grid"
points = 5
[[objectives]]
kind = "frequency"
mode = 1
target_hz = 17.5
"""

TOML = {"Content-Type": "application/toml"}


def wait_study(client, sid: int, timeout: float = 120.0) -> dict:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        st = client.get(f"/api/studies/{sid}").json()
        if st["status"] in ("succeeded", "failed", "cancelled"):
            return st
        time.sleep(0.1)
    raise AssertionError(f"study {sid} not finished: {st}")


class Worker:
    """Runs queued jobs with the real run_job until stopped (an embedded worker)."""

    def __init__(self, settings) -> None:
        self.settings = settings
        self.stop = threading.Event()
        self.t = threading.Thread(target=self.loop, daemon=True)
        self.t.start()

    def loop(self) -> None:
        from sqlalchemy import select

        from backend.db import session_factory
        from backend.models import Job

        while not self.stop.is_set():
            with session_factory(self.settings)() as s:
                ids = list(s.scalars(select(Job.id).where(Job.status == "queued")
                                     .order_by(Job.id)))
            for jid in ids:
                run_job(self.settings, jid, worker_id="test-worker")
            time.sleep(0.05)

    def close(self) -> None:
        self.stop.set()
        self.t.join(timeout=60)


def test_modal_study_toml_equals_core(client, pf24):
    r = client.post("/api/studies", content=STUDY, headers=TOML)
    assert r.status_code == 202, r.text
    sid = r.json()["id"]
    st = wait_study(client, sid)
    assert st["status"] == "succeeded", st
    assert st["progress"] == 1.0 and st["summary"]["designs"] == 25
    doc = client.get(f"/api/studies/{sid}/designs").json()
    # the same study in-process (as vmast study runs it) gives the same designs and best
    base = tomllib.loads((PF24 / "powertrain.toml").read_text())
    local = run_study(StudyProblem(load_study("s", text=STUDY), base)).to_dict()
    assert doc["designs"] == local["designs"] and doc["best"] == local["best"]
    best = client.get(f"/api/studies/{sid}/best/1.toml")
    assert best.status_code == 200
    pt = load_powertrain("best", text=best.text)
    d = doc["designs"][doc["best"][0]]
    assert pt.mounts["A"].stiffness_n_per_mm[2] == d["variables"]["mounts.A.stiffness_n_per_mm[2]"]
    assert client.get(f"/api/studies/{sid}/best/2.toml").status_code == 404
    # the best design is a powertrain setup
    sid_pt = doc["service"]["best_setups"][0]["powertrain_id"]
    assert client.get(f"/api/powertrains/{sid_pt}").status_code == 200
    assert any(x["id"] == sid for x in client.get("/api/studies").json())
    assert client.post(f"/api/studies/{sid}/cancel").status_code == 409


@pytest.mark.parametrize("edit,needle", [
    (("mounts.A.stiffness", "mounts.Q.stiffness"), "variables[0].path"),
    (("min = 1000.0", "min = 5000.0"), "variables[0].max = 4000.0"),
    (('kind = "frequency"', 'kind = "stiffness"'), "objectives[0].kind = 'stiffness'"),
    (('"PF 2.4 basic"', '"no such"'), "powertrain = 'no such'"),
])
def test_bad_studies_are_refused(client, pf24, edit, needle):
    r = client.post("/api/studies", content=STUDY.replace(*edit), headers=TOML)
    assert r.status_code == 422, r.text
    assert needle in r.json()["detail"]
    assert client.get("/api/studies").json() == []  # nothing stored


def test_del_study_without_schedule_is_refused(client, pf24):
    text = STUDY + '[[objectives]]\nkind = "del"\nchannel = "F_A_z"\n'
    r = client.post("/api/studies", content=text, headers=TOML)
    assert r.status_code == 422
    assert 'objectives[1].kind = "del" needs a schedule' in r.json()["detail"]


def _del_request(pf24, events: dict[str, int], points: int = 3) -> dict:
    return {"study": STUDY.replace("points = 5", f"points = {points}").replace(
                'method = "grid"', 'method = "grid"') + '[[objectives]]\nkind = "del"\n'
            'channel = "F_A_z"\n[fatigue]\nk = 5.0\nref = 100.0\n',
            "vehicle_id": pf24["vehicle_id"],
            "schedule": {"name": "two events", "events": [
                {"event": "ride", "repeats": 100.0}, {"event": "kerb", "repeats": 5.0}]},
            "events": events}


def test_del_study_runs_stage2_as_jobs_of_one_batch(client, pf24, settings):
    ids = {}
    for i, name in enumerate(("ride", "kerb")):
        r = upload_event(client, synthetic_dac_files(name=name, seed=20 + i), name=name)
        assert r.status_code == 201, r.text
        ids[name] = r.json()["id"]
    worker = Worker(settings)
    try:
        r = client.post("/api/studies", json=_del_request(pf24, {}, points=2))
        assert r.status_code == 202, r.text
        st = wait_study(client, r.json()["id"], timeout=300)
        assert st["status"] == "succeeded", st
        doc = client.get(f"/api/studies/{st['id']}/designs").json()
        jobs = client.get("/api/jobs", params={"batch_id": st["batch_id"]}).json()
        kinds = sorted(j["kind"] for j in jobs)
        # 2 drive files (one per event) + (4 designs + baseline) x 2 events shake jobs
        assert kinds == ["drivefile"] * 2 + ["shake"] * 10
        assert all(j["status"] == "succeeded" for j in jobs)
        # the stage-2 shake jobs keep the loads only (options.outputs = "loads")
        for j in jobs:
            if j["kind"] == "shake":
                assert {r["group"] for r in j["results"]} == {"loads"}
                assert j["options"]["outputs"] == "loads"
        drive_ids = {j["event_id"]: j["id"] for j in jobs if j["kind"] == "drivefile"}
        for d in doc["designs"]:
            assert len(d["jobs"]) == 2 and d["feasible"]
            assert d["objectives"][1] == d["del"]["F_A_z"]["del"] > 0
            for jid in d["jobs"]:
                j = next(x for x in jobs if x["id"] == jid)
                assert j["source_job_id"] == drive_ids[j["event_id"]]
        same = next(d for d in doc["designs"]
                    if d["variables"]["mounts.A.stiffness_n_per_mm[2]"] == 1000.0
                    and d["variables"]["mounts.B.stiffness_n_per_mm[2]"] == 1000.0)
        assert doc["baseline"]["del"]["F_A_z"]["del"] != same["del"]["F_A_z"]["del"]
        # a second study on the same events and vehicle reuses the drive files (and takes
        # its schedule from a stored schedule setup)
        req2 = _del_request(pf24, ids, points=2)
        sch = client.post("/api/schedules", json=req2.pop("schedule"))
        assert sch.status_code == 201, sch.text
        req2["schedule_id"] = sch.json()["id"]
        r = client.post("/api/studies", json=req2)
        st2 = wait_study(client, r.json()["id"], timeout=300)
        assert st2["status"] == "succeeded", st2
        jobs2 = client.get("/api/jobs", params={"batch_id": st2["batch_id"]}).json()
        assert {j["kind"] for j in jobs2} == {"shake"}
        doc2 = client.get(f"/api/studies/{st2['id']}/designs").json()
        assert doc2["service"]["reused_drive_jobs"] == {"ride": drive_ids[ids["ride"]],
                                                         "kerb": drive_ids[ids["kerb"]]}
        # same designs, same drive files: the same DELs
        assert [d["objectives"] for d in doc2["designs"]] == \
            [d["objectives"] for d in doc["designs"]]
    finally:
        worker.close()


def test_cancel_study_cancels_its_jobs(client, pf24):
    r = upload_event(client, synthetic_dac_files(name="ride", seed=3), name="ride")
    eid = r.json()["id"]
    req = _del_request(pf24, {"ride": eid})
    req["schedule"]["events"] = [{"event": "ride", "repeats": 10.0}]
    r = client.post("/api/studies", json=req)
    assert r.status_code == 202, r.text
    sid = r.json()["id"]
    deadline = time.monotonic() + 60
    while time.monotonic() < deadline:  # no worker: the study waits for its drive file
        st = client.get(f"/api/studies/{sid}").json()
        if st["batch_id"] is not None:
            break
        time.sleep(0.05)
    assert st["status"] == "running" and st["batch_id"] is not None
    c = client.post(f"/api/studies/{sid}/cancel")
    assert c.status_code == 200 and c.json()["status"] == "cancelled"
    jobs = client.get("/api/jobs", params={"batch_id": st["batch_id"]}).json()
    assert jobs and all(j["status"] == "cancelled" for j in jobs)
    time.sleep(1.0)
    assert client.get(f"/api/studies/{sid}").json()["status"] == "cancelled"
    assert client.get(f"/api/studies/{sid}/designs").status_code == 409
