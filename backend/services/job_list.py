"""The job list at scale: keyset pages of slim rows, counts per status, and the changes
that the progress stream pushes.

A page is "the ``limit`` newest jobs older than ``cursor``" (``id < cursor ORDER BY id
DESC``), so every page costs one index range scan whatever its depth (no ``OFFSET``); the
filters (batch, status, event, design = powertrain, kind) each have an ``(column, id)``
index (:class:`backend.models.Job`). A row carries what a list shows (no options, no
result groups): see :data:`SLIM_FIELDS`.
"""

from __future__ import annotations

import threading
import time
from dataclasses import dataclass
from datetime import datetime
from typing import Any

from sqlalchemy import Select, func, or_, select
from sqlalchemy.orm import Session, aliased

from backend.models import JOB_KINDS, JOB_STATUSES, Event, Job, Setup, as_utc, utcnow
from vmast.errors import InputError

__all__ = ["JobFilter", "job_page", "job_counts", "job_changes", "max_job_id", "slim",
           "SLIM_FIELDS", "MAX_PAGE", "clear_counts_cache"]

MAX_PAGE = 500
SLIM_FIELDS = ("id", "batch_id", "kind", "event_id", "event_name", "vehicle_id",
               "powertrain_id", "powertrain_name", "status", "progress", "message", "attempts",
               "created_at", "started_at", "finished_at", "elapsed_s", "error")
_ERROR_CHARS = 500


@dataclass(frozen=True)
class JobFilter:
    """Which jobs: all given conditions hold (``status`` may name several)."""

    batch_id: int | None = None
    status: tuple[str, ...] = ()
    event_id: int | None = None
    powertrain_id: int | None = None
    kind: str | None = None
    job_id: int | None = None

    @classmethod
    def parse(cls, *, status: str | None = None, kind: str | None = None, **ids: Any
              ) -> JobFilter:
        sts: tuple[str, ...] = ()
        if status:
            sts = tuple(x.strip() for x in status.split(",") if x.strip())
            bad = [x for x in sts if x not in JOB_STATUSES]
            if bad:
                raise InputError(f"status = {status!r}: {', '.join(bad)} is not a job status "
                                 f"({', '.join(JOB_STATUSES)})")
        if kind is not None and kind not in JOB_KINDS:
            raise InputError(f"kind = {kind!r}: choose one of {', '.join(JOB_KINDS)}")
        return cls(status=sts, kind=kind, **ids)

    def apply(self, q: Select, *, with_status: bool = True) -> Select:
        if self.job_id is not None:
            q = q.where(Job.id == self.job_id)
        if self.batch_id is not None:
            q = q.where(Job.batch_id == self.batch_id)
        if self.event_id is not None:
            q = q.where(Job.event_id == self.event_id)
        if self.powertrain_id is not None:
            q = q.where(Job.powertrain_id == self.powertrain_id)
        if self.kind is not None:
            q = q.where(Job.kind == self.kind)
        if with_status and self.status:
            q = q.where(Job.status.in_(self.status))
        return q


_PT = aliased(Setup)


def _slim_select() -> Select:
    return (select(Job.id, Job.batch_id, Job.kind, Job.event_id, Event.name.label("event_name"),
                   Job.vehicle_id, Job.powertrain_id, _PT.name.label("pt_name"),
                   _PT.version.label("pt_version"), Job.status, Job.progress, Job.message,
                   Job.attempts, Job.created_at, Job.started_at, Job.finished_at, Job.error)
            .outerjoin(Event, Event.id == Job.event_id)
            .outerjoin(_PT, _PT.id == Job.powertrain_id))


