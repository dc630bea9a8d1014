"""Files under the data directory: content-hashed names, atomic writes, NPZ channel groups.

Every file is written to a temporary name in its final folder and renamed, so a crash
never leaves half a file; the name is the SHA-256 of the content, so writing the same
result twice is harmless. Paths stored in the database are relative to ``data_dir`` and
are resolved here only (a client never supplies a path).
"""

from __future__ import annotations

import hashlib
import io
import json
import os
import tempfile
from pathlib import Path
from typing import Any

import numpy as np

from vmast.io.channel import Channel, ChannelSet

__all__ = ["sha256", "write_file", "resolve", "channelset_npz", "read_npz_channel",
           "read_npz_channelset", "jsonable", "json_bytes"]


def sha256(data: bytes) -> str:
    return hashlib.sha256(data).hexdigest()


def resolve(data_dir: Path, relpath: str) -> Path:
    """The absolute path of a stored file; refuses anything outside ``data_dir``."""
    base = Path(data_dir).resolve()
    p = (base / relpath).resolve()
    if base != p and base not in p.parents:
        raise ValueError(f"stored path {relpath!r} escapes the data directory")
    return p


def write_file(data_dir: Path, folder: str, data: bytes, suffix: str) -> tuple[str, str]:
    """Store ``data`` as ``<folder>/<h[:2]>/<h><suffix>``; return (relative path, hash)."""
    h = sha256(data)
    rel = f"{folder}/{h[:2]}/{h}{suffix}"
    dest = resolve(data_dir, rel)
    if dest.exists() and dest.stat().st_size == len(data):
        return rel, h
    dest.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=".tmp-", dir=dest.parent)
    try:
        with os.fdopen(fd, "wb") as f:
            f.write(data)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, dest)
    except BaseException:
        try:
            os.unlink(tmp)
        except FileNotFoundError:
            pass
        raise
    return rel, h


def channelset_npz(cs: ChannelSet | list[Channel]) -> tuple[bytes, dict[str, Any]]:
    """NPZ bytes (one member ``c<i>`` per channel, float64) and the metadata row content."""
    chans = cs.channels if isinstance(cs, ChannelSet) else list(cs)
    buf = io.BytesIO()
    arrays = {f"c{i}": np.asarray(c.data, dtype=np.float64) for i, c in enumerate(chans)}
    np.savez(buf, **arrays)  # type: ignore[arg-type]
    meta = {
        "channels": [{"name": c.name, "units": c.units} for c in chans],
        "dt": float(chans[0].dt) if chans else None,
        "t0": float(chans[0].t0) if chans else 0.0,
        "n": int(chans[0].n) if chans else 0,
    }
    return buf.getvalue(), meta


def read_npz_channel(data_dir: Path, relpath: str, index: int) -> np.ndarray:
    """One channel of a stored NPZ group (only that member is read)."""
    with np.load(resolve(data_dir, relpath), allow_pickle=False) as z:
        return np.asarray(z[f"c{index}"])


def read_npz_channelset(data_dir: Path, relpath: str, meta: dict[str, Any], *,
                        name: str = "", channel_meta: list[dict] | None = None) -> ChannelSet:
    """A stored NPZ group as a :class:`ChannelSet` (names/units/dt/t0 from ``meta``)."""
    chans = []
    with np.load(resolve(data_dir, relpath), allow_pickle=False) as z:
        for i, c in enumerate(meta["channels"]):
            cm = channel_meta[i] if channel_meta else {}
            chans.append(Channel(name=c["name"], units=c.get("units", ""), dt=float(meta["dt"]),
                                 data=np.asarray(z[f"c{i}"]), t0=float(meta.get("t0", 0.0)),
                                 meta=dict(cm)))
    return ChannelSet(chans, name=name)


def jsonable(obj: Any) -> Any:
    """``obj`` with numpy types, tuples, paths and dataclasses turned into JSON values.

    Non-finite floats become ``None`` (JSON has no NaN).
    """
    import dataclasses
    import math

    if isinstance(obj, dict):
        return {str(k): jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple, set)):
        if type(obj) is list and all(type(v) is float or type(v) is int for v in obj):
            # a number list (``ndarray.tolist()``: rainflow matrices, mode shapes) in one
            # pass, not a call per number; the same values as below
            return [v if type(v) is int or math.isfinite(v) else None for v in obj]
        return [jsonable(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return jsonable(obj.tolist())
    if isinstance(obj, np.generic):
        return jsonable(obj.item())
    if isinstance(obj, float):
        return obj if math.isfinite(obj) else None
    if isinstance(obj, (str, int, bool)) or obj is None:
        return obj
    if isinstance(obj, Path):
        return obj.name
    if dataclasses.is_dataclass(obj) and not isinstance(obj, type):
        return jsonable(dataclasses.asdict(obj))
    if hasattr(obj, "to_dict"):
        return jsonable(obj.to_dict())
    if hasattr(obj, "model_dump"):
        return jsonable(obj.model_dump(mode="json"))
    return str(obj)


def json_bytes(obj: Any) -> bytes:
    """``obj`` as compact JSON (UTF-8). Compact, not indented: ``json`` encodes an indented
    document in pure Python, several times slower (a job's summary with its rainflow
    matrices is ~100 kB), and it is only ever read back by ``json.loads``."""
    return json.dumps(jsonable(obj), separators=(",", ":"), allow_nan=False).encode()
