"""Design studies: submit (TOML or JSON), follow, read the designs, cancel."""

from __future__ import annotations

from typing import Annotated

from fastapi import APIRouter, Query, Request, Response
from sqlalchemy import select

from backend.api.deps import NotFound, SessionDep, SettingsDep, get_or_404
from backend.api.setups import TOML_TYPES
from backend.models import Study
from backend.services.studies import (
    StudyRequest,
    best_toml,
    cancel_study,
    create_study,
    start_study,
    study_designs,
    study_dict,
)
from backend.validation import IdPath, check_nesting, loads_strict_json
from vmast.errors import ConfigError, InputError

router = APIRouter(prefix="/api/studies", tags=["studies"])

MAX_STUDY_BYTES = 1_000_000

_BODY_DOC = {"requestBody": {"required": True, "content": {
    "application/toml": {"schema": {"type": "string"},
                         "example": "the study file (docs/studies.md)"},
    "application/json": {"schema": StudyRequest.model_json_schema()}}}}


async def _request(request: Request) -> StudyRequest:
    ctype = request.headers.get("content-type", "").split(";")[0].strip().lower()
    raw = await request.body()
    if len(raw) > MAX_STUDY_BYTES:
        raise InputError(f"study body of {len(raw)} bytes is larger than {MAX_STUDY_BYTES}")
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError:
        raise ConfigError("study body is not UTF-8 text") from None
    if ctype == "application/json":
        data = loads_strict_json(text, "study body")
        if not isinstance(data, dict):
            raise ConfigError(f"study JSON must be an object, got {type(data).__name__}")
        from pydantic import ValidationError

        try:
            req = StudyRequest.model_validate(data)
        except ValidationError as e:
            from vmast.config._base import format_validation_error

            raise ConfigError(format_validation_error(e, "request", "study request")) from None
        for field in ("study", "schedule"):  # TOML text carried in a JSON string
            if isinstance(getattr(req, field), str):
                check_nesting(getattr(req, field), f"study body field {field!r}", toml=True)
        return req
    if ctype in TOML_TYPES or not ctype:
        check_nesting(text, "study body", toml=True)
        return StudyRequest(study=text)
    raise InputError(f"Content-Type {ctype!r}: send application/toml (the study file) or "
                     "application/json ({\"study\": ..., \"powertrain_id\": ..., ...})")


@router.post("", status_code=202, summary="Submit a design study (TOML study file, or JSON "
             "with the study, setups, schedule and events)", openapi_extra=_BODY_DOC)
async def submit(request: Request, settings: SettingsDep, s: SessionDep) -> dict:
    req = await _request(request)
    st = create_study(s, req)
    s.commit()
    start_study(settings, st.id)
    return study_dict(st)


@router.get("", summary="List studies")
def list_studies(s: SessionDep,
                 limit: Annotated[int, Query(ge=1, le=10_000)] = 200) -> list[dict]:
    rows = s.scalars(select(Study).order_by(Study.id.desc()).limit(limit)).all()
    return [study_dict(r) for r in reversed(rows)]


@router.get("/{study_id}", summary="Status and progress of a study")
def get_study(study_id: IdPath, s: SessionDep) -> dict:
    return study_dict(get_or_404(s, Study, study_id, "study"))


@router.get("/{study_id}/designs", summary="The designs table (study.json) of a finished "
            "study")
def designs(study_id: IdPath, settings: SettingsDep, s: SessionDep) -> dict:
    return study_designs(settings, get_or_404(s, Study, study_id, "study"))


@router.get("/{study_id}/best/{n}.toml", summary="Best design n (from 1) as a powertrain "
            "file", response_class=Response,
            responses={200: {"content": {"application/toml": {}}}})
def best(study_id: IdPath, n: IdPath, settings: SettingsDep, s: SessionDep) -> Response:
    st = get_or_404(s, Study, study_id, "study")
    try:
        text = best_toml(settings, s, st, n)
    except LookupError as e:
        raise NotFound(str(e)) from None
    return Response(text, media_type="application/toml",
                    headers={"Content-Disposition":
                             f'attachment; filename="study{study_id}_best_{n}.toml"'})


@router.post("/{study_id}/cancel", summary="Cancel a queued or running study (and its jobs)")
def cancel(study_id: IdPath, s: SessionDep) -> dict:
    st = cancel_study(s, get_or_404(s, Study, study_id, "study"))
    s.commit()
    return study_dict(st)
