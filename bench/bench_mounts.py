"""Accuracy figures of the dynamic mount models (issue 13), printed for the report.

    python bench/bench_mounts.py            # accuracy figures
    python bench/bench_mounts.py --shake    # 200 s accurate shake: dynamic z on all three
                                            # mounts (examples/pf24/powertrain-hydro.toml) vs
                                            # the static PF 2.4 (target ≤ 2×)

* virtual rig vs the analytic K*(ω) of the issue's example (slip off, gap 0), 0.5–100 Hz;
* with slip elements vs the describing function of the elasto-plastic elements;
* energy dissipated per cycle vs the hysteresis loop area;
* fitting synthetic data (3 amplitudes, 1–100 Hz, noise 0.5 % / 0.2°): |K*| and δ everywhere in
  the band, a held-out amplitude; a hydromount's loss-peak frequency and height.

The ground truth here is written from the equations (not with the project's model code).
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from vmast.mounts import MountAxisModel, sine_test  # noqa: E402
from vmast.mounts.data import TestTable  # noqa: E402
from vmast.mounts.fit import fit_mount  # noqa: E402

MAXWELL = [(300.0, 1.2), (150.0, 0.08)]
SLIP = [(400.0, 25.0), (200.0, 60.0)]
HYDRO = (200.0, 30.0, 0.5)


def truth(k, maxwell, slip, hydro, f, A):
    w = 2 * np.pi * np.asarray(f, float)
    A = np.asarray(A, float) * np.ones_like(w)
    K = k + 0j * w
    for ki, ci in maxwell:
        tau = ci / ki
        K = K + ki * 1j * w * tau / (1 + 1j * w * tau)
    for kj, fj in slip:
        s = kj * A > fj
        r = np.where(s, fj / (kj * A), 1.0)
        b = np.arccos(1 - 2 * r)
        K = K + np.where(s, kj / np.pi * (b - 0.5 * np.sin(2 * b))
                         + 4j * fj / (np.pi * A) * (1 - r), kj)
    if hydro:
        kh, mh, ch = hydro
        num = -mh * w**2 + 1j * w * ch * 1e3
        K = K + kh * num / (kh * 1e3 + num)
    return K


def rig_errors(model, k, maxwell, slip, hydro, freqs, amps):
    ek = ed = ee = 0.0
    for a in amps:
        for f in freqs:
            r = sine_test(model, f, a)
            K = complex(truth(k, maxwell, slip, hydro, f, a))
            ek = max(ek, abs(r.stiffness_n_per_mm / abs(K) - 1))
            ed = max(ed, abs(r.loss_angle_deg - np.degrees(np.angle(K))))
            ee = max(ee, abs(r.dissipated_energy_n_mm / r.loop_energy_n_mm - 1))
    return ek, ed, ee


def table(k, maxwell, slip, hydro, freqs, amps, seed=1):
    rng = np.random.default_rng(seed)
    F, A = (g.ravel() for g in np.meshgrid(freqs, amps))
    K = truth(k, maxwell, slip, hydro, F, A)
    mag = np.abs(K) * (1 + 0.005 * rng.standard_normal(F.size))
    d = np.degrees(np.angle(K)) + 0.2 * rng.standard_normal(F.size)
    return TestTable("synthetic", F, A, mag, d, None, np.arange(F.size), ("synthetic",) * F.size)


def main() -> None:
    freqs = np.geomspace(0.5, 100.0, 25)
    t0 = time.perf_counter()
    lin = MountAxisModel(400.0, 0.0, tuple(MAXWELL), (), HYDRO + (0.0,))
    ek, ed, ee = rig_errors(lin, 400.0, MAXWELL, [], HYDRO, freqs, [0.1, 1.0])
    print(f"rig vs analytic K* (Maxwell + hydro, 0.5-100 Hz, 25 freq x 2 amp): worst |K*| "
          f"{100 * ek:.2e} %, worst delta {ed:.2e} deg (targets 0.1 %, 0.05 deg)")
    sl = MountAxisModel(400.0, 0.0, tuple(MAXWELL), tuple(SLIP), None)
    amps = [0.02, 0.05, 0.1, 0.2, 0.5, 1.0, 1.4]
    ek2, ed2, ee2 = rig_errors(sl, 400.0, MAXWELL, SLIP, None, freqs[::3], amps)
    print(f"rig with slip vs describing function (7 amplitudes 0.02-1.4 mm): worst |K*| "
          f"{100 * ek2:.2e} %, worst delta {ed2:.2e} deg (targets 0.5 %, 0.2 deg)")
    full = MountAxisModel(400.0, 0.2, tuple(MAXWELL), tuple(SLIP), HYDRO + (0.0,))
    _, _, ee3 = rig_errors(full, 400.0, MAXWELL, SLIP, HYDRO, freqs[::4], [0.05, 0.3, 1.0])
    print(f"energy dissipated per cycle vs loop area: worst {100 * max(ee, ee2, ee3):.2e} % "
          "(target 0.5 %)")
    print(f"  ({time.perf_counter() - t0:.1f} s incl. compilation)")

    fit_f = np.geomspace(1.0, 100.0, 10)
    tab = table(400.0, MAXWELL, SLIP, None, fit_f, [0.1, 0.3, 0.5, 1.0])
    t0 = time.perf_counter()
    res = fit_mount(tab, n_maxwell=3, n_slip=2, holdout_amplitude_mm=0.3)
    fg = np.geomspace(1.0, 100.0, 400)
    wk = wd = 0.0
    for a in (0.1, 0.5, 1.0):
        Kt = truth(400.0, MAXWELL, SLIP, None, fg, a)
        Km = res.model.harmonic_stiffness(fg, np.full_like(fg, a))
        wk = max(wk, float(np.max(np.abs(np.abs(Km) / np.abs(Kt) - 1))))
        wd = max(wd, float(np.max(np.abs(np.degrees(np.angle(Km) - np.angle(Kt))))))
    Kt = truth(400.0, MAXWELL, SLIP, None, fg, 0.3)
    Km = res.model.harmonic_stiffness(fg, np.full_like(fg, 0.3))
    hk = float(np.max(np.abs(np.abs(Km) / np.abs(Kt) - 1)))
    hd = float(np.max(np.abs(np.degrees(np.angle(Km) - np.angle(Kt)))))
    print(f"fit rubber (3 Maxwell, 2 slip; amplitudes 0.1/0.5/1.0 mm, 1-100 Hz, noisy): vs truth "
          f"everywhere worst |K*| {100 * wk:.3f} %, delta {wd:.3f} deg (targets 2 %, 0.5 deg); "
          f"held-out 0.3 mm {100 * hk:.3f} %, {hd:.3f} deg (targets 5 %, 2 deg) "
          f"[{time.perf_counter() - t0:.1f} s]")
    htab = table(800.0, [(300.0, 1.2)], [], HYDRO, np.geomspace(1.0, 100.0, 12), [0.1, 0.5, 1.0],
                 seed=2)
    t0 = time.perf_counter()
    hres = fit_mount(htab, n_maxwell=2, hydro=True)
    fl = np.linspace(1.0, 100.0, 99001)
    dt = np.degrees(np.angle(truth(800.0, [(300.0, 1.2)], [], HYDRO, fl, 0.5)))
    dm = np.degrees(np.angle(hres.model.complex_stiffness(fl)))
    print(f"fit hydromount (12 freq x 3 amp, noisy): loss peak {fl[np.argmax(dm)]:.3f} Hz vs "
          f"{fl[np.argmax(dt)]:.3f} Hz (target 0.5 Hz), peak {dm.max():.3f} vs {dt.max():.3f} deg "
          f"(target 2 deg) [{time.perf_counter() - t0:.1f} s]")


def bench_shake(seconds: float = 200.0, repeats: int = 3) -> None:
    import os

    from scipy.signal import butter, sosfiltfilt

    from vmast.config import load_powertrain
    from vmast.io import ChannelSet
    from vmast.shaking import shake

    ex = Path(__file__).resolve().parents[1] / "examples" / "pf24"
    fs = 512.0
    n = int(seconds * fs)
    rng = np.random.default_rng(0)
    d = sosfiltfilt(butter(4, 30.0, fs=fs, output="sos"), rng.standard_normal((n, 9)), axis=0)
    d *= 1.0 / d.std()
    names = [f"{m}_{a}" for m in "ABC" for a in "xyz"]
    drive = ChannelSet.from_array(d, names, "mm", 1.0 / fs, name="random")
    short = ChannelSet.from_array(d[:2048], names, "mm", 1.0 / fs, name="warm")
    pts = {"static": load_powertrain(ex / "powertrain.toml"),
           "dynamic": load_powertrain(ex / "powertrain-hydro.toml")}
    for pt in pts.values():
        shake(short, pt)                                   # compile / load the kernels
    times: dict[str, list[float]] = {k: [] for k in pts}
    loops: dict[str, list[float]] = {k: [] for k in pts}
    subs = {}
    for _ in range(repeats):
        for k, pt in pts.items():
            t0 = time.perf_counter()
            r = shake(drive, pt)
            times[k].append(time.perf_counter() - t0)
            loops[k].append(r.summary["runtime_s"])
            subs[k] = r.summary["settings"]["substeps_per_sample"]
    med = {k: float(np.median(v)) for k, v in times.items()}
    lmed = {k: float(np.median(v)) for k, v in loops.items()}
    print(f"200 s accurate shake at 512 Hz ({repeats} runs each, load {os.getloadavg()[0]:.1f}):")
    for k in pts:
        print(f"  {k:8s}: shake() median {med[k]:.2f} s, time loop {lmed[k]:.2f} s, "
              f"{subs[k]} RK4 steps per sample")
    print(f"  ratio dynamic/static: shake() {med['dynamic'] / med['static']:.2f}x, "
          f"time loop {lmed['dynamic'] / lmed['static']:.2f}x (target <= 2x)")


if __name__ == "__main__":
    if "--shake" in sys.argv:
        bench_shake()
    else:
        main()
