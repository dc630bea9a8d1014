"""Jobs: queue a batch, follow it, read and download results, cancel; compare designs."""

from __future__ import annotations

from typing import Annotated, Literal

from fastapi import APIRouter, Query, Response
from fastapi.encoders import jsonable_encoder
from fastapi.responses import JSONResponse, StreamingResponse
from sqlalchemy import select

from backend.api.channel_binary import MEDIA_TYPE as BINARY_MEDIA_TYPE
from backend.api.channel_binary import binary_channels
from backend.api.channel_reads import check_read_size, stream_json
from backend.api.deps import NotFound, SessionDep, SettingsDep, get_or_404
from backend.api.events import MAX_POINTS_LIMIT
from backend.models import Batch, Job
from backend.services.batches import JobRequest, cancel_job, create_batch, enqueue
from backend.services.pipeline import FatigueOptions
from backend.services.results import (
    compare,
    download,
    job_dict,
    job_result,
    preload_inputs,
    preload_results,
    result_row,
)
from backend.storage import jsonable
from backend.validation import IdPath, IdQuery, StrictJSONRoute, check_id
from vmast.errors import InputError

router = APIRouter(prefix="/api", tags=["jobs"], route_class=StrictJSONRoute)


@router.post("/jobs", status_code=202, summary="Queue a batch: one job per event × powertrain")
def queue_jobs(req: JobRequest, settings: SettingsDep, s: SessionDep) -> dict:
    batch = create_batch(s, req, max_jobs=settings.max_batch_jobs)
    s.commit()  # publish only after the transaction commits
    ids = [j.id for j in batch.jobs]
    dispatch = enqueue(settings, ids)
    names = preload_inputs(s, batch.jobs)
    return {"batch_id": batch.id, "dispatch": dispatch,
            "jobs": [job_dict(j, names) for j in batch.jobs]}


@router.get("/jobs", summary="List jobs (of one batch)")
def list_jobs(s: SessionDep, batch_id: IdQuery | None = None,
              status: Annotated[str | None, Query()] = None,
              limit: Annotated[int, Query(ge=1, le=10_000)] = 1000) -> list[dict]:
    q = select(Job).order_by(Job.id.desc()).limit(limit)
    if batch_id is not None:
        get_or_404(s, Batch, batch_id, "batch")
        q = q.where(Job.batch_id == batch_id)
    if status is not None:
        q = q.where(Job.status == status)
    jobs = list(reversed(s.scalars(q).all()))
    names = preload_inputs(s, jobs)
    results = preload_results(s, jobs)
    return [job_dict(j, names, results[j.id]) for j in jobs]


@router.get("/jobs/{job_id}", summary="Status, progress, error and timings of a job "
            "(?include=result: with its result, once it succeeded)")
def get_job(job_id: IdPath, settings: SettingsDep, s: SessionDep,
            include: Annotated[Literal["result"] | None, Query(
                description="result: add the job's result (as GET /api/jobs/{id}/result) "
                            "when the job has succeeded, in the same answer")] = None
            ) -> JSONResponse:
    job = get_or_404(s, Job, job_id, "job")
    d = jsonable_encoder(job_dict(job))     # (its datetimes)
    if include == "result" and job.status == "succeeded":
        # the results page's first two reads in one round trip; the result is plain JSON
        # data already (as its own endpoint sends it): not walked by jsonable_encoder, which
        # took three quarters of this request's time on a full job's result
        d["result"] = job_result(settings, s, job)
    # encoded here, in the thread pool (as the result's own endpoint)
    return JSONResponse(d)


@router.get("/jobs/{job_id}/result", summary="Drive-file report, shaking summary, modes, "
            "fatigue table")
def get_result(job_id: IdPath, settings: SettingsDep, s: SessionDep) -> JSONResponse:
    # encoded here, in the thread pool (a summary with rainflow matrices is megabytes),
    # not by the response pass on the event loop
    return JSONResponse(job_result(settings, s, get_or_404(s, Job, job_id, "job")))


@router.get("/jobs/{job_id}/channels/{group}/{channel:path}",
            summary="Samples of a result channel", response_class=StreamingResponse,
            responses={200: {"content": {"application/json": {}}}})
