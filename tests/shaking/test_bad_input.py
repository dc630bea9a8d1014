"""Bad input gets a clear error naming the parameter and value; divergence is caught."""

from __future__ import annotations

import numpy as np
import pytest
from shaking_helpers import EX, NAMES, PF24, random_drive, variant, zero_drive

from vmast.config import dump_toml, load_powertrain
from vmast.errors import ConfigError, InputError, ModelError
from vmast.io import Channel, ChannelSet
from vmast.shaking import shake

PT = (EX / "powertrain.toml").read_text()
CURVE = "\n[mounts.A.curve.z]\ndeflection_mm = {d}\nforce_n = {f}\n"


@pytest.mark.parametrize(("text", "expect"), [
    (PT.replace("mass_kg = 244.0", "mass_kg = -1.0"), ["mass_kg", "-1.0", "positive"]),
    (PT.replace("yy = 9.324e6", "yy = 0.0"), ["inertia_kg_mm2", "positive definite"]),
    (PT.replace("stiffness_n_per_mm = [2000.0, 2000.0, 2000.0]",
                "stiffness_n_per_mm = [2000.0, -2000.0, 2000.0]", 1),
     ["mounts.A.stiffness_n_per_mm", "-2000.0", "negative"]),
    (PT.replace("xy = -1.510e6", "xy = -20.0e6"), ["inertia_kg_mm2", "positive definite"]),
    (PT.replace("mass_kg = 244.0", "mass_kg = 0.0"), ["mass_kg", "0.0", "positive"]),
    (PT.replace("damping_n_s_per_mm = [15.0, 15.0, 15.0]",
                "damping_n_s_per_mm = [15.0, 15.0, -15.0]", 1),
     ["mounts.A.damping_n_s_per_mm", "-15.0", "negative"]),
    (PT.replace('[mounts.B]', 'rotational_stiffness_n_mm_per_deg = [1.0, -2.0, 0.0]\n'
                '[mounts.B]'), ["rotational_stiffness_n_mm_per_deg", "-2.0", "negative"]),
    (PT.replace('[mounts.B]', CURVE.format(d="[-1.0, 0.0, 0.5, 0.4]",
                                           f="[-10.0, 0.0, 5.0, 6.0]") + '[mounts.B]'),
     ["mounts.A.curve.z", "deflection_mm must be strictly increasing", "0.4"]),
    (PT.replace('[mounts.B]', CURVE.format(d="[-1.0, 0.0, 1.0]",
                                           f="[-10.0, 5.0, 4.0]") + '[mounts.B]'),
     ["mounts.A.curve.z", "force_n must be strictly increasing", "4.0"]),
    (PT.replace('[mounts.B]', CURVE.format(d="[-1.0, 0.0, 1.0]",
                                           f="[-10.0, 5.0]") + '[mounts.B]'),
     ["mounts.A.curve.z", "3 points", "2"]),
    (PT.replace('[mounts.B]', CURVE.format(d="[0.0]", f="[0.0]") + '[mounts.B]'),
     ["at least 2 points"]),
    (PT.replace('[mounts.B]', "\n[mounts.A.curve.w]\ndeflection_mm=[0.0,1.0]\nforce_n=[0.0,1.0]\n"
                '[mounts.B]'), ["mounts.A.curve.w"]),
    (PT + "\ngravity_m_per_s2 = -9.8\n", ["gravity_m_per_s2", "-9.8"]),
    (PT.replace('name = "PF 2.4 basic"', 'name = "x"\n[half_shaft]\nchannels = []\n'),
     ["half_shaft.channels", "at least one"]),
])
def test_bad_powertrain_files(text, expect):
    with pytest.raises(ConfigError) as info:
        load_powertrain("pt.toml", text=text)
    for part in expect:
        assert part in str(info.value), str(info.value)


def test_example_variants_load():
    base = load_powertrain(EX / "powertrain.toml")
    assert base.gravity_m_per_s2 == 9.80665 and base.half_shaft is None
    nl = load_powertrain(EX / "powertrain-nonlinear.toml")
    assert set(nl.mounts["C"].curve) == {"x", "y", "z"}
    assert nl.mounts["A"].rotational_stiffness_n_mm_per_deg == (2e6, 5e6, 1e6)
    for p in (base, nl):   # the extended file round-trips through TOML
        assert load_powertrain("again.toml", text=dump_toml(p)) == p
    hs = load_powertrain("hs.toml", text=PT + '\n[half_shaft]\nchannels = ["21", "22"]\n')
    assert hs.half_shaft.channels == ["21", "22"] and hs.half_shaft.scale_n_mm == 1.0
    assert load_powertrain("again.toml", text=dump_toml(hs)) == hs
    sf = load_powertrain(EX / "powertrain-stiff-front.toml")
    assert sf.mounts["A"].stiffness_n_per_mm == (2400.0,) * 3
    assert sf.mounts["C"].stiffness_n_per_mm == (2000.0,) * 3


