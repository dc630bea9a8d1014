"""Jobs: queueing, execution through ``run_job`` (the real core), results, downloads,
cancellation, idempotence, stale reclaim, failures and bad requests; the comparison."""

from __future__ import annotations

import io
import threading
import time
import zipfile
from datetime import timedelta

import numpy as np
import pytest
from sqlalchemy import func, select, update

from backend.db import session_scope
from backend.models import Job, Result, utcnow
from backend.services.jobs import claim_job, run_job
from backend.services.stored import DERIVED_GROUPS
from tests.backend.factories import (
    drive_rpc3_file,
    pf24_texts,
    sine_dac_files,
    synthetic_dac_files,
    upload_event,
)

TOML = {"Content-Type": "application/toml"}


def _queue(client, **body):
    r = client.post("/api/jobs", json=body)
    assert r.status_code == 202, r.text
    return r.json()


def _run_all(settings, batch):
    for j in batch["jobs"]:
        run_job(settings, j["id"], worker_id="test-worker")


def _result_count(settings, job_id):
    with session_scope(settings) as s:
        return s.scalar(select(func.count()).select_from(Result).where(Result.job_id == job_id))


@pytest.fixture
def event(client):
    r = upload_event(client, synthetic_dac_files(name="synth", duration_s=5.0, fs_hz=256.0))
    assert r.status_code == 201, r.text
    return r.json()


def test_full_job_end_to_end(client, settings, pf24, event):
    batch = _queue(client, kind="full", event_ids=[event["id"]], vehicle_id=pf24["vehicle_id"],
                   powertrain_ids=[pf24["powertrain_id"]],
                   options={"fatigue": {"k": 6.0}})
    assert len(batch["jobs"]) == 1
    job = batch["jobs"][0]
    assert job["status"] == "queued" and job["progress"] == 0.0 and job["attempts"] == 0
    assert client.get(f"/api/jobs/{job['id']}/result").status_code == 409
    # ?include=result: no result while the job has none (and no error: it is the job's state)
    queued = client.get(f"/api/jobs/{job['id']}", params={"include": "result"})
    assert queued.status_code == 200 and queued.json()["status"] == "queued"
    assert "result" not in queued.json()
    assert client.get(f"/api/jobs/{job['id']}", params={"include": "bogus"}).status_code == 422
    run_job(settings, job["id"], worker_id="test-worker")

    j = client.get(f"/api/jobs/{job['id']}").json()
    assert j["status"] == "succeeded", j["error"]
    assert j["progress"] == 1.0 and j["attempts"] == 1 and j["worker_id"] == "test-worker"
    assert j["error"] is None and j["elapsed_s"] > 0
    assert j["started_at"] <= j["finished_at"]
    groups = {g["group"]: g for g in j["results"]}
    assert {"drive", "loads", "motion", "accel_measured", "euler"} <= set(groups)
    assert [c["name"] for c in groups["drive"]["channels"]] == \
        [f"{a}_{x}" for a in "ABC" for x in "xyz"]
    forces = [c["name"] for c in groups["loads"]["channels"] if c["name"].startswith("F_")]
    assert forces

    res = client.get(f"/api/jobs/{job['id']}/result").json()
    assert {"drivefile", "shaking", "modes", "fatigue"} <= set(res)
    # the job with its result in one answer (the results page's first read): the same result
    both = client.get(f"/api/jobs/{job['id']}", params={"include": "result"}).json()
    assert both.pop("result") == res
    assert both == j and "result" not in j
    assert res["fatigue"]["settings"]["k"] == 6.0
    # the damage-equivalent load of one pass beside each pseudo-damage (N_eq = 1e6)
    assert res["fatigue"]["equivalent_cycles"] == 1e6
    for row in res["fatigue"]["table"]:
        assert row["del"] == pytest.approx((row["pseudo_damage"] / 1e6) ** (1 / 6.0), rel=1e-12)
    # the drive-file report names each input file with the SHA-256 of the uploaded bytes
    import hashlib

    uploaded = {fn: hashlib.sha256(b).hexdigest()
                for fn, b in synthetic_dac_files(name="synth", duration_s=5.0, fs_hz=256.0)}
    inputs = {i["source"]: i["sha256"] for i in res["drivefile"]["inputs"]}
    assert inputs == uploaded
    table = {row["channel"]: row for row in res["fatigue"]["table"]}
    assert set(table) == set(forces)
    assert all(row["settings"]["k"] == 6.0 for row in table.values())
    rf = res["fatigue"]["rainflow"]
    assert set(rf) == set(forces)
    for ch, plot in rf.items():  # the pictures count the same cycles as the table
        assert len(plot["range_counts"]) == len(plot["range_edges"]) - 1 == 32
        assert sum(plot["range_counts"]) == pytest.approx(table[ch]["cycles"])
        assert np.sum(plot["matrix"]["counts"]) == pytest.approx(table[ch]["cycles"])
        assert plot["range_edges"][-1] == pytest.approx(table[ch]["max_range"])

    # the stored force channel agrees with the fatigue numbers computed from it
    f = forces[0]
    full = client.get(f"/api/jobs/{job['id']}/channels/loads/{f}").json()
    y = np.asarray(full["y"])
    assert full["envelope"] is False and len(y) == event["channels"][0]["samples"]
    assert np.sqrt(np.mean(y ** 2)) == pytest.approx(table[f]["rms"], rel=1e-9)
    assert y.max() == pytest.approx(table[f]["max"], rel=1e-12)
    env = client.get(f"/api/jobs/{job['id']}/channels/loads/{f}",
                     params={"max_points": 100}).json()
    assert env["envelope"] and len(env["y"]) <= 100
    assert max(env["y"]) == pytest.approx(y.max()) and min(env["y"]) == pytest.approx(y.min())
    assert client.get(f"/api/jobs/{job['id']}/channels/loads/nope").status_code == 404
    assert client.get(f"/api/jobs/{job['id']}/channels/nope/{f}").status_code == 404
    assert client.get(f"/api/jobs/{job['id']}/channels/summary/x").status_code == 404

    # running it again changes nothing: one set of results, one attempt
    n = _result_count(settings, job["id"])
    run_job(settings, job["id"], worker_id="another-worker")
    j2 = client.get(f"/api/jobs/{job['id']}").json()
    assert j2["attempts"] == 1 and j2["worker_id"] == "test-worker"
    assert _result_count(settings, job["id"]) == n

    # result files are content-hashed files under the data dir, not SQL blobs
    with session_scope(settings) as s:
        rows = s.scalars(select(Result).where(Result.job_id == job["id"])).all()
        for r in rows:
            if r.format == "derived":  # drive-file plot arrays: recomputed, not stored
                assert not r.path and r.group in DERIVED_GROUPS
                continue
            p = settings.data_dir / r.path
            assert p.is_file() and r.content_hash in p.name


