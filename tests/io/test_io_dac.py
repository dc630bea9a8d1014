"""nCode DAC reader and writer: layout, round trips, older headers, bad input."""

from __future__ import annotations

import struct

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from vmast.errors import FileFormatError, InputError
from vmast.io import Channel, parse_dac, read_dac, write_dac
from vmast.io.dac import dac_bytes

# names a DAC title can hold exactly: latin-1, at most 24 characters, no trailing
# spaces (the format pads with spaces) and no NUL
title_chars = st.characters(min_codepoint=0x20, max_codepoint=0xFF,
                            exclude_characters="\x7f")
titles = st.text(title_chars, min_size=1, max_size=24).map(lambda s: s.rstrip(" ")).filter(bool)
units_text = st.text(title_chars, max_size=28).map(lambda s: s.rstrip(" "))
f32 = st.floats(allow_nan=False, allow_infinity=False, width=32)


def _channel(n=100, seed=0, **kw):
    rng = np.random.default_rng(seed)
    args = {"name": "A_x", "units": "mm", "dt": 1 / 512, "data": rng.normal(size=n),
            "t0": 0.0}
    args.update(kw)
    return Channel(**args)


@pytest.mark.parametrize("byteorder", ["little", "big"])
def test_header_layout_and_padding(tmp_path, byteorder):
    ch = _channel(n=1000, t0=0.25, units="m/s^2")
    p = tmp_path / "a_1.dac"
    write_dac(p, ch, byteorder=byteorder)
    buf = p.read_bytes()
    assert len(buf) % 512 == 0 and len(buf) == 512 + -(-4000 // 512) * 512
    assert buf[512 + 4000:] == b"\0" * (len(buf) - 4512)
    end = ">" if byteorder == "big" else "<"
    w = struct.unpack(f"{end}128f", buf[:512])
    iw = struct.unpack(f"{end}128i", buf[:512])
    h = struct.unpack(f"{end}256h", buf[:512])
    # byte-order detection rule: int16 at 130 read little-endian > 255 means big-endian
    le_code = struct.unpack("<h", buf[130:132])[0]
    assert (le_code > 255) == (byteorder == "big")
    assert h[64] == 1 and h[65] == (12 if byteorder == "big" else 3)
    assert h[64 + 31] == 2 and iw[31] == 1000 and w[0] == 1000.0
    assert w[1] == 512.0 and w[3] == np.float32(1 / 512) and w[2] == 0.25
    y = ch.data.astype(np.float32).astype(np.float64)
    assert w[4] == pytest.approx(y.mean(), rel=1e-6)
    assert w[5] == pytest.approx(y.std(ddof=1), rel=1e-6)
    assert w[8] == y.max() and w[9] == y.min()
    assert w[17] == pytest.approx(np.sqrt(np.mean(y**2)), rel=1e-6)
    imax, imin = int(np.argmax(y)) + 1, int(np.argmin(y)) + 1
    assert iw[28] == imax and iw[29] == imin
    assert iw[30] == (imax if abs(y.max()) >= abs(y.min()) else imin)
    assert w[125:128] == (imax, imin, iw[30])
    assert h[64 + 26] == 1  # INT#27: statistics valid
    assert buf[356:380].rstrip(b" ") == b"A_x" and buf[432:448].rstrip(b" ") == b"m/s^2"
    assert buf[448:464].rstrip(b" ") == b"seconds" and buf[380:404].rstrip(b" ") == b"Time"


@pytest.mark.parametrize("byteorder", ["little", "big"])
def test_round_trip_fixed(tmp_path, byteorder):
    ch = _channel(n=777, t0=-1.5, units="N")
    p = tmp_path / "x.dac"
    write_dac(p, ch, byteorder=byteorder)
    back = read_dac(p)
    assert back.name == "A_x" and back.units == "N" and back.t0 == -1.5
    assert back.dt == pytest.approx(1 / 512, rel=1e-15)
    np.testing.assert_array_equal(back.data, ch.data.astype(np.float32))
    assert back.meta["source"] == "x.dac" and back.meta["title"] == "A_x"
    assert back.meta["byteorder"] == byteorder and back.meta["version"] == 2
    hs = back.meta["header_stats"]
    st_ = back.stats()
    for k in ("mean", "std", "max", "min", "rms"):
        assert hs[k] == pytest.approx(st_[k], rel=1e-6, abs=1e-6)


@settings(max_examples=60, deadline=None)
@given(data=st.lists(f32, min_size=1, max_size=700), name=titles, units=units_text,
       byteorder=st.sampled_from(["little", "big"]),
       fs=st.sampled_from([1.0, 100.0, 256.0, 512.0, 800.0, 1000.0, 2048.0, 44100.0]))
def test_round_trip_property(data, name, units, byteorder, fs):
    ch = Channel(name=name, units=units, dt=1.0 / fs, data=np.array(data))
    back = parse_dac(dac_bytes(ch, byteorder=byteorder), source="p.dac")
    assert back.name == name and back.units == units
    np.testing.assert_array_equal(back.data, np.array(data, dtype=np.float32))
    assert back.fs == pytest.approx(fs, rel=1e-7)
    assert back.n == len(data)


def test_units_continuation(tmp_path):
    units = "kilonewton-metre per sec"  # 24 characters: 16 + 8 in the continuation
    ch = _channel(units=units)
    buf = dac_bytes(ch)
    assert buf[432:448] == units[:16].encode() and buf[136:144] == units[16:].encode()
    assert parse_dac(buf, source="u.dac").units == units


def test_long_title_is_cut_and_non_latin1_replaced():
    ch = _channel(name="x" * 30, units="µm/s²")  # both latin-1
    back = parse_dac(dac_bytes(ch), source="t.dac")
    assert back.name == "x" * 24 and back.units == "µm/s²"
    back = parse_dac(dac_bytes(_channel(name="Δx")), source="t.dac")
    assert back.name == "?x"


def _old_header(n: int, fs: float, byteorder: str, *, version: int = 1) -> bytes:
    """A pre-V5.0 file: N only in word 1 (float), INT#32 ≤ 1, stale padding."""
    buf = bytearray(dac_bytes(_channel(n=n), byteorder=byteorder))
    end = ">" if byteorder == "big" else "<"
    buf[124:128] = struct.pack(f"{end}i", 0)  # word 32 unused
    buf[190:192] = struct.pack(f"{end}h", version)
    buf[4:8] = struct.pack(f"{end}f", fs)
    # stale data in the padding must not be read
    buf[512 + 4 * n:] = b"\x7f" * (len(buf) - 512 - 4 * n)
    return bytes(buf)


@pytest.mark.parametrize("byteorder", ["little", "big"])
@pytest.mark.parametrize("version", [0, 1])
def test_older_header_takes_n_from_word_1(byteorder, version):
    buf = _old_header(100, 512.0, byteorder, version=version)
    ch = parse_dac(buf, source="old.dac")
    assert ch.n == 100 and ch.meta["version"] == version
    np.testing.assert_array_equal(ch.data, _channel(n=100).data.astype(np.float32))


def test_rate_from_interval_when_word2_is_zero():
    buf = bytearray(dac_bytes(_channel(dt=0.002)))
    buf[4:8] = struct.pack("<f", 0.0)
    ch = parse_dac(bytes(buf), source="r.dac")
    assert ch.dt == pytest.approx(0.002, rel=1e-7)


def test_blank_title_falls_back_to_file_stem():
    buf = bytearray(dac_bytes(_channel()))
    buf[356:380] = b" " * 24
    assert parse_dac(bytes(buf), source="lap_cpg010_10.dac").name == "lap_cpg010_10"


# --- bad input ----------------------------------------------------------------------

def _write(tmp_path, name, buf):
    p = tmp_path / name
    p.write_bytes(buf)
    return p


def test_empty_file(tmp_path):
    p = _write(tmp_path, "empty.dac", b"")
    with pytest.raises(FileFormatError, match=r"empty\.dac.*empty"):
        read_dac(p)


def test_short_header(tmp_path):
    p = _write(tmp_path, "short.dac", dac_bytes(_channel())[:300])
    with pytest.raises(FileFormatError, match=r"short\.dac.*512-byte"):
        read_dac(p)


@pytest.mark.parametrize("byteorder", ["little", "big"])
def test_truncated_data(tmp_path, byteorder):
    buf = dac_bytes(_channel(n=1000), byteorder=byteorder)
    p = _write(tmp_path, "trunc.dac", buf[:512 + 4 * 999])
    with pytest.raises(FileFormatError, match=r"trunc\.dac: truncated.*1000 samples.*999"):
        read_dac(p)


def test_truncated_old_header():
    buf = _old_header(100, 512.0, "little")[:512 + 4 * 50]
    with pytest.raises(FileFormatError, match="100 samples"):
        parse_dac(buf, source="o.dac")


@pytest.mark.parametrize("kind", [0, 2, 3])
def test_not_a_time_series(kind):
    buf = bytearray(dac_bytes(_channel()))
    buf[128:130] = struct.pack("<h", kind)
    with pytest.raises(FileFormatError, match=rf"xy\.dac.*INT#1 = {kind}"):
        parse_dac(bytes(buf), source="xy.dac")


@pytest.mark.parametrize("code", [0, 1, 7, 200])
def test_unknown_byte_order_code(code):
    buf = bytearray(dac_bytes(_channel()))
    buf[130:132] = struct.pack("<h", code)
    with pytest.raises(FileFormatError, match=rf"bo\.dac.*byte-order code {code}"):
        parse_dac(bytes(buf), source="bo.dac")


@pytest.mark.parametrize("rate,dt", [(-512.0, -0.001), (0.0, 0.0), (float("nan"), 0.002),
                                     (float("inf"), 0.002), (0.0, float("nan"))])
def test_bad_sample_rate(rate, dt):
    buf = bytearray(dac_bytes(_channel()))
    buf[4:8] = struct.pack("<f", rate)
    buf[12:16] = struct.pack("<f", dt)
    with pytest.raises(FileFormatError, match=r"fs\.dac: sample (rate|interval)"):
        parse_dac(bytes(buf), source="fs.dac")


@pytest.mark.parametrize("bad", [float("nan"), float("inf"), -float("inf")])
@pytest.mark.parametrize("byteorder", ["little", "big"])
def test_nonfinite_samples(bad, byteorder):
    buf = bytearray(dac_bytes(_channel(n=50), byteorder=byteorder))
    end = ">" if byteorder == "big" else "<"
    buf[512 + 4 * 17:512 + 4 * 18] = struct.pack(f"{end}f", bad)
    with pytest.raises(FileFormatError, match=r"nan\.dac: 1 NaN or infinite.*index 17"):
        parse_dac(bytes(buf), source="nan.dac")


def test_zero_samples():
    buf = bytearray(dac_bytes(_channel()))
    buf[124:128] = struct.pack("<i", 0)
    with pytest.raises(FileFormatError, match="no samples"):
        parse_dac(bytes(buf), source="z.dac")


def test_errors_are_value_errors():
    assert issubclass(FileFormatError, ValueError)


def test_writer_refuses_bad_data_and_leaves_nothing(tmp_path):
    p = tmp_path / "out.dac"
    ch = _channel(n=10)
    ch.data[3] = np.nan
    with pytest.raises(InputError, match="non-finite"):
        write_dac(p, ch)
    with pytest.raises(InputError, match="overflows float32"):
        write_dac(p, _channel(data=[1.0, 1e39]))
    with pytest.raises(InputError, match="no samples"):
        write_dac(p, _channel(data=[]))
    with pytest.raises(InputError, match="float32 range of the DAC header"):
        write_dac(p, _channel(dt=1e-50))
    with pytest.raises(InputError, match="float32 range of the DAC header"):
        write_dac(p, _channel(t0=1e300))
    with pytest.raises(InputError, match="byteorder"):
        write_dac(p, _channel(), byteorder="middle")
    assert list(tmp_path.iterdir()) == []


def test_failed_write_keeps_previous_file(tmp_path, monkeypatch):
    p = tmp_path / "keep.dac"
    write_dac(p, _channel(n=10))
    before = p.read_bytes()

    import vmast.io._util as util

    real_replace = util.os.replace

    def boom(src, dst):
        raise OSError("disk full")

    monkeypatch.setattr(util.os, "replace", boom)
    with pytest.raises(OSError, match="disk full"):
        write_dac(p, _channel(n=20))
    monkeypatch.setattr(util.os, "replace", real_replace)
    assert p.read_bytes() == before
    assert [q.name for q in tmp_path.iterdir()] == ["keep.dac"]


def test_written_files_get_ordinary_permissions(tmp_path):
    """Atomic writes (temporary file + rename) must not leave owner-only 0600 files."""
    import stat

    from vmast.io import _util

    p = tmp_path / "perm.dac"
    write_dac(p, Channel(name="x", units="g", dt=0.01, data=np.arange(5.0)))
    assert stat.S_IMODE(p.stat().st_mode) == 0o666 & ~_util._UMASK
    if not _util._UMASK & 0o044:  # the usual umask 022: group and others can read
        assert stat.S_IMODE(p.stat().st_mode) & 0o044 == 0o044
