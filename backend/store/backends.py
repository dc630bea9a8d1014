"""Where stored objects live: the local data folder (default) or S3-compatible storage.

Both backends hold immutable objects under keys such as ``results/ab/<sha256>.vcg``; a key
never changes content once written (names are content hashes), so readers need no locks.
Writes are atomic: the local backend writes a temporary file in the final folder, fsyncs
and renames it; S3 ``PUT`` is atomic by itself.
"""

from __future__ import annotations

import errno
import os
import shutil
import tempfile
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

__all__ = ["BlobStore", "LocalStore", "S3Store", "StorageFull", "StoredObject", "TMP_PREFIX"]

#: prefix of the local backend's temporary files (the orphan reaper removes stale ones)
TMP_PREFIX = ".tmp-"


class StorageFull(OSError):
    """Not enough free space to store something (mapped to HTTP 507)."""


@dataclass(frozen=True)
class StoredObject:
    key: str
    size: int           # bytes of content (du --apparent-size)
    disk_size: int      # bytes allocated on disk (du), = size for object storage
    mtime: float        # seconds since the epoch


class BlobStore:
    """The storage interface; see :class:`LocalStore` and :class:`S3Store`."""

    kind = "abstract"

    def put(self, key: str, data: bytes) -> None:
        raise NotImplementedError

    def get(self, key: str) -> bytes:
        raise NotImplementedError

    def get_range(self, key: str, start: int, length: int) -> bytes:
        raise NotImplementedError

    def delete(self, key: str) -> bool:
        raise NotImplementedError

    def stat(self, key: str) -> StoredObject | None:
        raise NotImplementedError

    def list(self, prefix: str = "") -> Iterator[StoredObject]:
        raise NotImplementedError

    def free_bytes(self) -> int | None:
        """Free space where objects are written (None: unbounded / unknown)."""
        return None

    def describe(self) -> str:
        return self.kind


def _check_key(key: str) -> None:
    if not key or key.startswith("/") or "\\" in key or any(
            p in ("", ".", "..") for p in key.split("/")):
        raise ValueError(f"stored key {key!r} is not a plain relative path")


class LocalStore(BlobStore):
    """Objects as files under ``root`` (the data directory)."""

    kind = "local"

    def __init__(self, root: Path) -> None:
        self.root = Path(root).resolve()

    def path(self, key: str) -> Path:
        _check_key(key)
        p = (self.root / key).resolve()
        if self.root not in p.parents:
            raise ValueError(f"stored path {key!r} escapes the data directory")
        return p

    def put(self, key: str, data: bytes) -> None:
        dest = self.path(key)
        if dest.exists() and dest.stat().st_size == len(data):
            os.utime(dest)  # content-addressed: already there; fresh for the orphan reaper
            return
        dest.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(prefix=TMP_PREFIX, dir=dest.parent)
        try:
            with os.fdopen(fd, "wb") as f:
                f.write(data)
                f.flush()
                os.fsync(f.fileno())
            os.replace(tmp, dest)
        except BaseException as e:
            try:
                os.unlink(tmp)
            except FileNotFoundError:
                pass
            if isinstance(e, OSError) and e.errno in (errno.ENOSPC, errno.EDQUOT):
                raise StorageFull(e.errno, f"no space left in {self.root} writing {key} "
                                           f"({len(data)} bytes)") from e
            raise

    def get(self, key: str) -> bytes:
        return self.path(key).read_bytes()

    def get_range(self, key: str, start: int, length: int) -> bytes:
        with open(self.path(key), "rb") as f:
            f.seek(start)
            return f.read(length)

    def delete(self, key: str) -> bool:
        try:
            self.path(key).unlink()
            return True
        except FileNotFoundError:
            return False

    def stat(self, key: str) -> StoredObject | None:
        try:
            st = self.path(key).stat()
        except FileNotFoundError:
            return None
        return StoredObject(key, st.st_size, st.st_blocks * 512, st.st_mtime)

    def list(self, prefix: str = "") -> Iterator[StoredObject]:
        base = self.root / prefix if prefix else self.root
        if not base.is_dir():
            return
        for dirpath, _dirs, files in os.walk(base):
            for fn in files:
                p = Path(dirpath) / fn
                try:
                    st = p.stat()
                except FileNotFoundError:
                    continue
                yield StoredObject(p.relative_to(self.root).as_posix(), st.st_size,
                                   st.st_blocks * 512, st.st_mtime)

    def free_bytes(self) -> int | None:
        self.root.mkdir(parents=True, exist_ok=True)
        return shutil.disk_usage(self.root).free

    def describe(self) -> str:
        return f"local folder {self.root}"