def test_downloads_round_trip(client, settings, pf24, event):
    batch = _queue(client, kind="full", event_ids=[event["id"]], vehicle_id=pf24["vehicle_id"],
                   powertrain_ids=[pf24["powertrain_id"]])
    _run_all(settings, batch)
    jid = batch["jobs"][0]["id"]
    ref = np.asarray(client.get(f"/api/jobs/{jid}/channels/drive/B_z").json()["y"])

    from vmast.io.dac import parse_dac
    from vmast.io.rpc3 import parse_rpc3

    r = client.get(f"/api/jobs/{jid}/download", params={"what": "drive", "format": "rsp"})
    assert r.status_code == 200 and "attachment" in r.headers["content-disposition"]
    chans = {c.name: c for c in parse_rpc3(r.content, source="drive.rsp")}
    np.testing.assert_allclose(chans["B_z"].data, ref, rtol=1e-6, atol=1e-6 * np.abs(ref).max())

    r = client.get(f"/api/jobs/{jid}/download", params={"what": "drive", "format": "dac"})
    assert r.headers["content-type"] == "application/zip"
    with zipfile.ZipFile(io.BytesIO(r.content)) as z:
        names = z.namelist()
        assert len(names) == 9
        bz = next(n for n in names if n.endswith("_B_z.dac"))
        c = parse_dac(z.read(bz), source=bz)
    np.testing.assert_allclose(c.data, ref, rtol=1e-6, atol=1e-6 * np.abs(ref).max())

    for fmt, reader in (("mat", "read_mat"), ("csv", "read_csv")):
        r = client.get(f"/api/jobs/{jid}/download", params={"what": "loads", "format": fmt})
        assert r.status_code == 200, r.text
        import vmast.io as vio

        p = settings.data_dir / f"dl.{fmt}"
        p.write_bytes(r.content)
        cs = getattr(vio, reader)(p)
        loads = client.get(f"/api/jobs/{jid}/channels/loads/{cs.names[0]}").json()
        np.testing.assert_allclose(cs[cs.names[0]].data, loads["y"], rtol=1e-9,
                                   atol=1e-9 * np.abs(loads["y"]).max())
    r = client.get(f"/api/jobs/{jid}/download", params={"what": "motion", "format": "rsp"})
    assert r.status_code == 200
    assert client.get(f"/api/jobs/{jid}/download",
                      params={"what": "secrets", "format": "rsp"}).status_code == 422
    assert client.get(f"/api/jobs/{jid}/download",
                      params={"what": "drive", "format": "exe"}).status_code == 422


