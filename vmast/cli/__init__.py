"""The ``vmast`` command line.

Each sub-command lives in its own module of this package exposing
``register(subparsers)``; the module calls ``parser.set_defaults(func=run)`` where
``run(args) -> int``. Errors derived from :class:`vmast.errors.VmastError` (and
``OSError``, ``ValueError``) print as one readable line and exit with status 2;
``--traceback`` shows the full trace. A closed pipe (``vmast info ... | head``) ends the
command quietly with status 141, as for other command-line tools.
"""

from __future__ import annotations

import argparse
import importlib
import os
import sys
from collections.abc import Sequence

from vmast import __version__
from vmast.errors import VmastError

# sub-command modules, in the order `vmast --help` lists them
COMMANDS = ["info", "map", "drivefile", "demo", "shake", "modes", "mount", "study", "fatigue",
            "schedule", "serve", "worker", "warmup", "aot"]


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="vmast",
        description="Virtual multi-axis shaker table: drive files from proving-ground "
                    "accelerations, powertrain mount loads, rainflow fatigue numbers.")
    parser.add_argument("--version", action="version", version=f"vmast {__version__}")
    parser.add_argument("--traceback", action="store_true",
                        help="show the full Python traceback on errors")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name in COMMANDS:
        try:
            mod = importlib.import_module(f"vmast.cli.{name}")
        except ModuleNotFoundError as e:
            if e.name == f"vmast.cli.{name}":
                continue  # command not built into this version
            raise
        mod.register(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if not getattr(args, "func", None):
        parser.print_help()
        return 2
    try:
        rc = args.func(args)
    except KeyboardInterrupt:
        print("vmast: interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:
        # the reader went away (`vmast info ... | head`): stop quietly, as `cat` would
        _silence_stdout()
        return 141
    except (VmastError, OSError, ValueError) as e:
        if args.traceback:
            raise
        print(f"vmast {args.command}: error: {e}", file=sys.stderr)
        return 2
    try:
        sys.stdout.flush()
    except BrokenPipeError:
        _silence_stdout()
        return 141
    return int(rc or 0)


def _silence_stdout() -> None:
    """Point stdout at /dev/null so the interpreter's final flush does not fail again."""
    try:
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
    except (OSError, ValueError):  # stdout without a file descriptor (tests)
        pass


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
