"""``vmast serve``: the API, the dashboard and a supervised pool of worker processes.

Embedded defaults need no server: an SQLite database, result files and kombu's filesystem
broker, all under the data directory. Everything can be changed by ``VMAST_*`` environment
variables (see ``docs/operations.md``); the options here override them.

The service stack (uvicorn, Celery, SQLAlchemy, the backend) is imported inside
:func:`run` only, so that the numerical core never loads it.
"""

from __future__ import annotations

import argparse
import importlib
from pathlib import Path


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "serve", help="start the API, the dashboard and the worker pool",
        description="Start the VMAST API and dashboard (uvicorn) and supervise a pool of worker "
                    "processes, restarting any that dies. Stop with Ctrl+C.")
    p.add_argument("--host", default=None,
                   help="address to bind (default 127.0.0.1; any other address needs "
                        "VMAST_API_TOKEN)")
    p.add_argument("--port", type=int, default=None, help="port (default 8000)")
    p.add_argument("--data-dir", type=Path, default=None,
                   help="database, queue and result files (default: $VMAST_DATA_DIR or "
                        "./vmast-data)")
    p.add_argument("--workers", type=int, default=2,
                   help="worker processes to supervise (default 2; 0 = none, e.g. when "
                        "`vmast worker` runs elsewhere)")
    p.add_argument("--demo", action="store_true",
                   help="load a synthetic demo event with the PF 2.4 vehicle and powertrain "
                        "and run it")
    p.add_argument("--log-level", default="info",
                   choices=["debug", "info", "warning", "error"], help="log level")
    p.set_defaults(func=run)


def check_port_free(host: str, port: int) -> None:
    """Raise :class:`InputError` when something already listens on ``host:port``, before
    any worker is started ("port 8000 is in use; pass --port N")."""
    import errno
    import socket

    from vmast.errors import InputError

    family = socket.AF_INET6 if ":" in host else socket.AF_INET
    with socket.socket(family, socket.SOCK_STREAM) as sock:
        sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        try:
            sock.bind((host, port))
        except OSError as e:
            if e.errno in (errno.EADDRINUSE, errno.EACCES):
                why = "is in use" if e.errno == errno.EADDRINUSE else "needs privileges"
                raise InputError(f"port {port} {why}; pass --port N (e.g. --port "
                                 f"{port + 1})") from None
            raise


def run(args: argparse.Namespace) -> int:
    if args.workers < 0:
        raise ValueError(f"--workers {args.workers}: must be 0 or more")
    settings_mod = importlib.import_module("backend.settings")
    supervisor = importlib.import_module("backend.supervisor")
    overrides = {key: value for key, value in (("host", args.host), ("port", args.port),
                                               ("data_dir", args.data_dir))
                 if value is not None}
    settings = settings_mod.get_settings(**overrides)
    check_port_free(settings.host, settings.port)
    return supervisor.serve(settings, workers=args.workers, demo=args.demo,
                            log_level=args.log_level)
