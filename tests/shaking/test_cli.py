"""``vmast modes`` and ``vmast shake`` end to end."""

from __future__ import annotations

import json

import numpy as np
import pytest
from shaking_helpers import EX, random_drive

from vmast.cli import main
from vmast.config import load_powertrain
from vmast.io import Channel, ChannelSet, read_timeseries, write_timeseries
from vmast.shaking import modes, shake

PT = EX / "powertrain.toml"


def test_modes_json_and_table(capsys):
    assert main(["modes", str(PT), "--json"]) == 0
    d = json.loads(capsys.readouterr().out)
    f = d["frequencies_hz"]
    assert len(f) == 6 and f == sorted(f) and 10 < f[0] < f[-1] < 100
    ref = modes(load_powertrain(PT)).to_dict()
    assert f == ref["frequencies_hz"]
    m = d["modes"][0]
    assert set(m["energy_percent"]) == {"x", "y", "z", "rx", "ry", "rz"}
    assert sum(m["energy_percent"].values()) == pytest.approx(100.0)
    assert 1 <= d["torque_roll_axis"]["closest_mode"] <= 6
    assert main(["modes", str(PT)]) == 0
    out = capsys.readouterr().out
    assert "torque-roll axis" in out and "PF 2.4 basic" in out
    assert "mode shapes" in out
    rz1 = d["modes"][0]["shape"]["rotation_deg"][2]
    assert f"{rz1:+.4f}" in out
    assert f"{f[0]:.2f}" in out


def test_modes_bad_file(tmp_path, capsys):
    bad = tmp_path / "pt.toml"
    bad.write_text(PT.read_text().replace("mass_kg = 244.0", "mass_kg = 0.0"))
    assert main(["modes", str(bad)]) == 2
    err = capsys.readouterr().err
    assert "pt.toml" in err and "mass_kg" in err


@pytest.mark.parametrize("fmt", ["drv", "npz", "mat", "dac"])
def test_shake_writes_loads_motion_and_summary(tmp_path, fmt, capsys):
    drive = random_drive(1.0, rms_mm=1.0, seed=21, name="drv1")
    path = tmp_path / ("drv1" if fmt == "dac" else f"drv1.{fmt}")
    write_timeseries(path, drive)
    out = tmp_path / "out"
    assert main(["shake", str(path), "--powertrain", str(PT), "--out", str(out),
                 "--method", "heun"]) == 0
    files = sorted(p.name for p in out.iterdir())
    assert files == ["drv1_loads.mat", "drv1_loads.rsp", "drv1_motion.mat", "drv1_motion.rsp",
                     "drv1_shake.json"]
    ref = shake(read_timeseries(path), load_powertrain(PT), method="heun")
    loads = read_timeseries(out / "drv1_loads.rsp")
    motion = read_timeseries(out / "drv1_motion.mat")
    assert loads.names == ref.loads.names and motion.names == ref.motion.names
    for k in ("F_A_z", "defl_C_x"):
        x = ref.loads[k].data
        np.testing.assert_allclose(loads[k].data, x, rtol=1e-6, atol=1e-6 * np.abs(x).max())
    np.testing.assert_allclose(motion["acc_B_y"].data, ref.motion["acc_B_y"].data)
    assert loads["F_A_z"].units == "N" and motion["cm_alpha_z"].units == "deg/s²"
    s = json.loads((out / "drv1_shake.json").read_text())
    assert s["method"] == "heun" and s["initial_state"] == "static"
    assert s["channels"]["F_A_z"]["max"] == pytest.approx(ref.summary["channels"]["F_A_z"]["max"])
    assert "F_A_z" in capsys.readouterr().out


def test_shake_names_outputs_by_event_not_drive(tmp_path):
    """``vmast drivefile`` writes ``<event>_drive.rsp``; shaking it gives ``<event>_loads.rsp``
    (what ``vmast schedule`` reads by event name), not ``<event>_drive_loads.rsp``."""
    drive = random_drive(0.5, rms_mm=0.5, seed=4, name="lap_cpg010_drive")
    write_timeseries(tmp_path / "lap_cpg010_drive.rsp", drive)
    out = tmp_path / "out"
    assert main(["shake", str(tmp_path / "lap_cpg010_drive.rsp"), "--powertrain", str(PT),
                 "--out", str(out), "--method", "heun"]) == 0
    assert sorted(p.name for p in out.iterdir()) == [
        "lap_cpg010_loads.mat", "lap_cpg010_loads.rsp", "lap_cpg010_motion.mat",
        "lap_cpg010_motion.rsp", "lap_cpg010_shake.json"]
    assert main(["shake", str(tmp_path / "lap_cpg010_drive.rsp"), "--powertrain", str(PT),
                 "--out", str(out), "--method", "heun", "--name", "other_drive"]) == 0
    assert (out / "other_drive_loads.rsp").is_file()  # an explicit --name is kept as given


