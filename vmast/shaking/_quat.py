"""Single rotations as quaternion tuples ``(x, y, z, w)`` (scalar last), for the static
equilibrium's Newton iteration and the linearisation's central differences.

Each function is the arithmetic of ``scipy.spatial.transform.Rotation``'s compiled backend
(``_rotation_cy``: ``from_rotvec``, ``__mul__`` with its normalisation, ``as_matrix``,
``as_rotvec``) in its order, on Python floats, so the results are scipy's bit for bit
(tested against it) without the construction of a ``Rotation`` and its array-API dispatch
around each: 2–3 µs instead of ≈ 60 µs per perturbed state, of which the equilibrium and
the linearisation take about a hundred per shake.
"""

from __future__ import annotations

import math

import numpy as np

#: the identity rotation
IDENTITY = (0.0, 0.0, 0.0, 1.0)


def from_rotvec(v) -> tuple[float, float, float, float]:
    """``Rotation.from_rotvec(v).as_quat()`` of one rotation vector [rad] (not normalised,
    as scipy's)."""
    v0, v1, v2 = float(v[0]), float(v[1]), float(v[2])
    angle = math.sqrt(v0 * v0 + v1 * v1 + v2 * v2)
    if angle <= 1e-3:       # scipy's small-angle series
        angle2 = angle * angle
        scale = 0.5 - angle2 / 48 + angle2 * angle2 / 3840
    else:
        scale = math.sin(angle / 2) / angle
    return (scale * v0, scale * v1, scale * v2, math.cos(angle / 2))


def compose(p, q) -> tuple[float, float, float, float]:
    """``(Rotation(p) * Rotation(q)).as_quat()``: the product p ⊗ q, normalised (scipy's
    ``Rotation(…, normalize=True)``)."""
    p0, p1, p2, p3 = p
    q0, q1, q2, q3 = q
    c0 = p1 * q2 - p2 * q1
    c1 = p2 * q0 - p0 * q2
    c2 = p0 * q1 - p1 * q0
    r0 = p3 * q0 + q3 * p0 + c0
    r1 = p3 * q1 + q3 * p1 + c1
    r2 = p3 * q2 + q3 * p2 + c2
    r3 = p3 * q3 - p0 * q0 - p1 * q1 - p2 * q2
    norm = math.sqrt(r0 * r0 + r1 * r1 + r2 * r2 + r3 * r3)
    if norm == 0.0:
        raise ValueError("Found zero norm quaternions in `quat`.")
    return (r0 / norm, r1 / norm, r2 / norm, r3 / norm)


def as_matrix(q) -> np.ndarray:
    """``Rotation(q, normalize=False).as_matrix()``: the 3×3 rotation matrix."""
    x, y, z, w = q
    x2 = x * x
    y2 = y * y
    z2 = z * z
    w2 = w * w
    xy = x * y
    zw = z * w
    xz = x * z
    yw = y * w
    yz = y * z
    xw = x * w
    return np.array([[x2 - y2 - z2 + w2, 2 * (xy - zw), 2 * (xz + yw)],
                     [2 * (xy + zw), - x2 + y2 - z2 + w2, 2 * (yz - xw)],
                     [2 * (xz - yw), 2 * (yz + xw), - x2 - y2 + z2 + w2]])


def as_rotvec(q) -> np.ndarray:
    """``Rotation(q, normalize=False).as_rotvec()`` [rad] (the canonical quaternion, w ≥ 0,
    so that the angle is at most π)."""
    x, y, z, w = q
    if w < 0 or (w == 0 and (x < 0 or (x == 0 and (y < 0 or (y == 0 and z < 0))))):
        x, y, z, w = -x, -y, -z, -w
    angle = 2 * math.atan2(math.sqrt(x * x + y * y + z * z), w)
    if angle <= 1e-3:
        angle2 = angle * angle
        scale = 2 + angle2 / 12 + 7 * angle2 * angle2 / 2880
    else:
        scale = angle / math.sin(angle / 2)
    return np.array([scale * x, scale * y, scale * z])
