"""Smoke tests on the real nCode files in ../shared/data/real (skip when absent)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import rainflow as rf

from vmast.cli import main
from vmast.fatigue import FatigueSettings, correlate, fatigue_table, pseudo_damage, rainflow
from vmast.io import read_timeseries

KERB = ["kerb_lhfx.dac", "kerb_lhfy.dac", "kerb_lhfz.dac", "kerb_lhrx.dac", "kerb_lhry.dac",
        "kerb_lhrz.dac"]
RSP = ["test1.rsp", "SignalExample.rsp"]


@pytest.mark.parametrize("name", KERB + RSP)
def test_real_file_counts_like_the_package(real_data_dir: Path, name: str):
    cs = read_timeseries(real_data_dir / name)
    assert len(cs) >= 1
    for ch in cs.channels:
        r = rainflow(ch)
        ref = [tuple(float(v) for v in c) for c in rf.extract_cycles(ch.data.tolist())]
        assert r.cycles() == ref, ch.name
        assert r.max_range == pytest.approx(ch.data.max() - ch.data.min(), rel=0, abs=0)
        d = pseudo_damage(ch, k=5.0, ref=max(r.max_range, 1.0))
        assert np.isfinite(d) and d > 0.0
        # a gate of 5 % of the largest range removes the small cycles, keeps the largest
        g = rainflow(ch, gate=0.05 * r.max_range)
        assert g.total_count < r.total_count
        assert g.max_range == r.max_range and g.range.min() >= 0.05 * r.max_range


def test_real_fatigue_table_and_correlation(real_data_dir: Path):
    cs = read_timeseries(real_data_dir / "kerb_lhfz.dac")
    rear = read_timeseries(real_data_dir / "kerb_lhrz.dac")
    s = FatigueSettings(k=5.0, ref=1000.0)
    (row,) = fatigue_table(cs, s)
    assert row["units"] == "N" and row["n_samples"] == 4001
    assert row["rms"] == pytest.approx(cs.channels[0].stats()["rms"], rel=1e-12)
    c = correlate(cs.channels[0], rear.channels[0], s)
    assert c["alignment"]["fs_hz"] == pytest.approx(800.0, rel=1e-6)
    assert c["ratios"]["pseudo_damage"] == pytest.approx(
        row["pseudo_damage"] / fatigue_table(rear, s)[0]["pseudo_damage"], rel=1e-12)
    assert -1.0 <= c["correlation"] <= 1.0
    json.dumps(c, allow_nan=False)


def test_real_files_through_the_cli(real_data_dir: Path, tmp_path: Path, capsys):
    out = tmp_path / "real.json"
    files = [str(real_data_dir / n) for n in KERB + RSP]
    assert main(["fatigue", *files, "--ref", "1000", "--json", str(out)]) == 0
    text = capsys.readouterr().out
    assert "009 LHF Wheel Fore/A" in text and "FDO_54xLoc_sh" in text
    doc = json.loads(out.read_text())
    assert len(doc["files"]) == len(files)
    assert all(r["pseudo_damage"] >= 0.0 for f in doc["files"] for r in f["channels"])
    # a simulated-vs-test comparison of the two RPC files (same channel names)
    assert main(["fatigue", str(real_data_dir / "test1.rsp"), "--vs",
                 str(real_data_dir / "SignalExample.rsp")]) == 0
    text = capsys.readouterr().out
    assert text.count("FDO_54xLoc_sh") >= 3


def test_real_rate_mismatch_policy_through_the_cli(real_data_dir: Path, capsys):
    argv = ["fatigue", str(real_data_dir / "test1.rsp"), "--vs",
            str(real_data_dir / "kerb_lhfz.dac"), "--map", "FDO_54xLoc_sh=001 LHF Wheel Vertic"]
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert "250 Hz" in err and "800 Hz" in err and "--resample" in err
    assert main([*argv, "--resample", "--json", "-"]) == 0
    doc = json.loads(capsys.readouterr().out)
    (c,) = doc["comparisons"]
    assert c["alignment"]["resampled"] is True and c["alignment"]["fs_hz"] == pytest.approx(250.0)
    # 2048 samples (8.192 s) of simulation against 4001 test samples at 800 Hz, which
    # resample_poly(up=5, down=16) turns into ceil(4001 · 5 / 16) = 1251: the common span
    assert c["alignment"]["n_samples"] == 1251
    assert any("trimmed" in w for w in c["warnings"])
