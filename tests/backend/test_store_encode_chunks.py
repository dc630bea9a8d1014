"""The container encoder builds the min/max pyramid chunk by chunk (issue 15: bounded
memory); the stored levels equal the pyramid of the whole channel at once."""

from __future__ import annotations

import numpy as np
import pytest

from backend.store import chunked
from backend.store.chunked import GroupReader, encode_group, header_hash


@pytest.mark.parametrize("n", [100, 128, 129, 1000, 4097, 20000])
@pytest.mark.parametrize("dtype", ["<f8", "<f4"])
def test_chunked_pyramid_equals_whole_channel(monkeypatch, n, dtype):
    monkeypatch.setattr(chunked, "CHUNK", 512)  # many chunks (a multiple of BLOCK)
    y = np.random.default_rng(n).standard_normal(n) * 10.0
    y[n // 2] = 50.0  # one extreme inside a chunk
    blob, header = encode_group([("a", "g", y)], dt=0.01, t0=0.0, dtypes=[dtype])
    p = chunked._PREFIX.size
    hb = blob[p:p + chunked._PREFIX.unpack(blob[:p])[2]]
    rd = GroupReader(lambda a, m: blob[a:a + m], name="t", header_sha256=header_hash(hb),
                     header_len=len(hb))
    assert np.array_equal(rd.read(0), y.astype(dtype).astype(np.float64))
    whole = chunked._pyramid(y.astype(dtype))
    assert len(header["channels"][0]["levels"]) == len(whole)
    for li, lev in enumerate(whole):
        got = rd._level(0, li, 0, len(lev.mn))
        for g, w in zip(got, (lev.mn, lev.mx, lev.imn, lev.imx, lev.ss), strict=True):
            assert np.array_equal(g, w)
