"""nCode DAC time series: one channel per file.

Layout (see ``docs/file-formats.md``): a 512-byte header of 128 four-byte words, N
float32 samples from byte 512, zero padding to a multiple of 512 bytes. The byte
order is the writer's; the int16 at byte 130 read little-endian is > 255 for a
big-endian file (codes 3 = little, 12 = big). The sample count comes from the header
(word 32 for V5.0 files, word 1 for older ones), never from the file size, because
the padding may hold stale data.

DAC stores single precision: values written here are rounded to float32.
"""

from __future__ import annotations

import math
import os
from pathlib import Path
from typing import Literal, cast

import numpy as np

from vmast.errors import FileFormatError, InputError
from vmast.io._util import atomic_write_bytes, decode_text, encode_text, first_nonfinite
from vmast.io.channel import Channel

__all__ = ["read_dac", "parse_dac", "write_dac", "dac_bytes"]

HEADER_BYTES = 512
RECORD = 512
BYTEORDER_CODES = {3: "little", 12: "big"}
_CODE_FOR = {"little": 3, "big": 12}
_MAX_N = 2**31 - 1


def _int16(buf: bytes, k: int, bo: str) -> int:
    """INT#k: the k-th int16 counted from byte 128 (1-based)."""
    off = 128 + 2 * (k - 1)
    return int.from_bytes(buf[off:off + 2], cast(Literal["little", "big"], bo), signed=True)


