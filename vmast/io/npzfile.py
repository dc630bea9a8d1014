"""NumPy ``.npz`` time histories (float64, exact round trips).

Arrays: ``data`` ``(n_samples, n_channels)`` float64, ``names`` and ``units`` (string
arrays, one per channel), ``dt`` [s], ``t0`` [s], ``name`` (the set's name). Read with
``allow_pickle=False``.
"""

from __future__ import annotations

import math
import os
from collections.abc import Iterable
from pathlib import Path
from typing import Any

import numpy as np

from vmast.errors import FileFormatError
from vmast.io._util import atomic_open, channel_list, first_nonfinite
from vmast.io.channel import Channel, ChannelSet

__all__ = ["read_npz", "write_npz"]

_KEYS = ("data", "names", "units", "dt", "t0")


def write_npz(path: str | os.PathLike,
              channels: ChannelSet | Iterable[Channel] | Channel) -> None:
    """Write channels of one rate and length as ``.npz`` (uncompressed: measured signals barely compress). Written atomically."""
    chans = channel_list(channels, f"{Path(path).name}")
    setname = channels.name if isinstance(channels, ChannelSet) else ""
    arrays: dict[str, Any] = {
        "data": np.column_stack([ch.data for ch in chans]),
        "names": np.array([ch.name for ch in chans], dtype=np.str_),
        "units": np.array([ch.units for ch in chans], dtype=np.str_),
        "dt": np.float64(chans[0].dt), "t0": np.float64(chans[0].t0),
        "name": np.str_(setname),
    }
    with atomic_open(path, "wb") as fh:
        np.savez(fh, **arrays)


def read_npz(path: str | os.PathLike) -> ChannelSet:
    """Read an ``.npz`` written by :func:`write_npz` as a :class:`ChannelSet`.

    Raises
    ------
    FileFormatError
        Not an npz archive, missing arrays, inconsistent shapes, bad ``dt``, NaN or
        infinite samples.
    """
    path = Path(path)
    name = path.name
    try:
        z = np.load(path, allow_pickle=False)
        if not isinstance(z, np.lib.npyio.NpzFile):
            raise FileFormatError(f"{name}: a single .npy array, not an npz archive")
        with z:
            missing = [k for k in _KEYS if k not in z.files]
            if missing:
                raise FileFormatError(
                    f"{name}: npz archive misses the array(s) {', '.join(missing)} "
                    f"(expected {', '.join(_KEYS)})")
            arrays = {k: z[k] for k in z.files}
    except FileFormatError:
        raise
    except (FileNotFoundError, IsADirectoryError, PermissionError):
        raise
    except Exception as e:  # zipfile.BadZipFile, zlib.error, ValueError, EOFError, ...
        raise FileFormatError(
            f"{name}: not a readable npz archive ({type(e).__name__}: {e})") from None
    data = np.asarray(arrays["data"])
    names = [str(s) for s in np.asarray(arrays["names"]).ravel()]
    units = [str(s) for s in np.asarray(arrays["units"]).ravel()]
    if data.dtype.kind not in "iuf":
        raise FileFormatError(f"{name}: 'data' must be real numbers, got dtype {data.dtype}")
    if data.ndim == 1:
        data = data.reshape(-1, 1)
    if data.ndim != 2 or data.shape[1] != len(names) or len(units) != len(names):
        raise FileFormatError(
            f"{name}: 'data' of shape {data.shape} does not match {len(names)} names and "
            f"{len(units)} units")
    try:
        dt = float(arrays["dt"])
        t0 = float(arrays["t0"])
    except (TypeError, ValueError):
        raise FileFormatError(f"{name}: 'dt' and 't0' must be scalars") from None
    if not math.isfinite(dt) or dt <= 0:
        raise FileFormatError(f"{name}: sample interval dt = {dt!r} must be positive and finite")
    if not math.isfinite(t0):
        raise FileFormatError(f"{name}: start time t0 = {t0!r} must be finite")
    data = data.astype(np.float64)
    for j, nm in enumerate(names):
        k = first_nonfinite(data[:, j])
        if k is not None:
            raise FileFormatError(
                f"{name}: channel {nm!r} has NaN or infinite samples, the first at index {k}")
    setname = str(arrays.get("name", path.stem)) or path.stem
    chans = [Channel(name=nm, units=un, dt=dt, data=data[:, j], t0=t0,
                     meta={"title": nm, "source": name, "format": "npz"})
             for j, (nm, un) in enumerate(zip(names, units, strict=True))]
    try:
        return ChannelSet(chans, name=setname, meta={"source": name, "format": "npz"})
    except ValueError as e:
        raise FileFormatError(f"{name}: {e}") from None
