"""The powertrain file: mass, inertia, centre of mass and bushings.

Accepted verbatim in the form shown in ``examples/pf24/powertrain.toml``. Units at this
boundary: kg, kg·mm², mm, N/mm, N·s/mm, N·mm/deg, N·mm·s/deg, N·mm. Products of inertia are
integrals (``xy = ∫ x y dm``); the tensor is ``[[xx, -xy, -xz], [-xy, yy, -yz], [-xz, -yz, zz]]``.

Optional extensions (all additive; see ``docs/shaking.md``):

* per bushing and axis a tabulated force–deflection curve (``[mounts.A.curve.z]`` with
  ``deflection_mm`` and ``force_n``, both strictly increasing), which replaces the linear
  ``stiffness_n_per_mm`` of that axis; interpolated by PCHIP, extrapolated linearly;
* per bushing a rotational stiffness ``rotational_stiffness_n_mm_per_deg`` and damping
  ``rotational_damping_n_mm_s_per_deg`` (thesis Table 6.2), the bushing then carrying a torque;
* ``rotational_reference``: what the rotational bushings' relative rotation is measured
  against: ``"fixed"`` (default; the frame-side points only translate, as the thesis's
  MotionView sliders) or ``"chassis"`` (the rigid rotation best fitting the drive's frame-side
  points);
* ``gravity_m_per_s2`` (default 9.80665);
* per bushing and axis dynamic rubber and hydromount branches (``[mounts.A.dynamic.z]``,
  ``[mounts.A.hydro.z]``, ``docs/mounts.md``);
* ``[half_shaft]``: the event's half-shaft torque channel name(s) and a scale to N·mm; the
  channels are summed and act on the powertrain about its y axis;
* per bushing the mount frame ``axes_deg`` (ZYX [yaw, pitch, roll] of the mount's axes
  relative to P, ``R_PM = Rz·Ry·Rx``; rates, curves and loads are along the mount's axes) and
  coupled symmetric 3×3 ``stiffness_matrix_n_per_mm`` / ``damping_matrix_n_s_per_mm`` (mount
  frame) instead of the per-axis rates;
* ``[links.<name>]``: torque rods (massless two-force members, axial spring and damper) between
  a powertrain point and a driven chassis point (:mod:`vmast.config.mounts`).
"""

from __future__ import annotations

from typing import Literal

import numpy as np
from pydantic import field_validator, model_validator

from vmast.config._base import Finite, StrictModel, Vec3
from vmast.config.dynamic import DynamicAxisConfig, HydroAxisConfig
from vmast.config.mounts import (
    LinkConfig,
    Matrix3,
    check_links,
    check_mount_matrices,
    check_symmetric_matrix,
)

__all__ = ["PowertrainConfig", "InertiaConfig", "BushingConfig", "CurveConfig",
           "HalfShaftConfig", "LinkConfig", "STANDARD_GRAVITY"]

STANDARD_GRAVITY = 9.80665  # [m/s²]


class InertiaConfig(StrictModel):
    xx: Finite
    yy: Finite
    zz: Finite
    xy: Finite = 0.0
    yz: Finite = 0.0
    xz: Finite = 0.0

    def tensor_kg_mm2(self) -> np.ndarray:
        """The 3×3 inertia tensor about the centre of mass [kg·mm²]."""
        return np.array([[self.xx, -self.xy, -self.xz],
                         [-self.xy, self.yy, -self.yz],
                         [-self.xz, -self.yz, self.zz]])

    @model_validator(mode="after")
    def _positive_definite(self) -> InertiaConfig:
        eig = np.linalg.eigvalsh(self.tensor_kg_mm2())
        if eig.min() <= 0.0:
            raise ValueError(
                f"the inertia tensor is not positive definite (principal moments "
                f"{', '.join(f'{e:.4g}' for e in eig)} kg·mm²)")
        return self


class CurveConfig(StrictModel):
    """A force–deflection curve of one bushing axis (force on the powertrain vs deflection).

    ``deflection_mm`` [mm] and ``force_n`` [N], equally long (at least 2 points), both strictly
    increasing (a monotonic, stable spring).
    """

    deflection_mm: list[Finite]
    force_n: list[Finite]

    @model_validator(mode="after")
    def _monotonic(self) -> CurveConfig:
        d, f = self.deflection_mm, self.force_n
        if len(d) != len(f):
            raise ValueError(f"deflection_mm has {len(d)} points but force_n has {len(f)}")
        if len(d) < 2:
            raise ValueError(f"a curve needs at least 2 points, got {len(d)}")
        for i in range(1, len(d)):
            if not d[i] > d[i - 1]:
                raise ValueError(
                    f"deflection_mm must be strictly increasing, but point {i} ({d[i]!r}) "
                    f"follows {d[i - 1]!r}")
            if not f[i] > f[i - 1]:
                raise ValueError(
                    f"force_n must be strictly increasing (a monotonic curve), but point {i} "
                    f"({f[i]!r}) follows {f[i - 1]!r}")
        return self