def parse_dac(buf: bytes, *, source: str = "<bytes>") -> Channel:
    """Decode a DAC time-series file held in memory.

    Parameters
    ----------
    buf : bytes
        The whole file.
    source : str
        File name used in error messages and stored as ``meta["source"]``.

    Returns
    -------
    Channel
        ``name`` is the channel title (the file stem when the title is blank), ``units``
        the Y units, ``dt`` [s] from the header sample rate, ``t0`` [s] the x origin,
        ``data`` float64 (converted from float32). ``meta`` holds ``title``, ``source``,
        ``x_title``, ``x_units``, ``byteorder``, ``version`` (INT#32) and ``header_stats``
        (mean, std, min, max, rms and the 1-based extreme positions as stored, or None
        when INT#27 says they are not valid).

    Raises
    ------
    FileFormatError
        Empty or short file, fewer samples than the header says, a header that is not a
        DAC time series (INT#1 ≠ 1, unknown byte-order code), a non-positive or
        non-finite sample rate, NaN or infinite samples.
    """
    name = os.path.basename(str(source))
    if len(buf) == 0:
        raise FileFormatError(f"{name}: the file is empty")
    if len(buf) < HEADER_BYTES:
        raise FileFormatError(
            f"{name}: {len(buf)} bytes is shorter than the 512-byte DAC header (truncated file?)")
    code_le = int.from_bytes(buf[130:132], "little", signed=True)
    bo = "big" if code_le > 255 else "little"
    code = _int16(buf, 2, bo)
    if code not in BYTEORDER_CODES:
        raise FileFormatError(
            f"{name}: unknown DAC byte-order code {code} at byte 130 (expected 3 for "
            "little-endian or 12 for big-endian): not a DAC file?")
    kind = _int16(buf, 1, bo)
    if kind != 1:
        raise FileFormatError(
            f"{name}: DAC file kind INT#1 = {kind}, not 1: only time-series DAC files are "
            "supported (X-Y and histogram files are not)")
    end = ">" if bo == "big" else "<"
    with np.errstate(invalid="ignore"):  # words holding int16/text may be signalling NaNs
        w = np.frombuffer(buf, dtype=f"{end}f4", count=128).astype(np.float64)
    iw = np.frombuffer(buf, dtype=f"{end}i4", count=128)
    version = _int16(buf, 32, bo)
    if version >= 2:
        n = int(iw[31])
        if n < 0:
            raise FileFormatError(f"{name}: negative sample count {n} in header word 32")
    else:
        nf = float(w[0])
        if not math.isfinite(nf) or nf < 0 or nf != int(nf) or nf > _MAX_N:
            raise FileFormatError(
                f"{name}: sample count in header word 1 is {nf!r}, not a non-negative integer")
        n = int(nf)
    if n == 0:
        raise FileFormatError(f"{name}: the header says the file holds no samples")
    need = HEADER_BYTES + 4 * n
    if len(buf) < need:
        have = (len(buf) - HEADER_BYTES) // 4
        raise FileFormatError(
            f"{name}: truncated: the header says {n} samples but the file holds only {have} "
            f"({len(buf)} bytes, {need} needed)")
    rate = float(w[1])
    if not math.isfinite(rate):
        raise FileFormatError(f"{name}: sample rate in header word 2 is not finite ({rate!r})")
    if rate > 0:
        dt = 1.0 / rate
    else:
        dt = float(w[3])
        if not math.isfinite(dt) or dt <= 0:
            raise FileFormatError(
                f"{name}: sample rate must be positive and finite, got {rate!r} Hz "
                f"(word 2) and sample interval {dt!r} s (word 4)")
    if not math.isfinite(dt) or dt <= 0:
        raise FileFormatError(f"{name}: sample rate {rate!r} Hz gives an unusable interval")
    t0 = float(w[2])
    if not math.isfinite(t0):
        raise FileFormatError(f"{name}: x origin (word 3) is not finite ({t0!r})")
    with np.errstate(invalid="ignore"):
        data = np.frombuffer(buf, dtype=f"{end}f4", count=n,
                             offset=HEADER_BYTES).astype(np.float64)
    k = first_nonfinite(data)
    if k is not None:
        bad = int((~np.isfinite(data)).sum())
        raise FileFormatError(
            f"{name}: {bad} NaN or infinite sample(s), the first at index {k} "
            f"(value {float(data[k])})")
    title = decode_text(buf[356:380])
    x_title = decode_text(buf[380:404])
    units = decode_text(buf[432:448])
    if _int16(buf, 4, bo) == -2:
        units = (buf[432:448].split(b"\0", 1)[0].decode("latin-1").ljust(16)
                 + buf[136:148].split(b"\0", 1)[0].decode("latin-1")).rstrip(" ")
    x_units = decode_text(buf[448:464])
    if _int16(buf, 11, bo) == -2:
        x_units = (buf[448:464].split(b"\0", 1)[0].decode("latin-1").ljust(16)
                   + buf[150:162].split(b"\0", 1)[0].decode("latin-1")).rstrip(" ")
    stats = None
    if _int16(buf, 27, bo) == 1:
        stats = {"mean": float(w[4]), "std": float(w[5]), "max": float(w[8]),
                 "min": float(w[9]), "rms": float(w[17]),
                 "pos_max": int(iw[28]), "pos_min": int(iw[29]), "pos_absmax": int(iw[30])}
    chan_name = title or Path(name).stem
    meta = {"title": title, "source": name, "format": "dac", "x_title": x_title,
            "x_units": x_units, "byteorder": bo, "version": version, "header_stats": stats}
    return Channel(name=chan_name, units=units, dt=dt, data=data, t0=t0, meta=meta)


def read_dac(path: str | os.PathLike) -> Channel:
    """Read an nCode DAC time-series file (either byte order, V5.0 or older header).

    See :func:`parse_dac` for the result and the errors.
    """
    path = Path(path)
    with open(path, "rb") as fh:
        buf = fh.read()
    return parse_dac(buf, source=path.name)


