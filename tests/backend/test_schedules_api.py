"""Schedules as setups, design variants (derived_from), parameter sets and the paired
comparison (``GET /api/compare?batch_id=…&schedule_id=…&baseline_design=…``).

The constant-amplitude check runs through stored job results whose loads are known sines:
the service must give the analytic numbers, and the same numbers as the Python API and the
command line on the same loads.
"""

from __future__ import annotations

import json

import numpy as np
import pytest

from backend.db import session_scope
from backend.models import Batch, Job, Result
from backend.storage import channelset_npz, write_file
from tests.backend.factories import pf24_texts, sine_dac_files, upload_event
from vmast.fatigue import FatigueSettings, load_schedule, schedule_damage
from vmast.io import ChannelSet, write_timeseries

TOML = {"Content-Type": "application/toml"}
S, N, R1, R2 = 1800.0, 40, 1200.0, 300.5
FORCES = ["F_A_z", "F_B_z", "F_C_x"]

SCHEDULE = f'''\
name = "two events"
equivalent_cycles = 2.0e6   # N_eq

[[events]]
event = "ev1"               # an event name
repeats = {R1}

[[events]]
event = "ev2"
repeats = {R2}
'''


def sine_cycles(range_: float, n: int, *, per_cycle: int = 16) -> np.ndarray:
    one = np.cos(2.0 * np.pi * np.arange(per_cycle) / per_cycle)
    one[0], one[per_cycle // 2] = 1.0, -1.0
    return 0.5 * range_ * np.concatenate([np.tile(one, n), [1.0]])


def sine_loads(scale: float) -> ChannelSet:
    x = sine_cycles(S * scale, N)
    return ChannelSet.from_array(np.column_stack([x, 0.5 * x, x + 300.0, 2 * x]),
                                 [*FORCES, "defl_A_z"], ["N", "N", "N", "mm"], 1 / 512,
                                 name="loads")


def add_succeeded_jobs(settings, combos, *, options=None, params_id=None, vehicle_id=None):
    """A batch of succeeded ``full`` jobs whose ``loads`` results are the given ChannelSets.

    ``combos``: [(event_id, powertrain_id, loads)]. Returns (batch id, job ids)."""
    opts = options or {"fatigue": {"k": 5.0, "ref": 100.0}}
    with session_scope(settings) as s:
        batch = Batch(kind="full", options=opts)
        s.add(batch)
        s.flush()
        ids = []
        for ev_id, pt_id, loads in combos:
            job = Job(batch_id=batch.id, kind="full", event_id=ev_id, powertrain_id=pt_id,
                      vehicle_id=vehicle_id, params_id=params_id, options=opts,
                      status="succeeded", progress=1.0, message="done")
            s.add(job)
            s.flush()
            data, meta = channelset_npz(loads)
            rel, h = write_file(settings.data_dir, "results", data, ".npz")
            s.add(Result(job_id=job.id, group="loads", format="npz", path=rel, content_hash=h,
                         meta=meta))
            ids.append(job.id)
        return batch.id, ids


@pytest.fixture
def two_by_two(client, settings):
    """2 events × 2 designs (basic, and a soft variant derived from it) with sine loads:
    the soft design carries 0.5 × the loads on ev1 and 0.8 × on ev2."""
    _, pt = pf24_texts()
    basic = client.post("/api/powertrains", content=pt, headers=TOML).json()
    soft = client.post("/api/powertrains", content=pt, headers=TOML,
                       params={"derived_from": basic["id"], "name": "PF 2.4 soft"}).json()
    evs = {n: upload_event(client, sine_dac_files(name=n, n_channels=2), name=n).json()
           for n in ("ev1", "ev2")}
    loads = {("ev1", basic["id"]): sine_loads(1.0), ("ev2", basic["id"]): sine_loads(1.0),
             ("ev1", soft["id"]): sine_loads(0.5), ("ev2", soft["id"]): sine_loads(0.8)}
    bid, jids = add_succeeded_jobs(settings, [(evs[e]["id"], p, cs)
                                              for (e, p), cs in loads.items()])
    sched = client.post("/api/schedules", content=SCHEDULE, headers=TOML)
    assert sched.status_code == 201, sched.text
    return {"basic": basic, "soft": soft, "events": evs, "loads": loads, "batch_id": bid,
            "job_ids": jids, "schedule": sched.json()}


def test_schedules_are_setups(client):
    r = client.post("/api/schedules", content=SCHEDULE, headers=TOML)
    assert r.status_code == 201, r.text
    sch = r.json()
    assert sch["kind"] == "schedule" and sch["name"] == "two events" and sch["version"] == 1
    assert sch["toml"] == SCHEDULE  # verbatim, comments kept
    assert sch["data"]["events"] == [{"event": "ev1", "repeats": R1},
                                     {"event": "ev2", "repeats": R2}]
    assert sch["data"]["equivalent_cycles"] == 2.0e6 and sch["data"]["combine"] == "sum"
    assert [x["id"] for x in client.get("/api/schedules").json()] == [sch["id"]]
    assert client.get(f"/api/schedules/{sch['id']}").json()["data"] == sch["data"]
    j = client.post("/api/schedules", json={"name": "j", "events": [{"event": "a",
                                                                      "repeats": 2}]})
    assert j.status_code == 201 and j.json()["data"]["events"][0]["repeats"] == 2.0
    # kinds stay apart
    assert client.get(f"/api/powertrains/{sch['id']}").status_code == 404


@pytest.mark.parametrize("body, match", [
    ('name = "x"\nevents = []\n', "at least one event"),
    ('name = "x"\n[[events]]\nevent = "a"\nrepeats = 0\n', "events[0].repeats = 0"),
    ('name = "x"\n[[events]]\nevent = "a"\nrepeats = nan\n', "events[0].repeats = nan"),
    ('name = "x"\n[[events]]\nevent = "a"\nrepeats = 1\n[[events]]\nevent = "a"\nrepeats = 2\n',
     "event 'a' is listed twice"),
    ('name = "x"\ncombine = "concatenate"\n[[events]]\nevent = "a"\nrepeats = 1.5\n',
     "events[0].repeats = 1.5"),
])
def test_bad_schedules_are_refused_naming_key_and_value(client, body, match):
    r = client.post("/api/schedules", content=body, headers=TOML)
    assert r.status_code == 422
    assert match in r.json()["detail"]
    assert client.get("/api/schedules").json() == []


def test_design_variants_and_versions(client):
    _, pt = pf24_texts()
    basic = client.post("/api/powertrains", content=pt, headers=TOML).json()
    v2 = client.post("/api/powertrains", content=pt, headers=TOML,
                     params={"parent_id": basic["id"]}).json()
    assert (v2["root_id"], v2["version"], v2["derived_from_id"]) == (basic["id"], 2, None)
    soft = client.post("/api/powertrains", content=pt, headers=TOML,
                       params={"derived_from": v2["id"], "name": "PF 2.4 soft"})
    assert soft.status_code == 201, soft.text
    soft = soft.json()
    assert soft["name"] == "PF 2.4 soft" and soft["version"] == 1
    assert soft["root_id"] == soft["id"] and soft["derived_from_id"] == v2["id"]
    assert soft["parent_id"] is None
    same = client.post("/api/powertrains", content=pt, headers=TOML,
                       params={"derived_from": basic["id"]})
    assert same.status_code == 422 and "needs its own name" in same.json()["detail"]
    both = client.post("/api/powertrains", content=pt, headers=TOML,
                       params={"derived_from": basic["id"], "parent_id": basic["id"],
                               "name": "x"})
    assert both.status_code == 422 and "not both" in both.json()["detail"]
    assert client.post("/api/powertrains", content=pt, headers=TOML,
                       params={"derived_from": 9999, "name": "x"}).status_code == 404


def test_parameter_choices_resolve_to_keys(client):
    r = client.post("/api/drivefile-params", content='preset = "accurate"\n', headers=TOML)
    thesis_own = client.post("/api/drivefile-params",
                             content='preset = "thesis"\nlowpass_hz = 40.0\n', headers=TOML)
    choices = {c["choice"]: c for c in client.get("/api/parameter-sets").json()}
    assert choices[""]["key"] == choices["preset:accurate"]["key"]
    assert choices[""]["label"] == "accurate preset (default)"
    assert choices[str(r.json()["id"])]["key"] == choices["preset:accurate"]["key"]
    assert choices[str(r.json()["id"])]["key"] == r.json()["content_hash"]
    assert choices["preset:thesis"]["key"] != choices["preset:accurate"]["key"]
    assert choices[str(thesis_own.json()["id"])]["key"] != choices["preset:thesis"]["key"]


def test_constant_amplitude_through_the_service_equals_api_and_cli(client, two_by_two,
                                                                   tmp_path):
    t = two_by_two
    r = client.get("/api/compare", params={"batch_id": t["batch_id"],
                                           "schedule_id": t["schedule"]["id"],
                                           "baseline_design": t["basic"]["id"]})
    assert r.status_code == 200, r.text
    cmp = r.json()
    assert cmp["mode"] == "paired" and cmp["settings"]["k"] == 5.0
    assert cmp["schedule"]["equivalent_cycles"] == 2.0e6 and cmp["schedule"]["id"] == \
        t["schedule"]["id"]
    (g,) = cmp["groups"]
    assert [d["powertrain_id"] for d in g["designs"]] == [t["basic"]["id"], t["soft"]["id"]]
    assert g["designs"][1]["derived_from_id"] == t["basic"]["id"]
    rows = {row["powertrain_id"]: row for row in g["schedule"]}
    k, ref, n_eq = 5.0, 100.0, 2.0e6
    base = rows[t["basic"]["id"]]["channels"]["F_A_z"]
    assert base["damage"] == pytest.approx((R1 + R2) * N * (S / ref) ** k, rel=1e-12)
    assert base["del"] == pytest.approx(S * ((R1 + R2) * N / n_eq) ** (1 / k), rel=1e-9)
    assert base["shares"]["ev1"] == pytest.approx(100 * R1 / (R1 + R2), rel=1e-12)
    assert base["shares"]["ev2"] == pytest.approx(100 * R2 / (R1 + R2), rel=1e-12)
    assert base["units"] == "N" and base["ratio_del"] == 1.0
    assert set(rows[t["basic"]["id"]]["channels"]) == set(FORCES)  # mount forces only
    soft = rows[t["soft"]["id"]]["channels"]["F_A_z"]
    want = (R1 * 0.5 ** k + R2 * 0.8 ** k) / (R1 + R2)
    assert soft["ratio_damage"] == pytest.approx(want, rel=1e-12)
    assert soft["ratio_del"] == pytest.approx(want ** (1 / k), rel=1e-12)

    # the Python API and the command line on the same loads give the same numbers
    sched = load_schedule(text=SCHEDULE)
    fs = FatigueSettings(k=5.0, ref=100.0)
    basic_loads = {e: t["loads"][(e, t["basic"]["id"])].select(FORCES) for e in ("ev1", "ev2")}
    api = schedule_damage(basic_loads, sched, fs).to_dict()["channels"]
    (tmp_path / "sched.toml").write_text(SCHEDULE, encoding="utf-8")
    for e, cs in basic_loads.items():
        write_timeseries(tmp_path / f"{e}_loads.rsp", cs)
    from vmast.cli import main

    assert main(["schedule", str(tmp_path / "sched.toml"), "--loads", str(tmp_path), "--k", "5",
                 "--ref", "100", "--json", str(tmp_path / "cli.json")]) == 0
    cli = json.loads((tmp_path / "cli.json").read_text())["channels"]
    # (bit for bit: the RPC III file holds float32, but the sines' reversals are exact in it)
    for ch in FORCES:
        svc = rows[t["basic"]["id"]]["channels"][ch]
        for key in ("damage", "del", "shares", "events"):
            assert svc[key] == api[ch][key] == cli[ch][key], (ch, key)

    # per event: each design against the baseline on the same event, never across events
    per = {(p["event"], p["powertrain_id"]): p for p in g["per_event"]}
    assert len(per) == 4
    for ev, f in (("ev1", 0.5), ("ev2", 0.8)):
        c = per[(ev, t["soft"]["id"])]["channels"]["F_A_z"]
        assert c["ratio_del"] == pytest.approx(f, rel=1e-12)
        assert c["ratio_damage"] == pytest.approx(f ** k, rel=1e-12)
        assert per[(ev, t["basic"]["id"])]["channels"]["F_A_z"]["ratio_del"] == 1.0
    assert cmp["axes"]["varies"] == ["design"]
    cols = {c["powertrain_id"]: c for c in cmp["columns"]}
    assert cols[t["soft"]["id"]]["varies"] == ["design"] and cols[t["basic"]["id"]]["baseline"]
    # the schedule is now used: immutable, an edit makes a new version
    r = client.put(f"/api/schedules/{t['schedule']['id']}", content=SCHEDULE.replace("1200",
                                                                                    "1300"),
                   headers=TOML)
    assert r.status_code == 201 and r.json()["version"] == 2


def test_paired_without_schedule_and_by_job_ids(client, two_by_two):
    t = two_by_two
    cmp = client.get("/api/compare", params={"job_ids": ",".join(map(str, t["job_ids"])),
                                             "baseline_design": t["soft"]["id"]}).json()
    assert cmp["schedule"]["implied"] and cmp["schedule"]["name"] == "each event once"
    (g,) = cmp["groups"]
    assert g["baseline_powertrain_id"] == t["soft"]["id"]
    rows = {row["powertrain_id"]: row for row in g["schedule"]}
    # each event once: shares are those of the two events' damages
    b = rows[t["basic"]["id"]]["channels"]["F_B_z"]
    assert b["shares"]["ev1"] == pytest.approx(50.0, rel=1e-12)
    assert b["ratio_del"] == pytest.approx((2 / (0.5 ** 5 + 0.8 ** 5)) ** 0.2, rel=1e-12)
    # the old form keeps working
    old = client.get("/api/compare", params={"job_ids": f"{t['job_ids'][0]},{t['job_ids'][1]}"})
    assert old.status_code == 200 and "baseline_job_id" in old.json()


def test_parameter_sets_and_vehicles_are_never_divided(client, settings, two_by_two):
    t = two_by_two
    # the same designs and events once more under the thesis preset: a second group
    thesis = {"fatigue": {"k": 5.0, "ref": 100.0}, "preset": "thesis"}
    bid, _ = add_succeeded_jobs(settings, [(t["events"][e]["id"], p, sine_loads(3.0))
                                           for e in ("ev1", "ev2")
                                           for p in (t["basic"]["id"], t["soft"]["id"])],
                                options=thesis)
    cmp = client.get("/api/compare", params={"batch_id": f"{t['batch_id']},{bid}",
                                             "schedule_id": t["schedule"]["id"]}).json()
    assert len(cmp["groups"]) == 2
    assert [g["parameter_set"]["label"] for g in cmp["groups"]] == [
        "accurate preset (default)", "thesis preset"]
    assert cmp["axes"]["varies"] == ["design", "parameter_set"]
    g2 = cmp["groups"][1]
    # within the thesis group the designs carry the same loads: every ratio is 1, i.e. the
    # thesis loads (3 × larger) were never divided by the default-preset ones
    for row in g2["schedule"]:
        assert row["channels"]["F_A_z"]["ratio_del"] == pytest.approx(1.0, rel=1e-12)
    for p in g2["per_event"]:
        assert p["channels"]["F_A_z"]["ratio_damage"] == pytest.approx(1.0, rel=1e-12)


def test_paired_errors(client, settings, two_by_two):
    t = two_by_two
    other = client.post("/api/schedules", content='name = "x"\n[[events]]\nevent = "ev9"\n'
                                                  'repeats = 1\n', headers=TOML).json()
    r = client.get("/api/compare", params={"batch_id": t["batch_id"], "schedule_id": other["id"]})
    assert r.status_code == 422
    assert "events[0].event = 'ev9'" in r.json()["detail"] and "ev1 (id" in r.json()["detail"]
    # a design without a job on a scheduled event
    bid, _ = add_succeeded_jobs(settings, [(t["events"]["ev1"]["id"], t["basic"]["id"],
                                            sine_loads(1.0)),
                                           (t["events"]["ev1"]["id"], t["soft"]["id"],
                                            sine_loads(1.0)),
                                           (t["events"]["ev2"]["id"], t["basic"]["id"],
                                            sine_loads(1.0))])
    r = client.get("/api/compare", params={"batch_id": bid, "schedule_id": t["schedule"]["id"]})
    assert r.status_code == 422
    assert "PF 2.4 soft" in r.json()["detail"] and "'ev2'" in r.json()["detail"]
    r = client.get("/api/compare", params={"batch_id": t["batch_id"], "baseline_design": 9999})
    assert r.status_code == 422 and "baseline_design = 9999" in r.json()["detail"]
    assert client.get("/api/compare", params={"batch_id": t["batch_id"],
                                              "schedule_id": 9999}).status_code == 404
    assert client.get("/api/compare", params={"batch_id": 9999}).status_code == 404
    assert client.get("/api/compare", params={"batch_id": "x"}).status_code == 422


def test_a_database_of_an_older_version_gets_the_new_column(make_settings, tmp_path, db_url):
    """``setups.derived_from_id`` is new: an existing database without it is upgraded in
    place when the service starts (nullable columns are added, nothing else changes)."""
    from sqlalchemy import MetaData, Table, create_engine, inspect, text

    from backend.db import create_all, get_engine
    from backend.models import Setup

    if db_url.startswith("sqlite"):
        db_url = f"sqlite:///{(tmp_path / 'old.db').as_posix()}"
        old = create_engine(db_url)
        md = MetaData()
        Table("setups", md, *[c._copy() for c in Setup.__table__.columns
                              if c.name not in ("derived_from_id", "parent_id")])
        md.create_all(old)
    else:
        old = create_engine(db_url)
        with old.begin() as c:
            c.execute(text("ALTER TABLE setups DROP COLUMN derived_from_id"))
    with old.begin() as c:
        c.execute(text("INSERT INTO setups (kind, name, version, toml, content_hash, used, "
                       "created_at) "
                       "VALUES ('schedule', 'old', 1, 'x', 'h', false, CURRENT_TIMESTAMP)"))
    old.dispose()
    settings = make_settings(database_url=db_url)
    assert "derived_from_id" not in {c["name"] for c in
                                     inspect(get_engine(settings)).get_columns("setups")}
    create_all(settings)
    eng = get_engine(settings)
    assert "derived_from_id" in {c["name"] for c in inspect(eng).get_columns("setups")}
    with eng.begin() as c:
        assert c.execute(text("SELECT name, derived_from_id FROM setups")).all() == [("old", None)]
    create_all(settings)  # idempotent


def test_each_event_once_leaves_out_events_a_design_did_not_run(client, settings, two_by_two):
    t = two_by_two
    ev3 = upload_event(client, sine_dac_files(name="ev3", n_channels=2), name="ev3").json()
    bid, _ = add_succeeded_jobs(settings, [(t["events"]["ev1"]["id"], t["basic"]["id"],
                                            sine_loads(1.0)),
                                           (t["events"]["ev1"]["id"], t["soft"]["id"],
                                            sine_loads(0.5)),
                                           (ev3["id"], t["basic"]["id"], sine_loads(1.0))])
    cmp = client.get("/api/compare", params={"batch_id": bid}).json()
    assert [e["event"] for e in cmp["schedule"]["events"]] == ["ev1"]
    assert any("ev3 is left out" in w and "PF 2.4 soft" in w for w in cmp["warnings"])
    (g,) = cmp["groups"]
    soft = next(r for r in g["schedule"] if r["powertrain_id"] == t["soft"]["id"])
    assert soft["channels"]["F_A_z"]["ratio_del"] == pytest.approx(0.5, rel=1e-12)
    # per event, ev3 is still shown for the design that ran it
    assert {(p["event"], p["powertrain_id"]) for p in g["per_event"]} == {
        ("ev1", t["basic"]["id"]), ("ev1", t["soft"]["id"]), ("ev3", t["basic"]["id"])}
