"""The reaper: jobs whose worker died are noticed and re-run, so every job ends.

Kombu's serverless transports never redeliver the task of a worker that died, and Redis
does so only after its visibility timeout. The job table is the truth, so the reaper looks
there, periodically (a thread in ``vmast serve`` and in every ``vmast worker``, so a
cluster without the serve process still reaps):

* a ``running`` job whose heartbeat is older than ``settings.stale_after_s`` has lost its
  worker: it goes back to ``queued`` and is re-published — or, once it has used
  ``settings.max_attempts`` attempts, ends ``failed`` with "worker lost N times";
* a ``queued`` job that has waited longer than ``stale_after_s`` while the broker holds
  fewer messages than there are such jobs has lost its message (a worker took it and died
  before claiming the job, the publish failed, the API stopped between commit and publish):
  the oldest of them are re-published;
* a ``queued`` job out of attempts (``max_attempts`` lowered since) ends ``failed``.

Every change is one conditional UPDATE that re-checks the condition it acts on (status and
heartbeat age), so two reapers running at once never double-queue a job; and a duplicate
message is harmless anyway, because ``run_job`` claims a job with a conditional UPDATE too.
"""

from __future__ import annotations

import logging
import time
from dataclasses import dataclass, field
from datetime import timedelta
from pathlib import Path
from typing import TYPE_CHECKING, Any, cast

from sqlalchemy import CursorResult, and_, delete, func, or_, select, update

from backend.db import session_scope
from backend.models import Job, WorkerHeartbeat, utcnow
from backend.periodic import PeriodicThread

if TYPE_CHECKING:  # pragma: no cover
    from backend.settings import Settings

__all__ = ["reap_stale", "reap", "ReapReport", "ReaperThread", "reap_interval_s"]

log = logging.getLogger("vmast.reaper")

#: processed messages of the filesystem broker are kept this long, then deleted [s]
PROCESSED_KEEP_S = 3600.0
_last_prune = float("-inf")
#: heartbeat rows of workers silent for this long are deleted [s]
WORKER_ROW_KEEP_S = 3600.0


@dataclass(frozen=True)
class ReapReport:
    """What one pass of the reaper did (job ids)."""

    requeued: list[int] = field(default_factory=list)   # stale running → queued
    failed: list[int] = field(default_factory=list)     # stale running, out of attempts
    republished: list[int] = field(default_factory=list)  # queued with a lost message

    @property
    def enqueued(self) -> list[int]:
        return [*self.requeued, *self.republished]


def _changed(result: Any) -> int:
    """Rows an UPDATE changed (its condition held for them)."""
    return int(cast(CursorResult, result).rowcount)


def reap_interval_s(settings: Settings) -> float:
    """How often the reaper runs: a third of ``stale_after_s``, between 0.2 s and 5 s."""
    return min(5.0, max(0.2, settings.stale_after_s / 3.0))


def _stale_cond(cutoff):
    return or_(Job.heartbeat_at < cutoff,
               and_(Job.heartbeat_at.is_(None), Job.started_at < cutoff))


def _update(settings: Settings, stmt: Any) -> bool:
    """Run one conditional UPDATE in its own transaction; True if it changed the row."""
    with session_scope(settings) as s:
        return _changed(s.execute(stmt.execution_options(synchronize_session=False))) == 1


def _reap_running(settings: Settings, cutoff, now) -> tuple[list[int], list[int]]:
    requeued: list[int] = []
    failed: list[int] = []
    with session_scope(settings) as s:
        stale = s.execute(select(Job.id, Job.attempts, Job.worker_id)
                          .where(Job.status == "running", _stale_cond(cutoff))
                          .order_by(Job.id)).all()
    for job_id, attempts, worker_id in stale:
        base = update(Job).where(Job.id == job_id, Job.status == "running",
                                 _stale_cond(cutoff))
        if attempts >= settings.max_attempts:
            error = (f"worker lost {attempts} times (last: {worker_id}); giving up after "
                     f"max_attempts = {settings.max_attempts}")
            stmt = (base.where(Job.attempts >= settings.max_attempts)
                    .values(status="failed", finished_at=now, heartbeat_at=now,
                            message="failed", error=error))
            if _update(settings, stmt):
                failed.append(job_id)
                log.warning("job %s: worker %s lost, %s attempts used: failed",
                            job_id, worker_id, attempts)
        else:
            message = (f"re-queued: worker {worker_id} lost (attempt {attempts} of "
                       f"{settings.max_attempts})")
            stmt = (base.where(Job.attempts < settings.max_attempts)
                    .values(status="queued", worker_id=None, heartbeat_at=now, progress=0.0,
                            message=message))
            if _update(settings, stmt):
                requeued.append(job_id)
                log.warning("job %s: worker %s lost: re-queued (attempt %s of %s)",
                            job_id, worker_id, attempts, settings.max_attempts)
    return requeued, failed


