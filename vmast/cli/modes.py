"""``vmast modes PT.toml [--json]``: natural frequencies, mode shapes, kinetic-energy
decoupling and torque-roll axis of the powertrain mount system about its static equilibrium.
"""

from __future__ import annotations

import argparse
import json

from vmast.cli._common import format_table
from vmast.config import load_powertrain
from vmast.shaking import modes
from vmast.shaking.modal import DIRECTIONS


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser(
        "modes", help="natural frequencies and decoupling of the powertrain mount system",
        description="The six natural frequencies and mode shapes of the rigid powertrain on "
                    "its bushings, linearised about the static equilibrium under gravity; the "
                    "kinetic-energy distribution of each mode over x, y, z, rx, ry, rz "
                    "(decoupling %); the torque-roll axis and its angle to the closest "
                    "rotation-dominated mode's rotation axis.")
    p.add_argument("powertrain", metavar="PT.toml", help="powertrain file")
    p.add_argument("--json", action="store_true", help="print JSON instead of tables")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    pt = load_powertrain(args.powertrain)
    res = modes(pt)
    d = res.to_dict()
    if args.json:
        print(json.dumps(d, indent=2))
        return 0
    rows = []
    for m in d["modes"]:
        zeta = f"{m['damping_ratio']:.3f}" + (" overdamped" if m.get("overdamped") else "")
        rows.append([str(m["mode"]), f"{m['frequency_hz']:.2f}", zeta,
                     m["dominant"], *(f"{m['energy_percent'][k]:.1f}" for k in DIRECTIONS),
                     f"{m['tra_angle_deg']:.1f}"])
    print(f"{pt.name or args.powertrain}: modes about the static equilibrium "
          f"(gravity {res.equilibrium['gravity_m_per_s2']:g} m/s²)")
    print("f: undamped natural frequency; zeta: damping ratio (>= 1: overdamped, no "
          "oscillation)")
    if d.get("mount_stiffness"):
        print(d["mount_stiffness"]["method"])
    print(format_table(rows, ["mode", "f [Hz]", "zeta", "dominant",
                              *(f"{k} [%]" for k in DIRECTIONS), "TRA angle [deg]"]))
    shape_rows = [[str(m["mode"]), f"{m['frequency_hz']:.2f}",
                   *(f"{v:+.4f}" for v in m["shape"]["translation_mm"]),
                   *(f"{v:+.4f}" for v in m["shape"]["rotation_deg"])] for m in d["modes"]]
    print()
    print("mode shapes at the centre of mass (unit modal mass: mm and deg per √kg)")
    print(format_table(shape_rows, ["mode", "f [Hz]", "x [mm]", "y [mm]", "z [mm]", "rx [deg]",
                                    "ry [deg]", "rz [deg]"]))
    print()
    tra = d["torque_roll_axis"]
    v = ", ".join(f"{c:.4f}" for c in tra["direction"])
    print(f"torque-roll axis (P frame): ({v}); closest mode {tra['closest_mode']} "
          f"at {tra['angle_deg']:.1f}°")
    return 0
