"""Job execution: ``run_job`` claims one job from the job table and runs it, idempotently.

The job table is the truth. ``run_job`` may be called any number of times for the same id
(redelivered tasks, the reaper re-queueing a job whose worker died): it does work only when
it wins the conditional UPDATE that claims the job (``queued`` → ``running``, or a
``running`` job whose heartbeat is older than ``settings.stale_after_s``), and its results
count only if the job is still its own when it commits them together with ``succeeded``.
A background thread keeps the heartbeat fresh while the core computes; losing the job
(cancelled, or taken over after a stall) stops the work at the next progress report.
"""

from __future__ import annotations

import logging
import threading
import time
from datetime import timedelta
from typing import Any

from sqlalchemy import and_, delete, or_, select, update
from sqlalchemy.orm import Session

from backend.db import rows_changed, session_factory
from backend.models import Event, Job, MountTest, Result, Setup, utcnow
from backend.services.pipeline import PipelineInputs, PipelineOutput, run_pipeline
from backend.settings import Settings
from backend.storage import json_bytes
from vmast.errors import VmastError

__all__ = ["run_job", "claim_job", "JobLost", "load_event_channelset", "load_result_group",
           "load_summary"]

log = logging.getLogger(__name__)

#: minimum interval between two progress writes [s]
PROGRESS_INTERVAL_S = 0.25


class JobLost(Exception):
    """The job is no longer this worker's (cancelled, or claimed by another worker)."""


def claim_job(settings: Settings, job_id: int, *, worker_id: str) -> bool:
    """Atomically take job ``job_id`` for ``worker_id``; True if this call won it."""
    now = utcnow()
    stale_before = now - timedelta(seconds=settings.stale_after_s)
    with session_factory(settings).begin() as s:
        res = s.execute(
            update(Job)
            .where(Job.id == job_id,
                   Job.attempts < settings.max_attempts,
                   or_(Job.status == "queued",
                       and_(Job.status == "running",
                            or_(Job.heartbeat_at.is_(None), Job.heartbeat_at < stale_before))))
            .values(status="running", attempts=Job.attempts + 1, worker_id=worker_id,
                    heartbeat_at=now, started_at=now, progress=0.0, message="started",
                    error=None)
            .execution_options(synchronize_session=False))
        return rows_changed(res) == 1


def _still_mine(s: Session, job_id: int, worker_id: str):
    return and_(Job.id == job_id, Job.status == "running", Job.worker_id == worker_id)


def _touch(settings: Settings, job_id: int, worker_id: str, **values: Any) -> bool:
    with session_factory(settings).begin() as s:
        res = s.execute(update(Job).where(_still_mine(s, job_id, worker_id))
                        .values(heartbeat_at=utcnow(), **values)
                        .execution_options(synchronize_session=False))
        return rows_changed(res) == 1


def load_event_channelset(settings: Settings, s: Session, event: Event):
    """The stored event as a :class:`ChannelSet` (channel ids as names, ``meta`` restored)."""
    from backend.services.stored import load_event

    return load_event(settings, event)


def load_result_group(settings: Settings, row: Result, s: Session | None = None):
    """A stored result group as a :class:`ChannelSet` (hash-checked; derived groups are
    recomputed, which needs the session ``s``)."""
    from backend.services.stored import load_group

    if s is None:
        with session_factory(settings)() as s2:
            return load_group(settings, s2, row)
    return load_group(settings, s, row)


def load_summary(settings: Settings, row: Result) -> dict[str, Any]:
    from backend.services.stored import load_summary as _load

    return _load(settings, row)


def _inputs(settings: Settings, job_id: int) -> PipelineInputs:
    with session_factory(settings)() as s:
        job = s.get(Job, job_id)
        if job is None:
            raise VmastError(f"job {job_id} does not exist")

        def setup(sid: int | None) -> Setup | None:
            return s.get(Setup, sid) if sid is not None else None

        labels: dict[str, str] = {}
        texts: dict[str, str | None] = {}
        for key, sid in (("vehicle", job.vehicle_id), ("powertrain", job.powertrain_id),
                         ("params", job.params_id)):
            row = setup(sid)
            texts[key] = row.toml if row else None
            if row:
                labels[key] = f"{key} {row.name!r} v{row.version} (id {row.id})"
        event_cs = None
        if job.event_id is not None:
            ev = s.get(Event, job.event_id)
            if ev is None:
                raise VmastError(f"job {job_id}: event {job.event_id} no longer exists")
            event_cs = load_event_channelset(settings, s, ev)
        drive = None
        if job.source_job_id is not None:
            drive_row = s.scalar(select(Result).where(Result.job_id == job.source_job_id,
                                                      Result.group == "drive"))
            if drive_row is None:
                raise VmastError(f"job {job_id}: job {job.source_job_id} has no drive file")
            drive = load_result_group(settings, drive_row, s)
        mount_csv = None
        if job.kind == "mount_fit":
            mt = s.get(MountTest, (job.options or {}).get("mount_test_id"))
            if mt is None:
                raise VmastError(f"job {job_id}: its bushing test no longer exists")
            mount_csv, labels["mount_test"] = mt.table_csv, f"mount test {mt.id} ({mt.name})"
        return PipelineInputs(kind=job.kind, event=event_cs, drive=drive,
                              vehicle_toml=texts["vehicle"], powertrain_toml=texts["powertrain"],
                              params_toml=texts["params"], options=dict(job.options or {}),
                              labels=labels, mount_test_csv=mount_csv)


