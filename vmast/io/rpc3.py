"""MTS RPC III time histories (``.rsp`` response, ``.drv`` drive, ``.tim``, ``.rpc``).

Layout (see ``docs/file-formats.md``): ``NUM_HEADER_BLOCKS`` × 512 bytes of header made
of 128-byte records (32-byte keyword, 96-byte value, ASCII, NUL-padded), then the data
in groups: with C channels, Pg points per group and G groups, each group holds one
block of Pg samples per channel in turn. A channel has ``FRAMES × PTS_PER_FRAME``
samples; the last group is stored full size.

Data types: ``SHORT_INTEGER`` (int16 times ``SCALE.CHAN_n``) and ``FLOATING_POINT``
(float32; ``SCALE.CHAN_n`` is applied too, and this writer always writes 1.0 so that
readers that ignore it agree).

Files written here use a layout inside the ranges of the MTS "RPC File Formats" document
by default (``PTS_PER_FRAME`` 256–1024, ``PTS_PER_GROUP`` 2048, both powers of two), pad
the last frame and group with zeros, as MTS does, and store the true length in the
private keyword ``VMAST_NSAMPLES`` and the start time in ``VMAST_T0``; the reader honours
them, so our own round trips return exactly the samples written. Other tools ignore
unknown keywords and see ``FRAMES × PTS_PER_FRAME`` samples (the padding is zeros).
"""

from __future__ import annotations

import math
import os
import time
from collections.abc import Iterable, Iterator
from pathlib import Path

import numpy as np

from vmast.errors import FileFormatError, InputError
from vmast.io._util import atomic_write_bytes, channel_list, drop_pages, first_nonfinite
from vmast.io.channel import Channel, ChannelSet

__all__ = ["read_rpc3", "parse_rpc3", "iter_rpc3", "write_rpc3", "rpc3_bytes", "TIME_TYPES",
           "default_layout"]

BLOCK = 512
RECORD = 128
KEY_BYTES = 32
VALUE_BYTES = 96
INT_FULL_SCALE = 32752
TIME_TYPES = ("DRIVE", "RESPONSE", "MULT_DRIVE", "MULT_RESP", "CONFIG_DRIVE", "CONFIG_RESP",
              "PEAK_PICK")
_FORMATS = {"BINARY_IEEE_LITTLE_END": "little", "BINARY_IEEE_BIG_END": "big",
            "BINARY": "little"}
_REQUIRED = ("CHANNELS", "DELTA_T", "PTS_PER_FRAME", "PTS_PER_GROUP", "FRAMES")


def _records(buf: bytes, start: int, count: int) -> list[tuple[str, str]]:
    out = []
    for i in range(count):
        off = start + i * RECORD
        rec = buf[off:off + RECORD]
        key = rec[:KEY_BYTES].split(b"\0", 1)[0].decode("latin-1").strip()
        val = rec[KEY_BYTES:].split(b"\0", 1)[0].decode("latin-1").strip()
        out.append((key, val))
    return out


def _int(header: dict[str, str], key: str, name: str, *, minimum: int = 1) -> int:
    raw = header[key]
    try:
        v = int(raw)
    except ValueError:
        try:
            f = float(raw)
        except ValueError:
            f = math.nan
        if not (math.isfinite(f) and f == int(f)):
            raise FileFormatError(f"{name}: {key} = {raw!r} is not an integer") from None
        v = int(f)
    if v < minimum:
        raise FileFormatError(f"{name}: {key} = {v} must be at least {minimum}")
    return v


def _float(header: dict[str, str], key: str, name: str, default: float | None = None) -> float:
    if key not in header:
        if default is None:
            raise FileFormatError(f"{name}: RPC III header has no {key}")
        return default
    raw = header[key]
    try:
        v = float(raw)
    except ValueError:
        raise FileFormatError(f"{name}: {key} = {raw!r} is not a number") from None
    if not math.isfinite(v):
        raise FileFormatError(f"{name}: {key} = {raw!r} is not finite")
    return v