def _non_negative_vec(v: tuple[float, float, float]) -> tuple[float, float, float]:
    for x in v:
        if x < 0.0:
            raise ValueError(f"must not be negative, got {x!r}")
    return v


class BushingConfig(StrictModel):
    location_mm: Vec3
    stiffness_n_per_mm: Vec3 | None = None
    damping_n_s_per_mm: Vec3 = (0.0, 0.0, 0.0)
    rotational_stiffness_n_mm_per_deg: Vec3 = (0.0, 0.0, 0.0)
    rotational_damping_n_mm_s_per_deg: Vec3 = (0.0, 0.0, 0.0)
    curve: dict[Literal["x", "y", "z"], CurveConfig] = {}
    # dynamic rubber (Maxwell, slip) and hydromount branches per mount-frame axis (docs/mounts.md)
    dynamic: dict[Literal["x", "y", "z"], DynamicAxisConfig] = {}
    hydro: dict[Literal["x", "y", "z"], HydroAxisConfig] = {}
    axes_deg: Vec3 = (0.0, 0.0, 0.0)
    stiffness_matrix_n_per_mm: Matrix3 | None = None
    damping_matrix_n_s_per_mm: Matrix3 | None = None

    @field_validator("stiffness_matrix_n_per_mm", "damping_matrix_n_s_per_mm")
    @classmethod
    def _matrix(cls, v, info):
        return None if v is None else check_symmetric_matrix(
            v, definite=info.field_name.startswith("stiffness"))

    @model_validator(mode="after")
    def _matrices(self) -> BushingConfig:
        return check_mount_matrices(self)

    def stiffness_diagonal(self) -> tuple[float, float, float]:
        """Per mount axis the direct rate [N/mm]: ``stiffness_n_per_mm`` or the diagonal of
        ``stiffness_matrix_n_per_mm``."""
        if self.stiffness_matrix_n_per_mm is not None:
            return tuple(self.stiffness_matrix_n_per_mm[i][i] for i in range(3))
        return self.stiffness_n_per_mm

    def damping_diagonal(self) -> tuple[float, float, float]:
        """Per mount axis the direct damping [N·s/mm] (vector or matrix diagonal)."""
        if self.damping_matrix_n_s_per_mm is not None:
            return tuple(self.damping_matrix_n_s_per_mm[i][i] for i in range(3))
        return self.damping_n_s_per_mm

    @field_validator("stiffness_n_per_mm", "damping_n_s_per_mm",
                     "rotational_stiffness_n_mm_per_deg", "rotational_damping_n_mm_s_per_deg")
    @classmethod
    def _non_negative(cls, v: tuple[float, float, float] | None):
        return None if v is None else _non_negative_vec(v)


class HalfShaftConfig(StrictModel):
    """Half-shaft torque input: channel names in the event and the scale to N·mm.

    The torque about the powertrain's y axis is ``scale_n_mm * Σ channels`` [N·mm].
    """

    channels: list[str]
    scale_n_mm: Finite = 1.0

    @field_validator("channels")
    @classmethod
    def _some(cls, v: list[str]) -> list[str]:
        if not v:
            raise ValueError("at least one torque channel name is needed")
        return v


class PowertrainConfig(StrictModel):
    name: str = ""
    mass_kg: Finite
    cm_mm: Vec3
    inertia_kg_mm2: InertiaConfig
    mounts: dict[str, BushingConfig]
    gravity_m_per_s2: Finite = STANDARD_GRAVITY
    half_shaft: HalfShaftConfig | None = None
    rotational_reference: Literal["fixed", "chassis"] = "fixed"
    links: dict[str, LinkConfig] = {}

    @field_validator("mass_kg")
    @classmethod
    def _mass(cls, v: float) -> float:
        if v <= 0.0:
            raise ValueError(f"mass must be positive, got {v!r}")
        return v

    @field_validator("gravity_m_per_s2")
    @classmethod
    def _gravity(cls, v: float) -> float:
        if v < 0.0:
            raise ValueError(f"gravity must not be negative (it acts along -z), got {v!r}")
        return v

    @model_validator(mode="after")
    def _mounts(self) -> PowertrainConfig:
        if not self.mounts:
            raise ValueError("mounts: at least one bushing is needed")
        check_links(self)
        return self
