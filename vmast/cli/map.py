"""``vmast map EVENT --vehicle V.toml``: which channels are accelerometers A, B, C × x, y, z.

Reads the event (a folder of DAC files, one DAC file of it, or an RPC III file), says
whether the vehicle file's channel map fits it, prints the suggested map (from titles and
ids, ``vmast.quality.readiness.suggest_mapping``) and what is missing. ``--write OUT.toml``
writes the vehicle file with the suggested map (geometry unchanged).
"""

from __future__ import annotations

import argparse
from pathlib import Path

from vmast.cli._common import format_table
from vmast.config import dump_toml, load_vehicle
from vmast.io import read_event
from vmast.quality.readiness import (
    acceleration_unit,
    apply_mapping,
    channel_infos,
    event_readiness,
    suggest_mapping,
    vehicle_problems,
)


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser(
        "map", help="suggest the accelerometer channel map of an event",
        description="Check an event's channels against a vehicle file and suggest which "
                    "channel is x, y, z of each accelerometer (from titles and ids).")
    p.add_argument("event", metavar="EVENT_DIR",
                   help="folder of DAC files (or one of its files, or an RPC III file)")
    p.add_argument("--vehicle", required=True, metavar="V.toml", help="vehicle file")
    p.add_argument("--event-name", metavar="NAME",
                   help="event to pick when the folder holds several")
    p.add_argument("--write", metavar="OUT.toml",
                   help="write the vehicle file with the suggested map")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    cs = read_event(args.event, name=args.event_name)
    vehicle = load_vehicle(args.vehicle)
    infos = channel_infos(cs.channels)
    label = Path(args.vehicle).name
    st = event_readiness(infos, {label: vehicle})
    print(f"event {cs.name!r}: {len(infos)} channels, status: {st.status}")
    for r in st.reasons:
        print(f"  {r}")
    print()
    rows = [[c.id, c.title or "-", c.units or "-",
             "yes" if acceleration_unit(c.units) else "no"] for c in infos]
    print(format_table(rows, ["id", "title", "units", "acceleration"], left=2))
    print()
    probs = vehicle_problems(infos, vehicle)
    if probs:
        print(f"{label} does not fit this event:")
        for p in probs:
            print(f"  {p}")
    else:
        print(f"{label} maps this event: nothing to change")
    sug = suggest_mapping(infos, accelerometers=list(vehicle.accelerometers))
    print()
    print(f"suggested map (from {sug.basis}):")
    rows = []
    by_id = {c.id: c for c in infos}
    for acc, m in sug.accelerometers.items():
        for axis, cid, pol, unit in zip("xyz", m["channels"], m["polarity"], m["units"],
                                        strict=True):
            c = by_id[cid]
            rows.append([f"{acc} {axis}", cid, c.title or "-", unit, f"{pol:+d}"])
    if rows:
        print(format_table(rows, ["accelerometer", "id", "title", "units", "polarity"],
                           left=3))
    if sug.missing:
        print(f"missing: no channel found for {', '.join(sug.missing)}")
    for n in sug.notes:
        print(f"note: {n}")
    if args.write:
        if sug.missing:
            print(f"not written: {args.write} would miss {', '.join(sug.missing)}")
            return 1
        mapped = apply_mapping(vehicle, {k: {kk: v for kk, v in m.items() if kk != "titles"}
                                         for k, m in sug.accelerometers.items()})
        not_acc = [cid for m in sug.accelerometers.values() for cid in m["channels"]
                   if acceleration_unit(by_id[cid].units) is None]
        if not_acc:
            print(f"not written: channel(s) {', '.join(not_acc)} are not accelerations")
            return 1
        from vmast.io._util import atomic_write_bytes

        atomic_write_bytes(args.write, dump_toml(mapped).encode())
        print(f"wrote {args.write}")
    return 0 if not sug.missing else 1
