"""An independent modal solver written from the equations of a rigid body on linear bushings
(not from vmast.shaking): static equilibrium under gravity by scipy.optimize.fsolve on the
force and moment balance, analytic stiffness matrix about it (including the preload terms),
eigenvalues of M⁻¹K by numpy.

Bushing i: powertrain-side point r_i from the CM (body frame P), frame-side point x_f,i fixed
in G; deflection in P δ_i = Rᵀ(x_f,i − x) − r_i; force on the body (in P) F_i = k_i δ_i.
Equilibrium: R Σ F_i − m g e_z = 0, Σ r_i × F_i = 0. About it, with q = (u, θ), u the CM
displacement in P-at-equilibrium axes and θ a small body rotation: δ_i ≈ δ0_i − u + [g_i]× θ
with g_i = r_i + δ0_i; generalised force Q = (Σ F_i + θ × Σ F0_i, Σ r_i × F_i), K = −∂Q/∂q.
"""

from __future__ import annotations

import numpy as np
from scipy.optimize import fsolve
from scipy.spatial.transform import Rotation


def skew(a):
    return np.array([[0, -a[2], a[1]], [a[2], 0, -a[0]], [-a[1], a[0], 0]], float)


def independent_frequencies(pt: dict) -> np.ndarray:
    """Six natural frequencies [Hz] of a powertrain dict (linear bushings, translational
    stiffness only), ascending."""
    m = float(pt["mass_kg"])
    cm = np.array(pt["cm_mm"], float) * 1e-3
    it = pt["inertia_kg_mm2"]
    inertia = np.array([[it["xx"], -it.get("xy", 0.0), -it.get("xz", 0.0)],
                        [-it.get("xy", 0.0), it["yy"], -it.get("yz", 0.0)],
                        [-it.get("xz", 0.0), -it.get("yz", 0.0), it["zz"]]]) * 1e-6
    g = float(pt.get("gravity_m_per_s2", 9.80665))
    xf = np.array([b["location_mm"] for b in pt["mounts"].values()], float) * 1e-3
    k = np.array([b["stiffness_n_per_mm"] for b in pt["mounts"].values()], float) * 1e3
    r = xf - cm

    def forces(x, rv):
        R = Rotation.from_rotvec(rv).as_matrix()
        d = (R.T @ (xf - x).T).T - r
        return R, d, k * d

    def balance(z):
        R, _, F = forces(z[:3], z[3:])
        f = R @ F.sum(axis=0) - np.array([0.0, 0.0, m * g])
        mo = np.cross(r, F).sum(axis=0)
        return np.concatenate([f, mo])

    z = fsolve(balance, np.concatenate([cm, np.zeros(3)]), xtol=1e-12)
    _, d0, F0 = forces(z[:3], z[3:])
    K = np.zeros((6, 6))
    for i in range(len(r)):
        kd = np.diag(k[i])
        gi = r[i] + d0[i]
        # dF/du = -k, dF/dθ = k [g]×
        dF = np.hstack([-kd, kd @ skew(gi)])
        K[:3] -= dF
        K[3:] -= skew(r[i]) @ dF
    K[:3, 3:] -= -skew(F0.sum(axis=0))  # θ × ΣF0 = −[ΣF0]× θ
    M = np.zeros((6, 6))
    M[:3, :3] = m * np.eye(3)
    M[3:, 3:] = inertia
    w2 = np.sort(np.linalg.eigvals(np.linalg.solve(M, K)).real)
    return np.sqrt(w2) / (2 * np.pi)
