"""Compile (on the first run) or load (on every later one) the compiled kernels up front.

The drive-file, shaking and fatigue kernels are numba functions compiled on first use and
then kept in the persistent cache of :mod:`vmast._numba_cache` (shared by every process,
clone and install of the same source). :func:`warm_up` runs each of them once on a tiny
synthetic event, so that a server's setup or a worker's start pays the compile (tens of
seconds, once per source version and machine) or the cache load (about a second) instead
of the first job; :func:`kernels_cached` tells beforehand whether there is anything to
compile (the CLI then says so).
"""

from __future__ import annotations

import hashlib
import importlib
import importlib.util
import time
from dataclasses import dataclass
from pathlib import Path

__all__ = ["KERNEL_MODULES", "WarmUp", "kernels_cached", "warm_up", "cache_dir"]

#: the modules holding compiled kernels
KERNEL_MODULES = ("vmast.drivefile.kinematics", "vmast.drivefile.rigid", "vmast.drivefile.signal",
                  "vmast.quality.faults",
                  "vmast.shaking._kernels", "vmast.fatigue._kernels")

#: the PF 2.4 powertrain on its basic bushings (thesis Table 6.1); curves, rotational
#: bushings and torque use the same compiled kernels with other array contents
_POWERTRAIN = {
    "name": "warm-up", "mass_kg": 244.0, "cm_mm": [-223.0, 25.0, 145.0],
    "inertia_kg_mm2": {"xx": 19.062e6, "yy": 9.324e6, "zz": 16.234e6, "xy": -1.510e6,
                       "yz": 0.272e6, "xz": 2.417e6},
    "mounts": {m: {"location_mm": loc, "stiffness_n_per_mm": [2000.0] * 3,
                   "damping_n_s_per_mm": [15.0] * 3}
               for m, loc in (("A", [-182.0, -453.0, 370.0]), ("B", [-200.0, 492.0, 391.0]),
                              ("C", [184.0, -131.0, -86.0]))},
}


@dataclass(frozen=True)
class WarmUp:
    """What :func:`warm_up` did: ``compiled`` (anything was missing from the cache),
    ``seconds`` (wall time), ``cache_dir``."""

    compiled: bool
    seconds: float
    cache_dir: str


def cache_dir() -> Path:
    """The persistent kernel cache directory (``$NUMBA_CACHE_DIR`` or the user cache)."""
    from vmast._numba_cache import cache_root
    return cache_root()


def _marker() -> Path:
    """The file :func:`warm_up` leaves in the cache once every kernel is compiled: named by
    the kernel sources' content, the numba and Python versions and the host CPU, so any
    change of those asks for a new warm-up."""
    import platform
    import sys

    import llvmlite.binding as llvm
    import numba

    from vmast._numba_cache import _content_digest
    h = hashlib.sha256()
    for name in KERNEL_MODULES:
        spec = importlib.util.find_spec(name)
        h.update(f"{name}:{_content_digest(spec.origin)};".encode())
    h.update(f"{numba.__version__};{sys.version};{platform.machine()};"
             f"{llvm.get_host_cpu_name()};{llvm.get_host_cpu_features().flatten()}".encode())
    return cache_dir() / f"warm-{h.hexdigest()[:24]}.ok"


def kernels_cached() -> bool:
    """True if :func:`warm_up` has compiled every kernel of this source version on this
    machine into the cache already (nothing to compile); False when in doubt."""
    try:
        return _marker().is_file()
    except Exception:
        return False


def warm_up() -> WarmUp:
    """Run the default path's kernels once on a 2 s synthetic event (drive file, the
    ``accurate`` (ETDRK4) and ``heun`` shakes, rainflow and damage); returns what it did.
    ``rk4`` — also the integrator of dynamic mounts, whose kernels are a specialisation of
    their own anyway — compiles at its first use."""
    t0 = time.perf_counter()
    compiled = not kernels_cached()
    import numpy as np

    from vmast.config import load_powertrain
    from vmast.drivefile import make_drive_file
    from vmast.fatigue import FatigueSettings, correlate, fatigue_table, rainflow, rainflow_matrix
    from vmast.shaking import shake
    from vmast.synthetic import make_event

    ev = make_event(duration_s=2.0, fs_hz=512.0, seed=0, ramp_s=0.25)
    res = make_drive_file(ev.event, ev.vehicle, preset="accurate")
    make_drive_file(ev.event, ev.vehicle, preset="thesis")
    pt = load_powertrain(_POWERTRAIN)
    loads = shake(res.drive, pt).loads
    shake(res.drive, pt, method="heun")
    # the frame side's rotation fit of models with rotational bushings
    from vmast.shaking._rotfit import best_rotations

    p0 = np.eye(3) - 1.0 / 3.0
    best_rotations(p0, p0[None].copy(), np.empty((1, 3)))
    chans = [loads[n] for n in loads.names if n.startswith("F_")][:2]
    for residue in ("half", "repeat"):
        fatigue_table(chans, FatigueSettings(residue=residue))
    x = chans[0].data
    rainflow_matrix(rainflow(x, gate=0.01 * float(np.ptp(x))))
    correlate(chans[0], chans[1], FatigueSettings())
    try:
        marker = _marker()
        marker.parent.mkdir(parents=True, exist_ok=True)
        marker.write_text("compiled kernels of this source version are in this directory\n")
    except OSError:     # a read-only cache: numba fell back to its own locations
        pass
    return WarmUp(compiled=compiled, seconds=time.perf_counter() - t0,
                  cache_dir=str(cache_dir()))
