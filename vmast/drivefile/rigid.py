"""Rigid-body aggregation of N triaxial accelerometers at a reference point (thesis Eq. 4.1).

For accelerometer i at ``r_i`` from the reference point G (chassis frame)::

    a_i = a_G + α × r_i (+ ω × (ω × r_i))  =  [I, −[r_i]×] · [a_G; α] (+ c_i)

Stacking the N accelerometers gives a constant (3N × 6) matrix ``M``; its pseudo-inverse
is computed once and applied to all samples in one compiled pass (no BLAS call: a
(n × 3N) · (3N × 6) product is memory-bound, and OpenBLAS's threads only compete with the
caller for the cores). ``M`` has rank 6 only if the accelerometers are not collinear.
"""

from __future__ import annotations

from dataclasses import dataclass

import numba
import numpy as np

from vmast.drivefile.kinematics import skew
from vmast.errors import InputError

__all__ = ["RigidFit", "rigid_matrix", "rigid_fit", "centripetal", "project", "distance_changes"]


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

    def solve(self, accel: np.ndarray, minus: np.ndarray | None = None
              ) -> tuple[np.ndarray, np.ndarray]:
        """``a_G`` [m/s²] and ``α`` [rad/s²], each (n, 3), from (n, 3N) accelerations.

        With ``minus`` (n, 3N) the fit is that of ``accel − minus`` (e.g. the centripetal
        terms), without making the difference as an array.
        """
        a = _as2d(accel)
        c = a[:0] if minus is None else _as2d(minus)
        # project()'s product, its two halves written to C-ordered arrays of their own (the
        # compiled passes they go on to are specialised for those): no (n, 6) array to split
        a_g, alpha = np.empty((a.shape[0], 3)), np.empty((a.shape[0], 3))
        _kernel(a)(a, c, minus is not None, np.ascontiguousarray(self.pinv), a_g, alpha)
        return a_g, alpha

    def regenerate(self, a_g: np.ndarray, alpha: np.ndarray, plus: np.ndarray | None = None
                   ) -> np.ndarray:
        """Rigid accelerations (n, 3N) [m/s²] (tangential terms only) from ``a_G``, ``α``;
        with ``plus`` (n, 3N) added (e.g. the centripetal terms)."""
        g, al = _as2d(a_g), _as2d(alpha)
        c = g[:0, :0] if plus is None else _as2d(plus)
        out = np.empty((g.shape[0], self.matrix.shape[0]))
        _regenerate(g, al, c, plus is not None, np.ascontiguousarray(self.matrix), out)
        return out


def _as2d(x: np.ndarray) -> np.ndarray:
    x = np.asarray(x, dtype=np.float64)
    return x if x.ndim == 2 else x.reshape(x.shape[0], -1)


def project(x: np.ndarray, W: np.ndarray, minus: np.ndarray | None = None) -> np.ndarray:
    """``(x − minus) @ W`` for a tall (n, m) ``x`` and a small (m, p) ``W``, in one compiled
    pass (see the module docstring: no BLAS threads, no difference array)."""
    a = _as2d(x)
    c = a[:0] if minus is None else _as2d(minus)
    Wt = np.ascontiguousarray(np.asarray(W, dtype=np.float64).T)
    out = np.empty((a.shape[0], Wt.shape[0]))
    _kernel(a)(a, c, minus is not None, Wt, out, out[:0, :0])
    return out


def _kernel(a: np.ndarray):
    """The compiled product for ``a``'s width: the row's nine (three) values held in
    registers for three accelerometers (the residual basis), the general loop otherwise;
    each output summed in the same order, so the same numbers."""
    if a.ndim == 2 and a.shape[1] == 9:
        return _project9
    if a.ndim == 2 and a.shape[1] == 3:
        return _project3
    return _project


@numba.njit(cache=True)
def _regenerate(g, al, c, add, M, out):  # pragma: no cover - compiled
    n = g.shape[0]
    m = M.shape[0]
    for k in range(n):
        g0, g1, g2, a0, a1, a2 = g[k, 0], g[k, 1], g[k, 2], al[k, 0], al[k, 1], al[k, 2]
        for j in range(m):
            v = (g0 * M[j, 0] + g1 * M[j, 1] + g2 * M[j, 2] + a0 * M[j, 3] + a1 * M[j, 4]
                 + a2 * M[j, 5])
            out[k, j] = v + c[k, j] if add else v


