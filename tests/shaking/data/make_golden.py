"""Record the outputs that ``test_mount_geometry.py`` requires bit for bit.

``golden_diagonal.npz`` was written by the model as it was before mount frames, coupled rates
and links existed (main at 38c5b70), to prove that axis-aligned, diagonal mounts still give
exactly today's results. Compiled floating point is reproducible bit for bit only on one CPU
model: the test ``test_axis_aligned_diagonal_mounts_give_todays_outputs_bit_for_bit`` therefore
runs the pre-frames code itself (from the git history) on the test machine; this file is the
fallback for checkouts without history (linear mounts exact, curve tables to 1e-12):

    git archive 38c5b70 vmast | tar -x -C /tmp/old
    PYTHONPATH=/tmp/old .venv/bin/python tests/shaking/data/make_golden.py OUT.npz
"""
import sys
from pathlib import Path

import numpy as np
from scipy.signal import butter, sosfiltfilt

from vmast.config import load_powertrain
from vmast.io import ChannelSet
from vmast.shaking import shake

EX = Path(__file__).resolve().parents[3] / "examples" / "pf24"
FILES = ("powertrain.toml", "powertrain-nonlinear.toml")
NAMES = [f"{m}_{a}" for m in "ABC" for a in "xyz"]


def golden_drive() -> ChannelSet:
    rng = np.random.default_rng(12)
    n = 128
    d = sosfiltfilt(butter(4, 40.0, fs=512.0, output="sos"), rng.standard_normal((n, 9)), axis=0)
    d *= 2.0 / d.std()
    return ChannelSet.from_array(d, NAMES, "mm", 1 / 512.0, name="golden")


if __name__ == "__main__":
    drive = golden_drive()
    out = {}
    for f in FILES:
        pt = load_powertrain(EX / f)
        for method in ("accurate", "heun"):
            r = shake(drive, pt, method=method)
            for cs in (r.loads, r.motion):
                for ch in cs.channels:
                    out[f"{f.split('.')[0]}|{method}|{ch.name}"] = ch.data
    np.savez_compressed(sys.argv[1], drive=drive.to_array(), **out)
    print(len(out))
