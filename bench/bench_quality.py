"""Event quality checks: recall, false flags and the damage after repair, and the speed.

Run: ``.venv/bin/python bench/bench_quality.py [--events 10] [--seconds 100]``.

On synthetic events (``vmast.synthetic.make_event``, 9 channels at 512 Hz) with injected
faults (``vmast.synthetic.faults.inject_faults``: spikes 5–20 σ, drop-outs 5–200 ms,
clipping at 90 % of the peak, an offset step of 1 σ) prints the recall per kind, the false
flags per 100 s of the same events without faults, the check's median time, and — for
spikes and drop-outs up to 20 ms — the largest change of the mount loads' pseudo-damage
(k = 5) after ``qa = "repair"`` against the fault-free event (target <= 2 %).
"""

from __future__ import annotations

import argparse
import statistics
import time
from pathlib import Path

from vmast.quality import check_channels
from vmast.synthetic import make_event
from vmast.synthetic.faults import inject_faults, score_flags

EX = Path(__file__).resolve().parents[1] / "examples" / "pf24"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--events", type=int, default=10)
    ap.add_argument("--seconds", type=float, default=100.0)
    ap.add_argument("--damage-seconds", type=float, default=60.0)
    args = ap.parse_args()
    per_kind: dict[str, list[int]] = {}
    false_clean = 0
    false_faulty = 0
    times = []
    seconds = 0.0
    for i in range(args.events):
        ev = make_event(duration_s=args.seconds, seed=i).event
        t = time.perf_counter()
        clean = check_channels(ev)
        times.append(time.perf_counter() - t)
        false_clean += len(clean.flags)
        seconds += ev.duration
        fe = inject_faults(ev, seed=1000 + i, spikes=12, dropouts=8, clipping=1, offset_steps=1)
        sc = score_flags(fe.faults, check_channels(fe.event).flags, fs_hz=ev.fs)
        false_faulty += sc["false_flags"]
        for f in fe.faults:
            per_kind.setdefault(f.kind, [0, 0])
            per_kind[f.kind][1] += 1
            per_kind[f.kind][0] += f not in sc["missed"]
    found = sum(v[0] for v in per_kind.values())
    total = sum(v[1] for v in per_kind.values())
    print(f"{args.events} synthetic events of {args.seconds:g} s x 9 channels at 512 Hz")
    for k, (a, b) in sorted(per_kind.items()):
        print(f"  recall {k:12s} {a:4d}/{b:<4d} = {100 * a / b:5.1f} %")
    ok = found / total >= 0.95
    print(f"  recall all          {found:4d}/{total:<4d} = {100 * found / total:5.1f} %  "
          f"(target >= 95 %: {'ok' if ok else 'MISSED'})")
    rate = 100.0 * false_clean / seconds
    print(f"  false flags on clean data: {false_clean} in {seconds:g} s = {rate:.2f} per 100 s "
          f"(target <= 1: {'ok' if rate <= 1 else 'MISSED'}); on the faulty events "
          f"{false_faulty} flags matched no injected fault")
    print(f"  check time median {statistics.median(times) * 1e3:.1f} ms per event "
          f"({args.seconds:g} s x 9 channels)")

    from vmast.config import load_powertrain, params_for_preset
    from vmast.drivefile import make_drive_file
    from vmast.fatigue import pseudo_damage
    from vmast.shaking import shake

    pt = load_powertrain(EX / "powertrain.toml")
    worst_all = 0.0
    for seed in (3, 4):
        se = make_event(duration_s=args.damage_seconds, seed=seed)
        fe = inject_faults(se.event, seed=seed, spikes=10, dropouts=8, clipping=0,
                           offset_steps=0, max_dropout_s=0.020)

        def damage(event, qa, se=se):
            df = make_drive_file(event, se.vehicle, params_for_preset("accurate", qa=qa))
            loads = shake(df.drive, pt).loads
            return {c.name: pseudo_damage(c.data, k=5.0) for c in loads.channels
                    if c.name.startswith("F_")}

        ref = damage(se.event, "warn")
        fixed = damage(fe.event, "repair")
        raw = damage(fe.event, "warn")
        worst = max(abs(fixed[k] / ref[k] - 1) for k in ref)
        worst_raw = max(abs(raw[k] / ref[k] - 1) for k in ref)
        worst_all = max(worst_all, worst)
        print(f"  seed {seed}: {len(fe.faults)} spikes/drop-outs <= 20 ms; mount-load "
              f"pseudo-damage vs fault-free: repaired worst {100 * worst:.2f} %, unrepaired "
              f"worst {100 * worst_raw:.0f} %")
    print(f"  repaired pseudo-damage worst {100 * worst_all:.2f} % (target <= 2 %: "
          f"{'ok' if worst_all <= 0.02 else 'MISSED'})")


if __name__ == "__main__":
    main()