def test_batch_of_events_and_designs_and_compare(client, settings, pf24):
    vt, pt = pf24_texts()
    stiffer = pt.replace("[2000.0, 2000.0, 2000.0]", "[2400.0, 2400.0, 2400.0]")
    p2 = client.post("/api/powertrains", content=stiffer, headers=TOML,
                     params={"parent_id": pf24["powertrain_id"]}).json()
    evs = [upload_event(client, synthetic_dac_files(name=f"ev{i}", duration_s=4.0, seed=i))
           .json() for i in range(2)]
    batch = _queue(client, kind="full", event_ids=[e["id"] for e in evs],
                   vehicle_id=pf24["vehicle_id"],
                   powertrain_ids=[pf24["powertrain_id"], p2["id"]])
    assert len(batch["jobs"]) == 4
    assert {(j["event_id"], j["powertrain_id"]) for j in batch["jobs"]} == \
        {(e["id"], p) for e in evs for p in (pf24["powertrain_id"], p2["id"])}
    listed = client.get("/api/jobs", params={"batch_id": batch["batch_id"]}).json()
    assert [j["id"] for j in listed] == [j["id"] for j in batch["jobs"]]
    assert client.get("/api/jobs", params={"batch_id": 999}).status_code == 404
    _run_all(settings, batch)
    listed = client.get("/api/jobs", params={"batch_id": batch["batch_id"]}).json()
    assert all(j["status"] == "succeeded" for j in listed)
    # each job's results as the list shows them (read once per process) = its own view
    for j in listed:
        assert j["results"] and j["results"] == client.get(f"/api/jobs/{j['id']}").json()["results"]

    base, other = batch["jobs"][0]["id"], batch["jobs"][1]["id"]
    cmp = client.get("/api/compare", params={"job_ids": f"{base},{other}"}).json()
    assert cmp["baseline_job_id"] == base
    assert [j["job_id"] for j in cmp["jobs"]] == [base, other]
    assert cmp["settings"] == {"k": 5.0, "ref": 1.0, "measure": "range", "residue": "half",
                               "gate": 0.0}
    res = {row["channel"]: row for row in
           client.get(f"/api/jobs/{other}/result").json()["fatigue"]["table"]}
    for ch in cmp["channels"]:
        b, o = ch["jobs"]
        assert b["ratio"]["pseudo_damage"] == pytest.approx(1.0)
        assert o["ratio"]["pseudo_damage"] == pytest.approx(o["pseudo_damage"]
                                                            / b["pseudo_damage"])
        assert o["ratio"]["rms"] == pytest.approx(o["rms"] / b["rms"])
        assert o["pseudo_damage"] == pytest.approx(res[ch["channel"]]["pseudo_damage"],
                                                   rel=1e-12)
    # the stiffer mounts change the loads
    assert any(abs(ch["jobs"][1]["ratio"]["rms"] - 1.0) > 1e-3 for ch in cmp["channels"])
    # other settings: pseudo-damage with k = 3 for every job
    cmp3 = client.get("/api/compare", params={"job_ids": f"{base},{other}", "k": 3}).json()
    assert cmp3["settings"]["k"] == 3.0
    ch0, ch3 = cmp["channels"][0]["jobs"][0], cmp3["channels"][0]["jobs"][0]
    assert ch3["pseudo_damage"] != pytest.approx(ch0["pseudo_damage"])
    assert ch3["rms"] == pytest.approx(ch0["rms"])
    # repeated job_ids parameters work too
    r = client.get(f"/api/compare?job_ids={base}&job_ids={other}")
    assert r.status_code == 200
    assert client.get("/api/compare", params={"job_ids": "1,x"}).status_code == 422
    assert client.get("/api/compare", params={"job_ids": "99999"}).status_code == 404
    assert client.get("/api/compare").status_code == 422


