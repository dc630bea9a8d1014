"""Deletion, disk use (against ``du``), retention, orphans, leases, integrity and full disks,
through the real API on SQLite and PostgreSQL, with real jobs run by ``run_job``."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import time
from datetime import timedelta

import numpy as np
import pytest
from sqlalchemy import select, update

from backend.db import session_scope
from backend.models import Job, Result, utcnow
from backend.services.jobs import run_job
from tests.backend.factories import pf24_texts, synthetic_dac_files, upload_event

TOML = {"Content-Type": "application/toml"}


@pytest.fixture
def pf24(client):
    veh, pt = pf24_texts()
    v = client.post("/api/vehicles", content=veh, headers=TOML).json()
    p = client.post("/api/powertrains", content=pt, headers=TOML).json()
    return {"vehicle_id": v["id"], "powertrain_id": p["id"]}


def _event(client, seed=0, name="ev"):
    r = upload_event(client, synthetic_dac_files(name=name, duration_s=4.0, fs_hz=256.0,
                                                 seed=seed))
    assert r.status_code == 201, r.text
    return r.json()


def _run(client, settings, **body):
    r = client.post("/api/jobs", json=body)
    assert r.status_code == 202, r.text
    b = r.json()
    for j in b["jobs"]:
        run_job(settings, j["id"], worker_id="t")
    return b


def _files(settings, folder="results"):
    return sorted(p for p in (settings.data_dir / folder).rglob("*") if p.is_file())


def _du(paths, *flags):
    out = subprocess.run(["du", "-c", *flags, *map(str, paths)], capture_output=True,
                         text=True, check=True).stdout.splitlines()[-1]
    return int(out.split()[0])


def test_job_usage_matches_du_and_delete_frees_it(client, settings, pf24):
    ev = _event(client)
    b = _run(client, settings, kind="full", event_ids=[ev["id"]], vehicle_id=pf24["vehicle_id"],
             powertrain_ids=[pf24["powertrain_id"]])
    jid = b["jobs"][0]["id"]
    assert client.get(f"/api/jobs/{jid}").json()["status"] == "succeeded"
    u = client.get(f"/api/jobs/{jid}/usage").json()
    with session_scope(settings) as s:
        paths = [settings.data_dir / p for p in
                 s.scalars(select(Result.path).where(Result.job_id == jid)) if p]
    assert len(paths) == u["files"] == 3  # drive, loads, summary
    assert u["bytes"] == _du(paths, "-b")              # apparent size
    assert u["disk_bytes"] == _du(paths, "-B1")        # allocated blocks
    assert u["exclusive_bytes"] == u["bytes"]
    eu = client.get(f"/api/events/{ev['id']}/usage").json()
    ev_files = _files(settings, "events")
    assert eu["event"]["bytes"] == _du(ev_files, "-b") and eu["bytes"] == u["bytes"] + _du(
        ev_files, "-b")
    bu = client.get(f"/api/batches/{b['batch_id']}/usage").json()
    assert bu["bytes"] == u["bytes"]
    st = client.get("/api/storage").json()
    assert st["results"]["bytes"] == _du(_files(settings), "-b") and st["disk"] == "ok"

    r = client.delete(f"/api/jobs/{jid}")
    assert r.status_code == 200, r.text
    assert r.json()["files_removed"] == 3 and r.json()["bytes"] == u["bytes"]
    assert _files(settings) == []
    assert client.get(f"/api/jobs/{jid}").status_code == 404
    assert client.delete(f"/api/jobs/{jid}").status_code == 404


def test_shared_results_stay_until_the_last_job_goes(client, settings, pf24):
    ev = _event(client)
    body = dict(kind="drivefile", event_ids=[ev["id"]], vehicle_id=pf24["vehicle_id"])
    j1 = _run(client, settings, **body)["jobs"][0]["id"]
    j2 = _run(client, settings, **body)["jobs"][0]["id"]  # identical drive: one stored file
    drive = {p for p in _paths(settings, j1) if p.endswith(".vcg")}
    assert drive == {p for p in _paths(settings, j2) if p.endswith(".vcg")}
    before = _files(settings)
    assert len(before) == 3  # the shared drive file and two summaries (their timings differ)
    u = client.get(f"/api/jobs/{j1}/usage").json()
    summary = (settings.data_dir / next(p for p in _paths(settings, j1)
                                        if p.endswith(".json"))).stat().st_size
    assert u["exclusive_bytes"] == summary < u["bytes"]  # deleting it frees its summary only
    assert client.delete(f"/api/jobs/{j1}").json()["files_removed"] == 1
    assert len(_files(settings)) == 2
    assert client.get(f"/api/jobs/{j2}/channels/drive/A_x").status_code == 200
    assert client.delete(f"/api/jobs/{j2}").json()["files_removed"] == 2
    assert _files(settings) == []


def test_active_jobs_and_what_they_need_are_never_deleted(client, settings, pf24):
    ev = _event(client)
    done = _run(client, settings, kind="drivefile", event_ids=[ev["id"]],
                vehicle_id=pf24["vehicle_id"])["jobs"][0]["id"]
    # a queued shaking job shakes the drive file of `done`
    r = client.post("/api/jobs", json={"kind": "shake", "drive_job_ids": [done],
                                       "powertrain_ids": [pf24["powertrain_id"]]})
    assert r.status_code == 202, r.text
    shake = r.json()["jobs"][0]["id"]
    files = _files(settings)
    r = client.delete(f"/api/jobs/{done}")
    assert r.status_code == 409 and str(shake) in r.json()["detail"]
    r = client.delete(f"/api/jobs/{shake}")
    assert r.status_code == 409 and "cancel" in r.json()["detail"]
    r = client.delete(f"/api/events/{ev['id']}", params={"with_jobs": "true"})
    assert r.status_code == 409
    with session_scope(settings) as s:  # running counts as well
        s.execute(update(Job).where(Job.id == shake).values(status="running"))
    assert client.delete(f"/api/jobs/{done}").status_code == 409
    assert _files(settings) == files and client.get(f"/api/jobs/{done}").status_code == 200
    # retention also leaves the source of an active job alone
    with session_scope(settings) as s:
        s.execute(update(Job).where(Job.id == done)
                  .values(finished_at=utcnow() - timedelta(days=30)))
    from backend.services.housekeeping import housekeep

    housekeep(settings.model_copy(update={"retention_days": 1.0, "retention_mode": "jobs"}),
              force=True)
    assert client.get(f"/api/jobs/{done}").status_code == 200 and _files(settings) == files
    # once the shaking job has finished, both go
    run_job(settings, shake, worker_id="t")
    with session_scope(settings) as s:
        s.execute(update(Job).where(Job.id == shake).values(status="cancelled"))
    assert client.delete(f"/api/jobs/{shake}").status_code == 200
    assert client.delete(f"/api/jobs/{done}").status_code == 200


def test_delete_batch_and_event_with_jobs(client, settings, pf24):
    ev1, ev2 = _event(client, seed=1, name="a"), _event(client, seed=2, name="b")
    b = _run(client, settings, kind="drivefile", event_ids=[ev1["id"], ev2["id"]],
             vehicle_id=pf24["vehicle_id"])
    other = _run(client, settings, kind="drivefile", event_ids=[ev2["id"]],
                 vehicle_id=pf24["vehicle_id"], options={"preset": "thesis"})
    r = client.delete(f"/api/events/{ev1['id']}")
    assert r.status_code == 409 and "with_jobs=true" in r.json()["detail"]
    eu = client.get(f"/api/events/{ev1['id']}/usage").json()
    assert [j["job_id"] for j in eu["jobs"]] == [b["jobs"][0]["id"]] and eu["active_jobs"] == []
    assert client.delete(f"/api/events/{ev1['id']}", params={"with_jobs": "true"}
                         ).status_code == 204
    assert client.get(f"/api/jobs/{b['jobs'][0]['id']}").status_code == 404
    assert client.get(f"/api/jobs/{b['jobs'][1]['id']}").status_code == 200
    assert len(_files(settings, "events")) == 1
    r = client.delete(f"/api/batches/{b['batch_id']}")
    assert r.status_code == 200 and r.json()["jobs"] == [b["jobs"][1]["id"]]
    assert client.get(f"/api/jobs/{other['jobs'][0]['id']}/channels/drive/A_x"
                      ).status_code == 200
    assert client.delete(f"/api/batches/{b['batch_id']}").status_code == 404


def test_retention_drops_arrays_keeps_summaries(client, settings, pf24):
    from backend.services.housekeeping import housekeep

    ev = _event(client)
    old = _run(client, settings, kind="full", event_ids=[ev["id"]],
               vehicle_id=pf24["vehicle_id"], powertrain_ids=[pf24["powertrain_id"]]
               )["jobs"][0]["id"]
    new = _run(client, settings, kind="drivefile", event_ids=[ev["id"]],
               vehicle_id=pf24["vehicle_id"], options={"preset": "thesis"})["jobs"][0]["id"]
    with session_scope(settings) as s:
        s.execute(update(Job).where(Job.id == old)
                  .values(finished_at=utcnow() - timedelta(days=10)))
    summary = client.get(f"/api/jobs/{old}/result").json()
    kept = set(_files(settings)) - {settings.data_dir / p for p in _paths(settings, old)}
    listed = {j["id"]: j["results"] for j in client.get("/api/jobs").json()}
    assert listed[old] and listed[old] == client.get(f"/api/jobs/{old}").json()["results"]
    st = settings.model_copy(update={"retention_days": 7.0})
    out = housekeep(st, force=True)
    assert out["retention"]["jobs"] == [old]
    assert client.get(f"/api/jobs/{old}/result").json() == summary  # the summary stays
    assert client.get(f"/api/jobs/{old}").json()["results"] == []
    # the list (which keeps the entries of rows it has read) no longer shows them either
    listed = {j["id"]: j["results"] for j in client.get("/api/jobs").json()}
    assert listed[old] == [] and listed[new] == client.get(f"/api/jobs/{new}").json()["results"]
    assert client.get(f"/api/jobs/{old}/channels/loads/F_A_z").status_code == 404
    assert set(_files(settings)) == kept | {settings.data_dir / p for p in _paths(settings, old)}
    assert client.get(f"/api/jobs/{new}/channels/drive/A_x").status_code == 200
    # mode "jobs": old jobs are deleted altogether
    out = housekeep(st.model_copy(update={"retention_mode": "jobs"}), force=True)
    assert out["retention"]["jobs"] == [old]
    assert client.get(f"/api/jobs/{old}").status_code == 404
    assert client.get(f"/api/jobs/{new}").status_code == 200


def _paths(settings, job_id):
    with session_scope(settings) as s:
        return [p for p in s.scalars(select(Result.path).where(Result.job_id == job_id)) if p]


def test_orphans_are_removed_after_the_grace_period_only(client, settings, pf24):
    from backend.services.housekeeping import remove_orphans

    ev = _event(client)
    jid = _run(client, settings, kind="drivefile", event_ids=[ev["id"]],
               vehicle_id=pf24["vehicle_id"])["jobs"][0]["id"]
    live = set(_files(settings)) | set(_files(settings, "events"))
    old = time.time() - 2 * settings.orphan_grace_s
    orphan = settings.data_dir / "results" / "ab" / ("ab" + "0" * 62 + ".vcg")
    orphan.parent.mkdir(parents=True, exist_ok=True)
    orphan.write_bytes(b"x" * 1000)  # e.g. an upload killed before its row was committed
    tmp = settings.data_dir / "events" / "cd" / ".tmp-killed"
    tmp.parent.mkdir(parents=True, exist_ok=True)
    tmp.write_bytes(b"y" * 1000)  # a writer killed between write and rename
    fresh = settings.data_dir / "results" / "ef" / ("ef" + "1" * 62 + ".vcg")
    fresh.parent.mkdir(parents=True, exist_ok=True)
    fresh.write_bytes(b"z")  # being written right now: within the grace period
    for p in (orphan, tmp, *live):
        os.utime(p, (old, old))
    with session_scope(settings) as s:
        removed = remove_orphans(settings, s)
    assert sorted(removed) == sorted(str(p.relative_to(settings.data_dir)) for p in (orphan, tmp))
    assert not orphan.exists() and not tmp.exists() and fresh.exists()
    assert all(p.exists() for p in live)
    assert client.get(f"/api/jobs/{jid}/channels/drive/A_x").status_code == 200


def test_a_leased_file_outlives_deletion_until_released(client, settings, pf24):
    from backend.services.housekeeping import remove_orphans
    from backend.store import lease

    ev = _event(client)
    jid = _run(client, settings, kind="drivefile", event_ids=[ev["id"]],
               vehicle_id=pf24["vehicle_id"])["jobs"][0]["id"]
    keys = _paths(settings, jid)
    with lease(settings, keys):  # e.g. a download being read in another process
        assert client.delete(f"/api/jobs/{jid}").json()["files_removed"] == 0
        assert all((settings.data_dir / k).exists() for k in keys)
        with session_scope(settings) as s:
            assert remove_orphans(settings.model_copy(update={"orphan_grace_s": 1e-6}), s) == []
    with session_scope(settings) as s:
        gone = remove_orphans(settings.model_copy(update={"orphan_grace_s": 1e-6}), s)
    assert sorted(gone) == sorted(keys) and _files(settings) == []


def test_a_download_racing_a_delete_completes(client, settings, pf24, monkeypatch):
    """The delete arrives while the download reads the drive file: the download still gets
    the whole file (its lease keeps it), and the file goes once the download is done."""
    import backend.services.results as results_mod

    ev = _event(client)
    jid = _run(client, settings, kind="drivefile", event_ids=[ev["id"]],
               vehicle_id=pf24["vehicle_id"])["jobs"][0]["id"]
    expect = client.get(f"/api/jobs/{jid}/download", params={"what": "drive",
                                                             "format": "csv"}).content
    real = results_mod.load_result_group
    seen = {}

    def slow_read(st, row, s=None):
        r = client.delete(f"/api/jobs/{jid}")  # the race, from another "client"
        seen["delete"] = r.status_code, r.json()
        return real(st, row, s)

    monkeypatch.setattr(results_mod, "load_result_group", slow_read)
    r = client.get(f"/api/jobs/{jid}/download", params={"what": "drive", "format": "csv"})
    assert r.status_code == 200 and r.content == expect
    assert seen["delete"][0] == 200 and seen["delete"][1]["files_removed"] < 3
    with session_scope(settings) as s:
        from backend.services.housekeeping import remove_orphans

        remove_orphans(settings.model_copy(update={"orphan_grace_s": 1e-6}), s)
    assert _files(settings) == []


def test_a_corrupt_result_is_409_and_marks_only_its_job(client, settings, pf24):
    ev = _event(client)
    body = dict(kind="drivefile", event_ids=[ev["id"]], vehicle_id=pf24["vehicle_id"])
    j1 = _run(client, settings, **body)["jobs"][0]["id"]
    j2 = _run(client, settings, **body, options={"preset": "thesis"})["jobs"][0]["id"]
    drive = next(settings.data_dir / r for r in _paths(settings, j1) if r.endswith(".vcg"))
    data = bytearray(drive.read_bytes())
    data[len(data) // 2] ^= 0x10  # one flipped bit on disk
    drive.write_bytes(bytes(data))
    # each read checks the segments it reads: the channel holding the flipped bit trips it
    codes = [client.get(f"/api/jobs/{j1}/channels/drive/{a}_{x}")
             for a in "ABC" for x in "xyz"]
    hit = next(r for r in codes if r.status_code != 200)
    assert hit.status_code == 409 and "corrupt" in hit.json()["detail"]
    assert "'drive'" in hit.json()["detail"] and "does not match" in hit.json()["detail"]
    j = client.get(f"/api/jobs/{j1}").json()
    assert j["status"] == "corrupt" and "does not match" in j["error"]
    for url in (f"/api/jobs/{j1}/result", f"/api/jobs/{j1}/channels/drive/A_y",
                f"/api/jobs/{j1}/download?what=drive&format=csv"):
        r = client.get(url)
        assert r.status_code == 409 and "corrupt" in r.json()["detail"], url
    # the other job (its own files) is unaffected
    assert client.get(f"/api/jobs/{j2}/channels/drive/A_x").status_code == 200
    assert client.get(f"/api/jobs/{j2}").json()["status"] == "succeeded"


def test_a_tampered_summary_is_never_served(client, settings, pf24):
    ev = _event(client)
    jid = _run(client, settings, kind="drivefile", event_ids=[ev["id"]],
               vehicle_id=pf24["vehicle_id"])["jobs"][0]["id"]
    p = next(settings.data_dir / r for r in _paths(settings, jid) if r.endswith(".json"))
    summary = json.loads(p.read_text())
    summary["drivefile"]["thesis_error"] = 0.0  # a "better" result
    p.write_text(json.dumps(summary))
    r = client.get(f"/api/jobs/{jid}/result")
    assert r.status_code == 409 and "does not match" in r.json()["detail"]
    assert "0.0" not in r.text.split("detail")[0]
    assert client.get(f"/api/jobs/{jid}").json()["status"] == "corrupt"


def test_a_damaged_shared_event_is_named_in_its_jobs_errors(client, settings, pf24):
    ev = _event(client)
    jid = _run(client, settings, kind="drivefile", event_ids=[ev["id"]],
               vehicle_id=pf24["vehicle_id"])["jobs"][0]["id"]
    from backend.services.stored import forget_derived

    forget_derived([jid])
    p = _files(settings, "events")[0]
    data = bytearray(p.read_bytes())
    data[len(data) // 2] ^= 0x01
    p.write_bytes(bytes(data))
    codes = [client.get(f"/api/events/{ev['id']}/channels/{k}") for k in range(1, 10)]
    r = next(r for r in codes if r.status_code != 200)
    assert r.status_code == 409 and f"event {ev['id']}" in r.json()["detail"]
    # the job's plot arrays are recomputed from the event: a clear 409 naming the event
    r = client.get(f"/api/jobs/{jid}/channels/accel_measured/A_x")
    assert r.status_code == 409 and f"event {ev['id']}" in r.json()["detail"]
    # its own stored results are intact and still served; it is not marked corrupt
    assert client.get(f"/api/jobs/{jid}/channels/drive/A_x").status_code == 200
    assert client.get(f"/api/jobs/{jid}").json()["status"] == "succeeded"
    # a new job on it fails with the reason instead of computing on damaged data
    b = _run(client, settings, kind="drivefile", event_ids=[ev["id"]],
             vehicle_id=pf24["vehicle_id"], options={"preset": "thesis"})
    j = client.get(f"/api/jobs/{b['jobs'][0]['id']}").json()
    assert j["status"] == "failed" and f"event {ev['id']}" in j["error"]


def test_low_disk_refuses_uploads_with_507_and_health_says_low(make_client, settings):
    client = make_client(min_free_mb=1e12)  # more than any disk has free
    r = upload_event(client, synthetic_dac_files(duration_s=5.0, fs_hz=128.0))
    assert r.status_code == 507 and "disk full" in r.json()["detail"]
    assert "VMAST_MIN_FREE_MB" in r.json()["detail"]
    assert not any(p.is_file() for p in (settings.data_dir / "events").rglob("*"))
    h = client.get("/api/health").json()
    assert h["disk"] == "low" and h["status"] == "degraded"


def test_recomputed_plot_arrays_equal_what_the_job_computed(client, settings, pf24):
    """The drive-file plot arrays and the motion are not stored: recomputed, bit-exact."""
    from backend.services.pipeline import PipelineInputs, run_pipeline
    from backend.services.stored import forget_derived

    ev = _event(client)
    jid = _run(client, settings, kind="full", event_ids=[ev["id"]],
               vehicle_id=pf24["vehicle_id"], powertrain_ids=[pf24["powertrain_id"]]
               )["jobs"][0]["id"]
    forget_derived([jid])
    veh, pt = pf24_texts()
    from backend.services.stored import load_event

    with session_scope(settings) as s:
        from backend.models import Event

        ecs = load_event(settings, s.get(Event, ev["id"]))
    ref = run_pipeline(PipelineInputs(kind="full", event=ecs, vehicle_toml=veh,
                                      powertrain_toml=pt))
    for group in ("accel_measured", "accel_reproduced", "euler", "flex", "motion", "loads",
                  "drive"):
        for c in ref.groups[group].channels:
            y = client.get(f"/api/jobs/{jid}/channels/{group}/{c.name}").json()["y"]
            assert np.array_equal(np.asarray(y), c.data), (group, c.name)


needs_mount = pytest.mark.skipif(os.geteuid() != 0 or shutil.which("mount") is None,
                                 reason="needs root to mount a small tmpfs (a real full disk)")


@needs_mount
def test_a_disk_filling_up_while_a_job_writes(make_client, tmp_path, db_url):
    """A real full file system (a 1 MB tmpfs): the job fails with the reason, its partial
    files are removed, the upload gets 507, health says ``disk: low``."""
    mnt = tmp_path / "small"
    mnt.mkdir()
    (tmp_path / "data").mkdir(exist_ok=True)  # the SQLite file stays on the big disk
    r = subprocess.run(["mount", "-t", "tmpfs", "-o", "size=1m", "tmpfs", str(mnt)],
                       capture_output=True, text=True)
    if r.returncode != 0:
        pytest.skip(f"cannot mount a tmpfs here: {r.stderr.strip()}")
    try:
        client = make_client(data_dir=mnt, min_free_mb=0.0)
        st = client.app.state.settings
        veh, pt = pf24_texts()
        vid = client.post("/api/vehicles", content=veh, headers=TOML).json()["id"]
        ev = _event(client)
        r = client.post("/api/jobs", json={"kind": "drivefile", "event_ids": [ev["id"]],
                                           "vehicle_id": vid})
        jid = r.json()["jobs"][0]["id"]
        free = shutil.disk_usage(mnt).free
        (mnt / "filler").write_bytes(b"\0" * max(0, free - 40_000))  # ~40 kB left
        run_job(st, jid, worker_id="t")
        j = client.get(f"/api/jobs/{jid}").json()
        assert j["status"] == "failed" and "disk full" in j["error"], j
        assert j["finished_at"] is not None  # ended, not "running" at 100 %
        assert not any(p.is_file() for p in (mnt / "results").rglob("*"))  # nothing partial
        # the write itself running out of space (another process filled the disk after the
        # check): StorageFull naming the file, and no temporary file left behind
        from backend.store import LocalStore, StorageFull

        with pytest.raises(StorageFull, match="no space left"):
            LocalStore(mnt).put("results/zz/big.vcg", b"\1" * 200_000)
        assert not any(p.is_file() for p in (mnt / "results").rglob("*"))
        st2 = st.model_copy(update={"min_free_mb": 0.5})
        from backend.store import disk_status

        assert disk_status(st2)["disk"] == "low"
        c2 = make_client(data_dir=mnt, min_free_mb=0.5)
        r = upload_event(c2, synthetic_dac_files(name="more", duration_s=5.0, fs_hz=128.0))
        assert r.status_code == 507 and "disk full" in r.json()["detail"]
        assert c2.get("/api/health").json()["disk"] == "low"
    finally:
        from backend.db import dispose_engines

        dispose_engines()
        subprocess.run(["umount", "-l", str(mnt)], capture_output=True)


def test_a_stalled_writer_does_not_hang_every_write(make_client, tmp_path, db_url):
    """A connection holding the write lock (a stalled writer: SQLite's single write lock, or a
    PostgreSQL transaction holding an EXCLUSIVE lock on the setups table): writes answer 503
    within ``db_busy_timeout_s`` (SQLite busy timeout, PostgreSQL lock_timeout) instead of
    hanging (30 s then 500 on SQLite, for ever on PostgreSQL); reads go on; then all is well."""
    client = make_client(db_busy_timeout_s=1.0)
    veh, _ = pf24_texts()
    assert client.post("/api/vehicles", content=veh, headers=TOML).status_code == 201
    if db_url.startswith("sqlite"):
        import sqlite3

        stalled = sqlite3.connect(db_url.removeprefix("sqlite:///"), timeout=1.0,
                                  isolation_level=None)
        stalled.execute("BEGIN IMMEDIATE")  # takes the write lock and sits on it
    else:
        import psycopg

        stalled = psycopg.connect(db_url.replace("postgresql+psycopg://", "postgresql://"))
        stalled.execute("LOCK TABLE setups IN EXCLUSIVE MODE")   # readers pass, writers wait
    try:
        t = time.monotonic()
        r = client.post("/api/vehicles", content=veh.replace("PF 2.4", "PF 2.4 b"),
                        headers=TOML)
        took = time.monotonic() - t
        assert r.status_code == 503 and "busy" in r.json()["detail"], r.text
        assert r.headers["retry-after"] == "2" and took < 10.0
        assert client.get("/api/vehicles").status_code == 200  # readers are not blocked
    finally:
        if db_url.startswith("sqlite"):
            stalled.execute("ROLLBACK")
        else:
            stalled.rollback()
        stalled.close()
    assert client.post("/api/vehicles", content=veh.replace("PF 2.4", "PF 2.4 c"),
                       headers=TOML).status_code == 201
    assert len(client.get("/api/vehicles").json()) == 2     # nothing half-stored


def test_results_written_by_older_versions_stay_readable_and_checked(client, settings, pf24):
    """A data directory from before the containers: NPZ result groups (float64, one member
    per channel) are served, bit-exact, and still checked against their hash."""
    from backend.storage import channelset_npz, write_file
    from vmast.io.channel import Channel, ChannelSet

    y = np.cumsum(np.random.default_rng(5).normal(size=3000))
    cs = ChannelSet([Channel(name="F_A_z", units="N", dt=1 / 512, data=y)], name="loads")
    data, meta = channelset_npz(cs)
    rel, h = write_file(settings.data_dir, "results", data, ".npz")
    with session_scope(settings) as s:
        job = Job(kind="shake", status="succeeded", options={}, finished_at=utcnow())
        s.add(job)
        s.flush()
        s.add(Result(job_id=job.id, group="loads", format="npz", path=rel, content_hash=h,
                     meta=meta))
        jid = job.id
    got = client.get(f"/api/jobs/{jid}/channels/loads/F_A_z").json()
    assert np.asarray(got["y"]).tobytes() == y.tobytes()
    env = client.get(f"/api/jobs/{jid}/channels/loads/F_A_z", params={"max_points": 100}).json()
    assert env["envelope"] and env["stats"]["max"] == y.max()
    assert client.get(f"/api/jobs/{jid}/usage").json()["bytes"] == len(data)
    p = settings.data_dir / rel
    p.write_bytes(p.read_bytes()[:-10] + b"0123456789")
    r = client.get(f"/api/jobs/{jid}/channels/loads/F_A_z")
    assert r.status_code == 409 and "does not match" in r.json()["detail"]
    assert client.delete(f"/api/jobs/{jid}").status_code == 200 and not p.exists()


def test_motion_can_be_stored_as_float32_instead(make_client):
    """``VMAST_STORE_MOTION=true``: the motion is a stored float32 group, equal to the
    recomputed float64 one to float32 precision."""
    client = make_client(store_motion=True)
    st = client.app.state.settings
    veh, pt = pf24_texts()
    vid = client.post("/api/vehicles", content=veh, headers=TOML).json()["id"]
    pid = client.post("/api/powertrains", content=pt, headers=TOML).json()["id"]
    ev = _event(client)
    jid = _run(client, st, kind="full", event_ids=[ev["id"]], vehicle_id=vid,
               powertrain_ids=[pid])["jobs"][0]["id"]
    groups = {r["group"]: r["format"] for r in client.get(f"/api/jobs/{jid}").json()["results"]}
    assert groups["motion"] == "vcg" and groups["euler"] == "derived"
    y = np.asarray(client.get(f"/api/jobs/{jid}/channels/motion/roll").json()["y"])
    from backend.services.stored import _recompute

    with session_scope(st) as s:
        ref = _recompute(st, s, s.get(Job, jid), "shake")["motion"]["roll"].data
    assert np.array_equal(y, ref.astype(np.float32).astype(np.float64))


def test_study_tables_and_bushing_test_files_are_stored_counted_and_reaped(client, settings,
                                                                          pf24):
    """The designs table of a study and the uploaded bushing-test files go through the
    storage interface like results: counted by /api/storage, kept by the orphan reaper while a
    row names them, and removed by it once no row does (past the grace period)."""
    from pathlib import Path

    from backend.models import MountTest, Study
    from backend.services.housekeeping import remove_orphans
    from tests.backend.test_studies_api import STUDY, wait_study

    tests_dir = Path(__file__).resolve().parents[2] / "examples" / "mount-tests"
    r = client.post("/api/mount-tests", files=[("files", ("rubber-z.csv", (
        tests_dir / "rubber-z.csv").read_bytes(), "text/csv"))])
    assert r.status_code == 201, r.text
    r = client.post("/api/studies", content=STUDY, headers=TOML)
    assert r.status_code == 202, r.text
    sid = r.json()["id"]
    assert wait_study(client, sid)["status"] == "succeeded"
    studies, tests = _files(settings, "studies"), _files(settings, "mount-tests")
    assert len(studies) == 1 and len(tests) == 1
    st = client.get("/api/storage").json()
    assert st["studies"] == {"files": 1, "bytes": _du(studies, "-b"),
                             "disk_bytes": _du(studies, "-B1")}
    assert st["mount_tests"]["files"] == 1 and st["mount_tests"]["bytes"] == _du(tests, "-b")
    # orphans of both kinds (a killed writer's leftovers), all files past the grace period
    orphans = [settings.data_dir / "studies" / "ab" / ("ab" + "2" * 62 + ".json"),
               settings.data_dir / "mount-tests" / "raw" / "cd" / ("cd" + "3" * 62 + ".csv")]
    for p in orphans:
        p.parent.mkdir(parents=True, exist_ok=True)
        p.write_bytes(b"{}")
    old = time.time() - 2 * settings.orphan_grace_s
    for p in (*orphans, *studies, *tests):
        os.utime(p, (old, old))
    with session_scope(settings) as s:
        removed = remove_orphans(settings, s)
    assert sorted(removed) == sorted(str(p.relative_to(settings.data_dir)) for p in orphans)
    assert all(p.exists() for p in (*studies, *tests))
    assert client.get(f"/api/studies/{sid}/designs").status_code == 200
    # once no row names them, they are orphans too
    with session_scope(settings) as s:
        s.execute(update(Study).values(result_path=None))
        for row in s.scalars(select(MountTest)):
            s.delete(row)
    with session_scope(settings) as s:
        removed = remove_orphans(settings, s)
    assert sorted(removed) == sorted(str(p.relative_to(settings.data_dir))
                                     for p in (*studies, *tests))
