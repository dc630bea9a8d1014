"""Acceptance of the design studies (stage 1): grid vs an independent brute force, the
optimiser vs a fine brute-force search, seeds, infeasible studies, the CLI's files."""

from __future__ import annotations

import json
import tomllib
from pathlib import Path

import numpy as np
import pytest

from tests.studies.independent_modes import independent_frequencies
from vmast.cli import main
from vmast.config import load_powertrain
from vmast.studies import StudyProblem, load_study, run_study
from vmast.studies.fastmodes import fast_modes
from vmast.studies.variables import apply_design

ROOT = Path(__file__).resolve().parents[2]
PT = ROOT / "examples" / "pf24" / "powertrain.toml"
BASE = tomllib.loads(PT.read_text())

TWO_VARS = f"""
name = "two rates"
seed = 1
powertrain = "{PT.as_posix()}"
[[variables]]
path = "mounts.A.stiffness_n_per_mm[2]"
min = 1000.0
max = 4000.0
[[variables]]
path = "mounts.B.stiffness_n_per_mm[2]"
min = 1000.0
max = 4000.0
"""


def study(text: str) -> StudyProblem:
    return StudyProblem(load_study("s.toml", text=text), BASE, label=str(PT))


def test_grid_best_equals_independent_brute_force():
    target = 17.5  # f1 crosses 17.5 Hz inside the box: an interior best
    p = study(TWO_VARS + f"""
[sampling]
method = "grid"
points = 11
[[objectives]]
kind = "frequency"
mode = 1
target_hz = {target}
""")
    res = run_study(p)
    assert len(res.designs) == 121
    # brute force over the same grid, modes from the independent solver
    axis = np.linspace(1000.0, 4000.0, 11)
    brute = []
    for a in axis:
        for b in axis:
            d = apply_design(BASE, p.variables, [a, b])
            brute.append((abs(independent_frequencies(d)[0] - target), a, b))
    obj, a, b = min(brute)
    assert len(res.best) == 1
    best = res.designs[res.best[0]]
    assert best.values == [a, b]  # exactly the same grid point
    assert best.objectives[0] == pytest.approx(obj, abs=1e-6)
    # and every design's objective agrees with the independent solver
    for d, (o, a_, b_) in zip(res.designs, brute, strict=True):
        assert d.values == [a_, b_]
        assert d.objectives[0] == pytest.approx(o, abs=1e-6)


def _fine_brute_force(p: StudyProblem, k: int) -> float:
    """min of objective k over a 21x21 grid refined twice around its best point."""
    lo, hi = np.zeros(2), np.ones(2)
    best = (np.inf, None)
    for _ in range(3):
        us = np.linspace(lo[0], hi[0], 21)
        vs = np.linspace(lo[1], hi[1], 21)
        for u in us:
            for v in vs:
                d, _ = p.stage1([u, v], index=0, source="sample")
                if d.objectives[k] < best[0]:
                    best = (d.objectives[k], np.array([u, v]))
        w = (hi - lo) / 10
        lo = np.clip(best[1] - w, 0, 1)
        hi = np.clip(best[1] + w, 0, 1)
    return best[0]


@pytest.mark.parametrize("target", [17.5, 14.0])
def test_differential_evolution_reaches_fine_brute_force_optimum(target):
    # 17.5 Hz: reachable (optimum 0 on a curve); 14 Hz: below the box (optimum at a corner)
    p = study(TWO_VARS + f"""
[sampling]
method = "lhs"
points = 10
[[objectives]]
kind = "frequency"
mode = 1
target_hz = {target}
[optimise]
method = "differential_evolution"
generations = 30
population = 20
""")
    res = run_study(p)
    best = res.designs[res.best[0]]
    ref = _fine_brute_force(p, 0)
    assert best.objectives[0] <= ref + 1e-3
    assert best.source == "optimise"
    # the best design's value is what an independent solve of that design gives
    f = independent_frequencies(p.design_dict(best.values))[0]
    assert abs(f - target) == pytest.approx(best.objectives[0], abs=1e-6)


def test_same_seed_same_json_different_seed_different_sample(tmp_path):
    text = TWO_VARS.replace("seed = 1", "seed = {seed}") + """
[sampling]
method = "lhs"
points = 12
[[objectives]]
kind = "frequency"
mode = 1
target_hz = 17.0
[[objectives]]
kind = "decoupling"
direction = "tra"
[optimise]
method = "nsga2"
generations = 3
population = 8
"""
    outs = []
    for i, seed in enumerate([5, 5, 6]):
        f = tmp_path / f"s{i}.toml"
        f.write_text(text.replace("{seed}", str(seed)))
        assert main(["study", str(f), "--out", str(tmp_path / f"o{i}")]) == 0
        outs.append((tmp_path / f"o{i}" / "study.json").read_bytes())
    assert outs[0] == outs[1]
    a, c = json.loads(outs[0]), json.loads(outs[2])
    va = [d["variables"] for d in a["designs"] if d["source"] == "sample"]
    vc = [d["variables"] for d in c["designs"] if d["source"] == "sample"]
    assert va != vc and len(va) == len(vc) == 12
    # lhs: one design per stratum of each variable
    for path in va[0]:
        u = sorted((d[path] - 1000.0) / 3000.0 for d in va)
        assert [int(x * 12) for x in u] == list(range(12))