class S3Store(BlobStore):
    """Objects in an S3-compatible bucket (AWS S3, MinIO, Ceph RGW, …) via boto3.

    Credentials come from boto3's usual chain (``AWS_ACCESS_KEY_ID`` /
    ``AWS_SECRET_ACCESS_KEY`` or a profile); ``endpoint_url`` points at MinIO and friends.
    """

    kind = "s3"

    def __init__(self, bucket: str, *, prefix: str = "", endpoint_url: str | None = None,
                 region: str | None = None, timeout_s: float = 30.0) -> None:
        import boto3
        from botocore.config import Config

        self.bucket = bucket
        self.prefix = prefix.strip("/") + "/" if prefix.strip("/") else ""
        self.endpoint_url = endpoint_url
        self.client = boto3.client(
            "s3", endpoint_url=endpoint_url, region_name=region or "us-east-1",
            config=Config(connect_timeout=timeout_s, read_timeout=timeout_s,
                          retries={"max_attempts": 3, "mode": "standard"},
                          s3={"addressing_style": "path"}))

    def _k(self, key: str) -> str:
        _check_key(key)
        return self.prefix + key

    def ensure_bucket(self) -> None:
        from botocore.exceptions import ClientError

        try:
            self.client.head_bucket(Bucket=self.bucket)
        except ClientError:
            self.client.create_bucket(Bucket=self.bucket)

    def put(self, key: str, data: bytes) -> None:
        self.client.put_object(Bucket=self.bucket, Key=self._k(key), Body=data)

    def get(self, key: str) -> bytes:
        return self._get(key)

    def _get(self, key: str, rng: str | None = None) -> bytes:
        from botocore.exceptions import ClientError

        kw = {"Range": rng} if rng else {}
        try:
            return self.client.get_object(Bucket=self.bucket, Key=self._k(key), **kw)["Body"].read()
        except ClientError as e:
            if e.response.get("Error", {}).get("Code") in ("NoSuchKey", "404"):
                raise FileNotFoundError(f"s3://{self.bucket}/{self._k(key)}") from None
            raise

    def get_range(self, key: str, start: int, length: int) -> bytes:
        if length <= 0:
            return b""
        return self._get(key, f"bytes={start}-{start + length - 1}")

    def delete(self, key: str) -> bool:
        existed = self.stat(key) is not None
        self.client.delete_object(Bucket=self.bucket, Key=self._k(key))
        return existed

    def stat(self, key: str) -> StoredObject | None:
        from botocore.exceptions import ClientError

        try:
            h = self.client.head_object(Bucket=self.bucket, Key=self._k(key))
        except ClientError:
            return None
        size = int(h["ContentLength"])
        return StoredObject(key, size, size, h["LastModified"].timestamp())

    def list(self, prefix: str = "") -> Iterator[StoredObject]:
        pag = self.client.get_paginator("list_objects_v2")
        for page in pag.paginate(Bucket=self.bucket, Prefix=self.prefix + prefix):
            for o in page.get("Contents", []):
                k = o["Key"][len(self.prefix):]
                yield StoredObject(k, int(o["Size"]), int(o["Size"]),
                                   o["LastModified"].timestamp())

    def describe(self) -> str:
        where = f" at {self.endpoint_url}" if self.endpoint_url else ""
        return f"s3://{self.bucket}/{self.prefix}{where}"
