"""Modal objectives and constraints of a design (stage 1), from its :class:`ModalResult`."""

from __future__ import annotations

import math

import numpy as np

from vmast.shaking.modal import DIRECTIONS, ModalResult
from vmast.studies.spec import DIRECTION_ALIASES, ConstraintSpec, ObjectiveSpec

__all__ = ["energy_in", "modal_objective", "constraint_violation", "modal_summary"]


def energy_in(res: ModalResult, inertia_si: np.ndarray, direction: str) -> np.ndarray:
    """Kinetic energy [%] of each of the six modes in ``direction`` (study name or x…rz).

    For ``tra`` the rotational coordinates are taken about an orthonormal set whose first axis
    is the torque-roll axis a: the share of mode φ = (u, θ) is ``(a·θ)(a·Iθ) / φᵀMφ``
    (φᵀMφ = 1, the shapes being mass-normalised), the
    same kinetic-energy fraction as the x…rz entries (independent of the other two axes).
    """
    d = DIRECTION_ALIASES[direction]
    if d != "tra":
        return res.energy_percent[:, DIRECTIONS.index(d)].copy()
    a = res.torque_roll_axis
    out = np.empty(6)
    for j in range(6):
        phi = res.shapes[:, j]
        th = phi[3:]
        # shapes are mass-normalised: φᵀMφ = 1
        out[j] = 100.0 * float(a @ th) * float(a @ inertia_si @ th)
    return out


def _mode_for(res: ModalResult, e: np.ndarray, mode: int | None) -> int:
    return (mode - 1) if mode is not None else int(np.argmax(e))


def modal_objective(obj: ObjectiveSpec, res: ModalResult, inertia_si: np.ndarray) -> float:
    """The (minimised) value of a modal objective."""
    if obj.kind == "frequency":
        assert obj.mode is not None and obj.target_hz is not None
        return abs(float(res.frequencies_hz[obj.mode - 1]) - obj.target_hz)
    if obj.kind == "decoupling":
        assert obj.direction is not None
        e = energy_in(res, inertia_si, obj.direction)
        return 100.0 - float(e[_mode_for(res, e, obj.mode)])
    if obj.kind == "tra_angle":
        j = res.tra_closest_mode if obj.mode is None else obj.mode - 1
        return float(res.tra_angle_deg[j])
    raise ValueError(f"objective kind {obj.kind!r} is not modal")


def constraint_violation(con: ConstraintSpec, res: ModalResult,
                         inertia_si: np.ndarray) -> float:
    """How far the design is outside the constraint (0: satisfied); Hz or %."""
    if con.kind == "frequency_band":
        v = 0.0
        for m in (con.modes or range(1, 7)):
            f = float(res.frequencies_hz[m - 1])
            if con.min_hz is not None and f < con.min_hz:
                v += con.min_hz - f
            if con.max_hz is not None and f > con.max_hz:
                v += f - con.max_hz
        return v
    assert con.direction is not None and con.min_percent is not None
    e = energy_in(res, inertia_si, con.direction)
    return max(0.0, con.min_percent - float(e[_mode_for(res, e, con.mode)]))


def modal_summary(res: ModalResult) -> dict:
    """Frequencies, dominant directions and decoupling of the six modes (for the table)."""
    return {
        "frequencies_hz": [float(f) for f in res.frequencies_hz],
        "dominant": [res.dominant_direction(j) for j in range(6)],
        "decoupling_percent": [float(np.max(res.energy_percent[j])) for j in range(6)],
        "tra_angle_deg": float(res.tra_angle_deg[res.tra_closest_mode]),
        "tra_closest_mode": res.tra_closest_mode + 1,
    }


def finite_or_none(x: float | None) -> float | None:
    return None if x is None or not math.isfinite(x) else float(x)