def test_simulation_vs_test(client, settings, pf24):
    files = synthetic_dac_files(name="ev", duration_s=4.0)
    ev = upload_event(client, files).json()
    b1 = _queue(client, kind="full", event_ids=[ev["id"]], vehicle_id=pf24["vehicle_id"],
                powertrain_ids=[pf24["powertrain_id"]])
    _run_all(settings, b1)
    j1 = b1["jobs"][0]["id"]
    fz = np.asarray(client.get(f"/api/jobs/{j1}/channels/loads/F_A_z").json()["y"])
    # an event that "measured" 1.1 × the simulated load: known truth for the ratios
    measured = synthetic_dac_files(name="evm", duration_s=4.0, extra={"20": 1.1 * fz})
    evm = upload_event(client, measured).json()
    r = client.post("/api/jobs", json={"kind": "full", "event_ids": [evm["id"]],
                                       "vehicle_id": pf24["vehicle_id"],
                                       "powertrain_ids": [pf24["powertrain_id"]],
                                       "options": {"measured_loads": {"F_A_z": "nope"}}})
    assert r.status_code == 422 and "'nope'" in r.json()["detail"]
    b2 = _queue(client, kind="full", event_ids=[evm["id"]], vehicle_id=pf24["vehicle_id"],
                powertrain_ids=[pf24["powertrain_id"]],
                options={"measured_loads": {"F_A_z": "20"}})
    _run_all(settings, b2)
    j2 = b2["jobs"][0]["id"]
    assert client.get(f"/api/jobs/{j2}").json()["status"] == "succeeded"
    corr = client.get(f"/api/jobs/{j2}/result").json()["fatigue"]["correlation"]
    assert corr[0]["sim_channel"] == "F_A_z" and corr[0]["test_channel"] == "20"
    assert corr[0]["ratios"]["rms"] == pytest.approx(1 / 1.1, rel=1e-5)
    assert corr[0]["ratios"]["pseudo_damage"] == pytest.approx(1.1 ** -5, rel=1e-4)
    cmp = client.get("/api/compare", params={"job_ids": f"{j1},{j2}"}).json()
    assert len(cmp["sim_vs_test"]) == 1
    svt = cmp["sim_vs_test"][0]
    assert svt["job_id"] == j2 and svt["sim_channel"] == "F_A_z"
    assert svt["ratios"]["pseudo_damage"] == pytest.approx(1.1 ** -5, rel=1e-4)
    assert "psd" not in svt


def test_drivefile_then_shake_from_its_drive(client, settings, pf24, event):
    b = _queue(client, kind="drivefile", event_ids=[event["id"]],
               vehicle_id=pf24["vehicle_id"])
    _run_all(settings, b)
    dj = b["jobs"][0]["id"]
    j = client.get(f"/api/jobs/{dj}").json()
    assert j["status"] == "succeeded", j["error"]
    assert "loads" not in {g["group"] for g in j["results"]}
    assert "drivefile" in client.get(f"/api/jobs/{dj}/result").json()
    s = _queue(client, kind="shake", drive_job_ids=[dj], powertrain_ids=[pf24["powertrain_id"]])
    _run_all(settings, s)
    sj = s["jobs"][0]
    assert sj["source_job_id"] == dj and sj["event_id"] == event["id"]
    j = client.get(f"/api/jobs/{sj['id']}").json()
    assert j["status"] == "succeeded", j["error"]
    a = client.get(f"/api/jobs/{dj}/channels/drive/A_z").json()["y"]
    b2 = client.get(f"/api/jobs/{sj['id']}/channels/drive/A_z")
    assert b2.status_code == 404  # the drive file stays with its own job
    assert len(a) == event["channels"][0]["samples"]
    assert {"shaking", "modes", "fatigue"} <= set(client.get(f"/api/jobs/{sj['id']}/result")
                                                  .json())


