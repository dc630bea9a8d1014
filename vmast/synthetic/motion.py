"""The known chassis motion of a synthetic event and its exact kinematics.

:class:`ChassisMotion` holds the analytic description (sums of sinusoids for the reference
point's translation, the ZYX Euler angles and the flexible displacement at each
accelerometer) and evaluates the exact state at any times with :meth:`ChassisMotion.state`.
Everything here is SI (m, s, rad).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from vmast.synthetic.kinematics import (
    GRAVITY,
    body_angular_acceleration,
    body_rates,
    point_acceleration_body,
    rotation_matrix,
)
from vmast.synthetic.signals import SineSum

__all__ = ["ChassisMotion", "MotionState"]


@dataclass(frozen=True)
class MotionState:
    """The exact chassis kinematics at times ``t`` (SI units, body = chassis frame).

    Attributes
    ----------
    t : (n,) [s]
    x, v, a : (n, 3) [m], [m/s], [m/s²]
        Global position, velocity and acceleration of the reference point G.
    euler, euler_rate, euler_acc : (n, 3) [rad], [rad/s], [rad/s²]
        Roll φ, pitch θ, yaw ψ and their derivatives.
    R : (n, 3, 3)
        Chassis → global rotation ``Rz(ψ) Ry(θ) Rx(φ)``.
    omega, alpha : (n, 3) [rad/s], [rad/s²]
        Body angular velocity and acceleration (chassis components).
    flex, flex_rate, flex_acc : (n, n_acc, 3) [m], [m/s], [m/s²]
        Flexible displacement of each accelerometer point in the chassis frame.
    accel_pos : (n, n_acc, 3) [m]
        Global positions ``x + R (r_i + f_i)`` of the accelerometer points.
    accel_body : (n, n_acc, 3) [m/s²]
        Their accelerations in chassis components, ``Rᵀ p̈_i`` (no gravity).
    gravity_body : (n, 3) [m/s²]
        ``−Rᵀ g`` with ``g = (0, 0, −9.80665)``: what a DC-coupled accelerometer adds.
    mount_pos : (n, n_mounts, 3) [m]
        Global positions ``x + R (r_m + f_i)`` of the frame-side mount points, each moving
        with the flexibility of its accelerometer i.
    """

    t: np.ndarray
    x: np.ndarray
    v: np.ndarray
    a: np.ndarray
    euler: np.ndarray
    euler_rate: np.ndarray
    euler_acc: np.ndarray
    R: np.ndarray
    omega: np.ndarray
    alpha: np.ndarray
    flex: np.ndarray
    flex_rate: np.ndarray
    flex_acc: np.ndarray
    accel_pos: np.ndarray
    accel_body: np.ndarray
    gravity_body: np.ndarray
    mount_pos: np.ndarray

    @property
    def a_ref_body(self) -> np.ndarray:
        """``Rᵀ ẍ_G`` (n, 3) [m/s²]: the reference point's acceleration in chassis components."""
        return np.einsum("nji,nj->ni", self.R, self.a)


@dataclass(frozen=True)
class ChassisMotion:
    """Analytic chassis motion.

    Attributes
    ----------
    translation : SineSum, 3 outputs [m]
        Global displacement of the reference point from its initial position.
    euler : SineSum, 3 outputs [rad]
        Roll, pitch, yaw.
    flex : SineSum, 3 · n_acc outputs [m]
        Flexible displacement of the accelerometer points (chassis frame), x, y, z per
        accelerometer in ``accel_names`` order.
    ref_point : (3,) [m]
        Initial global position of the reference point.
    accel_names : tuple of str
    accel_r : (n_acc, 3) [m]
        Accelerometer locations minus the reference point (chassis frame = global at t = 0).
    mount_names : tuple of str
    mount_r : (n_mounts, 3) [m]
        Mount locations minus the reference point.
    mount_accel : tuple of int
        Index into ``accel_names`` of the accelerometer each mount moves with.
    """

    translation: SineSum
    euler: SineSum
    flex: SineSum
    ref_point: np.ndarray
    accel_names: tuple[str, ...]
    accel_r: np.ndarray
    mount_names: tuple[str, ...]
    mount_r: np.ndarray
    mount_accel: tuple[int, ...]

    def state(self, t: np.ndarray) -> MotionState:
        """The exact kinematics at times ``t`` [s] (any times, not only the sample grid)."""
        t = np.asarray(t, dtype=np.float64).reshape(-1)
        n, n_acc = t.shape[0], len(self.accel_names)
        d, v, a = self.translation.evaluate(t)
        x = self.ref_point[None, :] + d
        e, ed, edd = self.euler.evaluate(t)
        R = rotation_matrix(e)
        omega = body_rates(e, ed)
        alpha = body_angular_acceleration(e, ed, edd)
        f, fd, fdd = (q.reshape(n, n_acc, 3) for q in self.flex.evaluate(t))
        a_ref_body = np.einsum("nji,nj->ni", R, a)
        accel_pos = np.empty((n, n_acc, 3))
        accel_body = np.empty((n, n_acc, 3))
        for i in range(n_acc):
            r = self.accel_r[i][None, :] + f[:, i, :]
            accel_pos[:, i, :] = x + np.einsum("nij,nj->ni", R, r)
            accel_body[:, i, :] = point_acceleration_body(a_ref_body, omega, alpha, r,
                                                          fd[:, i, :], fdd[:, i, :])
        mount_pos = np.empty((n, len(self.mount_names), 3))
        for j, i in enumerate(self.mount_accel):
            r = self.mount_r[j][None, :] + f[:, i, :]
            mount_pos[:, j, :] = x + np.einsum("nij,nj->ni", R, r)
        # −Rᵀ g = Rᵀ (0, 0, +g0): the third row of R times g0
        gravity_body = GRAVITY * R[:, 2, :]
        return MotionState(t=t, x=x, v=v, a=a, euler=e, euler_rate=ed, euler_acc=edd, R=R,
                           omega=omega, alpha=alpha, flex=f, flex_rate=fd, flex_acc=fdd,
                           accel_pos=accel_pos, accel_body=accel_body,
                           gravity_body=gravity_body, mount_pos=mount_pos)