def _fail_exhausted_queued(settings: Settings, now) -> list[int]:
    # a queued job no worker may claim any more (max_attempts lowered since it was queued)
    with session_scope(settings) as s:
        ids = s.scalars(select(Job.id).where(Job.status == "queued",
                                             Job.attempts >= settings.max_attempts)).all()
    error = f"out of attempts: {settings.max_attempts} allowed (max_attempts) and all used"
    return [job_id for job_id in ids
            if _update(settings, update(Job)
                       .where(Job.id == job_id, Job.status == "queued",
                              Job.attempts >= settings.max_attempts)
                       .values(status="failed", finished_at=now, message="failed",
                               error=error))]


def _prune_worker_rows(settings: Settings, now) -> None:
    # rows of workers gone for long (killed, or their host lost); live ones keep beating
    limit = now - timedelta(seconds=max(WORKER_ROW_KEEP_S, 10 * settings.stale_after_s))
    with session_scope(settings) as s:
        s.execute(delete(WorkerHeartbeat).where(WorkerHeartbeat.last_seen < limit)
                  .execution_options(synchronize_session=False))


def _reap_queued(settings: Settings, cutoff, now, *, exclude: list[int]) -> list[int]:
    from backend.dispatch import queue_size

    waited_since = func.coalesce(Job.heartbeat_at, Job.created_at)
    with session_scope(settings) as s:
        waiting = s.scalars(select(Job.id)
                            .where(Job.status == "queued", waited_since < cutoff)
                            .order_by(waited_since, Job.id)).all()
        if not waiting:
            return []
        total = s.scalar(select(func.count()).select_from(Job).where(Job.status == "queued"))
    waiting = [j for j in waiting if j not in exclude]
    in_queue = queue_size(settings)
    if not waiting or in_queue is None:
        return []
    # every queued job should have a message in the broker (those re-queued in this pass
    # are published after it); messages serve the jobs in the order they were published,
    # so the oldest waiting jobs beyond the broker's count are the ones that lost theirs
    missing = min(len(waiting), int(total or 0) - len(exclude) - in_queue)
    if missing <= 0:
        return []
    republished = [job_id for job_id in waiting[:missing]
                   if _update(settings, update(Job)
                              .where(Job.id == job_id, Job.status == "queued",
                                     waited_since < cutoff)
                              .values(heartbeat_at=now))]
    if republished:
        log.warning("jobs %s: queued for over %.0f s without a message in the broker: "
                    "re-published", republished, settings.stale_after_s)
    return republished


def _prune_processed(settings: Settings) -> None:
    if not settings.uses_filesystem_broker:
        return
    from backend.queue import broker_transport_options

    global _last_prune
    if time.monotonic() - _last_prune < 60.0:
        return
    _last_prune = time.monotonic()
    folder = Path(broker_transport_options(settings)["processed_folder"])
    limit = time.time() - PROCESSED_KEEP_S
    try:
        entries = list(folder.iterdir())
    except OSError:
        return
    for p in entries:
        try:
            if p.stat().st_mtime < limit:
                p.unlink()
        except OSError:
            pass


def reap(settings: Settings) -> ReapReport:
    """One pass of the reaper (see the module docstring); publishes what it re-queued."""
    from backend.dispatch import PublishError, enqueue

    now = utcnow()
    cutoff = now - timedelta(seconds=settings.stale_after_s)
    requeued, failed = _reap_running(settings, cutoff, now)
    failed += _fail_exhausted_queued(settings, now)
    republished = _reap_queued(settings, cutoff, now, exclude=requeued)
    report = ReapReport(requeued=requeued, failed=failed, republished=republished)
    if report.enqueued:
        try:
            enqueue(settings, report.enqueued)
        except PublishError:
            pass  # logged; still queued, so the next pass re-publishes them
    _prune_processed(settings)
    _prune_worker_rows(settings, now)
    _housekeep(settings)
    return report


def _housekeep(settings: Settings) -> None:
    # retention and orphan files (throttled inside); never stops the reaper
    from backend.services.housekeeping import housekeep

    try:
        housekeep(settings)
    except Exception:  # noqa: BLE001
        log.exception("housekeeping (retention, orphan files) failed; retrying next pass")


def reap_stale(settings: Settings) -> list[int]:
    """One pass of the reaper; the ids of the jobs it re-queued or re-published."""
    return reap(settings).enqueued


class ReaperThread(PeriodicThread):
    """Runs :func:`reap` every :func:`reap_interval_s` in a daemon thread until stopped."""

    def __init__(self, settings: Settings, *, interval_s: float | None = None) -> None:
        self.settings = settings
        super().__init__(lambda: reap(settings),
                         reap_interval_s(settings) if interval_s is None else interval_s,
                         name="vmast-reaper")
