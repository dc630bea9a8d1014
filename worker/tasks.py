"""The one task of the service, and the liveness signals of a worker process.

A task is like a web view: it takes a job id, and the work — claiming the job, running the
pipeline, writing the results atomically, ending ``succeeded`` or ``failed`` — lives in
:func:`backend.services.jobs.run_job`, which is idempotent (a message delivered twice
finds the job already claimed or finished and does nothing).

Every worker process also runs a heartbeat thread (started by a Celery bootstep once the
worker consumes — so a live row means "ready for jobs" — and stopped with the worker,
however it is launched) that every ``settings.heartbeat_s``

writes the process's ``WorkerHeartbeat`` row (``worker_id``, pid, host, ``last_seen``),
from which ``/api/health`` counts live workers. The job being run has its own heartbeat
(``run_job`` refreshes ``jobs.heartbeat_at`` from a thread while the core computes); once
the process is gone (SIGKILL, OOM, power cut) that heartbeat stops, the job goes stale
after ``stale_after_s`` and the reaper (:mod:`backend.reaper`) re-queues it.

The reaper is not started here: whoever runs the worker process starts it beside the
worker when wanted (:func:`worker.run_worker`, ``vmast worker``'s default).
"""

from __future__ import annotations

import logging
import os
import socket
import threading
from typing import TYPE_CHECKING, Any

from celery import bootsteps, signals

from backend.periodic import PeriodicThread
from backend.queue import TASK_RUN_JOB

if TYPE_CHECKING:  # pragma: no cover
    from celery import Celery

    from backend.settings import Settings

__all__ = ["register", "worker_identity", "current_job_id", "Heartbeat"]

log = logging.getLogger("vmast.worker")

_current_lock = threading.Lock()
_current_job: int | None = None


def worker_identity() -> str:
    """``"<hostname>:<pid>"`` — the id this process writes into jobs and heartbeats."""
    return f"{socket.gethostname()}:{os.getpid()}"


def current_job_id() -> int | None:
    """The id of the job this process is executing, or None when idle."""
    with _current_lock:
        return _current_job


def _set_current(job_id: int | None) -> None:
    global _current_job
    with _current_lock:
        _current_job = job_id


def _run_job(job_id: int, settings: Settings) -> None:
    from backend.services.jobs import run_job

    _set_current(job_id)
    try:
        run_job(settings, job_id, worker_id=worker_identity())
    finally:
        _set_current(None)


class Heartbeat:
    """A daemon thread writing this process's liveness every ``settings.heartbeat_s``.

    See the module docstring. ``stop()`` deletes the process's ``WorkerHeartbeat`` row, so
    a cleanly stopped worker disappears from ``/api/health`` at once.
    """

    def __init__(self, settings: Settings, *, worker_id: str | None = None) -> None:
        self.settings = settings
        self.worker_id = worker_id or worker_identity()
        self._periodic = PeriodicThread(self.beat, settings.heartbeat_s,
                                        name=f"vmast-heartbeat {self.worker_id}",
                                        immediately=True)
        self._wrote = False

    def beat(self) -> None:
        """Write one heartbeat (this process's ``WorkerHeartbeat`` row)."""
        from sqlalchemy import update

        from backend.db import session_scope
        from backend.models import WorkerHeartbeat, utcnow

        now = utcnow()
        with session_scope(self.settings) as s:
            res = s.execute(update(WorkerHeartbeat)
                            .where(WorkerHeartbeat.worker_id == self.worker_id)
                            .values(last_seen=now))
            n = getattr(res, "rowcount", 0)
            if not n:
                s.add(WorkerHeartbeat(worker_id=self.worker_id, pid=os.getpid(),
                                      hostname=socket.gethostname(), started_at=now,
                                      last_seen=now))
        self._wrote = True

    @property
    def started(self) -> bool:
        return self._periodic.started

    def start(self) -> Heartbeat:
        self._periodic.start()
        return self

    def stop(self) -> None:
        self._periodic.stop()
        if not self._wrote:
            return  # never beat: no row to remove
        try:
            from sqlalchemy import delete

            from backend.db import session_scope
            from backend.models import WorkerHeartbeat

            with session_scope(self.settings) as s:
                s.execute(delete(WorkerHeartbeat)
                          .where(WorkerHeartbeat.worker_id == self.worker_id))
        except Exception as e:
            log.warning("worker %s: could not remove its heartbeat row: %s", self.worker_id, e)


class _LivenessStep(bootsteps.StartStopStep):
    """Starts the heartbeat with the worker (and stops it with the worker)."""

    label = "vmast liveness"

    def __init__(self, parent: Any, **kwargs: Any) -> None:
        super().__init__(parent, **kwargs)
        self.heartbeat: Heartbeat | None = None
        self._on_ready: Any = None

    def start(self, parent: Any) -> None:
        app = parent.app
        settings = app.vmast_settings
        from backend.db import create_all

        try:
            create_all(settings)
        except Exception as e:  # another process may be creating the same tables right now
            log.info("create_all: %s (retrying once)", e)
            create_all(settings)
        # the first heartbeat says "ready for jobs": write it once the consumer consumes
        self.heartbeat = Heartbeat(settings)
        hb = self.heartbeat

        def on_ready(sender: Any = None, **_: Any) -> None:
            if getattr(sender, "app", None) is app and not hb.started:
                hb.start()

        self._on_ready = on_ready
        signals.worker_ready.connect(on_ready, weak=False)
        try:  # import the job code (and the core it uses) now, not in the first job
            import backend.services.jobs  # noqa: F401
        except Exception as e:  # the task reports the real error on its job
            log.warning("backend.services.jobs does not import: %s", e)
        log.info("vmast worker %s starting (broker %s)", self.heartbeat.worker_id,
                 settings.broker_url.split("@")[-1])

    def stop(self, parent: Any) -> None:
        if self._on_ready is not None:
            signals.worker_ready.disconnect(self._on_ready)
            self._on_ready = None
        if self.heartbeat is not None:
            self.heartbeat.stop()
            self.heartbeat = None

    shutdown = stop


def register(app: Celery) -> None:
    """Add the ``vmast.run_job`` task and the liveness bootstep to ``app``."""

    # shared=False: this app's own task (a shared one would be added to every app made later)
    @app.task(name=TASK_RUN_JOB, bind=True, acks_late=True, reject_on_worker_lost=True,
              ignore_result=True, shared=False)
    def run_job(self: Any, job_id: Any = None, *args: Any, **kwargs: Any) -> None:
        """Run job ``job_id`` from the job table (idempotent).

        A message without a usable job id is logged and dropped (never an exception that
        a redelivery would repeat)."""
        try:
            jid = int(job_id)
            if isinstance(job_id, bool) or jid < 0 or args or kwargs:
                raise ValueError
        except (TypeError, ValueError, OverflowError):
            log.error("dropped a %s message without a job id: args %r, kwargs %r",
                      TASK_RUN_JOB, (job_id, *args), kwargs)
            return
        _run_job(jid, self.app.vmast_settings)

    app.steps["worker"].add(_LivenessStep)
