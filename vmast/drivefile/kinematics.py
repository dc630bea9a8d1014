"""Rotation kinematics: ZYX Euler angles, rotation matrices, Euler-rate integration.

Conventions (``docs/drivefile.md``, ``docs/conventions.md``): roll φ about x, pitch θ about
y, yaw ψ about z; body-to-global ``R = Rz(ψ) Ry(θ) Rx(φ)``, so ``v_G = R v_B``. Body
angular velocity from Euler rates::

    ωx = φ̇ − ψ̇ sin θ
    ωy = θ̇ cos φ + ψ̇ cos θ sin φ
    ωz = −θ̇ sin φ + ψ̇ cos θ cos φ

and the inverse (thesis Eq. 4.8)::

    φ̇ = ωx + (ωy sin φ + ωz cos φ) tan θ
    θ̇ = ωy cos φ − ωz sin φ
    ψ̇ = (ωy sin φ + ωz cos φ) / cos θ

Angles are [rad], rates [rad/s]; arrays ``(n_samples, 3)`` in the order roll, pitch, yaw.
"""

from __future__ import annotations

import numba
import numpy as np

__all__ = [
    "rotation_matrices", "euler_rates", "body_rates", "angle_terms", "heun_euler", "skew",
    "rotate", "rotate_blocks", "place",
]


def skew(r: np.ndarray) -> np.ndarray:
    """``[r]×`` such that ``[r]× v = r × v`` (a 3×3 matrix)."""
    rx, ry, rz = r
    return np.array([[0.0, -rz, ry], [rz, 0.0, -rx], [-ry, rx, 0.0]])


def rotation_matrices(euler: np.ndarray) -> np.ndarray:
    """Body-to-global rotation matrices ``R = Rz(ψ) Ry(θ) Rx(φ)``.

    Parameters
    ----------
    euler : (n, 3) array [rad]
        Roll, pitch, yaw.

    Returns
    -------
    (n, 3, 3) array
    """
    e = np.ascontiguousarray(euler, dtype=np.float64)
    R = np.empty((e.shape[0], 3, 3))
    # the sines, cosines and products in one compiled pass (no temporaries); the sine and
    # cosine of one angle become one sincos call (the libm numbers of np.sin, np.cos)
    _rotation_matrices(e, R)
    return R


@numba.njit(cache=True)
def _rotation_matrices(e, R):  # pragma: no cover - compiled
    for k in range(R.shape[0]):
        cf, sf = np.cos(e[k, 0]), np.sin(e[k, 0])
        ct, st = np.cos(e[k, 1]), np.sin(e[k, 1])
        cp, sp = np.cos(e[k, 2]), np.sin(e[k, 2])
        R[k, 0, 0] = cp * ct
        R[k, 0, 1] = cp * st * sf - sp * cf
        R[k, 0, 2] = cp * st * cf + sp * sf
        R[k, 1, 0] = sp * ct
        R[k, 1, 1] = sp * st * sf + cp * cf
        R[k, 1, 2] = sp * st * cf - cp * sf
        R[k, 2, 0] = -st
        R[k, 2, 1] = ct * sf
        R[k, 2, 2] = ct * cf


def rotate(R: np.ndarray, v: np.ndarray, *, transpose: bool = False) -> np.ndarray:
    """``R v`` per sample (``Rᵀ v`` with ``transpose``) for R (n, 3, 3) and v (n, 3) or (3,)."""
    R = np.ascontiguousarray(R, dtype=np.float64)
    v = np.ascontiguousarray(np.broadcast_to(np.asarray(v, dtype=np.float64), (R.shape[0], 3)))
    out = np.empty((R.shape[0], 3))
    _rotate(R, v, out, bool(transpose))
    return out


@numba.njit(cache=True)
def _rotate(R, v, out, transpose):  # pragma: no cover - compiled
    for k in range(R.shape[0]):
        for i in range(3):
            acc = 0.0
            for j in range(3):
                acc += (R[k, j, i] if transpose else R[k, i, j]) * v[k, j]
            out[k, i] = acc


def rotate_blocks(R: np.ndarray, v: np.ndarray, *, transpose: bool = False) -> np.ndarray:
    """:func:`rotate` of every 3-column block of ``v`` (n, 3k) at once: (n, 3k).

    The same numbers as ``np.hstack([rotate(R, v[:, 3i:3i + 3]) for i in range(k)])``, with
    each sample's matrix read once for all blocks.
    """
    R = np.ascontiguousarray(R, dtype=np.float64)
    v = np.ascontiguousarray(v, dtype=np.float64).reshape(R.shape[0], -1)
    out = np.empty(v.shape)
    _rotate_blocks(R, v, out, bool(transpose))
    return out


