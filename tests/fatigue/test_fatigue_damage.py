"""Pseudo-damage, FatigueSettings and fatigue_table."""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest
import rainflow as rf
from hypothesis import given, settings
from hypothesis import strategies as st

from vmast.errors import ConfigError, InputError
from vmast.fatigue import FatigueSettings, damage_of_cycles, fatigue_table, pseudo_damage, rainflow
from vmast.io import Channel, ChannelSet

ASTM = [-2, 1, -3, 5, -1, 3, -4, 4, -2]


def test_astm_example_pseudo_damage():
    assert pseudo_damage(ASTM, k=5.0) == 67838.0
    assert pseudo_damage(ASTM, k=5.0, measure="amplitude") == 2119.9375
    # by hand: ½·3^5 + 1½·4^5 + ½·6^5 + 1·8^5 + ½·9^5
    assert pseudo_damage(ASTM) == 0.5 * 3**5 + 1.5 * 4**5 + 0.5 * 6**5 + 8**5 + 0.5 * 9**5


def test_astm_example_repeat_pseudo_damage():
    assert pseudo_damage(ASTM, residue="repeat") == 3**5 + 4**5 + 7**5 + 9**5


def test_reference_and_exponent():
    d1 = pseudo_damage(ASTM, k=3.0)
    assert d1 == 0.5 * 27 + 1.5 * 64 + 0.5 * 216 + 512 + 0.5 * 729
    assert pseudo_damage(ASTM, k=3.0, ref=2.0) == pytest.approx(d1 / 8.0, rel=1e-15)
    assert pseudo_damage(ASTM, k=3.0, measure="amplitude") == pytest.approx(d1 / 8.0, rel=1e-15)
    assert pseudo_damage(ASTM, k=2.5) == pytest.approx(
        0.5 * 3**2.5 + 1.5 * 4**2.5 + 0.5 * 6**2.5 + 8**2.5 + 0.5 * 9**2.5, rel=1e-14)


def test_gate_in_pseudo_damage():
    x = [0.0, 5.0, 4.0, 6.0, 0.0]
    assert pseudo_damage(x, k=2.0) == 1.0 + 36.0
    assert pseudo_damage(x, k=2.0, gate=2.0) == 36.0


@settings(max_examples=100, deadline=None)
@given(st.lists(st.integers(-100, 100), min_size=3, max_size=50),
       st.floats(0.5, 8.0), st.floats(0.5, 50.0))
def test_pseudo_damage_matches_package_cycles(x, k, ref):
    expected = sum(c * (r / ref) ** k for r, c in rf.count_cycles(x) if r > 0)
    assert pseudo_damage(x, k=k, ref=ref) == pytest.approx(expected, rel=1e-12, abs=0)


@settings(max_examples=100, deadline=None)
@given(st.lists(st.integers(-100, 100), min_size=3, max_size=50), st.integers(-5, 5))
def test_pseudo_damage_scaling(x, e):
    c = 2.0 ** e
    k = 5.0
    assert pseudo_damage(np.asarray(x, float) * c, k=k) == pytest.approx(
        pseudo_damage(x, k=k) * c**k, rel=1e-13)
    assert pseudo_damage(np.asarray(x, float) * c, k=k, ref=c) == pytest.approx(
        pseudo_damage(x, k=k), rel=1e-13)


def test_no_cycles_zero_damage():
    assert pseudo_damage([]) == 0.0
    assert pseudo_damage([1.0]) == 0.0
    assert pseudo_damage([2.0, 2.0, 2.0]) == 0.0


def test_two_dimensional_input_gives_one_number_per_channel():
    x = np.column_stack([ASTM, 2 * np.asarray(ASTM, float)])
    d = pseudo_damage(x, k=5.0)
    assert isinstance(d, np.ndarray) and d.shape == (2,)
    np.testing.assert_array_equal(d, [67838.0, 67838.0 * 32])


def test_nan_is_an_error():
    with pytest.raises(InputError, match="non-finite"):
        pseudo_damage([0.0, np.nan, 1.0])


def test_overflow_is_a_clear_error():
    with pytest.raises(ConfigError, match="overflows.*ref"):
        pseudo_damage([0.0, 1e100, 0.0], k=5.0)


def test_damage_of_cycles_equals_pseudo_damage():
    c = rainflow(ASTM)
    assert damage_of_cycles(c, k=5.0) == 67838.0


# --- settings -----------------------------------------------------------------------------

