"""Deletion, disk use, retention and orphan removal.

* :func:`delete_jobs` / :func:`delete_event_with_jobs` — remove rows first (one
  transaction), then the stored files no row refers to any more; a queued or running job,
  and anything such a job still needs (its event, the job whose drive file it shakes), is
  never deleted (:class:`InUse`, HTTP 409). Files held by a lease (an open download, a job
  reading its inputs) stay until the orphan reaper removes them after the lease ends.
* :func:`usage` — bytes of the stored files of jobs / an event: ``bytes`` (content, as
  ``du --apparent-size -b``), ``disk_bytes`` (allocated, as ``du -B1``) and
  ``exclusive_bytes`` (what deleting them frees: files no other row shares).
* :func:`apply_retention` — ``VMAST_RETENTION_DAYS``: finished jobs older than that lose
  their arrays (``VMAST_RETENTION_MODE=arrays``, summaries kept) or are deleted (``jobs``).
* :func:`remove_orphans` — stored files no row refers to, older than
  ``VMAST_ORPHAN_GRACE_S`` (a killed upload, a job killed while writing), are removed.
"""

from __future__ import annotations

import logging
import time
from collections.abc import Iterable
from datetime import timedelta
from typing import Any

from sqlalchemy import delete, select, update
from sqlalchemy.orm import Session

from backend.models import Batch, Event, EventChannel, Job, MountTest, Result, Study, utcnow
from backend.settings import Settings
from backend.store import LEASE_PREFIX, TMP_PREFIX, get_store, leased_keys
from vmast.errors import InputError

__all__ = ["InUse", "remove_unreferenced_keys", "usage", "delete_jobs", "delete_event_with_jobs",
           "apply_retention", "remove_orphans", "ACTIVE", "housekeep"]

log = logging.getLogger("vmast.housekeeping")

ACTIVE = ("queued", "running")
#: the stored folders (name in ``GET /api/storage`` → key prefix) the orphan reaper looks at
STORED_FOLDERS = {"results": "results/", "events": "events/", "studies": "studies/",
                  "mount_tests": "mount-tests/"}


class InUse(InputError):
    """Something a queued or running job needs (HTTP 409)."""


# -- references ---------------------------------------------------------------------------
def _referenced(s: Session, keys: Iterable[str]) -> set[str]:
    keys = sorted(set(keys))
    out: set[str] = set()
    for i in range(0, len(keys), 500):
        part = keys[i:i + 500]
        out.update(s.scalars(select(Result.path).where(Result.path.in_(part))))
        out.update(s.scalars(select(Event.array_path).where(Event.array_path.in_(part))))
        out.update(s.scalars(select(EventChannel.file_path)
                             .where(EventChannel.file_path.in_(part))))
        out.update(s.scalars(select(Study.result_path).where(Study.result_path.in_(part))))
    if any(k.startswith("mount-tests/") for k in keys):
        # the uploaded bushing-test files are listed in the rows' meta (few rows)
        for meta in s.scalars(select(MountTest.meta)):
            out.update(f.get("path") for f in (meta or {}).get("files", []))
    return out


def remove_unreferenced_keys(settings: Settings, s: Session, keys: Iterable[str]) -> list[str]:
    """Remove the stored files among ``keys`` that no row refers to and no lease holds."""
    keys = sorted({k for k in keys if k})
    if not keys:
        return []
    keep = _referenced(s, keys)
    cand = [k for k in keys if k not in keep]
    if not cand:
        return []
    held = leased_keys(settings)
    store = get_store(settings)
    removed = []
    for k in cand:
        if k in held:
            log.info("%s is in use (lease): left for the orphan reaper", k)
            continue
        try:
            if store.delete(k):
                removed.append(k)
        except OSError as e:
            log.warning("could not remove %s: %s", k, e)
    return removed


# -- disk use -----------------------------------------------------------------------------
def _sizes(settings: Settings, keys: Iterable[str]) -> dict[str, tuple[int, int]]:
    store = get_store(settings)
    out = {}
    for k in sorted(set(keys)):
        st = store.stat(k)
        out[k] = (st.size, st.disk_size) if st else (0, 0)
    return out


def _job_keys(s: Session, job_ids: list[int]) -> dict[int, list[str]]:
    out: dict[int, list[str]] = {j: [] for j in job_ids}
    for i in range(0, len(job_ids), 500):
        for jid, path in s.execute(select(Result.job_id, Result.path)
                                   .where(Result.job_id.in_(job_ids[i:i + 500]))):
            if path:
                out[jid].append(path)
    return out


