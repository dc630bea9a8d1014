"""correlate(): ratios, errors, PSD and histogram overlays, and the time-base policy."""

from __future__ import annotations

import json

import numpy as np
import pytest

from vmast.errors import InputError
from vmast.fatigue import FatigueSettings, correlate, pseudo_damage, rainflow
from vmast.io import Channel

FS = 512.0


def _noise(n=8192, seed=0, fs=FS, name="F_A_z", scale=250.0, t0=0.0) -> Channel:
    rng = np.random.default_rng(seed)
    return Channel(name=name, units="N", dt=1 / fs, data=rng.standard_normal(n) * scale, t0=t0)


def _sine(f_hz, amp, *, fs=FS, duration=16.0, t0=0.0, name="s", offset=0.0) -> Channel:
    t = t0 + np.arange(int(round(duration * fs))) / fs
    return Channel(name=name, units="N", dt=1 / fs, data=offset + amp * np.sin(2 * np.pi * f_hz * t),
                   t0=t0)


def test_identical_channels():
    a = _noise()
    r = correlate(a, a.with_data(a.data.copy(), name="test"))
    assert all(v == 1.0 for v in r["ratios"].values())
    assert r["nrmse"] == 0.0 and r["rmse"] == 0.0
    assert r["correlation"] == pytest.approx(1.0, abs=1e-12)
    assert r["pseudo_damage_error"] == 0.0
    assert r["warnings"] == []
    json.dumps(r, allow_nan=False)


def test_test_twice_the_simulation():
    a = _noise()
    k = 5.0
    r = correlate(a, a.with_data(2.0 * a.data), FatigueSettings(k=k, ref=100.0))
    assert r["ratios"]["pseudo_damage"] == pytest.approx(2.0**-k, rel=1e-12)
    for key in ("rms", "max", "min", "max_range"):
        assert r["ratios"][key] == pytest.approx(0.5, rel=1e-12)
        assert r[f"{key}_ratio"] == r["ratios"][key]
    assert r["pseudo_damage_ratio"] == r["ratios"]["pseudo_damage"]
    assert r["nrmse"] == pytest.approx(0.5, rel=1e-12)  # RMS(x − 2x) / RMS(2x)
    assert r["correlation"] == pytest.approx(1.0, abs=1e-12)
    assert r["sim"]["pseudo_damage"] == pseudo_damage(a.data, k=k, ref=100.0)
    assert r["settings"] == {"k": 5.0, "ref": 100.0, "measure": "range", "residue": "half",
                             "gate": 0.0}


def test_ratios_do_not_depend_on_reference_or_measure():
    a, b = _noise(seed=1), _noise(seed=2, name="T")
    ratios = {correlate(a, b, FatigueSettings(ref=ref, measure=m))["ratios"]["pseudo_damage"]
              for ref in (1.0, 37.0, 1000.0) for m in ("range", "amplitude")}
    vals = sorted(ratios)
    assert vals[-1] == pytest.approx(vals[0], rel=1e-12)


def test_independent_noise_is_uncorrelated():
    r = correlate(_noise(seed=1), _noise(seed=2, name="T"))
    assert abs(r["correlation"]) < 0.05
    assert r["nrmse"] == pytest.approx(np.sqrt(2.0), rel=0.05)
    assert r["ratios"]["rms"] == pytest.approx(1.0, rel=0.05)


def test_psd_of_a_sine():
    # 8 Hz sine, amplitude 100 N: the PSD peaks at 8 Hz and integrates to A²/2
    amp, f0 = 100.0, 8.0
    s = _sine(f0, amp)
    r = correlate(s, s.with_data(0.5 * s.data))
    f = np.asarray(r["psd"]["frequency_hz"])
    p_s, p_t = np.asarray(r["psd"]["sim"]), np.asarray(r["psd"]["test"])
    assert f[1] - f[0] == pytest.approx(FS / 1024)
    assert f[np.argmax(p_s)] == pytest.approx(f0)
    assert np.sum(p_s) * (f[1] - f[0]) == pytest.approx(amp**2 / 2, rel=1e-3)
    np.testing.assert_allclose(p_t, 0.25 * p_s, rtol=1e-12, atol=0)
    assert r["psd"]["units"] == "N^2/Hz"


