"""Dynamic mount models of one bushing axis: ``[mounts.<m>.dynamic.<axis>]`` and
``[mounts.<m>.hydro.<axis>]`` (``docs/mounts.md``).

Units at this boundary: N/mm, N·s/mm, N, kg, mm. The axis is an axis of the mount frame
(the powertrain frame for a mount without ``axes_deg``).
"""

from __future__ import annotations

from typing import Literal

from pydantic import field_validator

from vmast.config._base import Finite, StrictModel

__all__ = ["MaxwellBranchConfig", "SlipElementConfig", "DynamicAxisConfig", "HydroAxisConfig",
           "StaticAxisConfig", "MountFragmentConfig", "MountFileConfig"]


def _positive(v: float) -> float:
    if not v > 0.0:
        raise ValueError(f"must be positive, got {v!r}")
    return v


def _non_negative(v: float) -> float:
    if v < 0.0:
        raise ValueError(f"must not be negative, got {v!r}")
    return v


class MaxwellBranchConfig(StrictModel):
    """A spring ``stiffness_n_per_mm`` [N/mm] in series with a dashpot ``damping_n_s_per_mm``
    [N·s/mm]; relaxation time ``τ = c/k`` [s]."""

    stiffness_n_per_mm: Finite
    damping_n_s_per_mm: Finite

    _pos = field_validator("stiffness_n_per_mm", "damping_n_s_per_mm")(_positive)


class SlipElementConfig(StrictModel):
    """A spring ``stiffness_n_per_mm`` [N/mm] in series with a Coulomb slider of
    ``max_force_n`` [N] (a Jenkins element)."""

    stiffness_n_per_mm: Finite
    max_force_n: Finite

    _pos = field_validator("stiffness_n_per_mm", "max_force_n")(_positive)


class DynamicAxisConfig(StrictModel):
    """Rubber dynamics of one axis: Maxwell branches and slip elements in parallel with the
    static spring and the viscous dashpot."""

    maxwell: list[MaxwellBranchConfig] = []
    slip: list[SlipElementConfig] = []


class HydroAxisConfig(StrictModel):
    """The lumped fluid branch of a hydromount axis: ``F_h = k_h (x − y)``,
    ``m_h ÿ + c_h ẏ = k_h (x − y)``; with a decoupler gap only the part of ``x − y`` beyond
    ±gap is transmitted (smoothed, see :mod:`vmast.mounts.elements`)."""

    stiffness_n_per_mm: Finite
    mass_kg: Finite
    damping_n_s_per_mm: Finite
    decoupler_gap_mm: Finite = 0.0

    _pos = field_validator("stiffness_n_per_mm", "mass_kg")(_positive)
    _nn = field_validator("damping_n_s_per_mm", "decoupler_gap_mm")(_non_negative)


class StaticAxisConfig(StrictModel):
    """The static rate and viscous damping of one axis in a mount fragment file."""

    stiffness_n_per_mm: Finite = 0.0
    damping_n_s_per_mm: Finite = 0.0

    _nn = field_validator("stiffness_n_per_mm", "damping_n_s_per_mm")(_non_negative)


class MountFragmentConfig(StrictModel):
    """One mount of a mount file (what ``vmast mount fit`` writes): the dynamic and hydro
    tables per axis, and the static rate / damping either per axis (``static.<axis>``) or as
    a powertrain file's vectors."""

    location_mm: tuple[Finite, Finite, Finite] | None = None
    stiffness_n_per_mm: tuple[Finite, Finite, Finite] = (0.0, 0.0, 0.0)
    damping_n_s_per_mm: tuple[Finite, Finite, Finite] = (0.0, 0.0, 0.0)
    static: dict[Literal["x", "y", "z"], StaticAxisConfig] = {}
    dynamic: dict[Literal["x", "y", "z"], DynamicAxisConfig] = {}
    hydro: dict[Literal["x", "y", "z"], HydroAxisConfig] = {}


class MountFileConfig(StrictModel):
    """A mount file: ``[mounts.<m>…]`` tables without the rest of a powertrain."""

    name: str = ""
    mounts: dict[str, MountFragmentConfig]
