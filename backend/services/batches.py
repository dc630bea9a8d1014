"""Queueing: one ``POST /api/jobs`` → a batch of jobs, one per event × powertrain.

All ids are checked and the setups marked used in one transaction; the caller enqueues
the job ids only after that transaction has committed (``backend.dispatch.enqueue``).
"""

from __future__ import annotations

import logging
from collections import Counter
from typing import Any, Literal

from pydantic import BaseModel, ConfigDict, Field
from sqlalchemy import select
from sqlalchemy.orm import Session, selectinload

from backend.models import Batch, Event, EventChannel, Job, Result, Setup
from backend.services.pipeline import DRIVE_CHANNELS, JobOptions
from backend.settings import Settings
from backend.validation import BodyId
from vmast.errors import ConfigError, InputError

__all__ = ["JobRequest", "create_batch", "enqueue", "cancel_job", "JobStateError"]

log = logging.getLogger(__name__)


class JobStateError(InputError):
    """An operation that the job's state does not allow (e.g. cancelling a finished job)."""


class JobRequest(BaseModel):
    """Body of ``POST /api/jobs``."""

    model_config = ConfigDict(extra="forbid")
    kind: Literal["full", "drivefile", "shake"] = "full"
    event_ids: list[BodyId] = Field(default_factory=list,
                                 description="Events (for shake: events holding A_x…C_z [mm])")
    vehicle_id: BodyId | None = Field(None, description="Vehicle setup (drivefile, full)")
    powertrain_ids: list[BodyId] = Field(default_factory=list,
                                      description="Powertrain designs (shake, full)")
    params_id: BodyId | None = Field(None, description="Drive-file parameters; default preset")
    drive_job_ids: list[BodyId] = Field(
        default_factory=list,
        description="shake only: succeeded drivefile/full jobs whose drive files are shaken")
    options: JobOptions = Field(default_factory=lambda: JobOptions.model_validate({}))


def _setup(s: Session, sid: int | None, kind: str, field: str) -> Setup | None:
    if sid is None:
        return None
    row = s.get(Setup, sid)
    if row is None:
        raise InputError(f"{field} = {sid}: no such {kind} setup")
    if row.kind != kind:
        raise InputError(f"{field} = {sid}: setup {sid} is a {row.kind}, not a {kind}")
    return row


def _check_measured(s: Session, ev: Event, opts: JobOptions) -> None:
    if not opts.measured_loads:
        return
    names = set(s.scalars(select(EventChannel.name).where(EventChannel.event_id == ev.id)))
    for sim, test in opts.measured_loads.items():
        if not sim.startswith("F_"):
            raise ConfigError(f"options.measured_loads: {sim!r} is not a mount-force channel "
                              "(F_<mount>_<axis>)")
        if test not in names:
            raise ConfigError(f"options.measured_loads.{sim} = {test!r}: event {ev.id} "
                              f"({ev.name!r}) has no such channel")


def _check_size(req: JobRequest, max_jobs: int | None) -> None:
    """Duplicate ids are refused (they would queue identical jobs); so is a batch of more
    than ``max_jobs`` jobs (``VMAST_MAX_BATCH_JOBS``)."""
    for field in ("event_ids", "powertrain_ids", "drive_job_ids"):
        dup = sorted(i for i, n in Counter(getattr(req, field)).items() if n > 1)
        if dup:
            raise InputError(f"{field}: id(s) {', '.join(map(str, dup[:20]))} given more than "
                             "once; each would queue an identical job")
    if max_jobs is None:
        return
    n_ev = len(req.event_ids) or len(req.drive_job_ids)
    n = n_ev if req.kind == "drivefile" else n_ev * max(1, len(req.powertrain_ids))
    if n > max_jobs:
        raise InputError(f"event_ids × powertrain_ids: {n} jobs in one batch; at most "
                         f"{max_jobs} (VMAST_MAX_BATCH_JOBS)")


