"""``vmast demo``: generation always; the full pipeline once vmast.drivefile exists."""

from __future__ import annotations

import importlib.util
import json

import numpy as np
import pytest

from vmast.cli import main
from vmast.io import read_event, read_rpc3

HAVE_DRIVEFILE = (importlib.util.find_spec("vmast.drivefile") is not None
                  and hasattr(importlib.import_module("vmast.drivefile"), "make_drive_file"))


def test_demo_generate_only(tmp_path, capsys):
    rc = main(["demo", "--out", str(tmp_path / "d"), "--generate-only", "--duration", "6",
               "--seed", "3", "--rotation-deg", "2"])
    assert rc == 0
    out = capsys.readouterr().out
    assert "peak rotations 2 deg" in out and "seed 3" in out
    ev_dir = tmp_path / "d" / "event"
    event = read_event(ev_dir, name="synthetic")
    assert event.names == [str(k) for k in range(1, 10)] and event.n == 6 * 512
    meta = json.loads((ev_dir / "truth" / "synthetic_truth.json").read_text())
    assert meta["params"]["rotation_deg"] == [2.0, 2.0, 2.0]
    drive = read_rpc3(ev_dir / "truth" / "synthetic_drive.rsp")
    assert [c.name for c in drive] == [f"{m}_{a}" for m in "ABC" for a in "xyz"]
    # the written event reproduces the generator (float32 DAC precision)
    from vmast.synthetic import make_event
    ev = make_event(duration_s=6.0, seed=3, rotation_deg=2.0, translation_mm=2.0)
    np.testing.assert_allclose(event.to_array(), ev.event.to_array(), atol=2e-6)


def test_demo_bad_option_is_one_line_error(tmp_path, capsys):
    rc = main(["demo", "--out", str(tmp_path / "d"), "--generate-only", "--rotation-deg", "80"])
    assert rc == 2
    err = capsys.readouterr().err
    assert "rotation_deg" in err and "Traceback" not in err
    assert not (tmp_path / "d").exists()


@pytest.mark.skipif(not HAVE_DRIVEFILE, reason="vmast.drivefile.make_drive_file not built yet")
def test_demo_end_to_end(tmp_path, capsys):
    rc = main(["demo", "--out", str(tmp_path / "d"), "--duration", "20", "--no-shake"])
    assert rc == 0
    out = capsys.readouterr().out
    assert "drive mean" in out and "roll" in out
    acc = json.loads((tmp_path / "d" / "accuracy.json").read_text())["accuracy"]
    assert acc["drive"]["mean"] is not None
    # the demo's event (read back from its DAC files) meets the issue-3 targets
    assert acc["meets_targets"]["all"], acc
    assert acc["drive"]["mean"] <= 0.01 and acc["euler"]["roll"] <= 0.01
    assert (tmp_path / "d" / "drive" / "synthetic_drive.rsp").is_file()


HAVE_SHAKE = all(importlib.util.find_spec(m) is not None for m in ("vmast.shaking", "vmast.fatigue"))


@pytest.mark.skipif(not (HAVE_DRIVEFILE and HAVE_SHAKE), reason="drive file/shaking not built")
def test_demo_with_shaking_prints_the_fatigue_table(tmp_path, capsys):
    rc = main(["demo", "--out", str(tmp_path / "d"), "--duration", "8", "--preset", "thesis"])
    assert rc == 0
    out = capsys.readouterr().out
    assert "thesis preset" in out and "pseudo-damage" in out
    for m in "ABC":
        for a in "xyz":
            assert f"F_{m}_{a}" in out
    res = json.loads((tmp_path / "d" / "accuracy.json").read_text())
    assert [r["channel"] for r in res["fatigue"]][:3] == ["F_A_x", "F_A_y", "F_A_z"]
    assert all(r["pseudo_damage"] > 0 for r in res["fatigue"])
    assert (tmp_path / "d" / "loads" / "synthetic_loads.rsp").is_file()


def test_builtin_powertrain_is_the_pf24_example(pf24_dir):
    from vmast.cli.demo import DEFAULT_POWERTRAIN
    from vmast.config import load_powertrain
    assert load_powertrain(DEFAULT_POWERTRAIN) == load_powertrain(pf24_dir / "powertrain.toml")
