"""Modal analysis of the mount system: natural frequencies, mode shapes, kinetic-energy
decoupling and the torque-roll axis, about the static equilibrium.

Coordinates ``q = (u_x, u_y, u_z, θ_x, θ_y, θ_z)``: centre-of-mass translation [m] and small
rotation [rad] along / about the powertrain axes at equilibrium (:mod:`vmast.shaking.model`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.linalg import eig

from vmast.config.powertrain import PowertrainConfig
from vmast.errors import ModelError
from vmast.shaking.model import DEG, MM, LinearModel, build_model, linearise

__all__ = ["modes", "ModalResult", "DIRECTIONS", "modes_from_matrices", "torque_roll_axis"]

DIRECTIONS = ("x", "y", "z", "rx", "ry", "rz")


@dataclass(frozen=True, eq=False)
class ModalResult:
    """Undamped modes of the linearised mount system.

    Attributes
    ----------
    frequencies_hz : (6,) array [Hz]
        Natural frequencies, ascending (square roots of the eigenvalues of M⁻¹K over 2π).
    shapes : (6, 6) array
        Column j is mode j in ``q`` = (x, y, z [m], rx, ry, rz [rad]), mass-normalised.
    energy_percent : (6, 6) array [%]
        Row j: the kinetic-energy distribution of mode j over the six directions
        (``E_jk = φ_k (M φ)_k / φᵀMφ``, sums to 100; the decoupling of that mode is its
        largest entry).
    damping_ratio : (6,) array
        Modal damping ratios ``φᵀCφ / (2 ω)`` (mass-normalised φ; proportional-damping estimate).
    torque_roll_axis : (3,) array
        Unit direction of the torque-roll axis ``I⁻¹ e_y`` (torque about P's y axis), in P.
    tra_angle_deg : (6,) array [deg]
        Angle between the torque-roll axis and each mode's rotation axis.
    tra_closest_mode : int
        Index of the rotation-dominated mode (rotational energy ≥ 50 %) whose rotation axis is
        closest to the torque-roll axis (all modes if none is rotation-dominated).
    equilibrium : dict
        Centre-of-mass position [mm] and rotation [deg] of the static equilibrium used.
    stiffness_asymmetry : float
        ``‖K − Kᵀ‖ / ‖K‖`` of the linearised stiffness (preload and co-rotated bushing frames
        make K slightly non-symmetric).
    """

    frequencies_hz: np.ndarray
    shapes: np.ndarray
    energy_percent: np.ndarray
    damping_ratio: np.ndarray
    torque_roll_axis: np.ndarray
    tra_angle_deg: np.ndarray
    tra_closest_mode: int
    equilibrium: dict
    stiffness_asymmetry: float
    name: str = ""

    def dominant_direction(self, j: int) -> str:
        return DIRECTIONS[int(np.argmax(self.energy_percent[j]))]

    def to_dict(self) -> dict:
        """JSON-able form (frequencies [Hz], shapes with translations in mm and rotations in
        deg, energy distribution [%], torque-roll axis)."""
        modes_ = []
        for j in range(6):
            phi = self.shapes[:, j]
            modes_.append({
                "mode": j + 1,
                "frequency_hz": float(self.frequencies_hz[j]),
                "damping_ratio": float(self.damping_ratio[j]),
                "overdamped": bool(self.damping_ratio[j] >= 1.0),
                "dominant": self.dominant_direction(j),
                "decoupling_percent": float(np.max(self.energy_percent[j])),
                "energy_percent": {d: float(e) for d, e in zip(DIRECTIONS, self.energy_percent[j],
                                                              strict=True)},
                "shape": {"translation_mm": (phi[:3] / MM).tolist(),
                          "rotation_deg": (phi[3:] / DEG).tolist(),
                          "normalisation": "unit modal mass [kg]"},
                "tra_angle_deg": float(self.tra_angle_deg[j]),
            })
        return {
            "powertrain": self.name,
            "frequencies_hz": self.frequencies_hz.tolist(),
            "modes": modes_,
            "torque_roll_axis": {
                "direction": self.torque_roll_axis.tolist(),
                "closest_mode": self.tra_closest_mode + 1,
                "angle_deg": float(self.tra_angle_deg[self.tra_closest_mode]),
            },
            "equilibrium": self.equilibrium,
            "stiffness_asymmetry": self.stiffness_asymmetry,
            "directions": list(DIRECTIONS),
        }


def torque_roll_axis(inertia: np.ndarray, torque_axis=(0.0, 1.0, 0.0)) -> np.ndarray:
    """Unit direction ``I⁻¹ t / ‖I⁻¹ t‖`` of the free body's rotation under a torque along t."""
    a = np.linalg.solve(inertia, np.asarray(torque_axis, float))
    a /= np.linalg.norm(a)
    return a if a[int(np.argmax(np.abs(a)))] > 0 else -a


def modes_from_matrices(M: np.ndarray, K: np.ndarray, C: np.ndarray | None = None):
    """Frequencies [Hz], mass-normalised real shapes (columns) and damping ratios of M⁻¹K."""
    w2, vec = eig(K, M)
    w2 = w2.real
    order = np.argsort(w2)
    w2 = w2[order]
    vec = vec[:, order].real
    if np.any(w2 <= 0.0):
        raise ModelError(
            "the linearised mount system is not stable: eigenvalue(s) "
            f"{', '.join(f'{x:.4g}' for x in w2[w2 <= 0])} of M⁻¹K are not positive")
    for j in range(6):
        phi = vec[:, j]
        phi = phi / math.sqrt(phi @ M @ phi)
        if phi[int(np.argmax(np.abs(phi) * np.sqrt(np.diag(M))))] < 0:
            phi = -phi
        vec[:, j] = phi
    omega = np.sqrt(w2)
    zeta = np.zeros(6) if C is None else np.array(
        [vec[:, j] @ C @ vec[:, j] / (2 * omega[j]) for j in range(6)])
    return omega / (2 * math.pi), vec, zeta


def modes(powertrain: PowertrainConfig, *, linear: LinearModel | None = None) -> ModalResult:
    """Natural frequencies and mode shapes of the mount system about its static equilibrium.

    Parameters
    ----------
    powertrain : PowertrainConfig
    linear : LinearModel, optional
        The linearisation to use (default: :func:`linearise` about the static equilibrium;
        the design studies pass their faster one, :mod:`vmast.studies.fastmodes`).

    Returns
    -------
    ModalResult
        With dynamic mounts (``[mounts.<m>.dynamic|hydro.<axis>]``, no ``linear`` given):
        each mode with the storage stiffness Re K*(ω) of those axes at its own frequency,
        iterated (:func:`vmast.mounts.modal.dynamic_modes`; its ``to_dict`` says so).
    """
    if linear is None and any(b.dynamic or b.hydro for b in powertrain.mounts.values()):
        from vmast.mounts.modal import dynamic_modes

        return dynamic_modes(powertrain)
    model = build_model(powertrain)
    lin = linearise(model) if linear is None else linear
    M, K, C = lin.M, lin.K, lin.C
    freq, shapes, zeta = modes_from_matrices(M, K, C)
    energy = np.empty((6, 6))
    for j in range(6):
        phi = shapes[:, j]
        e = phi * (M @ phi)
        energy[j] = 100.0 * e / e.sum()
    tra = torque_roll_axis(model.inertia)
    ang = np.empty(6)
    for j in range(6):
        rot = shapes[3:, j]
        nr = np.linalg.norm(rot)
        c = abs(float(rot @ tra)) / nr if nr > 0 else 0.0
        ang[j] = math.degrees(math.acos(min(1.0, c)))
    rot_share = energy[:, 3:].sum(axis=1)
    cand = [j for j in range(6) if rot_share[j] >= 50.0] or list(range(6))
    closest = min(cand, key=lambda j: ang[j])
    eq = lin.equilibrium
    from scipy.spatial.transform import Rotation
    ypr = Rotation.from_rotvec(eq.rotvec).as_euler("ZYX") / DEG
    asym = float(np.linalg.norm(K - K.T) / np.linalg.norm(K))
    return ModalResult(
        frequencies_hz=freq, shapes=shapes, energy_percent=energy, damping_ratio=zeta,
        torque_roll_axis=tra, tra_angle_deg=ang, tra_closest_mode=int(closest),
        equilibrium={"cm_mm": (eq.x / MM).tolist(),
                     "roll_deg": float(ypr[2]), "pitch_deg": float(ypr[1]),
                     "yaw_deg": float(ypr[0]), "gravity_m_per_s2": model.gravity},
        stiffness_asymmetry=asym, name=powertrain.name)
