"""Drive-file generation speed: a 200 s, 9-channel, 512 Hz event with both presets.

Run: ``.venv/bin/python bench/bench_drivefile.py [--seconds 200] [--fs 512] [--repeat 5]``.
Pins numpy/scipy to one thread (the target is "one core"), warms up once (numba
compilation), then prints the median wall time per preset and, as a sanity check, the
accuracy against the synthetic truth. Targets (issue 3): thesis ≤ 1 s, accurate ≤ 2 s.
"""

from __future__ import annotations

import os

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "NUMBA_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import argparse  # noqa: E402
import statistics  # noqa: E402
import time  # noqa: E402

from vmast.drivefile import make_drive_file  # noqa: E402
from vmast.synthetic import accuracy, make_event  # noqa: E402

TARGETS_S = {"thesis": 1.0, "accurate": 2.0}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--seconds", type=float, default=200.0)
    ap.add_argument("--fs", type=float, default=512.0)
    ap.add_argument("--repeat", type=int, default=5)
    a = ap.parse_args()
    t = time.perf_counter()
    ev = make_event(duration_s=a.seconds, fs_hz=a.fs, seed=0)
    print(f"synthetic event: {a.seconds:g} s x {len(ev.event.names)} channels at {a.fs:g} Hz "
          f"({ev.event.n} samples), generated in {time.perf_counter() - t:.2f} s")
    for preset in ("thesis", "accurate"):
        make_drive_file(ev.event, ev.vehicle, preset=preset)   # warm-up (numba, caches)
        times = []
        for _ in range(a.repeat):
            t = time.perf_counter()
            res = make_drive_file(ev.event, ev.vehicle, preset=preset)
            times.append(time.perf_counter() - t)
        med = statistics.median(times)
        acc = accuracy(res.drive, res.arrays["euler"], ev)
        e = acc["euler"]
        print(f"{preset:9s} median {med:6.3f} s  (min {min(times):.3f}, max {max(times):.3f}, "
              f"n={a.repeat}; target <= {TARGETS_S[preset]:g} s: "
              f"{'ok' if med <= TARGETS_S[preset] else 'MISSED'})  "
              f"drive error mean {acc['drive']['mean']:.4f} worst {acc['drive']['worst']:.4f}, "
              f"roll {e['roll']:.4f} pitch {e['pitch']:.4f} yaw {e['yaw']:.4f}")
    # end to end as `vmast drivefile` does it: read the DAC files, compute, write all outputs
    import tempfile
    from pathlib import Path

    from vmast.cli.drivefile import write_outputs
    from vmast.io import discover_events, read_event
    from vmast.synthetic import write_event
    with tempfile.TemporaryDirectory() as tmp:
        src, out = Path(tmp) / "event", Path(tmp) / "out"
        write_event(src, ev, name="bench")
        for preset in ("thesis", "accurate"):
            times = []
            for _ in range(a.repeat):
                t = time.perf_counter()
                event = read_event(discover_events(src)[0])
                res = make_drive_file(event, ev.vehicle, preset=preset)
                write_outputs(res, out, "bench")
                times.append(time.perf_counter() - t)
            print(f"{preset:9s} with file I/O (read 9 DAC, write RSP/MAT/9 DAC/JSON): median "
                  f"{statistics.median(times):6.3f} s (min {min(times):.3f}, max {max(times):.3f})")


if __name__ == "__main__":
    main()