def test_shake_an_uploaded_drive_file(client, settings, pf24):
    fn, data = drive_rpc3_file(n=1024, fs_hz=512.0, amp_mm=0.5)
    ev = upload_event(client, [(fn, data)]).json()
    b = _queue(client, kind="shake", event_ids=[ev["id"]],
               powertrain_ids=[pf24["powertrain_id"]])
    _run_all(settings, b)
    j = client.get(f"/api/jobs/{b['jobs'][0]['id']}").json()
    assert j["status"] == "succeeded", j["error"]
    # a DAC accelerometer event is no drive file
    ev2 = upload_event(client, sine_dac_files(n=256)).json()
    r = client.post("/api/jobs", json={"kind": "shake", "event_ids": [ev2["id"]],
                                       "powertrain_ids": [pf24["powertrain_id"]]})
    assert r.status_code == 422 and "A_x" in r.json()["detail"]


@pytest.mark.parametrize("body, expected", [
    ({"event_ids": [999]}, "event 999"),
    ({"vehicle_id": 999}, "vehicle_id = 999"),
    ({"powertrain_ids": [999]}, "powertrain_ids = 999"),
    ({"params_id": 999}, "params_id = 999"),
    ({"kind": "bake"}, "kind"),
    ({"options": {"turbo": True}}, "turbo"),
    ({"options": {"fatigue": {"k": -1}}}, "k"),
    ({"options": {"method": "warp"}}, "options.method = 'warp': must be one of accurate"),
    ({"options": {"init": "upside-down"}}, "options.init"),
    ({"options": {"preset": "fastest"}}, "options.preset"),
    ({"colour": "red"}, "colour"),
    ({"vehicle_id": None}, "vehicle_id"),
    ({"powertrain_ids": []}, "powertrain_ids"),
    ({"event_ids": []}, "event_ids"),
])
def test_bad_job_requests(client, pf24, event, body, expected):
    req = {"kind": "full", "event_ids": [event["id"]], "vehicle_id": pf24["vehicle_id"],
           "powertrain_ids": [pf24["powertrain_id"]], **body}
    r = client.post("/api/jobs", json=req)
    assert r.status_code == 422, r.text
    assert expected in r.json()["detail"]
    assert client.get("/api/jobs").json() == []
    # nothing got marked used by a refused request
    assert client.get(f"/api/vehicles/{pf24['vehicle_id']}").json()["used"] is False


def test_setup_of_the_wrong_kind_and_incompatible_files(client, pf24, event):
    r = client.post("/api/jobs", json={"kind": "full", "event_ids": [event["id"]],
                                       "vehicle_id": pf24["powertrain_id"],
                                       "powertrain_ids": [pf24["powertrain_id"]]})
    assert r.status_code == 422 and "is a powertrain, not a vehicle" in r.json()["detail"]
    vt, pt = pf24_texts()
    other = client.post("/api/powertrains", content=pt.replace("[mounts.C]", "[mounts.D]"),
                        headers=TOML).json()
    r = client.post("/api/jobs", json={"kind": "full", "event_ids": [event["id"]],
                                       "vehicle_id": pf24["vehicle_id"],
                                       "powertrain_ids": [other["id"]]})
    assert r.status_code == 422 and "mounts." in r.json()["detail"]
    ev = upload_event(client, sine_dac_files(n=256, n_channels=4)).json()
    r = client.post("/api/jobs", json={"kind": "full", "event_ids": [ev["id"]],
                                       "vehicle_id": pf24["vehicle_id"],
                                       "powertrain_ids": [pf24["powertrain_id"]]})
    assert r.status_code == 422
    assert ("only 4 acceleration channels; a drive file needs 9 acceleration channels"
            in r.json()["detail"])
    # every event that cannot run is named, each with its reason
    renamed = [(f"other_acc{k}.dac", b) for k, (_, b) in enumerate(sine_dac_files(n=256), 1)]
    ev2 = upload_event(client, renamed, name="renamed ids").json()
    assert ev2["status"] == "needs mapping" and ev["status"] == "not accelerations"
    r = client.post("/api/jobs", json={"kind": "drivefile",
                                       "event_ids": [event["id"], ev["id"], ev2["id"]],
                                       "vehicle_id": pf24["vehicle_id"]})
    detail = r.json()["detail"]
    assert r.status_code == 422 and detail.startswith("2 of 3 event(s) cannot make a drive file")
    assert f"event {ev['id']} ('sine'): not accelerations" in detail
    assert f"event {ev2['id']} ('renamed ids'): needs mapping: vehicle 'PF 2.4 FWD' names" in detail
    assert f"event {event['id']} " not in detail
    # an event used by a job cannot be deleted
    b = _queue(client, kind="drivefile", event_ids=[event["id"]], vehicle_id=pf24["vehicle_id"])
    r = client.delete(f"/api/events/{event['id']}")
    assert r.status_code == 409 and str(b["jobs"][0]["id"]) in r.json()["detail"]


