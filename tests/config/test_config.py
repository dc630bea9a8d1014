"""Configuration files: the verbatim examples load; every kind of mistake is reported
with the file, the key and the value."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from vmast.config import check_compatible, dump_toml, load_powertrain, load_vehicle
from vmast.errors import ConfigError

EX = Path(__file__).resolve().parents[2] / "examples" / "pf24"
VEH = (EX / "vehicle.toml").read_text()
PT = (EX / "powertrain.toml").read_text()


def test_vehicle_example_verbatim():
    v = load_vehicle(EX / "vehicle.toml")
    assert v.name == "PF 2.4 FWD"
    assert v.reference_point_mm == (-223.0, 25.0, 145.0)
    assert v.channel_ids == [str(i) for i in range(1, 10)]
    assert v.mounts["C"].accelerometer == "C"
    assert v.input.acceleration_units == "g" and v.input.dc_coupled is False


def test_powertrain_example_verbatim():
    p = load_powertrain(EX / "powertrain.toml")
    assert p.mass_kg == 244.0
    inertia = p.inertia_kg_mm2.tensor_kg_mm2()
    # products are integrals: the tensor carries them with a minus sign
    assert inertia[0, 1] == pytest.approx(1.510e6)
    assert inertia[0, 2] == pytest.approx(-2.417e6)
    assert inertia[1, 2] == pytest.approx(-0.272e6)
    assert np.all(np.linalg.eigvalsh(inertia) > 0)
    assert p.mounts["A"].stiffness_n_per_mm == (2000.0, 2000.0, 2000.0)


def test_examples_are_compatible():
    check_compatible(load_vehicle(EX / "vehicle.toml"), load_powertrain(EX / "powertrain.toml"))


def test_round_trip_through_toml():
    v = load_vehicle(EX / "vehicle.toml")
    assert load_vehicle("again.toml", text=dump_toml(v)) == v
    p = load_powertrain(EX / "powertrain.toml")
    assert load_powertrain("again.toml", text=dump_toml(p)) == p


@pytest.mark.parametrize(
    ("text", "expect"),
    [
        (VEH + "\ncolour = 'red'\n", ["veh.toml", "colour", "unknown key"]),
        (VEH.replace('channels = ["4"', 'channels = ["1"'), ["veh.toml", "'1'", "already used"]),
        (VEH.replace("polarity = [1, 1, 1]", "polarity = [1, 2, 1]", 1),
         ["accelerometers.A.polarity", "2", "+1 or -1"]),
        (VEH.replace("[-590.0, -455.0, 280.0]", "[-590.0, nan, 280.0]"),
         ["accelerometers.A.location_mm[1]", "nan", "finite"]),
        (VEH.replace('accelerometer = "C"', 'accelerometer = "D"'),
         ["mounts.C.accelerometer", "'D'", "no such accelerometer"]),
        (VEH.split("[accelerometers.C]")[0] + "[mounts.A]\nlocation_mm=[0.0,0.0,0.0]\naccelerometer='A'\n",
         ["at least three", "A, B"]),
        (VEH.replace("reference_point_mm = [-223.0, 25.0, 145.0]", ""),
         ["reference_point_mm", "missing"]),
        (VEH.replace('acceleration_units = "g"', 'acceleration_units = "ft/s^2"'),
         ["input.acceleration_units", "ft/s^2"]),
        ("name = \n", ["veh.toml", "not valid TOML"]),
        (VEH.replace('channels = ["4", "5", "6"]', 'channels = ["", "5", "6"]'),
         ["accelerometers.B.channels = ['', '5', '6']", "channel id for x is empty"]),
        (VEH.replace('channels = ["4", "5", "6"]', 'channels = ["4 ", "5", "6"]'),
         ["accelerometers.B.channels", "'4 '", "spaces"]),
        (VEH.replace('channels = ["4", "5", "6"]', 'channels = ["4", "5"]'),
         ["accelerometers.B.channels = ['4', '5']", "too few values"]),
        (VEH.replace('channels = ["4", "5", "6"]', 'channels = ["4", "5", "6", "10"]'),
         ["accelerometers.B.channels", "'10'", "at most 3"]),
    ],
)
def test_vehicle_errors_name_file_key_and_value(text, expect):
    with pytest.raises(ConfigError) as info:
        load_vehicle("veh.toml", text=text)
    msg = str(info.value)
    assert isinstance(info.value, ValueError)
    for part in expect:
        assert part in msg, msg


@pytest.mark.parametrize(
    ("text", "expect"),
    [
        (PT.replace("xx = 19.062e6", "xx = -19.062e6"), ["pt.toml", "inertia_kg_mm2", "positive definite"]),
        (PT.replace("xy = -1.510e6", "xy = -30.0e6"), ["positive definite"]),
        (PT.replace("mass_kg = 244.0", "mass_kg = 0.0"), ["mass_kg", "0.0", "positive"]),
        (PT.replace("mass_kg = 244.0", "mass_kg = inf"), ["mass_kg", "inf", "finite"]),
        (PT.replace("stiffness_n_per_mm = [2000.0, 2000.0, 2000.0]",
                    "stiffness_n_per_mm = [2000.0, -1.0, 2000.0]", 1),
         ["mounts.A.stiffness_n_per_mm", "-1.0", "negative"]),
        (PT.replace("[mounts.A]", "[mounts.A]\nstifness = 3.0"), ["mounts.A.stifness", "unknown key"]),
    ],
)
def test_powertrain_errors_name_file_key_and_value(text, expect):
    with pytest.raises(ConfigError) as info:
        load_powertrain("pt.toml", text=text)
    for part in expect:
        assert part in str(info.value), str(info.value)


def test_mount_missing_from_other_file():
    v = load_vehicle(EX / "vehicle.toml")
    p = load_powertrain("pt.toml", text=PT.replace("[mounts.C]", "[mounts.D]"))
    with pytest.raises(ConfigError, match=r"mounts\.C .*missing") as info:
        check_compatible(v, p, vehicle_name="veh.toml", powertrain_name="pt.toml")
    msg = str(info.value)
    # the file lacking the mount, the key, the other file and its value
    assert msg.startswith("pt.toml: "), msg
    assert "veh.toml" in msg and "[184.0, -131.0, -86.0]" in msg, msg


def test_mount_missing_names_the_loaded_files_by_default(tmp_path):
    (tmp_path / "pt.toml").write_text(PT.replace("[mounts.C]", "[mounts.D]"))
    v = load_vehicle(EX / "vehicle.toml")
    p = load_powertrain(tmp_path / "pt.toml")
    assert v.source == str(EX / "vehicle.toml")
    with pytest.raises(ConfigError) as info:
        check_compatible(v, p)
    msg = str(info.value)
    assert msg.startswith(f"{tmp_path / 'pt.toml'}: powertrain key mounts.C is missing"), msg
    assert str(EX / "vehicle.toml") in msg, msg
    # and the other way round: the vehicle file lacks D
    with pytest.raises(ConfigError, match=r"vehicle\.toml: vehicle key mounts\.D is missing"):
        check_compatible(load_vehicle(EX / "vehicle.toml"),
                         load_powertrain("pt.toml", text=PT.replace("[mounts.C]", "[mounts.D]")
                                         + PT[PT.index("[mounts.C]"):]))


def test_equal_content_is_equal_whatever_the_source():
    text = (EX / "vehicle.toml").read_text()
    assert load_vehicle(EX / "vehicle.toml") == load_vehicle("other.toml", text=text)


def test_missing_file_is_named(tmp_path):
    with pytest.raises(ConfigError, match="nope.toml: vehicle file not found"):
        load_vehicle(tmp_path / "nope.toml")


def test_wrong_kind_of_file_is_one_short_line():
    # a vehicle file given where the powertrain belongs: the file named once, the
    # problems capped, and a hint at the mix-up
    with pytest.raises(ConfigError) as info:
        load_powertrain("veh.toml", text=VEH)
    msg = str(info.value)
    assert "\n" not in msg and msg.count("veh.toml") == 1, msg
    assert msg.startswith("veh.toml: powertrain key mass_kg: required key is missing"), msg
    assert "more problem(s)" in msg and msg.endswith("(is this a powertrain file?)"), msg


# the forms issue 2 says other programs will write, verbatim (the examples may grow keys)
ISSUE_VEHICLE = """\
name = "PF 2.4 FWD"
reference_point_mm = [-223.0, 25.0, 145.0]   # where rigid chassis motion is aggregated

