"""Compiled (numba) right-hand side and time loops of the rigid powertrain on bushings.

Everything here is SI and array-only; the packing of a :class:`PowertrainConfig` into these
arrays is in :mod:`vmast.shaking.model`. Conventions (``docs/shaking.md``, ``docs/conventions.md``):

State vector ``y`` (13,): ``x`` (0:3) centre-of-mass position in G [m]; ``q`` (3:7) unit
quaternion, scalar first (w, x, y, z), rotating P to G (``v_G = R(q) v_P``); ``v`` (7:10)
centre-of-mass velocity in G [m/s]; ``ω`` (10:13) angular velocity in P [rad/s].

Per bushing i (powertrain-side point ``r_i`` from the CM in P, frame-side point ``x_f,i`` in G,
mount frame ``R_PM,i``): ``δ_M = R_PMᵀ Rᵀ(x_f,i − x − R r_i)``,
``u_M = R_PMᵀ Rᵀ(v_f,i − v − R(ω × r_i))``, per mount axis a ``F_M,a = f_K,a(δ_M,a) + c_a u_M,a``
(plus the dynamic elements, :func:`vmast.mounts.kernel.dyn_force`) plus the off-diagonal rates
``Σ_b≠a K_ab δ_M,b + C_ab u_M,b`` of a coupled mount; ``F_i = R_PM F_M`` in P; optional
bushing torque ``T_M = −K_r θ_M − C_r ω_M`` about the mount axes, θ the rotation vector of P
relative to the frame side. Link j (powertrain end ``ρ_j`` in P, chassis end ``x_c,j`` in G):
``n = (x_c − x − R ρ)/L``, ``F = k (L − L0) + c L̇`` along n on the powertrain.
``m v̇ = R (ΣF_i + Σ Rᵀ F_j n_j) + m g``,
``I ω̇ = Σ r_i × F_i + Σ ρ_j × Rᵀ F_j n_j + Σ R_PM T_M + M_H e_y − ω × I ω``.

Output layout (:func:`n_outputs`, ``15 nm + 9 + 2 nl`` rows of ``out`` (n_outputs, n), a sample per
column, a channel per row): forces F_M (3 nm) [N],
deflections δ_M (3 nm) [m], bushing torques T_M (3 nm) [N·m], roll/pitch/yaw (3) [rad], CM
acceleration in P without gravity (3) [m/s²], angular acceleration in P (3) [rad/s²],
mount-point accelerations in P (3 nm) [m/s²], mount forces in P (3 nm) [N], link axial forces
(nl) [N], link length changes L − L0 (nl) [m].
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from vmast.mounts.kernel import dyn_force, dyn_stage

# fast-math flags without 'nnan'/'ninf', so that the divergence checks (isfinite) survive
_FM = {"nsz", "arcp", "contract", "afn", "reassoc"}

#: the kernels' numba options. No C-callable wrapper (nothing takes a kernel's address): numba
#: would otherwise lower, optimise and generate one for every compiled function, part of a
#: cold compile's cost for nothing
_JIT = {"cache": True, "fastmath": _FM, "error_model": "numpy", "no_cfunc_wrapper": True}
#: ... and for the private helpers that only other kernels call, no Python wrapper either (its
#: unboxing of every array argument is code of the size of a small function's body), and
#: inlined by LLVM into their callers (forceinline, see rhs). Such a dispatcher must not be
#: called from Python: it would jump to a null entry point
_INNER = dict(_JIT, no_cpython_wrapper=True, forceinline=True)

# status codes returned by the loops
OK = 0
NONFINITE = 1
DEFLECTION = 2
ROTATION = 3


@njit(cache=True, fastmath=_FM, error_model="numpy", inline="always")
def _table_find(k, d, tab_off, tab_x):
    """The piece of table k that holds ``d``: −1 left of its first knot (linear
    extrapolation), n − 1 right of its last, else the index of the knot interval. With
    :func:`_table_piece` the table's value at ``d``."""
    o = tab_off[k]
    n = tab_off[k + 1] - o
    if d <= tab_x[o]:
        return -1
    if d >= tab_x[o + n - 1]:
        return n - 1
    lo = 0
    hi = n - 1
    while hi - lo > 1:
        mid = (lo + hi) // 2
        if tab_x[o + mid] <= d:
            lo = mid
        else:
            hi = mid
    return lo


@njit(cache=True, fastmath=_FM, error_model="numpy", inline="always")
def _table_piece(k, lo, d, tab_off, tab_x, tab_c):
    """Piece ``lo`` of table k (:func:`_table_find`) at ``d``, also beyond its interval (the
    piece's polynomial continued): the table's value when ``lo`` is the piece holding d."""
    o = tab_off[k]
    n = tab_off[k + 1] - o
    sb = o - k
    if lo < 0:
        return tab_c[sb, 3] + tab_c[sb, 2] * (d - tab_x[o])
    if lo >= n - 1:
        xn = tab_x[o + n - 1]
        j = sb + n - 2
        dx = xn - tab_x[o + n - 2]
        fe = ((tab_c[j, 0] * dx + tab_c[j, 1]) * dx + tab_c[j, 2]) * dx + tab_c[j, 3]
        se = (3.0 * tab_c[j, 0] * dx + 2.0 * tab_c[j, 1]) * dx + tab_c[j, 2]
        return fe + se * (d - xn)
    t = d - tab_x[o + lo]
    j = sb + lo
    return ((tab_c[j, 0] * t + tab_c[j, 1]) * t + tab_c[j, 2]) * t + tab_c[j, 3]