def test_drive_lacking_a_mounts_channels(pf24):
    d = random_drive(0.5)
    drive = ChannelSet([d[k] for k in NAMES if k != "B_y"], name="drv")
    with pytest.raises(InputError, match=r"drv: lacks channel\(s\) B_y"):
        shake(drive, pf24)


def test_drive_channel_units_and_finite(pf24):
    d = random_drive(0.5)
    bad = ChannelSet([d[k] if k != "C_z" else d[k].with_data(d[k].data, units="g")
                      for k in NAMES])
    with pytest.raises(InputError, match="C_z.*'g'.*mm"):
        shake(bad, pf24)
    x = d["A_x"].data.copy()
    x[7] = np.nan
    nan = ChannelSet([d[k] if k != "A_x" else d[k].with_data(x) for k in NAMES])
    with pytest.raises(InputError, match="A_x.*non-finite.*index 7"):
        shake(nan, pf24)


def test_torque_at_another_rate_or_length(pf24):
    drive = zero_drive(1.0)
    with pytest.raises(InputError, match="T_hs.*1024 Hz.*512 Hz"):
        shake(drive, pf24, torque=Channel("T_hs", "N·mm", 1 / 1024, np.zeros(1024)))
    with pytest.raises(InputError, match="T_hs.*100 samples.*512"):
        shake(drive, pf24, torque=Channel("T_hs", "N·mm", drive.dt, np.zeros(100)))
    with pytest.raises(InputError, match="unknown units 'lbf'"):
        shake(drive, pf24, torque=Channel("T_hs", "lbf", drive.dt, np.zeros(drive.n)))


def test_unknown_method_and_init(pf24):
    with pytest.raises(InputError, match="method.*'rk45'"):
        shake(zero_drive(0.1), pf24, method="rk45")
    with pytest.raises(InputError, match="init.*'deflected'"):
        shake(zero_drive(0.1), pf24, init="deflected")


def test_divergence_large_drive_is_a_model_error(pf24):
    d = random_drive(1.0, rms_mm=400.0)
    with pytest.raises(ModelError, match="diverged at t = .* deflection exceeded 100 mm"):
        shake(d, pf24, method="heun")


def test_divergence_unstable_heun_is_a_model_error_not_nan():
    """Very stiff bushings: Heun at the sample step is unstable (ω h ≫ 1)."""
    pt = variant(all_mounts={"stiffness_n_per_mm": [2e6, 2e6, 2e6]})
    with pytest.raises(ModelError, match="diverged"):
        shake(random_drive(1.0, rms_mm=0.01), pt, method="heun")
    # the accurate integrators adapt their step to the stiffness and stay stable: RK4 to
    # the fastest rate (stability), ETDRK4 (exact linear part) to the fastest mode it must
    # follow in the nonlinear remainder
    drive = random_drive(0.3, rms_mm=0.01)
    base = shake(drive, load_powertrain(PF24)).summary["settings"]["substeps_per_sample"]
    for method, more in (("rk4", 100), ("accurate", 6 * base)):
        res = shake(drive, pt, method=method)
        assert res.summary["settings"]["substeps_per_sample"] > more, method
        assert all(np.all(np.isfinite(c.data)) for c in res.loads.channels)


def test_no_stiffness_no_equilibrium():
    d = {**PF24, "mounts": {k: {**v, "stiffness_n_per_mm": [0.0, 0.0, 0.0]}
                            for k, v in PF24["mounts"].items()}}
    with pytest.raises(ModelError, match="singular|static equilibrium"):
        shake(zero_drive(0.1), load_powertrain(d))


def test_half_shaft_torque_from_event():
    from vmast.shaking import half_shaft_torque

    pt = load_powertrain("hs.toml", text=PT + '\n[half_shaft]\nchannels = ["21", "22"]\n'
                                              'scale_n_mm = 1000.0\n')
    ev = ChannelSet([Channel("21", "N·m", 0.01, [1.0, 2.0]), Channel("22", "N·m", 0.01, [3.0, 4.0])],
                    name="lap")
    t = half_shaft_torque(ev, pt)
    assert t.name == "21+22" and t.units == "N·mm"
    np.testing.assert_allclose(t.data, [4000.0, 6000.0])
    assert half_shaft_torque(ev, load_powertrain(EX / "powertrain.toml")) is None
    with pytest.raises(InputError, match="lap: no torque channel.*'22'"):
        half_shaft_torque(ev.select(["21"]), pt)


def test_absurd_stiffness_is_refused_not_run_for_hours():
    """Stiffness in N/m typed as N/mm (×1e3 too stiff, here 2e9 N/mm): the automatic RK4 step
    would need tens of thousands of steps per sample; a clear ModelError instead."""
    pt = variant(all_mounts={"stiffness_n_per_mm": [2e9, 2e9, 2e9]})
    for method in ("accurate", "rk4"):      # ETDRK4 would manage, but the units are wrong
        with pytest.raises(ModelError, match=r"RK4 steps per sample.*more than 4096.*units"):
            shake(zero_drive(0.1), pt, method=method)
