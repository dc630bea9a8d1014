"""Format-independent entry points: :func:`read_timeseries` and :func:`write_timeseries`.

The format follows the extension (case-insensitive):

======================  ==========================================================
``.dac``                one nCode DAC channel (reading: name = title)
``.rsp .drv .tim .rpc``  RPC III (writing ``.drv`` sets ``TIME_TYPE = DRIVE``)
``.mat``                MATLAB v7 (float64)
``.csv``                time column + one column per channel
``.npz``                NumPy archive (float64)
a folder                one DAC per channel, ``<event>_<channel id>.dac``
======================  ==========================================================
"""

from __future__ import annotations

import os
import re
from pathlib import Path

from vmast.errors import FileFormatError, InputError
from vmast.io._util import atomic_write_bytes, channel_list
from vmast.io.channel import ChannelSet
from vmast.io.csvfile import read_csv, write_csv
from vmast.io.dac import dac_bytes, read_dac
from vmast.io.events import DAC_SUFFIXES, RPC3_SUFFIXES, read_event
from vmast.io.matfile import read_mat, write_mat
from vmast.io.npzfile import read_npz, write_npz
from vmast.io.rpc3 import read_rpc3, write_rpc3

__all__ = ["read_timeseries", "write_timeseries", "SUFFIXES"]

SUFFIXES = DAC_SUFFIXES + RPC3_SUFFIXES + (".mat", ".csv", ".npz")


def read_timeseries(path: str | os.PathLike) -> ChannelSet:
    """Read any supported time-history file (or a folder holding one DAC event).

    Raises
    ------
    FileFormatError
        Unknown extension or a bad file (see the format readers).
    FileNotFoundError
        When ``path`` does not exist.
    """
    path = Path(path)
    if path.is_dir():
        return read_event(path)
    if not path.exists():
        raise FileNotFoundError(f"{path}: no such file or folder")
    suf = path.suffix.lower()
    if suf in DAC_SUFFIXES:
        ch = read_dac(path)
        return ChannelSet([ch], name=path.stem, meta={"source": path.name, "format": "dac"})
    if suf in RPC3_SUFFIXES:
        try:
            return ChannelSet(read_rpc3(path), name=path.stem,
                              meta={"source": path.name, "format": "rpc3"})
        except FileFormatError:
            raise
        except InputError as e:
            raise FileFormatError(f"{path.name}: {e}") from None
    if suf == ".mat":
        return read_mat(path)
    if suf == ".csv":
        return read_csv(path)
    if suf == ".npz":
        return read_npz(path)
    raise FileFormatError(
        f"{path.name}: unknown time-history file type {path.suffix!r} "
        f"(supported: {' '.join(SUFFIXES)} or a folder of DAC files)")


def _file_part(name: str) -> str:
    """A channel name made safe as part of a file name."""
    return re.sub(r'[\\/:*?"<>|\s]+', "-", name).strip("-") or "channel"


def write_timeseries(path: str | os.PathLike, channels: ChannelSet, *,
                     byteorder: str = "little", data_type: str = "float",
                     time_type: str | None = None) -> list[Path]:
    """Write ``channels`` in the format given by the extension of ``path``.

    Parameters
    ----------
    path : str or path-like
        Output file, or a path without extension: a folder (created if needed) that
        receives one DAC file per channel named ``<folder name>_<channel>.dac``.
    channels : ChannelSet
        Channels of one rate and length.
    byteorder : {"little", "big"}
        For DAC and RPC III.
    data_type : {"float", "short"}
        For RPC III.
    time_type : str, optional
        For RPC III; default ``"DRIVE"`` for ``.drv`` and ``"RESPONSE"`` otherwise.

    Returns
    -------
    list of Path
        The files written.

    Every file is written atomically; for a folder all channels are encoded before
    the first file is written, so bad data leaves nothing behind.
    """
    path = Path(path)
    suf = path.suffix.lower()
    if suf in DAC_SUFFIXES:
        chans = channel_list(channels, path.name)
        if len(chans) != 1:
            raise InputError(
                f"{path.name}: a DAC file holds one channel, got {len(chans)}; give a folder "
                "path (no extension) for one DAC per channel")
        atomic_write_bytes(path, dac_bytes(chans[0], byteorder=byteorder))
        return [path]
    if suf in RPC3_SUFFIXES:
        tt = time_type or ("DRIVE" if suf == ".drv" else "RESPONSE")
        write_rpc3(path, channels, time_type=tt, data_type=data_type, byteorder=byteorder)
        return [path]
    if suf == ".mat":
        write_mat(path, channels)
        return [path]
    if suf == ".csv":
        write_csv(path, channels)
        return [path]
    if suf == ".npz":
        write_npz(path, channels)
        return [path]
    if suf:
        raise InputError(
            f"{path.name}: unknown time-history file type {path.suffix!r} "
            f"(supported: {' '.join(SUFFIXES)} or a folder without extension)")
    chans = channel_list(channels, str(path))
    event = path.name
    blobs = []
    seen: set[str] = set()
    for ch in chans:
        part = _file_part(ch.name)
        if part in seen:
            raise InputError(f"{path}: two channels map to the file name {event}_{part}.dac")
        seen.add(part)
        blobs.append((path / f"{event}_{part}.dac", dac_bytes(ch, byteorder=byteorder)))
    path.mkdir(parents=True, exist_ok=True)
    for p, blob in blobs:
        atomic_write_bytes(p, blob)
    return [p for p, _ in blobs]
