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
    "rotation_matrices", "euler_rates", "body_rates", "heun_euler", "skew",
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
    e = np.asarray(euler, dtype=np.float64)
    cf, sf = np.cos(e[:, 0]), np.sin(e[:, 0])
    ct, st = np.cos(e[:, 1]), np.sin(e[:, 1])
    cp, sp = np.cos(e[:, 2]), np.sin(e[:, 2])
    R = np.empty((e.shape[0], 3, 3))
    R[:, 0, 0] = cp * ct
    R[:, 0, 1] = cp * st * sf - sp * cf
    R[:, 0, 2] = cp * st * cf + sp * sf
    R[:, 1, 0] = sp * ct
    R[:, 1, 1] = sp * st * sf + cp * cf
    R[:, 1, 2] = sp * st * cf - cp * sf
    R[:, 2, 0] = -st
    R[:, 2, 1] = ct * sf
    R[:, 2, 2] = ct * cf
    return R


def euler_rates(euler: np.ndarray, omega: np.ndarray) -> np.ndarray:
    """Euler-angle rates [rad/s] from body angular velocity ``omega`` [rad/s] (Eq. 4.8)."""
    f, t = euler[:, 0], euler[:, 1]
    wx, wy, wz = omega[:, 0], omega[:, 1], omega[:, 2]
    sf, cf = np.sin(f), np.cos(f)
    a = wy * sf + wz * cf
    out = np.empty_like(omega)
    out[:, 0] = wx + a * np.tan(t)
    out[:, 1] = wy * cf - wz * sf
    out[:, 2] = a / np.cos(t)
    return out


def body_rates(euler: np.ndarray, rates: np.ndarray) -> np.ndarray:
    """Body angular velocity [rad/s] from Euler angles [rad] and their rates [rad/s]."""
    f, t = euler[:, 0], euler[:, 1]
    df, dt_, dp = rates[:, 0], rates[:, 1], rates[:, 2]
    sf, cf, st, ct = np.sin(f), np.cos(f), np.sin(t), np.cos(t)
    out = np.empty_like(rates)
    out[:, 0] = df - dp * st
    out[:, 1] = dt_ * cf + dp * ct * sf
    out[:, 2] = -dt_ * sf + dp * ct * cf
    return out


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
