"""Limits every request input obeys before it reaches the database (issue 15).

* Ids are 1 … :data:`MAX_ID` (2**31 - 1: the ``INTEGER`` of PostgreSQL; SQLite's 64-bit
  rowid is larger, but one limit for both keeps the answer the same): larger ids are a 422
  naming the field, not an ``OverflowError`` from the driver.
* Text stored in the database holds no NUL character (PostgreSQL refuses it):
  :func:`check_text` for the fields a route knows, and :func:`refuse_nul_on_flush`, a
  session hook, as the backstop for every other string column.
* Request bodies nest at most :data:`MAX_NESTING` levels (:func:`nesting_depth` scans JSON
  or TOML text without parsing it, so a body of 100 000 brackets costs a linear scan, not
  a ``RecursionError``); JSON has no NaN or Infinity (:func:`loads_strict_json`).
"""

from __future__ import annotations

import json
import math
from collections.abc import Callable, Coroutine
from typing import Annotated, Any

from fastapi import Path, Query, Request, Response
from fastapi.routing import APIRoute
from pydantic import Field

from vmast.errors import InputError

__all__ = ["MAX_ID", "MAX_NESTING", "IdPath", "IdQuery", "BodyId", "check_id", "check_finite",
           "check_text", "nesting_depth", "check_nesting", "loads_strict_json",
           "refuse_nul_on_flush", "NestingError", "StrictJSONRoute"]

MAX_ID = 2**31 - 1
MAX_NESTING = 64

IdPath = Annotated[int, Path(ge=0, le=MAX_ID, description=f"id (0 … {MAX_ID})")]
IdQuery = Annotated[int, Query(ge=0, le=MAX_ID, description=f"id (0 … {MAX_ID})")]
BodyId = Annotated[int, Field(ge=0, le=MAX_ID)]


class NestingError(InputError):
    """A request body nested deeper than :data:`MAX_NESTING`."""


def check_id(value: int, field: str) -> int:
    if not 0 <= value <= MAX_ID:
        raise InputError(f"{field} = {value}: ids are 0 … {MAX_ID}")
    return value


def check_finite(value: float | None, field: str) -> float | None:
    if value is not None and not math.isfinite(value):
        raise InputError(f"{field} = {value!r}: must be a finite number")
    return value


def check_text(value: str | None, field: str) -> str | None:
    if value is not None and "\x00" in value:
        raise InputError(f"{field} = {value!r}: contains a NUL character (\\x00), which "
                         "names cannot hold")
    return value


def nesting_depth(text: str, *, toml: bool = False, stop_at: int | None = None) -> int:
    """The deepest bracket nesting (``[`` / ``{``) of JSON or TOML text, outside strings
    and (TOML) comments. Stops counting once ``stop_at`` is exceeded."""
    depth = best = 0
    i, n = 0, len(text)
    while i < n:
        ch = text[i]
        if ch in "[{":
            depth += 1
            if depth > best:
                best = depth
                if stop_at is not None and best > stop_at:
                    return best
        elif ch in "]}":
            depth = max(0, depth - 1)
        elif ch == '"' or (toml and ch == "'"):
            triple = toml and text.startswith(ch * 3, i)
            end_seq = ch * 3 if triple else ch
            j = i + len(end_seq)
            while j < n:
                if ch == '"' and text[j] == "\\":
                    j += 2
                    continue
                if text.startswith(end_seq, j):
                    break
                if not triple and text[j] == "\n" and toml:
                    break
                j += 1
            i = j + len(end_seq)
            continue
        elif toml and ch == "#":
            nl = text.find("\n", i)
            i = n if nl < 0 else nl + 1
            continue
        i += 1
    return best


def check_nesting(text: str, what: str, *, toml: bool = False) -> None:
    d = nesting_depth(text, toml=toml, stop_at=MAX_NESTING)
    if d > MAX_NESTING:
        raise NestingError(f"{what} is nested more than {MAX_NESTING} levels deep; no setup "
                           "or option needs that")


def _no_constant(name: str) -> Any:
    raise InputError(f"{name} is not a JSON number: send finite numbers only")


def _finite_float(text: str) -> float:
    """A JSON number that Python reads as ±inf (``1e999``) is refused like ``Infinity``."""
    v = float(text)
    if not math.isfinite(v):
        raise InputError(f"{text[:40]} is out of the range of a 64-bit float (it reads as "
                         "infinity): send finite numbers only")
    return v


def loads_strict_json(text: str, what: str) -> Any:
    """``json.loads`` that refuses NaN/Infinity and bodies nested deeper than the limit."""
    check_nesting(text, what)
    try:
        return json.loads(text, parse_constant=_no_constant, parse_float=_finite_float)
    except json.JSONDecodeError as e:
        raise InputError(f"{what} is not valid JSON: {e}") from None


def _nul_path(value: Any, depth: int = 0) -> bool:
    if isinstance(value, str):
        return "\x00" in value
    if depth > MAX_NESTING:
        return False
    if isinstance(value, dict):
        return any(_nul_path(k, depth + 1) or _nul_path(v, depth + 1) for k, v in value.items())
    if isinstance(value, (list, tuple)):
        return any(_nul_path(v, depth + 1) for v in value)
    return False


def refuse_nul_on_flush(session: Any, flush_context: Any, instances: Any) -> None:
    """SQLAlchemy ``before_flush`` hook: a NUL in any string (or JSON) column → InputError
    naming ``table.column`` (PostgreSQL would refuse the row with a 500)."""
    from sqlalchemy import inspect as sa_inspect

    for obj in (*session.new, *session.dirty):
        try:
            mapper = sa_inspect(obj).mapper
        except Exception:  # noqa: BLE001 - not a mapped object
            continue
        for attr in mapper.column_attrs:
            v = getattr(obj, attr.key, None)
            if isinstance(v, (str, dict, list)) and _nul_path(v):
                table = mapper.local_table.name
                shown = v if isinstance(v, str) else "(JSON)"
                raise InputError(f"{table}.{attr.key} = {shown!r}: contains a NUL character "
                                 "(\\x00), which the database cannot store")


class StrictJSONRoute(APIRoute):
    """A route whose JSON body is checked for nesting depth before FastAPI parses it (a
    body of thousands of brackets is a 422 naming the limit, not "error parsing the body").
    """

    def get_route_handler(self) -> Callable[[Request], Coroutine[Any, Any, Response]]:
        handler = super().get_route_handler()

        async def checked(request: Request) -> Response:
            ctype = request.headers.get("content-type", "")
            if request.method in ("POST", "PUT", "PATCH") and "json" in ctype:
                raw = await request.body()  # cached: FastAPI reads the same bytes
                check_nesting(raw.decode("utf-8", errors="replace"), "request body")
            return await handler(request)

        return checked
