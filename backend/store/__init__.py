"""Stored objects behind one interface: content-addressed keys, hashes checked on read.

* :func:`get_store` — the configured :class:`BlobStore` (the local data folder, or
  S3-compatible object storage when ``VMAST_STORAGE_URL=s3://bucket/prefix``).
* :func:`put_content` — store bytes under ``<folder>/<h[:2]>/<h><suffix>``, after checking
  free space (:class:`StorageFull` → HTTP 507).
* :func:`write_group` / :func:`open_group` — a channel group as one chunked, compressed
  container with a min/max pyramid (:mod:`backend.store.chunked`), named by the SHA-256 of
  its header (which holds every segment's hash).
* :func:`read_verified` — bytes whose SHA-256 must match the database (:class:`CorruptData`).
* :func:`lease` — mark objects as in use (a download, a job reading its inputs) so that
  deletion and retention leave them alone until released.
"""

from __future__ import annotations

import hashlib
import json
import threading
import time
import uuid
from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from typing import TYPE_CHECKING, Any

import numpy as np

from backend.store.backends import (
    TMP_PREFIX,
    BlobStore,
    LocalStore,
    S3Store,
    StorageFull,
    StoredObject,
)
from backend.store.chunked import (
    CorruptData,
    GroupReader,
    encode_group,
    header_bytes,
    header_hash,
)

if TYPE_CHECKING:  # pragma: no cover
    from backend.settings import Settings

__all__ = ["BlobStore", "LocalStore", "S3Store", "StorageFull", "StoredObject", "CorruptData",
           "GroupReader", "get_store", "put_content", "write_group", "open_group",
           "read_verified", "ensure_space", "lease", "leased_keys", "TMP_PREFIX",
           "LEASE_PREFIX", "LEASE_TTL_S", "disk_status"]

LEASE_PREFIX = "leases/"
#: a lease older than this is ignored (its holder died) [s]
LEASE_TTL_S = 900.0

_STORES: dict[tuple[Any, ...], BlobStore] = {}
_LOCK = threading.Lock()


def get_store(settings: Settings) -> BlobStore:
    """The object store of ``settings`` (one instance per configuration and process)."""
    url = settings.storage_url or ""
    key = (url, str(settings.data_dir), settings.s3_endpoint_url)
    with _LOCK:
        st = _STORES.get(key)
        if st is None:
            if url.startswith("s3://"):
                bucket, _, prefix = url[5:].partition("/")
                s3 = S3Store(bucket, prefix=prefix, endpoint_url=settings.s3_endpoint_url or None,
                             region=settings.s3_region or None)
                s3.ensure_bucket()
                st = s3
            else:
                st = LocalStore(settings.data_dir)
            _STORES[key] = st
        return st


def ensure_space(settings: Settings, need_bytes: int = 0, *, what: str = "data") -> None:
    """Raise :class:`StorageFull` unless ``need_bytes`` fit and ``min_free_mb`` stays free."""
    free = get_store(settings).free_bytes()
    if free is None:
        return
    reserve = int(settings.min_free_mb * 2**20)
    if free - need_bytes < reserve:
        raise StorageFull(28, f"disk full: {free / 2**20:.0f} MB free in "
                              f"{get_store(settings).describe()}, storing {what} "
                              f"({need_bytes / 2**20:.1f} MB) would leave less than "
                              f"VMAST_MIN_FREE_MB = {settings.min_free_mb:g} MB")


def disk_status(settings: Settings) -> dict[str, Any]:
    """``{"disk": "ok" | "low" | "unknown", "free_mb": …}`` for ``/api/health``."""
    try:
        free = get_store(settings).free_bytes()
    except OSError as e:
        return {"disk": f"unavailable: {e}", "free_mb": None}
    if free is None:
        return {"disk": "ok", "free_mb": None}
    low = free < settings.min_free_mb * 2**20
    return {"disk": "low" if low else "ok", "free_mb": round(free / 2**20, 1)}


