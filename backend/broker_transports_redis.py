"""The Redis transport that drops a malformed message (see :mod:`backend.broker_transports`).

A module of its own: kombu's Redis transport needs the ``redis`` package (the ``scale``
extra) at import, and the default install (filesystem broker) has none.
"""

from __future__ import annotations

import logging
from typing import Any

from kombu.transport import redis

from backend.broker_transports import _DropMalformed

__all__ = ["RedisTransport"]

log = logging.getLogger("vmast.broker")


class _RedisChannel(redis.Channel):
    def _brpop_read(self, **options: Any) -> Any:
        try:
            return super()._brpop_read(**options)
        except ValueError as e:  # not JSON / not UTF-8: already popped from the list
            log.error("dropped a malformed message from Redis: %s", e)
            return True

    def _get(self, queue: str) -> Any:
        while True:
            try:
                return super()._get(queue)
            except ValueError as e:
                log.error("dropped a malformed message from Redis queue %r: %s", queue, e)


class RedisTransport(_DropMalformed, redis.Transport):
    Channel = _RedisChannel
