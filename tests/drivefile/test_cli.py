"""``vmast drivefile``: outputs, batch, presets, and nothing written on bad input."""

from __future__ import annotations

import hashlib
import json
from pathlib import Path

import numpy as np
import pytest

from vmast.cli import main
from vmast.io import read_dac, read_mat, read_rpc3
from vmast.synthetic import make_event, write_event


@pytest.fixture(scope="module")
def event_dir(tmp_path_factory) -> Path:
    d = tmp_path_factory.mktemp("events")
    write_event(d, make_event(duration_s=8.0, seed=11), name="ev1")
    write_event(d, make_event(duration_s=8.0, seed=12), name="ev2")
    return d


def _files(p: Path) -> list[str]:
    return sorted(x.name for x in p.iterdir()) if p.exists() else []


def test_batch_writes_every_output(event_dir: Path, tmp_path: Path, capsys) -> None:
    out = tmp_path / "out"
    rc = main(["drivefile", str(event_dir), "--vehicle", str(event_dir / "vehicle.toml"),
               "--out", str(out)])
    assert rc == 0
    printed = capsys.readouterr().out
    assert "ev1" in printed and "ev2" in printed
    for ev in ("ev1", "ev2"):
        chans = read_rpc3(out / f"{ev}_drive.rsp")
        assert [c.name for c in chans] == [f"{m}_{a}" for m in "ABC" for a in "xyz"]
        assert all(c.units == "mm" for c in chans)
        assert chans[0].meta.get("time_type") == "DRIVE"
        assert chans[0].meta.get("data_type") in ("FLOATING_POINT", "float")
        mat = read_mat(out / f"{ev}_drive.mat")
        np.testing.assert_allclose(mat.to_array(), np.column_stack([c.data for c in chans]),
                                   rtol=1e-6, atol=1e-6)
        dac = read_dac(out / f"{ev}_drive_B_z.dac")
        np.testing.assert_allclose(dac.data, mat["B_z"].data, rtol=1e-6, atol=1e-6)
        rep = json.loads((out / f"{ev}_drive.json").read_text())
        assert rep["event"] == ev and rep["preset"] == "accurate"
        assert f"{ev}_drive.rsp" in rep["outputs"]
        # the input files' hashes (of the files as read, not of the decoded samples)
        want = {f.name: hashlib.sha256(f.read_bytes()).hexdigest()
                for f in event_dir.glob(f"{ev}_*.dac")}
        assert {h["file"]: h["sha256"] for h in rep["input_files"]} == want
        assert [i["file_sha256"] for i in rep["inputs"]] == [
            want[f"{ev}_{k}.dac"] for k in range(1, 10)]
    assert not [f for f in _files(out) if f.startswith(".")]   # no temporary leftovers


def test_single_event_thesis_preset(event_dir: Path, tmp_path: Path) -> None:
    out = tmp_path / "out"
    rc = main(["drivefile", str(event_dir), "--vehicle", str(event_dir / "vehicle.toml"),
               "--event", "ev2", "--preset", "thesis", "--out", str(out)])
    assert rc == 0
    assert all(f.startswith("ev2_") for f in _files(out)) and len(_files(out)) == 12
    assert json.loads((out / "ev2_drive.json").read_text())["preset"] == "thesis"


def test_params_file_and_additional_location(event_dir: Path, tmp_path: Path) -> None:
    veh = (event_dir / "vehicle.toml").read_text()
    veh += '\n[locations.P1]\nlocation_mm = [0.0, 0.0, 0.0]\nflex_ratios = { A = 0.5, C = 0.5 }\n'
    (tmp_path / "veh.toml").write_text(veh)
    (tmp_path / "p.toml").write_text('preset = "thesis"\nvelocity_window = 257\n')
    out = tmp_path / "out"
    rc = main(["drivefile", str(event_dir), "--vehicle", str(tmp_path / "veh.toml"),
               "--params", str(tmp_path / "p.toml"), "--event", "ev1", "--out", str(out)])
    assert rc == 0
    rep = json.loads((out / "ev1_drive.json").read_text())
    assert rep["params"]["velocity_window"] == 257
    assert (out / "ev1_locations.mat").exists() and (out / "ev1_loc_P1_z.dac").exists()