def test_shake_with_half_shaft_torque(tmp_path):
    n, fs = 512, 512.0
    drive = random_drive(1.0, rms_mm=0.5, seed=2, name="ev")
    write_timeseries(tmp_path / "ev.npz", drive)
    t = np.arange(n) / fs
    tl = 300.0 * np.sin(2 * np.pi * 5 * t)   # N·m, scaled to N·mm by the file
    ev = ChannelSet([Channel("21", "N·m", 1 / fs, tl), Channel("22", "N·m", 1 / fs, 0.5 * tl)],
                    name="ev")
    write_timeseries(tmp_path / "event" / "ev", ev)  # folder of DAC files ev_21.dac, ev_22.dac
    pt_text = PT.read_text() + '\n[half_shaft]\nchannels = ["21", "22"]\nscale_n_mm = 1000.0\n'
    (tmp_path / "pt.toml").write_text(pt_text)
    out = tmp_path / "out"
    assert main(["shake", str(tmp_path / "ev.npz"), "--powertrain", str(tmp_path / "pt.toml"),
                 "--event-dir", str(tmp_path / "event" / "ev"), "--out", str(out)]) == 0
    s = json.loads((out / "ev_shake.json").read_text())
    assert s["settings"]["half_shaft_torque"] == "21+22"
    ref = shake(drive, load_powertrain(tmp_path / "pt.toml"),
                torque=Channel("T", "N·mm", 1 / fs, 1000.0 * 1.5 * tl))
    got = read_timeseries(out / "ev_motion.mat")
    np.testing.assert_allclose(got["cm_alpha_y"].data, ref.motion["cm_alpha_y"].data,
                               rtol=1e-6, atol=1e-6 * np.abs(ref.motion["cm_alpha_y"].data).max())
    no_t = shake(drive, load_powertrain(PT))
    assert np.abs(no_t.motion["pitch"].data - got["pitch"].data).max() > 1e-3


def test_shake_bad_drive_writes_nothing(tmp_path, capsys):
    drive = random_drive(0.5, name="short")
    write_timeseries(tmp_path / "short.npz", drive.select([k for k in drive.names if k != "C_z"]))
    out = tmp_path / "out"
    rc = main(["shake", str(tmp_path / "short.npz"), "--powertrain", str(PT), "--out", str(out)])
    assert rc == 2
    assert "C_z" in capsys.readouterr().err
    assert not out.exists() or not any(out.iterdir())


def test_shake_event_dir_without_half_shaft_section(tmp_path, capsys):
    drive = random_drive(0.5, name="d")
    write_timeseries(tmp_path / "d.npz", drive)
    rc = main(["shake", str(tmp_path / "d.npz"), "--powertrain", str(PT), "--event-dir",
               str(tmp_path), "--out", str(tmp_path / "o")])
    assert rc == 2 and "half_shaft" in capsys.readouterr().err


def test_shake_torque_at_another_rate_than_the_drive(tmp_path, capsys):
    """The event's torque channels at 1024 Hz, the drive at 512 Hz: a clear error, no files."""
    drive = random_drive(0.5, name="ev")
    write_timeseries(tmp_path / "ev.npz", drive)
    ev = ChannelSet([Channel("21", "N·m", 1 / 1024, np.zeros(512))], name="ev")
    write_timeseries(tmp_path / "event" / "ev", ev)
    (tmp_path / "pt.toml").write_text(PT.read_text() + '\n[half_shaft]\nchannels = ["21"]\n')
    out = tmp_path / "out"
    rc = main(["shake", str(tmp_path / "ev.npz"), "--powertrain", str(tmp_path / "pt.toml"),
               "--event-dir", str(tmp_path / "event" / "ev"), "--out", str(out)])
    assert rc == 2
    err = capsys.readouterr().err
    assert "'21'" in err and "1024 Hz" in err and "512 Hz" in err
    assert not out.exists() or not any(out.iterdir())


@pytest.mark.parametrize("reference", ["fixed", "chassis"])
def test_shake_notes_a_rotating_frame_side_under_the_fixed_reference(tmp_path, capsys,
                                                                     reference):
    drive = random_drive(0.5, rms_mm=2.0, seed=3, name="rot")
    write_timeseries(tmp_path / "rot.npz", drive)
    text = (EX / "powertrain-nonlinear.toml").read_text().replace(
        'rotational_reference = "fixed"', f'rotational_reference = "{reference}"')
    (tmp_path / "pt.toml").write_text(text)
    assert main(["shake", str(tmp_path / "rot.npz"), "--powertrain", str(tmp_path / "pt.toml"),
                 "--method", "heun", "--out", str(tmp_path / "o")]) == 0
    err = capsys.readouterr().err
    s = json.loads((tmp_path / "o" / "rot_shake.json").read_text())["settings"]
    assert s["rotational_reference"] == reference and s["frame_side_rotation_peak_deg"] > 0.1
    assert ("rotational bushings twist against a non-rotating frame side" in err) == (
        reference == "fixed")
