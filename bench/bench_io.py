"""Time-history I/O throughput: write and read a 9-channel event in every format.

Run: ``.venv/bin/python bench/bench_io.py [--seconds 600] [--fs 512] [--repeat 5]``.
Prints the median wall time per format and operation and the file size.
"""

from __future__ import annotations

import argparse
import statistics
import tempfile
import time
from pathlib import Path

import numpy as np

from vmast.io import ChannelSet, read_timeseries, write_timeseries


def _median(fn, repeat: int) -> float:
    times = []
    for _ in range(repeat):
        t = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t)
    return statistics.median(times)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--seconds", type=float, default=600.0)
    ap.add_argument("--fs", type=float, default=512.0)
    ap.add_argument("--channels", type=int, default=9)
    ap.add_argument("--repeat", type=int, default=5)
    a = ap.parse_args()
    n = int(a.seconds * a.fs)
    rng = np.random.default_rng(0)
    cs = ChannelSet.from_array(rng.normal(size=(n, a.channels)),
                               [str(i + 1) for i in range(a.channels)], "g", 1 / a.fs,
                               name="bench")
    print(f"{a.channels} channels x {n} samples ({a.seconds:g} s at {a.fs:g} Hz), "
          f"median of {a.repeat}")
    print(f"{'format':<14}{'write [ms]':>12}{'read [ms]':>12}{'size [MB]':>12}")
    with tempfile.TemporaryDirectory() as d:
        for label, name, kw in [("DAC folder", "bench", {}), ("RPC float", "b.rsp", {}),
                                ("RPC short", "s.rsp", {"data_type": "short"}),
                                ("MAT", "b.mat", {}), ("NPZ", "b.npz", {}), ("CSV", "b.csv", {})]:
            p = Path(d) / name
            w = _median(lambda p=p, kw=kw: write_timeseries(p, cs, **kw), a.repeat)
            r = _median(lambda p=p: read_timeseries(p), a.repeat)
            size = (sum(f.stat().st_size for f in p.iterdir()) if p.is_dir()
                    else p.stat().st_size) / 1e6
            print(f"{label:<14}{w * 1e3:>12.1f}{r * 1e3:>12.1f}{size:>12.2f}")


if __name__ == "__main__":
    main()
