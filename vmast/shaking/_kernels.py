"""Compiled (numba) right-hand side and time loops of the rigid powertrain on bushings.

Everything here is SI and array-only; the packing of a :class:`PowertrainConfig` into these
arrays is in :mod:`vmast.shaking.model`. Conventions (``docs/shaking.md``, ``docs/conventions.md``):

State vector ``y`` (13,): ``x`` (0:3) centre-of-mass position in G [m]; ``q`` (3:7) unit
quaternion, scalar first (w, x, y, z), rotating P to G (``v_G = R(q) v_P``); ``v`` (7:10)
centre-of-mass velocity in G [m/s]; ``ω`` (10:13) angular velocity in P [rad/s].

Per bushing i (powertrain-side point ``r_i`` from the CM in P, frame-side point ``x_f,i`` in G):
``δ_i = Rᵀ(x_f,i − x − R r_i)``, ``F_i = f_K(δ_i) + C_i Rᵀ(v_f,i − v − R(ω × r_i))`` (in P),
optional bushing torque ``T_i = −K_r,i θ − C_r,i ω`` with θ the rotation vector of R (the
frame side carries translations only). ``m v̇ = R ΣF_i + m g``,
``I ω̇ = Σ r_i × F_i + Σ T_i + M_H e_y − ω × I ω``.

Output row layout (``n_out = 12 nm + 9``): forces F (3 nm) [N], deflections
(3 nm) [m], bushing torques (3 nm) [N·m], roll/pitch/yaw (3) [rad], CM acceleration in P
without gravity (3) [m/s²], angular acceleration in P (3) [rad/s²], mount-point accelerations in
P (3 nm) [m/s²].
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

# fast-math flags without 'nnan'/'ninf', so that the divergence checks (isfinite) survive
_FM = {"nsz", "arcp", "contract", "afn", "reassoc"}

# status codes returned by the loops
OK = 0
NONFINITE = 1
DEFLECTION = 2
ROTATION = 3


@njit(cache=True, fastmath=_FM, error_model="numpy", inline="always")
def _table_eval(k, d, tab_off, tab_x, tab_c):
    o = tab_off[k]
    n = tab_off[k + 1] - o
    sb = o - k
    x0 = tab_x[o]
    if d <= x0:
        return tab_c[sb, 3] + tab_c[sb, 2] * (d - x0)
    xn = tab_x[o + n - 1]
    if d >= xn:
        j = sb + n - 2
        dx = xn - tab_x[o + n - 2]
        fe = ((tab_c[j, 0] * dx + tab_c[j, 1]) * dx + tab_c[j, 2]) * dx + tab_c[j, 3]
        se = (3.0 * tab_c[j, 0] * dx + 2.0 * tab_c[j, 1]) * dx + tab_c[j, 2]
        return fe + se * (d - xn)
    lo = 0
    hi = n - 1
    while hi - lo > 1:
        mid = (lo + hi) // 2
        if tab_x[o + mid] <= d:
            lo = mid
        else:
            hi = mid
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


@njit(cache=True, fastmath=_FM, error_model="numpy")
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


@njit(cache=True, fastmath=_FM, error_model="numpy")
def rhs(y, xf, vf, mh, r, klin, cdmp, krot, crot, rot_on, ctab, tab_off, tab_x, tab_c,
        mass, inertia, inv_inertia, grav, dy, F, D, T, R):
    """Time derivative ``dy`` of the state ``y``; fills bushing forces F, deflections D and
    torques T (all (nm, 3), P frame) and the rotation matrix R.

    ``xf``/``vf`` (nm + 1, 3): rows 0..nm-1 frame-side positions [m] / velocities [m/s] in G,
    row nm the frame side's rotation vector [rad] / its rate [rad/s] (zero: not rotating);
    ``mh`` half-shaft torque about P's y axis [N·m].
    """
    nm = r.shape[0]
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
        # rate are row nm of xf / vf (zero for non-rotating frame-side points, the thesis)
        pcx = xf[nm, 0]
        pcy = xf[nm, 1]
        pcz = xf[nm, 2]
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
        rw0 = wx - vf[nm, 0]
        rw1 = wy - vf[nm, 1]
        rw2 = wz - vf[nm, 2]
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
        for a in range(3):
            d = R[0, a] * gx + R[1, a] * gy + R[2, a] * gz
            dv = R[0, a] * ux + R[1, a] * uy + R[2, a] * uz
            D[i, a] = d
            k = ctab[i, a]
            if k < 0:
                fk = klin[i, a] * d
            else:
                fk = _table_eval(k, d, tab_off, tab_x, tab_c)
            F[i, a] = fk + cdmp[i, a] * dv
        fx = F[i, 0]
        fy = F[i, 1]
        fz = F[i, 2]
        fsx += fx
        fsy += fy
        fsz += fz
        mx += ry * fz - rz * fy
        my += rz * fx - rx * fz
        mz += rx * fy - ry * fx
        if has_rot:
            T[i, 0] = -krot[i, 0] * th0 - crot[i, 0] * rw0
            T[i, 1] = -krot[i, 1] * th1 - crot[i, 1] * rw1
            T[i, 2] = -krot[i, 2] * th2 - crot[i, 2] * rw2
            mx += T[i, 0]
            my += T[i, 1]
            mz += T[i, 2]
        else:
            T[i, 0] = 0.0
            T[i, 1] = 0.0
            T[i, 2] = 0.0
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


@njit(cache=True, fastmath=_FM, error_model="numpy")
def _record(k, y, xf, vf, mh, r, klin, cdmp, krot, crot, rot_on, ctab, tab_off, tab_x, tab_c,
            mass, inertia, inv_inertia, grav, out, states, dy, F, D, T, R, max_defl, max_pitch):
    """Evaluate and store the outputs of sample k; return a status code."""
    for j in range(13):
        if not math.isfinite(y[j]):
            return NONFINITE
    rhs(y, xf, vf, mh, r, klin, cdmp, krot, crot, rot_on, ctab, tab_off, tab_x, tab_c,
        mass, inertia, inv_inertia, grav, dy, F, D, T, R)
    nm = r.shape[0]
    for j in range(13):
        states[k, j] = y[j]
    col = 0
    for i in range(nm):
        for a in range(3):
            out[k, col] = F[i, a]
            col += 1
    for i in range(nm):
        for a in range(3):
            d = D[i, a]
            if not math.isfinite(d):
                return NONFINITE
            if abs(d) > max_defl:
                return DEFLECTION
            out[k, col] = d
            col += 1
    for i in range(nm):
        for a in range(3):
            out[k, col] = T[i, a]
            col += 1
    s = -R[2, 0]
    if s > 1.0:
        s = 1.0
    elif s < -1.0:
        s = -1.0
    pitch = math.asin(s)
    if abs(pitch) > max_pitch:
        return ROTATION
    out[k, col] = math.atan2(R[2, 1], R[2, 2])
    out[k, col + 1] = pitch
    out[k, col + 2] = math.atan2(R[1, 0], R[0, 0])
    col += 3
    # CM acceleration in P (kinematic, without gravity): Rᵀ v̇
    ax = R[0, 0] * dy[7] + R[1, 0] * dy[8] + R[2, 0] * dy[9]
    ay = R[0, 1] * dy[7] + R[1, 1] * dy[8] + R[2, 1] * dy[9]
    az = R[0, 2] * dy[7] + R[1, 2] * dy[8] + R[2, 2] * dy[9]
    out[k, col] = ax
    out[k, col + 1] = ay
    out[k, col + 2] = az
    al0 = dy[10]
    al1 = dy[11]
    al2 = dy[12]
    out[k, col + 3] = al0
    out[k, col + 4] = al1
    out[k, col + 5] = al2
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
        out[k, col] = ax + (al1 * rz - al2 * ry) + (wy * cz - wz * cy)
        out[k, col + 1] = ay + (al2 * rx - al0 * rz) + (wz * cx - wx * cz)
        out[k, col + 2] = az + (al0 * ry - al1 * rx) + (wx * cy - wy * cx)
        col += 3
    for j in range(out.shape[1]):
        if not math.isfinite(out[k, j]):
            return NONFINITE
    return OK


@njit(cache=True, fastmath=_FM, error_model="numpy")
def _normalise(y):
    nq = math.sqrt(y[3] * y[3] + y[4] * y[4] + y[5] * y[5] + y[6] * y[6])
    for j in range(3, 7):
        y[j] /= nq


@njit(cache=True, fastmath=_FM, error_model="numpy")
def run_heun(y0, xf, vf, mh, h, r, klin, cdmp, krot, crot, rot_on, ctab, tab_off, tab_x, tab_c,
             mass, inertia, inv_inertia, grav, max_defl, max_pitch, out, states):
    """Heun's method (the thesis's ODE2) with the step h equal to the sample step.

    ``xf``/``vf`` (n, nm + 1, 3) frame-side positions/velocities at the samples (and the frame
    side's rotation vector / rate in row nm, see :func:`rhs`), ``mh`` (n,).
    Returns (status, sample index of the failure or n).
    """
    n = xf.shape[0]
    nm = r.shape[0]
    y = y0.copy()
    yp = np.empty(13)
    k1 = np.empty(13)
    k2 = np.empty(13)
    F = np.empty((nm, 3))
    D = np.empty((nm, 3))
    T = np.empty((nm, 3))
    R = np.empty((3, 3))
    for k in range(n):
        st = _record(k, y, xf[k], vf[k], mh[k], r, klin, cdmp, krot, crot, rot_on, ctab, tab_off,
                     tab_x, tab_c, mass, inertia, inv_inertia, grav, out, states, k1, F, D, T,
                     R, max_defl, max_pitch)
        if st != OK:
            return st, k
        if k == n - 1:
            break
        # k1 = f(t_k, y) was left by _record
        for j in range(13):
            yp[j] = y[j] + h * k1[j]
        rhs(yp, xf[k + 1], vf[k + 1], mh[k + 1], r, klin, cdmp, krot, crot, rot_on, ctab, tab_off,
            tab_x, tab_c, mass, inertia, inv_inertia, grav, k2, F, D, T, R)
        for j in range(13):
            y[j] = y[j] + 0.5 * h * (k1[j] + k2[j])
        _normalise(y)
    return OK, n


@njit(cache=True, fastmath=_FM, error_model="numpy", inline="always")
def _spline_at(c, seg, tau, nm, xf, vf):
    """Drive spline (coefficients c (4, n-1, 3 nm), local time tau in segment seg); nm rows."""
    for i in range(nm):
        for a in range(3):
            j = 3 * i + a
            c0 = c[0, seg, j]
            c1 = c[1, seg, j]
            c2 = c[2, seg, j]
            c3 = c[3, seg, j]
            xf[i, a] = ((c0 * tau + c1) * tau + c2) * tau + c3
            vf[i, a] = (3.0 * c0 * tau + 2.0 * c1) * tau + c2


@njit(cache=True, fastmath=_FM, error_model="numpy")
def _torque_at(ct, seg, tau):
    return ((ct[0, seg] * tau + ct[1, seg]) * tau + ct[2, seg]) * tau + ct[3, seg]


#: the right-hand side inlined into the RK4 time loop (its four call sites); about 1.5× faster
#: there than a call, at the price of a longer first compilation (cached afterwards)
_rhs_inline = njit(cache=True, fastmath=_FM, error_model="numpy", inline="always")(rhs.py_func)


@njit(cache=True, fastmath=_FM, error_model="numpy")
def run_rk4(y0, cdrive, ctorque, dt, nsub, r, klin, cdmp, krot, crot, rot_on, ctab, tab_off, tab_x,
            tab_c, mass, inertia, inv_inertia, grav, max_defl, max_pitch, out, states):
    """Classical fourth-order Runge–Kutta, ``nsub`` fixed steps per sample interval ``dt``,
    on the cubic-spline interpolants of the drive (``cdrive`` (4, n-1, 3 nm)) and of the
    half-shaft torque (``ctorque`` (4, n-1)); steps never straddle a spline knot. The drive's
    last three columns are the frame side's rotation vector (see :func:`rhs`).
    Returns (status, sample index of the failure or n).
    """
    nseg = cdrive.shape[1]
    n = nseg + 1
    nm = r.shape[0]
    h = dt / nsub
    y = y0.copy()
    yt = np.empty(13)
    k1 = np.empty(13)
    k2 = np.empty(13)
    k3 = np.empty(13)
    k4 = np.empty(13)
    F = np.empty((nm, 3))
    D = np.empty((nm, 3))
    T = np.empty((nm, 3))
    R = np.empty((3, 3))
    xf = np.empty((nm + 1, 3))
    vf = np.empty((nm + 1, 3))
    for k in range(n):
        if k < nseg:
            _spline_at(cdrive, k, 0.0, nm + 1, xf, vf)
            mh = _torque_at(ctorque, k, 0.0)
        else:
            _spline_at(cdrive, nseg - 1, dt, nm + 1, xf, vf)
            mh = _torque_at(ctorque, nseg - 1, dt)
        st = _record(k, y, xf, vf, mh, r, klin, cdmp, krot, crot, rot_on, ctab, tab_off,
                     tab_x, tab_c, mass, inertia, inv_inertia, grav, out, states, k1, F, D, T,
                     R, max_defl, max_pitch)
        if st != OK:
            return st, k
        if k == n - 1:
            break
        for s in range(nsub):
            tau = s * h
            if s > 0:
                _spline_at(cdrive, k, tau, nm + 1, xf, vf)
                mh = _torque_at(ctorque, k, tau)
                _rhs_inline(y, xf, vf, mh, r, klin, cdmp, krot, crot, rot_on, ctab, tab_off, tab_x, tab_c,
                    mass, inertia, inv_inertia, grav, k1, F, D, T, R)
            _spline_at(cdrive, k, tau + 0.5 * h, nm + 1, xf, vf)
            mh = _torque_at(ctorque, k, tau + 0.5 * h)
            for j in range(13):
                yt[j] = y[j] + 0.5 * h * k1[j]
            _rhs_inline(yt, xf, vf, mh, r, klin, cdmp, krot, crot, rot_on, ctab, tab_off, tab_x, tab_c,
                mass, inertia, inv_inertia, grav, k2, F, D, T, R)
            for j in range(13):
                yt[j] = y[j] + 0.5 * h * k2[j]
            _rhs_inline(yt, xf, vf, mh, r, klin, cdmp, krot, crot, rot_on, ctab, tab_off, tab_x, tab_c,
                mass, inertia, inv_inertia, grav, k3, F, D, T, R)
            _spline_at(cdrive, k, tau + h, nm + 1, xf, vf)
            mh = _torque_at(ctorque, k, tau + h)
            for j in range(13):
                yt[j] = y[j] + h * k3[j]
            _rhs_inline(yt, xf, vf, mh, r, klin, cdmp, krot, crot, rot_on, ctab, tab_off, tab_x, tab_c,
                mass, inertia, inv_inertia, grav, k4, F, D, T, R)
            for j in range(13):
                y[j] = y[j] + h / 6.0 * (k1[j] + 2.0 * k2[j] + 2.0 * k3[j] + k4[j])
            _normalise(y)
            for j in range(13):
                if not math.isfinite(y[j]):
                    return NONFINITE, k
    return OK, n