[input]
acceleration_units = "g"    # "g", "mm/s^2" or "m/s^2"
dc_coupled = false          # true when the accelerometers also read gravity

[accelerometers.A]
location_mm = [-590.0, -455.0, 280.0]
channels = ["1", "2", "3"]  # channel ids for x, y, z
polarity = [1, 1, 1]

[accelerometers.B]
location_mm = [-590.0, 490.0, 280.0]
channels = ["4", "5", "6"]
polarity = [1, 1, 1]

[accelerometers.C]
location_mm = [515.0, -225.0, -80.0]
channels = ["7", "8", "9"]
polarity = [1, 1, 1]

[mounts.A]
location_mm = [-182.0, -453.0, 370.0]
accelerometer = "A"

[mounts.B]
location_mm = [-200.0, 492.0, 391.0]
accelerometer = "B"

[mounts.C]
location_mm = [184.0, -131.0, -86.0]
accelerometer = "C"
"""

ISSUE_POWERTRAIN = """\
name = "PF 2.4 basic"
mass_kg = 244.0
cm_mm = [-223.0, 25.0, 145.0]

[inertia_kg_mm2]   # about the centre of mass, products as integrals (xy = ∫ x y dm)
xx = 19.062e6
yy = 9.324e6
zz = 16.234e6
xy = -1.510e6
yz = 0.272e6
xz = 2.417e6

[mounts.A]
location_mm = [-182.0, -453.0, 370.0]
stiffness_n_per_mm = [2000.0, 2000.0, 2000.0]
damping_n_s_per_mm = [15.0, 15.0, 15.0]

[mounts.B]
location_mm = [-200.0, 492.0, 391.0]
stiffness_n_per_mm = [2000.0, 2000.0, 2000.0]
damping_n_s_per_mm = [15.0, 15.0, 15.0]

[mounts.C]
location_mm = [184.0, -131.0, -86.0]
stiffness_n_per_mm = [2000.0, 2000.0, 2000.0]
damping_n_s_per_mm = [15.0, 15.0, 15.0]
"""


def test_issue_forms_are_accepted_verbatim():
    v = load_vehicle("vehicle.toml", text=ISSUE_VEHICLE)
    p = load_powertrain("powertrain.toml", text=ISSUE_POWERTRAIN)
    check_compatible(v, p)
    assert v.name == "PF 2.4 FWD" and p.name == "PF 2.4 basic"
    assert v.accelerometers["B"].channels == ("4", "5", "6")
    assert v.accelerometers["C"].location_mm == (515.0, -225.0, -80.0)
    assert p.inertia_kg_mm2.xz == 2.417e6 and p.mounts["C"].damping_n_s_per_mm == (15.0,) * 3