@numba.njit(cache=True)
def _project(a, c, sub, Wt, out_a, out_b):  # pragma: no cover - compiled
    # (a − c) Wᵀ (a alone unless sub) row by row, columns [0, k) of the product into out_a
    # and the rest into out_b (k = out_a's width: all of it for project())
    n, m = a.shape
    p = Wt.shape[0]
    k = out_a.shape[1]
    row = np.empty(m)
    for r in range(n):
        for j in range(m):
            row[j] = a[r, j] - c[r, j] if sub else a[r, j]
        for i in range(p):
            acc = 0.0
            for j in range(m):
                acc += row[j] * Wt[i, j]
            if i < k:
                out_a[r, i] = acc
            else:
                out_b[r, i - k] = acc


@numba.njit(cache=True)
def _project9(a, c, sub, Wt, out_a, out_b):  # pragma: no cover - compiled
    # _project for a row of 9: the row in locals, each output 0.0 + v0 w0 + ... + v8 w8
    # added in _project's order (twice as fast: no row array stored and reloaded)
    n = a.shape[0]
    p = Wt.shape[0]
    k = out_a.shape[1]
    for r in range(n):
        if sub:
            v0, v1, v2 = a[r, 0] - c[r, 0], a[r, 1] - c[r, 1], a[r, 2] - c[r, 2]
            v3, v4, v5 = a[r, 3] - c[r, 3], a[r, 4] - c[r, 4], a[r, 5] - c[r, 5]
            v6, v7, v8 = a[r, 6] - c[r, 6], a[r, 7] - c[r, 7], a[r, 8] - c[r, 8]
        else:
            v0, v1, v2 = a[r, 0], a[r, 1], a[r, 2]
            v3, v4, v5 = a[r, 3], a[r, 4], a[r, 5]
            v6, v7, v8 = a[r, 6], a[r, 7], a[r, 8]
        for i in range(p):
            acc = (((((((((0.0 + v0 * Wt[i, 0]) + v1 * Wt[i, 1]) + v2 * Wt[i, 2])
                        + v3 * Wt[i, 3]) + v4 * Wt[i, 4]) + v5 * Wt[i, 5])
                      + v6 * Wt[i, 6]) + v7 * Wt[i, 7]) + v8 * Wt[i, 8])
            if i < k:
                out_a[r, i] = acc
            else:
                out_b[r, i - k] = acc


@numba.njit(cache=True)
def _project3(a, c, sub, Wt, out_a, out_b):  # pragma: no cover - compiled
    # _project9 for a row of 3
    n = a.shape[0]
    p = Wt.shape[0]
    k = out_a.shape[1]
    for r in range(n):
        if sub:
            v0, v1, v2 = a[r, 0] - c[r, 0], a[r, 1] - c[r, 1], a[r, 2] - c[r, 2]
        else:
            v0, v1, v2 = a[r, 0], a[r, 1], a[r, 2]
        for i in range(p):
            acc = ((0.0 + v0 * Wt[i, 0]) + v1 * Wt[i, 1]) + v2 * Wt[i, 2]
            if i < k:
                out_a[r, i] = acc
            else:
                out_b[r, i - k] = acc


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


def distance_changes(pos: np.ndarray, r: np.ndarray, pairs: list[tuple[int, int]]
                     ) -> np.ndarray:
    """Change of the distance between points i and j, ``|p_i − p_j| − |r_i − r_j|``, for
    each pair: (n, pairs), from positions ``pos`` (n, k, 3) and initial points ``r`` (k, 3).

    The numbers of ``np.linalg.norm(pos[:, i] - pos[:, j], axis=1) - np.linalg.norm(r[i] -
    r[j])`` (the squares summed in the same order), in one pass.
    """
    pos = np.ascontiguousarray(pos, dtype=np.float64)
    rr = np.asarray(r, dtype=np.float64)
    ij = np.array(pairs, dtype=np.int64).reshape(-1, 2)
    c = np.array([np.linalg.norm(rr[i] - rr[j]) for i, j in ij])
    out = np.empty((pos.shape[0], ij.shape[0]))
    _distance_changes(pos, ij, c, out)
    return out


@numba.njit(cache=True)
def _distance_changes(pos, ij, c, out):  # pragma: no cover - compiled
    for k in range(pos.shape[0]):
        for q in range(ij.shape[0]):
            i, j = ij[q, 0], ij[q, 1]
            d0 = pos[k, i, 0] - pos[k, j, 0]
            d1 = pos[k, i, 1] - pos[k, j, 1]
            d2 = pos[k, i, 2] - pos[k, j, 2]
            out[k, q] = np.sqrt((d0 * d0 + d1 * d1) + d2 * d2) - c[q]
