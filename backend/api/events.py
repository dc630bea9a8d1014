"""Events: upload (many DAC files or one RPC III file), list, channel data, delete."""

from __future__ import annotations

from typing import Annotated, Any

from fastapi import APIRouter, Query, Request
from fastapi.responses import StreamingResponse
from sqlalchemy import select
from sqlalchemy.orm import selectinload

from backend.api.channel_reads import check_read_size, stream_json
from backend.api.deps import NotFound, SessionDep, SettingsDep, get_or_404
from backend.models import Event, as_utc
from backend.services.event_checks import event_statuses
from backend.services.events import (
    UploadedFile,
    ingest_event,
    remove_unreferenced,
)
from backend.services.uploads import file_buffer, release
from backend.validation import IdPath, check_text
from vmast.errors import InputError

router = APIRouter(prefix="/api/events", tags=["events"])

MAX_POINTS_LIMIT = 2_000_000


def event_dict(ev: Event, status: dict[str, Any] | None = None) -> dict[str, Any]:
    """An event as the API shows it; ``status`` from ``backend.services.event_checks``."""
    return {**(status or {}),
        "id": ev.id, "name": ev.name, "kind": ev.kind, "duration_s": ev.duration_s,
        "rate_hz": ev.rate_hz, "samples": ev.n_samples, "created_at": as_utc(ev.created_at),
        "channels": [{"id": c.id, "name": c.name, "title": c.title, "units": c.units,
                      "samples": c.samples, "rate": c.rate_hz, "source": c.source}
                     for c in ev.channels],
    }


@router.post("", status_code=201, summary="Upload an event (multipart field 'files'): DAC "
             "files of one event, or one RPC III / MAT / CSV file",
             openapi_extra={"requestBody": {"content": {"multipart/form-data": {"schema": {
                 "type": "object", "required": ["files"], "properties": {
                     "files": {"type": "array", "items": {"type": "string", "format": "binary"}},
                     "name": {"type": "string"}}}}}, "required": True}})
async def upload_event(request: Request, settings: SettingsDep, s: SessionDep) -> dict:
    """Many DAC files (one per channel of one event), or one RPC III, MAT or CSV file,
    and an optional ``name``.

    Every file is parsed before anything is stored; a bad file gives 422 naming it.
    """
    from backend.store import ensure_space

    ensure_space(settings, int(request.headers.get("content-length") or 0), what="the upload")
    ctype = request.headers.get("content-type", "")
    if not ctype.startswith("multipart/form-data"):
        raise InputError(f"Content-Type {ctype or '(none)'!r}: send multipart/form-data with "
                         "the field 'files'")
    form = await request.form(max_files=10_000, max_fields=100)
    buffers: list = []
    try:
        files = []
        for item in form.getlist("files"):
            if isinstance(item, str):
                raise InputError("field 'files' must carry files, not text")
            # the spooled upload itself (an mmap of its temporary file), not a bytes copy
            buffers.append(file_buffer(item.file))
            files.append(UploadedFile(item.filename or "", buffers[-1]))
        name = form.get("name")
        if name is not None and not isinstance(name, str):
            raise InputError("field 'name' must be text")
        check_text(name, "name")
        unknown = sorted(set(form.keys()) - {"files", "name"})
        if unknown:
            raise InputError(f"unknown form field(s): {', '.join(unknown)} (use 'files', 'name')")
        from starlette.concurrency import run_in_threadpool

        def store() -> dict:
            ev = ingest_event(settings, s, files, name=name)
            s.commit()
            return event_dict(ev, event_statuses(s, [ev])[ev.id])

        return await run_in_threadpool(store)
    finally:
        files = []
        release(buffers)
        await form.close()


@router.get("", summary="List events")
def list_events(s: SessionDep) -> list[dict]:
    q = select(Event).order_by(Event.id).options(selectinload(Event.channels))
    events = list(s.scalars(q))
    statuses = event_statuses(s, events)
    return [event_dict(e, statuses[e.id]) for e in events]


@router.get("/{event_id}", summary="One event with its channels")
def get_event(event_id: IdPath, s: SessionDep) -> dict:
    ev = get_or_404(s, Event, event_id, "event")
    return event_dict(ev, event_statuses(s, [ev])[ev.id])


@router.get("/{event_id}/channels/{channel:path}", summary="Samples of one channel",
            response_class=StreamingResponse, responses={200: {"content": {
                "application/json": {}}}})
@router.get("/{event_id}/channel", summary="Samples of one channel (name as ?channel=)",
            response_class=StreamingResponse, responses={200: {"content": {
                "application/json": {}}}})
def event_channel(event_id: IdPath, channel: str, settings: SettingsDep, s: SessionDep,
                  max_points: Annotated[int | None, Query(ge=2, le=MAX_POINTS_LIMIT)] = None,
                  t_start: Annotated[float | None, Query(description="window start [s]",
                                                         allow_inf_nan=False)] = None,
                  t_end: Annotated[float | None, Query(description="window end [s]",
                                                       allow_inf_nan=False)] = None
                  ) -> StreamingResponse:
    """All samples, or a min/max envelope of at most ``max_points`` (``t`` [s], ``y``).

    ``channel`` is the channel name (id) as listed, URL-encoded in the path (``/`` as
    ``%2F``; any name), or as the query ``?channel=`` (for names such as ``..`` that a
    browser's URL rules would rewrite in a path); the numeric row id also works.
    """
    ev = get_or_404(s, Event, event_id, "event")
    idx = next((i for i, c in enumerate(ev.channels) if c.name == channel), None)
    if idx is None and channel.isdigit():
        idx = next((i for i, c in enumerate(ev.channels) if c.id == int(channel)), None)
    if idx is None:
        raise NotFound(f"event {event_id} has no channel {channel!r} (have: "
                       f"{', '.join(c.name for c in ev.channels)})")
    c = ev.channels[idx]
    check_read_size(n_samples=c.samples, t0=c.t0, dt=c.dt, t_start=t_start, t_end=t_end,
                    max_points=max_points, limit=settings.max_channel_samples,
                    what=f"event {event_id} channel {c.name!r}")
    from backend.services.stored import event_channel_envelope

    return stream_json({"event_id": ev.id, "name": c.name, "title": c.title, "units": c.units,
                        "dt": c.dt, "t0": c.t0, "samples": c.samples,
                        **event_channel_envelope(settings, ev, idx, max_points=max_points,
                                                 t_start=t_start, t_end=t_end)})


@router.delete("/{event_id}", status_code=204, summary="Delete an event (with_jobs: and every "
               "job made from it)")
def remove_event(event_id: IdPath, settings: SettingsDep, s: SessionDep,
                 with_jobs: bool = False) -> None:
    from backend.services.housekeeping import delete_event_with_jobs

    out = delete_event_with_jobs(settings, s, get_or_404(s, Event, event_id, "event"),
                                 with_jobs=with_jobs)
    s.commit()
    remove_unreferenced(settings, s, out["keys"])