def test_failed_job_carries_the_error_text(client, settings, pf24, event):
    b = _queue(client, kind="full", event_ids=[event["id"]], vehicle_id=pf24["vehicle_id"],
               powertrain_ids=[pf24["powertrain_id"]])
    jid = b["jobs"][0]["id"]
    with session_scope(settings) as s:  # an option the core refuses
        s.execute(update(Job).where(Job.id == jid).values(options={"method": "warp-drive"}))
    run_job(settings, jid, worker_id="w")
    j = client.get(f"/api/jobs/{jid}").json()
    assert j["status"] == "failed" and "warp-drive" in j["error"]
    assert j["finished_at"] is not None and _result_count(settings, jid) == 0
    run_job(settings, jid, worker_id="w")  # a failed job stays failed
    assert client.get(f"/api/jobs/{jid}").json()["attempts"] == 1
    # a lost input file: failed, with the error, never stuck running
    b = _queue(client, kind="drivefile", event_ids=[event["id"]],
               vehicle_id=pf24["vehicle_id"])
    for p in (settings.data_dir / "events").glob("*/*.vcg"):
        p.unlink()
    run_job(settings, b["jobs"][0]["id"], worker_id="w")
    j = client.get(f"/api/jobs/{b['jobs'][0]['id']}").json()
    assert j["status"] == "failed" and "is missing" in j["error"] and "event" in j["error"]


def test_claims_are_exclusive_and_stale_jobs_are_reclaimed(client, settings, pf24, event):
    b = _queue(client, kind="drivefile", event_ids=[event["id"]],
               vehicle_id=pf24["vehicle_id"])
    jid = b["jobs"][0]["id"]
    assert claim_job(settings, jid, worker_id="alive")
    assert not claim_job(settings, jid, worker_id="other")
    run_job(settings, jid, worker_id="other")  # claimed by a live worker: nothing happens
    j = client.get(f"/api/jobs/{jid}").json()
    assert j["status"] == "running" and j["worker_id"] == "alive" and j["attempts"] == 1
    # the first worker died: its heartbeat goes stale, another worker takes over
    with session_scope(settings) as s:
        s.execute(update(Job).where(Job.id == jid)
                  .values(heartbeat_at=utcnow() - timedelta(seconds=60)))
    run_job(settings, jid, worker_id="other")
    j = client.get(f"/api/jobs/{jid}").json()
    assert j["status"] == "succeeded" and j["worker_id"] == "other" and j["attempts"] == 2
    n = _result_count(settings, jid)
    assert n > 0
    # out of attempts: not claimed again
    b = _queue(client, kind="drivefile", event_ids=[event["id"]],
               vehicle_id=pf24["vehicle_id"])
    jid2 = b["jobs"][0]["id"]
    with session_scope(settings) as s:
        s.execute(update(Job).where(Job.id == jid2).values(attempts=settings.max_attempts))
    assert not claim_job(settings, jid2, worker_id="w")


def test_concurrent_claims_give_one_winner(client, settings, pf24, event):
    b = _queue(client, kind="drivefile", event_ids=[event["id"]],
               vehicle_id=pf24["vehicle_id"])
    jid = b["jobs"][0]["id"]
    wins: list[str] = []
    barrier = threading.Barrier(6)

    def go(i):
        barrier.wait()
        if claim_job(settings, jid, worker_id=f"w{i}"):
            wins.append(f"w{i}")

    ts = [threading.Thread(target=go, args=(i,)) for i in range(6)]
    for t in ts:
        t.start()
    for t in ts:
        t.join()
    assert len(wins) == 1
    assert client.get(f"/api/jobs/{jid}").json()["worker_id"] == wins[0]