def put_content(settings: Settings, folder: str, data: bytes, suffix: str) -> tuple[str, str]:
    """Store ``data`` as ``<folder>/<h[:2]>/<h><suffix>``; return (key, sha256)."""
    h = hashlib.sha256(data).hexdigest()
    return _put_named(settings, folder, h, data, suffix), h


def _put_named(settings: Settings, folder: str, h: str, data: bytes, suffix: str) -> str:
    """Store ``data`` under the content hash ``h`` as ``<folder>/<h[:2]>/<h><suffix>``
    after checking free space; return the key."""
    key = f"{folder}/{h[:2]}/{h}{suffix}"
    ensure_space(settings, len(data), what=key)
    get_store(settings).put(key, data)
    return key


def read_verified(settings: Settings, key: str, sha256: str, *, what: str) -> bytes:
    """The object ``key``; :class:`CorruptData` if it is missing or its hash differs."""
    try:
        data = get_store(settings).get(key)
    except FileNotFoundError:
        raise CorruptData(f"{what}: the stored file {key} is missing") from None
    if hashlib.sha256(data).hexdigest() != sha256:
        raise CorruptData(f"{what}: the stored file {key} does not match its recorded "
                          "SHA-256 (damaged or modified)")
    return data


def write_group(settings: Settings, folder: str, channels: Sequence[tuple[str, str, np.ndarray]],
                *, dt: float, t0: float, dtypes: Sequence[str] | None = None
                ) -> tuple[str, str, dict[str, Any]]:
    """Encode and store a channel group; return (key, content hash, row meta).

    The content hash, which names the object, is the SHA-256 of its header: the header
    holds the hash of every segment (and their offsets and lengths), so it stands for the
    whole content without a second pass over the bytes (a 200 s ``full`` job stores 19 MB
    of containers: one SHA-256 pass over them costs 0.12 s on the bench host). The reader
    checks the header against it and each segment against the header.
    """
    blob, header = encode_group(channels, dt=dt, t0=t0, dtypes=dtypes)
    hb = header_bytes(blob)
    h = header_hash(hb)
    key = _put_named(settings, folder, h, blob, ".vcg")
    meta = {"channels": [{"name": c["name"], "units": c["units"], "dtype": c["dtype"]}
                         for c in header["channels"]],
            "dt": float(dt), "t0": float(t0), "n": int(header["n"]),
            "header_sha256": h, "header_len": len(hb), "bytes": len(blob)}
    return key, h, meta


def open_group(settings: Settings, key: str, meta: dict[str, Any], *, what: str) -> GroupReader:
    """A reader of a stored group; its header is checked against ``meta``."""
    store = get_store(settings)

    def rd(start: int, length: int) -> bytes:
        try:
            return store.get_range(key, start, length)
        except FileNotFoundError:
            raise CorruptData(f"{what}: the stored file {key} is missing") from None

    try:
        return GroupReader(rd, name=what, header_sha256=meta["header_sha256"],
                           header_len=int(meta["header_len"]))
    except CorruptData as e:
        raise CorruptData(f"{e} (file {key})") from None


# -- leases ---------------------------------------------------------------------------------
@contextmanager
def lease(settings: Settings, keys: Sequence[str]) -> Iterator[None]:
    """While inside, deletion and retention do not remove ``keys`` (any process)."""
    keys = [k for k in keys if k]
    if not keys:
        yield
        return
    store = get_store(settings)
    name = f"{LEASE_PREFIX}{uuid.uuid4().hex}.json"
    store.put(name, json.dumps({"keys": keys, "at": time.time()}).encode())
    try:
        yield
    finally:
        store.delete(name)


def leased_keys(settings: Settings) -> set[str]:
    """Keys held by a live lease."""
    store = get_store(settings)
    out: set[str] = set()
    now = time.time()
    for obj in store.list(LEASE_PREFIX):
        if now - obj.mtime > LEASE_TTL_S:
            store.delete(obj.key)
            continue
        try:
            out.update(json.loads(store.get(obj.key)).get("keys", []))
        except (OSError, ValueError):
            continue
    return out
