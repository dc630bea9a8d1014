"""The chunked container (``backend.store.chunked``): bit-exact round trips, and plot
envelopes from the min/max pyramid checked against a brute-force computation over every
sample (written here from the definition, not from the module), reading O(points)."""

from __future__ import annotations

import hashlib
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


@pytest.mark.parametrize("version,hash_of", [
    (1, lambda d: hashlib.sha256(d).hexdigest()[:32]),
    (2, lambda d: hashlib.blake2b(d, digest_size=16).hexdigest())])
def test_segment_hashes_are_those_of_the_version_and_both_versions_read(monkeypatch, version,
                                                                      hash_of):
    """Version 1 hashes segments with SHA-256 truncated to 128 bits, version 2 with
    BLAKE2b-128: whichever a machine writes, its containers read bit for bit and damage to
    any segment is found."""
    import backend.store.chunked as chunked

    monkeypatch.setattr(chunked, "VERSION", version)
    y = _signal(CHUNK + 1000)
    blob, header = encode_group([("c", "N", y)], dt=1 / 512, t0=0.0)
    monkeypatch.undo()
    assert header["version"] == version and blob[4] == version
    off, length, h = header["channels"][0]["chunks"][0][:3]
    seg = blob[len(blob) - sum(e[1] for e in _entries(header)) + off:][:length]
    assert h == hash_of(seg)
    np.testing.assert_array_equal(_reader(blob, header).read(0), y)
    assert _reader(blob, header).envelope(0, max_points=100)["y"]
    hb = json.dumps(header, separators=(",", ":")).encode()
    assert _reader(blob, header).verify() == len(blob) - 12 - len(hb)
    bad = bytearray(blob)
    bad[-100] ^= 0x01          # in the last pyramid segment
    with pytest.raises(CorruptData, match="'c' pyramid level .* does not match"):
        _reader(bytes(bad), header).verify()


def test_a_process_writes_the_version_whose_hash_is_faster_here(monkeypatch):
    import backend.store.chunked as chunked

    assert chunked.VERSION is None   # (the default: chosen by measurement)
    measured = chunked._seconds_per_version()
    assert set(measured) == {1, 2} and all(t > 0 for t in measured.values())
    # SHA-256 (1) only where it is clearly the faster: near-equal machines stay on BLAKE2b
    for timings, expect in (({1: 0.2e-3, 2: 0.5e-3}, 1), ({1: 0.9e-3, 2: 0.5e-3}, 2),
                            ({1: 0.45e-3, 2: 0.5e-3}, 2)):
        monkeypatch.setattr(chunked, "_chosen", None)
        monkeypatch.setattr(chunked, "_seconds_per_version", lambda t=timings: dict(t))
        assert chunked.write_version() == expect
        _, header = encode_group([("c", "N", _signal(1000))], dt=1 / 512, t0=0.0)
        assert header["version"] == expect
    # measured once per process: a later, different timing does not change it
    monkeypatch.setattr(chunked, "_seconds_per_version", lambda: {1: 0.0, 2: 1.0})
    assert chunked.write_version() == 2


def test_an_unknown_container_version_is_refused_by_name():
    # a container as a later VMAST might write it: version 7 in its prefix and its header
    blob, header = encode_group([("c", "N", _signal(1000))], dt=1 / 512, t0=0.0)
    hb = json.dumps(header, separators=(",", ":")).encode()
    header7 = dict(header, version=7)
    hb7 = json.dumps(header7, separators=(",", ":")).encode()
    assert len(hb7) == len(hb)
    blob7 = blob[:4] + bytes([7]) + blob[5:12] + hb7 + blob[12 + len(hb):]
    with pytest.raises(CorruptData, match="version 7 is not known"):
        _reader(blob7, header7)


def _entries(header):
    for c in header["channels"]:
        yield from c["chunks"]
        for lev in c["levels"]:
            yield from lev["chunks"]
