"""Setups: vehicles, powertrains and drive-file parameters, as TOML text or JSON."""

from __future__ import annotations

from typing import Annotated, Any

from fastapi import APIRouter, Query, Request, Response
from sqlalchemy import select

from backend.api.deps import NotFound, SessionDep
from backend.models import Setup
from backend.services.setups import create_setup, setup_dict, update_setup
from backend.validation import IdPath, IdQuery, check_nesting, check_text, loads_strict_json
from vmast.errors import ConfigError, InputError

TOML_TYPES = ("application/toml", "text/toml", "text/x-toml", "text/plain",
              "application/x-toml")
MAX_SETUP_BYTES = 1_000_000

_BODY_DOC = {"requestBody": {"required": True, "content": {
    "application/toml": {"schema": {"type": "string"}},
    "application/json": {"schema": {"type": "object"}}}}}


async def _body(request: Request) -> str | dict[str, Any]:
    ctype = request.headers.get("content-type", "").split(";")[0].strip().lower()
    raw = await request.body()
    if len(raw) > MAX_SETUP_BYTES:
        raise InputError(f"setup body of {len(raw)} bytes is larger than {MAX_SETUP_BYTES}")
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError:
        raise ConfigError("setup body is not UTF-8 text") from None
    if ctype == "application/json":
        data = loads_strict_json(text, "setup body")
        if not isinstance(data, dict):
            raise ConfigError(f"setup JSON must be an object, got {type(data).__name__}")
        return data
    if ctype in TOML_TYPES or not ctype:
        check_nesting(text, "setup body", toml=True)
        return text
    raise InputError(f"Content-Type {ctype!r}: send application/toml (TOML text) or "
                     "application/json (its JSON equivalent)")


def make_router(path: str, kind: str, label: str) -> APIRouter:
    router = APIRouter(prefix=f"/api/{path}", tags=["setups"])

    def _get(s, setup_id: IdPath) -> Setup:
        row = s.get(Setup, setup_id)
        if row is None or row.kind != kind:
            raise NotFound(f"{label} {setup_id} does not exist")
        return row

    @router.post("", status_code=201, summary=f"Add a {label} (or a new version: parent_id)",
                 openapi_extra=_BODY_DOC, name=f"create_{kind}")
    async def create(request: Request, s: SessionDep,
                     parent_id: Annotated[IdQuery | None, Query(
                         description="a new version of this setup's design")] = None,
                     derived_from: Annotated[IdQuery | None, Query(
                         description="a new design (own name) derived from this setup")] = None,
                     name: Annotated[str | None, Query(max_length=200)] = None) -> dict:
        check_text(name, "name")
        body = await _body(request)
        parent = _get(s, parent_id) if parent_id is not None else None
        origin = _get(s, derived_from) if derived_from is not None else None
        row = create_setup(s, kind, body, name=name, parent=parent, derived_from=origin)
        s.commit()
        return setup_dict(row)

    @router.get("", summary=f"List {label}s", name=f"list_{kind}")
    def list_all(s: SessionDep) -> list[dict]:
        rows = s.scalars(select(Setup).where(Setup.kind == kind).order_by(Setup.id))
        return [setup_dict(r) for r in rows]

    @router.get("/{setup_id}", summary=f"One {label}", name=f"get_{kind}")
    def get_one(setup_id: IdPath, s: SessionDep) -> dict:
        return setup_dict(_get(s, setup_id))

    @router.put("/{setup_id}", summary=f"Edit a {label}: in place while unused, else a new "
                "version (201)", openapi_extra=_BODY_DOC, name=f"update_{kind}")
    async def put(setup_id: IdPath, request: Request, response: Response, s: SessionDep,
                  name: Annotated[str | None, Query(max_length=200)] = None) -> dict:
        check_text(name, "name")
        body = await _body(request)
        row, created = update_setup(s, _get(s, setup_id), body, name=name)
        s.commit()
        response.status_code = 201 if created else 200
        return setup_dict(row)

    return router


routers = [make_router("vehicles", "vehicle", "vehicle"),
           make_router("powertrains", "powertrain", "powertrain"),
           make_router("drivefile-params", "params", "drive-file parameters")]
