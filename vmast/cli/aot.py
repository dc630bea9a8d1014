"""``vmast aot``: compile the shaking kernels ahead of time (:mod:`vmast.shaking._aot`).

``python3 dev.py`` runs it after installing, the container image when it is built: the first
shake of a fresh install, a new user or an empty kernel cache then compiles nothing. Without
a C compiler it says so and everything is compiled at first use instead (exit status 1).
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "aot", help="compile the shaking kernels ahead of time (at install)",
        description="Compile the right-hand side, the time loops and the drive spline of the "
                    "shaking solver into an extension module for this machine's CPU, so that "
                    "no shake compiles them at run time. Rebuilt when a kernel source, numba, "
                    "NumPy, Python or the CPU changes; VMAST_AOT=0 turns the module off.")
    p.add_argument("--if-missing", action="store_true",
                   help="do nothing when the module of this source version and machine exists")
    p.add_argument("--dir", type=Path, default=None,
                   help="where to put the module (default: beside the kernels, in the package)")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from vmast.shaking import _aot
    target = _aot.module_path(args.dir)
    if args.if_missing and target.is_file() and target.with_name(
            _aot.module_name() + ".json").is_file():
        print(f"ahead-of-time kernels up to date: {target}", flush=True)
        return 0
    print("compiling the shaking kernels ahead of time (about a minute, once per source "
          "version and machine)…", file=sys.stderr, flush=True)
    t0 = time.perf_counter()
    try:
        path = _aot.build(args.dir)
    except Exception as exc:     # no C compiler, a read-only install, a numba limitation
        print(f"vmast aot: could not compile the kernels ahead of time ({type(exc).__name__}: "
              f"{exc}); they are compiled at their first use instead", file=sys.stderr)
        return 1
    print(f"ahead-of-time kernels compiled in {time.perf_counter() - t0:.1f} s: {path}",
          flush=True)
    return 0
