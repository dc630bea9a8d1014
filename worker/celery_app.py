"""The Celery application of a VMAST worker: the queue app of :mod:`backend.queue` with the task.

The queue's contract (task name, queue, broker options, delivery settings) lives in
:mod:`backend.queue`, which the API side imports too; this module only adds the worker's
task (:mod:`worker.tasks`) to such an app.

``celery -A worker.celery_app worker`` works as well (the module attribute ``app`` is built
lazily from the environment), but ``vmast worker`` is the supported way to run a worker.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

from backend.queue import (
    QUEUE,
    REDIS_VISIBILITY_TIMEOUT_S,
    TASK_RUN_JOB,
    broker_transport_options,
    make_queue_app,
)

if TYPE_CHECKING:  # pragma: no cover
    from celery import Celery

    from backend.settings import Settings

__all__ = ["QUEUE", "TASK_RUN_JOB", "REDIS_VISIBILITY_TIMEOUT_S", "make_celery",
           "broker_transport_options"]


def make_celery(settings: Settings) -> Celery:
    """A Celery app talking to the settings' broker, with the ``vmast.run_job`` task."""
    app = make_queue_app(settings)
    from worker import tasks  # registers the task on this app

    tasks.register(app)
    return app


def __getattr__(name: str) -> Any:
    # ``celery -A worker.celery_app worker`` looks up ``app`` here: build it from the
    # environment on first use (never at import time).
    if name in ("app", "celery"):
        from backend.settings import get_settings

        app = make_celery(get_settings())
        globals()["app"] = globals()["celery"] = app
        return app
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