def test_histogram_overlay():
    a, b = _noise(seed=3), _noise(seed=4, scale=400.0, name="T")
    r = correlate(a, b, bins=16)
    h = r["histogram"]
    edges = np.asarray(h["range_edges"])
    assert len(edges) == 17 and edges[0] == 0.0
    assert edges[-1] == max(rainflow(a).max_range, rainflow(b).max_range)
    assert sum(h["sim_counts"]) == pytest.approx(rainflow(a).total_count)
    assert sum(h["test_counts"]) == pytest.approx(rainflow(b).total_count)
    assert h["sim_exceedance"][0] == pytest.approx(sum(h["sim_counts"]))
    assert all(np.diff(h["test_exceedance"]) <= 0)


def test_settings_as_dict_and_residue():
    a = _noise()
    r = correlate(a, a.with_data(1.5 * a.data), {"residue": "repeat", "k": 3.0})
    assert r["ratios"]["pseudo_damage"] == pytest.approx(1.5**-3, rel=1e-12)
    assert r["settings"]["residue"] == "repeat"


# --- time-base policy ---------------------------------------------------------------

def test_different_rates_are_an_error_without_resample():
    with pytest.raises(InputError, match=r"512 Hz.*1024 Hz.*resample=True"):
        correlate(_sine(3.0, 1.0), _sine(3.0, 1.0, fs=1024.0))


@pytest.mark.parametrize("fs_test", [1024.0, 800.0, 256.0])
def test_resample_brings_the_test_to_the_simulation_rate(fs_test):
    s = _sine(3.0, 100.0, duration=20.0, offset=20.0)
    t = _sine(3.0, 100.0, fs=fs_test, duration=20.0, offset=20.0)
    r = correlate(s, t, resample=True)
    assert r["alignment"]["resampled"] is True
    assert r["alignment"]["fs_hz"] == FS
    assert any("resampled" in w for w in r["warnings"])
    # away from the ends the resampled sine is the same sine
    assert r["correlation"] == pytest.approx(1.0, abs=1e-3)
    assert r["ratios"]["rms"] == pytest.approx(1.0, abs=2e-3)


def test_unresamplable_rate_ratio():
    # 512 Hz from 518.8 kHz: the ratio 1/1013.3 has no p/q with q <= 1000 close to it
    s = _sine(3.0, 1.0, duration=1.0)
    t = _sine(3.0, 1.0, fs=FS * 1013.3, duration=1.0)
    with pytest.raises(InputError, match="cannot resample"):
        correlate(s, t, resample=True)


def test_different_lengths_compare_the_common_span():
    a = _noise(n=8192)
    b = a.with_data(a.data[:6000].copy())
    r = correlate(a, b)
    assert r["alignment"]["n_samples"] == 6000
    assert r["nrmse"] == 0.0 and r["ratios"]["pseudo_damage"] == 1.0
    assert r["sim"]["n_samples"] == r["test"]["n_samples"] == 6000
    assert any("trimmed" in w and "simulated" in w for w in r["warnings"])


def test_start_times_are_honoured():
    s = _sine(2.0, 50.0, duration=10.0)                 # 0 … 10 s
    t = _sine(2.0, 50.0, duration=6.0, t0=3.0)           # 3 … 9 s, same signal
    r = correlate(s, t)
    assert r["alignment"]["sim_offset"] == int(3.0 * FS)
    assert r["alignment"]["test_offset"] == 0
    assert r["alignment"]["t0_s"] == 3.0
    assert r["correlation"] == pytest.approx(1.0, abs=1e-9)
    assert r["nrmse"] == pytest.approx(0.0, abs=1e-9)


def test_no_overlap_is_an_error():
    with pytest.raises(InputError, match="no common time span"):
        correlate(_sine(2.0, 1.0, duration=2.0), _sine(2.0, 1.0, duration=2.0, t0=5.0))


def test_zero_test_channel_gives_none_ratios_and_valid_json():
    a = _noise()
    z = a.with_data(np.zeros(a.n), name="zero")
    r = correlate(a, z)
    assert r["ratios"]["pseudo_damage"] is None and r["ratios"]["rms"] is None
    assert r["nrmse"] is None and r["correlation"] is None and r["pseudo_damage_error"] is None
    json.dumps(r, allow_nan=False)


def test_unit_mismatch_warns():
    a = _noise()
    b = Channel(name="T", units="kN", dt=a.dt, data=a.data / 1000)
    r = correlate(a, b)
    assert any("units differ" in w for w in r["warnings"])


def test_bad_inputs():
    a = _noise()
    with pytest.raises(InputError, match="Channel"):
        correlate(a, a.data)
    bad = a.with_data(np.where(np.arange(a.n) == 5, np.nan, a.data), name="bad")
    with pytest.raises(InputError, match=r"test channel 'bad'.*index 5"):
        correlate(a, bad)
    with pytest.raises(InputError, match="bins"):
        correlate(a, a, bins=0)
