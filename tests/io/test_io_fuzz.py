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
