"""Design-study benchmarks (docs/studies.md).

Stage 1: a 200-design LHS over the 9 translational rates of PF 2.4's three mounts, with a
frequency objective, a roll-decoupling objective and a frequency-band constraint, one core.
Target: <= 2 s. Also reports vmast.shaking.modes per design (the yardstick the fast path
replaces) and the largest difference between the two.

Usage: python bench/bench_study.py [--repeat N]
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import time
import tomllib
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

STUDY = """
name = "bench: 9 mount rates"
seed = 7
[sampling]
method = "lhs"
points = 200
[[objectives]]
kind = "frequency"
mode = 1
target_hz = 9.0
[[objectives]]
kind = "decoupling"
direction = "roll"
[[constraints]]
kind = "frequency_band"
min_hz = 6.0
max_hz = 60.0
""" + "".join(f"""
[[variables]]
path = "mounts.{m}.stiffness_n_per_mm[{a}]"
min = 500.0
max = 4000.0
""" for m in "ABC" for a in range(3))


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=5)
    args = ap.parse_args()
    import numpy as np

    from vmast.shaking import modes
    from vmast.studies import StudyProblem, load_study, run_study
    from vmast.studies.fastmodes import fast_modes

    base = tomllib.loads((ROOT / "examples/pf24/powertrain.toml").read_text())
    spec = load_study("bench", text=STUDY)
    problem = StudyProblem(spec, base, label="examples/pf24/powertrain.toml")
    run_study(problem)  # warm-up (numba cache, imports)
    times = []
    for _ in range(args.repeat):
        t = time.perf_counter()
        res = run_study(problem)
        times.append(time.perf_counter() - t)
    n = len(res.designs)
    # yardstick: the same designs through vmast.shaking.modes
    cfgs = [problem.design_config(d.values) for d in res.designs[:40]]
    t = time.perf_counter()
    slow = [modes(c) for c in cfgs]
    t_slow = (time.perf_counter() - t) / len(cfgs)
    diff = max(float(np.max(np.abs(fast_modes(c).frequencies_hz / s.frequencies_hz - 1)))
               for c, s in zip(cfgs, slow, strict=True))
    med = statistics.median(times)
    print(f"stage 1, {n}-design LHS over 9 mount rates: median {med:.3f} s "
          f"({1e3 * med / n:.2f} ms/design; runs {', '.join(f'{x:.3f}' for x in times)} s); "
          f"target <= 2 s: {'PASS' if med <= 2.0 else 'FAIL'}")
    print(f"vmast.shaking.modes: {1e3 * t_slow:.1f} ms/design (200 designs: "
          f"{200 * t_slow:.1f} s); fast path max |f_fast/f - 1| = {diff:.2e}")
    print(f"load average: {' '.join(f'{x:.2f}' for x in os.getloadavg())}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
