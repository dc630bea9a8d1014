"""``vmast fatigue``: tables, --channels, settings, --vs/--map, --json and errors."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from vmast.cli import main
from vmast.fatigue import FatigueSettings, correlate, fatigue_table
from vmast.io import ChannelSet, write_timeseries

ASTM = [-2, 1, -3, 5, -1, 3, -4, 4, -2]


def _loads(seed=0, n=4096, scale=1.0) -> ChannelSet:
    rng = np.random.default_rng(seed)
    base = rng.standard_normal((n, 3)) * [400.0, 300.0, 150.0]
    return ChannelSet.from_array(base * scale, ["F_A_z", "F_B_z", "F_C_x"], "N", 1 / 512,
                                 name="loads")


@pytest.fixture()
def files(tmp_path: Path) -> dict[str, Path]:
    sim = tmp_path / "sim.csv"
    test = tmp_path / "test.csv"
    astm = tmp_path / "astm.csv"
    write_timeseries(sim, _loads(0))
    write_timeseries(test, ChannelSet([c.with_data(c.data * 1.2, name=c.name.replace("F_", "T_"))
                                       for c in _loads(0).channels], name="test"))
    write_timeseries(astm, ChannelSet.from_array(np.asarray(ASTM, float)[:, None], ["x"], "N",
                                                 0.01, name="astm"))
    return {"sim": sim, "test": test, "astm": astm}


def test_table_of_the_astm_example(files, capsys):
    assert main(["fatigue", str(files["astm"])]) == 0
    out = capsys.readouterr().out
    assert "settings: k=5, ref=1 N, range, residue half, gate 0 N\n" in out
    line = next(ln for ln in out.splitlines() if ln.startswith("x "))
    cells = line.split()
    assert cells[:5] == ["x", "N", "4", "9.000", "6.784e+04"]


def test_settings_options(files, capsys):
    assert main(["fatigue", str(files["astm"]), "--measure", "amplitude", "--k", "5"]) == 0
    assert "2.120e+03" in capsys.readouterr().out
    assert main(["fatigue", str(files["astm"]), "--residue", "repeat"]) == 0
    out = capsys.readouterr().out
    assert f"{3**5 + 4**5 + 7**5 + 9**5:.3e}" in out and "residue repeat" in out


def test_json_output_matches_the_core(files, tmp_path):
    out = tmp_path / "f.json"
    rc = main(["fatigue", str(files["sim"]), "--k", "3", "--ref", "100", "--gate", "10",
               "--json", str(out)])
    assert rc == 0
    doc = json.loads(out.read_text())
    s = FatigueSettings(k=3, ref=100, gate=10)
    assert doc["settings"] == s.to_dict()
    (f,) = doc["files"]
    assert f["fs_hz"] == 512.0 and f["n_samples"] == 4096
    expected = fatigue_table(_loads(0), s)
    for got, exp in zip(f["channels"], expected, strict=True):
        assert got["channel"] == exp["channel"]
        assert got["pseudo_damage"] == pytest.approx(exp["pseudo_damage"], rel=1e-12)
        assert got["cycles"] == exp["cycles"]
        assert got["settings"] == s.to_dict()
    assert doc["comparisons"] == []


def test_json_to_stdout(files, capsys):
    assert main(["fatigue", str(files["astm"]), "--json", "-"]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc["files"][0]["channels"][0]["pseudo_damage"] == 67838.0


def test_channels_option(files, capsys):
    assert main(["fatigue", str(files["sim"]), "--channels", "F_C_x,F_A_z"]) == 0
    out = capsys.readouterr().out
    rows = [ln.split()[0] for ln in out.splitlines() if ln.startswith("F_")]
    assert rows == ["F_C_x", "F_A_z"]


def test_several_files(files, capsys):
    assert main(["fatigue", str(files["sim"]), str(files["astm"])]) == 0
    out = capsys.readouterr().out
    assert str(files["sim"]) in out and str(files["astm"]) in out
    assert "ref=1 N" in out and "each channel's units" not in out


def test_mixed_units_say_so(real_data_dir, capsys):
    assert main(["fatigue", str(real_data_dir / "test1.rsp")]) == 0
    assert "(ref and gate in each channel's units)" in capsys.readouterr().out


def test_vs_with_map(files, capsys, tmp_path):
    out_json = tmp_path / "c.json"
    rc = main(["fatigue", str(files["sim"]), "--vs", str(files["test"]),
               "--map", "F_A_z=T_A_z,F_C_x=T_C_x", "--json", str(out_json)])
    assert rc == 0
    out = capsys.readouterr().out
    assert "ratios are sim / test" in out
    line = next(ln for ln in out.splitlines() if ln.startswith("F_A_z") and "T_A_z" in ln)
    cells = line.split()
    # test = 1.2 × sim: D ratio 1.2^-5, RMS/max/min ratios 1/1.2, NRMSE 0.2/1.2, r = 1
    assert cells[4:] == [f"{1.2**-5:.3f}", "0.833", "0.833", "0.833", "0.167", "1.000"]
    doc = json.loads(out_json.read_text())
    assert [c["sim"]["channel"] for c in doc["comparisons"]] == ["F_A_z", "F_C_x"]
    c = doc["comparisons"][0]
    ref = correlate(_loads(0)["F_A_z"], _loads(0, scale=1.2)["F_A_z"], FatigueSettings())
    assert c["ratios"]["pseudo_damage"] == pytest.approx(ref["ratios"]["pseudo_damage"],
                                                         rel=1e-12)
    assert len(c["psd"]["frequency_hz"]) == len(c["psd"]["sim"]) > 10
    assert len(c["histogram"]["range_edges"]) == 33
    assert c["sim_file"] == str(files["sim"]) and c["test_file"] == str(files["test"])


def test_vs_same_names(files, capsys):
    assert main(["fatigue", str(files["sim"]), "--vs", str(files["sim"])]) == 0
    out = capsys.readouterr().out
    lines = [ln for ln in out.splitlines() if ln.count("F_") == 2]
    assert len(lines) == 3
    assert all(ln.split()[4] == "1.000" for ln in lines)


@pytest.mark.parametrize("argv, match", [
    (["--channels", "F_X_y"], r"no channel 'F_X_y'; available: 'F_A_z'"),
    (["--k", "0"], r"k .*> 0"),
    (["--ref", "-1"], r"ref"),
    (["--gate", "-2"], r"gate"),
    (["--map", "F_A_z=T_A_z"], r"--map needs --vs"),
])
def test_errors(files, capsys, argv, match):
    import re
    assert main(["fatigue", str(files["sim"]), *argv]) == 2
    err = capsys.readouterr().err
    assert err.startswith("vmast fatigue: error:") and re.search(match, err), err


def test_vs_errors(files, capsys):
    assert main(["fatigue", str(files["sim"]), "--vs", str(files["test"])]) == 2
    assert "no channel names in common" in capsys.readouterr().err
    assert main(["fatigue", str(files["sim"]), "--vs", str(files["test"]),
                 "--map", "F_A_z:T_A_z"]) == 2
    assert "expected SIM=TEST" in capsys.readouterr().err
    assert main(["fatigue", str(files["sim"]), "--vs", str(files["test"]),
                 "--map", "F_A_z=nope"]) == 2
    assert "no channel 'nope'" in capsys.readouterr().err


def test_failure_writes_no_json(files, tmp_path, capsys):
    out = tmp_path / "never.json"
    assert main(["fatigue", str(files["sim"]), str(tmp_path / "missing.csv"),
                 "--json", str(out)]) == 2
    assert not out.exists()
    assert "missing.csv" in capsys.readouterr().err


def test_nan_sample_is_an_error_naming_file_and_channel(tmp_path, capsys):
    # the CSV reader refuses it already; the core refuses it too (see test_fatigue_rainflow)
    p = tmp_path / "nan.csv"
    p.write_text("time [s],F [N]\n0,1\n0.01,nan\n0.02,3\n")
    assert main(["fatigue", str(p)]) == 2
    err = capsys.readouterr().err
    assert "nan.csv" in err and "'F'" in err


@pytest.mark.parametrize("target", ["loads.mat", "loads.npz", "loads.rsp", "loads_dac"])
def test_every_format_gives_the_same_numbers(tmp_path, capsys, target):
    cs = _loads(5)
    path = tmp_path / target
    write_timeseries(path, cs)
    out = tmp_path / "o.json"
    assert main(["fatigue", str(path), "--json", str(out)]) == 0
    rows = {r["channel"]: r for r in json.loads(out.read_text())["files"][0]["channels"]}
    assert sorted(rows) == sorted(cs.names)
    for exp in fatigue_table(cs):
        got = rows[exp["channel"]]
        # float32 formats (RPC III floats, DAC) round the data: compare to that precision
        assert got["pseudo_damage"] == pytest.approx(exp["pseudo_damage"], rel=1e-5)
        assert got["max_range"] == pytest.approx(exp["max_range"], rel=1e-6)


def test_folder_of_several_events_gives_a_table_per_event(tmp_path, capsys):
    from vmast.io import write_dac, write_rpc3

    folder = tmp_path / "events"
    folder.mkdir()
    loads = _loads(3, n=1024)
    for i, c in enumerate(loads.channels, start=1):
        write_dac(folder / f"kerb_{i}.dac", c)
        write_dac(folder / f"lap_{i}.dac", c.with_data(2.0 * c.data))
    write_rpc3(folder / "pothole.rsp", loads)
    out = tmp_path / "f.json"
    assert main(["fatigue", str(folder), "--channels", "2", "--json", str(out)]) == 0
    doc = json.loads(out.read_text())
    files = {Path(f["file"]).name: f["channels"] for f in doc["files"]}
    assert set(files) == {"kerb", "lap"}  # the RPC file has no channel "2"
    d_kerb, d_lap = files["kerb"][0]["pseudo_damage"], files["lap"][0]["pseudo_damage"]
    assert d_lap == pytest.approx(2.0**5 * d_kerb, rel=1e-5)  # float32 DAC storage
    assert main(["fatigue", str(folder)]) == 0
    text = capsys.readouterr().out
    assert str(folder / "kerb") in text and str(folder / "pothole.rsp") in text
    # --vs takes one event: a folder of several is refused, naming them
    assert main(["fatigue", str(folder / "pothole.rsp"), "--vs", str(folder)]) == 2
    err = capsys.readouterr().err
    assert "holds 3 events (kerb, lap, pothole)" in err and "--vs takes one event" in err
