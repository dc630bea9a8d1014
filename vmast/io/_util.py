"""Small helpers shared by the readers and writers: atomic writes, names, checks."""

from __future__ import annotations

import contextlib
import mmap
import os
import tempfile
from collections.abc import Iterable, Iterator
from pathlib import Path
from typing import IO

import numpy as np

from vmast.errors import InputError
from vmast.io.channel import Channel, ChannelSet

PathLike = str | os.PathLike


@contextlib.contextmanager
def atomic_open(path: PathLike, mode: str = "wb", **kwargs) -> Iterator[IO]:
    """Open a temporary file beside ``path``; on success it replaces ``path``.

    If the body raises, the temporary file is removed and ``path`` is untouched, so a
    failed write never leaves a half-written file behind.
    """
    path = Path(path)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, mode, **kwargs) as fh:
            yield fh
        # mkstemp creates 0600 files: give the result the permissions a plain open() would
        os.chmod(tmp, 0o666 & ~_UMASK)
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        raise


def _read_umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


#: read once at import (os.umask is process-wide: toggling it later would race other threads)
_UMASK = _read_umask()


def atomic_write_bytes(path: PathLike, data: bytes) -> None:
    """Write ``data`` to ``path`` atomically (temporary file + ``os.replace``)."""
    with atomic_open(path, "wb") as fh:
        fh.write(data)


def channel_list(channels: Channel | ChannelSet | Iterable[Channel], where: str) -> list[Channel]:
    """Normalise the ``channels`` argument of the multi-channel writers."""
    if isinstance(channels, Channel):
        chans = [channels]
    elif isinstance(channels, ChannelSet):
        chans = channels.channels
    else:
        chans = list(channels)
    if not chans:
        raise InputError(f"{where}: no channels to write")
    for ch in chans:
        if not isinstance(ch, Channel):
            raise InputError(f"{where}: expected Channel objects, got {type(ch).__name__}")
    first = chans[0]
    for ch in chans:
        if abs(ch.dt - first.dt) > 1e-9 * first.dt:
            raise InputError(
                f"{where}: channel {ch.name!r} is sampled at {ch.fs:g} Hz but "
                f"{first.name!r} at {first.fs:g} Hz: one file holds one sample rate")
        if ch.n != first.n:
            raise InputError(
                f"{where}: channel {ch.name!r} has {ch.n} samples but {first.name!r} has "
                f"{first.n}: all channels in one file must have the same length")
        if ch.n == 0:
            raise InputError(f"{where}: channel {ch.name!r} has no samples")
        ch.check_finite(where)
    return chans


def first_nonfinite(data: np.ndarray) -> int | None:
    """Index of the first NaN/inf sample, or None."""
    bad = ~np.isfinite(data)
    if bad.any():
        return int(np.argmax(bad))
    return None


def decode_text(raw: bytes) -> str:
    """A header string: latin-1, cut at the first NUL, trailing spaces removed."""
    return raw.split(b"\0", 1)[0].decode("latin-1").rstrip(" ")


def encode_text(text: str, size: int) -> bytes:
    """``text`` as latin-1 (unrepresentable characters become ``?``), space-padded and
    truncated to ``size`` bytes."""
    raw = text.encode("latin-1", errors="replace")[:size]
    return raw.ljust(size, b" ")


def drop_pages(buf, start: int = 0, length: int | None = None) -> None:
    """Let the kernel drop the pages of ``buf`` in [start, start + length) (default: all of
    it) when it is an ``mmap`` of a file: they count in the process's resident memory once
    read, and a later read faults them in again from the file. Nothing for other buffers;
    only a hint (errors are ignored)."""
    if not isinstance(buf, mmap.mmap) or not hasattr(mmap, "MADV_DONTNEED"):
        return
    try:
        if start == 0 and length is None:
            buf.madvise(mmap.MADV_DONTNEED)
            return
        a = start - start % mmap.PAGESIZE
        end = len(buf) if length is None else min(start + length, len(buf))
        buf.madvise(mmap.MADV_DONTNEED, a, end - a)
    except (OSError, ValueError):  # closed, or not supported here
        pass