@njit(cache=True, fastmath=_FM, error_model="numpy", inline="always")
def rot_matrix(q, R):
    """R (3, 3) from the quaternion q (normalised here)."""
    nq = math.sqrt(q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3])
    w = q[0] / nq
    a = q[1] / nq
    b = q[2] / nq
    c = q[3] / nq
    R[0, 0] = 1.0 - 2.0 * (b * b + c * c)
    R[0, 1] = 2.0 * (a * b - w * c)
    R[0, 2] = 2.0 * (a * c + w * b)
    R[1, 0] = 2.0 * (a * b + w * c)
    R[1, 1] = 1.0 - 2.0 * (a * a + c * c)
    R[1, 2] = 2.0 * (b * c - w * a)
    R[2, 0] = 2.0 * (a * c - w * b)
    R[2, 1] = 2.0 * (b * c + w * a)
    R[2, 2] = 1.0 - 2.0 * (a * a + b * b)


@njit(**_JIT)
def rotation_vector(q, th):
    """Rotation vector θ [rad] of the unit quaternion q (R = exp([θ]×))."""
    nq = math.sqrt(q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3])
    sgn = 1.0 if q[0] >= 0.0 else -1.0
    w = sgn * q[0] / nq
    a = sgn * q[1] / nq
    b = sgn * q[2] / nq
    c = sgn * q[3] / nq
    s = math.sqrt(a * a + b * b + c * c)
    if s < 1e-12:
        f = 2.0
    else:
        f = 2.0 * math.atan2(s, w) / s
    th[0] = f * a
    th[1] = f * b
    th[2] = f * c


@njit(cache=True, fastmath=_FM, error_model="numpy", inline="always")
def _rotvec3(qw, qa, qb, qc):
    """Rotation vector [rad] of the quaternion (qw, qa, qb, qc) as three scalars."""
    nq = math.sqrt(qw * qw + qa * qa + qb * qb + qc * qc)
    if qw < 0.0:
        nq = -nq
    w = qw / nq
    a = qa / nq
    b = qb / nq
    c = qc / nq
    s = math.sqrt(a * a + b * b + c * c)
    f = 2.0 if s < 1e-12 else 2.0 * math.atan2(s, w) / s
    return f * a, f * b, f * c


