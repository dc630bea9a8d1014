"""Celery workers of the VMAST service: thin tasks taking job ids (see :mod:`worker.tasks`).

:func:`run_worker` runs one worker process in the foreground — ``vmast worker`` and the
workers that ``vmast serve`` supervises both come here. The pool is ``solo`` with a
concurrency of one: the process's own pid is the one doing the work (so killing it kills
the job, and ``/api/health`` can list it), and one job at a time per process keeps memory
predictable; run more processes to scale.
"""

from __future__ import annotations

import ctypes
import ctypes.util
import logging
import os
import signal
import socket
import sys
from typing import TYPE_CHECKING

if TYPE_CHECKING:  # pragma: no cover
    from backend.settings import Settings

__all__ = ["run_worker", "worker_argv"]

PR_SET_PDEATHSIG = 1
#: glibc ``mallopt`` parameters
_M_TRIM_THRESHOLD, _M_MMAP_THRESHOLD = -1, -3
#: freed memory a worker keeps for its next job instead of handing it back to the kernel
#: (``M_TRIM_THRESHOLD``) [bytes]; blocks up to ``_MMAP_THRESHOLD`` come from that heap
_TRIM_THRESHOLD = 256 << 20
_MMAP_THRESHOLD = 32 << 20
#: heap faulted in at the start, before the first heartbeat: about what a ``full`` job on
#: a 200 s, 9-channel event at 512 Hz touches (≈ 30 000 pages, measured) [bytes]
HEAP_RESERVE = 192 << 20


def die_with_parent(parent_pid: int | None) -> None:
    """Make this process receive SIGKILL when ``parent_pid`` (its supervisor) dies.

    Linux only (``prctl(PR_SET_PDEATHSIG)``); elsewhere a no-op. A job interrupted this way
    is recovered by the reaper like any other lost worker.
    """
    if parent_pid is None:
        return
    if sys.platform.startswith("linux"):
        try:
            libc = ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6", use_errno=True)
            libc.prctl(PR_SET_PDEATHSIG, signal.SIGKILL, 0, 0, 0)
        except OSError:  # pragma: no cover - no libc: fall back to the check below
            pass
    if os.getppid() != parent_pid:  # the supervisor died before we got here
        os._exit(1)


def keep_heap(reserve: int = HEAP_RESERVE) -> bool:
    """Keep the memory of one job for the next (Linux with glibc; elsewhere a no-op).

    A job allocates and frees ~100 MB of arrays. glibc hands freed memory back to the
    kernel (and serves arrays above its adaptive threshold by ``mmap``), so every job
    faulted its pages in anew: ~22 000 minor page faults per 200 s ``full`` job, ~10 µs
    each on a virtual machine (measured), ≈ 0.2 s of a ~1 s job — and the first job ~30 000
    more. With a fixed trim threshold and ``mmap`` threshold the heap stays (up to
    ``_TRIM_THRESHOLD`` free), and ``reserve`` bytes are faulted in now, before the worker
    says it is ready. Returns whether the settings took.
    """
    if not sys.platform.startswith("linux"):
        return False
    try:
        libc = ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6")
        ok = (libc.mallopt(_M_TRIM_THRESHOLD, _TRIM_THRESHOLD) == 1
              and libc.mallopt(_M_MMAP_THRESHOLD, _MMAP_THRESHOLD) == 1)
    except (OSError, AttributeError):  # not glibc (musl has no mallopt)
        return False
    if ok and reserve > 0:
        import numpy as np

        block = min(4 << 20, _MMAP_THRESHOLD // 2)
        blocks = [np.ones(block // 8) for _ in range(reserve // block)]  # written: faulted in
        del blocks  # freed into the heap, which now keeps them
    return ok


def worker_argv(*, loglevel: str = "INFO") -> list[str]:
    """The Celery ``worker`` command line used for every VMAST worker process."""
    from backend.queue import QUEUE

    return ["worker", "--pool", "solo", "--concurrency", "1", "--queues", QUEUE,
            "--loglevel", loglevel, "--without-mingle", "--without-gossip",
            "--without-heartbeat", "--hostname", f"vmast-{os.getpid()}@{socket.gethostname()}"]


def _warm_up() -> None:
    """Compile or load the solver kernels before taking jobs (and before the first
    heartbeat, so a worker counts as live only when it is ready)."""
    log = logging.getLogger("vmast.worker")
    try:
        from vmast.warmup import kernels_cached, warm_up
        if not kernels_cached():
            log.info("compiling the solver (first run only)…")
        w = warm_up()
    except Exception:   # a job will compile what it needs; never keep the worker down
        log.exception("solver warm-up failed")
        return
    log.info("solver kernels %s in %.1f s (%s)",
             "compiled" if w.compiled else "loaded from the cache", w.seconds, w.cache_dir)


def _warm_job_path(settings: Settings) -> None:
    """Run the service's side of a job once (``backend.warmup``): the first real job
    then costs what every later one does."""
    from backend.warmup import warm_worker

    log = logging.getLogger("vmast.worker")
    log.info("job path warmed up in %.1f s", warm_worker(settings))


def run_worker(settings: Settings, *, reap: bool = True, loglevel: str = "INFO",
               parent_pid: int | None = None, exit_process: bool = False) -> int:
    """Run one worker process against the settings' broker and database until stopped.

    Parameters
    ----------
    settings
        Service settings (broker, database, data directory, heartbeat timings).
    reap
        Also run the reaper of stale jobs in this process (a cluster without a
        ``vmast serve`` process still recovers lost jobs; two reapers never double-queue).
    loglevel
        Celery log level.
    parent_pid
        Supervising process: this worker dies with it (``vmast serve`` passes its pid).
    exit_process
        End the process right after the worker stopped (``os._exit``), skipping the
        interpreter's slow teardown of the scientific stack: the worker has committed its
        last transaction and removed its heartbeat by then. For ``vmast worker``.
    """
    die_with_parent(parent_pid)
    from worker.celery_app import make_celery

    logging.basicConfig(level=getattr(logging, loglevel.upper(), logging.INFO),
                        format="%(asctime)s %(levelname)s %(name)s: %(message)s")
    settings.ensure_dirs()
    keep_heap()
    _warm_up()
    _warm_job_path(settings)
    app = make_celery(settings)
    reaper = None
    if reap:  # started by whoever runs the worker, beside it (not by the task module)
        from backend.db import create_all
        from backend.reaper import ReaperThread

        try:
            create_all(settings)
        except Exception as e:  # another process may be creating the same tables right now
            logging.getLogger("vmast.worker").info("create_all: %s (retrying once)", e)
            create_all(settings)
        reaper = ReaperThread(settings).start()
    code = 0
    try:
        app.worker_main(worker_argv(loglevel=loglevel))
    except SystemExit as e:
        code = int(e.code or 0) if not isinstance(e.code, str) else 1
    finally:
        if reaper is not None:
            reaper.stop()
    if exit_process:
        logging.shutdown()
        sys.stdout.flush()
        sys.stderr.flush()
        os._exit(code)
    return code
