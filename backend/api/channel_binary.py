"""Channel reads as binary float64 arrays (``?format=binary``): the results page's plot reads.

A plot's channels as JSON are a few hundred kB of decimal text that the server formats one
float at a time and the browser parses back; as raw little-endian float64 the same numbers
(bit for bit) cost a copy on each side. The answer (``application/vnd.vmast.channels``)::

    b"VMCB" | uint32 LE: header length H | H bytes: UTF-8 JSON header, space-padded |
    float64 LE arrays, each starting at a multiple of 8 bytes

The header is the JSON answer's object with each channel's ``t`` and ``y`` replaced by
``points`` (their common length); the arrays follow in channel order, ``t`` then ``y`` of
each. Non-finite samples stay NaN/±inf here (JSON has ``null`` for them): a channel holding
any says ``"nonfinite": true``. Decoded by ``frontend/js/channel_binary.js``.
"""

from __future__ import annotations

import json
import struct
from typing import Any

import numpy as np
from fastapi import Response

__all__ = ["MAGIC", "MEDIA_TYPE", "binary_channels", "decode_channels"]

MAGIC = b"VMCB"
MEDIA_TYPE = "application/vnd.vmast.channels"
_ARRAYS = ("t", "y")


def binary_channels(head: dict[str, Any], channels: list[dict[str, Any]]) -> Response:
    """``head`` with ``channels`` (dicts holding float64 ``t`` and ``y``) as one binary
    answer."""
    metas, arrays = [], []
    for c in channels:
        t = np.ascontiguousarray(c["t"], dtype="<f8")
        y = np.ascontiguousarray(c["y"], dtype="<f8")
        if len(t) != len(y):
            raise ValueError(f"channel {c.get('name')!r}: {len(t)} times but {len(y)} values")
        meta = {k: v for k, v in c.items() if k not in _ARRAYS}
        meta["points"] = len(y)
        if len(y) and not np.isfinite(y).all():
            meta["nonfinite"] = True
        metas.append(meta)
        arrays += [t, y]
    text = json.dumps({**head, "channels": metas}, allow_nan=False).encode()
    text += b" " * (-(8 + len(text)) % 8)      # the arrays start 8-byte aligned
    body = b"".join([MAGIC, struct.pack("<I", len(text)), text, *(a.tobytes() for a in arrays)])
    return Response(body, media_type=MEDIA_TYPE)


def decode_channels(body: bytes) -> dict[str, Any]:
    """The answer as the JSON one (lists, non-finite values as ``None``): for tests and
    Python clients."""
    if body[:4] != MAGIC:
        raise ValueError("not a binary channel answer (no VMCB magic)")
    (h,) = struct.unpack_from("<I", body, 4)
    head = json.loads(body[8:8 + h])
    off = 8 + h
    for c in head["channels"]:
        k = c.pop("points")
        c.pop("nonfinite", None)
        for key in _ARRAYS:
            a = np.frombuffer(body, dtype="<f8", count=k, offset=off)
            off += 8 * k
            c[key] = [float(v) if np.isfinite(v) else None for v in a]
    if off != len(body):
        raise ValueError(f"binary channel answer: {len(body) - off} bytes after the arrays")
    return head