@router.get("/jobs/{job_id}/channel", summary="Samples of a result channel (?group=&channel=)",
            response_class=StreamingResponse,
            responses={200: {"content": {"application/json": {}}}})
def job_channel(job_id: IdPath, group: str, channel: str, settings: SettingsDep, s: SessionDep,
                max_points: Annotated[int | None, Query(ge=2, le=MAX_POINTS_LIMIT)] = None,
                t_start: Annotated[float | None, Query(description="window start [s]",
                                                       allow_inf_nan=False)] = None,
                t_end: Annotated[float | None, Query(description="window end [s]",
                                                     allow_inf_nan=False)] = None
                ) -> StreamingResponse:
    job = get_or_404(s, Job, job_id, "job")
    row, names = _group_row(s, job, group)
    if channel not in names:
        raise NotFound(f"job {job_id} group {group!r} has no channel {channel!r} (have: "
                       f"{', '.join(names)})")
    _check_size(row, job_id, group, channel, max_points, t_start, t_end, settings)
    return stream_json(_channel_payload(settings, s, job, group, row, names.index(channel),
                                        max_points=max_points, t_start=t_start, t_end=t_end))


@router.get("/jobs/{job_id}/channels/{group}", summary="Several channels of a result group "
            "in one answer (a plot's traces)",
            responses={200: {"content": {"application/json": {}, BINARY_MEDIA_TYPE: {}}}})
def job_channels(job_id: IdPath, group: str, settings: SettingsDep, s: SessionDep,
                 names: Annotated[str | None, Query(description="comma-separated channel "
                                                    "names (default: all)")] = None,
                 max_points: Annotated[int | None, Query(ge=2, le=MAX_POINTS_LIMIT)] = None,
                 t_start: Annotated[float | None, Query(description="window start [s]",
                                                        allow_inf_nan=False)] = None,
                 t_end: Annotated[float | None, Query(description="window end [s]",
                                                      allow_inf_nan=False)] = None,
                 format: Annotated[Literal["json", "binary"], Query(
                     description="binary: the same numbers as float64 arrays behind a JSON "
                                 "header (backend/api/channel_binary.py; the results page's "
                                 "plot reads)")] = "json"
                 ) -> Response:
    job = get_or_404(s, Job, job_id, "job")
    row, have = _group_row(s, job, group)
    wanted = [n for n in (names.split(",") if names else have) if n]
    missing = [n for n in wanted if n not in have]
    if missing:
        raise NotFound(f"job {job_id} group {group!r} has no channel(s) "
                       f"{', '.join(map(repr, missing))} (have: {', '.join(have)})")
    for n in wanted:
        _check_size(row, job_id, group, n, max_points, t_start, t_end, settings)
    binary = format == "binary"
    channels = [_channel_payload(settings, s, job, group, row, have.index(n),
                                 max_points=max_points, t_start=t_start, t_end=t_end,
                                 as_arrays=binary) for n in wanted]
    # (both encoded here, in the thread pool)
    if binary:
        return binary_channels({"job_id": job_id, "group": group}, channels)
    body = {"job_id": job_id, "group": group, "channels": channels}
    try:
        return JSONResponse(body)
    except ValueError:   # NaN / ±inf samples: null, as the one-channel read writes them
        return JSONResponse(jsonable(body))


def _check_size(row, job_id: int, group: str, channel: str, max_points, t_start, t_end,
                settings) -> None:
    check_read_size(n_samples=int(row.meta.get("n") or 0), t0=float(row.meta.get("t0", 0.0)),
                    dt=float(row.meta["dt"]), t_start=t_start, t_end=t_end,
                    max_points=max_points, limit=settings.max_channel_samples,
                    what=f"job {job_id} {group} channel {channel!r}")


def _group_row(s, job: Job, group: str):
    if group == "summary":
        raise NotFound("'summary' is not a channel group: see /api/jobs/{id}/result")
    try:
        row = result_row(s, job, group)
    except LookupError as e:
        raise NotFound(str(e)) from None
    return row, [c["name"] for c in row.meta["channels"]]


def _channel_payload(settings, s, job: Job, group: str, row, idx: int, **window) -> dict:
    """One channel's plot samples, read through its pyramid (backend.services.stored)."""
    from backend.services.stored import channel_envelope

    dt, t0 = float(row.meta["dt"]), float(row.meta.get("t0", 0.0))
    return {"job_id": job.id, "group": group, "name": row.meta["channels"][idx]["name"],
            "units": row.meta["channels"][idx].get("units", ""), "dt": dt, "t0": t0,
            "samples": int(row.meta.get("n") or 0),
            **channel_envelope(settings, s, row, idx, **window)}


