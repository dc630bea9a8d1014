"""The shaking's time loops run with one BLAS thread (``vmast.shaking._threads``): the ETD
pass's forcing products would otherwise wake OpenBLAS's other threads, which spin beside
the single-threaded kernel. The limit holds inside the loop and is lifted after it."""

from __future__ import annotations

import os

import numpy as np
from shaking_helpers import EX, random_drive
from threadpoolctl import threadpool_info

from vmast.config import load_powertrain
from vmast.shaking import shake
from vmast.shaking._threads import blas_one_thread


def _blas_threads():
    return sorted(d["num_threads"] for d in threadpool_info() if d["user_api"] == "blas")


def test_the_limit_is_one_thread_inside_and_the_old_count_after():
    before = _blas_threads()
    assert before, "numpy and scipy load OpenBLAS: threadpoolctl must see it"
    with blas_one_thread():
        assert _blas_threads() == [1] * len(before)
    assert _blas_threads() == before


def test_an_accurate_shake_multiplies_with_one_thread_and_gives_them_back():
    before = _blas_threads()
    seen = []
    pt = load_powertrain(EX / "powertrain-nonlinear.toml")
    drive = random_drive(seconds=20.0, rms_mm=0.5, seed=3)
    res = shake(drive, pt, progress=lambda f, m: seen.append(_blas_threads()))
    assert res.summary["settings"]["integrator"].startswith("ETDRK4")
    # progress is reported between the time loop's chunks, and before and after it
    inside = [s for s in seen if s == [1] * len(before)]
    assert inside, seen
    assert _blas_threads() == before
    if (os.cpu_count() or 1) > 1 and max(before) > 1:
        assert seen[-1] == before          # the report after the loop: limit lifted
    assert np.isfinite(res.loads[res.loads.names[0]].data).all()