def usage(settings: Settings, s: Session, *, job_ids: list[int] | None = None,
          event: Event | None = None) -> dict[str, Any]:
    """Disk use of ``job_ids`` (and of ``event``'s own stored files)."""
    job_ids = sorted(set(job_ids or []))
    per_job = _job_keys(s, job_ids)
    ev_keys = ([event.array_path, *(c.file_path for c in event.channels)] if event else [])
    keys = {k for ks in per_job.values() for k in ks} | set(ev_keys)
    sizes = _sizes(settings, keys)
    # files shared with rows outside this set are not freed by deleting it
    shared: set[str] = set()
    if keys:
        kl = sorted(keys)
        for i in range(0, len(kl), 500):
            part = kl[i:i + 500]
            q = select(Result.path).where(Result.path.in_(part))
            if job_ids:
                q = q.where(Result.job_id.not_in(job_ids))
            shared.update(s.scalars(q))
            eq = select(Event.array_path).where(Event.array_path.in_(part))
            cq = select(EventChannel.file_path).where(EventChannel.file_path.in_(part))
            if event is not None:
                eq = eq.where(Event.id != event.id)
                cq = cq.where(EventChannel.event_id != event.id)
            shared.update(s.scalars(eq))
            shared.update(s.scalars(cq))
    total = sum(v[0] for v in sizes.values())
    disk = sum(v[1] for v in sizes.values())
    excl = sum(v[0] for k, v in sizes.items() if k not in shared)
    out: dict[str, Any] = {
        "bytes": total, "disk_bytes": disk, "exclusive_bytes": excl, "files": len(sizes),
        "jobs": [{"job_id": j, "bytes": sum(sizes[k][0] for k in set(ks)),
                  "disk_bytes": sum(sizes[k][1] for k in set(ks)), "files": len(set(ks))}
                 for j, ks in per_job.items()],
        "storage": get_store(settings).describe(),
    }
    if event is not None:
        ek = set(ev_keys)
        out["event"] = {"event_id": event.id, "bytes": sum(sizes[k][0] for k in ek),
                        "disk_bytes": sum(sizes[k][1] for k in ek), "files": len(ek)}
    return out


def keys_of_usage(settings: Settings, s: Session, job_ids: list[int]) -> list[str]:
    return sorted({k for ks in _job_keys(s, job_ids).values() for k in ks})


# -- deletion ------------------------------------------------------------------------------
def _check_deletable(s: Session, job_ids: list[int], *, what: str) -> None:
    if not job_ids:
        return
    active = s.scalars(select(Job.id).where(Job.id.in_(job_ids), Job.status.in_(ACTIVE))
                       .limit(20)).all()
    if active:
        raise InUse(f"{what}: job(s) {', '.join(map(str, active))} are queued or running; "
                    "cancel them first")
    users = s.scalars(select(Job.id).where(Job.source_job_id.in_(job_ids),
                                           Job.status.in_(ACTIVE), Job.id.not_in(job_ids))
                      .limit(20)).all()
    if users:
        raise InUse(f"{what}: queued or running job(s) {', '.join(map(str, users))} shake the "
                    "drive file of a job to be deleted; wait for them or cancel them first")


def delete_jobs(settings: Settings, s: Session, job_ids: list[int], *, what: str
                ) -> dict[str, Any]:
    """Delete jobs and their results (rows in this session; files after ``commit``).

    Returns ``{"jobs": ids, "keys": stored files to pass to :func:`remove_unreferenced_keys`
    after the commit, "bytes": content bytes they hold}``.
    """
    job_ids = sorted(set(job_ids))
    _check_deletable(s, job_ids, what=what)
    keys = keys_of_usage(settings, s, job_ids)
    sizes = _sizes(settings, keys)
    if job_ids:
        # finished shaking jobs keep their results; they just lose the link to the source
        s.execute(update(Job).where(Job.source_job_id.in_(job_ids))
                  .values(source_job_id=None).execution_options(synchronize_session=False))
        s.execute(delete(Result).where(Result.job_id.in_(job_ids))
                  .execution_options(synchronize_session=False))
        s.execute(delete(Job).where(Job.id.in_(job_ids))
                  .execution_options(synchronize_session=False))
    from backend.services.stored import forget_derived

    forget_derived(job_ids)
    return {"jobs": job_ids, "keys": keys, "bytes": sum(v[0] for v in sizes.values())}


def delete_batch(settings: Settings, s: Session, batch: Batch) -> dict[str, Any]:
    ids = list(s.scalars(select(Job.id).where(Job.batch_id == batch.id)))
    out = delete_jobs(settings, s, ids, what=f"batch {batch.id}")
    s.execute(delete(Batch).where(Batch.id == batch.id)
              .execution_options(synchronize_session=False))
    return {**out, "batch_id": batch.id}


