"""Rigid-body aggregation of N triaxial accelerometers at a reference point (thesis Eq. 4.1).

For accelerometer i at ``r_i`` from the reference point G (chassis frame)::

    a_i = a_G + α × r_i (+ ω × (ω × r_i))  =  [I, −[r_i]×] · [a_G; α] (+ c_i)

Stacking the N accelerometers gives a constant (3N × 6) matrix ``M``; its pseudo-inverse
is computed once and applied to all samples in one matrix product. ``M`` has rank 6 only
if the accelerometers are not collinear.
"""

from __future__ import annotations

from dataclasses import dataclass

import numba
import numpy as np

from vmast.drivefile.kinematics import skew
from vmast.errors import InputError

__all__ = ["RigidFit", "rigid_matrix", "rigid_fit", "centripetal"]


def rigid_matrix(r: np.ndarray) -> np.ndarray:
    """The (3N × 6) matrix of Eq. 4.1 for accelerometer vectors ``r`` (N, 3) [m]."""
    r = np.asarray(r, dtype=np.float64)
    blocks = [np.hstack([np.eye(3), -skew(ri)]) for ri in r]
    return np.vstack(blocks)


@dataclass(frozen=True)
class RigidFit:
    """The least-squares rigid fit.

    Attributes
    ----------
    matrix : (3N, 6) array
    pinv : (6, 3N) array
    rank : int
    condition : float
        2-norm condition number of ``matrix`` (its length scale is [m]).
    """

    matrix: np.ndarray
    pinv: np.ndarray
    rank: int
    condition: float

    def solve(self, accel: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``a_G`` [m/s²] and ``α`` [rad/s²], each (n, 3), from (n, 3N) accelerations."""
        q = accel @ self.pinv.T
        return q[:, :3], q[:, 3:]

    def regenerate(self, a_g: np.ndarray, alpha: np.ndarray) -> np.ndarray:
        """Rigid accelerations (n, 3N) [m/s²] (tangential terms only) from ``a_G``, ``α``."""
        return np.hstack([a_g, alpha]) @ self.matrix.T


def rigid_fit(r: np.ndarray, *, names: list[str] | None = None) -> RigidFit:
    """Build the rigid fit for accelerometer vectors ``r`` (N, 3) [m], checking the rank.

    Raises
    ------
    InputError
        If the accelerometers are (nearly) collinear, so that the rotation about the line
        through them cannot be determined.
    """
    r = np.asarray(r, dtype=np.float64)
    names = names or [str(i) for i in range(len(r))]
    M = rigid_matrix(r)
    s = np.linalg.svd(M, compute_uv=False)
    scale = max(float(np.max(np.abs(r))), 1e-12)
    tol = 1e-6 * max(1.0, scale)
    rank = int(np.sum(s > tol))
    if rank < 6:
        d = r - r.mean(axis=0)
        spread = float(np.linalg.svd(d, compute_uv=False)[1]) if len(r) > 1 else 0.0
        raise InputError(
            f"accelerometers {', '.join(names)} are collinear (the rigid-fit matrix has rank "
            f"{rank} < 6; their spread off the line through them is {spread * 1e3:.3g} mm): "
            f"the rotation about that line cannot be determined")
    return RigidFit(matrix=M, pinv=np.linalg.pinv(M), rank=rank, condition=float(s[0] / s[-1]))


def centripetal(omega: np.ndarray, r: np.ndarray) -> np.ndarray:
    """Centripetal accelerations ``ω × (ω × r_i)`` (n, 3N) [m/s²] for ω (n, 3) [rad/s]."""
    w = np.ascontiguousarray(omega, dtype=np.float64)
    rr = np.ascontiguousarray(r, dtype=np.float64).reshape(-1, 3)
    out = np.empty((w.shape[0], 3 * rr.shape[0]))
    _centripetal(w, rr, out)
    return out


@numba.njit(cache=True)
def _centripetal(w, r, out):  # pragma: no cover - compiled
    # ω × (ω × r) = ω (ω·r) − r |ω|²
    for k in range(w.shape[0]):
        wx, wy, wz = w[k, 0], w[k, 1], w[k, 2]
        ww = wx * wx + wy * wy + wz * wz
        for i in range(r.shape[0]):
            wr = wx * r[i, 0] + wy * r[i, 1] + wz * r[i, 2]
            out[k, 3 * i] = wx * wr - r[i, 0] * ww
            out[k, 3 * i + 1] = wy * wr - r[i, 1] * ww
            out[k, 3 * i + 2] = wz * wr - r[i, 2] * ww
