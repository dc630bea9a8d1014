"""``python -m worker.health``: exit 0 if a worker process on this host is alive.

"Alive" means it wrote its heartbeat row within ``settings.stale_after_s`` — the container
health check of a ``vmast worker`` (docker-compose.yml). Prints the live workers found.
"""

from __future__ import annotations

import socket
import sys
from datetime import timedelta


def main() -> int:
    from sqlalchemy import select

    from backend.db import session_scope
    from backend.models import WorkerHeartbeat, utcnow
    from backend.settings import get_settings

    settings = get_settings()
    since = utcnow() - timedelta(seconds=settings.stale_after_s)
    host = socket.gethostname()
    try:
        with session_scope(settings) as s:
            rows = s.execute(select(WorkerHeartbeat.worker_id)
                             .where(WorkerHeartbeat.hostname == host,
                                    WorkerHeartbeat.last_seen >= since)).scalars().all()
    except Exception as e:
        print(f"worker health: database unavailable: {e}", file=sys.stderr)
        return 1
    if not rows:
        print(f"worker health: no live worker on {host}", file=sys.stderr)
        return 1
    print("live: " + ", ".join(rows))
    return 0


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
