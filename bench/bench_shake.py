"""Benchmark of the dynamic shaking time loop (``vmast.shaking``).

Target (issue 4): a 200 s drive file at 512 Hz, linear bushings (PF 2.4 basic): at most 0.3 s with
``heun`` and 2 s with ``accurate`` on one core, compile time excluded and reported separately.

Target (issue 10, mount geometry): a 200 s ``accurate`` shake with inclined mounts, a coupled
mount and a torque rod takes at most 1.3× the time of the diagonal model (PF 2.4 basic) on the
same drive; ``--geometry`` measures both in one run and prints the ratio (wall time of the time
loop, and per integrator step since the two mount systems may need different sub-step counts).

Run: ``.venv/bin/python bench/bench_shake.py [--seconds 200] [--repeat 5]``. Prints the first-call
time (numba compilation or cache load), then the median and spread of the time-loop wall time
(``Simulation.seconds``) and of the whole ``shake()`` call (static equilibrium, linearisation,
spline, packaging included; wall and CPU time: on a shared, loaded machine the CPU time is the
fairer figure), per method and powertrain file. Numba is limited to one thread.
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import time
from pathlib import Path

os.environ.setdefault("NUMBA_NUM_THREADS", "1")

import numpy as np  # noqa: E402
from scipy.signal import butter, sosfiltfilt  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from vmast.config import load_powertrain  # noqa: E402
from vmast.io import ChannelSet  # noqa: E402
from vmast.shaking import shake  # noqa: E402

NAMES = [f"{m}_{a}" for m in "ABC" for a in "xyz"]


def drive(seconds: float, fs: float = 512.0, seed: int = 0) -> ChannelSet:
    n = int(seconds * fs)
    rng = np.random.default_rng(seed)
    d = sosfiltfilt(butter(4, 50.0, fs=fs, output="sos"), rng.standard_normal((n, 9)), axis=0)
    d *= 2.0 / d.std()
    return ChannelSet.from_array(d, NAMES, "mm", 1.0 / fs, name="bench")


def cold_compile() -> None:
    """First call in a fresh process with an empty numba cache: the compile time."""
    import subprocess
    import tempfile
    code = ("import time; c=time.process_time(); w=time.perf_counter(); "
            "import sys; sys.path.insert(0, 'bench'); import bench_shake as b; from vmast.config import load_powertrain; "
            "from vmast.shaking import shake; "
            "pt=load_powertrain('examples/pf24/powertrain.toml'); d=b.drive(0.5); "
            "shake(d, pt); shake(d, pt, method='heun'); "
            "print(f'cold compile (empty numba cache): wall {time.perf_counter()-w:.1f} s, "
            "CPU {time.process_time()-c:.1f} s')")
    with tempfile.TemporaryDirectory() as tmp:
        env = dict(os.environ, NUMBA_CACHE_DIR=tmp, PYTHONPATH=str(ROOT))
        subprocess.run([sys.executable, "-c", code], cwd=ROOT, env=env, check=True)


def compare(seconds: float, powertrain: str) -> None:
    """Markdown table: heun vs accurate per channel on the synthetic event's truth drive."""
    from vmast.synthetic import make_event
    ev = make_event(duration_s=seconds, seed=0)
    drv = ev.truth_drive
    pt = load_powertrain(powertrain)
    a = shake(drv, pt)
    h = shake(drv, pt, method="heun")
    rms_d = ", ".join(f"{c.name} {c.stats()['rms']:.2f}" for c in drv.channels)
    print(f"drive: vmast.synthetic truth drive, {seconds:g} s at {drv.fs:g} Hz, seed 0 "
          f"(RMS mm: {rms_d}); powertrain {pt.name}; accurate with "
          f"{a.summary['settings']['substeps_per_sample']} steps per sample "
          f"({a.summary['settings']['integrator'].split(' (')[0]})\n")
    print("| channel | units | RMS accurate | RMS heun | RMS ratio heun/accurate | "
          "NRMS difference [%] | peak accurate | peak heun |")
    print("|---|---|---:|---:|---:|---:|---:|---:|")
    for cs_a, cs_h in ((a.loads, h.loads), (a.motion, h.motion)):
        for k in cs_a.names:
            x, y = cs_a[k].data, cs_h[k].data
            ra, rh = np.sqrt(np.mean(x * x)), np.sqrt(np.mean(y * y))
            ac = np.sqrt(np.mean((x - x.mean()) ** 2))
            nrms = 100 * np.sqrt(np.mean((x - y) ** 2)) / ac
            pa, ph = x[np.argmax(np.abs(x))], y[np.argmax(np.abs(y))]
            print(f"| {k} | {cs_a[k].units} | {ra:.4g} | {rh:.4g} | {rh / ra:.4f} | "
                  f"{nrms:.2f} | {pa:.4g} | {ph:.4g} |")


