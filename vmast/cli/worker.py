"""``vmast worker``: one Celery worker process against the configured broker and database.

Scale-out: start as many as the machines allow, each with the same ``VMAST_DATABASE_URL``,
``VMAST_BROKER_URL`` and a shared ``VMAST_DATA_DIR``. Each process runs one job at a time,
writes a heartbeat, and (unless ``--no-reap``) also runs the reaper of stale jobs.

The service stack (Celery, SQLAlchemy, the backend) is imported inside :func:`run` only,
so that the numerical core never loads it.
"""

from __future__ import annotations

import argparse
import importlib
from pathlib import Path


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "worker", help="run one job worker process (scale-out)",
        description="Run one VMAST worker process (one job at a time) against the broker and "
                    "database configured by VMAST_BROKER_URL / VMAST_DATABASE_URL / "
                    "VMAST_DATA_DIR. Stop it with Ctrl+C (it finishes its current job).")
    p.add_argument("--data-dir", type=Path, default=None,
                   help="data directory shared with the API (default: $VMAST_DATA_DIR or "
                        "./vmast-data)")
    p.add_argument("--loglevel", default="INFO",
                   choices=["DEBUG", "INFO", "WARNING", "ERROR"], help="log level")
    p.add_argument("--no-reap", action="store_true",
                   help="do not run the reaper of stale jobs in this process")
    p.add_argument("--parent-pid", type=int, default=None, help=argparse.SUPPRESS)
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    settings_mod = importlib.import_module("backend.settings")
    worker_mod = importlib.import_module("worker")
    overrides = {} if args.data_dir is None else {"data_dir": args.data_dir}
    settings = settings_mod.get_settings(**overrides)
    return worker_mod.run_worker(settings, reap=not args.no_reap, loglevel=args.loglevel,
                                 parent_pid=args.parent_pid, exit_process=True)
