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

import math
import os
import re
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


def read_mat(path: str | os.PathLike) -> ChannelSet:
    """Read a ``.mat`` file (v4–v7) as a :class:`ChannelSet` named after the file stem.

    Raises
    ------
    FileFormatError
        Unreadable or v7.3 (HDF5) file, no channels, unequal lengths, no usable sample
        interval, unequally spaced time vector, NaN or infinite samples.
    """
    path = Path(path)
    name = path.name
    try:
        with open(path, "rb") as fh:
            if not fh.read(1):
                raise FileFormatError(f"{name}: the file is empty")
        mat = scipy.io.loadmat(path, squeeze_me=False, struct_as_record=True)
    except NotImplementedError:
        raise FileFormatError(
            f"{name}: MATLAB v7.3 (HDF5) files are not supported; save with -v7") from None
    except FileFormatError:
        raise
    except (ValueError, TypeError, OSError, EOFError) as e:
        if isinstance(e, FileNotFoundError):
            raise
        raise FileFormatError(f"{name}: not a readable MATLAB file ({e})") from None
    mat = {k: v for k, v in mat.items() if not k.startswith("__")}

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
