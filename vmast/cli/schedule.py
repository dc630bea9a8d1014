"""``vmast schedule SCHEDULE.toml --loads DIR``: schedule damage and damage-equivalent loads.

DIR holds the ``<event>_loads.rsp`` files ``vmast shake`` writes; every event of the schedule
must have one there (other files are ignored). Prints per channel the schedule pseudo-damage,
the damage-equivalent load (DEL, in the channel's units, for ``N_eq`` cycles) and each event's
share of the damage. ``--vs-loads DIR2`` (a second design's loads for the same events) adds
the ratios DIR / DIR2 of DEL and damage. ``--json OUT`` writes
``{"schedule", "settings", "equivalent_cycles", "loads", "channels": {...}}`` (and ``"vs"``).
Method: ``docs/fatigue.md`` ("Duty-cycle schedules").
"""

from __future__ import annotations

import argparse
from pathlib import Path

from vmast.cli._common import format_table, progress_bar
from vmast.cli.fatigue import _g, _split, _write_json
from vmast.errors import InputError
from vmast.fatigue import (
    MEASURES,
    RESIDUES,
    FatigueSettings,
    Schedule,
    ScheduleResult,
    load_schedule,
    schedule_damage,
    schedule_ratios,
)
from vmast.io import ChannelSet, read_timeseries

LOADS_SUFFIX = "_loads.rsp"


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser(
        "schedule", help="schedule damage and damage-equivalent loads over a duty cycle",
        description="Combine the loads of the events of a duty-cycle schedule (events x "
                    "repeats) into a schedule pseudo-damage, a damage-equivalent load "
                    "DEL = ref (D / N_eq)^(1/k) and per-event damage shares per channel.")
    p.add_argument("schedule", metavar="SCHEDULE.toml", help="schedule file")
    p.add_argument("--loads", required=True, metavar="DIR",
                   help="folder of <event>_loads.rsp files (as vmast shake writes them)")
    p.add_argument("--vs-loads", metavar="DIR2",
                   help="a second design's loads folder: adds the ratios DIR / DIR2")
    p.add_argument("--channels", metavar="NAMES",
                   help="comma-separated channel names (default: all channels of the first "
                        "event's loads)")
    p.add_argument("--k", type=float, default=5.0, help="S-N exponent k (default 5)")
    p.add_argument("--ref", type=float, default=1.0,
                   help="reference range/amplitude, in the channels' units (default 1)")
    p.add_argument("--measure", choices=MEASURES, default="range",
                   help="damage and DEL from cycle range or amplitude = range/2 "
                        "(default range)")
    p.add_argument("--residue", choices=RESIDUES, default="half",
                   help="residue as half cycles (ASTM 5.4.4) or repeating history (5.4.5)")
    p.add_argument("--gate", type=float, default=0.0,
                   help="hysteresis gate in the channels' units (default 0)")
    p.add_argument("--json", metavar="OUT", help="write the results as JSON to OUT ('-' = stdout)")
    p.set_defaults(func=run)


def read_schedule_loads(folder: str | Path, schedule: Schedule, *,
                        option: str = "--loads") -> tuple[dict[str, ChannelSet], dict[str, str]]:
    """The ``<event>_loads.rsp`` of every event of ``schedule`` in ``folder``.

    Returns ``({event: loads}, {event: file})``; a missing folder or file is an
    :class:`InputError` naming it and the event.
    """
    d = Path(folder)
    if not d.is_dir():
        raise InputError(f"{option} {folder}: not a folder (give the folder holding the "
                         f"<event>{LOADS_SUFFIX} files vmast shake writes)")
    loads: dict[str, ChannelSet] = {}
    files: dict[str, str] = {}
    missing = []
    for i, ev in enumerate(schedule.events):
        path = d / f"{ev.event}{LOADS_SUFFIX}"
        if not path.is_file():
            missing.append(f"events[{i}].event = {ev.event!r} ({path.name})")
            continue
        loads[ev.event] = read_timeseries(path)
        files[ev.event] = str(path)
    if missing:
        have = sorted(p.name for p in d.glob(f"*{LOADS_SUFFIX}"))
        raise InputError(f"{option} {folder}: no loads for {'; '.join(missing)} of schedule "
                         f"{schedule.source or schedule.name}; the folder has "
                         f"{', '.join(have) or f'no *{LOADS_SUFFIX} files'}")
    return loads, files


def _pct(x: float | None) -> str:
    return "n/a" if x is None else f"{x:.1f}"


def _table(res: ScheduleResult) -> str:
    events = res.schedule.event_names
    header = ["channel", "units", "damage", "DEL", "N_eq", *[f"% {e}" for e in events]]
    n_eq = f"{res.equivalent_cycles:.3g}"
    rows = []
    for name, ch in res.channels.items():
        rows.append([name, ch.units, _g(ch.damage, ".4e"), _g(ch.equivalent_load), n_eq,
                     *[_pct(ch.shares[e]) for e in events]])
    return format_table(rows, header)


def run(args: argparse.Namespace) -> int:
    settings = FatigueSettings(k=args.k, ref=args.ref, measure=args.measure,
                               residue=args.residue, gate=args.gate)
    sched = load_schedule(args.schedule)
    names = _split(args.channels, "--channels") if args.channels else None

    # everything is read and computed before anything is printed or written
    with progress_bar("schedule") as progress:
        progress(0.0, f"reading {args.loads}")
        loads, files = read_schedule_loads(args.loads, sched)
        progress(0.3, "counting")
        res = schedule_damage(loads, sched, settings, channels=names)
        vs = None
        if args.vs_loads:
            progress(0.5, f"reading {args.vs_loads}")
            loads2, files2 = read_schedule_loads(args.vs_loads, sched, option="--vs-loads")
            progress(0.7, "counting")
            res2 = schedule_damage(loads2, sched, settings, channels=res.names)
            vs = (res2, files2, schedule_ratios(res, res2))
        progress(1.0, "done")

    doc = res.to_dict()
    doc["loads"] = files
    if vs is not None:
        res2, files2, ratios = vs
        doc["vs"] = {**res2.to_dict(), "loads": files2, "ratios": ratios}
    if args.json:
        _write_json(args.json, doc)
        if args.json == "-":
            return 0

    units = {ch.units for ch in res.channels.values()}
    line = settings.describe(next(iter(units)) if len(units) == 1 else "")
    print(f"schedule: {sched.name} ({args.schedule}), combine {sched.combine}, "
          f"{len(sched.events)} events, {sched.total_repeats:g} repeats in all")
    print(f"settings: {line}")
    what = "amplitude" if settings.measure == "amplitude" else "range"
    print(f"DEL: the constant {what} doing the schedule damage in N_eq = "
          f"{sched.equivalent_cycles:g} cycles, in the channel's units; % = each event's "
          "share of the damage")
    print()
    print(f"{args.loads}")
    print(_table(res))
    if vs is not None:
        res2, _, ratios = vs
        print()
        print(f"{args.vs_loads}")
        print(_table(res2))
        print()
        print(f"ratios {args.loads} / {args.vs_loads} (same schedule and settings)")
        rows = [[name, res[name].units, _g(res[name].equivalent_load),
                 _g(res2[name].equivalent_load), _g(r["del"], ".3f"), _g(r["damage"], ".3f")]
                for name, r in ratios.items()]
        print(format_table(rows, ["channel", "units", "DEL", "DEL vs", "DEL ratio",
                                  "damage ratio"]))
    return 0