def test_cancel(client, settings, pf24, event, monkeypatch):
    b = _queue(client, kind="drivefile", event_ids=[event["id"]],
               vehicle_id=pf24["vehicle_id"])
    jid = b["jobs"][0]["id"]
    r = client.post(f"/api/jobs/{jid}/cancel")
    assert r.status_code == 200 and r.json()["status"] == "cancelled"
    run_job(settings, jid, worker_id="w")
    assert client.get(f"/api/jobs/{jid}").json()["status"] == "cancelled"
    assert client.post(f"/api/jobs/{jid}/cancel").status_code == 409
    assert client.post("/api/jobs/99999/cancel").status_code == 404

    # cancelling a running job stops its worker at the next progress report
    import backend.services.jobs as jobs_mod

    reports = []

    def slow_pipeline(inp, *, progress):
        for i in range(400):
            progress(i / 400, f"step {i}")
            reports.append(i)
            time.sleep(0.01)
        raise AssertionError("the pipeline should have been stopped")

    monkeypatch.setattr(jobs_mod, "PROGRESS_INTERVAL_S", 0.0)
    monkeypatch.setattr(jobs_mod, "run_pipeline", slow_pipeline)
    b = _queue(client, kind="drivefile", event_ids=[event["id"]],
               vehicle_id=pf24["vehicle_id"])
    jid = b["jobs"][0]["id"]
    t = threading.Thread(target=run_job, args=(settings, jid), kwargs={"worker_id": "w"})
    t.start()
    deadline = time.monotonic() + 10
    while client.get(f"/api/jobs/{jid}").json()["status"] != "running":
        assert time.monotonic() < deadline
        time.sleep(0.01)
    while not reports:
        time.sleep(0.01)
    j = client.get(f"/api/jobs/{jid}").json()
    assert j["message"].startswith("step")
    assert client.post(f"/api/jobs/{jid}/cancel").json()["status"] == "cancelled"
    t.join(timeout=10)
    assert not t.is_alive() and len(reports) < 400
    j = client.get(f"/api/jobs/{jid}").json()
    assert j["status"] == "cancelled" and _result_count(settings, jid) == 0


def test_progress_and_heartbeat_while_running(client, settings, pf24, event, monkeypatch):
    import backend.services.jobs as jobs_mod

    seen = []
    real = jobs_mod.run_pipeline

    def watched(inp, *, progress):
        def p(f, m):
            progress(f, m)
            seen.append(f)
        return real(inp, progress=p)

    monkeypatch.setattr(jobs_mod, "run_pipeline", watched)
    b = _queue(client, kind="full", event_ids=[event["id"]], vehicle_id=pf24["vehicle_id"],
               powertrain_ids=[pf24["powertrain_id"]])
    run_job(settings, b["jobs"][0]["id"], worker_id="w")
    assert seen and all(0.0 <= f <= 1.0 for f in seen)
    # the computation never reports 100 %: only the stored, succeeded job is done
    assert seen == sorted(seen) and 0.95 <= seen[-1] < 1.0
    with session_scope(settings) as s:
        job = s.get(Job, b["jobs"][0]["id"])
        assert job.heartbeat_at is not None and job.status == "succeeded"
        assert job.progress == 1.0 and job.message == "done"


def test_drivefile_with_a_parameters_setup(client, settings, pf24, event):
    p = client.post("/api/drivefile-params", content='preset = "thesis"\n', headers=TOML).json()
    b = _queue(client, kind="drivefile", event_ids=[event["id"]],
               vehicle_id=pf24["vehicle_id"], params_id=p["id"])
    assert b["jobs"][0]["params_id"] == p["id"]
    assert client.get(f"/api/drivefile-params/{p['id']}").json()["used"] is True
    _run_all(settings, b)
    jid = b["jobs"][0]["id"]
    assert client.get(f"/api/jobs/{jid}").json()["status"] == "succeeded"
    assert client.get(f"/api/jobs/{jid}/result").json()["drivefile"]["preset"] == "thesis"
    # the default preset otherwise, or the one named in the options
    b = _queue(client, kind="drivefile", event_ids=[event["id"]],
               vehicle_id=pf24["vehicle_id"], options={"preset": "thesis"})
    _run_all(settings, b)
    jid = b["jobs"][0]["id"]
    assert client.get(f"/api/jobs/{jid}/result").json()["drivefile"]["preset"] == "thesis"