@router.get("/jobs/{job_id}/download", summary="A result group as RPC III, MAT, CSV or "
            "DAC (zip)", response_class=Response,
            responses={200: {"content": {"application/octet-stream": {}}}})
def download_job(job_id: IdPath, settings: SettingsDep, s: SessionDep,
                 what: Literal["drive", "loads", "motion"] = "drive",
                 format: Literal["rsp", "mat", "csv", "dac"] = "rsp") -> Response:
    job = get_or_404(s, Job, job_id, "job")
    try:
        data, media, filename = download(settings, s, job, what, format)
    except LookupError as e:
        raise NotFound(str(e)) from None
    return Response(data, media_type=media,
                    headers={"Content-Disposition": f'attachment; filename="{filename}"'})


@router.post("/jobs/{job_id}/cancel", summary="Cancel a queued or running job")
def cancel(job_id: IdPath, s: SessionDep) -> dict:
    job = cancel_job(s, get_or_404(s, Job, job_id, "job"))
    s.commit()
    return job_dict(job)


def _ids(raw: list[str], what: str = "job_ids") -> list[int]:
    out = []
    for part in ",".join(raw).split(","):
        part = part.strip()
        if not part:
            continue
        if not part.isdigit():
            raise InputError(f"{what}: {part!r} is not a {what.removesuffix('s').replace('_', ' ')}")
        out.append(check_id(int(part), what))
    if not out:
        raise InputError(f"{what}: give at least one id, e.g. ?{what}=1,2")
    return out


@router.get("/compare", summary="Compare designs: per job (job_ids only), or paired by event "
            "with a duty-cycle schedule (batch_id / schedule_id / baseline_design)")
def compare_jobs(settings: SettingsDep, s: SessionDep,
                 job_ids: Annotated[list[str] | None, Query(
                     description="comma-separated job ids")] = None,
                 batch_id: Annotated[list[str] | None, Query(
                     description="comma-separated batch ids (paired comparison)")] = None,
                 schedule_id: Annotated[IdQuery | None, Query(
                     description="duty-cycle schedule (paired comparison); default: each "
                                 "event once")] = None,
                 baseline_design: Annotated[IdQuery | None, Query(
                     description="powertrain id of the baseline design (paired comparison); "
                                 "default: the first job's")] = None,
                 paired: Annotated[bool, Query(
                     description="the paired comparison also for job_ids alone")] = False,
                 k: float | None = Query(None, gt=0, allow_inf_nan=False),
                 ref: float | None = Query(None, gt=0, allow_inf_nan=False),
                 measure: Literal["range", "amplitude"] | None = None,
                 residue: Literal["half", "repeat"] | None = None,
                 gate: float | None = Query(None, ge=0, allow_inf_nan=False)) -> JSONResponse:
    from backend.services.compare import paired_compare

    ids = _ids(job_ids, "job_ids") if job_ids else []
    batches = _ids(batch_id, "batch_id") if batch_id else []
    if not ids and not batches:
        raise InputError("give job_ids (e.g. ?job_ids=1,2) or batch_id")
    overrides = {key: v for key, v in (("k", k), ("ref", ref), ("measure", measure),
                                        ("residue", residue), ("gate", gate)) if v is not None}
    fo = None
    if overrides:
        first = (get_or_404(s, Job, ids[0], "job") if ids else
                 s.scalar(select(Job).where(Job.batch_id == batches[0]).order_by(Job.id)))
        base = dict(((first.options if first else None) or {}).get("fatigue") or {})
        fo = FatigueOptions.model_validate({**base, **overrides})
    try:
        if paired or batches or schedule_id is not None or baseline_design is not None:
            return JSONResponse(paired_compare(settings, s, job_ids=ids, batch_ids=batches,
                                               schedule_id=schedule_id,
                                               baseline_design=baseline_design, fatigue=fo))
        return JSONResponse(compare(settings, s, ids, fo))  # encoded in the thread pool
    except LookupError as e:
        raise NotFound(str(e)) from None
