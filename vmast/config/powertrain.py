"""The powertrain file: mass, inertia, centre of mass and bushings.

Accepted verbatim in the form shown in ``examples/pf24/powertrain.toml``. Units at this
boundary: kg, kg·mm², mm, N/mm, N·s/mm. Products of inertia are integrals
(``xy = ∫ x y dm``); the tensor is ``[[xx, -xy, -xz], [-xy, yy, -yz], [-xz, -yz, zz]]``.
"""

from __future__ import annotations

import numpy as np
from pydantic import field_validator, model_validator

from vmast.config._base import Finite, StrictModel, Vec3

__all__ = ["PowertrainConfig", "InertiaConfig", "BushingConfig"]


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


class BushingConfig(StrictModel):
    location_mm: Vec3
    stiffness_n_per_mm: Vec3
    damping_n_s_per_mm: Vec3 = (0.0, 0.0, 0.0)

    @field_validator("stiffness_n_per_mm", "damping_n_s_per_mm")
    @classmethod
    def _non_negative(cls, v: tuple[float, float, float]) -> tuple[float, float, float]:
        for x in v:
            if x < 0.0:
                raise ValueError(f"must not be negative, got {x!r}")
        return v


class PowertrainConfig(StrictModel):
    name: str = ""
    mass_kg: Finite
    cm_mm: Vec3
    inertia_kg_mm2: InertiaConfig
    mounts: dict[str, BushingConfig]

    @field_validator("mass_kg")
    @classmethod
    def _mass(cls, v: float) -> float:
        if v <= 0.0:
            raise ValueError(f"mass must be positive, got {v!r}")
        return v

    @model_validator(mode="after")
    def _mounts(self) -> PowertrainConfig:
        if not self.mounts:
            raise ValueError("mounts: at least one bushing is needed")
        return self