def test_results_of_a_job_cancelled_while_finishing_are_discarded(client, settings, pf24,
                                                                   event, monkeypatch):
    import backend.services.jobs as jobs_mod

    real_store = jobs_mod._store

    def store_then_cancel(*args):
        rows = real_store(*args)
        assert client.post(f"/api/jobs/{jid}/cancel").status_code == 200  # the race
        return rows

    monkeypatch.setattr(jobs_mod, "_store", store_then_cancel)
    b = _queue(client, kind="drivefile", event_ids=[event["id"]],
               vehicle_id=pf24["vehicle_id"])
    jid = b["jobs"][0]["id"]
    run_job(settings, jid, worker_id="w")
    j = client.get(f"/api/jobs/{jid}").json()
    assert j["status"] == "cancelled" and j["results"] == []
    assert _result_count(settings, jid) == 0
    # the files it wrote are removed with it (no row refers to them)
    assert not [p for p in (settings.data_dir / "results").rglob("*") if p.is_file()]


def test_the_same_job_delivered_twice_at_once_runs_once(client, settings, pf24, event):
    b = _queue(client, kind="full", event_ids=[event["id"]], vehicle_id=pf24["vehicle_id"],
               powertrain_ids=[pf24["powertrain_id"]])
    jid = b["jobs"][0]["id"]
    barrier = threading.Barrier(3)

    def deliver(i):
        barrier.wait()
        run_job(settings, jid, worker_id=f"w{i}")

    ts = [threading.Thread(target=deliver, args=(i,)) for i in range(3)]
    for t in ts:
        t.start()
    for t in ts:
        t.join()
    j = client.get(f"/api/jobs/{jid}").json()
    assert j["status"] == "succeeded" and j["attempts"] == 1
    groups = [g["group"] for g in j["results"]]
    assert len(groups) == len(set(groups)) and "loads" in groups
    assert _result_count(settings, jid) == len(groups) + 1  # + the JSON summary


def test_half_shaft_torque_reaches_the_shaking_model(client, settings):
    """A powertrain naming torque channels gets the event's torque history: the job's loads
    equal the core's run with that torque, and differ from a run without it."""
    from vmast.config import load_powertrain
    from vmast.io import Channel, ChannelSet
    from vmast.shaking import half_shaft_torque, shake

    vt, pt = pf24_texts()
    pt_t = pt.replace('name = "PF 2.4 basic"', 'name = "PF 2.4 torque"') + (
        '\n[half_shaft]\nchannels = ["21", "22"]\nscale_n_mm = 1000.0\n')
    n = 4 * 256
    t = np.arange(n) / 256.0
    torque_nm = 150.0 * np.sin(2 * np.pi * 3.0 * t) * np.sin(np.pi * t / t[-1]) ** 2
    files = synthetic_dac_files(name="tq", duration_s=4.0, extra={"21": torque_nm, "22": torque_nm})
    ev = upload_event(client, files).json()
    v = client.post("/api/vehicles", content=vt, headers=TOML).json()["id"]
    p = client.post("/api/powertrains", content=pt_t, headers=TOML).json()["id"]
    b = _queue(client, kind="full", event_ids=[ev["id"]], vehicle_id=v, powertrain_ids=[p])
    _run_all(settings, b)
    jid = b["jobs"][0]["id"]
    assert client.get(f"/api/jobs/{jid}").json()["status"] == "succeeded"
    got = np.asarray(client.get(f"/api/jobs/{jid}/channels/loads/F_A_z").json()["y"])

    # the same computation in the core, from the job's own drive file
    drive_names = [f"{m}_{a}" for m in "ABC" for a in "xyz"]
    drive = ChannelSet([
        Channel(
            name=c, units="mm", dt=1 / 256.0,
            data=client.get(f"/api/jobs/{jid}/channels/drive/{c}").json()["y"])
        for c in drive_names])
    ptc = load_powertrain("pt", text=pt_t)
    event_cs = ChannelSet([
        Channel(
            name=k, units="N·m", dt=1 / 256.0, data=torque_nm) for k in ("21", "22")])
    with_t = shake(drive, ptc, torque=half_shaft_torque(event_cs, ptc)).loads["F_A_z"].data
    without = shake(drive, ptc).loads["F_A_z"].data
    assert np.abs(with_t - without).max() > 50.0  # the torque matters [N]
    np.testing.assert_allclose(got, with_t, rtol=0, atol=1e-3 * np.abs(with_t).max())