def create_batch(s: Session, req: JobRequest, *, max_jobs: int | None = None) -> Batch:
    """Check the request and add a batch with its jobs (flushed, not committed)."""
    from vmast.config import check_compatible, load_powertrain, load_vehicle

    _check_size(req, max_jobs)
    kind = req.kind
    events: list[Event] = []
    # every event with its channels in one query per 500 ids (the checks below read the
    # channels of each: two queries per event before)
    found: dict[int, Event] = {}
    wanted = list(dict.fromkeys(req.event_ids))
    for i in range(0, len(wanted), 500):
        found.update((ev.id, ev) for ev in s.scalars(
            select(Event).where(Event.id.in_(wanted[i:i + 500]))
            .options(selectinload(Event.channels))))
    for eid in req.event_ids:
        ev = found.get(eid)
        if ev is None:
            raise InputError(f"event_ids: event {eid} does not exist")
        events.append(ev)
    vehicle = _setup(s, req.vehicle_id, "vehicle", "vehicle_id")
    params = _setup(s, req.params_id, "params", "params_id")
    pts: list[Setup] = []
    for pid in req.powertrain_ids:
        row = _setup(s, pid, "powertrain", "powertrain_ids")
        assert row is not None
        pts.append(row)
    sources: list[Job] = []
    for jid in req.drive_job_ids:
        src = s.get(Job, jid)
        if src is None:
            raise InputError(f"drive_job_ids: job {jid} does not exist")
        has_drive = s.scalar(select(Result.id).where(Result.job_id == jid,
                                                     Result.group == "drive"))
        if src.status != "succeeded" or has_drive is None:
            raise InputError(f"drive_job_ids: job {jid} has no drive file (status "
                             f"{src.status})")
        sources.append(src)

    if kind in ("drivefile", "full"):
        if not events:
            raise InputError(f"a {kind} job needs event_ids")
        if vehicle is None:
            raise InputError(f"a {kind} job needs vehicle_id")
        if req.drive_job_ids:
            raise InputError("drive_job_ids is only for shake jobs")
    if kind in ("shake", "full") and not pts:
        raise InputError(f"a {kind} job needs powertrain_ids")
    if kind == "shake":
        if bool(events) == bool(sources):
            raise InputError("a shake job needs either event_ids (events holding a drive file "
                             "A_x … C_z [mm]) or drive_job_ids, not both")
        bad = []
        for ev in events:
            names = set(s.scalars(select(EventChannel.name)
                                  .where(EventChannel.event_id == ev.id)))
            missing = [c for c in DRIVE_CHANNELS if c not in names]
            if missing:
                bad.append(f"event {ev.id} ({ev.name!r}) is not a drive file: channels "
                           f"{', '.join(missing)} are missing")
        if bad:
            raise InputError(f"event_ids: {len(bad)} of {len(events)} event(s) cannot be "
                             f"shaken: " + "; ".join(bad))
    if kind == "drivefile" and pts:
        raise InputError("powertrain_ids is not used by a drivefile job")

    vcfg = load_vehicle(f"vehicle {vehicle.id}", text=vehicle.toml) if vehicle else None
    if vcfg is not None and vehicle is not None:
        from backend.services.event_checks import runnable_problems, vehicle_label

        bad = runnable_problems(s, events, vehicle)
        if bad:
            raise InputError(f"{len(bad)} of {len(events)} event(s) cannot make a drive file "
                             f"with {vehicle_label(vehicle)}: " + "; ".join(bad))
        for pt in pts:
            check_compatible(vcfg, load_powertrain(f"powertrain {pt.id}", text=pt.toml),
                             vehicle_name=f"vehicle {vehicle.id} ({vehicle.name})",
                             powertrain_name=f"powertrain {pt.id} ({pt.name})")
    for ev in events:
        _check_measured(s, ev, req.options)
    if req.options.measured_loads and not events:
        for src in sources:
            if src.event_id is None:
                raise InputError(f"options.measured_loads: job {src.id} has no event")

    opts: dict[str, Any] = req.options.model_dump()
    batch = Batch(kind=kind, options=opts)
    s.add(batch)
    combos: list[tuple[Event | None, Setup | None, Job | None]] = []
    if kind == "drivefile":
        combos = [(ev, None, None) for ev in events]
    elif sources:
        combos = [(None, p, src) for src in sources for p in pts]
    else:
        combos = [(e, p, None) for e in events for p in pts]
    for ev_row, pt_row, src in combos:
        event_id = ev_row.id if ev_row else (src.event_id if src else None)
        batch.jobs.append(Job(
            kind=kind, event_id=event_id, options=opts,
            vehicle_id=vehicle.id if vehicle else (src.vehicle_id if src else None),
            powertrain_id=pt_row.id if pt_row else None, params_id=params.id if params else None,
            source_job_id=src.id if src else None, status="queued", message="queued"))
    for used in [vehicle, params, *pts]:
        if used is not None:
            used.used = True
    s.flush()
    return batch


def enqueue(settings: Settings, job_ids: list[int]) -> str:
    """Hand committed job ids to the broker; the jobs stay queued when that is not possible."""
    if not job_ids:
        return "nothing to enqueue"
    try:
        from backend import dispatch
    except ImportError:
        log.warning("backend.dispatch is not available: jobs %s stay queued", job_ids)
        return "no dispatcher: jobs stay queued"
    try:
        sent = dispatch.enqueue(settings, job_ids)
    except Exception as e:  # broker down: the jobs stay queued in the table (the truth)
        log.exception("enqueue of jobs %s failed", job_ids)
        return f"enqueue failed ({type(e).__name__}: {e}); jobs stay queued"
    if sent is not None and len(list(sent)) < len(job_ids):
        return "some jobs could not be published; they stay queued for the reaper"
    return "enqueued"


def cancel_job(s: Session, job: Job) -> Job:
    """Cancel a queued or running job (a running worker stops at its next heartbeat).

    A conditional UPDATE, so a job that a worker finishes at the same moment is either
    cancelled or reported as finished, never both.
    """
    from sqlalchemy import update

    from backend.db import rows_changed
    from backend.models import utcnow

    res = s.execute(update(Job).where(Job.id == job.id, Job.status.in_(("queued", "running")))
                    .values(status="cancelled", message="cancelled", finished_at=utcnow())
                    .execution_options(synchronize_session=False))
    s.refresh(job)
    if rows_changed(res) != 1:
        raise JobStateError(f"job {job.id} is already {job.status}; only queued or running "
                            "jobs can be cancelled")
    return job
