"""The queue contract: task names, the queue, broker options and the Celery app's settings.

Both sides import this module and nothing of each other: the service
(:mod:`backend.dispatch` publishes job ids, :mod:`backend.reaper` inspects the broker) and the
workers (:mod:`worker.celery_app` registers the task on the app built here). So the layers stay
core <- backend <- worker with no circle.

The database's job table is the truth about every job; the broker only carries job ids.
So the app needs no result backend, and its settings are chosen for "a message may be
lost or delivered twice, but a job is never lost":

* ``task_acks_late`` + ``task_reject_on_worker_lost``: a message is acknowledged only
  after the task returned, so a broker that can redeliver (Redis, after its visibility
  timeout) redelivers the job of a worker that died;
* ``worker_prefetch_multiplier = 1``: a worker holds at most the message it is working on,
  so a busy worker does not sit on jobs an idle one could run;
* JSON only (a message is ``{"job_id": 17}``, nothing pickled).

Brokers, chosen by ``settings.broker_url``:

* ``filesystem://`` (the default): kombu's serverless filesystem transport with its folders
  under ``<data_dir>/broker`` and a polling interval of ``settings.broker_polling_s``
  (0.1 s). It never redelivers the task of a worker that died: the reaper
  (:mod:`backend.reaper`) notices the stopped heartbeat and re-queues the job.
* ``redis://…``: for scale-out; ``visibility_timeout`` is set so that Redis redelivers the
  unacknowledged message of a lost worker after a while too.
"""

from __future__ import annotations

import logging
from pathlib import Path
from typing import TYPE_CHECKING, Any

from celery import Celery

if TYPE_CHECKING:  # pragma: no cover
    from backend.settings import Settings

__all__ = ["QUEUE", "TASK_RUN_JOB", "REDIS_VISIBILITY_TIMEOUT_S", "broker_transport_options",
           "make_queue_app"]

#: the one queue every job goes through
QUEUE = "vmast"
#: name of the task running one job (see :mod:`worker.tasks`)
TASK_RUN_JOB = "vmast.run_job"
#: Redis redelivers an unacknowledged message after this long [s]; the reaper usually
#: re-queues a lost job much earlier (``stale_after_s``), and the job's idempotent claim
#: makes the late duplicate a no-op.
REDIS_VISIBILITY_TIMEOUT_S = 3600


def broker_transport_options(settings: Settings) -> dict[str, Any]:
    """Kombu transport options for the settings' broker.

    The filesystem transport gets absolute folders under ``<data_dir>/broker`` (in/out,
    processed and the exchange table, which kombu otherwise puts in the current working
    directory); messages taken by a worker are *moved* into ``processed`` — an atomic
    rename on the same file system, so two workers can never take the same message.
    """
    url = settings.broker_url
    if url.startswith("filesystem"):
        opts = dict(settings.broker_transport_options())
        d = Path(settings.broker_dir).resolve()
        opts.setdefault("data_folder_in", str(d / "out"))
        opts.setdefault("data_folder_out", opts["data_folder_in"])
        opts.setdefault("processed_folder", str(d / "processed"))
        opts["store_processed"] = True
        opts["control_folder"] = str(d / "control")
        opts.setdefault("polling_interval", settings.broker_polling_s)
        for key in ("data_folder_in", "data_folder_out", "processed_folder", "control_folder"):
            opts[key] = str(Path(opts[key]).resolve())
        return opts
    if url.startswith(("redis://", "rediss://", "redis+socket://")):
        return {"visibility_timeout": REDIS_VISIBILITY_TIMEOUT_S}
    return {}


def _quiet_kombu_hostname(record: logging.LogRecord) -> bool:
    # "No hostname was supplied. Reverting to default 'localhost'": true of every
    # ``filesystem://`` connection, and noise in every log
    return "No hostname was supplied" not in record.getMessage()


logging.getLogger("kombu.connection").addFilter(_quiet_kombu_hostname)


def make_queue_app(settings: Settings) -> Celery:
    """A Celery app on the settings' broker with the service's delivery settings, no tasks.

    The API publishes with it (``send_task`` by name needs no registered task); the worker
    adds its task to one (:func:`worker.celery_app.make_celery`). The settings are kept on
    the app (``app.vmast_settings``).
    """

    opts = broker_transport_options(settings)
    if settings.broker_url.startswith("filesystem"):
        for key in ("data_folder_in", "data_folder_out", "processed_folder", "control_folder"):
            Path(opts[key]).mkdir(parents=True, exist_ok=True)
    app = Celery("vmast", broker=settings.broker_url, set_as_current=False)
    from backend.broker_transports import TRANSPORTS

    scheme = settings.broker_url.split("://", 1)[0]
    if scheme in TRANSPORTS:  # the same transports, dropping a malformed message
        app.conf.broker_transport = TRANSPORTS[scheme]
    app.conf.update(
        broker_transport_options=opts,
        broker_connection_retry_on_startup=True,
        task_default_queue=QUEUE,
        task_serializer="json",
        accept_content=["json"],
        task_ignore_result=True,
        result_backend=None,
        task_acks_late=True,
        task_reject_on_worker_lost=True,
        task_acks_on_failure_or_timeout=True,
        worker_prefetch_multiplier=1,
        worker_concurrency=1,
        # the job table, not Celery's events or remote control, says what workers do;
        # on the filesystem transport these would be more folders to poll
        worker_enable_remote_control=False,
        worker_send_task_events=False,
        worker_hijack_root_logger=False,
        worker_redirect_stdouts=False,
        timezone="UTC",
        enable_utc=True,
    )
    app.vmast_settings = settings
    return app
