"""``vmast mount fit`` and ``vmast mount test``: dynamic mount models from bushing tests, and the
virtual bushing rig (``docs/mounts.md``).

``vmast mount fit TEST.csv [MORE.csv …] --axis z [--maxwell N] [--slip M] [--hydro]
[--static-rate K] [--holdout A] [--preload P] [--mount NAME] --out MOUNT.toml`` writes the
fitted ``[mounts.<m>.dynamic.<axis>]`` / ``hydro`` / ``static`` tables, a JSON fit report and
an HTML plot beside it.

``vmast mount test MOUNT.toml --mount A --axis z --freq 1,2,5 --amp 0.1,0.5 [--json OUT]``
simulates the displacement-controlled sine test through the shake's force code and prints
|K*| and δ (and the closed-form K* of the linear model for comparison).
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np
import tomli_w

from vmast.cli._common import format_table
from vmast.errors import InputError
from vmast.mounts.data import table_from_files
from vmast.mounts.files import load_mount_axes
from vmast.mounts.fit import fit_mount
from vmast.mounts.plot import fit_figure
from vmast.mounts.rig import sine_test


def _floats(text: str, what: str) -> list[float]:
    try:
        vals = [float(v) for v in text.split(",") if v.strip()]
    except ValueError:
        raise InputError(f"--{what}: expected comma-separated numbers, got {text!r}") from None
    if not vals or any(not (np.isfinite(v) and v > 0) for v in vals):
        raise InputError(f"--{what}: expected positive numbers, got {text!r}")
    return vals


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser("mount", help="fit dynamic mount models to bushing tests; "
                                            "virtual bushing rig",
                              description="Dynamic mount models (Maxwell branches, slip "
                                          "elements, hydromount fluid column) per mount axis.")
    sub = p.add_subparsers(dest="mount_command", metavar="SUBCOMMAND")
    f = sub.add_parser("fit", help="fit a mount-axis model to a bushing test",
                       description="Fit static rate, viscous damping, Maxwell branches, slip "
                                   "elements and (--hydro) a fluid branch to a test table "
                                   "(frequency_hz, amplitude_mm, stiffness_n_per_mm, "
                                   "loss_angle_deg[, preload_n]) or to sine-test time histories "
                                   "(time_s, displacement_mm, force_n; one file per point).")
    f.add_argument("tests", nargs="+", metavar="TEST.csv", help="test table or sine-test files")
    f.add_argument("--axis", required=True, choices=["x", "y", "z"], help="mount-frame axis")
    f.add_argument("--maxwell", type=int, default=3, metavar="N",
                   help="Maxwell branches (default 3)")
    f.add_argument("--slip", type=int, default=0, metavar="M",
                   help="slip elements (default 0; needs two or more amplitudes)")
    f.add_argument("--hydro", action="store_true", help="fit a hydromount fluid branch")
    f.add_argument("--static-rate", type=float, metavar="K",
                   help="fix the static rate [N/mm] (e.g. from the quasi-static loop)")
    f.add_argument("--holdout", type=float, metavar="A",
                   help="leave amplitude A [mm] out of the fit and report its prediction")
    f.add_argument("--preload", type=float, metavar="P",
                   help="fit the rows of preload P [N] (when the table holds several)")
    f.add_argument("--mount", default="A", metavar="NAME", help="mount name in the output")
    f.add_argument("--out", required=True, metavar="MOUNT.toml", help="fitted mount tables")
    f.add_argument("--report", metavar="FIT.json",
                   help="fit report (default: MOUNT.fit.json beside --out)")
    f.add_argument("--plot", metavar="FIT.html",
                   help="fit plot (default: MOUNT.fit.html beside --out)")
    f.add_argument("--no-simulate", action="store_true",
                   help="report closed-form errors instead of the virtual rig's (faster)")
    f.set_defaults(func=run_fit)
    t = sub.add_parser("test", help="virtual bushing rig: simulated sine test of a mount axis",
                       description="Displacement-controlled sine test x = A sin 2πft of one "
                                   "mount axis through the shake's force code: steady state, "
                                   "first harmonic over whole cycles; |K*|, loss angle, loop "
                                   "energy.")
    t.add_argument("mountfile", metavar="MOUNT.toml", help="mount file or powertrain file")
    t.add_argument("--mount", required=True, metavar="NAME")
    t.add_argument("--axis", required=True, choices=["x", "y", "z"])
    t.add_argument("--freq", required=True, metavar="F1,F2,…", help="frequencies [Hz]")
    t.add_argument("--amp", required=True, metavar="A1,A2,…", help="peak amplitudes [mm]")
    t.add_argument("--steps-per-cycle", type=int, default=512, metavar="N")
    t.add_argument("--json", metavar="OUT", help="also write the results as JSON")
    t.set_defaults(func=run_test)
    p.set_defaults(func=lambda a: (p.print_help(), 2)[1])


def run_fit(args: argparse.Namespace) -> int:
    files = [(str(pth), Path(pth).read_bytes()) for pth in args.tests]
    table = table_from_files(files, preload_n=args.preload)
    res = fit_mount(table, n_maxwell=args.maxwell, n_slip=args.slip, hydro=args.hydro,
                    static_rate_n_per_mm=args.static_rate, holdout_amplitude_mm=args.holdout,
                    simulate=not args.no_simulate, axis=args.axis)
    out = Path(args.out)
    stem = out.with_suffix("")
    rep_path = Path(args.report) if args.report else stem.with_name(stem.name + ".fit.json")
    plot_path = Path(args.plot) if args.plot else stem.with_name(stem.name + ".fit.html")
    res.report["mount"] = args.mount
    head = (f"# fitted by vmast mount fit from {table.source} (axis {args.axis}); "
            f"report {rep_path.name}\n")
    out.write_text(head + tomli_w.dumps(res.tables(args.mount, args.axis)), encoding="utf-8")
    rep_path.write_text(json.dumps(res.report, indent=2), encoding="utf-8")
    _write_plot(plot_path, fit_figure(res.report, res.model))
    _print_fit(res.report)
    print(f"wrote {out}, {rep_path}, {plot_path}")
    return 0


def _write_plot(path: Path, fig: dict) -> None:
    import plotly.io as pio

    html = pio.to_html(fig, include_plotlyjs=True, full_html=True,
                       default_width="100%", default_height="760px")
    path.write_text(html, encoding="utf-8")


def _print_fit(rep: dict) -> None:
    p = rep["parameters"]
    print(f"{rep['source']}: axis {rep['axis']}, {rep['fitted_points']} points fitted; static "
          f"{p['static_rate_n_per_mm']:.4g} N/mm, viscous {p['damping_n_s_per_mm']:.4g} N·s/mm")
    for i, b in enumerate(p.get("dynamic", {}).get("maxwell", [])):
        print(f"  Maxwell {i + 1}: {b['stiffness_n_per_mm']:.4g} N/mm, "
              f"{b['damping_n_s_per_mm']:.4g} N·s/mm (τ {rep['relaxation_times_ms'][i]:.3g} ms)")
    for j, e in enumerate(p.get("dynamic", {}).get("slip", [])):
        print(f"  slip {j + 1}: {e['stiffness_n_per_mm']:.4g} N/mm, {e['max_force_n']:.4g} N "
              f"(slips at {rep['slip_deflections_mm'][j]:.3g} mm)")
    if "hydro" in p:
        h = p["hydro"]
        print(f"  hydro: {h['stiffness_n_per_mm']:.4g} N/mm, {h['mass_kg']:.4g} kg, "
              f"{h['damping_n_s_per_mm']:.4g} N·s/mm (fluid column "
              f"{rep['fluid_natural_frequency_hz']:.3g} Hz)")
    rows = []
    for label, errs in (("fit", rep["errors"]), ("held out", rep.get("heldout_errors") or {})):
        for a in errs.get("per_amplitude", []):
            rows.append([label, f"{a['amplitude_mm']:g}", str(a["points"]),
                         f"{a['rms_stiffness_error_pct']:.3f}",
                         f"{a['worst_stiffness_error_pct']:+.3f}",
                         f"{a['rms_loss_angle_error_deg']:.3f}",
                         f"{a['worst_loss_angle_error_deg']:+.3f}"])
    print(format_table(rows, ["rows", "A [mm]", "points", "RMS |K*| [%]", "worst |K*| [%]",
                              "RMS δ [deg]", "worst δ [deg]"]))


def run_test(args: argparse.Namespace) -> int:
    axes = load_mount_axes(args.mountfile)
    if args.mount not in axes:
        raise InputError(f"{args.mountfile}: no mount {args.mount!r} (mounts: "
                         f"{', '.join(axes)})")
    model = axes[args.mount][args.axis]
    freqs = _floats(args.freq, "freq")
    amps = _floats(args.amp, "amp")
    pts = []
    rows = []
    for a in amps:
        for f in freqs:
            r = sine_test(model, f, a, steps_per_cycle=args.steps_per_cycle)
            K = complex(model.complex_stiffness(f))
            d = r.to_dict()
            d.update(linear_stiffness_n_per_mm=abs(K),
                     linear_loss_angle_deg=float(np.degrees(np.angle(K))))
            pts.append(d)
            rows.append([f"{f:g}", f"{a:g}", f"{r.stiffness_n_per_mm:.4f}",
                         f"{r.loss_angle_deg:.4f}", f"{r.storage_n_per_mm:.4f}",
                         f"{r.loss_n_per_mm:.4f}", f"{r.loop_energy_n_mm:.5g}",
                         f"{abs(K):.4f}", f"{np.degrees(np.angle(K)):.4f}"])
    print(f"{args.mountfile}: mount {args.mount}, axis {args.axis}: virtual sine test "
          "(steady state, first harmonic)")
    print(format_table(rows, ["f [Hz]", "A [mm]", "|K*| [N/mm]", "δ [deg]", "K' [N/mm]",
                              "K'' [N/mm]", "loop [N·mm]", "linear |K*|", "linear δ"]))
    if args.json:
        Path(args.json).write_text(json.dumps({"mount": args.mount, "axis": args.axis,
                                               "source": str(args.mountfile), "points": pts},
                                              indent=2), encoding="utf-8")
    return 0
