"""Benchmark: schedule damage of nine mount-force channels over two events (issue #10).

Two events of 60 s at 512 Hz (band-limited loads like mount forces), repeats 1200 and 300.
Prints the median wall time of ``schedule_damage`` with ``combine = "sum"`` and
``"concatenate"``, and — for small repeats (12 and 3), where it can be built — the rainflow
count of the literally repeated and joined history against ``"concatenate"`` (time and
relative difference of the damage). No target is set by the issue; the figures say what a
schedule costs.

    .venv/bin/python bench/bench_schedule.py [--repeats 7]
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import time

import numpy as np
from scipy import signal as sps

from vmast.fatigue import FatigueSettings, load_schedule, pseudo_damage, schedule_damage
from vmast.io import ChannelSet

FS = 512.0
N = int(60 * FS)
NAMES = [f"F_{m}_{a}" for m in "ABC" for a in "xyz"]


def loads(seed: int) -> ChannelSet:
    rng = np.random.default_rng(seed)
    sos = sps.butter(4, [0.5, 40.0], btype="bandpass", fs=FS, output="sos")
    x = sps.sosfiltfilt(sos, rng.standard_normal((N, len(NAMES))), axis=0)
    return ChannelSet.from_array(800.0 * x / x.std(axis=0), NAMES, "N", 1 / FS, name=f"ev{seed}")


def median_time(fn, repeats: int) -> float:
    fn()  # compile / warm caches
    ts = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        ts.append(time.perf_counter() - t0)
    return statistics.median(ts)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--repeats", type=int, default=7)
    args = ap.parse_args()
    ev = {"ev1": loads(1), "ev2": loads(2)}
    s = FatigueSettings(k=5.0, ref=100.0)

    def sched(r1, r2, combine):
        return load_schedule({"name": "bench", "combine": combine,
                              "events": [{"event": "ev1", "repeats": r1},
                                         {"event": "ev2", "repeats": r2}]})

    t_sum = median_time(lambda: schedule_damage(ev, sched(1200, 300, "sum"), s), args.repeats)
    t_cat = median_time(lambda: schedule_damage(ev, sched(1200, 300, "concatenate"), s),
                        args.repeats)
    print(f"9 channels x 2 events x {N} samples, repeats 1200 / 300:")
    print(f"  combine sum          median {t_sum * 1e3:7.1f} ms")
    print(f"  combine concatenate  median {t_cat * 1e3:7.1f} ms")

    small = sched(12, 3, "concatenate")
    got = schedule_damage(ev, small, s)

    def literal():
        return [pseudo_damage(np.concatenate([np.tile(ev["ev1"][c].data, 12),
                                              np.tile(ev["ev2"][c].data, 3)]), k=5.0, ref=100.0)
                for c in NAMES]

    t_lit = median_time(literal, max(1, args.repeats // 3))
    want = literal()
    err = max(abs(got[c].damage - w) / w for c, w in zip(NAMES, want, strict=True))
    t_small = median_time(lambda: schedule_damage(ev, small, s), args.repeats)
    print("repeats 12 / 3 (the literal history is 15 passes long):")
    print(f"  concatenate          median {t_small * 1e3:7.1f} ms")
    print(f"  literal rainflow     median {t_lit * 1e3:7.1f} ms   (max relative difference "
          f"of the damage {err:.1e})")
    print(f"load average {os.getloadavg()[0]:.2f} (2 cores shared)")
    return 0 if err < 1e-9 else 1


if __name__ == "__main__":
    sys.exit(main())
