"""RPC III reader and writer: layouts, data types, byte orders, bad input."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from vmast.errors import FileFormatError, InputError
from vmast.io import Channel, ChannelSet, parse_rpc3, read_rpc3, write_rpc3
from vmast.io.rpc3 import format_delta_t, parse_header, rpc3_bytes

# channel names that survive the header: printable ASCII/latin-1, no surrounding spaces
name_chars = st.characters(min_codepoint=0x21, max_codepoint=0x7E)
names = st.text(name_chars, min_size=1, max_size=40)


def _set(n=1000, nchan=3, dt=1 / 512, seed=0, t0=0.0):
    rng = np.random.default_rng(seed)
    data = rng.normal(size=(n, nchan)) * np.array([1.0, 100.0, 1e-3, 5.0][:nchan])
    return ChannelSet.from_array(data, [f"ch{i}" for i in range(nchan)],
                                 ["mm", "N", "g", "deg"][:nchan], dt, t0=t0)


def _records(buf: bytes) -> list[tuple[str, str]]:
    head, size = parse_header(buf)
    return list(head.items())


@pytest.mark.parametrize("byteorder", ["little", "big"])
@pytest.mark.parametrize("data_type", ["float", "short"])
def test_header_keywords(byteorder, data_type):
    cs = _set(n=1500)
    buf = rpc3_bytes(cs, data_type=data_type, byteorder=byteorder, time_type="DRIVE")
    head, size = parse_header(buf)
    keys = list(head)
    assert keys[:3] == ["FORMAT", "NUM_HEADER_BLOCKS", "NUM_PARAMS"]
    assert head["FORMAT"] == ("BINARY_IEEE_BIG_END" if byteorder == "big"
                              else "BINARY_IEEE_LITTLE_END")
    assert int(head["NUM_PARAMS"]) == len(head)
    assert size == int(head["NUM_HEADER_BLOCKS"]) * 512
    assert head["FILE_TYPE"] == "TIME_HISTORY" and head["TIME_TYPE"] == "DRIVE"
    assert head["DATA_TYPE"] == ("FLOATING_POINT" if data_type == "float" else "SHORT_INTEGER")
    assert head["DELTA_T"] == "1.953125E-03" and head["CHANNELS"] == "3"
    pf, pg, frames = int(head["PTS_PER_FRAME"]), int(head["PTS_PER_GROUP"]), int(head["FRAMES"])
    assert pf == 1024 and pg == 2048 and frames == 2
    assert head["VMAST_NSAMPLES"] == "1500"
    for c in (1, 2, 3):
        for k in ("MAP", "DESC", "UNITS", "SCALE", "LOWER_LIMIT", "UPPER_LIMIT"):
            assert f"{k}.CHAN_{c}" in head
    for c, ch in enumerate(cs.channels, start=1):
        scale = float(head[f"SCALE.CHAN_{c}"])
        if data_type == "float":
            assert scale == 1.0
        else:
            assert scale == pytest.approx(np.abs(ch.data).max() / 32752, rel=1e-7)
    itemsize = 4 if data_type == "float" else 2
    assert len(buf) == size + 3 * 2 * 1024 * itemsize


@pytest.mark.parametrize("byteorder", ["little", "big"])
def test_float_round_trip_is_float32_exact(tmp_path, byteorder):
    cs = _set(n=1234, t0=2.5)
    p = tmp_path / "a.rsp"
    write_rpc3(p, cs, byteorder=byteorder)
    back = read_rpc3(p)
    assert [c.name for c in back] == cs.names and [c.units for c in back] == ["mm", "N", "g"]
    for a, b in zip(cs.channels, back, strict=True):
        assert b.n == 1234 and b.dt == a.dt and b.t0 == 2.5
        np.testing.assert_array_equal(b.data, a.data.astype(np.float32))
        assert b.meta["source"] == "a.rsp" and b.meta["byteorder"] == byteorder


@pytest.mark.parametrize("byteorder", ["little", "big"])
def test_short_round_trip_within_half_a_step(tmp_path, byteorder):
    cs = _set(n=3000)
    p = tmp_path / "s.rsp"
    write_rpc3(p, cs, data_type="short", byteorder=byteorder)
    for a, b in zip(cs.channels, read_rpc3(p), strict=True):
        step = b.meta["scale"]
        assert step == pytest.approx(np.abs(a.data).max() / 32752, rel=1e-7)
        err = np.abs(b.data - a.data).max()
        assert err <= 0.5 * step * (1 + 1e-6)
        assert np.abs(b.data).max() == pytest.approx(np.abs(a.data).max(), rel=1e-6)


def _reference_layout(data: np.ndarray, pf: int, pg: int) -> bytes:
    """Independent encoder: loops over groups and channels, zero padding (as MTS)."""
    nchan, n = data.shape
    frames = math.ceil(n / pf)
    ngroups = math.ceil(frames * pf / pg)
    out = bytearray()
    padded = np.zeros((nchan, ngroups * pg), dtype="<f4")
    padded[:, :n] = data
    for g in range(ngroups):
        for c in range(nchan):
            out += padded[c, g * pg:(g + 1) * pg].tobytes()
    return bytes(out)


@pytest.mark.parametrize("n,pf,fpg", [(1000, 256, 1), (1000, 256, 2), (1000, 128, 4),
                                      (1024, 1024, 1), (1025, 512, 2), (7, 8, 1), (1, 1, 1)])
def test_group_layouts_match_an_independent_encoder(n, pf, fpg):
    cs = _set(n=n)
    data = cs.to_array().T.astype(np.float32)
    buf = rpc3_bytes(cs, pts_per_frame=pf, frames_per_group=fpg)
    head, size = parse_header(buf)
    ref = _reference_layout(data, pf, pf * fpg)
    assert len(buf) - size == len(ref)
    # the padding is zeros, as MTS writes it
    got = np.frombuffer(buf[size:], dtype="<f4").reshape(-1, 3, pf * fpg)
    want = np.frombuffer(ref, dtype="<f4").reshape(-1, 3, pf * fpg)
    flat_got = got.transpose(1, 0, 2).reshape(3, -1)
    flat_want = want.transpose(1, 0, 2).reshape(3, -1)
    np.testing.assert_array_equal(flat_got[:, :n], flat_want[:, :n])
    np.testing.assert_array_equal(flat_got[:, n:], 0.0)
    assert buf[size:] == ref
    back = parse_rpc3(buf)
    np.testing.assert_array_equal(np.array([c.data for c in back]), data)


def _foreign_file(data: np.ndarray, pf: int, pg: int, *, dtype="SHORT_INTEGER",
                  fmt="BINARY_IEEE_LITTLE_END", scales=None, extra=(), drop=(),
                  nblocks_extra=0) -> bytes:
    """An RPC III file as another tool writes it (zero padding, no VMAST keywords)."""
    nchan, n = data.shape
    frames = math.ceil(n / pf)
    recs = [("FORMAT", fmt), ("NUM_HEADER_BLOCKS", "0"), ("NUM_PARAMS", "0"),
            ("FILE_TYPE", "TIME_HISTORY"), ("TIME_TYPE", "RESPONSE"), ("DATA_TYPE", dtype),
            ("DELTA_T", "1.953125E-03"), ("CHANNELS", str(nchan)), ("PTS_PER_FRAME", str(pf)),
            ("PTS_PER_GROUP", str(pg)), ("FRAMES", str(frames))]
    scales = scales if scales is not None else [1.0] * nchan
    for c in range(nchan):
        recs += [(f"DESC.CHAN_{c + 1}", f"sig {c + 1}"), (f"UNITS.CHAN_{c + 1}", "N"),
                 (f"SCALE.CHAN_{c + 1}", repr(scales[c]))]
    recs += list(extra)
    recs = [r for r in recs if r[0] not in drop]
    nblocks = math.ceil(len(recs) / 4) + nblocks_extra
    recs[1] = ("NUM_HEADER_BLOCKS", str(nblocks))
    recs[2] = ("NUM_PARAMS", str(len(recs)))
    head = bytearray(nblocks * 512)
    for j, (k, v) in enumerate(recs):
        head[j * 128:j * 128 + len(k)] = k.encode()
        head[j * 128 + 32:j * 128 + 32 + len(v)] = v.encode()
    end = ">" if fmt == "BINARY_IEEE_BIG_END" else "<"
    np_dtype = f"{end}i2" if dtype == "SHORT_INTEGER" else f"{end}f4"
    ngroups = math.ceil(frames * pf / pg)
    padded = np.zeros((nchan, ngroups * pg))
    padded[:, :n] = data
    raw = padded.reshape(nchan, ngroups, pg).transpose(1, 0, 2).astype(np_dtype)
    return bytes(head) + raw.tobytes()


@pytest.mark.parametrize("fmt", ["BINARY_IEEE_LITTLE_END", "BINARY_IEEE_BIG_END", "BINARY"])
@pytest.mark.parametrize("pf,pg", [(512, 512), (256, 1024), (1024, 2048)])
def test_foreign_short_files(fmt, pf, pg):
    rng = np.random.default_rng(1)
    raw = rng.integers(-32768, 32768, size=(2, 1500))  # nCode raw values reach 32767
    buf = _foreign_file(raw, pf, pg, fmt=fmt, scales=[0.5, 2.0], nblocks_extra=3)
    chans = parse_rpc3(buf, source="f.rsp")
    frames = math.ceil(1500 / pf)
    assert [c.n for c in chans] == [frames * pf] * 2  # no true length: F·Pf samples
    np.testing.assert_array_equal(chans[0].data[:1500], raw[0] * 0.5)
    np.testing.assert_array_equal(chans[1].data[:1500], raw[1] * 2.0)
    assert np.all(chans[0].data[1500:] == 0)
    assert [c.name for c in chans] == ["sig 1", "sig 2"] and chans[0].units == "N"
    assert chans[0].dt == 1.953125e-3


def test_foreign_float_file_and_defaults():
    data = np.arange(64, dtype=float).reshape(2, 32)
    buf = _foreign_file(data, 16, 32, dtype="FLOATING_POINT",
                        drop=("DESC.CHAN_2", "SCALE.CHAN_1", "SCALE.CHAN_2", "FILE_TYPE"))
    chans = parse_rpc3(buf)
    assert chans[1].name == "CHAN_2"
    np.testing.assert_array_equal(np.array([c.data for c in chans]), data)


@settings(max_examples=50, deadline=None)
@given(n=st.integers(1, 2500), nchan=st.integers(1, 4),
       chan_names=st.lists(names, min_size=4, max_size=4, unique=True),
       data_type=st.sampled_from(["float", "short"]),
       byteorder=st.sampled_from(["little", "big"]),
       pf=st.sampled_from([None, 1, 64, 256, 1024]), fpg=st.sampled_from([1, 2, 4]),
       scale=st.floats(1e-6, 1e6), dt=st.floats(1e-5, 1.0), seed=st.integers(0, 2**16))
def test_round_trip_property(n, nchan, chan_names, data_type, byteorder, pf, fpg, scale, dt,
                             seed):
    rng = np.random.default_rng(seed)
    data = rng.normal(size=(n, nchan)) * scale
    cs = ChannelSet.from_array(data, chan_names[:nchan], "u", dt)
    back = parse_rpc3(rpc3_bytes(cs, data_type=data_type, byteorder=byteorder,
                                 pts_per_frame=pf, frames_per_group=fpg))
    assert [c.name for c in back] == chan_names[:nchan]
    for a, b in zip(cs.channels, back, strict=True):
        assert b.n == n and b.dt == dt
        if data_type == "float":
            np.testing.assert_array_equal(b.data, a.data.astype(np.float32))
        else:
            step = np.abs(a.data).max() / 32752
            assert np.abs(b.data - a.data).max() <= 0.5 * step * (1 + 1e-6)


def test_delta_t_text_reads_back_exactly():
    for dt in (1 / 512, 1 / 800, 1 / 3, 0.004, 5e-05, 1.0, 1e-7):
        s = format_delta_t(dt)
        assert float(s) == dt and "E" in s
    assert format_delta_t(1 / 512) == "1.953125E-03"


def test_writer_errors(tmp_path):
    p = tmp_path / "w.rsp"
    a = Channel(name="a", units="", dt=0.01, data=np.ones(10))
    with pytest.raises(InputError, match="same length"):
        write_rpc3(p, [a, Channel(name="b", units="", dt=0.01, data=np.ones(11))])
    with pytest.raises(InputError, match="sampled at"):
        write_rpc3(p, [a, Channel(name="b", units="", dt=0.02, data=np.ones(10))])
    with pytest.raises(InputError, match="time_type"):
        write_rpc3(p, [a], time_type="SOMETIMES")
    with pytest.raises(InputError, match="data_type"):
        write_rpc3(p, [a], data_type="double")
    with pytest.raises(InputError, match="power of two"):
        write_rpc3(p, [a], pts_per_frame=100)
    with pytest.raises(InputError, match="no channels"):
        write_rpc3(p, [])
    bad = a.with_data(np.array([1.0, np.inf] + [0.0] * 8))
    with pytest.raises(InputError, match="non-finite"):
        write_rpc3(p, [bad])
    assert list(tmp_path.iterdir()) == []


def test_constant_zero_channel_short():
    z = Channel(name="z", units="", dt=0.01, data=np.zeros(5))
    back = parse_rpc3(rpc3_bytes([z], data_type="short"))
    np.testing.assert_array_equal(back[0].data, np.zeros(5))


# --- bad input ----------------------------------------------------------------------

def _good() -> bytes:
    return rpc3_bytes(_set(n=100, nchan=2), data_type="short")


def _edit(buf: bytes, key: str, value: str | None) -> bytes:
    """Replace (or, with None, blank out) the value of ``key`` in the header."""
    out = bytearray(buf)
    nrec = int(parse_header(buf)[0]["NUM_PARAMS"])
    for j in range(nrec):
        k = out[j * 128:j * 128 + 32].split(b"\0", 1)[0].decode()
        if k == key:
            if value is None:
                out[j * 128:j * 128 + 128] = b"\0" * 128
            else:
                out[j * 128 + 32:j * 128 + 128] = value.encode().ljust(96, b"\0")
            return bytes(out)
    raise KeyError(key)


def test_empty_and_short(tmp_path):
    (tmp_path / "e.rsp").write_bytes(b"")
    with pytest.raises(FileFormatError, match=r"e\.rsp: the file is empty"):
        read_rpc3(tmp_path / "e.rsp")
    with pytest.raises(FileFormatError, match="shorter than one 512-byte"):
        parse_rpc3(_good()[:200], source="s.rsp")


def test_not_rpc():
    with pytest.raises(FileFormatError, match=r"x\.rsp: not an RPC III file"):
        parse_rpc3(b"hello" * 200, source="x.rsp")


@pytest.mark.parametrize("key", ["CHANNELS", "DELTA_T", "PTS_PER_FRAME", "PTS_PER_GROUP",
                                 "FRAMES"])
def test_missing_required_keyword(key):
    with pytest.raises(FileFormatError, match=rf"m\.rsp: .*misses required keyword.*{key}"):
        parse_rpc3(_edit(_good(), key, None), source="m.rsp")


def test_missing_scale_for_short_data():
    with pytest.raises(FileFormatError, match=r"SCALE\.CHAN_2"):
        parse_rpc3(_edit(_good(), "SCALE.CHAN_2", None), source="m.rsp")


@pytest.mark.parametrize("value", ["0", "-0.01", "nan", "inf", "abc", "5e-05x"])
def test_bad_delta_t(value):
    with pytest.raises(FileFormatError, match=r"d\.rsp: DELTA_T"):
        parse_rpc3(_edit(_good(), "DELTA_T", value), source="d.rsp")


@pytest.mark.parametrize("key,value,msg", [
    ("FORMAT", "ASCII", "unknown RPC III FORMAT"),
    ("DATA_TYPE", "DOUBLE", "unknown RPC III DATA_TYPE"),
    ("FILE_TYPE", "FATIGUE", "only TIME_HISTORY"),
    ("CHANNELS", "0", "CHANNELS = 0"),
    ("FRAMES", "two", "FRAMES = 'two' is not an integer"),
    ("NUM_PARAMS", "999", "does not fit"),
])
def test_bad_values(key, value, msg):
    with pytest.raises(FileFormatError, match=msg):
        parse_rpc3(_edit(_good(), key, value), source="b.rsp")


def test_data_shorter_than_groups():
    buf = _good()
    with pytest.raises(FileFormatError, match=r"t\.rsp: truncated data.*need"):
        parse_rpc3(buf[:-2], source="t.rsp")


def test_truncated_header():
    buf = _good()
    with pytest.raises(FileFormatError, match="truncated header"):
        parse_rpc3(_edit(buf, "NUM_HEADER_BLOCKS", "50"), source="h.rsp")


def test_nonfinite_float_samples():
    buf = bytearray(rpc3_bytes(_set(n=100, nchan=2)))
    size = parse_header(bytes(buf))[1]
    buf[size + 4 * 5:size + 4 * 6] = np.array([np.nan], dtype="<f4").tobytes()
    with pytest.raises(FileFormatError, match=r"channel 1 has NaN.*index 5"):
        parse_rpc3(bytes(buf), source="n.rsp")


def test_bad_private_length():
    with pytest.raises(FileFormatError, match="VMAST_NSAMPLES"):
        parse_rpc3(_edit(_good(), "VMAST_NSAMPLES", "5000"), source="v.rsp")


@pytest.mark.parametrize("n", [1, 3, 1023, 1025, 307_200])
@pytest.mark.parametrize("data_type", ["float", "short"])
def test_default_layout_is_inside_the_mts_ranges(n, data_type):
    """PTS_PER_FRAME 256–2048, PTS_PER_GROUP 2048–16384 (MTS "RPC File Formats"), both
    powers of two, FRAMES = ceil(n / PTS_PER_FRAME), whole groups stored, the padding
    zeros, and our reader returns the true length."""
    rng = np.random.default_rng(n)
    data = rng.normal(size=(n, 2)) + 3.0   # no zeros in the data: padding is recognisable
    cs = ChannelSet.from_array(data, ["A_x", "A_y"], "mm", 1 / 512)
    buf = rpc3_bytes(cs, data_type=data_type, time_type="DRIVE")
    head, size = parse_header(buf)
    pf, pg, frames = int(head["PTS_PER_FRAME"]), int(head["PTS_PER_GROUP"]), int(head["FRAMES"])
    assert 256 <= pf <= 2048 and pf & (pf - 1) == 0
    assert 2048 <= pg <= 16384 and pg & (pg - 1) == 0 and pg % pf == 0
    assert frames == math.ceil(n / pf)
    groups = math.ceil(frames * pf / pg)
    itemsize = 4 if data_type == "float" else 2
    assert len(buf) - size == groups * 2 * pg * itemsize
    raw = np.frombuffer(buf[size:], dtype="<f4" if data_type == "float" else "<i2")
    flat = raw.reshape(groups, 2, pg).transpose(1, 0, 2).reshape(2, -1)
    assert np.all(flat[:, n:] == 0) and np.all(flat[:, :n] != 0)
    back = parse_rpc3(buf)
    assert [c.n for c in back] == [n, n]
    if data_type == "float":
        np.testing.assert_array_equal(back[1].data, data[:, 1].astype(np.float32))
    else:
        step = back[1].meta["scale"]
        assert np.abs(back[1].data - data[:, 1]).max() <= 0.5 * step * (1 + 1e-6)
