"""CSV time histories: a time column plus one column per channel.

Written by :func:`write_csv`::

    time [s],A_x [mm],A_y [mm]
    0.0,0.125,-0.5
    0.001953125,0.13,-0.49

One header row of ``name [units]`` cells (units optional when reading), then one row
per sample; numbers are written with 17 significant digits so float64 values read back
exactly. :func:`read_csv` takes the first column as time [s] (it must be equally
spaced; ``dt`` is derived from it, so a file needs at least two rows), accepts comma,
semicolon or tab separators, ``#`` comment lines before the header, a second header
row of units when the names carry none, and decimal commas in ``;``-separated files.
"""

from __future__ import annotations

import csv
import io
import os
import re
from collections.abc import Iterable
from pathlib import Path

import numpy as np

from vmast.errors import FileFormatError
from vmast.io._util import atomic_open, channel_list
from vmast.io.channel import Channel, ChannelSet

__all__ = ["read_csv", "write_csv"]

_UNITS = re.compile(r"^(.*?)\s*\[([^\[\]]*)\]$")
# equal spacing: each time may lie this fraction of a step off the grid t0 + k·dt
# (other tools print rounded times, e.g. 4 decimals at 512 Hz is 5 % of a step; a
# missing or repeated sample is a whole step)
SPACING_RTOL = 0.1


def split_header_cell(cell: str) -> tuple[str, str]:
    """``"A_x [mm]"`` → ``("A_x", "mm")``; ``"A_x"`` → ``("A_x", "")``."""
    cell = cell.strip()
    m = _UNITS.match(cell)
    if m:
        return m.group(1).strip(), m.group(2).strip()
    return cell, ""


def write_csv(path: str | os.PathLike,
              channels: ChannelSet | Iterable[Channel] | Channel) -> None:
    """Write channels of one rate and length as CSV (see the module docstring).

    Written atomically.
    """
    chans = channel_list(channels, f"{Path(path).name}")
    first = chans[0]
    t = first.t0 + first.dt * np.arange(first.n)
    table = np.column_stack([t] + [ch.data for ch in chans])
    header = ["time [s]"] + [f"{ch.name} [{ch.units}]" for ch in chans]
    buf = io.StringIO()
    csv.writer(buf, lineterminator="\n").writerow(header)
    np.savetxt(buf, table, delimiter=",", fmt="%.17g")
    with atomic_open(path, "w", encoding="utf-8", newline="") as fh:
        fh.write(buf.getvalue())


