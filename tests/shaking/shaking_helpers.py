"""Shared pieces of the shaking tests: PF 2.4 variants and the analytic 6×6 matrices."""

from __future__ import annotations

import copy
import tomllib
from pathlib import Path

import numpy as np
from scipy.signal import butter, sosfiltfilt

from vmast.config import load_powertrain
from vmast.io import ChannelSet

EX = Path(__file__).resolve().parents[2] / "examples" / "pf24"
PF24 = tomllib.loads((EX / "powertrain.toml").read_text())
NAMES = [f"{m}_{a}" for m in "ABC" for a in "xyz"]


def variant(**changes):
    """The PF 2.4 basic powertrain with top-level or per-mount changes.

    ``mounts={"A": {...}}`` updates keys of mount A; ``all_mounts={...}`` every mount.
    """
    d = copy.deepcopy(PF24)
    for k, v in changes.items():
        if k == "mounts":
            for m, upd in v.items():
                d["mounts"][m].update(upd)
        elif k == "all_mounts":
            for m in d["mounts"]:
                d["mounts"][m].update(copy.deepcopy(v))
        else:
            d[k] = v
    return load_powertrain(d)


def analytic_matrices(pt):
    """M, K, C (6×6) about the CM for linear bushings without preload, and the input
    matrices B_K, B_C (6×9): ``M q̈ + C q̇ + K q = B_K x_f + B_C ẋ_f``, q = (u [m], θ [rad])."""
    cm = np.array(pt.cm_mm) * 1e-3
    M = np.zeros((6, 6))
    M[:3, :3] = pt.mass_kg * np.eye(3)
    M[3:, 3:] = pt.inertia_kg_mm2.tensor_kg_mm2() * 1e-6
    K = np.zeros((6, 6))
    C = np.zeros((6, 6))
    BK = np.zeros((6, 9))
    BC = np.zeros((6, 9))
    for i, m in enumerate(pt.mounts.values()):
        r = np.array(m.location_mm) * 1e-3 - cm
        rx = np.array([[0, -r[2], r[1]], [r[2], 0, -r[0]], [-r[1], r[0], 0]])
        T = np.hstack([np.eye(3), -rx])      # point displacement = u + θ × r
        k = np.diag(m.stiffness_n_per_mm) * 1e3
        c = np.diag(m.damping_n_s_per_mm) * 1e3
        K += T.T @ k @ T
        C += T.T @ c @ T
        BK[:, 3 * i:3 * i + 3] = T.T @ k
        BC[:, 3 * i:3 * i + 3] = T.T @ c
        kr = np.diag(m.rotational_stiffness_n_mm_per_deg) * 1e-3 * 180 / np.pi
        K[3:, 3:] += kr
    return M, K, C, BK, BC


def random_drive(seconds=4.0, fs=512.0, *, rms_mm=2.0, band_hz=30.0, seed=0, name="random"):
    n = int(seconds * fs)
    rng = np.random.default_rng(seed)
    d = rng.standard_normal((n, 9))
    if band_hz:
        d = sosfiltfilt(butter(4, band_hz, fs=fs, output="sos"), d, axis=0)
    d *= rms_mm / d.std()
    return ChannelSet.from_array(d, NAMES, "mm", 1.0 / fs, name=name)


def zero_drive(seconds=2.0, fs=512.0):
    return ChannelSet.from_array(np.zeros((int(seconds * fs), 9)), NAMES, "mm", 1.0 / fs,
                                 name="still")
