"""Helpers shared by the sub-commands: progress bars and tables."""

from __future__ import annotations

import sys
from collections.abc import Callable, Iterator
from contextlib import contextmanager

from tqdm import tqdm

ProgressFn = Callable[[float, str], None]


@contextmanager
def progress_bar(desc: str, *, enabled: bool | None = None) -> Iterator[ProgressFn]:
    """A ``progress(fraction, message)`` callback drawing a bar on a terminal.

    Quiet (a no-op) when stderr is not a terminal, e.g. when piped or in CI.
    """
    on = sys.stderr.isatty() if enabled is None else enabled
    if not on:
        def quiet(fraction: float, message: str = "") -> None:
            return None
        yield quiet
        return
    bar = tqdm(total=1000, desc=desc, unit="‰", leave=False, file=sys.stderr,
               bar_format="{desc}: {percentage:3.0f}%|{bar}| {postfix}")
    try:
        def update(fraction: float, message: str = "") -> None:
            target = int(max(0.0, min(1.0, fraction)) * 1000)
            if target > bar.n:
                bar.update(target - bar.n)
            if message:
                bar.set_postfix_str(message, refresh=True)
        yield update
    finally:
        bar.close()


def note_first_compile(command: str) -> None:
    """Say on stderr that the solver is being compiled, when its kernels are not cached yet
    (the first run on a machine, or after an update: :mod:`vmast.warmup`)."""
    from vmast.warmup import kernels_cached
    if not kernels_cached():
        print(f"vmast {command}: compiling the solver (first run only)…", file=sys.stderr,
              flush=True)


def format_table(rows: list[list[str]], header: list[str], *, left: int = 1) -> str:
    """A plain fixed-width table (the first ``left`` columns left-aligned, the rest
    right-aligned)."""
    cols = [header, *rows]
    widths = [max(len(r[i]) for r in cols) for i in range(len(header))]
    def fmt(r: list[str]) -> str:
        return "  ".join(c.ljust(w) if i < left else c.rjust(w)
                         for i, (c, w) in enumerate(zip(r, widths, strict=True)))
    out = [fmt(header), "  ".join("-" * w for w in widths)]
    out.extend(fmt(r) for r in rows)
    return "\n".join(out)