def delete_event_with_jobs(settings: Settings, s: Session, event: Event, *, with_jobs: bool
                           ) -> dict[str, Any]:
    """Delete an event; with ``with_jobs`` also every job made from it (else 409 if any)."""
    from backend.services.events import EventInUse

    ids = list(s.scalars(select(Job.id).where(Job.event_id == event.id).order_by(Job.id)))
    if ids and not with_jobs:
        shown = ", ".join(map(str, ids[:20])) + (" …" if len(ids) > 20 else "")
        raise EventInUse(f"event {event.id} ({event.name!r}) is used by {len(ids)} job(s) "
                         f"{shown}; delete those first, or delete with ?with_jobs=true")
    out = delete_jobs(settings, s, ids, what=f"event {event.id} ({event.name!r})")
    ev_keys = sorted({event.array_path, *(c.file_path for c in event.channels)} - {""})
    ev_bytes = sum(v[0] for v in _sizes(settings, ev_keys).values())
    s.delete(event)
    return {**out, "event_id": event.id, "keys": sorted(set(out["keys"]) | set(ev_keys)),
            "bytes": out["bytes"] + ev_bytes}


# -- retention ------------------------------------------------------------------------------
def apply_retention(settings: Settings, s: Session, *, now=None, limit: int = 200
                    ) -> dict[str, Any]:
    """One retention pass (commits); returns what it did."""
    if settings.retention_days is None:
        return {"jobs": [], "mode": None}
    now = now or utcnow()
    cutoff = now - timedelta(days=settings.retention_days)
    needed = select(Job.source_job_id).where(Job.status.in_(ACTIVE),
                                             Job.source_job_id.is_not(None))
    old = list(s.scalars(select(Job.id).where(
        Job.status.not_in(ACTIVE), Job.finished_at.is_not(None), Job.finished_at < cutoff,
        Job.id.not_in(needed)).order_by(Job.id).limit(limit)))
    if settings.retention_mode == "jobs":
        if not old:
            return {"jobs": [], "mode": "jobs"}
        out = delete_jobs(settings, s, old, what="retention")
        s.commit()
        remove_unreferenced_keys(settings, s, out["keys"])
        log.info("retention: deleted jobs %s (finished before %s)", old, cutoff)
        return {"jobs": old, "mode": "jobs", "bytes": out["bytes"]}
    # arrays: keep the summary (report, shaking summary, modes, fatigue); drop the rest
    rows = list(s.execute(select(Result.job_id, Result.path).where(
        Result.job_id.in_(old), Result.group != "summary")))
    if not rows:
        return {"jobs": [], "mode": "arrays"}
    ids = sorted({r[0] for r in rows})
    keys = [r[1] for r in rows if r[1]]
    s.execute(delete(Result).where(Result.job_id.in_(ids), Result.group != "summary")
              .execution_options(synchronize_session=False))
    s.execute(update(Job).where(Job.id.in_(ids))
              .values(message=f"arrays removed by retention ({settings.retention_days:g} days)")
              .execution_options(synchronize_session=False))
    s.commit()
    from backend.services.stored import forget_derived

    forget_derived(ids)
    removed = remove_unreferenced_keys(settings, s, keys)
    log.info("retention: dropped the arrays of jobs %s (%d files)", ids, len(removed))
    return {"jobs": ids, "mode": "arrays", "files": len(removed)}


# -- orphans ---------------------------------------------------------------------------------
def remove_orphans(settings: Settings, s: Session) -> list[str]:
    """Remove stored files that no row refers to, older than ``orphan_grace_s``."""
    store = get_store(settings)
    limit = time.time() - settings.orphan_grace_s
    old: list[str] = []
    for prefix in STORED_FOLDERS.values():
        for obj in store.list(prefix):
            if obj.mtime < limit:
                old.append(obj.key)
    tmp = [k for k in old if k.rsplit("/", 1)[-1].startswith(TMP_PREFIX)]
    for k in tmp:  # a writer killed between writing and renaming
        store.delete(k)
    cand = [k for k in old if k not in tmp and not k.startswith(LEASE_PREFIX)]
    removed = remove_unreferenced_keys(settings, s, cand)
    if removed or tmp:
        log.warning("orphan reaper: removed %d stored file(s) no row refers to: %s",
                    len(removed) + len(tmp), (removed + tmp)[:10])
    return removed + tmp


_last_run: dict[str, float] = {}
#: how often the reaper runs retention and the orphan scan [s]
HOUSEKEEP_INTERVAL_S = 60.0


def housekeep(settings: Settings, *, force: bool = False) -> dict[str, Any]:
    """Retention and orphan removal, at most every :data:`HOUSEKEEP_INTERVAL_S` (reaper)."""
    from backend.db import session_factory

    key = f"{settings.database_url}|{settings.storage_url}|{settings.data_dir}"
    now = time.monotonic()
    if not force and now - _last_run.get(key, float("-inf")) < HOUSEKEEP_INTERVAL_S:
        return {}
    _last_run[key] = now
    out: dict[str, Any] = {}
    with session_factory(settings)() as s:
        out["retention"] = apply_retention(settings, s)
        out["orphans"] = remove_orphans(settings, s)
    return out
