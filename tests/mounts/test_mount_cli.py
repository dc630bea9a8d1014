"""``vmast mount fit`` and ``vmast mount test`` end to end, on the example test tables."""

from __future__ import annotations

import json
import math
import tomllib
from pathlib import Path

import pytest

from vmast.cli import main
from vmast.config import load_powertrain
from vmast.mounts.files import insert_mount_fragment, load_mount_axes

ROOT = Path(__file__).resolve().parents[2]
TESTS = ROOT / "examples" / "mount-tests"
PT = ROOT / "examples" / "pf24" / "powertrain.toml"

ISSUE_EXAMPLE = """
[mounts.A]
stiffness_n_per_mm = [0.0, 0.0, 400.0]

[mounts.A.dynamic.z]
maxwell = [
  { stiffness_n_per_mm = 300.0, damping_n_s_per_mm = 1.2 },
  { stiffness_n_per_mm = 150.0, damping_n_s_per_mm = 0.08 },
]

[mounts.A.hydro.z]
stiffness_n_per_mm = 200.0
mass_kg = 30.0
damping_n_s_per_mm = 0.5
decoupler_gap_mm = 0.0
"""


def test_mount_test_matches_analytic(tmp_path, capsys):
    mf = tmp_path / "mount.toml"
    mf.write_text(ISSUE_EXAMPLE)
    out = tmp_path / "rig.json"
    assert main(["mount", "test", str(mf), "--mount", "A", "--axis", "z",
                 "--freq", "0.5,1,2,5,10,20,50,100", "--amp", "0.1,0.5,1.0",
                 "--json", str(out)]) == 0
    text = capsys.readouterr().out
    assert "|K*| [N/mm]" in text and "δ [deg]" in text
    pts = json.loads(out.read_text())["points"]
    assert len(pts) == 24
    for p in pts:
        w = 2 * math.pi * p["frequency_hz"]
        K = 400.0 + sum(k * 1j * w * (c / k) / (1 + 1j * w * c / k)
                        for k, c in ((300.0, 1.2), (150.0, 0.08)))
        K += 200.0 * (-30.0 * w**2 + 500j * w) / (2e5 - 30.0 * w**2 + 500j * w)
        assert p["stiffness_n_per_mm"] == pytest.approx(abs(K), rel=1e-3)
        assert p["loss_angle_deg"] == pytest.approx(math.degrees(math.atan2(K.imag, K.real)),
                                                    abs=0.05)
        assert p["loop_energy_n_mm"] == pytest.approx(p["dissipated_energy_n_mm"], rel=5e-3)


def test_mount_test_errors(tmp_path, capsys):
    mf = tmp_path / "mount.toml"
    mf.write_text(ISSUE_EXAMPLE)
    assert main(["mount", "test", str(mf), "--mount", "Q", "--axis", "z", "--freq", "1",
                 "--amp", "1"]) == 2
    assert "no mount 'Q'" in capsys.readouterr().err
    assert main(["mount", "test", str(mf), "--mount", "A", "--axis", "z", "--freq", "1,x",
                 "--amp", "1"]) == 2
    assert "--freq" in capsys.readouterr().err
    mf.write_text(ISSUE_EXAMPLE.replace("mass_kg = 30.0", "mass_kg = -30.0"))
    assert main(["mount", "test", str(mf), "--mount", "A", "--axis", "z", "--freq", "1",
                 "--amp", "1"]) == 2
    err = capsys.readouterr().err
    assert str(mf) in err and "mounts.A.hydro.z.mass_kg = -30.0: must be positive" in err


def test_mount_fit_writes_tables_report_plot_and_inserts(tmp_path, capsys):
    out = tmp_path / "front.toml"
    assert main(["mount", "fit", str(TESTS / "rubber-z.csv"), "--axis", "z", "--maxwell", "3",
                 "--slip", "2", "--holdout", "0.3", "--mount", "A", "--out", str(out)]) == 0
    text = capsys.readouterr().out
    assert "held out" in text and "RMS |K*| [%]" in text
    rep = json.loads((tmp_path / "front.fit.json").read_text())
    assert rep["kind"] == "mount_fit" and rep["axis"] == "z"
    assert abs(rep["errors"]["overall"]["worst_stiffness_error_pct"]) < 2.0
    assert abs(rep["errors"]["overall"]["worst_loss_angle_error_deg"]) < 1.0
    assert abs(rep["heldout_errors"]["overall"]["worst_stiffness_error_pct"]) < 5.0
    html = (tmp_path / "front.fit.html").read_text()
    assert "plotly" in html.lower() and "loss angle" in html
    frag = tomllib.loads(out.read_text())
    axes = load_mount_axes(out)
    m = axes["A"]["z"]
    assert len(m.slip) == 2 and m.static_rate_n_per_mm == pytest.approx(400.0, rel=0.02)
    # into the PF 2.4 design: mount A's z axis gets the fitted static rate and the tables
    pt = tomllib.loads(PT.read_text())
    new, changes = insert_mount_fragment(pt, frag)
    cfg = load_powertrain(new)
    assert cfg.mounts["A"].stiffness_n_per_mm[2] == pytest.approx(m.static_rate_n_per_mm)
    assert cfg.mounts["A"].stiffness_n_per_mm[:2] == (2000.0, 2000.0)
    assert len(cfg.mounts["A"].dynamic["z"].slip) == 2
    assert "mounts.A.dynamic.z set" in changes
    assert cfg.mounts["B"] == load_powertrain(PT).mounts["B"]


def test_mount_fit_bad_data_exit_2(tmp_path, capsys):
    bad = tmp_path / "bad.csv"
    bad.write_text("frequency_hz, amplitude_mm, stiffness_n_per_mm, loss_angle_deg\n"
                   "1, 0.5, 500, 5\n2, 0.5, 510, 95\n")
    assert main(["mount", "fit", str(bad), "--axis", "z", "--out", str(tmp_path / "m.toml")]) == 2
    err = capsys.readouterr().err
    assert f"{bad}: row 3, column loss_angle_deg: 95 must lie in (-90, 90)" in err
    assert not (tmp_path / "m.toml").exists()