def compare_reference(seconds: float) -> None:
    """Markdown table: rotational bushings against a fixed or the chassis frame side
    (``rotational_reference``), nonlinear example, vs the basic model, on the truth drive."""
    from vmast.synthetic import make_event
    drv = make_event(duration_s=seconds, seed=0).truth_drive
    nl = load_powertrain(ROOT / "examples/pf24/powertrain-nonlinear.toml")
    runs = {"fixed": shake(drv, nl),
            "chassis": shake(drv, nl.model_copy(update={"rotational_reference": "chassis"})),
            "basic": shake(drv, load_powertrain(ROOT / "examples/pf24/powertrain.toml"))}
    peak = runs["fixed"].summary["settings"]["frame_side_rotation_peak_deg"]
    print(f"drive: vmast.synthetic truth drive, {seconds:g} s at {drv.fs:g} Hz, seed 0; "
          f"frame-side rotation up to {peak:.2f} deg\n")
    print("| channel | `fixed` RMS / peak | `chassis` RMS / peak | basic model (no rotational "
          "stiffness) RMS / peak |")
    print("|---|---:|---:|---:|")
    for k in ("F_A_z", "F_B_z", "F_C_z", "F_C_x", "M_A_y", "pitch", "roll"):
        cells = []
        for r in runs.values():
            cs = r.loads if k in r.loads else r.motion
            if k not in cs:
                cells.append("—")
                continue
            x = cs[k].data
            cells.append(f"{np.sqrt(np.mean(x * x)):.4g} / {np.abs(x).max():.4g}")
        units = (runs["fixed"].loads if k in runs["fixed"].loads else runs["fixed"].motion)[k].units
        print(f"| {k} [{units}] | " + " | ".join(cells) + " |")


def geometry_powertrain() -> dict:
    """PF 2.4 with three inclined mounts (one of them with a coupled 3×3 rate matrix) and a
    torque rod R, rates of the basic model's magnitude."""
    import tomllib
    d = tomllib.loads((ROOT / "examples/pf24/powertrain.toml").read_text())
    d["name"] = "PF 2.4 inclined + coupled + rod"
    d["mounts"]["A"].update(axes_deg=[0.0, 30.0, 0.0],
                            stiffness_n_per_mm=[1500.0, 1800.0, 2500.0])
    b = d["mounts"]["B"]
    b.pop("stiffness_n_per_mm")
    b.pop("damping_n_s_per_mm")
    b.update(axes_deg=[15.0, -10.0, 5.0],
             stiffness_matrix_n_per_mm=[[2000.0, 150.0, 0.0], [150.0, 1800.0, 200.0],
                                        [0.0, 200.0, 2400.0]],
             damping_matrix_n_s_per_mm=[[15.0, 1.0, 0.0], [1.0, 15.0, 1.0], [0.0, 1.0, 15.0]])
    d["mounts"]["C"].update(axes_deg=[-30.0, 0.0, 20.0])
    d["links"] = {"R": {"chassis_point": "R", "chassis_mm": [420.0, -60.0, 10.0],
                        "powertrain_mm": [250.0, -60.0, 30.0], "stiffness_n_per_mm": 800.0,
                        "damping_n_s_per_mm": 2.0}}
    return d


