"""The ``vmast`` command line.

Each sub-command lives in its own module of this package exposing
``register(subparsers)``; the module calls ``parser.set_defaults(func=run)`` where
``run(args) -> int``. Errors derived from :class:`vmast.errors.VmastError` (and
``OSError``) print as one readable line and exit with status 2; ``--traceback`` shows
the full trace.
"""

from __future__ import annotations

import argparse
import importlib
import sys
from collections.abc import Sequence

from vmast import __version__
from vmast.errors import VmastError

# sub-command modules, in the order `vmast --help` lists them
COMMANDS = ["info", "drivefile", "demo", "shake", "modes", "fatigue", "serve", "worker"]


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
    except (VmastError, OSError, ValueError) as e:
        if args.traceback:
            raise
        print(f"vmast {args.command}: error: {e}", file=sys.stderr)
        return 2
    return int(rc or 0)


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
