"""The chunked container (``backend.store.chunked``): bit-exact round trips, and plot
envelopes from the min/max pyramid checked against a brute-force computation over every
sample (written here from the definition, not from the module), reading O(points)."""

from __future__ import annotations

import json

import numpy as np
import pytest

from backend.store.chunked import (
    BLOCK,
    CHUNK,
    CorruptData,
    GroupReader,
    encode_group,
    header_hash,
)


def _reader(blob, header, *, counter=None):
    hb = json.dumps(header, separators=(",", ":")).encode()

    def rd(a, n):
        if counter is not None:
            counter.append(n)
        return blob[a:a + n]

    return GroupReader(rd, name="test", header_sha256=header_hash(hb), header_len=len(hb))


def _signal(n, seed=0):
    rng = np.random.default_rng(seed)
    return np.cumsum(rng.normal(size=n)) + 50.0 * np.sin(np.arange(n) / 700.0)


def test_float64_round_trip_is_bit_exact_including_special_values():
    y = _signal(3 * CHUNK + 17)
    y[:6] = [-0.0, 5e-324, -5e-324, 1.7976931348623157e308, -1e-300, 1.0 + 2**-52]
    blob, header = encode_group([("F_A_z", "N", y), ("x", "mm", -y)], dt=1 / 512, t0=-2.0)
    r = _reader(blob, header)
    back = r.read(0)
    assert back.dtype == np.float64 and back.tobytes() == y.tobytes()  # bit-exact, -0.0 too
    assert r.read(1).tobytes() == (-y).tobytes()
    assert r.read(0, CHUNK - 5, 2 * CHUNK + 9).tobytes() == y[CHUNK - 5:2 * CHUNK + 9].tobytes()
    assert (r.n, r.dt, r.t0, r.names) == (len(y), 1 / 512, -2.0, ["F_A_z", "x"])


def test_float32_plot_arrays_keep_float32_precision():
    y = _signal(10_000)
    blob, header = encode_group([("roll", "deg", y)], dt=0.01, t0=0.0, dtypes=["<f4"])
    assert np.array_equal(_reader(blob, header).read(0), y.astype(np.float32).astype(np.float64))


def _brute(y, i0, i1):
    w = y[i0:i1]
    return w.max(), w.min(), float(np.sqrt(np.mean(w * w)))


