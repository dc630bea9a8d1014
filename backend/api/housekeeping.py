"""Deletion, disk use and storage status: ``DELETE /api/jobs/{id}``, ``DELETE
/api/batches/{id}``, ``GET …/usage`` for jobs, batches and events, ``GET /api/storage``.

Deleting an event is ``DELETE /api/events/{id}[?with_jobs=true]`` (in the events router).
Errors: 409 when a queued or running job needs what is to be deleted, 409 for a result
that fails its integrity check (the job is then ``corrupt``), 507 when the disk is full.
"""

from __future__ import annotations

from typing import Any

from fastapi import APIRouter, FastAPI, Request
from fastapi.responses import JSONResponse
from sqlalchemy import func, select
from sqlalchemy.exc import OperationalError

from backend.api.deps import SessionDep, SettingsDep, get_or_404
from backend.models import Batch, Event, Job
from backend.services.housekeeping import (
    STORED_FOLDERS,
    InUse,
    delete_batch,
    delete_jobs,
    remove_unreferenced_keys,
    usage,
)
from backend.store import CorruptData, StorageFull, disk_status, get_store
from backend.validation import IdPath

router = APIRouter(prefix="/api", tags=["housekeeping"])


def _done(settings, s, out: dict[str, Any]) -> dict[str, Any]:
    s.commit()
    removed = remove_unreferenced_keys(settings, s, out.pop("keys", []))
    return {**out, "files_removed": len(removed)}


@router.get("/jobs/{job_id}/usage", summary="Disk use of a job's stored results")
def job_usage(job_id: IdPath, settings: SettingsDep, s: SessionDep) -> dict:
    get_or_404(s, Job, job_id, "job")
    return {"job_id": job_id, **usage(settings, s, job_ids=[job_id])}


@router.delete("/jobs/{job_id}", summary="Delete a finished job and its results")
def remove_job(job_id: IdPath, settings: SettingsDep, s: SessionDep) -> dict:
    get_or_404(s, Job, job_id, "job")
    return _done(settings, s, delete_jobs(settings, s, [job_id], what=f"job {job_id}"))


@router.get("/batches/{batch_id}/usage", summary="Disk use of a batch's jobs")
def batch_usage(batch_id: IdPath, settings: SettingsDep, s: SessionDep) -> dict:
    get_or_404(s, Batch, batch_id, "batch")
    ids = list(s.scalars(select(Job.id).where(Job.batch_id == batch_id)))
    return {"batch_id": batch_id, **usage(settings, s, job_ids=ids)}


@router.delete("/batches/{batch_id}", summary="Delete a batch: all its jobs and their results")
def remove_batch(batch_id: IdPath, settings: SettingsDep, s: SessionDep) -> dict:
    return _done(settings, s, delete_batch(settings, s, get_or_404(s, Batch, batch_id, "batch")))


@router.get("/events/{event_id}/usage", summary="Disk use of an event and of the jobs made "
            "from it (what DELETE …?with_jobs=true removes)")
def event_usage(event_id: IdPath, settings: SettingsDep, s: SessionDep) -> dict:
    ev = get_or_404(s, Event, event_id, "event")
    rows = s.execute(select(Job.id, Job.status).where(Job.event_id == event_id)
                     .order_by(Job.id)).all()
    u = usage(settings, s, job_ids=[r[0] for r in rows], event=ev)
    return {"event_id": event_id, **u,
            "active_jobs": [r[0] for r in rows if r[1] in ("queued", "running")]}


@router.get("/storage", summary="Where results are stored, free space, totals, retention")
def storage(settings: SettingsDep, s: SessionDep) -> dict:
    store = get_store(settings)
    total = {name: [0, 0, 0] for name in STORED_FOLDERS}
    for name, prefix in STORED_FOLDERS.items():
        for obj in store.list(prefix):
            t = total[name]
            t[0] += 1
            t[1] += obj.size
            t[2] += obj.disk_size
    return {"storage": store.describe(), "kind": store.kind, **disk_status(settings),
            "min_free_mb": settings.min_free_mb,
            "retention_days": settings.retention_days, "retention_mode": settings.retention_mode,
            "jobs": s.scalar(select(func.count()).select_from(Job)) or 0,
            "events": s.scalar(select(func.count()).select_from(Event)) or 0,
            **{folder: {"files": v[0], "bytes": v[1], "disk_bytes": v[2]}
               for folder, v in total.items()}}


def install(app: FastAPI) -> None:
    """Add the router and the 409 / 507 error mappings to ``app``."""
    app.include_router(router)

    @app.exception_handler(InUse)
    async def in_use(request: Request, exc: InUse) -> JSONResponse:
        return JSONResponse({"detail": str(exc)}, status_code=409)

    @app.exception_handler(CorruptData)
    async def corrupt(request: Request, exc: CorruptData) -> JSONResponse:
        return JSONResponse({"detail": str(exc)}, status_code=409)

    @app.exception_handler(OperationalError)
    async def db_busy(request: Request, exc: OperationalError) -> JSONResponse:
        # SQLite: "database is locked"; PostgreSQL: lock_timeout (SQLSTATE 55P03)
        text = str(exc.orig or exc).lower()
        if "locked" not in text and "lock timeout" not in text \
                and getattr(exc.orig, "sqlstate", None) != "55P03":
            raise exc
        return JSONResponse({"detail": "the database is busy: another writer holds its lock; "
                                       "retry in a moment"}, status_code=503,
                            headers={"Retry-After": "2"})

    @app.exception_handler(StorageFull)
    async def full(request: Request, exc: StorageFull) -> JSONResponse:
        return JSONResponse({"detail": str(exc.strerror or exc)}, status_code=507)