def parse_header(buf: bytes, *, source: str = "<bytes>") -> tuple[dict[str, str], int]:
    """The RPC III header as an ordered ``{keyword: value}`` dict and its size [bytes]."""
    name = os.path.basename(str(source))
    if len(buf) == 0:
        raise FileFormatError(f"{name}: the file is empty")
    if len(buf) < BLOCK:
        raise FileFormatError(
            f"{name}: {len(buf)} bytes is shorter than one 512-byte RPC III header block")
    first = _records(buf, 0, 3)
    if first[0][0] != "FORMAT":
        raise FileFormatError(
            f"{name}: not an RPC III file (the first header keyword is {first[0][0]!r}, "
            "not FORMAT)")
    if first[1][0] != "NUM_HEADER_BLOCKS" or first[2][0] != "NUM_PARAMS":
        raise FileFormatError(
            f"{name}: RPC III header records 2 and 3 must be NUM_HEADER_BLOCKS and NUM_PARAMS, "
            f"found {first[1][0]!r} and {first[2][0]!r}")
    head = dict(first)
    nblocks = _int(head, "NUM_HEADER_BLOCKS", name)
    nparams = _int(head, "NUM_PARAMS", name, minimum=3)
    if nparams > nblocks * (BLOCK // RECORD):
        raise FileFormatError(
            f"{name}: NUM_PARAMS = {nparams} does not fit in NUM_HEADER_BLOCKS = {nblocks} "
            f"(at most {nblocks * (BLOCK // RECORD)} records)")
    size = nblocks * BLOCK
    if len(buf) < size:
        raise FileFormatError(
            f"{name}: truncated header: NUM_HEADER_BLOCKS = {nblocks} needs {size} bytes, the "
            f"file has {len(buf)}")
    header: dict[str, str] = {}
    for key, val in _records(buf, 0, nparams):
        if key:
            header[key] = val
    return header, size


def parse_rpc3(buf: bytes, *, source: str = "<bytes>") -> list[Channel]:
    """Decode an RPC III time-history file held in memory (all of :func:`iter_rpc3`)."""
    return list(iter_rpc3(buf, source=source))


def iter_rpc3(buf: bytes, *, source: str = "<bytes>") -> Iterator[Channel]:
    """Decode an RPC III time-history file held in memory, one channel at a time.

    Only the channel being decoded is held as float64 (a caller that stores each channel
    before asking for the next needs memory for one channel, not the whole file); ``buf``
    may be any buffer, e.g. an ``mmap`` of the file. The header is checked before the
    first channel is yielded.

    Parameters
    ----------
    buf : bytes
        The whole file.
    source : str
        File name used in error messages and stored as ``meta["source"]``.

    Returns
    -------
    list of Channel
        One per channel in file order: ``name`` from ``DESC.CHAN_n`` (``CHAN_n`` when
        blank), ``units`` from ``UNITS.CHAN_n``, ``dt`` = ``DELTA_T`` [s], float64 data
        in engineering units (raw values × ``SCALE.CHAN_n``). ``meta`` holds ``title``,
        ``source``, ``channel`` (1-based number), ``scale``, ``map``, ``lower_limit``,
        ``upper_limit``, ``ncode_stats`` (from ``NCODE_STAT1_CHAN_n``: max, min, mean,
        std, rms; None if absent) and ``header`` (all keywords that are not per-channel).

    Raises
    ------
    FileFormatError
        Empty or short file, a header that is not RPC III or misses required keywords
        (``CHANNELS``, ``DELTA_T``, ``PTS_PER_FRAME``, ``PTS_PER_GROUP``, ``FRAMES``; and
        ``SCALE.CHAN_n`` for integer data), bad values (non-positive or non-finite
        ``DELTA_T``, unknown ``FORMAT`` or ``DATA_TYPE``, ``FILE_TYPE`` other than
        ``TIME_HISTORY``), data shorter than its groups, NaN or infinite samples.
    """
    name = os.path.basename(str(source))
    header, hsize = parse_header(buf, source=name)
    fmt = header.get("FORMAT", "")
    if fmt not in _FORMATS:
        raise FileFormatError(
            f"{name}: unknown RPC III FORMAT {fmt!r} (expected one of {', '.join(_FORMATS)})")
    bo = _FORMATS[fmt]
    ftype = header.get("FILE_TYPE", "TIME_HISTORY")
    if ftype != "TIME_HISTORY":
        raise FileFormatError(
            f"{name}: RPC III FILE_TYPE is {ftype!r}; only TIME_HISTORY files are supported")
    missing = [k for k in _REQUIRED if k not in header]
    if missing:
        raise FileFormatError(
            f"{name}: RPC III header misses required keyword(s) {', '.join(missing)}")
    dtype_name = header.get("DATA_TYPE", "SHORT_INTEGER")
    if dtype_name not in ("SHORT_INTEGER", "FLOATING_POINT"):
        raise FileFormatError(
            f"{name}: unknown RPC III DATA_TYPE {dtype_name!r} (expected SHORT_INTEGER or "
            "FLOATING_POINT)")
    end = ">" if bo == "big" else "<"
    dtype = np.dtype(f"{end}i2" if dtype_name == "SHORT_INTEGER" else f"{end}f4")
    nchan = _int(header, "CHANNELS", name)
    dt = _float(header, "DELTA_T", name)
    if dt <= 0:
        raise FileFormatError(f"{name}: DELTA_T = {header['DELTA_T']!r} must be positive")
    pf = _int(header, "PTS_PER_FRAME", name)
    pg = _int(header, "PTS_PER_GROUP", name)
    frames = _int(header, "FRAMES", name)
    npts = frames * pf
    ngroups = -(-npts // pg)
    need = ngroups * nchan * pg * dtype.itemsize
    have = len(buf) - hsize
    if have < need:
        raise FileFormatError(
            f"{name}: truncated data: {nchan} channel(s) × {ngroups} group(s) of {pg} points "
            f"({dtype_name}) need {need} bytes after the {hsize}-byte header, the file has "
            f"{have}")
    n = npts
    if "VMAST_NSAMPLES" in header:
        n = _int(header, "VMAST_NSAMPLES", name)
        if n > npts:
            raise FileFormatError(
                f"{name}: VMAST_NSAMPLES = {n} exceeds FRAMES × PTS_PER_FRAME = {npts}")
    t0 = _float(header, "VMAST_T0", name, default=0.0)
    # a view: (group, channel, point); one channel is copied out at a time
    raw = np.frombuffer(buf, dtype=dtype, count=ngroups * nchan * pg,
                        offset=hsize).reshape(ngroups, nchan, pg)
    general = {k: v for k, v in header.items() if ".CHAN_" not in k and "_CHAN_" not in k}
    if dtype_name == "SHORT_INTEGER":
        for c in range(1, nchan + 1):
            if f"SCALE.CHAN_{c}" not in header:
                raise FileFormatError(
                    f"{name}: RPC III header misses SCALE.CHAN_{c} (required for "
                    "SHORT_INTEGER data)")
    return _rpc3_channels(raw, header, general, name=name, n=n, dt=dt, t0=t0,
                          dtype_name=dtype_name, bo=bo, buf=buf, offset=hsize)


#: groups of file bytes decoded at a time (then their pages are dropped, for an mmap)
_BLOCK_BYTES = 8 << 20


def _rpc3_channels(raw: np.ndarray, header: dict[str, str], general: dict[str, str], *,
                   name: str, n: int, dt: float, t0: float, dtype_name: str, bo: str,
                   buf=None, offset: int = 0) -> Iterator[Channel]:
    ngroups, nchan, pg = raw.shape
    gbytes = nchan * pg * raw.itemsize
    per = max(1, _BLOCK_BYTES // gbytes)       # groups per block
    for i in range(nchan):
        c = i + 1
        key = f"SCALE.CHAN_{c}"
        scale = _float(header, key, name, default=1.0)
        # block by block of groups: reading one channel's points faults in the neighbouring
        # channels' pages too (the kernel maps around a fault), so an mmap'ed file would
        # otherwise become resident whole, once per channel
        data = np.empty(ngroups * pg)
        with np.errstate(invalid="ignore", over="ignore"):
            for g in range(0, ngroups, per):
                h = min(per, ngroups - g)
                data[g * pg:(g + h) * pg] = raw[g:g + h, i, :].reshape(-1)
                drop_pages(buf, offset + g * gbytes, h * gbytes)
            data = data[:n]
            data *= scale
        k = first_nonfinite(data)
        if k is not None:
            raise FileFormatError(
                f"{name}: channel {c} has NaN or infinite samples, the first at index {k}")
        title = header.get(f"DESC.CHAN_{c}", "")
        stats = None
        if f"NCODE_STAT1_CHAN_{c}" in header:
            try:
                vals = [float(v) for v in header[f"NCODE_STAT1_CHAN_{c}"].split(",")]
                stats = dict(zip(("max", "min", "mean", "std", "rms"), vals, strict=False))
            except ValueError:
                stats = None
        units = header.get(f"UNITS.CHAN_{c}", "")
        meta = {
            "title": title, "source": name, "format": "rpc3", "channel": c,
            "scale": scale, "units": units,
            "map": header.get(f"MAP.CHAN_{c}"),
            "lower_limit": header.get(f"LOWER_LIMIT.CHAN_{c}"),
            "upper_limit": header.get(f"UPPER_LIMIT.CHAN_{c}"),
            "data_type": dtype_name, "byteorder": bo,
            "time_type": header.get("TIME_TYPE", ""), "ncode_stats": stats,
            "header": general,
        }
        yield Channel(name=title or f"CHAN_{c}", units=units, dt=dt, data=data, t0=t0,
                      meta=meta)


def read_rpc3(path: str | os.PathLike) -> list[Channel]:
    """Read an RPC III time-history file. See :func:`parse_rpc3`."""
    path = Path(path)
    with open(path, "rb") as fh:
        buf = fh.read()
    return parse_rpc3(buf, source=path.name)


def format_delta_t(dt: float) -> str:
    """``dt`` in E notation with the fewest digits that read back exactly."""
    for digits in range(6, 18):
        s = f"{dt:.{digits}E}"
        if float(s) == dt:
            return s
    return f"{dt:.17E}"  # pragma: no cover - 17 digits always round-trip


def _pow2_at_least(n: int) -> int:
    return 1 << max(0, (n - 1).bit_length())


#: ranges of the MTS "RPC File Formats" document
PTS_PER_FRAME_RANGE = (256, 2048)
PTS_PER_GROUP_RANGE = (2048, 16384)


def default_layout(n: int) -> tuple[int, int]:
    """``(PTS_PER_FRAME, frames per group)`` for ``n`` samples inside the document's ranges:
    frames of the smallest power of two ≥ n between 256 and 1024 (less padding for short
    records, 1024 as rig software writes for long ones) and groups of 2048 points."""
    pf = min(1024, max(PTS_PER_FRAME_RANGE[0], _pow2_at_least(n)))
    return pf, PTS_PER_GROUP_RANGE[0] // pf


def rpc3_bytes(channels: Channel | ChannelSet | Iterable[Channel], *,
               time_type: str = "RESPONSE", data_type: str = "float",
               byteorder: str = "little", pts_per_frame: int | None = None,
               frames_per_group: int | None = None) -> bytes:
    """The bytes of an RPC III file holding ``channels`` (see :func:`write_rpc3`)."""
    where = "RPC III"
    if time_type not in TIME_TYPES:
        raise InputError(f"{where}: time_type must be one of {', '.join(TIME_TYPES)}, "
                         f"got {time_type!r}")
    if data_type not in ("float", "short"):
        raise InputError(f"{where}: data_type must be 'float' or 'short', got {data_type!r}")
    if byteorder not in ("little", "big"):
        raise InputError(f"{where}: byteorder must be 'little' or 'big', got {byteorder!r}")
    chans = channel_list(channels, where)
    nchan, n, dt = len(chans), chans[0].n, chans[0].dt
    pf_default, fpg_default = default_layout(n)
    if pts_per_frame is None:
        pf = pf_default
    else:
        pf = int(pts_per_frame)
        if pf < 1 or pf & (pf - 1):
            raise InputError(f"{where}: pts_per_frame must be a power of two, got {pts_per_frame}")
    if frames_per_group is None:
        frames_per_group = max(1, PTS_PER_GROUP_RANGE[0] // pf)
    fpg = int(frames_per_group)
    if fpg < 1 or fpg & (fpg - 1):
        raise InputError(
            f"{where}: frames_per_group must be a power of two, got {frames_per_group}")
    pg = pf * fpg
    frames = -(-n // pf)
    ngroups = -(-frames // fpg)
    total = ngroups * pg
    end = ">" if byteorder == "big" else "<"
    block = np.empty((nchan, total), dtype=np.float64)
    for i, ch in enumerate(chans):
        block[i, :n] = ch.data
        block[i, n:] = 0.0   # the last frame and group zero-padded, as MTS writes them
    scales = []
    if data_type == "float":
        with np.errstate(over="ignore"):
            stored = block.astype(f"{end}f4")
        bad = ~np.isfinite(stored)
        if bad.any():
            i = int(np.argmax(bad.any(axis=1)))
            raise InputError(f"{where}: channel {chans[i].name!r} has values beyond the float32 "
                             "range; use MAT or NPZ")
        scales = [1.0] * nchan
    else:
        stored = np.empty((nchan, total), dtype=f"{end}i2")
        for i in range(nchan):
            amax = float(np.max(np.abs(block[i])))
            scale = amax / INT_FULL_SCALE if amax > 0 else 1.0
            # a float32-representable scale so that every reader decodes identical values
            scale = float(np.float32(scale))
            q = np.clip(np.rint(block[i] / scale), -INT_FULL_SCALE, INT_FULL_SCALE)
            stored[i] = q.astype(np.int16)
            scales.append(scale)
    data = stored.reshape(nchan, ngroups, pg).transpose(1, 0, 2).tobytes()

    recs: list[tuple[str, str]] = [
        ("FORMAT", "BINARY_IEEE_BIG_END" if byteorder == "big" else "BINARY_IEEE_LITTLE_END"),
        ("NUM_HEADER_BLOCKS", ""), ("NUM_PARAMS", ""),
        ("FILE_TYPE", "TIME_HISTORY"), ("TIME_TYPE", time_type),
        ("DATA_TYPE", "FLOATING_POINT" if data_type == "float" else "SHORT_INTEGER"),
        ("DELTA_T", format_delta_t(dt)), ("CHANNELS", str(nchan)),
        ("PTS_PER_FRAME", str(pf)), ("PTS_PER_GROUP", str(pg)), ("FRAMES", str(frames)),
        ("HALF_FRAMES", "0"), ("REPEATS", "1"), ("AVERAGES", "0"), ("BYPASS_FILTER", "0"),
        ("INT_FULL_SCALE", str(INT_FULL_SCALE)),
        ("PARTITIONS", "1"), ("PART.CHAN_1", "1"), ("PART.NCHAN_1", str(nchan)),
        ("DATE", time.strftime("%H:%M:%S %d-%b-%y", time.gmtime()).upper()),
        ("OPERATION", "VMAST"),
        ("VMAST_NSAMPLES", str(n)), ("VMAST_T0", repr(float(chans[0].t0))),
    ]
    for i, ch in enumerate(chans):
        c = i + 1
        recs += [(f"DESC.CHAN_{c}", ch.name or f"CHAN_{c}"), (f"UNITS.CHAN_{c}", ch.units),
                 (f"SCALE.CHAN_{c}", repr(scales[i])),
                 (f"LOWER_LIMIT.CHAN_{c}", "-1.0"), (f"UPPER_LIMIT.CHAN_{c}", "1.0"),
                 (f"MAP.CHAN_{c}", str(c))]
    nparams = len(recs)
    nblocks = -(-nparams // (BLOCK // RECORD))
    recs[1] = ("NUM_HEADER_BLOCKS", str(nblocks))
    recs[2] = ("NUM_PARAMS", str(nparams))
    head = bytearray(nblocks * BLOCK)
    for j, (key, val) in enumerate(recs):
        kb = key.encode("ascii")
        vb = val.encode("latin-1", errors="replace")[:VALUE_BYTES]
        head[j * RECORD:j * RECORD + len(kb)] = kb
        off = j * RECORD + KEY_BYTES
        head[off:off + len(vb)] = vb
    return bytes(head) + data


def write_rpc3(path: str | os.PathLike, channels: Channel | ChannelSet | Iterable[Channel], *,
               time_type: str = "RESPONSE", data_type: str = "float",
               byteorder: str = "little", pts_per_frame: int | None = None,
               frames_per_group: int | None = None) -> None:
    """Write channels of one rate and length as an RPC III time-history file.

    Parameters
    ----------
    path : str or path-like
        Output file, written atomically (temporary file + rename).
    channels : ChannelSet or sequence of Channel
        Equal ``dt`` and length, finite data. Names become ``DESC.CHAN_n`` (at most 96
        characters), units ``UNITS.CHAN_n``.
    time_type : str
        ``TIME_TYPE``: ``"RESPONSE"`` (default), ``"DRIVE"`` for a rig drive file, or
        another of :data:`TIME_TYPES`.
    data_type : {"float", "short"}
        ``"float"``: float32 with ``SCALE.CHAN_n = 1.0``. ``"short"``: int16 with
        ``SCALE.CHAN_n = absmax / 32752`` (rounded to float32), so the quantisation
        error is at most half a step, ``absmax / 65504``.
    byteorder : {"little", "big"}
        ``BINARY_IEEE_LITTLE_END`` or ``BINARY_IEEE_BIG_END``.
    pts_per_frame : int, optional
        Power of two; default the smallest power of two ≥ the length between 256 and
        1024 (the MTS document allows 256–2048).
    frames_per_group : int, optional
        Power of two; ``PTS_PER_GROUP = frames_per_group × pts_per_frame``; default
        ``2048 / pts_per_frame`` (at least 1), the document's smallest group (2048–16384).

    Each channel is padded with zeros to whole frames and groups; the true length goes
    into ``VMAST_NSAMPLES`` (other readers return ``FRAMES × PTS_PER_FRAME`` samples).
    """
    atomic_write_bytes(path, rpc3_bytes(channels, time_type=time_type, data_type=data_type,
                                        byteorder=byteorder, pts_per_frame=pts_per_frame,
                                        frames_per_group=frames_per_group))
