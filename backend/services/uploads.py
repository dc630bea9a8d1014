"""Uploads without copies: spooled request files as buffers, and an NPZ written channel by
channel.

An uploaded file stays where the multipart parser spooled it (a temporary file once it is
larger than 1 MB) and is read through an ``mmap`` (:func:`file_buffer`), so the server holds
no ``bytes`` copy of it; the event's NPZ is written one channel at a time into a temporary
file beside its final place (:class:`NpzStreamWriter`), so at most one channel is held as
float64. Together an upload needs memory for about one channel, not several copies of the
whole upload (``tests/backend/test_upload_memory.py`` measures it).
"""

from __future__ import annotations

import hashlib
import io
import mmap
import os
import tempfile
import zipfile
from pathlib import Path
from typing import IO, Any

import numpy as np

from vmast.io._util import drop_pages

__all__ = ["file_buffer", "NpzStreamWriter", "release", "drop_pages", "sha256_dropping"]

_HASH_BLOCK = 1 << 20


def file_buffer(f: IO[bytes] | Any) -> bytes | mmap.mmap:
    """The content of an uploaded (spooled) file: an ``mmap`` when it lives on disk,
    ``bytes`` when the spool kept it in memory (≤ 1 MB) or it is empty."""
    f.seek(0, os.SEEK_END)
    size = f.tell()
    f.seek(0)
    rolled = getattr(f, "_rolled", True)
    if size and rolled:
        try:
            return mmap.mmap(f.fileno(), 0, access=mmap.ACCESS_READ)
        except (OSError, ValueError, AttributeError, io.UnsupportedOperation):
            pass  # no real file behind it
    return f.read()


def sha256_dropping(buf: Any, *, block: int = 16 << 20) -> str:
    """SHA-256 (hex) of an uploaded file, read a block at a time; of an ``mmap``, each block's
    pages are dropped once hashed (:func:`drop_pages`), so hashing a 200 MB RPC III file does
    not make the whole file resident at once."""
    h = hashlib.sha256()
    with memoryview(buf) as mv:
        for off in range(0, len(buf), block):
            h.update(mv[off:off + block])
            drop_pages(buf, off, block)
    return h.hexdigest()


def release(buffers: list[Any]) -> None:
    """Close the mmaps among ``buffers`` (after the upload was stored or refused)."""
    for b in buffers:
        if isinstance(b, mmap.mmap):
            try:
                b.close()
            except BufferError:  # a numpy view still exports it: closed when collected
                pass


class NpzStreamWriter:
    """Write ``c0``, ``c1``, … float64 members of an NPZ one at a time (what ``np.savez``
    writes, without holding every array), into a temporary file in ``folder``.

    ``commit(data_dir, rel_folder)`` hashes the file and renames it to
    ``<rel_folder>/<h[:2]>/<h>.npz`` (the content-hashed layout of :mod:`backend.storage`),
    returning (relative path, hash); leaving the ``with`` block without a commit removes
    the temporary file.
    """

    def __init__(self, folder: Path) -> None:
        folder.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(prefix=".tmp-upload-", suffix=".npz", dir=folder)
        os.close(fd)
        self.path = Path(tmp)
        self._zip: zipfile.ZipFile | None = zipfile.ZipFile(self.path, "w",
                                                            zipfile.ZIP_STORED,
                                                            allowZip64=True)
        self.count = 0
        self._done = False

    def add(self, data: np.ndarray) -> None:
        assert self._zip is not None
        arr = np.ascontiguousarray(data, dtype=np.float64)
        with self._zip.open(f"c{self.count}.npy", "w", force_zip64=True) as f:
            np.lib.format.write_array(f, arr, allow_pickle=False)
        self.count += 1

    def commit(self, data_dir: Path, rel_folder: str) -> tuple[str, str]:
        from backend.storage import resolve

        assert self._zip is not None
        self._zip.close()
        self._zip = None
        h = hashlib.sha256()
        with open(self.path, "rb") as f:
            for block in iter(lambda: f.read(_HASH_BLOCK), b""):
                h.update(block)
            os.fsync(f.fileno())
        digest = h.hexdigest()
        rel = f"{rel_folder}/{digest[:2]}/{digest}.npz"
        dest = resolve(data_dir, rel)
        dest.parent.mkdir(parents=True, exist_ok=True)
        os.replace(self.path, dest)
        self._done = True
        return rel, digest

    def __enter__(self) -> NpzStreamWriter:
        return self

    def __exit__(self, *exc: Any) -> None:
        if self._zip is not None:
            self._zip.close()
            self._zip = None
        if not self._done:
            try:
                self.path.unlink()
            except FileNotFoundError:
                pass
