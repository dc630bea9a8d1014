"""``vmast info FILE...``: channels and statistics of time-history files.

For each file (DAC, RPC III, MAT, CSV, NPZ or a folder of DAC files) prints one table
row per channel: its id (the name a vehicle file's channel map uses: the DAC file-name
suffix, the RPC III channel name), its title (the DAC header's channel title), units, samples, sample rate [Hz], mean, standard deviation
(N−1), minimum, maximum and RMS. ``--json`` prints the same as JSON.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from vmast.cli._common import format_table
from vmast.errors import InputError
from vmast.io import ChannelSet, discover_events, read_event, read_timeseries

HEADER = ["id", "title", "units", "samples", "rate [Hz]", "mean", "std", "min", "max", "rms"]


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser(
        "info", help="list the channels and statistics of time-history files",
        description="Print, per channel, name, units, samples, sample rate, mean, standard "
                    "deviation, min, max and RMS of DAC, RPC III (.rsp/.drv/.tim/.rpc), "
                    ".mat, .csv and .npz files or folders of DAC files.")
    p.add_argument("files", nargs="+", metavar="FILE", help="time-history file or folder")
    p.add_argument("--json", action="store_true", help="print JSON instead of tables")
    p.set_defaults(func=run)


def _title(c: dict) -> str:
    t = str(c.get("title") or "")
    return t if t else "-"


def _num(x: float) -> str:
    return f"{x:.6g}"


def describe(path: str | Path) -> list[dict]:
    """JSON-able summaries of one time-history file, or of every event in a folder."""
    path = Path(path)
    if path.is_dir():
        events = discover_events(path)
        if not events:
            raise InputError(f"{path}: no DAC or RPC III files found")
        return [_summary(f"{path}/{e.name}" if e.kind == "dac" else str(e.files[0]),
                         read_event(e)) for e in events]
    cs = read_timeseries(path)
    if path.suffix.lower() == ".dac" and len(cs.channels) == 1:
        # one DAC file: its id is the file-name suffix, as when its folder is read
        from vmast.io import split_event_filename

        ch = cs.channels[0]
        cid = split_event_filename(path.name)[1]
        meta = dict(ch.meta, title=ch.meta.get("title") or ch.name)
        cs = ChannelSet([ch.with_data(ch.data, name=cid)], name=cs.name, meta=cs.meta)
        cs.channels[0].meta = meta
    return [_summary(str(path), cs)]


def _summary(label: str, cs: ChannelSet) -> dict:
    chans = []
    for ch in cs.channels:
        st = ch.stats()
        chans.append({"name": ch.name, "units": ch.units, "samples": ch.n, "rate_hz": ch.fs,
                      "t0_s": ch.t0, "title": ch.meta.get("title", ch.name), **st})
    return {"file": label, "name": cs.name, "format": cs.meta.get("format") or
            cs.meta.get("kind", ""), "channels": chans}


def run(args: argparse.Namespace) -> int:
    summaries = [s for f in args.files for s in describe(f)]
    if args.json:
        json.dump(summaries if len(summaries) > 1 else summaries[0], sys.stdout, indent=2)
        sys.stdout.write("\n")
        return 0
    for i, s in enumerate(summaries):
        if i:
            print()
        n = len(s["channels"])
        print(f"{s['file']}: {s['format']}, {n} channel{'s' if n != 1 else ''}")
        rows = [[c["name"], _title(c), c["units"], str(c["samples"]), _num(c["rate_hz"]), _num(c["mean"]),
                 _num(c["std"]), _num(c["min"]), _num(c["max"]), _num(c["rms"])]
                for c in s["channels"]]
        print(format_table(rows, HEADER, left=2))
    return 0
