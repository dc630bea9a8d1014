"""Torque rods end to end: ``vmast drivefile`` writes the vehicle file's additional locations
into the drive file after the mount channels, ``vmast shake`` shakes a powertrain with a rod
from it; the example files load and shake; the compatibility check names a missing point."""

from __future__ import annotations

import json

import numpy as np
import pytest
from shaking_helpers import EX

from vmast.cli import main
from vmast.config import check_compatible, load_powertrain, load_vehicle
from vmast.errors import ConfigError
from vmast.io import read_timeseries
from vmast.shaking import modes, shake
from vmast.synthetic import make_event, write_event

ROD_PT = EX / "powertrain-torque-rod.toml"
ROD_VEH = EX / "vehicle-torque-rod.toml"


@pytest.fixture(scope="module")
def rod_drive(tmp_path_factory):
    d = tmp_path_factory.mktemp("rod")
    write_event(d, make_event(duration_s=4.0, seed=5), name="ev")
    out = d / "out"
    assert main(["drivefile", str(d), "--vehicle", str(ROD_VEH), "--event", "ev",
                 "--out", str(out)]) == 0
    return out


def test_drive_file_carries_the_locations_after_the_mount_channels(rod_drive):
    drv = read_timeseries(rod_drive / "ev_drive.rsp")
    assert drv.names == ["A_x", "A_y", "A_z", "B_x", "B_y", "B_z", "R_x", "R_y", "R_z"]
    assert all(c.units == "mm" for c in drv.channels)
    loc = read_timeseries(rod_drive / "ev_locations.mat")
    np.testing.assert_allclose(drv["R_z"].data, loc["R_z"].data, rtol=1e-6, atol=1e-6)
    assert read_timeseries(rod_drive / "ev_drive.mat").names == drv.names
    # the chassis turns: the rod end moves differently from the mounts
    assert np.std(drv["R_z"].data - drv["A_z"].data) > 0.05


def test_shake_cli_with_a_torque_rod_from_the_drive_file(rod_drive, tmp_path, capsys):
    out = tmp_path / "shake"
    assert main(["shake", str(rod_drive / "ev_drive.rsp"), "--powertrain", str(ROD_PT),
                 "--out", str(out)]) == 0
    loads = read_timeseries(out / "ev_loads.rsp")
    assert {"F_R", "L_R", "F_A_x", "Fg_A_z", "F_B_z"} <= set(loads.names)
    assert "F_C_x" not in loads.names
    # the rod carries load, and the result is the API's
    ref = shake(read_timeseries(rod_drive / "ev_drive.rsp"), load_powertrain(ROD_PT))
    np.testing.assert_allclose(loads["F_R"].data, ref.loads["F_R"].data, rtol=1e-5, atol=1e-3)
    assert np.std(ref.loads["F_R"].data) > 10.0
    summary = json.loads((out / "ev_shake.json").read_text())
    assert "R" in summary["static_equilibrium"]["link_force_n"]


def test_example_files_load_and_are_compatible():
    pt = load_powertrain(ROD_PT)
    veh = load_vehicle(ROD_VEH)
    check_compatible(veh, pt)
    assert pt.mounts["A"].axes_deg == (0.0, 30.0, 0.0)
    assert pt.mounts["B"].stiffness_matrix_n_per_mm[0][1] == 50.0
    f = modes(pt).frequencies_hz
    assert np.all(f > 3.0) and np.all(f < 60.0)


def test_compatibility_names_a_missing_chassis_point():
    pt = load_powertrain(ROD_PT)
    veh = load_vehicle(EX / "vehicle.toml")       # no [locations.R]
    with pytest.raises(ConfigError) as info:
        check_compatible(veh, pt)
    msg = str(info.value)
    for part in ("locations.R", "links.R.chassis_point", "R_x"):
        assert part in msg, msg
