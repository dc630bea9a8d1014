"""Bounded channel reads: a size cap, and JSON encoded in small pieces off the event loop.

A channel read answers with every sample of its window only up to
``settings.max_channel_samples`` (default 2 000 000); a larger window needs ``max_points``
(a min/max envelope of at most that many points) or a narrower ``t_start`` … ``t_end``.

The answer is streamed: the long ``t`` / ``y`` lists are encoded in blocks of
:data:`BLOCK` values by a generator that Starlette runs in its thread pool. Each block is
one short ``json.dumps`` call, so the event loop (and ``/api/health``) gets the GIL back
between blocks, and the server never holds the whole JSON text of a long channel at once.
"""

from __future__ import annotations

import json
import math
from collections.abc import Iterator
from typing import Any

from fastapi.responses import StreamingResponse

from backend.storage import jsonable
from vmast.errors import InputError

__all__ = ["check_read_size", "stream_json", "BLOCK"]

BLOCK = 65_536


def check_read_size(*, n_samples: int, t0: float, dt: float, t_start: float | None,
                    t_end: float | None, max_points: int | None, limit: int,
                    what: str) -> None:
    """Refuse a full-resolution read of more than ``limit`` samples (422 naming
    ``max_points``)."""
    if max_points is not None:
        return
    i0 = 0 if t_start is None else max(0, min(n_samples, math.floor((t_start - t0) / dt)))
    i1 = n_samples if t_end is None else max(i0, min(n_samples,
                                                     math.ceil((t_end - t0) / dt) + 1))
    n = i1 - i0
    if n > limit:
        raise InputError(
            f"max_points: {what} has {n} samples in the window, more than the {limit} a read "
            f"returns at full resolution (VMAST_MAX_CHANNEL_SAMPLES); give max_points (e.g. "
            f"max_points=4000 for a plot envelope) or a narrower t_start … t_end")


def _block(values: list[Any]) -> str:
    try:
        return json.dumps(values, allow_nan=False)[1:-1]
    except ValueError:  # NaN / Infinity: JSON has neither → null
        return json.dumps(jsonable(values))[1:-1]


def _chunks(head: str, d: dict[str, Any], long_keys: tuple[str, ...]) -> Iterator[bytes]:
    yield head[:-1].encode()
    sep = ", " if head != "{}" else ""
    for key in long_keys:
        if key not in d:
            continue
        values = d[key]
        yield f"{sep}{json.dumps(key)}: [".encode()
        sep = ", "
        for i in range(0, len(values), BLOCK):
            part = _block(values[i:i + BLOCK])
            yield ((", " if i else "") + part).encode()
        yield b"]"
    yield b"}"


def stream_json(d: dict[str, Any], *, long_keys: tuple[str, ...] = ("t", "y")
                ) -> StreamingResponse:
    """``d`` as a JSON response whose ``long_keys`` lists are encoded block by block."""
    # the small part first, here: an error in it is still a clean 500, not a cut stream
    head = json.dumps({k: v for k, v in d.items() if k not in long_keys}, allow_nan=False)
    return StreamingResponse(_chunks(head, d, long_keys), media_type="application/json")
