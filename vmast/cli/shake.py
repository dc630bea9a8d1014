"""``vmast shake DRIVE --powertrain PT.toml --out OUT_DIR``: powertrain mount loads and motion
from a drive file (dynamic shaking, thesis Chapter 5).

Writes ``<name>_loads.rsp``, ``<name>_motion.rsp``, ``<name>_loads.mat``,
``<name>_motion.mat`` and ``<name>_shake.json`` into OUT_DIR; all files appear together or
not at all (written to a temporary folder, then moved). ``<name>`` is the event name: the
drive's name without the ``_drive`` that ``vmast drivefile`` appends, so
``lap_cpg010_drive.rsp`` gives ``lap_cpg010_loads.rsp`` (what ``vmast schedule`` reads).
"""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import shutil
import sys
import tempfile
from pathlib import Path

from vmast.cli._common import format_table, note_first_compile, progress_bar
from vmast.config import load_powertrain
from vmast.errors import ConfigError
from vmast.io import Channel, discover_events, read_event, read_timeseries, write_mat, write_rpc3
from vmast.shaking import shake
from vmast.shaking.simulate import INITS, METHODS, half_shaft_torque


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser(
        "shake", help="powertrain mount loads and motion from a drive file",
        description="Simulate the rigid powertrain on its bushings driven by a drive file "
                    "(channels <mount>_x/y/z in mm, global) and write bushing loads and "
                    "deflections, powertrain motion and a JSON summary.")
    p.add_argument("drive", metavar="DRIVE",
                   help="drive file: RPC III (.rsp/.drv/.tim/.rpc), .mat, .npz, .csv or a "
                        "folder of DAC files")
    p.add_argument("--powertrain", required=True, metavar="PT.toml", help="powertrain file")
    p.add_argument("--event-dir", metavar="DIR",
                   help="event (folder of DAC files or an RPC III file) holding the half-shaft "
                        "torque channels named in the powertrain file's [half_shaft]")
    p.add_argument("--method", choices=METHODS, default="accurate",
                   help="integrator: accurate (ETDRK4, exact linear part; RK4 with dynamic "
                        "mounts), rk4 (classical RK4, automatic sub-steps), heun (the thesis's "
                        "ODE2 at the sample step); default: accurate")
    p.add_argument("--init", choices=INITS, default="static",
                   help="initial state (default: static equilibrium)")
    p.add_argument("--out", required=True, metavar="OUT_DIR", help="output folder")
    p.add_argument("--name", help="output name prefix (default: the drive's name without a "
                                  "trailing _drive, i.e. the event name)")
    p.set_defaults(func=run)


def _torque(event_dir: str, pt, drive_name: str, n: int) -> Channel:
    if pt.half_shaft is None:
        raise ConfigError("--event-dir was given but the powertrain file has no [half_shaft] "
                          "section naming the torque channels")
    path = Path(event_dir)
    name = None
    if path.is_dir():
        events = discover_events(path)
        if len(events) > 1 and any(e.name == drive_name for e in events):
            name = drive_name
    ev = read_event(path, name=name) if name else read_event(path)
    return half_shaft_torque(ev, pt)


def event_name(drive_name: str) -> str:
    """The event a drive file belongs to: ``"lap_cpg010_drive"`` -> ``"lap_cpg010"``."""
    stem = drive_name.removesuffix("_drive")
    return stem or drive_name


def _compiled_ahead(pt) -> bool:
    """Whether this powertrain's shake runs kernels compiled ahead of time (`vmast aot`):
    the module is there and the model has no dynamic mount states (their kernels are
    compiled at first use)."""
    from vmast.shaking import _aot
    from vmast.shaking.model import build_model
    try:
        return _aot.loaded() and not build_model(pt).dyn.active
    except Exception:       # shake() itself reports a bad model
        return False


def run(args: argparse.Namespace) -> int:
    pt = load_powertrain(args.powertrain)
    drive = read_timeseries(args.drive)
    src = Path(args.drive)
    name = args.name or event_name(drive.name or src.stem)
    torque = None
    if args.event_dir:
        torque = _torque(args.event_dir, pt, name, drive.n)
    elif pt.half_shaft is not None:
        print(f"vmast shake: warning: {args.powertrain} names half-shaft torque channels but no "
              "--event-dir was given; simulating without half-shaft torque", file=sys.stderr)
    if not _compiled_ahead(pt):
        note_first_compile("shake")
    with progress_bar(f"shake {name}") as prog:
        res = shake(drive, pt, method=args.method, init=args.init, torque=torque,
                    progress=prog)
    summary = dict(res.summary)
    peak = summary["settings"].get("frame_side_rotation_peak_deg")
    if summary["settings"].get("rotational_reference") == "fixed" and peak and peak > 0.1:
        print(f"vmast shake: note: the drive's frame side rotates by up to {peak:.2g}° and the "
              "rotational bushings twist against a non-rotating frame side "
              "(rotational_reference = \"fixed\", the thesis's MotionView sliders); "
              "\"chassis\" measures them against the chassis (docs/shaking.md)",
              file=sys.stderr)
    summary["inputs"] = {"drive": str(src), "powertrain": str(args.powertrain),
                         "event_dir": args.event_dir}
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    files = {
        f"{name}_loads.rsp": lambda p: write_rpc3(p, res.loads),
        f"{name}_motion.rsp": lambda p: write_rpc3(p, res.motion),
        f"{name}_loads.mat": lambda p: write_mat(p, res.loads),
        f"{name}_motion.mat": lambda p: write_mat(p, res.motion),
        f"{name}_shake.json": lambda p: p.write_text(json.dumps(summary, indent=2),
                                                      encoding="utf-8"),
    }
    tmp = Path(tempfile.mkdtemp(dir=out, prefix=f".{name}.shake-"))
    try:
        for fn, write in files.items():
            write(tmp / fn)
        for fn in files:
            os.replace(tmp / fn, out / fn)
    finally:
        with contextlib.suppress(OSError):
            shutil.rmtree(tmp)
    st = summary["channels"]
    rows = [[k, st[k]["units"], f"{st[k]['min']:.4g}", f"{st[k]['max']:.4g}",
             f"{st[k]['rms']:.4g}"] for k in res.loads.names if k.startswith("F_")]
    print(format_table(rows, ["channel", "units", "min", "max", "rms"]))
    print(f"{args.method}, init {args.init}, {drive.n} samples at {drive.fs:g} Hz, "
          f"{summary['runtime_s']:.2f} s; wrote {', '.join(files)} to {out}")
    return 0
