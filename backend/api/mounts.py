"""Bushing tests and mount fits: upload test data, fit it as a job, put the fit into a design."""

from __future__ import annotations

from typing import Any

from fastapi import APIRouter, Request
from sqlalchemy import select

from backend.api.deps import SessionDep, SettingsDep, get_or_404
from backend.models import Job, MountTest
from backend.services.batches import enqueue
from backend.services.events import UploadedFile
from backend.services.mount_fits import (
    FitRequest,
    InsertRequest,
    fit_of_job,
    ingest_mount_test,
    insert_fitted_mount,
    mount_test_dict,
    queue_mount_fit,
)
from backend.services.results import job_dict
from backend.services.setups import setup_dict
from backend.validation import IdPath, StrictJSONRoute, check_text
from vmast.errors import InputError

router = APIRouter(prefix="/api", tags=["mounts"], route_class=StrictJSONRoute)


@router.post("/mount-tests", status_code=201,
             summary="Upload bushing test data (multipart field 'files')",
             openapi_extra={"requestBody": {"content": {"multipart/form-data": {"schema": {
                 "type": "object", "required": ["files"], "properties": {
                     "files": {"type": "array", "items": {"type": "string", "format": "binary"}},
                     "name": {"type": "string"}}}}}, "required": True}})
async def upload_mount_test(request: Request, settings: SettingsDep, s: SessionDep) -> dict:
    """One test table (``frequency_hz, amplitude_mm, stiffness_n_per_mm, loss_angle_deg[,
    preload_n]``) or sine-test time histories (``time_s, displacement_mm, force_n``, one file
    per test point). Every file is checked before anything is stored; bad data gives 422
    naming the file, row and column."""
    ctype = request.headers.get("content-type", "")
    if not ctype.startswith("multipart/form-data"):
        raise InputError(f"Content-Type {ctype or '(none)'!r}: send multipart/form-data with "
                         "the field 'files'")
    form = await request.form(max_files=500, max_fields=20)
    try:
        files = []
        for item in form.getlist("files"):
            if isinstance(item, str):
                raise InputError("field 'files' must carry files, not text")
            files.append(UploadedFile(item.filename or "", await item.read()))
        name = form.get("name")
        if name is not None and not isinstance(name, str):
            raise InputError("field 'name' must be text")
        check_text(name, "name")
    finally:
        await form.close()
    row = ingest_mount_test(settings, s, files, name=name)
    s.commit()
    return mount_test_dict(row, with_rows=True)


@router.get("/mount-tests", summary="List bushing tests")
def list_mount_tests(s: SessionDep) -> list[dict]:
    return [mount_test_dict(r) for r in s.scalars(select(MountTest).order_by(MountTest.id))]


@router.get("/mount-tests/{test_id}", summary="One bushing test with its rows")
def get_mount_test(test_id: IdPath, s: SessionDep) -> dict:
    return mount_test_dict(get_or_404(s, MountTest, test_id, "mount test"), with_rows=True)


@router.post("/mount-tests/{test_id}/fits", status_code=202,
             summary="Fit a mount-axis model to a bushing test (a mount_fit job)")
def fit_mount_test(test_id: IdPath, req: FitRequest, settings: SettingsDep,
                   s: SessionDep) -> dict[str, Any]:
    check_text(req.mount, "mount")
    job = queue_mount_fit(s, get_or_404(s, MountTest, test_id, "mount test"), req)
    s.commit()  # publish only after the transaction commits
    return {"dispatch": enqueue(settings, [job.id]), "job": job_dict(job)}


@router.get("/mount-fits", summary="List mount-fit jobs")
def list_mount_fits(s: SessionDep) -> list[dict]:
    rows = s.scalars(select(Job).where(Job.kind == "mount_fit").order_by(Job.id))
    return [job_dict(j) for j in rows]


@router.get("/mount-fits/{job_id}", summary="Fit report, plot figure and fitted tables")
def get_mount_fit(job_id: IdPath, settings: SettingsDep, s: SessionDep) -> dict:
    return fit_of_job(settings, s, get_or_404(s, Job, job_id, "job"))


@router.post("/mount-fits/{job_id}/insert", status_code=201,
             summary="Put the fitted model into a powertrain (new version or new design)")
def insert_mount_fit(job_id: IdPath, req: InsertRequest, settings: SettingsDep,
                     s: SessionDep) -> dict:
    check_text(req.mount, "mount")
    check_text(req.name, "name")
    row = insert_fitted_mount(settings, s, get_or_404(s, Job, job_id, "job"), req)
    changes = getattr(row, "changes", [])
    s.commit()
    return {**setup_dict(row), "changes": changes}
