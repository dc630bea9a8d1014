"""MATLAB ``.mat`` time histories (format 5 / v7, via :mod:`scipy.io`).

What :func:`write_mat` writes (double precision, readable in MATLAB and Octave):

* one column vector per channel, named after the channel when that is a valid MATLAB
  identifier (``A_x``), otherwise a sanitised name (``"10"`` → ``ch_10``);
* ``time`` (column vector [s]), ``dt`` [s], ``t0`` [s];
* ``channel_names``, ``channel_units``, ``channel_vars`` (cell arrays of strings) giving
  the original names, the units and the variable of each channel, in order.

:func:`read_mat` reads that layout, and "sensible" files from elsewhere: every real
numeric vector of the common length becomes a channel (a 2-D ``(n, k)`` matrix becomes
``<var>_1 … <var>_k``), the sample interval comes from ``dt``, from ``fs``/``Fs``/
``sample_rate`` [Hz], or from an equally spaced ``time``/``t`` vector. Units default to
``""`` unless ``channel_units`` (or ``units``) is present.
"""

from __future__ import annotations

import io
import math
import os
import re
import zlib
from collections.abc import Iterable
from pathlib import Path

import numpy as np
import scipy.io

from vmast.errors import FileFormatError
from vmast.io._util import atomic_open, channel_list, first_nonfinite
from vmast.io.channel import Channel, ChannelSet

__all__ = ["read_mat", "write_mat"]

_RESERVED = {"time", "t", "dt", "t0", "fs", "Fs", "sample_rate", "channel_names",
             "channel_units", "channel_vars", "units", "names", "name"}
_IDENT = re.compile(r"^[A-Za-z][A-Za-z0-9_]{0,62}$")


def _var_name(name: str, taken: set[str]) -> str:
    if _IDENT.match(name) and name not in _RESERVED:
        base = name
    else:
        base = "ch_" + re.sub(r"[^A-Za-z0-9_]", "_", name)
        base = base[:63]
    var, k = base, 2
    while var in taken or var in _RESERVED:
        suffix = f"_{k}"
        var = base[:63 - len(suffix)] + suffix
        k += 1
    taken.add(var)
    return var


def write_mat(path: str | os.PathLike,
              channels: ChannelSet | Iterable[Channel] | Channel) -> None:
    """Write channels of one rate and length to a MATLAB v7 ``.mat`` file (float64).

    See the module docstring for the variables written. Written atomically.
    """
    chans = channel_list(channels, f"{Path(path).name}")
    taken: set[str] = set()
    names = [ch.name for ch in chans]
    varnames = [_var_name(nm, taken) for nm in names]
    first = chans[0]
    out: dict[str, object] = {
        "time": (first.t0 + first.dt * np.arange(first.n)).reshape(-1, 1),
        "dt": float(first.dt), "t0": float(first.t0),
        "channel_names": np.array(names, dtype=object).reshape(1, -1),
        "channel_units": np.array([ch.units for ch in chans], dtype=object).reshape(1, -1),
        "channel_vars": np.array(varnames, dtype=object).reshape(1, -1),
    }
    for var, ch in zip(varnames, chans, strict=True):
        out[var] = ch.data.reshape(-1, 1)
    with atomic_open(path, "wb") as fh:
        scipy.io.savemat(fh, out, format="5", do_compression=False, oned_as="column")


def _strings(value: object) -> list[str]:
    arr = np.asarray(value, dtype=object).ravel()
    out = []
    for v in arr:
        v = np.asarray(v)
        if v.dtype.kind in "US":
            out.append("".join(str(x) for x in v.ravel()) if v.ndim else str(v))
        elif v.size == 0:
            out.append("")
        else:
            out.append(str(v.ravel()[0]))
    return out


def _scalar(value: object, key: str, name: str) -> float:
    arr = np.asarray(value)
    if arr.size != 1 or arr.dtype.kind not in "iuf":
        raise FileFormatError(f"{name}: variable {key!r} must be a real scalar")
    return float(arr.ravel()[0])


