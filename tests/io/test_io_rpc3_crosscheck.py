"""Cross-check our RPC III files with the independent PyPI reader ``rpc3-file``.

Optional: skipped when the package is not installed (it is not a dependency). Known
defects of rpc3-file 1.0.0rc6 (see docs/file-formats.md) decide what is compared: it
refuses big-endian files and ignores SCALE for float data (we write 1.0), and we read
with ``strip=False``.
"""

from __future__ import annotations

import numpy as np
import pytest

from vmast.io import ChannelSet, read_rpc3, write_rpc3

rpc3 = pytest.importorskip("rpc3", reason="rpc3-file (optional cross-check) not installed")


# rpc3-file warns "Partially filled last group" when FRAMES is not a multiple of the
# frames per group; the last group is stored full size as the format requires
@pytest.mark.filterwarnings("ignore:Partially filled last group")
@pytest.mark.parametrize("data_type", ["float", "short"])
@pytest.mark.parametrize("n,pf,fpg", [(1000, None, 1), (3000, 256, 4), (50, 64, 2)])
def test_rpc3_file_reads_what_we_write(tmp_path, data_type, n, pf, fpg):
    rng = np.random.default_rng(n)
    cs = ChannelSet.from_array(rng.normal(size=(n, 3)) * [1, 50, 1e-3], ["A_x", "A_y", "A_z"],
                               ["mm", "N", "g"], 1 / 512)
    p = tmp_path / "x.rsp"
    write_rpc3(p, cs, data_type=data_type, pts_per_frame=pf, frames_per_group=fpg)
    theirs, params = rpc3.read(str(p), strip=False)
    ours = read_rpc3(p)
    assert [c.name for c in theirs] == cs.names and [c.unit for c in theirs] == ["mm", "N", "g"]
    for t, o in zip(theirs, ours, strict=True):
        assert t.dt == pytest.approx(o.dt, rel=1e-15)
        # they return F·Pf samples (the padding is zeros, as MTS writes it) as float32
        assert t.data.size >= o.n
        np.testing.assert_allclose(t.data[:o.n], o.data, rtol=1e-6, atol=1e-6 * o.data.std())
        assert np.all(t.data[o.n:] == 0.0)


def test_we_read_what_rpc3_file_writes(tmp_path):
    rng = np.random.default_rng(3)
    chans = [rpc3.Channel(name=f"c{i}", unit="N", dt=0.004, data=rng.normal(size=2048) * 10)
             for i in range(2)]
    p = tmp_path / "theirs.rsp"
    rpc3.write(str(p), chans, datatype=int)
    ours = read_rpc3(p)
    for t, o in zip(chans, ours, strict=True):
        step = o.meta["scale"]
        assert o.name == t.name and o.dt == 0.004
        assert np.abs(o.data[:2048] - t.data).max() <= 0.5 * step * (1 + 1e-5)
