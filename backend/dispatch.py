"""Publishing job ids to the workers — only after the job rows are committed.

The job table is the truth; a message only says "job 17 may be run now". Publishing
happens after the caller's transaction commits (a worker must find the row it is told
about), either explicitly::

    with session_scope(settings) as s:
        jobs = create_jobs(s, ...)
        s.flush()
        ids = [j.id for j in jobs]
    enqueue(settings, ids)                 # after the commit

or by :func:`enqueue_after_commit`, which hooks the session's ``after_commit`` event.

A failed publish (broker down) raises :class:`PublishError` naming the ids not published;
the jobs are committed as ``queued`` all the same and the reaper re-publishes queued jobs
the broker does not hold (see :mod:`backend.reaper`), so a job is never lost to a broker
hiccup — the caller only reports it.
"""

from __future__ import annotations

import logging
import threading
from collections.abc import Iterable
from typing import TYPE_CHECKING

from sqlalchemy import event

if TYPE_CHECKING:  # pragma: no cover
    from celery import Celery
    from sqlalchemy.orm import Session

    from backend.settings import Settings

__all__ = ["PublishError", "celery_app", "enqueue", "enqueue_after_commit", "queue_size",
           "reset_apps"]

log = logging.getLogger("vmast.dispatch")

_lock = threading.Lock()
_apps: dict[tuple[str, str, str], Celery] = {}

_RETRY_POLICY = {"max_retries": 3, "interval_start": 0.0, "interval_step": 0.2,
                 "interval_max": 1.0}


class PublishError(RuntimeError):
    """Some job ids could not be published (they stay queued; the reaper re-publishes them)."""

    def __init__(self, published: list[int], missed: list[int], cause: BaseException) -> None:
        super().__init__(f"could not publish jobs {missed} to the broker "
                         f"({type(cause).__name__}: {cause}); they stay queued and the reaper "
                         "re-publishes them")
        self.published = published
        self.missed = missed


def _key(settings: Settings) -> tuple[str, str, str]:
    return (settings.broker_url, str(settings.broker_dir.resolve()),
            repr(sorted(settings.broker_transport_options().items())))


def celery_app(settings: Settings) -> Celery:
    """The (cached, one per broker configuration) Celery app used to publish."""
    key = _key(settings)
    with _lock:
        app = _apps.get(key)
        if app is None:
            from backend.queue import make_queue_app

            app = _apps[key] = make_queue_app(settings)
        return app


def reset_apps() -> None:
    """Forget the cached apps and close their connection pools (tests; after ``fork``)."""
    with _lock:
        apps = list(_apps.values())
        _apps.clear()
    for app in apps:
        try:
            app.close()
        except Exception:  # pragma: no cover - best effort
            pass


def enqueue(settings: Settings, job_ids: Iterable[int]) -> list[int]:
    """Publish one ``vmast.run_job`` message per job id; return the ids published.

    Call only after the transaction that created (or re-queued) the jobs has committed.

    Raises
    ------
    PublishError
        When the broker refused some (after a few quick retries); those jobs are left to
        the reaper.
    """
    from backend.queue import QUEUE, TASK_RUN_JOB

    ids = [int(j) for j in job_ids]
    if not ids:
        return []
    app = celery_app(settings)
    sent: list[int] = []
    try:
        with app.producer_or_acquire() as producer:
            for jid in ids:
                app.send_task(TASK_RUN_JOB, args=[jid], queue=QUEUE, producer=producer,
                              retry=True, retry_policy=_RETRY_POLICY)
                sent.append(jid)
    except Exception as e:
        err = PublishError(sent, [j for j in ids if j not in sent], e)
        log.warning("%s", err)
        raise err from e
    return sent


def enqueue_after_commit(session: Session, settings: Settings, job_ids: Iterable[int]) -> None:
    """Publish ``job_ids`` once ``session``'s transaction commits; never after a rollback."""
    ids = [int(j) for j in job_ids]
    state = {"done": False}

    def _after_commit(_session: Session) -> None:
        if not state["done"]:
            state["done"] = True
            try:
                enqueue(settings, ids)
            except PublishError:
                pass  # logged; the committed jobs are the reaper's to re-publish

    def _after_rollback(_session: Session) -> None:
        state["done"] = True  # the rows are gone: a later commit must not publish them

    event.listen(session, "after_commit", _after_commit, once=True)
    event.listen(session, "after_rollback", _after_rollback, once=True)


def queue_size(settings: Settings) -> int | None:
    """Messages waiting in the job queue (not yet taken by a worker), or None if unknown."""
    from backend.queue import QUEUE

    app = celery_app(settings)
    try:
        with app.connection_for_write() as conn:
            ch = conn.default_channel
            # a (non-passive) declaration is harmless and answers for an empty queue too
            ok = ch.queue_declare(queue=QUEUE, durable=True, auto_delete=False)
            return int(ok.message_count)
    except Exception as e:
        log.debug("queue size unknown: %s", e)
        return None