def test_bad_params_nothing_written(event_dir: Path, tmp_path: Path, capsys) -> None:
    (tmp_path / "p.toml").write_text('preset = "thesis"\nvelocity_window = 512\n')
    out = tmp_path / "out"
    rc = main(["drivefile", str(event_dir), "--vehicle", str(event_dir / "vehicle.toml"),
               "--params", str(tmp_path / "p.toml"), "--out", str(out)])
    assert rc == 2
    err = capsys.readouterr().err
    assert "velocity_window" in err and "odd" in err
    assert _files(out) == []


def test_missing_channel_nothing_written(event_dir: Path, tmp_path: Path, capsys) -> None:
    d = tmp_path / "ev"
    d.mkdir()
    for f in event_dir.glob("ev1_*.dac"):
        if f.name != "ev1_6.dac":
            (d / f.name).write_bytes(f.read_bytes())
    out = tmp_path / "out"
    rc = main(["drivefile", str(d), "--vehicle", str(event_dir / "vehicle.toml"),
               "--out", str(out)])
    assert rc == 2
    assert "'6'" in capsys.readouterr().err
    assert _files(out) == []


def test_unknown_event(event_dir: Path, tmp_path: Path, capsys) -> None:
    rc = main(["drivefile", str(event_dir), "--vehicle", str(event_dir / "vehicle.toml"),
               "--event", "nope", "--out", str(tmp_path / "o")])
    assert rc == 2 and "nope" in capsys.readouterr().err


def test_location_option(event_dir: Path, tmp_path: Path, capsys) -> None:
    out = tmp_path / "out"
    rc = main(["drivefile", str(event_dir), "--vehicle", str(event_dir / "vehicle.toml"),
               "--event", "ev1", "--location", "sub=300,0,-50:C=1", "--out", str(out)])
    assert rc == 0
    rep = json.loads((out / "ev1_drive.json").read_text())
    assert rep["additional_locations"] == {"sub": {"location_mm": [300.0, 0.0, -50.0],
                                                   "flex_ratios": {"C": 1.0}}}
    assert read_dac(out / "ev1_loc_sub_x.dac").units == "mm"
    rc = main(["drivefile", str(event_dir), "--vehicle", str(event_dir / "vehicle.toml"),
               "--event", "ev1", "--location", "bad=1,2:Q=2", "--out", str(tmp_path / "o2")])
    assert rc == 2 and "--location" in capsys.readouterr().err
    assert _files(tmp_path / "o2") == []


def test_batch_bad_event_skipped_others_written(event_dir: Path, tmp_path: Path,
                                                capsys) -> None:
    d = tmp_path / "ev"
    d.mkdir()
    for f in event_dir.glob("ev*_*.dac"):
        if f.name != "ev2_6.dac":
            (d / f.name).write_bytes(f.read_bytes())
    out = tmp_path / "out"
    rc = main(["drivefile", str(d), "--vehicle", str(event_dir / "vehicle.toml"),
               "--out", str(out)])
    assert rc == 2
    err = capsys.readouterr().err
    assert "event ev2" in err and "'6'" in err and "missing" in err
    files = _files(out)
    assert "ev1_drive.rsp" in files and "ev1_drive.json" in files
    assert not [f for f in files if f.startswith("ev2") or f.startswith(".")]


def test_real_ncode_files_without_accelerometer_channels(real_data_dir: Path, pf24_dir: Path,
                                                         tmp_path: Path, capsys) -> None:
    """nCode-written events (wheel forces, RPC III signals) lack the PF 2.4 channel map."""
    out = tmp_path / "out"
    rc = main(["drivefile", str(real_data_dir), "--vehicle", str(pf24_dir / "vehicle.toml"),
               "--out", str(out)])
    assert rc == 2
    err = capsys.readouterr().err
    assert "event kerb" in err and "channel '1' (accelerometers.A x) is missing" in err
    assert "lhfx" in err                   # the channels the event does have are listed
    assert _files(out) == []
