"""Event quality checks on synthetic events with injected faults of known place and size.

Acceptance of issue #14: recall >= 95 % for spikes of 5–20 σ, drop-outs of 5–200 ms,
clipping at 90 % of the peak and offset steps; at most 1 false flag per 100 s of clean data;
after ``qa = "repair"`` of spikes and drop-outs up to 20 ms the mount loads' pseudo-damage
within 2 % of the fault-free event's.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from vmast.config import load_powertrain, params_for_preset
from vmast.drivefile import make_drive_file
from vmast.errors import InputError
from vmast.fatigue import pseudo_damage
from vmast.io import Channel, ChannelSet
from vmast.quality import QualitySettings, check_channel, check_channels, repair_channels
from vmast.synthetic import make_event
from vmast.synthetic.faults import inject_faults, score_flags

EX = Path(__file__).resolve().parents[2] / "examples" / "pf24"
FS = 512.0


@pytest.fixture(scope="module")
def clean_events():
    return [make_event(duration_s=100.0, seed=seed) for seed in range(4)]


def _noise(n=20_000, seed=0, band_hz=60.0):
    rng = np.random.default_rng(seed)
    # band-limited like an accelerometer after its anti-alias filter
    from scipy.signal import butter, sosfiltfilt
    return sosfiltfilt(butter(4, band_hz, fs=FS, output="sos"), rng.standard_normal(n)) * 3.0


def test_each_kind_is_found_where_it_was_put():
    x = _noise()
    sig = x.std()
    x[14000:] += 1.5 * sig                   # offset step
    peak = np.abs(x).max()
    y = np.clip(x, -0.9 * peak, 0.9 * peak)  # clipping (after the offset, as an ADC does)
    y[3000] += 8 * sig                       # spike
    y[6000:6020] = 0.0                       # 39 ms of zeros
    y[9000:9010] = y[8999]                   # held value, 20 ms
    flags = check_channel(Channel("7", "g", 1 / FS, y))
    kinds = {(f.kind, round(f.start_s, 3)) for f in flags}
    assert ("spike", round(3000 / FS, 3)) in kinds
    assert ("dropout", round(6000 / FS, 3)) in kinds
    assert ("dropout", round(8999 / FS, 3)) in kinds or ("dropout", round(9000 / FS, 3)) in kinds
    assert any(k == "clipping" for k, _ in kinds)
    jump = [f for f in flags if f.kind == "offset_jump"]
    assert len(jump) == 1 and abs(jump[0].size - 1.5 * sig) < 0.3 * sig
    assert abs(0.5 * (jump[0].start_s + jump[0].end_s) - 14000 / FS) < 0.3
    spike = next(f for f in flags if f.kind == "spike")
    assert spike.channel == "7" and spike.units == "g" and spike.samples == 1
    assert spike.size == pytest.approx(8 * sig, rel=0.15)
    zeros = next(f for f in flags if f.kind == "dropout" and f.start_s == pytest.approx(6000 / FS))
    assert zeros.samples == 20 and zeros.end_s == pytest.approx(6019 / FS)


def test_non_finite_and_drift():
    x = _noise(40_000, seed=1)
    x[100:104] = np.nan
    flags = check_channel(Channel("n", "g", 1 / FS, x))
    nf = [f for f in flags if f.kind == "non_finite"]
    assert len(nf) == 1 and nf[0].samples == 4 and nf[0].start_s == pytest.approx(100 / FS)
    drift = _noise(40_000, seed=2) + np.linspace(0, 2.0, 40_000) * 3.0
    assert [f.kind for f in check_channel(Channel("d", "g", 1 / FS, drift))] == ["drift"]


def test_clean_synthetic_events_have_at_most_one_false_flag_per_100_s(clean_events):
    flags = [f for se in clean_events for f in check_channels(se.event).flags]
    seconds = sum(se.event.duration for se in clean_events)
    assert len(flags) <= seconds / 100.0, [f.to_dict() for f in flags]


def test_recall_on_injected_faults(clean_events):
    found = total = false = 0
    for i, se in enumerate(clean_events):
        fe = inject_faults(se.event, seed=100 + i, spikes=12, dropouts=8, clipping=1,
                           offset_steps=1)
        kinds = {f.kind for f in fe.faults}
        assert kinds == {"spike", "dropout", "clipping", "offset_jump"}
        sc = score_flags(fe.faults, check_channels(fe.event).flags, fs_hz=FS)
        found += sc["found"]
        total += sc["faults"]
        false += sc["false_flags"]
    assert total >= 80
    assert found / total >= 0.95, f"recall {found}/{total}"
    assert false <= sum(se.event.duration for se in clean_events) / 100.0


def test_repair_interpolates_short_faults_and_leaves_long_ones():
    x = _noise(10_000, seed=3, band_hz=10.0)   # content a 16 ms gap can be bridged over
    truth = x.copy()
    x[2000] += 10 * x.std()
    x[5000:5008] = 0.0        # 15.6 ms: repaired
    x[7000:7050] = 0.0        # 98 ms: flagged, not invented
    cs = ChannelSet([Channel("1", "g", 1 / FS, x)], name="ev")
    fixed, rep = repair_channels(cs, check_channels(cs))
    y = fixed["1"].data
    assert abs(y[2000] - truth[2000]) < 0.05 * x.std()
    assert np.max(np.abs(y[5000:5008] - truth[5000:5008])) < 0.1 * x.std()
    assert np.all(y[7000:7050] == 0.0)
    done = {(r.kind, r.samples) for r in rep.repairs}
    assert done == {("spike", 1), ("dropout", 8)}
    assert [f.repaired for f in rep.flags if f.samples == 50] == [False]
    assert np.array_equal(np.delete(y, np.r_[2000, 5000:5008]), np.delete(x, np.r_[2000, 5000:5008]))


def test_real_rpc_files_are_clean(real_data_dir):
    from vmast.io import read_rpc3

    for name in ("test1.rsp", "SignalExample.rsp"):
        flags = check_channels(read_rpc3(real_data_dir / name)).flags
        assert flags == (), [f.to_dict() for f in flags]


def test_refuse_names_the_flags_and_warn_reports_them():
    se = make_event(duration_s=20.0, seed=7)
    fe = inject_faults(se.event, seed=7, spikes=2, dropouts=0, clipping=0, offset_steps=0)
    bad = fe.faults[0]
    with pytest.raises(InputError, match=rf"qa = 'refuse'.*spike on {bad.channel} at"):
        make_drive_file(fe.event, se.vehicle, params_for_preset("accurate", qa="refuse"))
    rep = make_drive_file(fe.event, se.vehicle, params_for_preset("accurate")).report
    q = rep["quality"]
    assert q["mode"] == "warn" and q["counts"] == {"spike": 2} and q["repairs"] == []
    assert {f["channel"] for f in q["flags"]} == {f.channel for f in fe.faults}
    assert any(w.startswith("event quality: 2 flags") for w in rep["warnings"])


def test_repair_restores_the_mount_loads_pseudo_damage_within_2_percent():
    from vmast.shaking import shake

    pt = load_powertrain(EX / "powertrain.toml")
    se = make_event(duration_s=60.0, seed=3)
    fe = inject_faults(se.event, seed=3, spikes=10, dropouts=8, clipping=0, offset_steps=0,
                       max_dropout_s=0.020)

    def damage(event, qa):
        df = make_drive_file(event, se.vehicle, params_for_preset("accurate", qa=qa))
        loads = shake(df.drive, pt).loads
        return {c.name: pseudo_damage(c.data, k=5.0) for c in loads.channels
                if c.name.startswith("F_")}, df.report

    ref, _ = damage(se.event, "warn")
    fixed, report = damage(fe.event, "repair")
    raw, _ = damage(fe.event, "warn")
    assert len(report["quality"]["repairs"]) == len(fe.faults)
    assert all(f["repaired"] for f in report["quality"]["flags"])
    worst = max(abs(fixed[k] / ref[k] - 1.0) for k in ref)
    assert worst <= 0.02, {k: fixed[k] / ref[k] - 1 for k in ref}
    # and the faults mattered: unrepaired, the damage is far off
    assert max(abs(raw[k] / ref[k] - 1.0) for k in ref) > 0.2


def test_settings_are_reported():
    cs = ChannelSet([Channel("1", "g", 1 / FS, _noise(5000))])
    d = check_channels(cs, settings=QualitySettings(spike_threshold=12.0)).to_dict()
    assert d["settings"]["spike_threshold"] == 12.0 and d["flags"] == []