def geometry(seconds: float, repeat: int) -> None:
    """Diagonal PF 2.4 vs inclined + coupled + rod, ``accurate``, the same drive."""
    d = drive(seconds)
    rng = np.random.default_rng(1)
    r = sosfiltfilt(butter(4, 50.0, fs=512.0, output="sos"), rng.standard_normal((d.n, 3)),
                    axis=0)
    r *= 2.0 / r.std()
    extra = ChannelSet.from_array(r, ["R_x", "R_y", "R_z"], "mm", d.dt)
    dr = ChannelSet(list(d.channels) + list(extra.channels), name="bench")
    pts = {"diagonal (PF 2.4 basic)": load_powertrain(ROOT / "examples/pf24/powertrain.toml"),
           "inclined + coupled + rod": load_powertrain(geometry_powertrain())}
    small = ChannelSet([c.__class__(name=c.name, units=c.units, dt=c.dt, data=c.data[:512])
                        for c in dr.channels], name="small")
    for pt in pts.values():
        shake(small, pt)                 # compile / cache load
    loop = {k: [] for k in pts}
    cpu = {k: [] for k in pts}
    sub = {}
    for _ in range(repeat):              # interleaved, so that both see the same load
        for label, pt in pts.items():
            c0 = time.process_time()
            out = shake(dr, pt)
            cpu[label].append(time.process_time() - c0)
            loop[label].append(out.summary["runtime_s"])
            sub[label] = out.summary["settings"]["substeps_per_sample"]
    med = {}
    for label in pts:
        w, c = statistics.median(loop[label]), statistics.median(cpu[label])
        med[label] = (w, c, sub[label])
        print(f"{label:28s} accurate substeps {sub[label]:3d}  time loop median {w:6.3f} s "
              f"[{min(loop[label]):.3f}–{max(loop[label]):.3f}]  shake() CPU median {c:6.3f} s"
              f"  per step (wall) {1e9 * w / (sub[label] * (dr.n - 1)):6.1f} ns")
    (w0, c0, s0), (w1, c1, s1) = med.values()
    print(f"ratio inclined+coupled+rod / diagonal: time loop {w1 / w0:.3f}, shake() CPU "
          f"{c1 / c0:.3f}, per step {(w1 / s1) / (w0 / s0):.3f}  (target ≤ 1.3)")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=200.0)
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--powertrain", action="append",
                    help="powertrain file(s) (default: PF 2.4 basic and nonlinear)")
    ap.add_argument("--compare", action="store_true",
                    help="print the heun-vs-accurate table (docs/shaking.md) and exit")
    ap.add_argument("--no-cold", action="store_true",
                    help="skip measuring the cold compilation (fresh numba cache, subprocess)")
    ap.add_argument("--compare-reference", action="store_true",
                    help="print the rotational_reference fixed-vs-chassis table "
                         "(docs/shaking.md) and exit")
    ap.add_argument("--geometry", action="store_true",
                    help="diagonal vs inclined + coupled + torque-rod mount system (ratio)")
    args = ap.parse_args()
    if args.geometry:
        geometry(args.seconds, args.repeat)
        return
    if args.compare_reference:
        compare_reference(min(args.seconds, 30.0))
        return
    if args.compare:
        compare(min(args.seconds, 60.0), (args.powertrain or
                                          [str(ROOT / "examples/pf24/powertrain.toml")])[0])
        return
    if not args.no_cold:
        cold_compile()
    files = args.powertrain or [str(ROOT / "examples/pf24/powertrain.toml"),
                                str(ROOT / "examples/pf24/powertrain-nonlinear.toml")]
    d = drive(args.seconds)
    print(f"drive: {args.seconds:g} s at 512 Hz ({d.n} samples, band-limited 50 Hz, 2 mm RMS)")
    small = drive(1.0)
    for f in files:
        pt = load_powertrain(f)
        for method in ("heun", "accurate"):
            t0 = time.perf_counter()
            shake(small, pt, method=method)
            first = time.perf_counter() - t0
            loop, cpu, total = [], [], []
            sub = 1
            for _ in range(args.repeat):
                t0 = time.perf_counter()
                c0 = time.process_time()
                res = shake(d, pt, method=method)
                cpu.append(time.process_time() - c0)
                total.append(time.perf_counter() - t0)
                loop.append(res.summary["runtime_s"])
                sub = res.summary["settings"]["substeps_per_sample"]
            print(f"{pt.name:28s} {method:9s} substeps {sub:3d}  first call (compile/cache) "
                  f"{first:6.2f} s  time loop median {statistics.median(loop):6.3f} s "
                  f"[{min(loop):.3f}–{max(loop):.3f}]  shake() median "
                  f"{statistics.median(total):6.3f} s (CPU {statistics.median(cpu):6.3f} s)")


if __name__ == "__main__":
    main()
