"""Compiled least-squares rotation of point sets, per sample (:func:`best_rotations`)."""

from __future__ import annotations

import math

import numpy as np
from numba import njit


@njit(cache=True, error_model="numpy", no_cfunc_wrapper=True)  # see _kernels._JIT
def best_rotations(p0, q, out):
    """Rotation vectors ``out`` (n, 3) [rad] of the proper rotations R minimising
    Σ_i |R p0_i − q_n,i|² for the centred point set ``p0`` (m, 3) and the first m points of
    each sample of ``q`` (n, ≥ m, 3), centred here.

    Horn's quaternion method: the eigenvector of the largest eigenvalue λ of his symmetric,
    traceless 4×4 matrix N; λ by Newton's method on N's characteristic polynomial
    ``λ⁴ + c2 λ² + c1 λ + c0`` from above (λ ≤ (Σ|p0|² + Σ|q|²)/2), the eigenvector as the
    best-conditioned row of the adjugate of N − λI, which has rank one (Theobald's QCP,
    2005). The same optimum as the SVD (Kabsch) to round-off (tested up to 170°); one pass
    per sample, no temporaries."""
    m = p0.shape[0]
    e0 = 0.0
    for i in range(m):
        for a in range(3):
            e0 += p0[i, a] * p0[i, a]
    S = np.empty((3, 3))
    N = np.empty((4, 4))
    M = np.empty((4, 4))
    v = np.empty(4)
    best = np.empty(4)
    qc = np.empty((m, 3))
    for n in range(q.shape[0]):
        for a in range(3):
            mean = 0.0
            for i in range(m):
                mean += q[n, i, a]
            mean /= m
            for i in range(m):
                qc[i, a] = q[n, i, a] - mean
        eq = 0.0
        for a in range(3):
            for b in range(3):
                s = 0.0
                for i in range(m):
                    s += p0[i, a] * qc[i, b]
                S[a, b] = s
        for i in range(m):
            for a in range(3):
                eq += qc[i, a] * qc[i, a]
        sxx, sxy, sxz = S[0, 0], S[0, 1], S[0, 2]
        syx, syy, syz = S[1, 0], S[1, 1], S[1, 2]
        szx, szy, szz = S[2, 0], S[2, 1], S[2, 2]
        N[0, 0] = sxx + syy + szz
        N[0, 1] = N[1, 0] = syz - szy
        N[0, 2] = N[2, 0] = szx - sxz
        N[0, 3] = N[3, 0] = sxy - syx
        N[1, 1] = sxx - syy - szz
        N[1, 2] = N[2, 1] = sxy + syx
        N[1, 3] = N[3, 1] = szx + sxz
        N[2, 2] = -sxx + syy - szz
        N[2, 3] = N[3, 2] = syz + szy
        N[3, 3] = -sxx - syy + szz
        ss = 0.0
        for a in range(3):
            for b in range(3):
                ss += S[a, b] * S[a, b]
        c2 = -2.0 * ss
        c1 = -8.0 * (sxx * (syy * szz - syz * szy) - sxy * (syx * szz - syz * szx)
                     + sxz * (syx * szy - syy * szx))
        # det N by Laplace expansion in 2×2 minors of its first two and last two rows
        c0 = (_m2(N, 0, 1, 0, 1) * _m2(N, 2, 3, 2, 3) - _m2(N, 0, 1, 0, 2) * _m2(N, 2, 3, 1, 3)
              + _m2(N, 0, 1, 0, 3) * _m2(N, 2, 3, 1, 2) + _m2(N, 0, 1, 1, 2) * _m2(N, 2, 3, 0, 3)
              - _m2(N, 0, 1, 1, 3) * _m2(N, 2, 3, 0, 2) + _m2(N, 0, 1, 2, 3) * _m2(N, 2, 3, 0, 1))
        lam = 0.5 * (e0 + eq)
        for _ in range(60):
            x2 = lam * lam
            b = (x2 + c2) * lam
            a = b + c1
            delta = (a * lam + c0) / (2.0 * x2 * lam + b + a)
            lam = lam - delta
            if abs(delta) <= 1e-14 * abs(lam):
                break
        for r in range(4):
            for c in range(4):
                M[r, c] = N[r, c]
            M[r, r] -= lam
        # the adjugate of the rank-3 matrix M is ∝ v vᵀ: its best-conditioned row is v
        bn = -1.0
        for i in range(4):
            nv = 0.0
            for j in range(4):
                sg = 1.0 if (i + j) % 2 == 0 else -1.0
                v[j] = sg * _det3(M, i, j)
                nv += v[j] * v[j]
            if nv > bn:
                bn = nv
                for j in range(4):
                    best[j] = v[j]
        sc = 1.0 / math.sqrt(bn)
        w = best[0] * sc
        x = best[1] * sc
        y = best[2] * sc
        z = best[3] * sc
        if w < 0.0:
            w, x, y, z = -w, -x, -y, -z
        s = math.sqrt(x * x + y * y + z * z)
        f = 2.0 / w if s < 1e-12 else 2.0 * math.atan2(s, w) / s
        out[n, 0] = f * x
        out[n, 1] = f * y
        out[n, 2] = f * z


@njit(cache=True, error_model="numpy", inline="always")
def _m2(N, r0, r1, a, b):
    return N[r0, a] * N[r1, b] - N[r0, b] * N[r1, a]


@njit(cache=True, error_model="numpy", inline="always")
def _det3(M, skip_r, skip_c):
    """The 3×3 minor of M without row ``skip_r`` and column ``skip_c``."""
    r0 = 1 if skip_r == 0 else 0
    r1 = 2 if skip_r <= 1 else 1
    r2 = 3 if skip_r <= 2 else 2
    c0 = 1 if skip_c == 0 else 0
    c1 = 2 if skip_c <= 1 else 1
    c2 = 3 if skip_c <= 2 else 2
    a, b, c = M[r0, c0], M[r0, c1], M[r0, c2]
    d, e, f = M[r1, c0], M[r1, c1], M[r1, c2]
    g, h, i = M[r2, c0], M[r2, c1], M[r2, c2]
    return a * (e * i - f * h) - b * (d * i - f * g) + c * (d * h - e * g)
