"""Mount geometry in the powertrain file: mount frames, coupled rate matrices and links.

* ``axes_deg = [yaw, pitch, roll]`` [deg] of a bushing: its frame M relative to P, ZYX
  angles, ``R_PM = Rz(yaw)·Ry(pitch)·Rx(roll)`` (columns: the mount's x, y, z axes in P).
* ``stiffness_matrix_n_per_mm`` / ``damping_matrix_n_s_per_mm``: symmetric 3×3 in the mount
  frame, positive definite / positive semi-definite; instead of ``stiffness_n_per_mm`` /
  ``damping_n_s_per_mm``, not together with ``curve`` tables.
* ``[links.<name>]``: a torque rod between ``powertrain_mm`` (fixed in P) and ``chassis_mm``
  (following the drive channels ``<chassis_point>_x, _y, _z``), both global at t = 0; axial
  ``F = k (L − L0) + c L̇``, tension positive, ``L0`` = ``free_length_mm`` or the initial length.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numpy as np
from pydantic import field_validator, model_validator

from vmast.config._base import Finite, StrictModel, Vec3

if TYPE_CHECKING:  # pragma: no cover
    from vmast.config.powertrain import BushingConfig, PowertrainConfig

__all__ = ["LinkConfig", "Matrix3", "check_mount_matrices", "check_links", "mount_rotation",
           "MIN_LINK_LENGTH_MM"]

Matrix3 = tuple[Vec3, Vec3, Vec3]

#: a link shorter than this [mm] has no direction
MIN_LINK_LENGTH_MM = 1e-3


def mount_rotation(axes_deg) -> np.ndarray:
    """``R_PM = Rz(yaw)·Ry(pitch)·Rx(roll)`` from ``axes_deg = [yaw, pitch, roll]`` [deg].

    Exactly the identity for ``[0, 0, 0]`` (cos 0 = 1, sin 0 = 0).
    """
    y, p, r = (math.radians(float(a)) for a in axes_deg)
    cy, sy = math.cos(y), math.sin(y)
    cp, sp = math.cos(p), math.sin(p)
    cr, sr = math.cos(r), math.sin(r)
    rz = np.array([[cy, -sy, 0.0], [sy, cy, 0.0], [0.0, 0.0, 1.0]])
    ry = np.array([[cp, 0.0, sp], [0.0, 1.0, 0.0], [-sp, 0.0, cp]])
    rx = np.array([[1.0, 0.0, 0.0], [0.0, cr, -sr], [0.0, sr, cr]])
    return rz @ ry @ rx


def _fmt(x: float) -> str:
    return f"{x:.6g}"


def check_symmetric_matrix(m: Matrix3, *, definite: bool) -> Matrix3:
    """Refuse a non-symmetric matrix, or one that is not positive (semi-)definite."""
    a = np.asarray(m, float)
    for i in range(3):
        for j in range(i + 1, 3):
            if a[i, j] != a[j, i]:
                tol = 1e-12 * max(abs(a[i, j]), abs(a[j, i]))
                if abs(a[i, j] - a[j, i]) > tol:
                    raise ValueError(
                        f"must be symmetric, but [{i}][{j}] = {_fmt(a[i, j])} and "
                        f"[{j}][{i}] = {_fmt(a[j, i])}")
    eig = np.linalg.eigvalsh(0.5 * (a + a.T))
    scale = max(float(np.max(np.abs(eig))), 1e-300)
    if definite and eig.min() <= 1e-12 * scale:
        raise ValueError(
            f"must be positive definite (a stiffness), but its eigenvalues are "
            f"{', '.join(_fmt(e) for e in eig)}")
    if not definite and eig.min() < -1e-12 * scale:
        raise ValueError(
            f"must be positive semi-definite (a damping), but its eigenvalues are "
            f"{', '.join(_fmt(e) for e in eig)}")
    return m


def check_mount_matrices(b: BushingConfig) -> BushingConfig:
    """Cross-checks of a bushing's rate inputs (run after the field checks)."""
    if b.stiffness_matrix_n_per_mm is not None:
        if b.stiffness_n_per_mm is not None:
            raise ValueError(
                "give either stiffness_n_per_mm (per axis) or stiffness_matrix_n_per_mm "
                f"(coupled), not both (stiffness_n_per_mm = {list(b.stiffness_n_per_mm)!r})")
        if b.curve:
            raise ValueError(
                "stiffness_matrix_n_per_mm cannot be combined with curve tables on the same "
                f"mount (curve axes {', '.join(sorted(b.curve))}); use per-axis "
                "stiffness_n_per_mm with curves, or the matrix without")
    elif b.stiffness_n_per_mm is None:
        raise ValueError("stiffness_n_per_mm (or stiffness_matrix_n_per_mm) is required")
    if b.damping_matrix_n_s_per_mm is not None:
        if any(b.damping_n_s_per_mm):     # zeros (the default) are no second damping
            raise ValueError(
                "give either damping_n_s_per_mm (per axis) or damping_matrix_n_s_per_mm "
                f"(coupled), not both (damping_n_s_per_mm = {list(b.damping_n_s_per_mm)!r})")
        if b.curve:
            raise ValueError(
                "damping_matrix_n_s_per_mm cannot be combined with curve tables on the same "
                f"mount (curve axes {', '.join(sorted(b.curve))})")
    return b


class LinkConfig(StrictModel):
    """A torque rod (massless two-force member) between the powertrain and a chassis point."""

    chassis_point: str
    chassis_mm: Vec3
    powertrain_mm: Vec3
    stiffness_n_per_mm: Finite
    damping_n_s_per_mm: Finite = 0.0
    free_length_mm: Finite | None = None

    @field_validator("chassis_point")
    @classmethod
    def _point(cls, v: str) -> str:
        if not v.strip() or v != v.strip():
            raise ValueError(f"must be a non-empty name without surrounding spaces, got {v!r}")
        return v

    @field_validator("stiffness_n_per_mm")
    @classmethod
    def _k(cls, v: float) -> float:
        if v <= 0.0:
            raise ValueError(f"must be positive (an axial rod rate), got {v!r}")
        return v

    @field_validator("damping_n_s_per_mm")
    @classmethod
    def _c(cls, v: float) -> float:
        if v < 0.0:
            raise ValueError(f"must not be negative, got {v!r}")
        return v

    @field_validator("free_length_mm")
    @classmethod
    def _free(cls, v: float | None) -> float | None:
        if v is not None and v <= MIN_LINK_LENGTH_MM:
            raise ValueError(f"must be positive, got {v!r}")
        return v

    @model_validator(mode="after")
    def _length(self) -> LinkConfig:
        if self.length_mm() < MIN_LINK_LENGTH_MM:
            raise ValueError(
                f"zero length: chassis_mm = {list(self.chassis_mm)!r} and powertrain_mm = "
                f"{list(self.powertrain_mm)!r} coincide (a rod needs a direction)")
        return self

    def length_mm(self) -> float:
        """Distance of the two ends at t = 0 [mm]."""
        return float(np.linalg.norm(np.subtract(self.chassis_mm, self.powertrain_mm)))

    def rest_length_mm(self) -> float:
        """``L0``: the free length if given, else the initial distance [mm]."""
        return self.length_mm() if self.free_length_mm is None else float(self.free_length_mm)


def check_links(pt: PowertrainConfig) -> None:
    """Powertrain-level link checks: names distinct from the mounts'."""
    for name in pt.links:
        if name in pt.mounts:
            raise ValueError(
                f"links.{name}: the name is already a mount's (mounts.{name}); output channels "
                "F_<link> and F_<mount>_x would be confused, rename the link")
