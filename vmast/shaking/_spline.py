"""Compiled not-a-knot cubic spline coefficients of the drive (:func:`spline_rows`)."""

from __future__ import annotations

import numpy as np
from numba import njit


# no fast-math: every operation rounds as numpy's and LAPACK's (a fused multiply-add, a
# reassociated sum would not)
# one signature (any layout: the drive's columns are a slice of the frame's), compiled
# when this module is imported (from the cache after the first time)
@njit("int64(float64[:], float64[:, :], float64[:, :, :])", cache=True, error_model="numpy",
      no_cfunc_wrapper=True)  # see _kernels._JIT
def spline_rows(x, y, out):
    """``scipy.interpolate.CubicSpline(x, y, axis=0).c`` of ``y`` (n, m), n ≥ 4, into
    ``out`` (4, n − 1, m): scipy's operations in its order, so bit for bit its result —
    the slopes' tridiagonal system solved with LAPACK ``dgtsv``'s arithmetic (what
    ``scipy.linalg.solve_banded`` runs for it) on its path without row interchanges, the
    right-hand sides a row at a time. Returns 0, or −1 (``out`` part-written) when the
    elimination would need an interchange (``|d_i| < |dl_i|``) or meets a zero pivot: the
    caller takes scipy's spline then. Evenly spaced knots never need one.

    Without work arrays of the drive's size (on a virtual machine the first touch of fresh
    memory costs more than the arithmetic): the spline's slopes are solved for in place in
    ``out[2]`` (their last row aside), the secant slopes are recomputed where needed (the
    same operations, the same values), and only the diagonal is kept."""
    n = x.shape[0]
    m = y.shape[1]
    sl = out[2]                     # the slopes s_i, i < n − 1; s_n−1 in last
    last = np.empty(m)
    d = np.empty(n)                 # the diagonal, eliminated
    # the matrix (scipy's banded rows): d = (dx_1, 2 (dx_i−1 + dx_i)…, dx_n−3),
    # du = (x_2 − x_0, dx_0, …, dx_n−3), dl = (dx_1, …, dx_n−2, x_n−1 − x_n−3)
    dx0 = x[1] - x[0]
    dx1 = x[2] - x[1]
    dd = x[2] - x[0]
    d[0] = dx1
    # the first row's right-hand side (not-a-knot)
    e0 = (dx0 + 2 * dd) * dx1
    e1 = dx0 * dx0
    for j in range(m):
        s0 = (y[1, j] - y[0, j]) / dx0
        s1 = (y[2, j] - y[1, j]) / dx1
        sl[0, j] = (e0 * s0 + e1 * s1) / dd
    # rows 1 … n − 2: their right-hand side 3 (dx_i s_i−1 + dx_i−1 s_i), then dgtsv's
    # elimination of row i − 1 from it (fact = dl_i−1 / d_i−1, d_i −= fact · du_i−1)
    for i in range(1, n - 1):
        a = x[i] - x[i - 1]             # dx_i−1
        h = x[i + 1] - x[i]             # dx_i
        dli = h                         # dl_i−1 = dx_i
        dui = dd if i == 1 else x[i - 1] - x[i - 2]     # du_i−1
        if abs(d[i - 1]) < abs(dli) or d[i - 1] == 0.0:
            return -1
        f = dli / d[i - 1]
        d[i] = 2 * (a + h) - f * dui
        for j in range(m):
            sa = (y[i, j] - y[i - 1, j]) / a
            sb = (y[i + 1, j] - y[i, j]) / h
            sl[i, j] = 3 * (h * sa + a * sb) - f * sl[i - 1, j]
    # the last row (not-a-knot) and its elimination
    hl = x[n - 1] - x[n - 2]            # dx_n−2
    hp = x[n - 2] - x[n - 3]            # dx_n−3
    dd = x[n - 1] - x[n - 3]
    dli = dd
    dui = hp if n > 3 else x[2] - x[0]
    if abs(d[n - 2]) < abs(dli) or d[n - 2] == 0.0:
        return -1
    f = dli / d[n - 2]
    d[n - 1] = hp - f * dui
    if d[n - 1] == 0.0:
        return -1
    e0 = hl * hl
    e1 = (2 * dd + hl) * hp
    for j in range(m):
        sa = (y[n - 2, j] - y[n - 3, j]) / hp
        sb = (y[n - 1, j] - y[n - 2, j]) / hl
        last[j] = (e0 * sa + e1 * sb) / dd - f * sl[n - 2, j]
    # back substitution (dgtsv subtracts DL(i)·b(i+2), zero without interchanges: x − 0
    # is x); du_n−2 = dx_n−3, du_i = dx_i−1 (du_0 = x_2 − x_0)
    for j in range(m):
        last[j] = last[j] / d[n - 1]
    for j in range(m):
        sl[n - 2, j] = (sl[n - 2, j] - dui * last[j]) / d[n - 2]
    for i in range(n - 3, -1, -1):
        dui = x[2] - x[0] if i == 0 else x[i] - x[i - 1]
        for j in range(m):
            sl[i, j] = (sl[i, j] - dui * sl[i + 1, j]) / d[i]
    # the Hermite coefficients, highest power first: t = (s_i + s_i+1 − 2 slope) / dx,
    # c0 = t / dx, c1 = (slope − s_i) / dx − t, c2 = s_i (in place), c3 = y_i
    for i in range(n - 1):
        h = x[i + 1] - x[i]
        for j in range(m):
            s0 = sl[i, j]
            s1 = last[j] if i == n - 2 else sl[i + 1, j]
            sp = (y[i + 1, j] - y[i, j]) / h
            t = (s0 + s1 - 2 * sp) / h
            out[0, i, j] = t / h
            out[1, i, j] = (sp - s0) / h - t
            out[3, i, j] = y[i, j]
    return 0