# forceinline: LLVM's alwaysinline on the compiled function (not numba's IR inlining, which
# types the body again in every caller and made the loops' compiles 4-5x longer). numba links
# a callee's IR into each caller's module and generates its code there anyway; inlined, the
# loops no longer pass the model's 27 arrays (~290 words) on every call: outputs bit for bit,
# PF 2.4 basic `heun` 0.82, `accurate` 0.91 (nonlinear 0.87) of the time with a call
@njit(**_JIT, forceinline=True)
def rhs(y, xf, vf, mh, mp, dy, wk):
    """Time derivative ``dy`` of the state ``y``; of ``wk = (F, D, T, FG, LO, R)`` fills the
    bushing deflections D **in P**, torques T in the mount frames and forces FG in P (all
    (nm, 3)), the links' axial force and length change LO (nl, 2) and the rotation matrix R
    (F is left alone: :func:`_outputs`, or :func:`vmast.shaking.simulate.mount_frames` on the
    Python side, turns FG and D into the mount-frame outputs).

    ``xf``/``vf`` (nm + nl + 1, 3): rows 0..nm-1 mount frame-side positions [m] / velocities
    [m/s] in G, rows nm..nm+nl-1 the links' chassis ends, the last row the frame side's
    rotation vector [rad] / its rate [rad/s] (zero: not rotating); ``mh`` half-shaft torque
    about P's y axis [N·m].

    Mount i: frame M_i with ``R_PM = rpm[i]`` (columns: mount axes in P; ``rotated[i]`` false
    means the identity and skips the products). Two force paths:

    * ``plin[i]`` (an inclined mount that is linear): ``F_P = kp[i] δ_P + cp[i] u_P`` with the
      rates transformed to P once (``R_PM K_M R_PMᵀ``), the cheap path;
    * otherwise the mount-frame path: ``δ_M = R_PMᵀ δ_P``, per axis the spring law (linear or
      table), the damper and the dynamic elements (:func:`vmast.mounts.kernel.dyn_force`),
      plus the off-diagonal rates ``kcpl[i]``/``ccpl[i]`` (zero diagonal) when
      ``coupled[i]``, ``F_P = R_PM F_M``. A mount
      whose axes need their own law (curves, states) must have ``plin[i]`` false.
    """
    (r, rpm, rotated, klin, cdmp, kcpl, ccpl, coupled, plin, kp, cp, krot, crot, rot_on, ctab,
     tab_off, tab_x, tab_c, lr, lk, lc, l0, mass, inertia, inv_inertia, grav, dyn) = mp
    for j in range(13, dy.shape[0]):
        dy[j] = 0.0
    D, T, FG, LO, R, SG, DV = wk[1], wk[2], wk[3], wk[4], wk[5], wk[6], wk[7]
    nm = r.shape[0]
    tmode = SG[nm, 0]
    nl = lr.shape[0]
    ir = nm + nl
    rot_matrix(y[3:7], R)
    wx = y[10]
    wy = y[11]
    wz = y[12]
    fsx = 0.0
    fsy = 0.0
    fsz = 0.0
    mx = 0.0
    my = mh
    mz = 0.0
    has_rot = rot_on
    th0 = 0.0
    th1 = 0.0
    th2 = 0.0
    rw0 = wx
    rw1 = wy
    rw2 = wz
    if has_rot:
        # relative rotation of P with respect to the frame side, whose rotation vector and
        # rate are the last row of xf / vf (zero for non-rotating frame-side points, the thesis)
        pcx = xf[ir, 0]
        pcy = xf[ir, 1]
        pcz = xf[ir, 2]
        ang = math.sqrt(pcx * pcx + pcy * pcy + pcz * pcz)
        cw = math.cos(0.5 * ang)
        sf = 0.5 if ang < 1e-12 else math.sin(0.5 * ang) / ang
        cx_ = -sf * pcx
        cy_ = -sf * pcy
        cz_ = -sf * pcz
        qw = y[3]
        qa = y[4]
        qb = y[5]
        qc = y[6]
        # q_rel = conj(q_c) ⊗ q
        rqw = cw * qw - (cx_ * qa + cy_ * qb + cz_ * qc)
        rqa = cw * qa + qw * cx_ + (cy_ * qc - cz_ * qb)
        rqb = cw * qb + qw * cy_ + (cz_ * qa - cx_ * qc)
        rqc = cw * qc + qw * cz_ + (cx_ * qb - cy_ * qa)
        th0, th1, th2 = _rotvec3(rqw, rqa, rqb, rqc)
        # relative angular velocity (small-angle: the frame side's rate is its rotation
        # vector's derivative)
        rw0 = wx - vf[ir, 0]
        rw1 = wy - vf[ir, 1]
        rw2 = wz - vf[ir, 2]
    for i in range(nm):
        rx = r[i, 0]
        ry = r[i, 1]
        rz = r[i, 2]
        # powertrain-side point and its velocity in G
        ex = y[0] + R[0, 0] * rx + R[0, 1] * ry + R[0, 2] * rz
        ey = y[1] + R[1, 0] * rx + R[1, 1] * ry + R[1, 2] * rz
        ez = y[2] + R[2, 0] * rx + R[2, 1] * ry + R[2, 2] * rz
        cx = wy * rz - wz * ry
        cy = wz * rx - wx * rz
        cz = wx * ry - wy * rx
        gx = xf[i, 0] - ex
        gy = xf[i, 1] - ey
        gz = xf[i, 2] - ez
        # relative velocity v_f - v - R (ω × r), then Rᵀ
        ux = vf[i, 0] - y[7] - (R[0, 0] * cx + R[0, 1] * cy + R[0, 2] * cz)
        uy = vf[i, 1] - y[8] - (R[1, 0] * cx + R[1, 1] * cy + R[1, 2] * cz)
        uz = vf[i, 2] - y[9] - (R[2, 0] * cx + R[2, 1] * cy + R[2, 2] * cz)
        # deflection and its rate in P ...
        d0 = R[0, 0] * gx + R[1, 0] * gy + R[2, 0] * gz
        d1 = R[0, 1] * gx + R[1, 1] * gy + R[2, 1] * gz
        d2 = R[0, 2] * gx + R[1, 2] * gy + R[2, 2] * gz
        v0 = R[0, 0] * ux + R[1, 0] * uy + R[2, 0] * uz
        v1 = R[0, 1] * ux + R[1, 1] * uy + R[2, 1] * uz
        v2 = R[0, 2] * ux + R[1, 2] * uy + R[2, 2] * uz
        D[i, 0] = d0
        D[i, 1] = d1
        D[i, 2] = d2
        rotd = rotated[i]
        if plin[i]:
            # linear inclined mount: its rates transformed to P once (kp = R_PM K R_PMᵀ)
            fx = (kp[i, 0, 0] * d0 + kp[i, 0, 1] * d1 + kp[i, 0, 2] * d2
                  + cp[i, 0, 0] * v0 + cp[i, 0, 1] * v1 + cp[i, 0, 2] * v2)
            fy = (kp[i, 1, 0] * d0 + kp[i, 1, 1] * d1 + kp[i, 1, 2] * d2
                  + cp[i, 1, 0] * v0 + cp[i, 1, 1] * v1 + cp[i, 1, 2] * v2)
            fz = (kp[i, 2, 0] * d0 + kp[i, 2, 1] * d1 + kp[i, 2, 2] * d2
                  + cp[i, 2, 0] * v0 + cp[i, 2, 1] * v1 + cp[i, 2, 2] * v2)
        else:
            if rotd:
                # ... the mount frame: δ_M = R_PMᵀ δ_P
                e0 = rpm[i, 0, 0] * d0 + rpm[i, 1, 0] * d1 + rpm[i, 2, 0] * d2
                e1 = rpm[i, 0, 1] * d0 + rpm[i, 1, 1] * d1 + rpm[i, 2, 1] * d2
                e2 = rpm[i, 0, 2] * d0 + rpm[i, 1, 2] * d1 + rpm[i, 2, 2] * d2
                d0, d1, d2 = e0, e1, e2
                e0 = rpm[i, 0, 0] * v0 + rpm[i, 1, 0] * v1 + rpm[i, 2, 0] * v2
                e1 = rpm[i, 0, 1] * v0 + rpm[i, 1, 1] * v1 + rpm[i, 2, 1] * v2
                e2 = rpm[i, 0, 2] * v0 + rpm[i, 1, 2] * v1 + rpm[i, 2, 2] * v2
                v0, v1, v2 = e0, e1, e2
            # per mount axis in the mount frame, one axis per pass (one copy of the table
            # lookup and the dynamic elements to compile instead of three)
            # (written out, not an inlined helper: the arrays passed to an inlined call keep
            # numba from pruning their reference counts, ~15x the cost of the arithmetic)
            f0 = 0.0
            f1 = 0.0
            f2 = 0.0
            for a in range(3):
                if a == 0:
                    da = d0
                    va = v0
                elif a == 1:
                    da = d1
                    va = v1
                else:
                    da = d2
                    va = v2
                k = ctab[i, a]
                if k < 0:
                    fk = klin[i, a] * da
                elif tmode == 2:
                    # a stage (ETDRK4): the start's piece continued, a smooth force law
                    # within the step (the knot crossed is corrected after the step)
                    fk = _table_piece(k, SG[i, a], da, tab_off, tab_x, tab_c)
                    DV[i, a, 1] = da
                else:
                    # the piece that holds d; at the step's start of ETDRK4 (mode 1) kept for
                    # its stages (the last step's piece, most often still the one: its
                    # bounds are kept, ±inf beyond the end knots)
                    if tmode == 0:
                        lo = _table_find(k, da, tab_off, tab_x)
                    else:
                        lo = SG[i, a]
                        if not DV[i, a, 3] < da < DV[i, a, 4]:
                            lo = _table_find(k, da, tab_off, tab_x)
                            SG[i, a] = lo
                            o = tab_off[k]
                            nk = tab_off[k + 1] - o
                            DV[i, a, 3] = tab_x[o + lo] if lo >= 0 else -np.inf
                            DV[i, a, 4] = tab_x[o + lo + 1] if lo < nk - 1 else np.inf
                        DV[i, a, 0] = da
                        DV[i, a, 2] = va
                    fk = _table_piece(k, lo, da, tab_off, tab_x, tab_c)
                fa = fk + cdmp[i, a] * va
                # plus the axis's dynamic elements (Maxwell, slip, hydro;
                # :mod:`vmast.mounts.kernel`), whose internal states live in y[13:] and whose
                # rates go to dy[13:]; compiled away when the model has none (dyn is None)
                fa += dyn_force(dyn, i, a, da, va, y, dy)
                if a == 0:
                    f0 = fa
                elif a == 1:
                    f1 = fa
                else:
                    f2 = fa
            if coupled[i]:
                f0 += kcpl[i, 0, 1] * d1 + kcpl[i, 0, 2] * d2 + ccpl[i, 0, 1] * v1 + ccpl[i, 0, 2] * v2
                f1 += kcpl[i, 1, 0] * d0 + kcpl[i, 1, 2] * d2 + ccpl[i, 1, 0] * v0 + ccpl[i, 1, 2] * v2
                f2 += kcpl[i, 2, 0] * d0 + kcpl[i, 2, 1] * d1 + ccpl[i, 2, 0] * v0 + ccpl[i, 2, 1] * v1
            if rotd:
                # back to P: F_P = R_PM F_M
                fx = rpm[i, 0, 0] * f0 + rpm[i, 0, 1] * f1 + rpm[i, 0, 2] * f2
                fy = rpm[i, 1, 0] * f0 + rpm[i, 1, 1] * f1 + rpm[i, 1, 2] * f2
                fz = rpm[i, 2, 0] * f0 + rpm[i, 2, 1] * f1 + rpm[i, 2, 2] * f2
            else:
                fx = f0
                fy = f1
                fz = f2
        FG[i, 0] = fx
        FG[i, 1] = fy
        FG[i, 2] = fz
        fsx += fx
        fsy += fy
        fsz += fz
        mx += ry * fz - rz * fy
        my += rz * fx - rx * fz
        mz += rx * fy - ry * fx
        if has_rot:
            if rotd:
                # rotational rates act about the mount axes
                a0 = rpm[i, 0, 0] * th0 + rpm[i, 1, 0] * th1 + rpm[i, 2, 0] * th2
                a1 = rpm[i, 0, 1] * th0 + rpm[i, 1, 1] * th1 + rpm[i, 2, 1] * th2
                a2 = rpm[i, 0, 2] * th0 + rpm[i, 1, 2] * th1 + rpm[i, 2, 2] * th2
                b0 = rpm[i, 0, 0] * rw0 + rpm[i, 1, 0] * rw1 + rpm[i, 2, 0] * rw2
                b1 = rpm[i, 0, 1] * rw0 + rpm[i, 1, 1] * rw1 + rpm[i, 2, 1] * rw2
                b2 = rpm[i, 0, 2] * rw0 + rpm[i, 1, 2] * rw1 + rpm[i, 2, 2] * rw2
            else:
                a0 = th0
                a1 = th1
                a2 = th2
                b0 = rw0
                b1 = rw1
                b2 = rw2
            t0 = -krot[i, 0] * a0 - crot[i, 0] * b0
            t1 = -krot[i, 1] * a1 - crot[i, 1] * b1
            t2 = -krot[i, 2] * a2 - crot[i, 2] * b2
            T[i, 0] = t0
            T[i, 1] = t1
            T[i, 2] = t2
            if rotd:
                mx += rpm[i, 0, 0] * t0 + rpm[i, 0, 1] * t1 + rpm[i, 0, 2] * t2
                my += rpm[i, 1, 0] * t0 + rpm[i, 1, 1] * t1 + rpm[i, 1, 2] * t2
                mz += rpm[i, 2, 0] * t0 + rpm[i, 2, 1] * t1 + rpm[i, 2, 2] * t2
            else:
                mx += t0
                my += t1
                mz += t2
        else:
            T[i, 0] = 0.0
            T[i, 1] = 0.0
            T[i, 2] = 0.0
    for j in range(nl):
        # link j: axial spring-damper along the current line from its powertrain end to its
        # chassis end (geometrically exact)
        rx = lr[j, 0]
        ry = lr[j, 1]
        rz = lr[j, 2]
        ex = y[0] + R[0, 0] * rx + R[0, 1] * ry + R[0, 2] * rz
        ey = y[1] + R[1, 0] * rx + R[1, 1] * ry + R[1, 2] * rz
        ez = y[2] + R[2, 0] * rx + R[2, 1] * ry + R[2, 2] * rz
        cx = wy * rz - wz * ry
        cy = wz * rx - wx * rz
        cz = wx * ry - wy * rx
        row = nm + j
        gx = xf[row, 0] - ex
        gy = xf[row, 1] - ey
        gz = xf[row, 2] - ez
        ux = vf[row, 0] - y[7] - (R[0, 0] * cx + R[0, 1] * cy + R[0, 2] * cz)
        uy = vf[row, 1] - y[8] - (R[1, 0] * cx + R[1, 1] * cy + R[1, 2] * cz)
        uz = vf[row, 2] - y[9] - (R[2, 0] * cx + R[2, 1] * cy + R[2, 2] * cz)
        ln = math.sqrt(gx * gx + gy * gy + gz * gz)
        nx = gx / ln
        ny = gy / ln
        nz = gz / ln
        ldot = nx * ux + ny * uy + nz * uz
        fa = lk[j] * (ln - l0[j]) + lc[j] * ldot
        LO[j, 0] = fa
        LO[j, 1] = ln - l0[j]
        # force on the powertrain fa·n (G) in P
        fx = fa * (R[0, 0] * nx + R[1, 0] * ny + R[2, 0] * nz)
        fy = fa * (R[0, 1] * nx + R[1, 1] * ny + R[2, 1] * nz)
        fz = fa * (R[0, 2] * nx + R[1, 2] * ny + R[2, 2] * nz)
        fsx += fx
        fsy += fy
        fsz += fz
        mx += ry * fz - rz * fy
        my += rz * fx - rx * fz
        mz += rx * fy - ry * fx
    # translational: m v̇ = R ΣF + m g
    dy[0] = y[7]
    dy[1] = y[8]
    dy[2] = y[9]
    dy[7] = (R[0, 0] * fsx + R[0, 1] * fsy + R[0, 2] * fsz) / mass
    dy[8] = (R[1, 0] * fsx + R[1, 1] * fsy + R[1, 2] * fsz) / mass
    dy[9] = (R[2, 0] * fsx + R[2, 1] * fsy + R[2, 2] * fsz) / mass - grav
    # rotational: I ω̇ = M − ω × I ω
    iw0 = inertia[0, 0] * wx + inertia[0, 1] * wy + inertia[0, 2] * wz
    iw1 = inertia[1, 0] * wx + inertia[1, 1] * wy + inertia[1, 2] * wz
    iw2 = inertia[2, 0] * wx + inertia[2, 1] * wy + inertia[2, 2] * wz
    m0 = mx - (wy * iw2 - wz * iw1)
    m1 = my - (wz * iw0 - wx * iw2)
    m2 = mz - (wx * iw1 - wy * iw0)
    dy[10] = inv_inertia[0, 0] * m0 + inv_inertia[0, 1] * m1 + inv_inertia[0, 2] * m2
    dy[11] = inv_inertia[1, 0] * m0 + inv_inertia[1, 1] * m1 + inv_inertia[1, 2] * m2
    dy[12] = inv_inertia[2, 0] * m0 + inv_inertia[2, 1] * m1 + inv_inertia[2, 2] * m2
    # quaternion kinematics q̇ = ½ q ⊗ (0, ω)
    qw = y[3]
    qa = y[4]
    qb = y[5]
    qc = y[6]
    dy[3] = -0.5 * (qa * wx + qb * wy + qc * wz)
    dy[4] = 0.5 * (qw * wx + qb * wz - qc * wy)
    dy[5] = 0.5 * (qw * wy + qc * wx - qa * wz)
    dy[6] = 0.5 * (qw * wz + qa * wy - qb * wx)