def test_settings_defaults_and_dict_roundtrip():
    s = FatigueSettings()
    assert s.to_dict() == {"k": 5.0, "ref": 1.0, "measure": "range", "residue": "half",
                           "gate": 0.0}
    s2 = FatigueSettings(k=3, ref=1000, measure="amplitude", residue="repeat", gate=50)
    assert FatigueSettings.from_dict(json.loads(json.dumps(s2.to_dict()))) == s2
    assert isinstance(s2.k, float) and isinstance(s2.ref, float)
    assert FatigueSettings.from_dict(None) == FatigueSettings()
    assert s2.describe("N") == "k=3, ref=1000 N, amplitude, residue repeat, gate 50 N"


def test_settings_are_frozen():
    with pytest.raises(dataclasses.FrozenInstanceError):
        FatigueSettings().k = 3.0  # type: ignore[misc]


@pytest.mark.parametrize("kwargs, match", [
    ({"k": 0}, r"k .*> 0.*0"),
    ({"k": -2.0}, r"k .*-2.0"),
    ({"k": float("nan")}, r"k must be finite"),
    ({"k": "5"}, r"k must be a number.*'5'"),
    ({"k": True}, r"k must be a number"),
    ({"ref": 0.0}, r"ref .*> 0"),
    ({"ref": float("inf")}, r"ref must be finite"),
    ({"gate": -0.1}, r"gate must be >= 0.*-0.1"),
    ({"measure": "peak"}, r"measure must be one of.*'peak'"),
    ({"residue": "full"}, r"residue must be one of.*'full'"),
])
def test_settings_validation(kwargs, match):
    with pytest.raises(ConfigError, match=match):
        FatigueSettings(**kwargs)


def test_settings_from_dict_rejects_unknown_keys():
    with pytest.raises(ConfigError, match=r"unknown fatigue setting.*'slope'"):
        FatigueSettings.from_dict({"k": 5, "slope": 3})


def test_pseudo_damage_validates_settings():
    with pytest.raises(ConfigError, match="k"):
        pseudo_damage(ASTM, k=0.0)
    with pytest.raises(ConfigError, match="measure"):
        pseudo_damage(ASTM, measure="amp")


# --- fatigue_table ----------------------------------------------------------------------------

def _set() -> ChannelSet:
    rng = np.random.default_rng(2)
    x = rng.standard_normal(2000) * 300.0
    return ChannelSet.from_array(np.column_stack([x, 2 * x, np.full(2000, 5.0)]),
                                 ["F_A_z", "F_B_z", "flat"], "N", 1 / 512, name="loads")


def test_fatigue_table_rows():
    cs = _set()
    s = FatigueSettings(k=5.0, ref=100.0)
    rows = fatigue_table(cs, s)
    assert [r["channel"] for r in rows] == ["F_A_z", "F_B_z", "flat"]
    for key in ("channel", "units", "cycles", "max_range", "pseudo_damage", "rms", "max",
                "min", "settings"):
        assert all(key in r for r in rows)
    a, b, flat = rows
    x = cs["F_A_z"].data
    assert a["units"] == "N"
    assert a["pseudo_damage"] == pseudo_damage(x, k=5.0, ref=100.0)
    assert b["pseudo_damage"] == pytest.approx(a["pseudo_damage"] * 32, rel=1e-12)
    assert a["cycles"] == rainflow(x).total_count == b["cycles"]
    assert a["max_range"] == pytest.approx(x.max() - x.min(), rel=0, abs=0)
    assert a["rms"] == pytest.approx(np.sqrt(np.mean(x * x)), rel=1e-15)
    assert (a["max"], a["min"]) == (x.max(), x.min())
    assert flat["cycles"] == 0.0 and flat["pseudo_damage"] == 0.0
    assert a["settings"] == s.to_dict()
    assert a["duration_s"] == pytest.approx(2000 / 512)
    json.dumps(rows, allow_nan=False)


def test_fatigue_table_accepts_lists_channels_and_dict_settings():
    cs = _set()
    rows = fatigue_table(cs.channels[:1], {"k": 3.0})
    assert rows[0]["settings"]["k"] == 3.0
    assert fatigue_table(cs["F_A_z"])[0]["settings"] == FatigueSettings().to_dict()


def test_fatigue_table_errors_name_the_channel():
    bad = Channel(name="F_C_x", units="N", dt=0.01, data=[0.0, 1.0, np.inf],
                  meta={"source": "run.rsp"})
    with pytest.raises(InputError, match=r"run.rsp: channel 'F_C_x'.*index 2"):
        fatigue_table([bad])
    with pytest.raises(InputError, match="Channel"):
        fatigue_table([np.zeros(3)])
    with pytest.raises(ConfigError, match="unknown"):
        fatigue_table(_set(), {"exponent": 5})
