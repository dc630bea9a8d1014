"""Every real nCode file in ../shared/data/real reads with statistics matching its header.

DAC: the header's mean, standard deviation (N−1), max, min, RMS and extreme positions
were computed by nCode from the float32 samples, and are stored as float32. RPC III:
``NCODE_STAT1_CHAN_n`` = max, min, mean, std, rms printed with ~8 digits, computed by
nCode from its float data before quantisation to int16; the decoded values differ from
those by at most one quantisation step (nCode's SCALE is absmax/32768 and its raw
values stop at 32767, so the extreme loses up to one full step).
"""

from __future__ import annotations

import numpy as np
import pytest

from vmast.io import read_dac, read_event, read_rpc3, read_timeseries

# float32 header fields: half an ulp is 6e-8 relative; nCode accumulates in single
# precision, so allow a few ulps of the largest magnitude in the record
F32_RTOL = 1e-6


def _real(real_data_dir, pattern):
    files = sorted(real_data_dir.glob(pattern))
    assert files, f"no {pattern} files in {real_data_dir}"
    return files


def test_every_real_file_is_covered(real_data_dir):
    data_files = [p for p in real_data_dir.iterdir() if p.suffix.lower() != ".md"]
    for p in data_files:
        cs = read_timeseries(p)
        assert cs.n > 0, p.name


def test_dac_statistics_match_header(real_data_dir):
    for p in _real(real_data_dir, "*.dac"):
        ch = read_dac(p)
        assert ch.n == 4001 and ch.fs == pytest.approx(800.0, rel=1e-12), p.name
        assert ch.units == "N" and ch.meta["byteorder"] == "big" and ch.meta["version"] == 2
        hs = ch.meta["header_stats"]
        st = ch.stats()
        scale = max(abs(st["max"]), abs(st["min"]))
        # extremes are samples: exact
        assert st["max"] == hs["max"] and st["min"] == hs["min"], p.name
        for k in ("mean", "std", "rms"):
            assert st[k] == pytest.approx(hs[k], rel=F32_RTOL, abs=F32_RTOL * scale), (p.name, k)
        d = ch.data
        assert d[hs["pos_max"] - 1] == st["max"] and d[hs["pos_min"] - 1] == st["min"]
        assert abs(d[hs["pos_absmax"] - 1]) == np.abs(d).max()


def test_kerb_lhfz_figures(real_data_dir):
    ch = read_dac(real_data_dir / "kerb_lhfz.dac")
    assert ch.n == 4001 and ch.fs == 800.0
    assert round(ch.stats()["mean"]) == 5896
    assert ch.name == "001 LHF Wheel Vertic" and ch.meta["x_units"] == "seconds"


@pytest.mark.parametrize("name", ["test1.rsp", "SignalExample.rsp"])
def test_rpc3_statistics_match_ncode_stat1(real_data_dir, name):
    chans = read_rpc3(real_data_dir / name)
    assert len(chans) == 5
    assert [c.name for c in chans][:2] == ["FDO_54xLoc_sh", "ACC_76zGlob"]
    for ch in chans:
        assert ch.n == 2048 and ch.dt == 0.004
        assert ch.meta["data_type"] == "SHORT_INTEGER" and ch.meta["byteorder"] == "little"
        ref = ch.meta["ncode_stats"]
        st = ch.stats()
        step = ch.meta["scale"]
        # raw values may reach 32767 (nCode's absmax/32768 scaling)
        assert np.abs(ch.data).max() / step <= 32768
        for k in ("max", "min", "mean", "std", "rms"):
            # one quantisation step; SCALE is printed with 7 significant digits (relative
            # error up to 5e-7) and the reference with 8 (1e-7)
            tol = step * (1 + 1e-6) + 6e-7 * abs(ref[k])
            assert abs(st[k] - ref[k]) <= tol, (name, ch.name, k, st[k], ref[k], step)


def test_real_folder_events(real_data_dir):
    kerb = read_event(real_data_dir, name="kerb")
    assert kerb.names == ["lhfx", "lhfy", "lhfz", "lhrx", "lhry", "lhrz"]
    assert kerb["lhfz"].meta["title"] == "001 LHF Wheel Vertic"
    test1 = read_event(real_data_dir, name="test1")
    assert test1.names[-1] == "D_23magLo"


@pytest.mark.parametrize("byteorder", ["little", "big"])
def test_real_dac_rewritten_is_identical_data(real_data_dir, tmp_path, byteorder):
    from vmast.io import write_dac
    src = real_data_dir / "kerb_lhfz.dac"
    ch = read_dac(src)
    write_dac(tmp_path / "k.dac", ch, byteorder=byteorder)
    back = read_dac(tmp_path / "k.dac")
    np.testing.assert_array_equal(back.data, ch.data)
    assert back.meta["header_stats"] == ch.meta["header_stats"]
    if byteorder == "big":
        # the header words we write agree with nCode's, apart from INT#18 (undocumented)
        a, b = (tmp_path / "k.dac").read_bytes()[:512], src.read_bytes()[:512]
        assert [i for i in range(512) if a[i] != b[i]] == [162, 163]
