"""Bad study files are refused with one error naming the key and the value."""

from __future__ import annotations

import tomllib
from pathlib import Path

import pytest

from vmast.errors import ConfigError
from vmast.studies import StudyProblem, load_study, run_study

EX = Path(__file__).resolve().parents[2] / "examples" / "pf24"
BASE = tomllib.loads((EX / "powertrain.toml").read_text())

GOOD_VAR = '[[variables]]\npath = "mounts.A.stiffness_n_per_mm[2]"\nmin = 1000.0\nmax = 4000.0\n'
GOOD_OBJ = '[[objectives]]\nkind = "frequency"\nmode = 1\ntarget_hz = 9.0\n'


def problem(text: str) -> StudyProblem:
    return StudyProblem(load_study("s.toml", text=text), BASE, label="pt.toml",
                        study_label="s.toml")


def refused(text: str) -> str:
    with pytest.raises(ConfigError) as e:
        problem(text)
    return str(e.value)


def test_issue_example_is_accepted_verbatim():
    text = (Path(__file__).parent / "data" / "issue_example.toml").read_text()
    spec = load_study("issue.toml", text=text)
    assert spec.sampling.method == "grid" and spec.sampling.points == 21
    assert spec.optimise is not None and spec.optimise.population == 20
    assert [v.path for v in spec.variables] == ["mounts.A.stiffness_n_per_mm[2]",
                                                "mounts.B.stiffness_n_per_mm[2]"]
    assert spec.n_samples == 441


def test_unknown_path_names_it():
    msg = refused(GOOD_OBJ + GOOD_VAR.replace("mounts.A.", "mounts.D."))
    assert "variables[0].path" in msg and "'mounts.D.stiffness_n_per_mm[2]'" in msg
    assert "no key 'D'" in msg and "A, B, C" in msg


def test_index_out_of_range_names_it():
    msg = refused(GOOD_OBJ + GOOD_VAR.replace("[2]", "[3]"))
    assert "variables[0].path" in msg and "index [3] is out of range" in msg


def test_non_numeric_path_is_refused():
    msg = refused(GOOD_OBJ + GOOD_VAR.replace("stiffness_n_per_mm[2]", "location_mm"))
    assert "'mounts.A.location_mm'" in msg and "list of 3 values" in msg and "not a number" in msg
    msg = refused(GOOD_OBJ + GOOD_VAR.replace("mounts.A.stiffness_n_per_mm[2]", "name"))
    assert "'name'" in msg and "not a number" in msg


def test_min_not_below_max():
    msg = refused(GOOD_OBJ + GOOD_VAR.replace("min = 1000.0", "min = 4000.0"))
    assert "variables[0].max = 4000.0" in msg and "must be above min = 4000.0" in msg


def test_log_scale_needs_positive_min():
    msg = refused(GOOD_OBJ + GOOD_VAR.replace("min = 1000.0", "min = 0.0")
                  + 'scale = "log"\n')
    assert "variables[0].scale = 'log'" in msg and "positive min" in msg


def test_unknown_objective():
    msg = refused(GOOD_VAR + '[[objectives]]\nkind = "stiffness"\n')
    assert "objectives[0].kind = 'stiffness'" in msg and "unknown objective kind" in msg


def test_unknown_key():
    msg = refused(GOOD_VAR + GOOD_OBJ + "[sampling]\nmethod = \"grid\"\npointz = 3\n")
    assert "sampling.pointz" in msg and "unknown key" in msg


def test_del_objective_without_schedule():
    p = problem(GOOD_VAR + '[[objectives]]\nkind = "del"\nchannel = "F_A_z"\n')
    with pytest.raises(ConfigError) as e:
        run_study(p)
    assert "objectives[0].kind = \"del\" needs a schedule" in str(e.value)


def test_de_with_two_objectives_is_refused():
    msg = refused(GOOD_VAR + GOOD_OBJ + '[[objectives]]\nkind = "decoupling"\n'
                  'direction = "roll"\n[optimise]\nmethod = "differential_evolution"\n')
    assert "optimise.method" in msg.replace("optimise: ", "") or "nsga2" in msg


def test_link_with_zero_baseline():
    msg = refused(GOOD_OBJ + GOOD_VAR + 'link = ["mounts.A.rotational_stiffness_n_mm_per_deg[0]"]\n')
    # the baseline file has no rotational stiffness: the path does not exist
    assert "variables[0].link[0]" in msg
