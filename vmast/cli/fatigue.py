"""``vmast fatigue FILE...``: rainflow fatigue numbers per channel, optionally against a test.

For each file (DAC, RPC III, MAT, CSV, NPZ or a folder of DAC files) prints a table like
thesis Table 6.5: per channel the number of cycles (half cycles count ½), the largest
range and the pseudo-damage ``D = Σ n (S / ref)^k`` under the printed settings.
``--vs TEST_FILE`` compares simulated channels with test channels (same names, or
``--map SIM=TEST,...``): pseudo-damage, RMS, max and min ratios (sim / test), normalised
RMS error and correlation coefficient. ``--json OUT`` writes everything, with the
settings and the PSD / rainflow-histogram overlay data, to ``OUT`` (``-`` for stdout).
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
import tempfile
from pathlib import Path

from vmast.cli._common import ProgressFn, format_table, progress_bar
from vmast.errors import InputError
from vmast.fatigue import MEASURES, RESIDUES, FatigueSettings, correlate, fatigue_table
from vmast.io import (
    Channel,
    ChannelSet,
    EventSource,
    discover_events,
    read_event,
    read_timeseries,
)

HEADER = ["channel", "units", "cycles", "largest range", "pseudo-damage", "rms", "max", "min"]
VS_HEADER = ["sim", "test", "D sim", "D test", "D ratio", "RMS ratio", "max ratio",
             "min ratio", "NRMSE", "r"]


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser(
        "fatigue", help="rainflow counts and pseudo-damage per channel (and vs a test)",
        description="Rainflow-count (ASTM E1049-85) every channel of the files and print "
                    "cycles, largest range and pseudo-damage D = sum n (S/ref)^k. With "
                    "--vs, also the sim/test ratios (thesis 6.2.2).")
    p.add_argument("files", nargs="+", metavar="FILE",
                   help="time-history file (.dac .rsp .drv .tim .rpc .mat .csv .npz) or "
                        "folder (a table per event in it)")
    p.add_argument("--channels", metavar="NAMES",
                   help="comma-separated channel names to use (default: all)")
    p.add_argument("--k", type=float, default=5.0, help="S-N exponent k (default 5)")
    p.add_argument("--ref", type=float, default=1.0,
                   help="reference range/amplitude, in the channels' units (default 1)")
    p.add_argument("--measure", choices=MEASURES, default="range",
                   help="damage from cycle range or amplitude = range/2 (default range)")
    p.add_argument("--residue", choices=RESIDUES, default="half",
                   help="residue as half cycles (ASTM 5.4.4) or repeating history (5.4.5)")
    p.add_argument("--gate", type=float, default=0.0,
                   help="hysteresis gate in the channels' units: smaller excursions are "
                        "ignored (default 0)")
    p.add_argument("--vs", metavar="TEST_FILE",
                   help="test (measured) file to compare the channels with")
    p.add_argument("--map", metavar="SIM=TEST,...",
                   help="pairs of simulated and test channel names (default: same names)")
    p.add_argument("--resample", action="store_true",
                   help="resample test channels to the simulation's rate when rates differ")
    p.add_argument("--json", metavar="OUT", help="write the results as JSON to OUT ('-' = stdout)")
    p.set_defaults(func=run)


def _split(text: str, what: str) -> list[str]:
    items = [t.strip() for t in text.split(",")]
    if not items or any(not t for t in items):
        raise InputError(f"{what}: empty name in {text!r}")
    return items


def _parse_map(text: str) -> list[tuple[str, str]]:
    pairs = []
    for item in _split(text, "--map"):
        sim, sep, test = item.partition("=")
        if not sep or not sim.strip() or not test.strip():
            raise InputError(f"--map: expected SIM=TEST, got {item!r}")
        pairs.append((sim.strip(), test.strip()))
    return pairs


def _select(cs: ChannelSet, names: list[str] | None, label: str) -> ChannelSet:
    if names is None:
        return cs
    missing = [n for n in names if n not in cs]
    if missing:
        raise InputError(f"{label}: no channel {', '.join(map(repr, missing))}; "
                         f"available: {', '.join(map(repr, cs.names))}")
    return cs.select(names)


def _g(x: float | None, fmt: str | None = None) -> str:
    """A number for the table: ``fmt`` if given, else 4 significant digits in fixed point
    (no exponent) from 0.001 to 1e7 — forces in N read as 57126, not 5.713e+04."""
    if x is None:
        return "n/a"
    if fmt is not None:
        return format(x, fmt)
    a = abs(x)
    if a == 0.0:
        return "0"
    if a < 1e-3 or a >= 1e7:
        return f"{x:.4e}"
    return f"{x:.{max(0, 3 - math.floor(math.log10(a)))}f}"


def _finite(obj):
    """JSON-safe copy: non-finite floats become None."""
    if isinstance(obj, float):
        return obj if math.isfinite(obj) else None
    if isinstance(obj, dict):
        return {k: _finite(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [_finite(v) for v in obj]
    return obj


def _write_json(out: str, doc: dict) -> None:
    text = json.dumps(_finite(doc), indent=2, allow_nan=False) + "\n"
    if out == "-":
        sys.stdout.write(text)
        return
    path = Path(out)
    fd, tmp = tempfile.mkstemp(dir=path.parent if str(path.parent) else ".",
                               prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "w", encoding="utf-8") as fh:
            fh.write(text)
        os.replace(tmp, path)
    except BaseException:
        try:
            os.unlink(tmp)
        except OSError:
            pass
        raise


def _events_of(f: str) -> list[EventSource] | None:
    """The events of a folder that holds several (``None`` for a file or one event)."""
    path = Path(f)
    if not path.is_dir():
        return None
    events = discover_events(path)
    return events if len(events) > 1 else None


def _read_inputs(f: str) -> list[tuple[str, ChannelSet]]:
    """``(label, channels)`` of a file, or of every event in a folder (as ``vmast info``)."""
    try:
        return [(str(f), read_timeseries(f))]
    except InputError:
        events = _events_of(f)
        if events is None:
            raise
    return [(f"{Path(f) / e.name}" if e.kind == "dac" else str(e.files[0]), read_event(e))
            for e in events]


def _read_test(f: str) -> ChannelSet:
    try:
        return read_timeseries(f)
    except InputError:
        events = _events_of(f)
        if events is None:
            raise
    raise InputError(f"{f}: holds {len(events)} events ({', '.join(e.name for e in events)}); "
                     "--vs takes one event: an RPC III, MAT, CSV or NPZ file or a folder of one "
                     "event's DAC files")


def _find(sets: list[tuple[str, ChannelSet]], name: str, role: str) -> tuple[str, Channel]:
    hits = [(label, cs[name]) for label, cs in sets if name in cs]
    if not hits:
        avail = sorted({n for _, cs in sets for n in cs.names})
        raise InputError(f"no {role} channel {name!r}; available: {', '.join(map(repr, avail))}")
    if len(hits) > 1:
        raise InputError(f"{role} channel {name!r} is in several files: "
                         f"{', '.join(h[0] for h in hits)}")
    return hits[0]


def _compute(args: argparse.Namespace, settings: FatigueSettings, names: list[str] | None,
             pairs: list[tuple[str, str]] | None, progress: ProgressFn):
    """Read, count and compare; returns (sims, tables, comparisons)."""
    n_steps = 2 * len(args.files) + (1 if args.vs else 0) + (len(pairs) if pairs else 0)
    done = 0

    def step(message: str) -> None:
        nonlocal done
        done += 1
        progress(done / max(n_steps, done + 1), message)

    read: list[tuple[str, ChannelSet]] = []
    for f in args.files:
        progress(done / n_steps, f"reading {Path(f).name}")
        read += _read_inputs(f)
        step(f"read {Path(f).name}")
    sims: list[tuple[str, ChannelSet]] = []
    for label, cs in read:
        if names is not None and len(read) > 1:
            keep = [n for n in names if n in cs]
            if keep:  # files/events without any of the channels are left out
                sims.append((label, cs.select(keep)))
        else:
            sims.append((label, _select(cs, names, label)))
    if names is not None and len(read) > 1:
        found = {n for _, cs in sims for n in cs.names}
        missing = [n for n in names if n not in found]
        if missing:
            raise InputError(f"--channels: no channel {', '.join(map(repr, missing))} in "
                             f"{', '.join(args.files)}")
    tables = []
    for label, cs in sims:
        tables.append((label, cs, fatigue_table(cs, settings)))
        step(f"counted {Path(label).name}")

    comparisons: list[dict] = []
    if args.vs:
        test = _read_test(args.vs)
        step(f"read {Path(args.vs).name}")
        if pairs is None:
            common = [n for _, cs in sims for n in cs.names if n in test]
            if not common:
                raise InputError(f"{args.vs}: no channel names in common with the simulated "
                                 f"channels; give pairs with --map SIM=TEST,...")
            pairs = [(n, n) for n in common]
        n_steps = done + len(pairs)
        for sim_name, test_name in pairs:
            sim_file, sim_ch = _find(sims, sim_name, "simulated")
            test_ch = _select(test, [test_name], str(args.vs))[test_name]
            res = correlate(sim_ch, test_ch, settings, resample=args.resample)
            comparisons.append({"sim_file": sim_file, "test_file": str(args.vs), **res})
            step(f"compared {sim_name}")
    progress(1.0, "done")
    return sims, tables, comparisons


def run(args: argparse.Namespace) -> int:
    settings = FatigueSettings(k=args.k, ref=args.ref, measure=args.measure,
                               residue=args.residue, gate=args.gate)
    names = _split(args.channels, "--channels") if args.channels else None
    pairs = _parse_map(args.map) if args.map else None
    if pairs is not None and not args.vs:
        raise InputError("--map needs --vs TEST_FILE")

    # compute everything first: nothing is printed or written if any file fails; a
    # progress bar on a terminal (reading, counting and comparing: one step per file,
    # per channel table and per pair)
    with progress_bar("fatigue") as progress:
        sims, tables, comparisons = _compute(args, settings, names, pairs, progress)

    doc = {"settings": settings.to_dict(),
           "files": [{"file": label, "name": cs.name, "fs_hz": cs.fs if len(cs) else None,
                      "n_samples": cs.n if len(cs) else 0, "channels": rows}
                     for label, cs, rows in tables],
           "comparisons": comparisons}
    if args.json:
        _write_json(args.json, doc)
        if args.json == "-":
            return 0

    units = {r["units"] for _, _, rows in tables for r in rows}
    one_unit = len(units) == 1
    line = settings.describe(next(iter(units)) if one_unit else "")
    if not one_unit:
        line += " (ref and gate in each channel's units)"
    print(f"settings: {line}")
    for label, cs, rows in tables:
        print()
        head = f"{label}"
        if len(cs):
            head += f"  ({cs.fs:g} Hz, {cs.n} samples, {cs.duration:g} s)"
        print(head)
        print(format_table([[r["channel"], r["units"], f"{r['cycles']:g}",
                             _g(r["max_range"]), _g(r["pseudo_damage"], ".3e"),
                             _g(r["rms"]), _g(r["max"]), _g(r["min"])] for r in rows], HEADER))
    if comparisons:
        print()
        print(f"simulation vs test ({args.vs}); ratios are sim / test")
        vs_rows = []
        for c in comparisons:
            r = c["ratios"]
            vs_rows.append([c["sim"]["channel"], c["test"]["channel"],
                         _g(c["sim"]["pseudo_damage"], ".3e"),
                         _g(c["test"]["pseudo_damage"], ".3e"),
                         _g(r["pseudo_damage"], ".3f"), _g(r["rms"], ".3f"),
                         _g(r["max"], ".3f"), _g(r["min"], ".3f"), _g(c["nrmse"], ".3f"),
                         _g(c["correlation"], ".3f")])
        print(format_table(vs_rows, VS_HEADER))
        for c in comparisons:
            for w in c["warnings"]:
                print(f"warning: {w}", file=sys.stderr)
    return 0