def test_cli_files_and_best_design_loads_in_shake(tmp_path):
    f = tmp_path / "s.toml"
    f.write_text(TWO_VARS + """
[[variables]]
path = "mounts.C.stiffness_n_per_mm[0]"
min = 500.0
max = 5000.0
scale = "log"
link = ["mounts.C.damping_n_s_per_mm[0]"]
[sampling]
method = "sobol"
points = 16
[[objectives]]
kind = "decoupling"
direction = "roll"
[[objectives]]
kind = "frequency"
mode = 1
target_hz = 16.0
[[constraints]]
kind = "frequency_band"
min_hz = 5.0
max_hz = 60.0
""")
    out = tmp_path / "out"
    assert main(["study", str(f), "--out", str(out)]) == 0
    d = json.loads((out / "study.json").read_text())
    assert set(d) >= {"designs", "best", "settings"}
    assert len(d["designs"]) == 16 and d["best"]
    for k in d["designs"]:
        assert set(k) >= {"variables", "objectives", "feasible"}
    front = [d["designs"][i]["objectives"] for i in d["best"]]
    # Pareto set: no member dominates another
    for a in front:
        for b in front:
            assert not (all(x <= y for x, y in zip(a, b, strict=True))
                        and any(x < y for x, y in zip(a, b, strict=True)))
    csv = (out / "study.csv").read_text().splitlines()
    assert len(csv) == 17 and csv[0].startswith("index,source,generation,mounts.A")
    files = sorted(out.glob("best_*.toml"))
    assert len(files) == len(d["best"])
    pt = load_powertrain(files[0])
    des = d["designs"][d["best"][0]]
    c = des["variables"]["mounts.C.stiffness_n_per_mm[0]"]
    assert pt.mounts["C"].stiffness_n_per_mm[0] == c
    assert pt.mounts["C"].damping_n_s_per_mm[0] == pytest.approx(15.0 * c / 2000.0)  # linked
    assert c >= 500.0 and c <= 5000.0
    np.testing.assert_allclose(fast_modes(pt).frequencies_hz, des["modal"]["frequencies_hz"],
                               rtol=1e-12)
    # the best design shakes
    from vmast.shaking import shake
    from vmast.synthetic import make_event
    drive = make_event(duration_s=6.0, fs_hz=256.0, seed=1).truth_drive
    r = shake(drive, pt)
    assert np.all(np.isfinite(r.loads["F_A_z"].data))


def test_infeasible_everywhere_is_reported(tmp_path, capsys):
    f = tmp_path / "s.toml"
    f.write_text(TWO_VARS + """
[sampling]
method = "grid"
points = 3
[[objectives]]
kind = "frequency"
mode = 1
target_hz = 9.0
[[constraints]]
kind = "frequency_band"
min_hz = 6.0
max_hz = 25.0
""")
    out = tmp_path / "out"
    assert main(["study", str(f), "--out", str(out)]) == 1
    err = capsys.readouterr().err
    assert "no feasible design" in err and "constraints[0] (frequency_band" in err
    d = json.loads((out / "study.json").read_text())
    assert d["best"] == [] and not any(x["feasible"] for x in d["designs"])
    assert "no feasible design" in d["summary"]["message"]
    assert not list(out.glob("best_*.toml"))


def test_designs_that_cannot_be_evaluated_are_reported(tmp_path):
    # negative rates are refused by the powertrain validation: those designs fail, the study
    # goes on and reports why
    f = tmp_path / "s.toml"
    f.write_text(TWO_VARS.replace("min = 1000.0\nmax = 4000.0\n[[variables]]",
                                  "min = -1000.0\nmax = 3000.0\n[[variables]]", 1) + """
[sampling]
method = "grid"
points = 5
[[objectives]]
kind = "frequency"
mode = 1
target_hz = 17.0
[[constraints]]
kind = "frequency_band"
max_hz = 60.0
""")
    out = tmp_path / "out"
    assert main(["study", str(f), "--out", str(out)]) == 0
    d = json.loads((out / "study.json").read_text())
    bad = [x for x in d["designs"] if x["variables"]["mounts.A.stiffness_n_per_mm[2]"] < 0]
    assert len(bad) == 5
    for x in bad:
        assert not x["feasible"] and x["objectives"] == [None] and x["violations"] == [None]
        assert "stiffness_n_per_mm" in x["error"] and "must not be negative" in x["error"]
    assert d["best"] and d["designs"][d["best"][0]]["feasible"]
