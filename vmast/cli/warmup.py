"""``vmast warmup``: compile the solver's kernels now (first run) or check they are cached.

``python3 dev.py serve`` and every worker run this before the first job, so that no job
waits for the compiler; the kernels are cached per user (``$NUMBA_CACHE_DIR`` or
``~/.cache/vmast/numba``) and shared by every process, clone and install of the same source.
"""

from __future__ import annotations

import argparse
import sys


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "warmup", help="compile the solver kernels now (first run only) or load them",
        description="Compile the drive-file, shaking and fatigue kernels (the first run on a "
                    "machine, or after an update) or load them from the persistent cache, "
                    "so that the first job does not wait for the compiler.")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from vmast.warmup import cache_dir, kernels_cached, warm_up
    if not kernels_cached():
        print(f"compiling the solver (first run only; cached in {cache_dir()})…",
              file=sys.stderr, flush=True)
    w = warm_up()
    print(f"solver kernels {'compiled' if w.compiled else 'loaded from the cache'} in "
          f"{w.seconds:.1f} s ({w.cache_dir})", flush=True)
    return 0
