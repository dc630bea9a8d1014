"""The chunked, compressed channel-group container (``.vcg``) and its min/max pyramid.

One result group (or one event) is one object, so a remote object store needs one PUT to
write it and ranged GETs to read parts of it::

    b"VMCG" + u8 version + 3 zero bytes | u32 header length (little-endian) | header JSON |
    segments ...

Segment offsets in the header count from the end of the header. The header lists, per channel, the byte range and hash of every segment: samples in chunks
of :data:`CHUNK` samples, and a decimation pyramid. Level 0 of the pyramid summarises blocks
of :data:`BLOCK` samples; each further level summarises :data:`FANOUT` blocks of the level
below. Per block it keeps the minimum and maximum (in the channel's stored dtype), their
sample positions, and the sum of squares (float64), so that a plot envelope of any window
and any length reads O(points) values, not O(samples), and still carries the window's exact
max / min and its RMS.

Segments are compressed with Blosc2 (byte shuffle + bytedelta + Zstandard level 1; chosen by
measurement, see ``docs/operations.md``: on a 200 s ``full`` job's ``drive`` and ``loads``
level 1 stores 1.200× smaller than raw float64 against level 5's 1.216×, in 23 ms instead
of 130 ms of one core — every job and every upload pays it). Decoding does not depend on
the level: containers written at another level read the same. Every segment carries a
128-bit hash in the header (32 hex digits), and the header's own SHA-256 lives in the
database row and names the object (:func:`backend.store.write_group`): a hash tree, so
every byte is hashed once when written, and every read is checked; a mismatch raises
:class:`CorruptData`. The header's version says which hash: 1 the first half of the
segment's SHA-256, 2 its BLAKE2b-128; both read everywhere. A process writes the one its
machine computes faster (:func:`write_version`, measured once): SHA-256 where the CPU has
SHA extensions (1026 against 310 MB/s on the AMD EPYC host of ``docs/operations.md``'s
Run J), BLAKE2b where it has not (277 against 156 MB/s on Run I's host). Both are
cryptographic: a key names content that nobody can forge another container for.
"""

from __future__ import annotations

import hashlib
import json
import struct
import threading
import time
from collections import OrderedDict
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

__all__ = ["CorruptData", "encode_group", "GroupReader", "CHUNK", "BLOCK", "FANOUT",
           "LEVEL_CHUNK", "MAGIC", "window_indices", "array_envelope", "write_version",
           "header_hash", "header_bytes"]

MAGIC = b"VMCG"
#: the version written (1: segment hashes SHA-256 truncated to 128 bits, 2: BLAKE2b-128);
#: None: the one whose hash this machine computes faster (:func:`write_version`)
VERSION: int | None = None
#: samples per data chunk
CHUNK = 65536
#: samples per level-0 pyramid block
BLOCK = 128
#: blocks of the level below per pyramid block
FANOUT = 8
#: pyramid blocks per stored level segment
LEVEL_CHUNK = 8192
_PREFIX = struct.Struct("<4sB3xI")
#: Zstandard level of every segment (level 5: 1.3 % smaller, 5.6× the CPU time; measured)
CLEVEL = 1


class CorruptData(Exception):
    """A stored object does not match its recorded hash (damaged or tampered with)."""


def _h_v1(data: bytes) -> str:
    return hashlib.sha256(data).hexdigest()[:32]


def _h_v2(data: bytes) -> str:
    return hashlib.blake2b(data, digest_size=16).hexdigest()


_SEGMENT_HASHES: dict[int, Callable[[bytes], str]] = {1: _h_v1, 2: _h_v2}
_chosen: int | None = None
_chosen_lock = threading.Lock()


