"""Exponential time differencing (ETDRK4, Cox & Matthews 2002) for the `accurate` shake.

The mount system is weakly nonlinear: small rotations, smooth stiffness curves. Split the
equations of motion ``ẏ = f(y, u(t))`` about a reference state ``y_r`` and drive ``u_r``
(the static equilibrium and the drive's first sample) into

    ż = A z + b(t) + g(z, t),        z = y − y_r,

with ``A = ∂f/∂y`` and ``b(t) = f(y_r, u_r) + B_x (x_f(t) − x_r) + B_v (v_f(t) − v_r) +
B_m (M_H(t) − M_r)`` the linearised forcing. Within a sample interval the drive is the cubic
spline of :func:`vmast.shaking._kernels.run_rk4`, so ``b`` is a cubic polynomial of the local
time and its part of the variation-of-constants integral is exact (``φ``-functions of ``hA``);
the stiff linear dynamics are exact too (``e^{hA}``); only the nonlinear remainder ``g``
(``f`` minus its linearisation, evaluated with the full right-hand side) is integrated by the
fourth-order ETD Runge–Kutta stages. A purely linear model is therefore integrated exactly up
to round-off, whatever the step.

The matrices (:func:`vmast.shaking.etd.etd_matrices`) depend on the design and the step
only. Stages per step (``N`` is ``g``; ``I₁``, ``I₂`` the exact forcing integrals over the two
half steps, ``I`` over the whole step):

    a = E₂ z + I₁ + Q N(z, t)
    b = E₂ z + I₁ + Q N(a, t + h/2)
    c = E₂ a + I₂ + Q (2 N(b, t + h/2) − N(z, t))
    z⁺ = E z + I + F₁ N(z, t) + 2 F₂ (N(a) + N(b)) + F₃ N(c, t + h)

with ``E = e^{hA}``, ``E₂ = e^{hA/2}``, ``Q = (h/2) φ₁(hA/2)``, ``F₁ = h(φ₁ − 3φ₂ + 4φ₃)``,
``F₂ = h(φ₂ − 2φ₃)``, ``F₃ = h(4φ₃ − φ₂)`` (``φ`` of ``hA``). Only for models without
dynamic mount states (their internal states follow the RK4 loop).

Stiffness curves (PCHIP tables) are C¹ only: their second derivatives jump at every knot,
and a step whose stages straddle one is only third-order accurate, with an error that jumps
about with the step. So the stages do not look the tables up: each continues the piece
that holds the deflection at the step's start (:func:`vmast.shaking._kernels.rhs`'s table
modes), a smooth force law within the step, and a knot crossed (seen at stage ``c``, the
step's end) is corrected after the step by the force the continued piece missed,
``g = P_n(δ) − P_o(δ) = ½ Δ₂ e² + ⅙ Δ₃ e³`` beyond the knot ``x_m`` (``e = δ − x_m``;
``Δ₂``, ``Δ₃`` the jumps of the second and third derivatives; value and slope agree): with
``δ(τ)`` the quadratic through the start's deflection and rate and stage c's deflection,
``τ*`` its crossing and ``L = h − τ*``, the state gains ``B G₀ + A B G₁``, ``G₀ = ∫₀^L g``,
``G₁ = ∫₀^L (L − σ) g`` (closed forms), ``B`` the axis's direction in the rates of v and ω —
the variation of constants to O(h⁴) per crossing. Curve models converge at fourth order
(tests/shaking/test_knot_correction.py); a knot costs the steps that cross it a few tens of
flops, where taking them again at half the step cost four steps (docs/operations.md, Run M).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit
from numba.core import config as _numba_config

from vmast.shaking._kernels import (
    _JIT,
    NONFINITE,
    OK,
    _finite,
    _normalise,
    _outputs,
    _spline_at,
    _torque_at,
    _work_arrays,
    drive_at_sample,
    rhs,
)

#: the state's position rows (x, 0:3): their remainder N is zero, since ẋ = v exactly
NP0 = 3


#: the matrices are stored transposed, a column per row, each padded to ``LANES`` elements
#: (ny = 13 for the models ETDRK4 runs); a product is a sum of scaled columns (:func:`_colsum`)
LANES = 16

# _colsum is compiled with LLVM's SLP vectoriser, which numba leaves off by default, and
# eagerly (its one signature, at import or from the cache), so that it never depends on what
# else a process compiled first; nothing else is compiled with it
_slp = _numba_config.SLP_VECTORIZE
_numba_config.SLP_VECTORIZE = 1
try:
    @njit("void(float64[:, ::1], float64[::1], float64[::1])", cache=True,
          fastmath={"contract"}, error_model="numpy", no_cfunc_wrapper=True,
          no_cpython_wrapper=True)
    def _colsum(M, w, acc):
        """``acc[:LANES] = Σ_c M[c] w[c]`` over M's rows (``M`` (nc, LANES): a transposed
        matrix, :data:`LANES` wide; ``w`` at least nc long): whole columns at a time. The
        sums are sixteen scalars, not an array, so that they stay in registers (an array
        could alias ``M``), and the SLP vectoriser packs them into vector FMAs (two zmm or
        four ymm per column): 13×43 in 42 ns against 65 ns for row dot products and 87 ns
        for the scalar code numba makes of this without it."""
        a0 = a1 = a2 = a3 = a4 = a5 = a6 = a7 = a8 = a9 = a10 = a11 = a12 = a13 = a14 = a15 = 0.0
        for c in range(M.shape[0]):
            wc = w[c]
            a0 += M[c, 0] * wc
            a1 += M[c, 1] * wc
            a2 += M[c, 2] * wc
            a3 += M[c, 3] * wc
            a4 += M[c, 4] * wc
            a5 += M[c, 5] * wc
            a6 += M[c, 6] * wc
            a7 += M[c, 7] * wc
            a8 += M[c, 8] * wc
            a9 += M[c, 9] * wc
            a10 += M[c, 10] * wc
            a11 += M[c, 11] * wc
            a12 += M[c, 12] * wc
            a13 += M[c, 13] * wc
            a14 += M[c, 14] * wc
            a15 += M[c, 15] * wc
        acc[0] = a0
        acc[1] = a1
        acc[2] = a2
        acc[3] = a3
        acc[4] = a4
        acc[5] = a5
        acc[6] = a6
        acc[7] = a7
        acc[8] = a8
        acc[9] = a9
        acc[10] = a10
        acc[11] = a11
        acc[12] = a12
        acc[13] = a13
        acc[14] = a14
        acc[15] = a15
finally:
    _numba_config.SLP_VECTORIZE = _slp


@njit(**_JIT)
def run_etd4(y0, yref, cdrive, ctorque, dt, nsub, mp, m2t, qmt, m4t, amt, pre, max_defl,
             max_pitch, out, states):
    """ETDRK4 with ``nsub`` steps per sample interval ``dt`` on the drive's cubic splines
    (``cdrive`` (4, n-1, 3 nrow), ``ctorque`` (4, n-1), as :func:`run_rk4`).

    Matrices (:func:`vmast.shaking.etd.etd_setup`), transposed for :func:`_colsum` (a row per
    column, :data:`LANES` wide), with N's zero position rows left out (``nn = ny − NP0`` rows
    of N, the columns ``NP0:`` of the matrices that multiply it): ``m2t`` (ny + nn, LANES)
    ``[E₂ Q]ᵀ``, ``qmt`` (nn, LANES) = Qᵀ, ``m4t`` (ny + 3 nn, LANES) ``[E F₁ 2F₂ F₃]ᵀ``,
    ``amt`` (ny, LANES) = (A's rows ``NP0:``)ᵀ. ``pre`` (n-1, nsub, 6, ny): per step the
    exact forcing integrals ``I₁``, ``I₂``, ``I`` and the forcing ``b`` at the step's start,
    middle and end (:func:`vmast.shaking.etd.forcing_terms`). Returns (status, sample index
    of the failure or n)."""
    nseg = cdrive.shape[1]
    n = nseg + 1
    nm = mp[0].shape[0]
    nl = mp[18].shape[0]
    nrow = nm + nl + 1
    ny = y0.shape[0]
    # the remainder N of the position rows is zero (ẋ = v is linear): only its rows
    # NP0..ny-1 are kept, and the matrices take N's columns from those rows only
    nn = ny - NP0
    h = dt / nsub
    hh = 0.5 * h
    y = y0.copy()
    # operands: w2 = [z, N(z)] for a, [a, 2 N(b) − N(z)] for c; w4 = [z, N(z), N(a) + N(b),
    # N(c)] for the step (N compact: nn rows)
    w2 = np.empty(ny + nn)
    w4 = np.empty(ny + 3 * nn)
    vs = np.empty((3, ny))      # stage states a, b, c (relative to yref)
    sv = np.empty(ny)           # the state whose A-product the remainder subtracts
    na = np.empty(nn)           # N(a)
    dn = np.empty(nn)           # N(a) − N(z)
    acc = np.empty(LANES)       # a product
    yt = np.empty(ny)
    k1 = np.empty(ny)
    kk = np.empty(ny)
    wk = _work_arrays(nm, nl)
    xf = np.empty((nrow, 3))
    vf = np.empty((nrow, 3))
    F, D, T, FG, LO, R = wk[0], wk[1], wk[2], wk[3], wk[4], wk[5]
    SG, DV = wk[6], wk[7]
    rpt, rpm, rotated = mp[0], mp[1], mp[2]
    ctab, tab_off, tab_x, tab_c = mp[14], mp[15], mp[16], mp[17]
    mass, inv_inertia = mp[22], mp[24]
    # tabulated springs: each step's stages continue the pieces that hold the deflections
    # at its start, and the knots crossed are corrected after the step (below)
    tabs = False
    for i in range(nm):
        for a in range(3):
            if ctab[i, a] >= 0:
                tabs = True
    c0 = np.zeros(LANES)        # the knot correction's forcing directions × G0, × G1
    c1 = np.zeros(LANES)
    for k in range(n):
        mh = drive_at_sample(cdrive, ctorque, k, dt, nrow, xf, vf)
        if not _finite(y):
            return NONFINITE, k
        if tabs:
            SG[nm, 0] = 1
        rhs(y, xf, vf, mh, mp, k1, wk)
        st = _outputs(k, y, rpt, rpm, rotated, out, states, k1, F, D, T, FG, LO, R, max_defl,
                      max_pitch)
        if st != OK:
            return st, k
        if k == n - 1:
            break
        for s in range(nsub):
            tau = s * h
            for r in range(ny):
                z = y[r] - yref[r]
                w2[r] = z
                w4[r] = z
                sv[r] = z
            # four right-hand sides per step through one call site (one copy of its body,
            # which LLVM inlines: rhs is forceinline): stage 0 is f at the step's start (at
            # a sample, the k1 computed for the outputs; otherwise of yt = y), then a, b, c
            for stage in range(4):
                if stage == 0:
                    if s == 0:
                        for j in range(ny):
                            kk[j] = k1[j]
                    else:
                        for j in range(ny):
                            yt[j] = y[j]
                        _spline_at(cdrive, k, tau, nrow, xf, vf)
                        mh = _torque_at(ctorque, k, tau)
                else:
                    if stage == 2:
                        # b = E₂ z + Q N(a) + I₁ = a + Q (N(a) − N(z))
                        for c in range(nn):
                            dn[c] = na[c] - w2[ny + c]
                        _colsum(qmt, dn, acc)
                        for r in range(ny):
                            acc[r] += vs[0, r]
                    else:
                        # a = E₂ z + Q N(z) + I₁ (stage 1), c = E₂ a + Q (2 N(b) − N(z)) + I₂
                        # (stage 3), at the step's middle and end
                        if stage == 3:
                            # operands of c: a and 2 N(b) − N(z)
                            for r in range(ny):
                                w2[r] = vs[0, r]
                            for r in range(nn):
                                w2[ny + r] = 2.0 * w4[ny + nn + r] - w4[ny + r]
                        _colsum(m2t, w2, acc)
                        for r in range(ny):
                            acc[r] += pre[k, s, stage // 2, r]
                        ts = tau + hh if stage == 1 else tau + h
                        _spline_at(cdrive, k, ts, nrow, xf, vf)
                        mh = _torque_at(ctorque, k, ts)
                    for r in range(ny):
                        v = acc[r]
                        vs[stage - 1, r] = v
                        sv[r] = v
                        yt[r] = yref[r] + v
                if tabs:
                    SG[nm, 0] = 1 if stage == 0 else 2
                if stage != 0 or s != 0:
                    rhs(yt, xf, vf, mh, mp, kk, wk)
                # N = f − A (stage state) − b (stage time), rows NP0..ny-1
                _colsum(amt, sv, acc)
                col = 3 if stage == 0 else (5 if stage == 3 else 4)
                for r in range(nn):
                    v = kk[NP0 + r] - pre[k, s, col, NP0 + r] - acc[r]
                    if stage == 0:
                        w2[ny + r] = v
                        w4[ny + r] = v
                    elif stage == 1:
                        na[r] = v
                    elif stage == 2:    # N(b) for now (N(a) + N(b) below)
                        w4[ny + nn + r] = v
                    else:
                        w4[ny + 2 * nn + r] = v
                if stage == 3:
                    for r in range(nn):
                        w4[ny + nn + r] += na[r]
            # z⁺ = E z + F₁ N(z) + 2 F₂ (N(a) + N(b)) + F₃ N(c) + I
            _colsum(m4t, w4, acc)
            for r in range(ny):
                y[r] = yref[r] + (acc[r] + pre[k, s, 2, r])
            if tabs:
                # knots crossed: the stages took the start's piece P_o of a spring's table on
                # across its knot x_m, where the next piece P_n holds; they agree there in
                # value and slope, so the force missed is g = ½ Δ₂ e² + ⅙ Δ₃ e³ (e = δ − x_m,
                # Δ₂, Δ₃ the jumps of the second and third derivatives), from the crossing
                # on. With δ linear over the step (its start and stage c) and L the time
                # after the crossing, its effect on the state is B G₀ + A B G₁ to O(h⁴),
                # G₀ = ∫g, G₁ = ∫(L − σ) g, B the axis's direction in the state's rates
                hit = False
                for i in range(nm):
                    for a in range(3):
                        kt = ctab[i, a]
                        if kt < 0:
                            continue
                        dc = DV[i, a, 1]
                        if DV[i, a, 3] <= dc <= DV[i, a, 4]:
                            continue
                        lo = SG[i, a]
                        o = tab_off[kt]
                        nk = tab_off[kt + 1] - o
                        dd = dc - DV[i, a, 0]
                        sb = o - kt
                        g0 = 0.0
                        g1 = 0.0
                        cur = lo
                        while True:
                            if dd > 0.0:
                                if cur >= nk - 1 or dc <= tab_x[o + cur + 1]:
                                    break
                                nxt = cur + 1
                                xm = tab_x[o + nxt]
                            else:
                                if cur < 0 or dc >= tab_x[o + cur]:
                                    break
                                nxt = cur - 1
                                xm = tab_x[o + cur]
                            d2 = 0.0
                            d3 = 0.0
                            if 0 <= nxt < nk - 1:
                                cn = tab_c[sb + nxt, 0]
                                d2 += 6.0 * cn * (xm - tab_x[o + nxt]) + 2.0 * tab_c[sb + nxt, 1]
                                d3 += 6.0 * cn
                            if 0 <= cur < nk - 1:
                                co = tab_c[sb + cur, 0]
                                d2 -= 6.0 * co * (xm - tab_x[o + cur]) + 2.0 * tab_c[sb + cur, 1]
                                d3 -= 6.0 * co
                            # δ(τ) = δ₀ + v₀ τ + κ τ² through the start (deflection and
                            # rate) and stage c; the crossing τ*, the rate there, e = r σ + κ σ²
                            v0 = DV[i, a, 2]
                            kq = (dd - v0 * h) / (h * h)
                            ts = h * (xm - DV[i, a, 0]) / dd
                            for _it in range(3):
                                fd = v0 + 2.0 * kq * ts
                                if fd * dd <= 0.0:
                                    break
                                ts -= (DV[i, a, 0] + (v0 + kq * ts) * ts - xm) / fd
                            if not 0.0 <= ts <= h:
                                ts = h * (xm - DV[i, a, 0]) / dd
                            rr = v0 + 2.0 * kq * ts
                            if rr * dd <= 0.0:
                                rr = dd / h
                                kq = 0.0
                            el = h - ts
                            e2 = el * el
                            e3 = e2 * el
                            r2 = rr * rr
                            # ∫e², ∫e³ and ∫(L − σ)e², ∫(L − σ)e³ (e³ to first order in κ)
                            i2 = e3 * (r2 / 3.0 + el * (rr * kq / 2.0 + el * kq * kq / 5.0))
                            i3 = e3 * el * rr * (r2 / 4.0 + 0.6 * rr * kq * el)
                            j2 = e3 * el * (r2 / 12.0 + el * (rr * kq / 10.0 + el * kq * kq / 30.0))
                            j3 = e3 * e2 * rr * (r2 / 20.0 + 0.1 * rr * kq * el)
                            g0 += 0.5 * d2 * i2 + d3 * i3 / 6.0
                            g1 += 0.5 * d2 * j2 + d3 * j3 / 6.0
                            cur = nxt
                        # the axis in P, its force's rates of v (in G) and of ω (in P)
                        if rotated[i]:
                            ux = rpm[i, 0, a]
                            uy = rpm[i, 1, a]
                            uz = rpm[i, 2, a]
                        else:
                            ux = 1.0 if a == 0 else 0.0
                            uy = 1.0 if a == 1 else 0.0
                            uz = 1.0 if a == 2 else 0.0
                        px = rpt[i, 0]
                        py = rpt[i, 1]
                        pz = rpt[i, 2]
                        mx = py * uz - pz * uy
                        my = pz * ux - px * uz
                        mz = px * uy - py * ux
                        for j in range(3):
                            bv = (R[j, 0] * ux + R[j, 1] * uy + R[j, 2] * uz) / mass
                            bw = inv_inertia[j, 0] * mx + inv_inertia[j, 1] * my + inv_inertia[j, 2] * mz
                            c0[7 + j] += bv * g0
                            c0[10 + j] += bw * g0
                            c1[7 + j] += bv * g1
                            c1[10 + j] += bw * g1
                        hit = True
                if hit:
                    # B G₀ on the rates; A B G₁: ẋ = v on the positions, A's rows NP0: else
                    _colsum(amt, c1, acc)
                    for r in range(NP0):
                        y[r] += c1[7 + r]
                    for r in range(nn):
                        y[NP0 + r] += acc[r]
                    for r in range(7, 13):
                        y[r] += c0[r]
                    for r in range(LANES):
                        c0[r] = 0.0
                        c1[r] = 0.0
            _normalise(y)
            for j in range(ny):
                if not math.isfinite(y[j]):
                    return NONFINITE, k
    return OK, n