def read_csv(path: str | os.PathLike) -> ChannelSet:
    """Read a CSV time history as a :class:`ChannelSet` named after the file stem.

    Raises
    ------
    FileFormatError
        Empty file, no channel columns, fewer than two rows, non-numeric or missing
        cells (naming the row and column), unequally spaced or decreasing time.
    """
    path = Path(path)
    name = path.name
    raw = path.read_bytes()
    try:
        text = raw.decode("utf-8-sig")
    except UnicodeDecodeError:  # spreadsheets on Windows write their code page
        text = raw.decode("cp1252", errors="replace")
    # split on \n only (str.splitlines also breaks at U+0085, U+2028, ... inside names)
    lines = text.replace("\r\n", "\n").replace("\r", "\n").split("\n")
    start = 0
    while start < len(lines) and (not lines[start].strip() or lines[start].lstrip().startswith("#")):
        start += 1
    if start >= len(lines):
        raise FileFormatError(f"{name}: the file is empty")
    head_line = lines[start]
    delim = ","
    for d in (",", ";", "\t"):
        if d in head_line:
            delim = d
            break
    try:
        rows = list(csv.reader(lines[start:], delimiter=delim))
    except csv.Error as e:
        raise FileFormatError(f"{name}: not a readable CSV file ({e})") from None
    header = [split_header_cell(c) for c in rows[0]]
    if len(header) < 2:
        raise FileFormatError(
            f"{name}: expected a time column and at least one channel column, the header "
            f"has {len(header)} column(s)")
    # a second header row of units ("s","N",...), as some tools export, when the names
    # carry no [units]
    if len(rows) > 1 and len(rows[1]) == len(header) and not any(u for _, u in header) \
            and any(c.strip() for c in rows[1]) and not any(_is_number(c) for c in rows[1]):
        header = [(nm, u.strip().strip("[]").strip()) for (nm, _), u in zip(header, rows[1],
                                                                           strict=True)]
        start += 1
        rows = rows[1:]
    # decimal commas (spreadsheets in many locales write "0,5" with ";" separators)
    if delim == ";" and _decimal_comma(rows[1:]):
        lines = lines[:start + 1] + [ln.replace(",", ".") for ln in lines[start + 1:]]
        rows = [rows[0]] + [[c.replace(",", ".") for c in r] for r in rows[1:]]
    body = [r for r in rows[1:] if any(c.strip() for c in r)]
    if len(body) < 2:
        raise FileFormatError(
            f"{name}: {len(body)} data row(s); at least two are needed to know the sample "
            "interval")
    ncol = len(header)
    try:  # fast path: numpy's C parser; _parse_cells explains what is wrong otherwise
        data = np.loadtxt(lines[start + 1:], delimiter=delim, dtype=np.float64, ndmin=2,
                          comments=None)
        if data.shape != (len(body), ncol) or not np.all(np.isfinite(data)):
            raise ValueError("check cell by cell")
    except ValueError:
        data = _parse_cells(name, body, header, start)
    t = data[:, 0]
    dt = (t[-1] - t[0]) / (len(t) - 1)
    if not dt > 0:
        raise FileFormatError(f"{name}: the time column does not increase")
    dev = np.abs(t - (t[0] + dt * np.arange(len(t))))
    if dev.max() > SPACING_RTOL * dt:
        k = int(np.argmax(dev))
        raise FileFormatError(
            f"{name}: the time column is not equally spaced: t = {float(t[k])!r} s at line "
            f"{start + 2 + k} is {float(dev[k]):.3g} s off the grid of step {float(dt)!r} s")
    t0 = float(t[0])
    chans = []
    for j, (nm, un) in enumerate(header[1:], start=1):
        if not nm:
            nm = f"column_{j + 1}"
        chans.append(Channel(name=nm, units=un, dt=dt, data=data[:, j], t0=t0,
                             meta={"title": nm, "source": name, "format": "csv"}))
    try:
        return ChannelSet(chans, name=path.stem, meta={"source": name, "format": "csv"})
    except ValueError as e:
        raise FileFormatError(f"{name}: {e}") from None


def _is_number(cell: str) -> bool:
    try:
        float(cell.replace(",", "."))
    except ValueError:
        return False
    return True


def _decimal_comma(rows: list[list[str]]) -> bool:
    """Whether the first data rows write decimals with a comma (``0,5``) and never a point."""
    cells = [c.strip() for r in rows[:20] for c in r if c.strip()]
    return any("," in c for c in cells) and not any("." in c for c in cells)


def _parse_cells(name: str, body: list[list[str]], header: list[tuple[str, str]],
                 start: int) -> np.ndarray:
    """Convert the data rows cell by cell, naming the first bad cell."""
    ncol = len(header)
    data = np.empty((len(body), ncol))
    for i, r in enumerate(body):
        line_no = start + 2 + i
        if len(r) != ncol:
            raise FileFormatError(
                f"{name}: line {line_no} has {len(r)} columns, the header has {ncol}")
        for j, cell in enumerate(r):
            try:
                v = float(cell)
            except ValueError:
                raise FileFormatError(
                    f"{name}: line {line_no}, column {header[j][0]!r}: {cell!r} is not a "
                    "number") from None
            if not np.isfinite(v):
                raise FileFormatError(
                    f"{name}: line {line_no}, column {header[j][0]!r}: {cell!r} is not finite")
            data[i, j] = v
    return data
