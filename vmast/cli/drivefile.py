"""``vmast drivefile``: drive files from measured (or synthetic) accelerations.

Per event writes ``<event>_drive.rsp`` (RPC III, TIME_TYPE DRIVE, floating point, the
mount displacements in mm, then the additional locations' ``<name>_x, _y, _z`` [mm]), ``<event>_drive.mat``, ``<event>_drive_<channel>.dac`` and the
report ``<event>_drive.json``; with additional chassis locations in the vehicle file also
``<event>_locations.mat`` and ``<event>_loc_<location>_<axis>.dac``. Each event's files are
written to a temporary folder and moved into place only when all of them are complete.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import shutil
import sys
import tempfile
from pathlib import Path
from typing import Any

from vmast.cli._common import format_table, note_first_compile, progress_bar
from vmast.errors import InputError, VmastError

HELP = "generate drive files (mount displacements) from accelerometer events"


def register(subparsers: Any) -> None:
    p = subparsers.add_parser(
        "drivefile", help=HELP,
        description=HELP + ". " + (__doc__ or "").split("\n\n")[1].replace("``", ""),
        formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("event_dir", metavar="EVENT_DIR",
                   help="folder of DAC/RPC III event files (or one event file)")
    p.add_argument("--vehicle", required=True, metavar="VEHICLE.toml", help="vehicle file")
    p.add_argument("--params", metavar="PARAMS.toml",
                   help="processing-parameters file (overrides its preset's values)")
    p.add_argument("--preset", choices=["thesis", "accurate"],
                   help="parameter preset (default: the params file's, else accurate)")
    p.add_argument("--event", metavar="NAME",
                   help="process only this event (default: every event in the folder)")
    p.add_argument("--out", required=True, metavar="OUT_DIR", help="output folder")
    p.add_argument("--location", action="append", default=[], metavar="NAME=X,Y,Z[:A=r,B=r]",
                   help="an additional chassis location [mm] with flexibility ratios per "
                        "accelerometer (thesis Eq. 4.10), e.g. 'sub=300,0,-50:C=1'; repeatable; "
                        "adds to the vehicle file's [locations]")
    p.set_defaults(func=run)


def parse_location(text: str) -> tuple[str, dict[str, Any]]:
    """``NAME=X,Y,Z[:A=r,B=r,...]`` → (name, {"location_mm": [...], "flex_ratios": {...}})."""
    try:
        name, rest = text.split("=", 1)
        coords, _, ratios = rest.partition(":")
        xyz = [float(v) for v in coords.split(",")]
        flex = {}
        for item in filter(None, ratios.split(",")):
            k, v = item.split("=", 1)
            flex[k.strip()] = float(v)
    except ValueError:
        raise InputError(f"--location {text!r}: expected NAME=X,Y,Z[:A=ratio,B=ratio,...] "
                         f"(mm, ratios in [0, 1])") from None
    if not name.strip() or len(xyz) != 3:
        raise InputError(f"--location {text!r}: expected a name and three coordinates [mm]")
    return name.strip(), {"location_mm": xyz, "flex_ratios": flex}


def _json_safe(obj: Any) -> Any:
    if isinstance(obj, float):
        return obj if math.isfinite(obj) else None
    if isinstance(obj, dict):
        return {str(k): _json_safe(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_json_safe(v) for v in obj]
    return obj


def file_hashes(source: Any) -> list[dict[str, str]]:
    """SHA-256 of every input file of one event (an ``EventSource`` or a file path)."""
    import hashlib
    files = getattr(source, "files", None) or [source]
    out = []
    for f in files:
        h = hashlib.sha256()
        with open(f, "rb") as fh:
            for block in iter(lambda: fh.read(1 << 20), b""):
                h.update(block)
        out.append({"file": Path(f).name, "sha256": h.hexdigest()})
    return out


def _add_file_hashes(report: dict[str, Any], hashes: list[dict[str, str]]) -> None:
    """The input files' hashes: a list, and per channel the hash of its source file."""
    report["input_files"] = hashes
    by_name = {h["file"]: h["sha256"] for h in hashes}
    for row in report.get("inputs", []):
        src = Path(str(row.get("source", ""))).name
        if src in by_name:
            row["file_sha256"] = by_name[src]