def slim(row: Any, now: datetime | None = None) -> dict[str, Any]:
    """A slim job row (a result row of :func:`_slim_select`) as JSON-able values."""
    started, finished = as_utc(row.started_at), as_utc(row.finished_at)
    elapsed = None
    if started is not None:
        elapsed = ((finished or now or utcnow()) - started).total_seconds()
    err = row.error
    if err is not None and len(err) > _ERROR_CHARS:
        err = err[:_ERROR_CHARS] + " …"
    return {
        "id": row.id, "batch_id": row.batch_id, "kind": row.kind, "event_id": row.event_id,
        "event_name": row.event_name, "vehicle_id": row.vehicle_id,
        "powertrain_id": row.powertrain_id,
        "powertrain_name": (f"{row.pt_name} v{row.pt_version}" if row.pt_name is not None
                            else None),
        "status": row.status, "progress": row.progress, "message": row.message,
        "attempts": row.attempts, "created_at": _iso(row.created_at),
        "started_at": _iso(started), "finished_at": _iso(finished), "elapsed_s": elapsed,
        "error": err,
    }


def _iso(t: datetime | None) -> str | None:
    t = as_utc(t)
    return None if t is None else t.isoformat().replace("+00:00", "Z")


def job_page(s: Session, flt: JobFilter, *, limit: int = 50, cursor: int | None = None
             ) -> dict[str, Any]:
    """One keyset page, newest first: ``{"items", "next_cursor", "limit"}``.

    ``next_cursor`` (the last id of the page) is passed back as ``cursor`` for the next
    (older) page; ``None`` on the last page.
    """
    if not 1 <= limit <= MAX_PAGE:
        raise InputError(f"limit = {limit}: 1 … {MAX_PAGE} jobs per page")
    q = flt.apply(_slim_select())
    if cursor is not None:
        q = q.where(Job.id < cursor)
    rows = s.execute(q.order_by(Job.id.desc()).limit(limit + 1)).all()
    now = utcnow()
    items = [slim(r, now) for r in rows[:limit]]
    return {"items": items, "limit": limit,
            "next_cursor": str(items[-1]["id"]) if len(rows) > limit else None}


#: counts are shared for this long by every page request and stream of a process [s]
COUNTS_TTL_S = 1.0
_counts_cache: dict[tuple, tuple[float, dict[str, int]]] = {}
_counts_lock = threading.Lock()


def job_counts(s: Session, flt: JobFilter, *, max_age_s: float = COUNTS_TTL_S
               ) -> dict[str, int]:
    """Jobs per status under the filter's other conditions, and ``total``.

    A count over 100 000 rows is the one part of a page that grows with the table: the
    answer is shared for ``max_age_s`` by every request of the process asking for the
    same filter (counts are at most that old; the job rows themselves never are)."""
    key = (str(s.get_bind().url), flt.batch_id, flt.event_id, flt.powertrain_id, flt.kind,
           flt.job_id)
    now = time.monotonic()
    with _counts_lock:
        hit = _counts_cache.get(key)
    if hit is not None and now - hit[0] < max_age_s:
        return dict(hit[1])
    counts = _count(s, flt)
    with _counts_lock:
        if len(_counts_cache) > 1000:
            _counts_cache.clear()
        _counts_cache[key] = (now, counts)
    return dict(counts)


def clear_counts_cache() -> None:
    with _counts_lock:
        _counts_cache.clear()


def _count(s: Session, flt: JobFilter) -> dict[str, int]:
    q = flt.apply(select(Job.status, func.count()).select_from(Job), with_status=False)
    counts = dict.fromkeys(JOB_STATUSES, 0)
    for status, n in s.execute(q.group_by(Job.status)).all():
        counts[status] = int(n)
    counts["total"] = sum(counts[k] for k in JOB_STATUSES)
    return counts


def job_changes(s: Session, flt: JobFilter, *, since: datetime, above_id: int,
                watch: set[int]) -> list[dict[str, Any]]:
    """Jobs that may have changed since ``since``: running ones, those finished since,
    new ones (``id > above_id``) and the ``watch``-ed ids (last seen running: a job the
    reaper re-queues changes without finishing)."""
    cond = [Job.status == "running", Job.finished_at >= since, Job.id > above_id]
    if watch:
        cond.append(Job.id.in_(sorted(watch)[:1000]))
    q = flt.apply(_slim_select()).where(or_(*cond)).order_by(Job.id).limit(2000)
    now = utcnow()
    return [slim(r, now) for r in s.execute(q).all()]


def max_job_id(s: Session) -> int:
    return int(s.scalar(select(func.max(Job.id))) or 0)