@numba.njit(cache=True)
def _rotate_blocks(R, v, out, transpose):  # pragma: no cover - compiled
    for k in range(R.shape[0]):
        for b in range(v.shape[1] // 3):
            c = 3 * b
            for i in range(3):
                acc = 0.0
                for j in range(3):
                    acc += (R[k, j, i] if transpose else R[k, i, j]) * v[k, c + j]
                out[k, c + i] = acc


def place(R: np.ndarray, origin: np.ndarray, r: np.ndarray, u: np.ndarray | None = None,
          blocks: list[int] | None = None, *, relative: bool = False) -> np.ndarray:
    """Global positions ``origin + R (r_i + u_i)`` of k body points, (n, k, 3).

    Parameters
    ----------
    R : (n, 3, 3) array
        Body-to-global rotations.
    origin : (n, 3) array
        Global position of the body frame's origin.
    r : (k, 3) array
        The points in the body frame.
    u : (n, 3m) array, optional
        Body-frame offsets; point i takes the 3-column block ``blocks[i]`` (default i).
    relative : bool
        Subtract ``r_i`` afterwards: the displacement from the initial position when
        ``R`` and ``origin`` start at I and 0.

    The same numbers as ``origin + rotate(R, r_i + u_i)`` (``− r_i``), in one pass.
    """
    R = np.ascontiguousarray(R, dtype=np.float64)
    o = np.ascontiguousarray(origin, dtype=np.float64)
    rr = np.ascontiguousarray(np.asarray(r, dtype=np.float64).reshape(-1, 3))
    k = rr.shape[0]
    if u is None:
        uu, idx = np.zeros((1, 3)), np.zeros(k, dtype=np.int64)
        has_u = False
    else:
        uu = np.ascontiguousarray(u, dtype=np.float64)
        idx = np.asarray(range(k) if blocks is None else blocks, dtype=np.int64)
        has_u = True
    out = np.empty((R.shape[0], k, 3))
    _place(R, o, rr, uu, idx, has_u, bool(relative), out)
    return out


@numba.njit(cache=True)
def _place(R, o, r, u, idx, has_u, relative, out):  # pragma: no cover - compiled
    # the point's body-frame vector in locals (not a scratch array stored and reloaded)
    for k in range(R.shape[0]):
        for p in range(r.shape[0]):
            c = 3 * idx[p]
            if has_u:
                v0, v1, v2 = r[p, 0] + u[k, c], r[p, 1] + u[k, c + 1], r[p, 2] + u[k, c + 2]
            else:
                v0, v1, v2 = r[p, 0], r[p, 1], r[p, 2]
            for i in range(3):
                acc = ((0.0 + R[k, i, 0] * v0) + R[k, i, 1] * v1) + R[k, i, 2] * v2
                x = o[k, i] + acc
                out[k, p, i] = x - r[p, i] if relative else x


def angle_terms(euler: np.ndarray) -> np.ndarray:
    """The functions of the angles that :func:`euler_rates` and :func:`body_rates` use,
    ``(sin φ, cos φ, sin θ, cos θ, tan θ)`` per sample, (n, 5): computed once, they serve
    both for the same angles (five transcendental calls a sample instead of eight; the
    same numbers)."""
    e = np.ascontiguousarray(euler, dtype=np.float64)
    out = np.empty((e.shape[0], 5))
    _angle_terms(e, out)
    return out


def euler_rates(euler: np.ndarray, omega: np.ndarray, *, terms: np.ndarray | None = None,
                sums: np.ndarray | None = None) -> np.ndarray:
    """Euler-angle rates [rad/s] from body angular velocity ``omega`` [rad/s] (Eq. 4.8).

    ``terms``: :func:`angle_terms` of ``euler``, if already at hand. ``sums`` (3,): zeros
    that become the column sums of the result, added row after row (the numbers of
    ``signal.mean0``'s sums), in the same pass."""
    w = np.ascontiguousarray(omega, dtype=np.float64)
    out = np.empty_like(w)
    _euler_rates(_terms(euler, terms), w, out, np.zeros(3) if sums is None else sums)
    return out


def body_rates(euler: np.ndarray, rates: np.ndarray, *, terms: np.ndarray | None = None,
               sums: np.ndarray | None = None) -> np.ndarray:
    """Body angular velocity [rad/s] from Euler angles [rad] and their rates [rad/s].

    ``terms``: :func:`angle_terms` of ``euler``, if already at hand; ``sums``: as in
    :func:`euler_rates`."""
    r = np.ascontiguousarray(rates, dtype=np.float64)
    out = np.empty_like(r)
    _body_rates(_terms(euler, terms), r, out, np.zeros(3) if sums is None else sums)
    return out


def _terms(euler: np.ndarray, terms: np.ndarray | None) -> np.ndarray:
    if terms is None:
        return angle_terms(euler)
    return np.ascontiguousarray(terms, dtype=np.float64)


# one fused pass per sample instead of a dozen numpy temporaries over the record
@numba.njit(cache=True)
def _angle_terms(e, out):  # pragma: no cover - compiled
    for k in range(e.shape[0]):
        t = e[k, 1]
        out[k, 0] = np.sin(e[k, 0])
        out[k, 1] = np.cos(e[k, 0])
        out[k, 2] = np.sin(t)
        out[k, 3] = np.cos(t)
        out[k, 4] = np.tan(t)


@numba.njit(cache=True)
def _euler_rates(c, w, out, sums):  # pragma: no cover - compiled
    s0, s1, s2 = sums[0], sums[1], sums[2]
    for k in range(c.shape[0]):
        sf = c[k, 0]
        cf = c[k, 1]
        a = w[k, 1] * sf + w[k, 2] * cf
        r0 = w[k, 0] + a * c[k, 4]
        r1 = w[k, 1] * cf - w[k, 2] * sf
        r2 = a / c[k, 3]
        out[k, 0], out[k, 1], out[k, 2] = r0, r1, r2
        s0 += r0
        s1 += r1
        s2 += r2
    sums[0], sums[1], sums[2] = s0, s1, s2


@numba.njit(cache=True)
def _body_rates(c, r, out, sums):  # pragma: no cover - compiled
    s0, s1, s2 = sums[0], sums[1], sums[2]
    for k in range(c.shape[0]):
        sf = c[k, 0]
        cf = c[k, 1]
        st = c[k, 2]
        ct = c[k, 3]
        df, dt_, dp = r[k, 0], r[k, 1], r[k, 2]
        w0 = df - dp * st
        w1 = dt_ * cf + dp * ct * sf
        w2 = -dt_ * sf + dp * ct * cf
        out[k, 0], out[k, 1], out[k, 2] = w0, w1, w2
        s0 += w0
        s1 += w1
        s2 += w2
    sums[0], sums[1], sums[2] = s0, s1, s2


@numba.njit(cache=True)
def _rates1(f, t, wx, wy, wz):  # pragma: no cover - compiled
    sf = np.sin(f)
    cf = np.cos(f)
    a = wy * sf + wz * cf
    return wx + a * np.tan(t), wy * cf - wz * sf, a / np.cos(t)


@numba.njit(cache=True)
def _heun(omega, dt, e0):  # pragma: no cover - compiled
    n = omega.shape[0]
    out = np.empty((n, 3))
    f, t, p = e0[0], e0[1], e0[2]
    out[0, 0], out[0, 1], out[0, 2] = f, t, p
    for k in range(n - 1):
        d1f, d1t, d1p = _rates1(f, t, omega[k, 0], omega[k, 1], omega[k, 2])
        pf, pt = f + dt * d1f, t + dt * d1t
        d2f, d2t, d2p = _rates1(pf, pt, omega[k + 1, 0], omega[k + 1, 1], omega[k + 1, 2])
        f += 0.5 * dt * (d1f + d2f)
        t += 0.5 * dt * (d1t + d2t)
        p += 0.5 * dt * (d1p + d2p)
        out[k + 1, 0], out[k + 1, 1], out[k + 1, 2] = f, t, p
    return out


def heun_euler(omega: np.ndarray, dt: float, *, euler0: np.ndarray | None = None) -> np.ndarray:
    """Integrate the Euler-rate equations with Heun's method at the sample step.

    Parameters
    ----------
    omega : (n, 3) array [rad/s]
        Body angular velocity at the samples.
    dt : float
        Sample interval [s].
    euler0 : (3,) array [rad], optional
        Initial roll, pitch, yaw (default 0: the chassis frame equals G at t = 0).

    Returns
    -------
    (n, 3) array [rad]
    """
    e0 = np.zeros(3) if euler0 is None else np.asarray(euler0, dtype=np.float64)
    return _heun(np.ascontiguousarray(omega, dtype=np.float64), float(dt), e0)
