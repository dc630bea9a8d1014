"""make_drive_file: contract, arrays, options, additional locations and bad input."""

from __future__ import annotations

import numpy as np
import pytest

from vmast.config import load_vehicle, params_for_preset
from vmast.drivefile import DriveFileResult, make_drive_file
from vmast.errors import ConfigError, InputError
from vmast.io.channel import Channel, ChannelSet
from vmast.synthetic import make_event


@pytest.fixture(scope="module")
def short():
    return make_event(duration_s=12.0, seed=5)


@pytest.fixture(scope="module")
def short_result(short) -> DriveFileResult:
    return make_drive_file(short.event, short.vehicle)


def test_contract_shapes_and_names(short, short_result) -> None:
    res = short_result
    assert res.drive.names == [f"{m}_{a}" for m in "ABC" for a in "xyz"]
    assert all(c.units == "mm" for c in res.drive.channels)
    assert res.drive.n == short.event.n and res.drive.dt == short.event.dt
    acc = [f"{m}_{a}" for m in "ABC" for a in "xyz"]
    for key, names, unit in (("accel_measured", acc, "g"), ("accel_rigid", acc, "g"),
                             ("accel_reproduced", acc, "g"), ("accel_residual", acc, "g"),
                             ("flex", acc, "mm"),
                             ("euler", ["roll", "pitch", "yaw"], "deg"),
                             ("relative", ["AB", "AC", "BC"], "mm")):
        cs = res.arrays[key]
        assert cs.names == names and all(c.units == unit for c in cs.channels), key
        assert cs.n == short.event.n
    assert res.locations is None
    # the residual is measured − rigid, sample by sample
    np.testing.assert_allclose(res.arrays["accel_residual"].to_array(),
                               res.arrays["accel_measured"].to_array()
                               - res.arrays["accel_rigid"].to_array(), atol=1e-12)
    with pytest.raises(AttributeError):
        res.drive = res.drive  # frozen


def test_measured_and_reproduced_agree(short_result) -> None:
    rep = short_result.report
    for row in rep["rigid_fit"].values():
        assert row["correlation"] > 0.98
        assert 0.9 < row["rms_ratio"] <= 1.01
        assert abs(row["reproduced_rms_ratio"] - 1) < 0.02
    a_m = short_result.arrays["accel_measured"].to_array()
    a_r = short_result.arrays["accel_reproduced"].to_array()
    inner = slice(600, -600)
    err = np.sqrt(np.mean((a_m - a_r)[inner] ** 2, 0)) / np.sqrt(np.mean(a_m[inner] ** 2, 0))
    assert np.max(err) < 0.05


def test_polarity_is_applied(short) -> None:
    veh = short.vehicle
    acc = dict(veh.accelerometers)
    acc["B"] = acc["B"].model_copy(update={"polarity": (1, -1, 1)})
    veh2 = veh.model_copy(update={"accelerometers": acc})
    flipped = [c.with_data(-c.data) if c.name == "5" else c for c in short.event.channels]
    r1 = make_drive_file(short.event, veh)
    r2 = make_drive_file(ChannelSet(flipped, name=short.event.name), veh2)
    np.testing.assert_allclose(r2.drive.to_array(), r1.drive.to_array(), atol=1e-9)


def test_units_m_per_s2(short) -> None:
    veh = short.vehicle.model_copy(update={"input": short.vehicle.input.model_copy(
        update={"acceleration_units": "m/s^2"})})
    si = ChannelSet([c.with_data(c.data * 9.80665, units="m/s^2")
                     for c in short.event.channels], name="si")
    np.testing.assert_allclose(make_drive_file(si, veh).drive.to_array(),
                               make_drive_file(short.event, short.vehicle).drive.to_array(),
                               atol=1e-9)


@pytest.mark.parametrize("over", [
    dict(edge_mode="zero"), dict(edge_mode="mean"), dict(edge_mode="window"),
    dict(rms_recovery="bandpass"), dict(rms_recovery="none"),
    dict(initial_processing="detrend"), dict(initial_processing="offset+detrend"),
    dict(flexibility=False), dict(lowpass_hz=0.0),
])
def test_thesis_options_run(short, over) -> None:
    res = make_drive_file(short.event, short.vehicle, params_for_preset("thesis", **over))
    assert np.all(np.isfinite(res.drive.to_array()))
    sf = res.report["scale_factors"]
    if over.get("rms_recovery") == "none":
        assert all(v == 1.0 for v in sf.values())
    else:
        assert all(0.5 < v < 2.0 for v in sf.values())
    if over.get("flexibility") is False:
        assert np.all(res.arrays["flex"].to_array() == 0.0)