@njit(**_INNER)
def _outputs(k, y, r, rpm, rotated, out, states, dy, F, D, T, FG, LO, R, max_defl, max_pitch):
    """Store state and outputs of sample k from the state y, its derivative dy and the work
    arrays ``wk = (F, D, T, FG, LO, R)`` that :func:`rhs` left there into ``states[k]`` and
    the column ``out[:, k]`` (``out`` (n_outputs, n): a channel per row, as the results are
    packaged); return a status code.

    Called once per sample by the time loops, after their own call of :func:`rhs`. Written
    for numba's reference-count pruning, which costs here what the arithmetic does: the
    arrays come one by one (a tuple unpacked here would be counted on every call), nothing
    is called, the loops are flat and there is one exit. The pruning failed for the former
    ``_record`` (tuples, the call of rhs, early returns): ~70 atomic count updates per sample,
    four fifths of its 0.56 µs."""
    nm = r.shape[0]
    nl = LO.shape[0]
    # mount-frame outputs: F = R_PMᵀ FG and D (in P) → R_PMᵀ D in place (copies for
    # axis-aligned mounts)
    for i in range(nm):
        if rotated[i]:
            x0 = FG[i, 0]
            x1 = FG[i, 1]
            x2 = FG[i, 2]
            F[i, 0] = rpm[i, 0, 0] * x0 + rpm[i, 1, 0] * x1 + rpm[i, 2, 0] * x2
            F[i, 1] = rpm[i, 0, 1] * x0 + rpm[i, 1, 1] * x1 + rpm[i, 2, 1] * x2
            F[i, 2] = rpm[i, 0, 2] * x0 + rpm[i, 1, 2] * x1 + rpm[i, 2, 2] * x2
            x0 = D[i, 0]
            x1 = D[i, 1]
            x2 = D[i, 2]
            D[i, 0] = rpm[i, 0, 0] * x0 + rpm[i, 1, 0] * x1 + rpm[i, 2, 0] * x2
            D[i, 1] = rpm[i, 0, 1] * x0 + rpm[i, 1, 1] * x1 + rpm[i, 2, 1] * x2
            D[i, 2] = rpm[i, 0, 2] * x0 + rpm[i, 1, 2] * x1 + rpm[i, 2, 2] * x2
        else:
            F[i, 0] = FG[i, 0]
            F[i, 1] = FG[i, 1]
            F[i, 2] = FG[i, 2]
    status = OK
    for j in range(y.shape[0]):
        states[k, j] = y[j]
    col = 0
    for i in range(nm):
        out[col, k] = F[i, 0]
        out[col + 1, k] = F[i, 1]
        out[col + 2, k] = F[i, 2]
        col += 3
    for c in range(3 * nm):
        d = D[c // 3, c % 3]
        if not math.isfinite(d):
            if status == OK:
                status = NONFINITE
        elif abs(d) > max_defl:
            if status == OK:
                status = DEFLECTION
        out[col + c, k] = d
    col += 3 * nm
    for i in range(nm):
        out[col, k] = T[i, 0]
        out[col + 1, k] = T[i, 1]
        out[col + 2, k] = T[i, 2]
        col += 3
    s = -R[2, 0]
    if s > 1.0:
        s = 1.0
    elif s < -1.0:
        s = -1.0
    pitch = math.asin(s)
    if abs(pitch) > max_pitch and status == OK:
        status = ROTATION
    out[col, k] = math.atan2(R[2, 1], R[2, 2])
    out[col + 1, k] = pitch
    out[col + 2, k] = math.atan2(R[1, 0], R[0, 0])
    col += 3
    # CM acceleration in P (kinematic, without gravity): Rᵀ v̇
    ax = R[0, 0] * dy[7] + R[1, 0] * dy[8] + R[2, 0] * dy[9]
    ay = R[0, 1] * dy[7] + R[1, 1] * dy[8] + R[2, 1] * dy[9]
    az = R[0, 2] * dy[7] + R[1, 2] * dy[8] + R[2, 2] * dy[9]
    out[col, k] = ax
    out[col + 1, k] = ay
    out[col + 2, k] = az
    al0 = dy[10]
    al1 = dy[11]
    al2 = dy[12]
    out[col + 3, k] = al0
    out[col + 4, k] = al1
    out[col + 5, k] = al2
    col += 6
    wx = y[10]
    wy = y[11]
    wz = y[12]
    for i in range(nm):
        rx = r[i, 0]
        ry = r[i, 1]
        rz = r[i, 2]
        # a + α × r + ω × (ω × r)
        cx = wy * rz - wz * ry
        cy = wz * rx - wx * rz
        cz = wx * ry - wy * rx
        out[col, k] = ax + (al1 * rz - al2 * ry) + (wy * cz - wz * cy)
        out[col + 1, k] = ay + (al2 * rx - al0 * rz) + (wz * cx - wx * cz)
        out[col + 2, k] = az + (al0 * ry - al1 * rx) + (wx * cy - wy * cx)
        col += 3
    for i in range(nm):
        out[col, k] = FG[i, 0]
        out[col + 1, k] = FG[i, 1]
        out[col + 2, k] = FG[i, 2]
        col += 3
    for j in range(nl):
        out[col, k] = LO[j, 0]
        col += 1
    for j in range(nl):
        dl = LO[j, 1]
        if abs(dl) > max_defl and status == OK:
            status = DEFLECTION
        out[col, k] = dl
        col += 1
    if status == OK:
        for j in range(out.shape[0]):
            if not math.isfinite(out[j, k]):
                status = NONFINITE
    # every array's last use in the exit block (numba releases a variable after its last
    # use: releases spread over the loops' exits keep the pruning from pairing them with
    # the increments at the entry)
    if r.shape[0] + FG.shape[0] + LO.shape[0] + out.shape[1] < 0:
        status = NONFINITE
    return status


def n_outputs(nm, nl):
    """Columns of the output rows: F, D, T (3 nm each), roll/pitch/yaw, CM acceleration,
    angular acceleration (3 each), mount-point accelerations (3 nm), forces in P (3 nm), link
    forces (nl), link length changes (nl)."""
    return 15 * nm + 9 + 2 * nl


def work_arrays(nm, nl):
    """Fresh work arrays ``wk = (F, D, T, FG, LO, R, SG, DV)`` of :func:`rhs` for nm mounts
    and nl links, for the Python callers (the time loops make theirs with
    :func:`_work_arrays`). ``SG`` (nm + 1, 3) int: ``SG[nm, 0]`` how tabulated springs are
    evaluated — 0 (as made) the piece that holds the deflection; 1 that too, and its index
    goes to ``SG[i, a]``, the deflection and its rate to ``DV[i, a, 0]``, ``DV[i, a, 2]``,
    the piece's interval to ``DV[i, a, 3:5]``; 2 the piece ``SG[i, a]`` continued, the
    deflection to ``DV[i, a, 1]`` (:func:`vmast.shaking._etd.run_etd4`'s stages)."""
    return (np.empty((nm, 3)), np.empty((nm, 3)), np.empty((nm, 3)), np.empty((nm, 3)),
            np.empty((nl, 2)), np.empty((3, 3)), np.zeros((nm + 1, 3), np.int64),
            np.zeros((nm, 3, 5)))


#: :func:`work_arrays` compiled, for the time loops (no Python wrapper: Python callers take
#: the NumPy one, whose arrays are the same)
_work_arrays = njit(cache=True, no_cfunc_wrapper=True, no_cpython_wrapper=True)(
    work_arrays)


@njit(**_INNER)
def _finite(y):
    """Whether every element of y is finite."""
    for j in range(y.shape[0]):
        if not math.isfinite(y[j]):
            return False
    return True


@njit(**_INNER)
def _normalise(y):
    nq = math.sqrt(y[3] * y[3] + y[4] * y[4] + y[5] * y[5] + y[6] * y[6])
    for j in range(3, 7):
        y[j] /= nq


@njit(**_JIT)
def run_heun(y0, xf, vf, mh, h, mp, max_defl, max_pitch, out, states):
    """Heun's method (the thesis's ODE2) with the step h equal to the sample step.

    ``xf``/``vf`` (n, nm + nl + 1, 3) frame-side positions/velocities at the samples (mounts,
    link chassis ends, and the frame side's rotation vector / rate in the last row, see
    :func:`rhs`), ``mh`` (n,).
    Returns (status, sample index of the failure or n).
    """
    n = xf.shape[0]
    nm = mp[0].shape[0]
    nl = mp[18].shape[0]
    nrow = xf.shape[1]
    y = y0.copy()
    ny = y.shape[0]
    dyn = mp[-1]   # dynamic mounts (None: none); dyn_stage sets its stage offset, step done
    yin = np.empty(ny)
    k1 = np.empty(ny)
    kk = np.empty(ny)
    # the drive rows of the sample at hand, copied (the views xf[k], vf[k] would each cost
    # an atomic reference-count increment and decrement, four per sample): sample k + 1's
    # rows are copied for the corrector and serve the next sample as they are
    xs = np.empty((nrow, 3))
    vs = np.empty((nrow, 3))
    for i in range(nrow):
        for a in range(3):
            xs[i, a] = xf[0, i, a]
            vs[i, a] = vf[0, i, a]
    wk = _work_arrays(nm, nl)
    F, D, T, FG, LO, R = wk[0], wk[1], wk[2], wk[3], wk[4], wk[5]
    rpt, rpm, rotated = mp[0], mp[1], mp[2]
    for k in range(n):
        # predictor and corrector through one call site of the (inlined) right-hand side,
        # on copies (yin, kk): one copy of its body in the loop, not two
        for stage in range(2):
            if stage == 0:
                dyn_stage(dyn, 0.0, 0.0 if k == 0 else h)
                if not _finite(y):
                    return NONFINITE, k
                for j in range(ny):
                    yin[j] = y[j]
            else:
                # k1 = f(t_k, y) was computed for the sample's outputs
                for j in range(ny):
                    yin[j] = y[j] + h * k1[j]
                dyn_stage(dyn, h, h)
                for i in range(nrow):
                    for a in range(3):
                        xs[i, a] = xf[k + 1, i, a]
                        vs[i, a] = vf[k + 1, i, a]
            rhs(yin, xs, vs, mh[k + stage], mp, kk, wk)
            if stage == 0:
                for j in range(ny):
                    k1[j] = kk[j]
                st = _outputs(k, y, rpt, rpm, rotated, out, states, k1, F, D, T, FG, LO, R,
                              max_defl, max_pitch)
                if st != OK:
                    return st, k
                if k == n - 1:
                    return OK, n
        for j in range(ny):
            y[j] = y[j] + 0.5 * h * (k1[j] + kk[j])
        _normalise(y)
    return OK, n


@njit(**_INNER)
def _spline_at(c, seg, tau, nrow, xf, vf):
    """Drive spline (coefficients c (4, n-1, 3 nrow), local time tau in segment seg). Its own
    function (inlined by LLVM, not by numba): with no call and one exit in it numba prunes
    its reference counts."""
    for i in range(nrow):
        for a in range(3):
            j = 3 * i + a
            c0 = c[0, seg, j]
            c1 = c[1, seg, j]
            c2 = c[2, seg, j]
            c3 = c[3, seg, j]
            xf[i, a] = ((c0 * tau + c1) * tau + c2) * tau + c3
            vf[i, a] = (3.0 * c0 * tau + 2.0 * c1) * tau + c2


@njit(**_INNER)
def _torque_at(ct, seg, tau):
    return ((ct[0, seg] * tau + ct[1, seg]) * tau + ct[2, seg]) * tau + ct[3, seg]


@njit(**_INNER)
def drive_at_sample(cdrive, ctorque, k, dt, nrow, xf, vf):
    """The drive rows ``xf``/``vf`` at sample k from its splines (the last sample: the end
    of the last segment); returns the half-shaft torque there."""
    nseg = cdrive.shape[1]
    if k < nseg:
        _spline_at(cdrive, k, 0.0, nrow, xf, vf)
        return _torque_at(ctorque, k, 0.0)
    _spline_at(cdrive, nseg - 1, dt, nrow, xf, vf)
    return _torque_at(ctorque, nseg - 1, dt)


@njit(**_JIT)
def run_rk4(y0, cdrive, ctorque, dt, nsub, mp, max_defl, max_pitch, out, states):
    """Classical fourth-order Runge–Kutta, ``nsub`` fixed steps per sample interval ``dt``,
    on the cubic-spline interpolants of the drive (``cdrive`` (4, n-1, 3 (nm + nl + 1))) and
    of the half-shaft torque (``ctorque`` (4, n-1)); steps never straddle a spline knot. The
    drive's columns are the mounts' frame-side points, the links' chassis ends and last the
    frame side's rotation vector (see :func:`rhs`).
    Returns (status, sample index of the failure or n).
    """
    nseg = cdrive.shape[1]
    n = nseg + 1
    nm = mp[0].shape[0]
    nl = mp[18].shape[0]
    nrow = nm + nl + 1
    h = dt / nsub
    y = y0.copy()
    ny = y.shape[0]
    dyn = mp[-1]   # dynamic mounts (None: none); dyn_stage sets its stage offset, step done
    yt = np.empty(ny)
    k1 = np.empty(ny)
    k2 = np.empty(ny)
    k3 = np.empty(ny)
    k4 = np.empty(ny)
    wk = _work_arrays(nm, nl)
    xf = np.empty((nrow, 3))
    vf = np.empty((nrow, 3))
    F, D, T, FG, LO, R = wk[0], wk[1], wk[2], wk[3], wk[4], wk[5]
    rpt, rpm, rotated = mp[0], mp[1], mp[2]
    for k in range(n):
        mh = drive_at_sample(cdrive, ctorque, k, dt, nrow, xf, vf)
        dyn_stage(dyn, 0.0, 0.0 if k == 0 else h)
        if not _finite(y):
            return NONFINITE, k
        rhs(y, xf, vf, mh, mp, k1, wk)
        st = _outputs(k, y, rpt, rpm, rotated, out, states, k1, F, D, T, FG, LO, R, max_defl,
                      max_pitch)
        if st != OK:
            return st, k
        if k == n - 1:
            break
        for s in range(nsub):
            tau = s * h
            # the four stages through one inlined right-hand side (one copy to compile, not
            # four); stage 0 of the first sub-step is the k1 computed for the outputs
            for stage in range(4):
                if stage == 0:
                    if s == 0:
                        continue
                    ts = tau
                    for j in range(ny):
                        yt[j] = y[j]
                    kk = k1
                    # a step's start: the dynamic mounts' history states are advanced over
                    # the step just completed
                    dyn_stage(dyn, 0.0, h)
                elif stage == 1:
                    ts = tau + 0.5 * h
                    for j in range(ny):
                        yt[j] = y[j] + 0.5 * h * k1[j]
                    kk = k2
                    dyn_stage(dyn, 0.5 * h, h)
                elif stage == 2:
                    ts = tau + 0.5 * h
                    for j in range(ny):
                        yt[j] = y[j] + 0.5 * h * k2[j]
                    kk = k3
                else:
                    ts = tau + h
                    for j in range(ny):
                        yt[j] = y[j] + h * k3[j]
                    kk = k4
                    dyn_stage(dyn, h, h)
                if stage != 2:     # stage 2 is at the same time as stage 1
                    _spline_at(cdrive, k, ts, nrow, xf, vf)
                    mh = _torque_at(ctorque, k, ts)
                # one call site for the four stages: one inlined copy (rhs is forceinline;
                # numba's own IR inlining here had made this loop's compile five times longer)
                rhs(yt, xf, vf, mh, mp, kk, wk)
                if stage == 0:
                    # the history states advanced at the step's start belong to y
                    for j in range(13, ny):
                        y[j] = yt[j]
            for j in range(ny):
                y[j] = y[j] + h / 6.0 * (k1[j] + 2.0 * k2[j] + 2.0 * k3[j] + k4[j])
            _normalise(y)
            for j in range(ny):
                if not math.isfinite(y[j]):
                    return NONFINITE, k
    return OK, n