def write_outputs(result: Any, out_dir: Path, event_name: str) -> list[str]:
    """Write one event's drive-file outputs atomically; returns the file names."""
    from vmast.drivefile import drive_with_locations
    from vmast.io import write_dac, write_mat, write_rpc3

    out_dir.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{event_name}_drive.", dir=out_dir))
    try:
        names: list[str] = []
        stem = f"{event_name}_drive"
        locs = result.arrays.get("locations")
        # the drive file proper carries the additional locations after the mount channels,
        # so that torque rods following them can be shaken from it
        full = drive_with_locations(result)
        write_rpc3(tmp / f"{stem}.rsp", full, time_type="DRIVE", data_type="float")
        names.append(f"{stem}.rsp")
        write_mat(tmp / f"{stem}.mat", full)
        names.append(f"{stem}.mat")
        for ch in result.drive.channels:
            write_dac(tmp / f"{stem}_{ch.name}.dac", ch)
            names.append(f"{stem}_{ch.name}.dac")
        if locs is not None:
            write_mat(tmp / f"{event_name}_locations.mat", locs)
            names.append(f"{event_name}_locations.mat")
            for ch in locs.channels:
                write_dac(tmp / f"{event_name}_loc_{ch.name}.dac", ch)
                names.append(f"{event_name}_loc_{ch.name}.dac")
        report = dict(result.report)
        report["outputs"] = names + [f"{stem}.json"]
        (tmp / f"{stem}.json").write_text(
            json.dumps(_json_safe(report), indent=2, allow_nan=False) + "\n", encoding="utf-8")
        names.append(f"{stem}.json")
        for nm in names:
            os.replace(tmp / nm, out_dir / nm)
        return names
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


def run(args: argparse.Namespace) -> int:
    from vmast.config import load_params, load_vehicle, params_for_preset
    from vmast.drivefile import make_drive_file
    from vmast.io import discover_events, read_event

    vehicle = load_vehicle(args.vehicle)
    note_first_compile("drivefile")
    if args.location:
        data = vehicle.model_dump()
        for text in args.location:
            name, loc = parse_location(text)
            data["locations"][name] = loc
        vehicle = load_vehicle(data, name=f"{args.vehicle} + --location")
    params = (load_params(args.params, preset=args.preset) if args.params
              else params_for_preset(args.preset))
    src = Path(args.event_dir)
    out = Path(args.out)
    if src.is_dir():
        events = discover_events(src)
        if args.event is not None:
            events = [e for e in events if e.name == args.event]
            if not events:
                found = ", ".join(e.name for e in discover_events(src)) or "none"
                raise InputError(f"{src}: no event {args.event!r} (found: {found})")
        if not events:
            raise InputError(f"{src}: no DAC or RPC III event files found")
        sources: list[Any] = list(events)
    elif src.exists():
        sources = [src]
    else:
        raise InputError(f"{src}: no such folder or file")

    rows: list[list[str]] = []
    failed = 0
    for k, s in enumerate(sources):
        label = getattr(s, "name", None) or Path(s).stem
        try:
            with progress_bar(f"{label} ({k + 1}/{len(sources)})") as progress:
                event = read_event(s, name=args.event if not src.is_dir() else None)
                res = make_drive_file(event, vehicle, params, progress=progress)
                _add_file_hashes(res.report, file_hashes(s))
                name = event.name or label
                progress(1.0, "writing")
                write_outputs(res, out, name)
        except (VmastError, OSError, ValueError) as e:
            if len(sources) == 1:
                raise
            failed += 1
            print(f"vmast drivefile: error: event {label}: {e}", file=sys.stderr)
            continue
        r = res.report
        me = r["max_euler_deg"]
        rows.append([name, r["preset"], f"{r['thesis_error']:.4f}",
                     f"{me['roll']:.2f}/{me['pitch']:.2f}/{me['yaw']:.2f}",
                     f"{r['max_relative_displacement_mm']:.3f}",
                     str(len(r["warnings"]))])
        for w in r["warnings"]:
            print(f"vmast drivefile: warning: {name}: {w}", file=sys.stderr)
    if rows:
        print(format_table(rows, ["event", "preset", "Eq.4.9 error", "max roll/pitch/yaw °",
                                  "max relative mm", "warnings"]))
        print(f"wrote {len(rows)} drive file(s) to {out}")
    return 2 if failed else 0