def test_thesis_scale_factors_definition(short) -> None:
    """Eq. 4.7: after scaling, RMS(d v/dt) equals RMS(a) (direct recovery)."""
    from vmast.drivefile import signal as sg
    p = params_for_preset("thesis")
    res = make_drive_file(short.event, short.vehicle, p)
    sf = res.report["scale_factors"]
    assert sf["w_x"] != 1.0 and sf["v_z"] != 1.0
    # reconstruct: the angular scale factors bring RMS back for the running-mean-removed ω
    a = np.sin(2 * np.pi * 1.5 * np.arange(4000)[:, None] / 512.0)
    w = sg.running_mean_removal(sg.cumulative_integral(a, 1 / 512), 513)
    from vmast.drivefile.pipeline import _scale_factors
    s = _scale_factors(p, a, w, 1 / 512)
    assert sg.rms(np.gradient(w * s, 1 / 512, axis=0))[0] == pytest.approx(sg.rms(a)[0])


def test_flex_window_auto_meets_limit(short) -> None:
    p = params_for_preset("thesis", relative_limit_mm=0.05, flex_window_auto=True)
    res = make_drive_file(short.event, short.vehicle, p)
    assert res.report["flex_window"] < 129
    assert res.report["flex_window"] % 2 == 1
    assert res.report["max_relative_displacement_mm"] <= 0.05
    assert not any("rigidity limit" in w for w in res.report["warnings"])
    fixed = make_drive_file(short.event, short.vehicle,
                            params_for_preset("thesis", relative_limit_mm=0.05))
    assert fixed.report["flex_window"] == 129
    assert fixed.report["max_relative_displacement_mm"] > 0.05
    assert any("rigidity limit" in w for w in fixed.report["warnings"])


def test_small_rotation_warning(short) -> None:
    p = params_for_preset("accurate", small_rotation_limit_deg=0.5)
    res = make_drive_file(short.event, short.vehicle, p)
    assert any("small-rotation" in w for w in res.report["warnings"])


def test_additional_location_eq_4_10(short) -> None:
    veh = short.vehicle.model_copy(update={"locations": load_vehicle({
        **short.vehicle.model_dump(),
        "locations": {"atA": {"location_mm": list(short.vehicle.mounts["A"].location_mm),
                              "flex_ratios": {"A": 1.0}},
                      "mid": {"location_mm": [0.0, 0.0, 0.0],
                              "flex_ratios": {"A": 0.5, "B": 0.5}}}}).locations})
    res = make_drive_file(short.event, veh)
    loc = res.locations
    assert loc is not None and loc.names == [f"{n}_{a}" for n in ("atA", "mid") for a in "xyz"]
    # a location at mount A moving with A's flexibility is mount A
    np.testing.assert_allclose(loc.to_array(["atA_x", "atA_y", "atA_z"]),
                               res.drive.to_array(["A_x", "A_y", "A_z"]), atol=1e-9)
    assert res.report["additional_locations"]["mid"]["flex_ratios"] == {"A": 0.5, "B": 0.5}


# --------------------------------------------------------------------------- bad input

def _replace(event: ChannelSet, name: str, ch: Channel | None) -> list[Channel]:
    out = [c for c in event.channels if c.name != name]
    return out if ch is None else out + [ch]


def test_missing_channel_named(short) -> None:
    with pytest.raises(InputError, match=r"channel '5' \(accelerometers.B y\) is missing"):
        make_drive_file(_replace(short.event, "5", None), short.vehicle)


def test_duplicated_channel_named(short) -> None:
    chans = list(short.event.channels) + [short.event["3"]]
    with pytest.raises(InputError, match="'3' appears more than once"):
        make_drive_file(chans, short.vehicle)


def test_unequal_rate_named(short) -> None:
    c = short.event["7"]
    bad = Channel(name="7", units="g", dt=c.dt * 2, data=c.data)
    with pytest.raises(InputError, match="'7' is sampled at 256 Hz"):
        make_drive_file(_replace(short.event, "7", bad), short.vehicle)


def test_unequal_length_named(short) -> None:
    c = short.event["8"]
    with pytest.raises(InputError, match="'8' has .* samples"):
        make_drive_file(_replace(short.event, "8", c.with_data(c.data[:-10])), short.vehicle)


def test_nan_named(short) -> None:
    c = short.event["2"]
    d = c.data.copy()
    d[100] = np.nan
    with pytest.raises(InputError, match="'2' has 1 non-finite"):
        make_drive_file(_replace(short.event, "2", c.with_data(d)), short.vehicle)


def test_collinear_accelerometers(short) -> None:
    acc = dict(short.vehicle.accelerometers)
    acc["C"] = acc["C"].model_copy(update={"location_mm": (-590.0, 1435.0, 280.0)})
    veh = short.vehicle.model_copy(update={"accelerometers": acc})
    with pytest.raises(InputError, match="collinear"):
        make_drive_file(short.event, veh)


def test_window_too_long(short) -> None:
    p = params_for_preset("thesis", velocity_window=2 * short.event.n + 1)
    with pytest.raises(ConfigError, match="velocity_window .* longer than the record"):
        make_drive_file(short.event, short.vehicle, p)


@pytest.mark.parametrize("key", ["lowpass_hz", "highpass_hz", "flex_highpass_hz"])
def test_cutoff_above_nyquist(short, key) -> None:
    p = params_for_preset("accurate", **{key: 300.0})
    with pytest.raises(ConfigError, match=f"{key} = 300.0 Hz is not below the Nyquist"):
        make_drive_file(short.event, short.vehicle, p)