def _store(settings: Settings, out: PipelineOutput, kind: str,
           written: list[str]) -> list[dict[str, Any]]:
    from backend.services.stored import store_groups
    from backend.store import ensure_space

    raw = sum(c.data.nbytes for cs in out.groups.values() for c in cs.channels)
    ensure_space(settings, raw // 3, what="the job's results")  # ≈ compressed size
    return store_groups(settings, out.groups, json_bytes(out.summary),
                        drive_from_event=(kind == "shake"), written=written, kind=kind)


def _remove_unreferenced(settings: Settings, keys: list[str]) -> None:
    """Remove files this attempt wrote that no row refers to (a failed or lost job)."""
    if not keys:
        return
    try:
        from backend.services.housekeeping import remove_unreferenced_keys

        with session_factory(settings)() as s:
            remove_unreferenced_keys(settings, s, keys)
    except Exception:  # noqa: BLE001 - the orphan reaper removes them later
        log.exception("could not remove the partial results %s", keys)


def _error_text(exc: BaseException) -> str:
    from backend.store import StorageFull

    if isinstance(exc, VmastError):
        return str(exc)
    if isinstance(exc, StorageFull):
        return str(exc.strerror or exc)
    return f"{type(exc).__name__}: {exc}"


def run_job(settings: Settings, job_id: int, *, worker_id: str) -> None:
    """Run job ``job_id`` if it is claimable; idempotent.

    Returns without doing anything if the job is finished (succeeded, failed, cancelled),
    claimed by a live worker, or out of attempts. Otherwise the job ends ``succeeded``
    (results committed in the same transaction) or ``failed`` with the error text.
    """
    if not claim_job(settings, job_id, worker_id=worker_id):
        return
    lost = threading.Event()
    done = threading.Event()

    def beat() -> None:
        while not done.wait(settings.heartbeat_s):
            try:
                if not _touch(settings, job_id, worker_id):
                    lost.set()
                    return
            except Exception:  # a transient database error: try again next beat
                log.exception("heartbeat of job %s failed", job_id)

    hb = threading.Thread(target=beat, name=f"heartbeat-job-{job_id}", daemon=True)
    hb.start()
    last = [0.0]
    highest = [0.0]
    written: list[str] = []
    kept = False

    def progress(fraction: float, message: str) -> None:
        if lost.is_set():
            raise JobLost(job_id)
        # never backwards: a bar that shrinks looks like a fault
        highest[0] = max(highest[0], min(max(float(fraction), 0.0), 1.0))
        now = time.monotonic()
        if now - last[0] < PROGRESS_INTERVAL_S and highest[0] < 1.0:
            return
        last[0] = now
        if not _touch(settings, job_id, worker_id, progress=highest[0],
                      message=str(message)[:500]):
            lost.set()
            raise JobLost(job_id)

    try:
        try:
            progress(0.0, "loading inputs")
            out = run_pipeline(_inputs(settings, job_id), progress=progress)
            if lost.is_set():
                raise JobLost(job_id)
            progress(0.99, "writing results")
            rows = _store(settings, out, out.summary.get("kind", ""), written)
        except JobLost:
            log.info("job %s is no longer ours (%s); stopping", job_id, worker_id)
            return
        except Exception as exc:  # noqa: BLE001 - every failure ends the job with its message
            log.info("job %s failed: %s", job_id, exc)
            with session_factory(settings).begin() as s:
                s.execute(update(Job).where(_still_mine(s, job_id, worker_id))
                          .values(status="failed", error=_error_text(exc), finished_at=utcnow(),
                                  heartbeat_at=utcnow(), message="failed")
                          .execution_options(synchronize_session=False))
            return
        with session_factory(settings).begin() as s:
            res = s.execute(update(Job).where(_still_mine(s, job_id, worker_id))
                            .values(status="succeeded", progress=1.0, message="done",
                                    finished_at=utcnow(), heartbeat_at=utcnow(), error=None)
                            .execution_options(synchronize_session=False))
            if rows_changed(res) != 1:  # cancelled or taken over meanwhile: nothing to write
                return
            s.execute(delete(Result).where(Result.job_id == job_id))
            for r in rows:
                s.add(Result(job_id=job_id, **r))
        kept = True
    finally:
        if not kept:
            _remove_unreferenced(settings, written)
        done.set()
        hb.join(timeout=settings.heartbeat_s + 5)