def dac_bytes(channel: Channel, *, byteorder: str = "little") -> bytes:
    """The bytes of a DAC file holding ``channel`` (see :func:`write_dac`)."""
    if byteorder not in _CODE_FOR:
        raise InputError(f"DAC byteorder must be 'little' or 'big', got {byteorder!r}")
    if not isinstance(channel, Channel):
        raise InputError(f"write_dac takes a Channel, got {type(channel).__name__}")
    where = f"DAC channel {channel.name!r}"
    n = channel.n
    if n == 0:
        raise InputError(f"{where}: no samples to write")
    if n > _MAX_N:
        raise InputError(f"{where}: {n} samples exceed the DAC limit of {_MAX_N}")
    channel.check_finite()
    with np.errstate(over="ignore", under="ignore"):
        rate32, dt32, t032 = np.float32(1.0 / channel.dt), np.float32(channel.dt), \
            np.float32(channel.t0)
        y32 = channel.data.astype(np.float32)
    if not (np.isfinite(rate32) and np.isfinite(t032) and dt32 > 0):
        raise InputError(f"{where}: dt = {channel.dt!r} s or t0 = {channel.t0!r} s is outside "
                         "the float32 range of the DAC header")
    if not np.all(np.isfinite(y32)):
        k = first_nonfinite(y32)
        raise InputError(f"{where}: sample {k} = {channel.data[k]!r} overflows float32 (DAC "
                         "stores single precision); use RPC III float, MAT or NPZ")
    y = y32.astype(np.float64)
    mean = float(y.mean())
    std = float(y.std(ddof=1)) if n > 1 else 0.0
    rms = float(np.sqrt(np.mean(y * y)))
    imax, imin = int(np.argmax(y)), int(np.argmin(y))
    iabs = imax if abs(y[imax]) >= abs(y[imin]) else imin
    end = ">" if byteorder == "big" else "<"
    head = bytearray(HEADER_BYTES)
    f4 = np.zeros(128, dtype=f"{end}f4")
    f4[0] = n
    f4[1] = 1.0 / channel.dt
    f4[2] = channel.t0
    f4[3] = channel.dt
    # the N−1 standard deviation of extreme data can exceed the float32 range
    big = float(np.finfo(np.float32).max)
    f4[4], f4[5], f4[8], f4[9], f4[17] = mean, min(std, big), y[imax], y[imin], rms
    f4[125], f4[126], f4[127] = imax + 1, imin + 1, iabs + 1
    head[:] = f4.tobytes()
    i4 = np.array([imax + 1, imin + 1, iabs + 1, n], dtype=f"{end}i4")
    head[112:128] = i4.tobytes()
    # the int16 area (bytes 128..) overlays words 33..; they are zero apart from these
    for k, v in ((1, 1), (2, _CODE_FOR[byteorder]), (4, -2), (11, -2), (27, 1), (32, 2)):
        off = 128 + 2 * (k - 1)
        head[off:off + 2] = int(v).to_bytes(2, cast(Literal["little", "big"], byteorder),
                                            signed=True)
    units = channel.units.encode("latin-1", errors="replace")[:28]
    head[432:448] = units[:16].ljust(16, b" ")
    head[136:148] = units[16:28].ljust(12, b" ")
    head[448:464] = encode_text("seconds", 16)
    head[150:162] = encode_text("", 12)
    head[356:380] = encode_text(channel.name, 24)
    head[380:404] = encode_text("Time", 24)
    body = y32.astype(f"{end}f4").tobytes()
    pad = (-len(body)) % RECORD
    return bytes(head) + body + b"\0" * pad


def write_dac(path: str | os.PathLike, channel: Channel, *, byteorder: str = "little") -> None:
    """Write ``channel`` as an nCode DAC V5.0 time-series file.

    Parameters
    ----------
    path : str or path-like
        Output file; written atomically (temporary file + rename), so a failure leaves
        no partial file.
    channel : Channel
        Data [any units]; rounded to float32. The title is ``channel.name`` (at most 24
        latin-1 characters, longer names are cut), the Y units ``channel.units`` (at most
        28 characters); characters outside latin-1 are written as ``?``.
    byteorder : {"little", "big"}
        Byte order of header and data (code 3 or 12).

    The header carries N (words 1 and 32), rate, interval and x origin, the statistics
    of the float32 data (mean, N−1 standard deviation, max, min, RMS) and the 1-based
    extreme positions; the file is zero-padded to a multiple of 512 bytes.
    """
    atomic_write_bytes(path, dac_bytes(channel, byteorder=byteorder))