@pytest.mark.parametrize("n", [BLOCK * 3, 100_000, 307_200, 1_000_003])
@pytest.mark.parametrize("max_points", [100, 2000])
def test_envelope_keeps_every_extreme_and_real_samples(n, max_points):
    y = _signal(n, seed=n)
    dt, t0 = 1 / 512, 0.25
    blob, header = encode_group([("c", "N", y)], dt=dt, t0=t0)
    r = _reader(blob, header)
    rng = np.random.default_rng(1)
    windows = [(None, None)] + [tuple(sorted(rng.uniform(t0, t0 + n * dt, 2))) for _ in range(6)]
    for ts, te in windows:
        e = r.envelope(0, max_points=max_points, t_start=ts, t_end=te)
        i0 = 0 if ts is None else max(0, int(np.floor((ts - t0) / dt)))
        i1 = n if te is None else min(n, int(np.ceil((te - t0) / dt)) + 1)
        assert e["n"] == i1 - i0
        assert len(e["y"]) <= max(max_points, 1) or not e["envelope"]
        t = np.asarray(e["t"])
        idx = np.rint((t - t0) / dt).astype(int)
        assert np.all(np.diff(idx) > 0) and idx.min() >= i0 and idx.max() < i1
        assert np.array_equal(np.asarray(e["y"]), y[idx])  # real samples at their times
        mx, mn, rms = _brute(y, i0, i1)
        assert e["stats"]["max"] == mx and e["stats"]["min"] == mn
        assert e["stats"]["rms"] == pytest.approx(rms, rel=1e-12)
        assert max(e["y"]) == mx and min(e["y"]) == mn
        if e["envelope"]:
            # every bucket of the window keeps its extremes: no sample of a bucket lies
            # outside the range of the envelope points around it
            nb = max_points // 2
            edges = i0 + (np.arange(nb + 1) * (i1 - i0)) // nb
            pos = np.searchsorted(idx, edges)
            for k in range(0, nb, max(1, nb // 25)):
                a, b = edges[k], edges[k + 1]
                if b <= a:
                    continue
                near = np.asarray(e["y"])[max(0, pos[k] - 2):pos[k + 1] + 2]
                assert y[a:b].max() <= near.max() and y[a:b].min() >= near.min()


def test_envelope_reads_o_points_not_o_samples():
    """The bytes read for a whole-channel envelope stay flat as the channel grows 4×."""
    read = {}
    for minutes in (10, 40):
        n = int(minutes * 60 * 512)
        y = _signal(n)
        blob, header = encode_group([("c", "N", y)], dt=1 / 512, t0=0.0)
        counter: list[int] = []
        r = _reader(blob, header, counter=counter)
        counter.clear()  # the header read (cached per object)
        e = r.envelope(0, max_points=2000)
        assert e["envelope"] and len(e["y"]) <= 2000
        read[minutes] = sum(counter)
        assert read[minutes] < 0.05 * len(blob), (read[minutes], len(blob))
    # a fixed bucket count: the levels read hold about as many blocks either way
    assert read[40] < 2.5 * read[10]


def test_a_damaged_segment_or_header_is_reported_never_returned():
    y = _signal(200_000)
    blob, header = encode_group([("c", "N", y)], dt=1 / 512, t0=0.0)
    hb = json.dumps(header, separators=(",", ":")).encode()
    bad = bytearray(blob)
    bad[len(bad) // 2] ^= 0x01  # one bit in the middle of the samples
    r = GroupReader(lambda a, n: bytes(bad[a:a + n]), name="job 7 result 'loads'",
                    header_sha256=header_hash(hb), header_len=len(hb))
    with pytest.raises(CorruptData, match="job 7 result 'loads'.*does not match"):
        for i in range(len(header["channels"])):
            r.read(i)
            r.envelope(i, max_points=200)
            r.envelope(i, max_points=200, t_start=0.0, t_end=1.0)
    tampered = bytearray(blob)
    tampered[20] = ord("x") if tampered[20] != ord("x") else ord("y")
    with pytest.raises(CorruptData, match="header"):
        GroupReader(lambda a, n: bytes(tampered[a:a + n]), name="other",
                    header_sha256=header_hash(hb) + "", header_len=len(hb))


def test_segment_hashes_are_blake2b_and_version_1_containers_still_read(monkeypatch):
    """Version 2 hashes segments with BLAKE2b-128; a version-1 container (SHA-256 truncated
    to 128 bits, as written before) reads bit for bit and its damage is still found."""
    import hashlib

    import backend.store.chunked as chunked

    y = _signal(CHUNK + 1000)
    blob, header = encode_group([("c", "N", y)], dt=1 / 512, t0=0.0)
    assert header["version"] == 2
    off, length, h = header["channels"][0]["chunks"][0][:3]
    seg = blob[len(blob) - sum(e[1] for e in _entries(header)) + off:][:length]
    assert h == hashlib.blake2b(seg, digest_size=16).hexdigest()
    assert _reader(blob, header).verify() == sum(e[1] for e in _entries(header))

    # a container as version 1 wrote it
    monkeypatch.setattr(chunked, "VERSION", 1)
    monkeypatch.setattr(chunked, "_h", lambda d: hashlib.sha256(d).hexdigest()[:32])
    blob1, header1 = encode_group([("c", "N", y)], dt=1 / 512, t0=0.0)
    monkeypatch.undo()
    assert header1["version"] == 1 and header1["channels"][0]["chunks"][0][2] != h
    np.testing.assert_array_equal(_reader(blob1, header1).read(0), y)
    assert _reader(blob1, header1).envelope(0, max_points=100)["y"]
    hb1 = json.dumps(header1, separators=(",", ":")).encode()
    assert _reader(blob1, header1).verify() == len(blob1) - 12 - len(hb1)
    bad = bytearray(blob1)
    bad[-100] ^= 0x01          # in the last pyramid segment
    with pytest.raises(CorruptData, match="'c' pyramid level .* does not match"):
        _reader(bytes(bad), header1).verify()


def test_an_unknown_container_version_is_refused_by_name(monkeypatch):
    import backend.store.chunked as chunked

    monkeypatch.setattr(chunked, "VERSION", 7)     # as a later VMAST might write
    blob, header = encode_group([("c", "N", _signal(1000))], dt=1 / 512, t0=0.0)
    monkeypatch.undo()
    with pytest.raises(CorruptData, match="version 7 is not known"):
        _reader(blob, header)


def _entries(header):
    for c in header["channels"]:
        yield from c["chunks"]
        for lev in c["levels"]:
            yield from lev["chunks"]
