"""Benchmark: rainflow counting + pseudo-damage of nine channels × 102,400 samples.

Compares ``vmast.fatigue`` (compiled counter) with the ``rainflow`` package (pure Python,
the reference) on the same data, checks that the cycles are identical, and prints the
median wall time of each. Target (issue 5): ours ≤ 0.15 s and ≥ 2× faster.

    .venv/bin/python bench/bench_fatigue.py [--repeats 15] [--ref-repeats 5]
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import time

import numpy as np
import rainflow as rf
from scipy import signal as sps

from vmast.fatigue import pseudo_damage, rainflow

N_SAMPLES = 102_400
N_CHANNELS = 9
FS = 512.0
K = 5.0
TARGET_S = 0.15


def make_data(kind: str, seed: int = 0) -> np.ndarray:
    """(102400, 9) test loads [N]: white noise (a reversal at ~2/3 of the samples, the
    worst case) or band-limited noise like mount forces (0.5–40 Hz at 512 Hz)."""
    rng = np.random.default_rng(seed)
    x = rng.standard_normal((N_SAMPLES, N_CHANNELS))
    if kind == "band":
        sos = sps.butter(4, [0.5, 40.0], btype="bandpass", fs=FS, output="sos")
        x = sps.sosfiltfilt(sos, x, axis=0)
    return 500.0 * x / x.std(axis=0)


def ours(data: np.ndarray) -> np.ndarray:
    return np.array([pseudo_damage(data[:, j], k=K, ref=100.0) for j in range(data.shape[1])])


def reference(data: np.ndarray) -> np.ndarray:
    # the package is fed Python floats (its fastest input; numpy scalars are ~2× slower)
    out = []
    for j in range(data.shape[1]):
        x = data[:, j].tolist()
        out.append(sum(c * (r / 100.0) ** K for r, _m, c, _a, _b in rf.extract_cycles(x)))
    return np.array(out)


def median_time(fn, data, repeats: int) -> tuple[float, float]:
    """Median wall time and median CPU time of this process [s] (the CPU time shows
    what the wall time would be on an idle machine when other jobs share the cores)."""
    wall, cpu = [], []
    for _ in range(repeats):
        t, c = time.perf_counter(), time.process_time()
        fn(data)
        wall.append(time.perf_counter() - t)
        cpu.append(time.process_time() - c)
    return statistics.median(wall), statistics.median(cpu)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=15)
    ap.add_argument("--ref-repeats", type=int, default=5)
    args = ap.parse_args()

    t = time.perf_counter()
    rainflow(np.array([0.0, 1.0, 0.0, 2.0]))
    print(f"first call (load compiled kernels from cache or compile): "
          f"{time.perf_counter() - t:.3f} s")
    print(f"load average {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores")
    ok = True
    for kind in ("white", "band"):
        data = make_data(kind)
        identical = all(
            rainflow(data[:, j]).cycles()
            == [tuple(float(v) for v in c) for c in rf.extract_cycles(data[:, j].tolist())]
            for j in range(N_CHANNELS))
        d_ours, d_ref = ours(data), reference(data)
        same_damage = bool(np.allclose(d_ours, d_ref, rtol=1e-12, atol=0))
        t_ours, c_ours = median_time(ours, data, args.repeats)
        t_ref, c_ref = median_time(reference, data, args.ref_repeats)
        n_cyc = int(sum(len(rainflow(data[:, j])) for j in range(N_CHANNELS)))
        good = identical and same_damage and t_ours <= TARGET_S and t_ref >= 2 * t_ours
        ok &= good
        print(f"{kind:5s} noise, {N_CHANNELS} × {N_SAMPLES} samples ({n_cyc} cycles): "
              f"vmast {t_ours * 1e3:7.1f} ms (median of {args.repeats}), "
              f"rainflow package {t_ref * 1e3:7.1f} ms (median of {args.ref_repeats}), "
              f"speed-up {t_ref / t_ours:5.1f}× [CPU {c_ours * 1e3:.1f} vs {c_ref * 1e3:.1f} ms], "
              f"identical cycles: {identical}, "
              f"same damage: {same_damage} -> {'PASS' if good else 'FAIL'} "
              f"(target ≤ {TARGET_S * 1e3:.0f} ms and ≥ 2×)")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
