"""Stage 2 on the command line: DEL objectives from drive files computed once per event,
every design passing stage 1 shaken over every event of the schedule."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from vmast.cli import main
from vmast.config import load_powertrain, load_vehicle
from vmast.drivefile import make_drive_file
from vmast.fatigue import pseudo_damage
from vmast.io import read_event
from vmast.shaking import shake
from vmast.synthetic import make_event, write_event

ROOT = Path(__file__).resolve().parents[2]
PT = ROOT / "examples" / "pf24" / "powertrain.toml"
REPEATS = {"ride": 300.0, "pothole": 40.0}


@pytest.fixture(scope="module")
def events(tmp_path_factory) -> Path:
    d = tmp_path_factory.mktemp("events")
    for i, name in enumerate(REPEATS):
        write_event(d, make_event(duration_s=8.0, fs_hz=256.0, seed=11 + i), name=name)
    (d / "schedule.toml").write_text(
        'name = "short life"\nequivalent_cycles = 1.0e6\n'
        + "".join(f'[[events]]\nevent = "{n}"\nrepeats = {r}\n' for n, r in REPEATS.items()))
    return d


def test_del_objective_cli(events, tmp_path, monkeypatch):
    import vmast.drivefile as df

    calls = []
    real = df.make_drive_file

    def counting(ev, *a, **k):
        calls.append(ev.name)
        return real(ev, *a, **k)

    monkeypatch.setattr(df, "make_drive_file", counting)
    study = tmp_path / "s.toml"
    study.write_text(f"""
name = "del"
powertrain = "{PT.as_posix()}"
seed = 2
[[variables]]
path = "mounts.A.stiffness_n_per_mm[2]"
min = 1000.0
max = 4000.0
[sampling]
method = "grid"
points = 4
[[objectives]]
kind = "del"
channel = "F_A_z"
[[objectives]]
kind = "frequency"
mode = 1
target_hz = 18.0
[[constraints]]
kind = "frequency_band"
max_hz = 52.0
[fatigue]
k = 5.0
ref = 100.0
""")
    out = tmp_path / "out"
    rc = main(["study", str(study), "--out", str(out), "--schedule",
               str(events / "schedule.toml"), "--vehicle", str(events / "vehicle.toml"),
               "--events", str(events)])
    assert rc == 0
    assert sorted(calls) == sorted(REPEATS)  # one drive file per event, for all designs
    d = json.loads((out / "study.json").read_text())
    shaken = [x for x in d["designs"] if x["del"] is not None]
    stage1_fail = [x for x in d["designs"] if any(v > 0 for v in x["violations"])]
    assert stage1_fail, "the band constraint should exclude the stiffest design(s)"
    assert len(shaken) == 4 - len(stage1_fail)
    for x in stage1_fail:
        assert x["del"] is None and not x["feasible"] and x["objectives"][0] is None
    # the DEL of each shaken design from the equations: D = Σ r_e Σ n (S/ref)^k,
    # DEL = ref (D / N_eq)^(1/k), with the design's loads shaken here independently
    veh = load_vehicle(events / "vehicle.toml")
    drives = {n: make_drive_file(read_event(events, name=n), veh).drive for n in REPEATS}
    base = load_powertrain(PT)
    for x in shaken:
        kz = x["variables"]["mounts.A.stiffness_n_per_mm[2]"]
        mounts = dict(base.mounts)
        mounts["A"] = mounts["A"].model_copy(
            update={"stiffness_n_per_mm": (2000.0, 2000.0, kz)})
        pt = base.model_copy(update={"mounts": mounts})
        D = sum(r * pseudo_damage(shake(drives[n], pt).loads["F_A_z"].data, k=5.0, ref=100.0)
                for n, r in REPEATS.items())
        assert x["objectives"][0] == pytest.approx(100.0 * (D / 1e6) ** 0.2, rel=1e-9)
        assert x["del"]["F_A_z"]["units"] == "N"
    assert d["best"] and all(d["designs"][i]["feasible"] for i in d["best"])
    # the baseline (2000 N/mm, also grid point 2) is shaken with the designs: same DEL
    same = next(x for x in d["designs"] if x["variables"]["mounts.A.stiffness_n_per_mm[2]"]
                == 2000.0)
    assert d["baseline"]["objectives"][0] == same["objectives"][0]
    assert d["baseline"]["del"]["F_A_z"]["del"] == same["del"]["F_A_z"]["del"]


def test_del_objective_needs_schedule_vehicle_events(tmp_path, capsys):
    study = tmp_path / "s.toml"
    study.write_text(f"""
powertrain = "{PT.as_posix()}"
[[variables]]
path = "mounts.A.stiffness_n_per_mm[2]"
min = 1000.0
max = 4000.0
[[objectives]]
kind = "del"
channel = "F_A_z"
""")
    assert main(["study", str(study), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert "objectives[0].kind = \"del\" needs a schedule" in err
    assert "--schedule S.toml" in err and "--events DIR" in err


def test_schedule_event_missing_from_events(events, tmp_path, capsys):
    sched = tmp_path / "sched.toml"
    sched.write_text('name = "x"\n[[events]]\nevent = "ride"\nrepeats = 1.0\n'
                     '[[events]]\nevent = "kerb"\nrepeats = 2.0\n')
    study = tmp_path / "s.toml"
    study.write_text(f"""
powertrain = "{PT.as_posix()}"
[[variables]]
path = "mounts.A.stiffness_n_per_mm[2]"
min = 1000.0
max = 4000.0
[[objectives]]
kind = "del"
channel = "F_A_z"
""")
    assert main(["study", str(study), "--out", str(tmp_path / "o"), "--schedule", str(sched),
                 "--vehicle", str(events / "vehicle.toml"), "--events", str(events)]) == 2
    err = capsys.readouterr().err
    assert "events[1].event = 'kerb'" in err and "pothole, ride" in err
