"""``vmast demo --out DIR``: a synthetic event, the drive-file pipeline, accuracy against truth.

1. Generates a synthetic event with exact ground truth (:func:`vmast.synthetic.make_event`)
   and writes it to ``DIR/event/`` (DAC files in g, ``vehicle.toml``, ``truth/``).
2. Reads the event back from those files, as a user's event would be read, and runs the
   drive-file pipeline (:func:`vmast.drivefile.make_drive_file`) with the chosen preset.
3. Prints the accuracy against the truth (:func:`vmast.synthetic.accuracy`: drive
   displacement error band-passed 2–50 Hz per channel, mean and worst; roll, pitch, yaw
   error band-passed 1–15 Hz; the largest change of a mount-to-mount distance), and writes
   ``DIR/drive/synthetic_drive.rsp`` and ``DIR/accuracy.json``.
4. When the shaking and fatigue modules are available, shakes the PF 2.4 powertrain
   (``examples/pf24/powertrain.toml``, built in when that file is not at hand, or
   ``--powertrain``) with the drive file and prints the
   mount-load fatigue table; the loads go to ``DIR/loads/synthetic_loads.rsp``.

``--generate-only`` stops after step 1.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import tempfile
from pathlib import Path
from typing import Any

from vmast.cli._common import format_table, note_first_compile, progress_bar
from vmast.errors import InputError, VmastError

EVENT_NAME = "synthetic"
PRESETS = ("accurate", "thesis")


#: The PF 2.4 powertrain on its basic bushings (thesis Table 6.1), identical to
#: ``examples/pf24/powertrain.toml`` (a test checks it); used when that file is not at hand.
DEFAULT_POWERTRAIN: dict[str, Any] = {
    "name": "PF 2.4 basic", "mass_kg": 244.0, "cm_mm": [-223.0, 25.0, 145.0],
    "inertia_kg_mm2": {"xx": 19.062e6, "yy": 9.324e6, "zz": 16.234e6, "xy": -1.510e6,
                       "yz": 0.272e6, "xz": 2.417e6},
    "mounts": {m: {"location_mm": loc, "stiffness_n_per_mm": [2000.0] * 3,
                   "damping_n_s_per_mm": [15.0] * 3}
               for m, loc in (("A", [-182.0, -453.0, 370.0]), ("B", [-200.0, 492.0, 391.0]),
                              ("C", [184.0, -131.0, -86.0]))},
}


def default_powertrain_path() -> Path | None:
    """``examples/pf24/powertrain.toml`` of a source checkout, if present."""
    p = Path(__file__).resolve().parents[2] / "examples" / "pf24" / "powertrain.toml"
    return p if p.is_file() else None


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser(
        "demo", help="synthetic event with known truth -> drive file -> accuracy (and loads)",
        description="Generate a synthetic event whose drive file is known exactly (thesis "
                    "4.3.1), run the drive-file pipeline on it and print the error against "
                    "the truth; then shake the PF 2.4 powertrain and print its mount-load "
                    "fatigue table.")
    p.add_argument("--out", required=True, metavar="DIR", help="output folder")
    p.add_argument("--duration", type=float, default=60.0, metavar="S",
                   help="event length [s] (default 60)")
    p.add_argument("--fs", type=float, default=512.0, metavar="HZ",
                   help="sample rate [Hz] (default 512)")
    p.add_argument("--rotation-deg", type=float, default=1.0, metavar="DEG",
                   help="peak roll, pitch and yaw [deg] (default 1)")
    p.add_argument("--translation-mm", type=float, default=2.0, metavar="MM",
                   help="peak reference-point translation per axis [mm] (default 2)")
    p.add_argument("--flex-mm", type=float, default=0.05, metavar="MM",
                   help="peak frame flexibility at each accelerometer [mm] (default 0.05)")
    p.add_argument("--dc-coupled", action="store_true",
                   help="accelerometers also read gravity (+1 g on z when still)")
    p.add_argument("--gyro", action="store_true",
                   help="also generate angular-rate channels (10, 11, 12 in deg/s), which the "
                        "pipeline then uses for the body rates")
    p.add_argument("--no-noise", action="store_true",
                   help="exact readings: no noise, bias, tone or drift")
    p.add_argument("--preset", choices=PRESETS, default="accurate",
                   help="drive-file preset (default accurate)")
    p.add_argument("--seed", type=int, default=0, help="random seed (default 0)")
    p.add_argument("--powertrain", metavar="TOML",
                   help="powertrain file for the shaking step (default examples/pf24)")
    p.add_argument("--no-shake", action="store_true", help="skip shaking and fatigue")
    p.add_argument("--generate-only", action="store_true",
                   help="only write the synthetic event and its truth")
    p.add_argument("--json", action="store_true", help="print the results as JSON")
    p.set_defaults(func=run)


def _pct(v: float | None) -> str:
    return "n/a" if v is None or not math.isfinite(v) else f"{100.0 * v:.3f} %"


def _mark(ok: bool | None) -> str:
    return "" if ok is None else ("ok" if ok else "MISSED")


def _write_json(path: Path, obj: Any) -> None:
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "w", encoding="utf-8") as fh:
            json.dump(obj, fh, indent=2, default=str)
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def accuracy_table(acc: dict) -> str:
    """The accuracy dict of :func:`vmast.synthetic.accuracy` as a printable table."""
    t, ok = acc["targets"], acc["meets_targets"]
    lo, hi = acc["drive"]["band_hz"]
    rows = [[f"drive {k}", _pct(v), "", ""] for k, v in acc["drive"]["per_channel"].items()]
    rows.append(["drive mean", _pct(acc["drive"]["mean"]), f"<= {_pct(t['drive_mean'])}",
                 _mark(ok.get("drive_mean"))])
    rows.append([f"drive worst ({acc['drive']['worst_channel']})", _pct(acc["drive"]["worst"]),
                 f"<= {_pct(t['drive_worst'])}", _mark(ok.get("drive_worst"))])
    if acc.get("euler"):
        elo, ehi = acc["euler"]["band_hz"]
        for k in ("roll", "pitch", "yaw"):
            rows.append([f"{k} ({elo:g}-{ehi:g} Hz)", _pct(acc["euler"][k]), f"<= {_pct(t[k])}",
                         _mark(ok.get(k))])
    dc = acc["distance_change_mm"]
    rows.append(["mount distance change", f"{dc['max_result']:.4f} mm",
                 f"<= {t['distance_change_mm']:g} mm", _mark(ok.get("distance_change_mm"))])
    rows.append(["  (truth)", f"{dc['max_truth']:.4f} mm", "", ""])
    table = format_table(rows, [f"error vs truth (drive {lo:g}-{hi:g} Hz)", "value",
                                "target", ""])
    return table


def fatigue_rows(table: list[dict]) -> list[list[str]]:
    return [[r["channel"], r["units"], f"{r['cycles']:g}", f"{r['max_range']:.4g}",
             f"{r['pseudo_damage']:.4g}", f"{r['rms']:.4g}", f"{r['max']:.4g}",
             f"{r['min']:.4g}"] for r in table]


def run_demo(out: str | Path, *, duration_s: float = 60.0, fs_hz: float = 512.0,
             rotation_deg: float = 1.0, translation_mm: float = 2.0, flex_mm: float = 0.05,
             dc_coupled: bool = False, noise: bool = True, gyro: bool = False,
             preset: str = "accurate",
             seed: int = 0, powertrain: str | Path | None = None, shake: bool = True,
             generate_only: bool = False, progress=None) -> dict:
    """Everything ``vmast demo`` does, returning the results (JSON-able dict).

    Keys: ``event_dir``, ``params``; unless ``generate_only``: ``preset``, ``accuracy``
    (:func:`vmast.synthetic.accuracy`), ``report`` (the drive-file report), ``files``;
    with shaking: ``fatigue`` (rows of :func:`vmast.fatigue.fatigue_table`) and
    ``shake_summary``; ``skipped`` lists steps that were not available.
    """
    from vmast.io import read_event, write_rpc3
    from vmast.synthetic import accuracy, make_event, write_event

    prog = progress or (lambda f, m="": None)
    if preset not in PRESETS:
        raise InputError(f"--preset must be one of {', '.join(PRESETS)}, got {preset!r}")
    if not generate_only:
        try:
            from vmast.drivefile import make_drive_file
        except ImportError as e:
            raise VmastError("the drive-file pipeline (vmast.drivefile.make_drive_file) is not "
                             f"available in this installation ({e}); use --generate-only") from None
    pt_cfg = None
    skipped: list[str] = []
    if shake and not generate_only:
        try:
            from vmast.fatigue import FatigueSettings, fatigue_table
            from vmast.shaking import shake as shake_fn
        except ImportError:
            skipped.append("shaking/fatigue (modules not available)")
            shake = False
        else:
            from vmast.config import load_powertrain
            pt_path = Path(powertrain) if powertrain else default_powertrain_path()
            pt_cfg = (load_powertrain(pt_path) if pt_path is not None
                      else load_powertrain(DEFAULT_POWERTRAIN, name="<PF 2.4 powertrain>"))

    out = Path(out)
    prog(0.0, "generating the synthetic event")
    ev = make_event(duration_s=duration_s, fs_hz=fs_hz, rotation_deg=rotation_deg,
                    translation_mm=translation_mm, flex_mm=flex_mm, noise=noise,
                    dc_coupled=dc_coupled, gyro=gyro, seed=seed)
    if pt_cfg is not None:
        from vmast.config import check_compatible
        check_compatible(ev.vehicle, pt_cfg, vehicle_name="synthetic vehicle",
                         powertrain_name=str(powertrain or "powertrain"))
    out.mkdir(parents=True, exist_ok=True)
    event_dir = write_event(out / "event", ev, name=EVENT_NAME)
    result: dict[str, Any] = {"event_dir": str(event_dir), "params": ev.params,
                              "skipped": skipped}
    if generate_only:
        prog(1.0, "done")
        return result

    from vmast.config import load_vehicle
    prog(0.1, "reading the event back")
    event = read_event(event_dir, name=EVENT_NAME)
    vehicle = load_vehicle(event_dir / "vehicle.toml")

    def sub(lo: float, hi: float):
        return lambda f, m="": prog(lo + (hi - lo) * max(0.0, min(1.0, f)), m)

    res = make_drive_file(event, vehicle, preset=preset,
                          progress=sub(0.15, 0.55 if shake else 0.95))
    euler = res.arrays.get("euler") if getattr(res, "arrays", None) else None
    acc = accuracy(res.drive, euler, ev)
    (out / "drive").mkdir(exist_ok=True)
    drive_path = out / "drive" / f"{EVENT_NAME}_drive.rsp"
    write_rpc3(drive_path, res.drive, time_type="DRIVE")
    result.update(preset=preset, accuracy=acc, report=res.report,
                  files={"event": str(event_dir), "drive": str(drive_path)})
    if shake and pt_cfg is not None:
        prog(0.55, "shaking the powertrain")
        sr = shake_fn(res.drive, pt_cfg, progress=sub(0.55, 0.95))
        forces = sr.loads.select([k for k in sr.loads.names if k.startswith("F_")])
        result["fatigue"] = fatigue_table(forces, FatigueSettings())
        result["shake_summary"] = sr.summary
        (out / "loads").mkdir(exist_ok=True)
        loads_path = out / "loads" / f"{EVENT_NAME}_loads.rsp"
        write_rpc3(loads_path, sr.loads)
        result["files"]["loads"] = str(loads_path)
    acc_path = out / "accuracy.json"
    _write_json(acc_path, {k: v for k, v in result.items() if k != "shake_summary"})
    result["files"]["accuracy"] = str(acc_path)
    prog(1.0, "done")
    return result


def run(args: argparse.Namespace) -> int:
    if not args.generate_only:
        note_first_compile("demo")
    with progress_bar("demo") as progress:
        res = run_demo(args.out, duration_s=args.duration, fs_hz=args.fs,
                       rotation_deg=args.rotation_deg, translation_mm=args.translation_mm,
                       flex_mm=args.flex_mm, dc_coupled=args.dc_coupled,
                       noise=not args.no_noise, gyro=args.gyro, preset=args.preset,
                       seed=args.seed,
                       powertrain=args.powertrain, shake=not args.no_shake,
                       generate_only=args.generate_only, progress=progress)
    if args.json:
        print(json.dumps({k: v for k, v in res.items() if k != "shake_summary"}, indent=2,
                         default=str))
        return 0
    p = res["params"]
    print(f"synthetic event: {p['duration_s']:g} s at {p['fs_hz']:g} Hz, peak rotations "
          f"{p['rotation_deg'][0]:g} deg, peak translations {p['translation_mm'][0]:g} mm, "
          f"flexibility {p['flex_mm']:g} mm, noise {'on' if p['noise'] else 'off'}, "
          f"{'DC-coupled' if p['dc_coupled'] else 'AC-coupled'}"
          f"{', gyros' if p['gyro'] else ''}, seed {p['seed']}")
    print(f"written to {res['event_dir']}")
    if "accuracy" not in res:
        return 0
    print()
    print(f"drive file ({res['preset']} preset) against the exact truth:")
    print(accuracy_table(res["accuracy"]))
    te = (res.get("report") or {}).get("thesis_error")
    if isinstance(te, (int, float)):
        print(f"thesis error (Eq. 4.9, a weak measure): {te:.4f}")
    if "fatigue" in res:
        print()
        print("PF 2.4 mount loads, rainflow fatigue (k = 5, ref = 1 N, range, half residue):")
        print(format_table(fatigue_rows(res["fatigue"]),
                           ["channel", "units", "cycles", "largest range", "pseudo-damage",
                            "rms", "max", "min"]))
    for s in res.get("skipped", []):
        print(f"skipped: {s}")
    print()
    print(f"results: {res['files'].get('accuracy')}")
    return 0
