"""Mount-geometry test cases (issue: inclined mounts, coupled rates, torque rods) and a drive
with up to ±2° of chassis rotation."""

from __future__ import annotations

import copy

import numpy as np
from scipy.signal import butter, sosfiltfilt
from scipy.spatial.transform import Rotation
from shaking_helpers import PF24

from vmast.config import load_powertrain
from vmast.io import ChannelSet

#: (a) three mounts inclined by different angles, anisotropic rates
INCLINED = {
    "A": {"axes_deg": [0.0, 30.0, 0.0], "stiffness_n_per_mm": [600.0, 400.0, 1500.0],
          "damping_n_s_per_mm": [1.5, 1.2, 2.0]},
    "B": {"axes_deg": [20.0, -15.0, 10.0], "stiffness_n_per_mm": [700.0, 450.0, 1600.0],
          "damping_n_s_per_mm": [1.5, 1.5, 1.5]},
    "C": {"axes_deg": [-40.0, 5.0, 25.0], "stiffness_n_per_mm": [900.0, 1200.0, 500.0],
          "damping_n_s_per_mm": [2.0, 1.0, 1.0]},
}

#: (b) a coupled 3×3 mount (B, as in the issue) next to an inclined one
COUPLED = {
    "A": {"axes_deg": [0.0, 30.0, 0.0], "stiffness_n_per_mm": [600.0, 400.0, 1500.0],
          "damping_n_s_per_mm": [1.5, 1.5, 1.5]},
    "B": {"stiffness_matrix_n_per_mm": [[700.0, 50.0, 0.0], [50.0, 450.0, 80.0],
                                        [0.0, 80.0, 1600.0]],
          "damping_matrix_n_s_per_mm": [[1.5, 0.2, 0.0], [0.2, 1.5, 0.3], [0.0, 0.3, 1.5]],
          "axes_deg": [10.0, 0.0, -5.0]},
    "C": {"stiffness_n_per_mm": [900.0, 1200.0, 500.0], "damping_n_s_per_mm": [2.0, 1.0, 1.0]},
}

#: (c) mount C replaced by a torque rod whose chassis end follows point R
ROD_LINK = {"chassis_point": "R", "chassis_mm": [420.0, -60.0, 10.0],
            "powertrain_mm": [250.0, -60.0, 30.0], "stiffness_n_per_mm": 800.0,
            "damping_n_s_per_mm": 2.0}
ROD_MOUNTS = {
    "A": {"axes_deg": [0.0, 30.0, 0.0], "stiffness_n_per_mm": [600.0, 400.0, 1500.0],
          "damping_n_s_per_mm": [1.5, 1.5, 1.5]},
    "B": {"stiffness_n_per_mm": [700.0, 450.0, 1600.0], "damping_n_s_per_mm": [1.5, 1.5, 1.5],
          "axes_deg": [0.0, -20.0, 0.0]},
}


def case_dict(case: str) -> dict:
    """The PF 2.4 powertrain as a dict with the mounts of case ``a``, ``b`` or ``c``."""
    d = copy.deepcopy(PF24)
    d["name"] = f"PF 2.4 case {case}"
    if case == "a":
        spec = INCLINED
    elif case == "b":
        spec = COUPLED
    elif case == "c":
        spec = ROD_MOUNTS
        d["links"] = {"R": copy.deepcopy(ROD_LINK)}
        del d["mounts"]["C"]
    else:
        raise ValueError(case)
    for m, upd in spec.items():
        base = {"location_mm": d["mounts"][m]["location_mm"]}
        base.update(copy.deepcopy(upd))
        d["mounts"][m] = base
    return d


def case(case_: str):
    return load_powertrain(case_dict(case_), name=f"case-{case_}")


def points(d: dict) -> dict[str, np.ndarray]:
    """Driven points of a powertrain dict: mounts' locations and links' chassis ends [mm]."""
    p = {m: np.array(v["location_mm"], float) for m, v in d["mounts"].items()}
    for lk in d.get("links", {}).values():
        p[lk["chassis_point"]] = np.array(lk["chassis_mm"], float)
    return p


def chassis_drive(pts: dict[str, np.ndarray], *, seconds=3.0, fs=512.0, rot_deg=2.0,
                  trans_mm=1.0, seed=0, Q=None, flex_mm=0.05, name="rot2") -> ChannelSet:
    """Rigid chassis motion (rotation up to ±``rot_deg`` about each axis, 0.5–12 Hz, about
    the point [-100, 0, 150] mm) plus ``trans_mm`` translation and a little per-point flex,
    sampled at the points ``pts`` [mm]; channels ``<point>_x, _y, _z`` [mm].

    With ``Q`` (3×3) the whole motion is rotated: points and displacements by Q (the
    rotated design's drive)."""
    n = int(seconds * fs)
    rng = np.random.default_rng(seed)
    sos = butter(4, [0.5, 12.0], btype="band", fs=fs, output="sos")
    ang = sosfiltfilt(sos, rng.standard_normal((n, 3)), axis=0)
    ang *= rot_deg / np.abs(ang).max(axis=0)
    tr = sosfiltfilt(sos, rng.standard_normal((n, 3)), axis=0)
    tr *= trans_mm / np.abs(tr).max(axis=0)
    Rc = Rotation.from_rotvec(np.deg2rad(ang)).as_matrix()
    ref = np.array([-100.0, 0.0, 150.0])
    cols, names = [], []
    for p, x0 in pts.items():
        flex = sosfiltfilt(sos, rng.standard_normal((n, 3)), axis=0)
        flex *= flex_mm / np.abs(flex).max()
        disp = np.einsum("nij,j->ni", Rc, x0 - ref) - (x0 - ref) + tr + flex
        if Q is not None:
            disp = disp @ np.asarray(Q).T
        for a, ax in enumerate("xyz"):
            cols.append(disp[:, a])
            names.append(f"{p}_{ax}")
    return ChannelSet.from_array(np.column_stack(cols), names, "mm", 1.0 / fs, name=name)
