"""Corrupted files give FileFormatError (or decode), never another exception type."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from vmast.errors import FileFormatError
from vmast.io import Channel, ChannelSet, parse_dac, parse_rpc3
from vmast.io.dac import dac_bytes
from vmast.io.rpc3 import rpc3_bytes

# numpy warnings (e.g. casting signalling NaNs) would leak to users: treat them as failures
pytestmark = pytest.mark.filterwarnings("error::RuntimeWarning")

_rng = np.random.default_rng(5)
DAC = dac_bytes(Channel(name="A_x", units="mm", dt=1 / 512, data=_rng.normal(size=300)),
                byteorder="big")
RPC = {dt: rpc3_bytes(ChannelSet.from_array(_rng.normal(size=(300, 2)), ["a", "b"], "N",
                                            1 / 512), data_type=dt, pts_per_frame=64)
       for dt in ("float", "short")}

# half of the edits land in the header, where the decoding decisions are made
edits = st.lists(st.tuples(st.one_of(st.integers(0, 600), st.integers(0, 10_000)),
                           st.integers(0, 255)), max_size=8)


def _corrupt(buf: bytes, cut: int | None, changes: list[tuple[int, int]]) -> bytes:
    out = bytearray(buf if cut is None else buf[:cut])
    for pos, val in changes:
        if out:
            out[pos % len(out)] = val
    return bytes(out)


@settings(max_examples=300, deadline=None)
@given(cut=st.one_of(st.none(), st.integers(0, len(DAC))), changes=edits)
def test_corrupt_dac(cut, changes):
    buf = _corrupt(DAC, cut, changes)
    try:
        ch = parse_dac(buf, source="fuzz.dac")
    except FileFormatError as e:
        assert str(e).startswith("fuzz.dac: ")
    else:
        assert np.all(np.isfinite(ch.data)) and ch.dt > 0 and ch.n > 0


@settings(max_examples=300, deadline=None)
@given(cut=st.one_of(st.none(), st.integers(0, len(RPC["short"]))), changes=edits,
       data_type=st.sampled_from(["float", "short"]))
def test_corrupt_rpc3(cut, changes, data_type):
    buf = _corrupt(RPC[data_type], cut, changes)
    try:
        chans = parse_rpc3(buf, source="fuzz.rsp")
    except FileFormatError as e:
        assert str(e).startswith("fuzz.rsp: ")
    else:
        assert all(np.all(np.isfinite(c.data)) and c.dt > 0 for c in chans)


# --- MAT / NPZ / CSV: a fixed set of corruptions (deterministic: scipy.io.loadmat has
# crashed the interpreter on corrupt files, so the walk in vmast.io.matfile must stop
# them first, and a random seed must not be able to take the test run down) -----------

def _corruptions(good: bytes, count: int, seed: int):
    rng = np.random.default_rng(seed)
    for _ in range(count):
        b = bytearray(good if rng.random() < 0.5 else good[:rng.integers(0, len(good))])
        for _ in range(rng.integers(1, 6)):
            if b:
                b[rng.integers(0, len(b))] = rng.integers(0, 256)
        yield bytes(b)


@pytest.mark.parametrize("ext", ["mat", "npz", "csv"])
def test_corrupt_mat_npz_csv(tmp_path, ext):
    from vmast.io import read_timeseries, write_timeseries
    cs = ChannelSet.from_array(np.random.default_rng(0).normal(size=(50, 2)), ["a", "b"], "N",
                               0.01)
    good = tmp_path / f"good.{ext}"
    write_timeseries(good, cs)
    p = tmp_path / f"fuzz.{ext}"
    for buf in _corruptions(good.read_bytes(), 300, seed=1):
        p.write_bytes(buf)
        try:
            back = read_timeseries(p)
        except FileFormatError as e:
            assert str(e).startswith(f"fuzz.{ext}: ")
        else:
            assert all(np.all(np.isfinite(c.data)) for c in back.channels)


def test_mat_unknown_small_element_type_is_refused(tmp_path):
    """Regression: scipy.io.loadmat segfaulted on this one-byte corruption."""
    from vmast.io import write_mat
    from vmast.io.matfile import read_mat
    cs = ChannelSet.from_array(np.random.default_rng(0).normal(size=(50, 2)), ["a", "b"], "N",
                               0.01)
    p = tmp_path / "x.mat"
    write_mat(p, cs)
    buf = bytearray(p.read_bytes())
    # find a small data element tag of type miUTF8 (16) holding one character and give it
    # an unknown type
    tag = np.array([16 | (1 << 16)], dtype="<u4").tobytes()
    pos = buf.find(tag, 128)
    assert pos > 0
    buf[pos] = 0xDF
    p.write_bytes(bytes(buf))
    with pytest.raises(FileFormatError, match=r"x\.mat: corrupt MAT file: bad small element"):
        read_mat(p)