def _seconds_per_version(size: int = 1 << 18, repeat: int = 3) -> dict[int, float]:
    """Best-of-``repeat`` seconds of each version's segment hash over ``size`` bytes."""
    data = bytes(range(256)) * (size // 256)
    out = {}
    for v, h in _SEGMENT_HASHES.items():
        best = float("inf")
        for _ in range(repeat):
            t = time.perf_counter()
            h(data)
            best = min(best, time.perf_counter() - t)
        out[v] = best
    return out


def write_version() -> int:
    """The container version this process writes: :data:`VERSION` when set, else 1 where
    SHA-256 hashes in less than 0.8 of BLAKE2b's time here, otherwise 2 (measured once per
    process on 256 KiB, a few milliseconds; every byte written is hashed once). The margin
    keeps machines where the two are close on one choice in every process."""
    global _chosen
    if VERSION is not None:
        return VERSION
    with _chosen_lock:
        if _chosen is None:
            t = _seconds_per_version()
            _chosen = 1 if t[1] < 0.8 * t[2] else 2
        return _chosen


def _segment_hash(version: int) -> Callable[[bytes], str]:
    """The segment hash of containers of header ``version``."""
    h = _SEGMENT_HASHES.get(version)
    if h is None:
        raise CorruptData(f"container version {version} is not known to this VMAST "
                          f"(it reads {' and '.join(map(str, sorted(_SEGMENT_HASHES)))})")
    return h


def _compress(a: np.ndarray) -> bytes:
    import blosc2

    a = np.ascontiguousarray(a)
    # level 1, one thread: see the module docstring (a segment is at most 512 kB, too small
    # for Blosc2's threads to pay; two workers on two cores would only contend)
    return blosc2.compress2(a, typesize=a.itemsize, clevel=CLEVEL, codec=blosc2.Codec.ZSTD,
                            filters=[blosc2.Filter.SHUFFLE, blosc2.Filter.BYTEDELTA],
                            filters_meta=[0, a.itemsize], nthreads=1)


def _decompress(buf: bytes, dtype: str, n: int) -> np.ndarray:
    import blosc2

    out = np.frombuffer(blosc2.decompress2(buf), dtype=np.dtype(dtype))
    if len(out) != n:
        raise CorruptData(f"segment decodes to {len(out)} values, expected {n}")
    return out


@dataclass
class _Level:
    block: int
    mn: np.ndarray
    mx: np.ndarray
    imn: np.ndarray  # int64 sample positions
    imx: np.ndarray
    ss: np.ndarray   # float64 sums of squares


def _level0(y: np.ndarray, start: int, n: int) -> _Level:
    """Level-0 blocks of ``y`` = samples ``start:start + len(y)`` of a channel of ``n``
    (``start`` a multiple of :data:`BLOCK`; only the channel's last block may be short)."""
    m = len(y)
    nb = -(-m // BLOCK)
    pad = nb * BLOCK - m
    yp = np.concatenate([y, np.full(pad, y[-1], dtype=y.dtype)]) if pad else y
    blocks = yp.reshape(nb, BLOCK)
    base = start + np.arange(nb, dtype=np.int64) * BLOCK
    imn = base + blocks.argmin(axis=1)
    imx = base + blocks.argmax(axis=1)
    imn = np.minimum(imn, n - 1)
    imx = np.minimum(imx, n - 1)
    y64 = y.astype(np.float64)
    with np.errstate(over="ignore"):
        sq = np.concatenate([y64 * y64, np.zeros(pad)]).reshape(nb, BLOCK).sum(axis=1)
    return _Level(BLOCK, y[imn - start], y[imx - start], imn, imx, sq)


def _pyramid(y: np.ndarray) -> list[_Level]:
    """Levels of min/max/argmin/argmax/sum-of-squares blocks (the last block may be short)."""
    n = len(y)
    return _levels_from(_level0(y, 0, n)) if n > BLOCK else []


def _group_arg(arg, a: np.ndarray, fill: float) -> np.ndarray:
    """``arg`` (``np.argmin`` / ``np.argmax``) within each group of :data:`FANOUT` values of
    ``a``, the short last group padded with ``fill`` (±inf: never before a real value, as
    both return the first extreme — and the first NaN, like the group alone)."""
    k = -(-len(a) // FANOUT)
    pad = k * FANOUT - len(a)
    g = np.concatenate([a, np.full(pad, fill, dtype=a.dtype)]) if pad else a
    return arg(g.reshape(k, FANOUT), axis=1).astype(np.int64)


def _levels_from(lev: _Level) -> list[_Level]:
    """Level 0 and the levels built on it."""
    levels = [lev]
    while len(lev.mn) > FANOUT:
        m = len(lev.mn)
        k = -(-m // FANOUT)
        idx = np.arange(0, m, FANOUT)
        # reduce groups of FANOUT blocks; positions follow the winning block
        jmn = idx + _group_arg(np.argmin, lev.mn, np.inf)
        jmx = idx + _group_arg(np.argmax, lev.mx, -np.inf)
        lev = _Level(lev.block * FANOUT, lev.mn[jmn], lev.mx[jmx], lev.imn[jmn], lev.imx[jmx],
                     np.add.reduceat(lev.ss, idx))
        assert len(lev.mn) == k
        levels.append(lev)
    return levels


def encode_group(channels: Sequence[tuple[str, str, np.ndarray]], *, dt: float, t0: float,
                 dtypes: Sequence[str] | None = None) -> tuple[bytes, dict[str, Any]]:
    """Encode equally sampled channels ``(name, units, samples)`` into one container.

    ``dtypes`` gives the stored dtype per channel (default ``"<f8"``: bit-exact float64;
    ``"<f4"`` for plot-only arrays). Returns ``(object bytes, header dict)``.
    """
    n = len(channels[0][2]) if channels else 0
    version = write_version()
    seg_hash = _segment_hash(version)
    segs: list[bytes] = []
    pos = [0]

    def add(arrs: list[np.ndarray]) -> list[Any]:
        parts = [_compress(a) for a in arrs]
        blob = b"".join(parts)
        entry = [pos[0], len(blob), seg_hash(blob), [len(p) for p in parts]]
        segs.append(blob)
        pos[0] += len(blob)
        return entry

    chans = []
    for i, (name, units, data) in enumerate(channels):
        dtype = (dtypes[i] if dtypes else "<f8")
        if len(data) != n:
            raise ValueError(f"channel {name!r} has {len(data)} samples, expected {n}")
        # chunk by chunk: the stored-dtype copy and the level-0 pyramid of one chunk at a
        # time (CHUNK is a multiple of BLOCK, so the blocks are those of the whole channel)
        chunks = []
        parts0: list[_Level] = []
        for a in range(0, n, CHUNK):
            y = np.asarray(data[a:a + CHUNK], dtype=np.float64).astype(np.dtype(dtype))
            chunks.append(add([y]))
            if n > BLOCK:
                parts0.append(_level0(y, a, n))
            del y
        pyramid = (_levels_from(_Level(BLOCK, *(np.concatenate([getattr(p, f) for p in parts0])
                                                for f in ("mn", "mx", "imn", "imx", "ss"))))
                   if parts0 else [])
        del parts0, data
        levels = []
        for lev in pyramid:
            m = len(lev.mn)
            levels.append({"block": lev.block, "n": m, "chunks": [
                add([lev.mn[a:a + LEVEL_CHUNK], lev.mx[a:a + LEVEL_CHUNK],
                     lev.imn[a:a + LEVEL_CHUNK], lev.imx[a:a + LEVEL_CHUNK],
                     lev.ss[a:a + LEVEL_CHUNK]]) for a in range(0, m, LEVEL_CHUNK)]})
        chans.append({"name": name, "units": units, "dtype": dtype, "chunks": chunks,
                      "levels": levels})
    header = {"version": version, "n": n, "dt": float(dt), "t0": float(t0), "chunk": CHUNK,
              "level_chunk": LEVEL_CHUNK, "channels": chans}
    hbytes = json.dumps(header, separators=(",", ":")).encode()
    blob = b"".join([_PREFIX.pack(MAGIC, version, len(hbytes)), hbytes, *segs])
    segs.clear()
    return blob, header


def header_hash(blob_or_header: bytes) -> str:
    return hashlib.sha256(blob_or_header).hexdigest()


def header_bytes(blob: bytes) -> bytes:
    """The header JSON of an encoded container as it is stored (what :func:`header_hash`
    of the object is taken over)."""
    _, _, hlen = _PREFIX.unpack_from(blob)
    return blob[_PREFIX.size:_PREFIX.size + hlen]


RangeReader = Callable[[int, int], bytes]

_HEADERS: OrderedDict[tuple[str, str], dict[str, Any]] = OrderedDict()
_HEADERS_LOCK = threading.Lock()
_HEADERS_MAX = 256


def window_indices(n: int, t0: float, dt: float, t_start: float | None,
                   t_end: float | None) -> tuple[int, int]:
    i0 = 0 if t_start is None else int(np.clip(np.floor((t_start - t0) / dt), 0, n))
    i1 = n if t_end is None else int(np.clip(np.ceil((t_end - t0) / dt) + 1, i0, n))
    return i0, i1


class GroupReader:
    """Reads channels, windows and envelopes of one stored container, checking hashes.

    ``read(start, length)`` returns bytes of the object; ``name`` names it in messages;
    ``header_sha256`` (from the database) authenticates the header.
    """

    def __init__(self, read: RangeReader, *, name: str, header_sha256: str,
                 header_len: int) -> None:
        self._read = read
        self.name = name
        key = (name, header_sha256)
        with _HEADERS_LOCK:
            hdr = _HEADERS.get(key)
            if hdr is not None:
                _HEADERS.move_to_end(key)
        if hdr is None:
            raw = read(0, _PREFIX.size + header_len)
            if len(raw) < _PREFIX.size:
                raise CorruptData(f"{name}: truncated ({len(raw)} bytes)")
            magic, version, hlen = _PREFIX.unpack(raw[:_PREFIX.size])
            hb = raw[_PREFIX.size:_PREFIX.size + hlen]
            if magic != MAGIC or hlen != header_len or header_hash(hb) != header_sha256:
                raise CorruptData(f"{name}: the header does not match its recorded hash")
            hdr = json.loads(hb)
            with _HEADERS_LOCK:
                _HEADERS[key] = hdr
                while len(_HEADERS) > _HEADERS_MAX:
                    _HEADERS.popitem(last=False)
        self.header = hdr
        self._hash = _segment_hash(int(hdr.get("version", 1)))
        self._base = _PREFIX.size + header_len
        self.n = int(hdr["n"])
        self.dt = float(hdr["dt"])
        self.t0 = float(hdr["t0"])
        self.names = [c["name"] for c in hdr["channels"]]

    # -- segments ----------------------------------------------------------------------
    def _segment(self, entry: list[Any], what: str) -> bytes:
        off, length, h = entry[0], entry[1], entry[2]
        buf = self._read(self._base + off, length)
        if len(buf) != length or self._hash(buf) != h:
            raise CorruptData(f"{self.name}: {what} does not match its recorded hash")
        return buf

    def verify(self) -> int:
        """Check every segment against its hash (:class:`CorruptData` naming the first bad
        one); return the number of bytes checked. What a whole-file hash would tell."""
        total = 0
        for c in self.header["channels"]:
            for k, e in enumerate(c["chunks"]):
                total += len(self._segment(e, f"channel {c['name']!r} chunk {k}"))
            for li, lev in enumerate(c["levels"]):
                for k, e in enumerate(lev["chunks"]):
                    total += len(self._segment(
                        e, f"channel {c['name']!r} pyramid level {li} part {k}"))
        return total

    def _chan(self, index: int) -> dict[str, Any]:
        return self.header["channels"][index]

    def read(self, index: int, i0: int = 0, i1: int | None = None) -> np.ndarray:
        """Samples ``i0:i1`` of channel ``index`` as float64."""
        c = self._chan(index)
        i1 = self.n if i1 is None else i1
        if i1 <= i0:
            return np.zeros(0)
        ch = int(self.header["chunk"])
        parts = []
        for k in range(i0 // ch, (i1 - 1) // ch + 1):
            e = c["chunks"][k]
            a = k * ch
            y = _decompress(self._segment(e, f"channel {c['name']!r} chunk {k}"), c["dtype"],
                            min(ch, self.n - a))
            parts.append(y[max(i0 - a, 0):i1 - a])
        return np.concatenate(parts).astype(np.float64)

    def _level(self, index: int, li: int, j0: int, j1: int) -> tuple[np.ndarray, ...]:
        """Blocks ``j0:j1`` of pyramid level ``li``: (mn, mx, imn, imx, ss)."""
        c = self._chan(index)
        lev = c["levels"][li]
        lc = int(self.header["level_chunk"])
        cols: list[list[np.ndarray]] = [[], [], [], [], []]
        for k in range(j0 // lc, (j1 - 1) // lc + 1):
            e = lev["chunks"][k]
            a = k * lc
            m = min(lc, int(lev["n"]) - a)
            buf = self._segment(e, f"channel {c['name']!r} pyramid level {li} part {k}")
            o = 0
            for col, (ln, dt) in enumerate(zip(e[3], (c["dtype"], c["dtype"], "<i8", "<i8",
                                                      "<f8"), strict=True)):
                v = _decompress(buf[o:o + ln], dt, m)
                o += ln
                cols[col].append(v[max(j0 - a, 0):j1 - a])
        return tuple(np.concatenate(x) for x in cols)

    def envelope(self, index: int, *, max_points: int | None, t_start: float | None = None,
                 t_end: float | None = None, as_arrays: bool = False) -> dict[str, Any]:
        """As :func:`array_envelope` on the channel, reading O(points) stored values."""
        i0, i1 = window_indices(self.n, self.t0, self.dt, t_start, t_end)
        n = i1 - i0
        levels = self._chan(index)["levels"]
        if max_points is None or n <= max_points or n == 0 or not levels:
            return array_envelope(self.read(index, i0, i1), t0=self.t0, dt=self.dt,
                                  max_points=max_points, offset=i0,
                                  as_arrays=as_arrays)
        nb = max(1, max_points // 2)
        size = n / nb
        li = max((k for k, lv in enumerate(levels) if lv["block"] <= size), default=None)
        if li is None:  # buckets finer than a level-0 block: the raw window is O(points)
            return array_envelope(self.read(index, i0, i1), t0=self.t0, dt=self.dt,
                                  max_points=max_points, offset=i0,
                                  as_arrays=as_arrays)
        b = int(levels[li]["block"])
        j0 = -(-i0 // b)
        j1 = min(i1 // b, int(levels[li]["n"]))
        if j1 * b > i1:
            j1 -= 1
        if j1 <= j0:
            return array_envelope(self.read(index, i0, i1), t0=self.t0, dt=self.dt,
                                  max_points=max_points, offset=i0,
                                  as_arrays=as_arrays)
        mn, mx, imn, imx, ss = self._level(index, li, j0, j1)
        start = np.arange(j0, j1, dtype=np.int64) * b
        head = self.read(index, i0, j0 * b)
        tail = self.read(index, j1 * b, i1)
        hpos = np.arange(i0, j0 * b, dtype=np.int64)
        tpos = np.arange(j1 * b, i1, dtype=np.int64)
        u_start = np.concatenate([hpos, start, tpos])
        u_mn = np.concatenate([head, mn.astype(np.float64), tail])
        u_mx = np.concatenate([head, mx.astype(np.float64), tail])
        u_imn = np.concatenate([hpos, imn, tpos])
        u_imx = np.concatenate([hpos, imx, tpos])
        total_ss = float(np.sum(head * head) + np.sum(ss) + np.sum(tail * tail))
        bucket = np.minimum(((u_start - i0) * nb) // n, nb - 1)
        edges = np.flatnonzero(np.r_[True, bucket[1:] != bucket[:-1]])
        counts = np.diff(np.r_[edges, len(bucket)])
        # per bucket: the first unit holding its minimum and the first holding its maximum
        k1 = _first_in_bucket(u_mn == np.repeat(np.minimum.reduceat(u_mn, edges), counts),
                              bucket)
        k2 = _first_in_bucket(u_mx == np.repeat(np.maximum.reduceat(u_mx, edges), counts),
                              bucket)
        p1, p2 = u_imn[k1], u_imx[k2]
        first = p1 <= p2
        pos = np.stack([np.where(first, p1, p2), np.where(first, p2, p1)], axis=1).reshape(-1)
        val = np.stack([np.where(first, u_mn[k1], u_mx[k2]),
                        np.where(first, u_mx[k2], u_mn[k1])], axis=1).reshape(-1)
        keep = np.ones(len(pos), dtype=bool)
        keep[1:] = pos[1:] != pos[:-1]
        pos, val = pos[keep], val[keep]
        stats = {"max": float(u_mx.max()), "min": float(u_mn.min()),
                 "rms": float(np.sqrt(total_ss / n))}
        t, y = self.t0 + pos * self.dt, val
        return {"envelope": True, "n": n, "t": t if as_arrays else t.tolist(),
                "y": y if as_arrays else y.tolist(), "stats": stats, "level_block": b}


def _first_in_bucket(hit: np.ndarray, bucket: np.ndarray) -> np.ndarray:
    """Index of the first True of ``hit`` within each run of equal ``bucket`` values."""
    where = np.flatnonzero(hit)
    _, first = np.unique(bucket[where], return_index=True)
    return where[first]


def array_envelope(y: np.ndarray, *, t0: float, dt: float, max_points: int | None,
                   offset: int = 0, as_arrays: bool = False) -> dict:
    """All samples of ``y``, or a min/max envelope of at most ``max_points`` of them.

    The envelope splits ``y`` into ``max_points // 2`` buckets and keeps each bucket's
    minimum and maximum in time order, so peaks survive decimation; ``stats`` holds the
    max, min and RMS of every sample. Sample ``k`` of ``y`` is at ``t0 + (offset + k) * dt``.
    ``t`` and ``y`` are lists, or float64 arrays with ``as_arrays`` (a binary answer).
    """
    out = (lambda a: np.asarray(a, dtype=np.float64)) if as_arrays else (lambda a: a.tolist())
    y = np.asarray(y, dtype=np.float64)
    n = len(y)
    stats = ({"max": float(y.max()), "min": float(y.min()),
              "rms": float(np.sqrt(np.mean(y * y)))} if n else None)
    if max_points is None or n <= max_points or n == 0:
        return {"envelope": False, "n": n, "t": out(t0 + (np.arange(n) + offset) * dt),
                "y": out(y), "stats": stats}
    nb = max(1, max_points // 2)
    b = -(-n // nb)  # ceil
    pad = nb * b - n
    yp = np.concatenate([y, np.full(pad, y[-1])]) if pad else y
    blocks = yp.reshape(nb, b)
    amin = np.minimum(blocks.argmin(axis=1), b - 1)
    amax = blocks.argmax(axis=1)
    base = np.arange(nb) * b
    lo, hi = base + amin, base + amax
    pos = np.stack([np.minimum(lo, hi), np.maximum(lo, hi)], axis=1).reshape(-1)
    pos = np.minimum(pos, n - 1)
    keep = np.ones(len(pos), dtype=bool)  # drop duplicates when min and max coincide
    keep[1:] = pos[1:] != pos[:-1]
    pos = pos[keep]
    return {"envelope": True, "n": n, "t": out(t0 + (pos + offset) * dt),
            "y": out(y[pos]),
            "stats": stats}
