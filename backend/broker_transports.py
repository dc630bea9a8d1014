"""Kombu transports that drop a malformed message instead of crashing the consumer.

Kombu's virtual transports (the filesystem one, Redis) decode every message they take and
hand it to the consumer; a file or list entry that is not JSON, or JSON that is not a kombu
message (no ``properties`` / ``body``), raises inside ``drain_events`` — and the Celery
worker stops with "Unrecoverable error" (issue 15). The job table is the truth, the broker
only carries job ids: a message the worker cannot read is logged and dropped (the
filesystem transport keeps the file in its ``processed`` folder), and the worker goes on
with the next one. A job whose message was lost this way is re-queued by the reaper.

The queue contract (:func:`backend.queue.make_queue_app`) selects these classes through
Celery's ``broker_transport`` setting; the broker URL stays ``filesystem://`` /
``redis://``. The Redis classes live in :mod:`backend.broker_transports_redis`, imported
only when the broker is Redis.
"""

from __future__ import annotations

import logging
from typing import Any

from kombu.transport import filesystem

__all__ = ["FilesystemTransport", "is_kombu_message", "TRANSPORTS"]

log = logging.getLogger("vmast.broker")


def is_kombu_message(payload: Any) -> bool:
    """Whether ``payload`` has the shape kombu's virtual transports deliver."""
    if not isinstance(payload, dict) or "body" not in payload:
        return False
    props = payload.get("properties")
    if not isinstance(props, dict) or not isinstance(props.get("delivery_info", {}), dict):
        return False
    return isinstance(payload.get("headers", {}), dict)


def _short(payload: Any) -> str:
    text = repr(payload)
    return text if len(text) <= 200 else text[:200] + "…"


class _DropMalformed:
    """Transport mixin: check a message's shape before the consumer sees it."""

    def _deliver(self, message: Any, queue: str) -> None:
        if not is_kombu_message(message):
            log.error("dropped a malformed message on queue %r (not a kombu message): %s",
                      queue, _short(message))
            return
        super()._deliver(message, queue)  # type: ignore[misc]


class _FilesystemChannel(filesystem.Channel):
    def _get(self, queue: str) -> Any:
        while True:
            try:
                return super()._get(queue)
            except ValueError as e:  # not JSON / not UTF-8: the file is already moved
                log.error("dropped a malformed message file on queue %r: %s", queue, e)


class FilesystemTransport(_DropMalformed, filesystem.Transport):
    Channel = _FilesystemChannel


#: broker URL scheme → ``broker_transport`` value
#: (the Redis one in its own module: kombu's Redis transport cannot even be imported without
#: the ``redis`` package, which only the ``scale`` extra installs)
TRANSPORTS = {"filesystem": f"{__name__}:FilesystemTransport",
              "redis": "backend.broker_transports_redis:RedisTransport"}
