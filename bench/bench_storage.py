"""Storage benchmark: bytes per 200 s ``full`` job before vs after, bit-exactness, envelope time.

1. Runs a ``full`` job (drive file → shaking → fatigue) on a 200 s, 9-channel, 512 Hz
   synthetic event with the PF 2.4 vehicle and powertrain, then stores its outputs
   (a) as before this change: one float64 NPZ per group (87 channels) + the JSON summary, and
   (b) as now (``backend.services.stored.store_groups``): chunked, compressed containers with
   a min/max pyramid, plot-only arrays recomputed on demand.
   Prints both byte counts (``du --apparent-size`` of the written files) and the ratio
   (target ≥ 3×); reads drive and loads back and checks them bit-exact; recomputes the
   drive-file plot arrays and checks them bit-exact too; reports the float32 error of motion.
2. Job-page plot envelope of a 600 s channel through the API (``GET
   /api/jobs/{id}/channels/loads/{ch}?max_points=2000``): median over ``--repeats`` of the
   whole view and of zoom windows (target < 100 ms), and the same read the old way (NPZ
   member + envelope of every sample) for comparison.

    .venv/bin/python bench/bench_storage.py [--repeats 30]
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
PF24 = ROOT / "examples" / "pf24"


def du_b(folder: Path) -> int:
    return sum(p.stat().st_size for p in folder.rglob("*") if p.is_file())


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=30)
    ap.add_argument("--duration", type=float, default=200.0)
    args = ap.parse_args()

    from backend.services.pipeline import PipelineInputs, _drivefile, _shake, run_pipeline
    from backend.services.stored import DERIVED_GROUPS, load_group, store_groups
    from backend.settings import get_settings
    from backend.storage import channelset_npz, json_bytes, write_file
    from vmast.config import load_vehicle
    from vmast.synthetic import make_event

    print(f"load average at start: {os.getloadavg()}")
    vehicle = load_vehicle(PF24 / "vehicle.toml")
    ev = make_event(duration_s=args.duration, fs_hz=512.0, seed=0, vehicle=vehicle).event
    inp = PipelineInputs(kind="full", event=ev, vehicle_toml=(PF24 / "vehicle.toml").read_text(),
                         powertrain_toml=(PF24 / "powertrain.toml").read_text())
    t = time.perf_counter()
    out = run_pipeline(inp)
    n_ch = sum(len(cs.channels) for cs in out.groups.values())
    print(f"1) {args.duration:.0f} s full job: {n_ch} channels in {len(out.groups)} groups "
          f"(pipeline {time.perf_counter() - t:.1f} s)")
    with tempfile.TemporaryDirectory() as tmp:
        before_dir = Path(tmp) / "before"
        for cs in out.groups.values():
            data, _ = channelset_npz(cs)
            write_file(before_dir, "results", data, ".npz")
        write_file(before_dir, "results", json_bytes(out.summary), ".json")
        before = du_b(before_dir)

        settings = get_settings(data_dir=Path(tmp) / "after", min_free_mb=0)
        settings.ensure_dirs()
        written: list[str] = []
        t = time.perf_counter()
        rows = store_groups(settings, out.groups, json_bytes(out.summary),
                            drive_from_event=False, written=written, kind="full")
        t_write = time.perf_counter() - t
        after = du_b(settings.results_dir)
        print(f"   before (float64 NPZ per group + JSON): {before / 1e6:8.2f} MB")
        print(f"   after  (chunked + compressed + pyramid): {after / 1e6:8.2f} MB "
              f"(written in {t_write:.2f} s)")
        print(f"   ratio: {before / after:.2f}x smaller (target >= 3x)")
        for r in rows:
            b = r["meta"].get("bytes", 0)
            print(f"     {r['group']:17s} {r['format']:8s} {b / 1e6:7.2f} MB")

        class Row:  # the columns load_group reads
            def __init__(self, d):
                self.__dict__.update(d, job_id=0)

        ok = True
        for r in rows:
            if r["format"] != "vcg":
                continue
            cs = load_group(settings, None, Row(r))  # type: ignore[arg-type]
            orig = out.groups[r["group"]]
            for a, b in zip(orig.channels, cs.channels, strict=True):
                if r["group"] in ("drive", "loads"):
                    same = a.data.dtype == np.float64 and np.array_equal(a.data, b.data)
                    ok &= same
                else:  # float32 plot-only groups (none by default)
                    rel = np.max(np.abs(b.data - a.data)) / max(np.max(np.abs(a.data)), 1e-300)
                    if a is orig.channels[0]:
                        print(f"   {r['group']} (float32): max error / max |x| = {rel:.2e}")
        print(f"   drive and loads read back bit-exact float64: {'yes' if ok else 'NO'}")
        t = time.perf_counter()
        df = _drivefile(inp, lambda f, m: None)
        t_df = time.perf_counter() - t
        t = time.perf_counter()
        res, _ = _shake(out.groups["drive"], inp, lambda f, m: None)
        t_sh = time.perf_counter() - t
        again = {**df.arrays, "motion": res.motion}
        same = all(np.array_equal(c1.data, c2.data)
                   for g in DERIVED_GROUPS if g in out.groups
                   for c1, c2 in zip(out.groups[g].channels, again[g].channels, strict=True))
        print(f"   recomputed on demand bit-exact (drive-file plot arrays in {t_df:.1f} s, "
              f"motion in {t_sh:.1f} s): {'yes' if same else 'NO'}")

        # 2) envelope of a 600 s channel through the API
        _envelope_bench(out, args.repeats)
    print(f"load average at end: {os.getloadavg()}")


def _envelope_bench(out, repeats: int) -> None:
    from fastapi.testclient import TestClient

    from backend.app import create_app
    from backend.db import session_scope
    from backend.models import Job, Result
    from backend.services.events import envelope
    from backend.services.stored import store_groups
    from backend.settings import get_settings
    from backend.storage import channelset_npz, json_bytes, read_npz_channel, write_file
    from vmast.io.channel import Channel, ChannelSet

    loads = out.groups["loads"]
    reps = int(np.ceil(600.0 / loads.channels[0].duration))
    long = ChannelSet([Channel(name=c.name, units=c.units, dt=c.dt,
                               data=np.tile(c.data, reps)[:int(round(600.0 / c.dt))])
                       for c in loads.channels], name="loads")
    ch = long.channels[2]
    with tempfile.TemporaryDirectory() as tmp:
        settings = get_settings(data_dir=Path(tmp), min_free_mb=0)
        app = create_app(settings)
        rows = store_groups(settings, {"loads": long}, json_bytes({"kind": "shake"}),
                            drive_from_event=False, written=[])
        with session_scope(settings) as s:
            job = Job(kind="shake", status="succeeded", options={})
            s.add(job)
            s.flush()
            for r in rows:
                s.add(Result(job_id=job.id, **r))
            jid = job.id
        client = TestClient(app, base_url="http://127.0.0.1")   # an allowed Host
        url = f"/api/jobs/{jid}/channels/loads/{ch.name}"
        cases = {"whole 600 s": {}, "zoom 100 s": {"t_start": 250.0, "t_end": 350.0},
                 "zoom 5 s": {"t_start": 300.0, "t_end": 305.0}}
        print(f"2) plot envelope of a 600 s channel ({ch.n} samples, {ch.name}) via the API, "
              f"max_points=2000, median of {repeats}:")
        for label, params in cases.items():
            times = []
            for _ in range(repeats):
                t = time.perf_counter()
                r = client.get(url, params={"max_points": 2000, **params})
                times.append(time.perf_counter() - t)
                assert r.status_code == 200, r.text
            e = r.json()
            print(f"   {label:12s} {statistics.median(times) * 1e3:7.2f} ms  "
                  f"({len(e['y'])} points, pyramid block {e.get('level_block', 'raw')})")
        # the old way: read the whole NPZ member, envelope every sample
        data, _ = channelset_npz(long)
        rel, _ = write_file(Path(tmp), "old", data, ".npz")
        times = []
        for _ in range(repeats):
            t = time.perf_counter()
            y = read_npz_channel(Path(tmp), rel, 2)
            envelope(y, t0=0.0, dt=ch.dt, max_points=2000)
            times.append(time.perf_counter() - t)
        print(f"   (before: NPZ read + envelope of every sample, no HTTP: "
              f"{statistics.median(times) * 1e3:.2f} ms)")


if __name__ == "__main__":
    main()
