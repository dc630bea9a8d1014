"""Exact rigid-body-plus-flexibility kinematics of the chassis (conventions: docs/conventions.md).

Orientation by ZYX Euler angles: ``R = Rz(ψ) Ry(θ) Rx(φ)`` (body → global). Body angular
velocity from the Euler rates (method.md)::

    ωx = φ̇ − ψ̇ sin θ
    ωy = θ̇ cos φ + ψ̇ cos θ sin φ
    ωz = −θ̇ sin φ + ψ̇ cos θ cos φ

and the body angular acceleration α = dω/dt by differentiating those formulas exactly.

A chassis point with body vector ``r' = r + f(t)`` from the reference point (``f`` the
flexible displacement, in the chassis frame) is at ``p = x_G + R r'``; its global
acceleration is ``p̈ = ẍ_G + R (α × r' + ω × (ω × r') + 2 ω × ḟ + f̈)`` and an accelerometer
there reads, in the chassis frame, ``Rᵀ p̈`` (minus ``Rᵀ g`` if it is DC-coupled).
"""

from __future__ import annotations

import numpy as np

__all__ = [
    "rotation_matrix", "body_rates", "body_angular_acceleration", "point_position",
    "point_acceleration_body", "GRAVITY",
]

#: standard gravity [m/s²] (1 g)
GRAVITY = 9.80665


def rotation_matrix(euler: np.ndarray) -> np.ndarray:
    """``R = Rz(ψ) Ry(θ) Rx(φ)`` for rows ``(φ, θ, ψ)``.

    Parameters
    ----------
    euler : (n, 3) array [rad]
        Roll φ, pitch θ, yaw ψ.

    Returns
    -------
    R : (n, 3, 3) array
        Body → global rotation matrices (``v_G = R v_B``).
    """
    e = np.atleast_2d(np.asarray(euler, dtype=np.float64))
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


def body_rates(euler: np.ndarray, euler_rate: np.ndarray) -> np.ndarray:
    """Body angular velocity ω from ZYX Euler angles and their rates.

    Parameters
    ----------
    euler : (n, 3) array [rad]
    euler_rate : (n, 3) array [rad/s]

    Returns
    -------
    omega : (n, 3) array [rad/s], components in the body frame
    """
    f, t = euler[:, 0], euler[:, 1]
    fd, td, pd = euler_rate[:, 0], euler_rate[:, 1], euler_rate[:, 2]
    cf, sf, ct, st = np.cos(f), np.sin(f), np.cos(t), np.sin(t)
    return np.column_stack([
        fd - pd * st,
        td * cf + pd * ct * sf,
        -td * sf + pd * ct * cf,
    ])


def body_angular_acceleration(euler: np.ndarray, euler_rate: np.ndarray,
                              euler_acc: np.ndarray) -> np.ndarray:
    """Body angular acceleration α = dω/dt, the exact derivative of :func:`body_rates`.

    Parameters
    ----------
    euler : (n, 3) array [rad]
    euler_rate : (n, 3) array [rad/s]
    euler_acc : (n, 3) array [rad/s²]

    Returns
    -------
    alpha : (n, 3) array [rad/s²], components in the body frame
    """
    f, t = euler[:, 0], euler[:, 1]
    fd, td, pd = euler_rate[:, 0], euler_rate[:, 1], euler_rate[:, 2]
    fdd, tdd, pdd = euler_acc[:, 0], euler_acc[:, 1], euler_acc[:, 2]
    cf, sf, ct, st = np.cos(f), np.sin(f), np.cos(t), np.sin(t)
    ax = fdd - pdd * st - pd * td * ct
    ay = (tdd * cf - td * fd * sf
          + pdd * ct * sf - pd * td * st * sf + pd * fd * ct * cf)
    az = (-tdd * sf - td * fd * cf
          + pdd * ct * cf - pd * td * st * cf - pd * fd * ct * sf)
    return np.column_stack([ax, ay, az])


def point_position(x_ref: np.ndarray, R: np.ndarray, r_body: np.ndarray) -> np.ndarray:
    """Global position ``x_ref + R r_body`` of body points.

    Parameters
    ----------
    x_ref : (n, 3) array [m]
        Global position of the reference point.
    R : (n, 3, 3) array
    r_body : (3,) or (n, 3) array [m]
        Body-frame vector(s) from the reference point.

    Returns
    -------
    p : (n, 3) array [m]
    """
    r = np.broadcast_to(np.asarray(r_body, dtype=np.float64), x_ref.shape)
    return x_ref + np.einsum("nij,nj->ni", R, r)


def point_acceleration_body(a_ref_body: np.ndarray, omega: np.ndarray, alpha: np.ndarray,
                            r_body: np.ndarray, flex_rate: np.ndarray | None = None,
                            flex_acc: np.ndarray | None = None) -> np.ndarray:
    """Acceleration of a body point, in body components: ``Rᵀ p̈``.

    ``Rᵀ p̈ = Rᵀ ẍ_ref + α × r' + ω × (ω × r') + 2 ω × ḟ + f̈`` with ``r' = r_body``
    (which already includes the flexible displacement ``f``).

    Parameters
    ----------
    a_ref_body : (n, 3) array [m/s²]
        ``Rᵀ ẍ_ref``, the reference point's acceleration in body components.
    omega, alpha : (n, 3) arrays [rad/s], [rad/s²]
    r_body : (3,) or (n, 3) array [m]
        ``r' = r + f(t)``.
    flex_rate, flex_acc : (n, 3) arrays [m/s], [m/s²], optional
        ``ḟ`` and ``f̈`` (body frame); zero when omitted.

    Returns
    -------
    a : (n, 3) array [m/s²]
    """
    r = np.broadcast_to(np.asarray(r_body, dtype=np.float64), omega.shape)
    a = a_ref_body + np.cross(alpha, r) + np.cross(omega, np.cross(omega, r))
    if flex_rate is not None:
        a = a + 2.0 * np.cross(omega, flex_rate)
    if flex_acc is not None:
        a = a + flex_acc
    return a