# MAT v5 data types (MATLAB "MAT-File Format", table 1-1)
_MI_TYPES = {1, 2, 3, 4, 5, 6, 7, 9, 12, 13, 14, 15, 16, 17, 18}
_MI_MATRIX, _MI_COMPRESSED = 14, 15
_ITEMSIZE = {1: 1, 2: 1, 3: 2, 4: 2, 5: 4, 6: 4, 7: 4, 9: 8, 12: 8, 13: 8, 16: 1, 17: 2, 18: 4}
_NUMERIC_CLASSES = set(range(6, 16))  # double, single, int8 … uint64


def _check_mat5(buf: bytes, name: str) -> None:
    """Walk the element tags of a MAT v5 file and refuse corrupt ones.

    ``scipy.io.loadmat`` can crash the interpreter (segmentation fault) on some corrupt
    files, e.g. an unknown data type in a small-element tag; this walk checks every tag's
    type and size against the bytes present before scipy sees the file. Files that are
    not v5 (v4, v7.3) are left to scipy.
    """
    if len(buf) < 128 or buf[124:126] not in (b"\x00\x01", b"\x01\x00"):
        return
    if buf[126:128] == b"IM":
        end = "<"
    elif buf[126:128] == b"MI":
        end = ">"
    else:
        return

    def walk(data: bytes, pos: int, stop: int, depth: int) -> None:
        if depth > 64:
            raise FileFormatError(f"{name}: MAT file nesting too deep (corrupt file?)")
        while pos < stop:
            if stop - pos < 8:
                if data[pos:stop].strip(b"\0"):
                    raise FileFormatError(f"{name}: corrupt MAT file: stray bytes at the end")
                return
            word = int(np.frombuffer(data, dtype=f"{end}u4", count=1, offset=pos)[0])
            if word >> 16:  # small data element: type and size in one word, 4 data bytes
                mtype, size = word & 0xFFFF, word >> 16
                if mtype not in _MI_TYPES or mtype in (_MI_MATRIX, _MI_COMPRESSED) or size > 4:
                    raise FileFormatError(
                        f"{name}: corrupt MAT file: bad small element (type {mtype}, size "
                        f"{size}) at byte {pos}")
                pos += 8
                continue
            mtype = word
            size = int(np.frombuffer(data, dtype=f"{end}u4", count=1, offset=pos + 4)[0])
            body = pos + 8
            if mtype not in _MI_TYPES:
                raise FileFormatError(
                    f"{name}: corrupt MAT file: unknown data type {mtype} at byte {pos}")
            if size > stop - body:
                raise FileFormatError(
                    f"{name}: corrupt or truncated MAT file: an element at byte {pos} claims "
                    f"{size} bytes, {stop - body} remain")
            if mtype == _MI_COMPRESSED:
                try:
                    inner = zlib.decompress(data[body:body + size])
                except zlib.error as e:
                    raise FileFormatError(f"{name}: corrupt compressed MAT element ({e})") from None
                walk(inner, 0, len(inner), depth + 1)
                pos = body + size
                continue
            if mtype == _MI_MATRIX:
                matrix(data, body, body + size, depth + 1)
            pos = body + size + (-size) % 8

    def elements(data: bytes, pos: int, stop: int) -> list[tuple[int, int, int]]:
        """(type, size, data offset) of the elements in data[pos:stop] (tags checked)."""
        out = []
        while pos + 8 <= stop:
            word = int(np.frombuffer(data, dtype=f"{end}u4", count=1, offset=pos)[0])
            if word >> 16:
                out.append((word & 0xFFFF, word >> 16, pos + 4))
                pos += 8
                continue
            size = int(np.frombuffer(data, dtype=f"{end}u4", count=1, offset=pos + 4)[0])
            out.append((word, size, pos + 8))
            pos += 8 + size + (-size) % 8
        return out

    def matrix(data: bytes, pos: int, stop: int, depth: int) -> None:
        """Check that a miMATRIX holds the parts its class and flags announce."""
        walk(data, pos, stop, depth)  # tags and sizes first
        if stop == pos:
            return  # an empty element (e.g. an empty cell)
        subs = elements(data, pos, stop)
        bad = f"{name}: corrupt MAT file: malformed variable at byte {pos - 8}"
        if len(subs) < 3 or subs[0][:2] != (6, 8) or subs[1][0] != 5 or subs[1][1] % 4:
            raise FileFormatError(bad)
        flags = int(np.frombuffer(data, dtype=f"{end}u4", count=1, offset=subs[0][2])[0])
        cls, is_complex = flags & 0xFF, bool(flags & 0x0800)
        dims = np.frombuffer(data, dtype=f"{end}i4", count=subs[1][1] // 4, offset=subs[1][2])
        if dims.size < 2 or np.any(dims < 0):
            raise FileFormatError(bad)
        n = int(np.prod(dims.astype(np.float64)))
        rest = subs[3:]
        if cls in _NUMERIC_CLASSES or cls == 4:  # numeric, logical or char
            if len(rest) != 1 + is_complex:
                raise FileFormatError(bad)
            for mtype, size, _ in rest:
                item = _ITEMSIZE.get(mtype)
                if item is None or (mtype not in (16, 17, 18) and size != n * item):
                    raise FileFormatError(bad)
        elif cls == 5:  # sparse: row indices, column starts, real [, imaginary] values
            if len(rest) != 3 + is_complex:
                raise FileFormatError(bad)
        elif cls == 1:  # cell: one miMATRIX per element
            if len(rest) != n or any(t != _MI_MATRIX for t, _, _ in rest):
                raise FileFormatError(bad)
        elif cls == 2:  # struct: field-name length, names, one miMATRIX per element × field
            if len(rest) < 2 or rest[0][0] != 5 or rest[0][1] != 4 or rest[1][0] != 1:
                raise FileFormatError(bad)
            flen = int(np.frombuffer(data, dtype=f"{end}i4", count=1, offset=rest[0][2])[0])
            if flen <= 0 or rest[1][1] % flen:
                raise FileFormatError(bad)
            nfields = rest[1][1] // flen
            if len(rest) - 2 != n * nfields or any(t != _MI_MATRIX for t, _, _ in rest[2:]):
                raise FileFormatError(bad)
        # objects (3) and opaque values (17, e.g. MATLAB strings) are left to scipy

    walk(buf, 128, len(buf), 0)


def read_mat(path: str | os.PathLike) -> ChannelSet:
    """Read a ``.mat`` file (v4–v7) as a :class:`ChannelSet` named after the file stem.

    A file holding a single 1×1 struct is read as if its fields were the variables.

    Raises
    ------
    FileFormatError
        Unreadable or v7.3 (HDF5) file, no channels, unequal lengths, no usable sample
        interval, unequally spaced time vector, NaN or infinite samples.
    """
    path = Path(path)
    name = path.name
    try:
        buf = path.read_bytes()
        if not buf:
            raise FileFormatError(f"{name}: the file is empty")
        _check_mat5(buf, name)
        mat = scipy.io.loadmat(io.BytesIO(buf), squeeze_me=False, struct_as_record=True)
    except NotImplementedError:
        raise FileFormatError(
            f"{name}: MATLAB v7.3 (HDF5) files are not supported; save with -v7") from None
    except FileFormatError:
        raise
    except (FileNotFoundError, IsADirectoryError, PermissionError):
        raise
    except Exception as e:  # scipy raises many types on corrupt files (IndexError, ...)
        raise FileFormatError(
            f"{name}: not a readable MATLAB file ({type(e).__name__}: {e})") from None
    mat = {k: v for k, v in mat.items() if not k.startswith("__")}
    if len(mat) == 1:
        # a file holding one 1×1 struct (``save f.mat s`` with s.t, s.F, ...): its fields
        (only,) = mat.values()
        if isinstance(only, np.ndarray) and only.dtype.names and only.size == 1:
            rec = only.reshape(-1)[0]
            mat = {f: rec[f] for f in only.dtype.names}
    try:
        return _channels_from_mat(mat, path)
    except FileFormatError:
        raise
    except (IndexError, KeyError, TypeError, ValueError, AttributeError) as e:
        raise FileFormatError(
            f"{name}: unexpected MATLAB file layout ({type(e).__name__}: {e})") from None


def _channels_from_mat(mat: dict, path: Path) -> ChannelSet:
    name = path.name

    # the sample interval
    dt = t0 = None
    if "dt" in mat:
        dt = _scalar(mat["dt"], "dt", name)
    else:
        for key in ("fs", "Fs", "sample_rate"):
            if key in mat:
                fs = _scalar(mat[key], key, name)
                if not math.isfinite(fs) or fs <= 0:
                    raise FileFormatError(
                        f"{name}: sample rate {key} = {fs!r} must be positive and finite")
                dt = 1.0 / fs
                break
    if "t0" in mat:
        t0 = _scalar(mat["t0"], "t0", name)
    tvec = None
    for key in ("time", "t"):
        if key in mat and np.asarray(mat[key]).dtype.kind in "iuf":
            tvec = np.asarray(mat[key], dtype=np.float64).ravel()
            break
    if dt is None and tvec is not None:
        if tvec.size < 2:
            raise FileFormatError(f"{name}: the time vector needs at least two samples")
        dt = (tvec[-1] - tvec[0]) / (tvec.size - 1)
        steps = np.diff(tvec)
        if dt <= 0 or np.max(np.abs(steps - dt)) > 1e-3 * dt:
            raise FileFormatError(f"{name}: the time vector is not equally spaced")
    if t0 is None:
        t0 = float(tvec[0]) if tvec is not None and tvec.size else 0.0
    if dt is None:
        raise FileFormatError(
            f"{name}: no sample interval: expected a variable dt [s], fs [Hz] or a time "
            "vector")
    if not math.isfinite(dt) or dt <= 0:
        raise FileFormatError(f"{name}: sample interval dt = {dt!r} must be positive and finite")

    # the channels
    pairs: list[tuple[str, str, np.ndarray]] = []  # (channel name, units, data)
    if "channel_vars" in mat:
        varnames = _strings(mat["channel_vars"])
        names = _strings(mat["channel_names"]) if "channel_names" in mat else varnames
        units = (_strings(mat["channel_units"]) if "channel_units" in mat
                 else [""] * len(varnames))
        if not (len(names) == len(units) == len(varnames)):
            raise FileFormatError(
                f"{name}: channel_names, channel_units and channel_vars differ in length")
        for nm, un, var in zip(names, units, varnames, strict=True):
            if var not in mat:
                raise FileFormatError(f"{name}: channel variable {var!r} is missing")
            pairs.append((nm, un, np.asarray(mat[var])))
    else:
        for key, val in mat.items():
            arr = np.asarray(val)
            if key in _RESERVED or arr.dtype.kind not in "iuf" or arr.size < 1:
                continue
            if arr.ndim == 2 and min(arr.shape) > 1:
                for j in range(arr.shape[1]):
                    pairs.append((f"{key}_{j + 1}", "", arr[:, j]))
            elif arr.size > 1:
                pairs.append((key, "", arr))
        if "units" in mat:
            units = _strings(mat["units"])
            if len(units) == len(pairs):
                pairs = [(nm, un, d) for (nm, _, d), un in zip(pairs, units, strict=True)]
    if not pairs:
        raise FileFormatError(f"{name}: no numeric channel variables found")
    chans = []
    n0 = None
    for nm, un, arr in pairs:
        if arr.dtype.kind not in "iuf":
            raise FileFormatError(f"{name}: channel {nm!r} is not real numeric data")
        data = arr.astype(np.float64).ravel()
        if n0 is None:
            n0 = data.size
        elif data.size != n0:
            raise FileFormatError(
                f"{name}: channel {nm!r} has {data.size} samples but the first has {n0}")
        k = first_nonfinite(data)
        if k is not None:
            raise FileFormatError(
                f"{name}: channel {nm!r} has NaN or infinite samples, the first at index {k}")
        chans.append(Channel(name=nm, units=un, dt=dt, data=data, t0=t0,
                             meta={"title": nm, "source": name, "format": "mat"}))
    try:
        return ChannelSet(chans, name=path.stem, meta={"source": name, "format": "mat"})
    except ValueError as e:
        raise FileFormatError(f"{name}: {e}") from None
