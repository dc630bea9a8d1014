"""Inclined mounts, coupled rates and torque rods against an independent multibody model.

The reference is written from the equations, not from the package: the body's attitude is a
rotation matrix integrated with the angular velocity in G, the rotational state is the
angular momentum about the centre of mass in G (``L̇ = M_G``, no Euler equations in body
axes), each mount's axes are carried in G (``E = R R_PM``), each rod is a point-to-point
spring-damper in G; scipy's adaptive DOP853 at tight tolerances integrates it, scipy's
``fsolve`` finds its own static equilibrium. Shared conventions only: the drive is
interpolated by a not-a-knot cubic spline (method.md), the output channels' definitions.

Also here: the modal frequencies against the eigenvalues of a numerical Jacobian of the
reference's equations of motion, and frame invariance (the whole design rotated by Q).
"""

from __future__ import annotations

import copy

import numpy as np
import pytest
from mount_cases import case_dict, chassis_drive, points
from scipy.integrate import solve_ivp
from scipy.interpolate import CubicSpline
from scipy.optimize import fsolve

from vmast.config import load_powertrain
from vmast.shaking import modes, shake

G = 9.80665
MM = 1e-3
DEG = np.pi / 180


def _skew(a):
    return np.array([[0.0, -a[2], a[1]], [a[2], 0.0, -a[0]], [-a[1], a[0], 0.0]])


def _expm_so3(phi):
    """Rodrigues' formula."""
    th = np.linalg.norm(phi)
    K = _skew(phi)
    if th < 1e-14:
        return np.eye(3) + K
    return np.eye(3) + np.sin(th) / th * K + (1 - np.cos(th)) / th ** 2 * K @ K


def _zyx(yaw, pitch, roll):
    cy, sy, cp, sp, cr, sr = (np.cos(yaw), np.sin(yaw), np.cos(pitch), np.sin(pitch),
                              np.cos(roll), np.sin(roll))
    return (np.array([[cy, -sy, 0], [sy, cy, 0], [0, 0, 1]])
            @ np.array([[cp, 0, sp], [0, 1, 0], [-sp, 0, cp]])
            @ np.array([[1, 0, 0], [0, cr, -sr], [0, sr, cr]]))


class MultiBody:
    """Rigid body on spring-damper mounts (frames E = R R_PM) and rods, all in G, SI."""

    def __init__(self, d: dict, drive=None, *, damping=True):
        self.m = d["mass_kg"]
        i = d["inertia_kg_mm2"]
        self.Ib = np.array([[i["xx"], -i.get("xy", 0), -i.get("xz", 0)],
                            [-i.get("xy", 0), i["yy"], -i.get("yz", 0)],
                            [-i.get("xz", 0), -i.get("yz", 0), i["zz"]]]) * MM * MM
        self.g = np.array([0.0, 0.0, -d.get("gravity_m_per_s2", G)])
        cm = np.array(d["cm_mm"]) * MM
        self.cm0 = cm
        self.mounts = []
        for name, b in d["mounts"].items():
            K = np.array(b["stiffness_matrix_n_per_mm"]) if "stiffness_matrix_n_per_mm" in b \
                else np.diag(b["stiffness_n_per_mm"])
            C = np.array(b["damping_matrix_n_s_per_mm"]) if "damping_matrix_n_s_per_mm" in b \
                else np.diag(b.get("damping_n_s_per_mm", [0.0, 0.0, 0.0]))
            yaw, pitch, roll = np.deg2rad(b.get("axes_deg", [0.0, 0.0, 0.0]))
            self.mounts.append(dict(
                name=name, loc=np.array(b["location_mm"]) * MM,
                r=np.array(b["location_mm"]) * MM - cm, K=K * 1e3,
                C=C * 1e3 * (1.0 if damping else 0.0), Rpm=_zyx(yaw, pitch, roll)))
        self.rods = []
        for name, lk in d.get("links", {}).items():
            pe = np.array(lk["powertrain_mm"]) * MM
            ce = np.array(lk["chassis_mm"]) * MM
            L0 = lk.get("free_length_mm")
            self.rods.append(dict(
                name=name, point=lk["chassis_point"], ce=ce, rho=pe - cm,
                k=lk["stiffness_n_per_mm"] * 1e3,
                c=lk.get("damping_n_s_per_mm", 0.0) * 1e3 * (1.0 if damping else 0.0),
                L0=np.linalg.norm(ce - pe) if L0 is None else L0 * MM))
        self.spline = None
        if drive is not None:
            t = np.arange(drive.n) * drive.dt
            cols = []
            for mt in self.mounts:
                cols += [drive[f"{mt['name']}_{a}"].data for a in "xyz"]
            for rd in self.rods:
                cols += [drive[f"{rd['point']}_{a}"].data for a in "xyz"]
            self.spline = CubicSpline(t, np.column_stack(cols) * MM, axis=0)
            self.dspline = self.spline.derivative()

    def _driven(self, t):
        n = 3 * (len(self.mounts) + len(self.rods))
        if self.spline is None:
            return np.zeros(n), np.zeros(n)
        return self.spline(t), self.dspline(t)

    def loads(self, t, x, R, v, wg, *, static=False):
        """Per mount (F_M, δ_M, F_G, point r in G), per rod (F, L − L0, force in G, ρ in G);
        ``static``: the driven points held still at their positions at t."""
        xd, vd = self._driven(t)
        if static:
            vd = np.zeros_like(vd)
        out_m, out_r = [], []
        for i, mt in enumerate(self.mounts):
            E = R @ mt["Rpm"]
            rg = R @ mt["r"]
            xf = mt["loc"] + xd[3 * i:3 * i + 3]
            vf = vd[3 * i:3 * i + 3]
            dM = E.T @ (xf - x - rg)
            uM = E.T @ (vf - v - np.cross(wg, rg))
            FM = mt["K"] @ dM + mt["C"] @ uM
            out_m.append((FM, dM, E @ FM, rg))
        nm = len(self.mounts)
        for j, rd in enumerate(self.rods):
            k = nm + j
            rg = R @ rd["rho"]
            xc = rd["ce"] + xd[3 * k:3 * k + 3]
            vc = vd[3 * k:3 * k + 3]
            s = xc - x - rg
            L = np.linalg.norm(s)
            n = s / L
            Ld = n @ (vc - v - np.cross(wg, rg))
            f = rd["k"] * (L - rd["L0"]) + rd["c"] * Ld
            out_r.append((f, L - rd["L0"], f * n, rg))
        return out_m, out_r

    def accelerations(self, t, x, R, v, hg):
        Ig = R @ self.Ib @ R.T
        wg = np.linalg.solve(Ig, hg)
        om, orr = self.loads(t, x, R, v, wg)
        Fsum = sum(o[2] for o in om) + sum(o[2] for o in orr)
        Msum = sum(np.cross(o[3], o[2]) for o in om) + sum(np.cross(o[3], o[2]) for o in orr)
        a = Fsum / self.m + self.g
        alpha_g = np.linalg.solve(Ig, Msum - np.cross(wg, Ig @ wg))
        return a, Msum, wg, alpha_g, om, orr

    def deriv(self, t, y):
        x, R, v, hg = y[0:3], y[3:12].reshape(3, 3), y[12:15], y[15:18]
        a, M, wg, _, _, _ = self.accelerations(t, x, R, v, hg)
        return np.concatenate([v, (_skew(wg) @ R).ravel(), a, M])

    def equilibrium(self, t=0.0):
        def res(q):
            x = self.cm0 + q[:3]
            R = _expm_so3(q[3:])
            om, orr = self.loads(t, x, R, np.zeros(3), np.zeros(3), static=True)
            F = sum(o[2] for o in om) + sum(o[2] for o in orr) + self.m * self.g
            M = sum(np.cross(o[3], o[2]) for o in om) + sum(np.cross(o[3], o[2]) for o in orr)
            return np.concatenate([F / 1e3, M / 1e2])
        # (full output: at xtol 1e-13 some models end in round-off, where fsolve reports
        # "not making good progress"; the residual below is the test of the root)
        q = fsolve(res, np.zeros(6), xtol=1e-13, full_output=True)[0]
        assert np.max(np.abs(res(q))) < 1e-9
        return self.cm0 + q[:3], _expm_so3(q[3:])

    def channels(self, t, y):
        """Output channels in the package's names and units at one instant."""
        x, R, v, hg = y[0:3], y[3:12].reshape(3, 3), y[12:15], y[15:18]
        U, _, Vt = np.linalg.svd(R)       # DOP853 keeps R orthogonal to ~1e-12; project it
        R = U @ Vt
        a, _, wg, alg, om, orr = self.accelerations(t, x, R, v, hg)
        ch = {}
        inclined = any(np.any(mt["Rpm"] != np.eye(3)) for mt in self.mounts)
        aP, alP, wP = R.T @ a, R.T @ alg, R.T @ wg
        for mt, (FM, dM, FG, _) in zip(self.mounts, om, strict=True):
            FP = R.T @ FG
            for k, ax in enumerate("xyz"):
                ch[f"F_{mt['name']}_{ax}"] = FM[k]
                ch[f"defl_{mt['name']}_{ax}"] = dM[k] / MM
                if inclined:
                    ch[f"Fg_{mt['name']}_{ax}"] = FP[k]
            r = mt["r"]
            acc = aP + np.cross(alP, r) + np.cross(wP, np.cross(wP, r))
            for k, ax in enumerate("xyz"):
                ch[f"acc_{mt['name']}_{ax}"] = acc[k] / MM
        for rd, (f, dl, _, _) in zip(self.rods, orr, strict=True):
            ch[f"F_{rd['name']}"] = f
            ch[f"L_{rd['name']}"] = dl / MM
        ch["roll"] = np.arctan2(R[2, 1], R[2, 2]) / DEG
        ch["pitch"] = np.arcsin(-R[2, 0]) / DEG
        ch["yaw"] = np.arctan2(R[1, 0], R[0, 0]) / DEG
        for k, ax in enumerate("xyz"):
            ch[f"cm_a_{ax}"] = aP[k] / MM
            ch[f"cm_alpha_{ax}"] = alP[k] / DEG
        return ch


def _nrms(x, ref):
    return float(np.sqrt(np.mean((x - ref) ** 2)) / np.sqrt(np.mean((ref - ref.mean()) ** 2)))


@pytest.mark.parametrize("which", ["a", "b", "c"])
def test_independent_multibody_model_agrees_on_every_channel(which):
    """±2° chassis rotation drive from the static equilibrium: NRMS difference (RMS of the
    difference over the channel's AC RMS) ≤ 1e-4 on every output channel."""
    d = case_dict(which)
    pt = load_powertrain(d)
    drv = chassis_drive(points(d), seconds=1.5, rot_deg=2.0, trans_mm=1.0, seed=11)
    res = shake(drv, pt)
    mb = MultiBody(d, drv)
    x0, R0 = mb.equilibrium()
    y0 = np.concatenate([x0, R0.ravel(), np.zeros(3), np.zeros(3)])
    t = np.arange(drv.n) * drv.dt
    sol = solve_ivp(mb.deriv, (0, t[-1]), y0, method="DOP853", t_eval=t, rtol=1e-10,
                    atol=1e-12)
    assert sol.success
    got: dict[str, list] = {}
    for j, tj in enumerate(t):
        for k, val in mb.channels(tj, sol.y[:, j]).items():
            got.setdefault(k, []).append(val)
    mine = {**{c.name: c.data for c in res.loads.channels},
            **{c.name: c.data for c in res.motion.channels}}
    assert set(got) == set(mine), set(got) ^ set(mine)
    worst = {k: _nrms(mine[k], np.array(v)) for k, v in got.items()}
    bad = {k: v for k, v in worst.items() if not v <= 1e-4}
    assert not bad, bad
    # the drive really turns the chassis by ±2°, the case really has its features
    peak = max(np.abs(drv[c].data).max() for c in drv.names)
    assert peak > 5.0        # mm: 2° over the ~300 mm lever arms
    print(which, "worst NRMS", max(worst.values()), max(worst, key=worst.get))


def _jacobian_frequencies(d):
    """Undamped natural frequencies [Hz] from the eigenvalues of a numerical (central
    difference) Jacobian of the reference's equations of motion at its static equilibrium,
    in the coordinates z = (x, φ, v, h) with R = exp([φ]×) R_eq."""
    mb = MultiBody(d, damping=False)
    x0, R0 = mb.equilibrium()

    def f(z):
        x, phi, v, hg = z[0:3], z[3:6], z[6:9], z[9:12]
        R = _expm_so3(phi) @ R0
        a, M, wg, _, _, _ = mb.accelerations(0.0, x, R, v, hg)
        return np.concatenate([v, wg, a, M])   # φ̇ = ω_G to first order about φ = 0

    z0 = np.concatenate([x0, np.zeros(9)])
    J = np.empty((12, 12))
    scale = np.array([1e-6] * 6 + [1e-6] * 3 + [1e-7] * 3)
    for j in range(12):
        e = np.zeros(12)
        e[j] = scale[j]
        J[:, j] = (f(z0 + e) - f(z0 - e)) / (2 * scale[j])
    lam = np.linalg.eigvals(J)
    w = np.sort(np.abs(lam))[::2]   # ±iω pairs
    return w / (2 * np.pi)


@pytest.mark.parametrize("which", ["a", "b", "c"])
def test_modal_frequencies_equal_the_eigenvalues_of_the_linearisation(which):
    d = case_dict(which)
    got = modes(load_powertrain(d)).frequencies_hz
    ref = _jacobian_frequencies(d)
    np.testing.assert_allclose(got, ref, rtol=1e-6)
    print(which, "modal worst relative difference", np.max(np.abs(got / ref - 1)), got)


def _rotate_design(d: dict, Q: np.ndarray) -> dict:
    """The design rotated by Q: points, centre of mass, inertia and mount axes."""
    from scipy.spatial.transform import Rotation
    r = copy.deepcopy(d)
    r["cm_mm"] = (Q @ np.array(d["cm_mm"])).tolist()
    i = d["inertia_kg_mm2"]
    Ib = np.array([[i["xx"], -i.get("xy", 0), -i.get("xz", 0)],
                   [-i.get("xy", 0), i["yy"], -i.get("yz", 0)],
                   [-i.get("xz", 0), -i.get("yz", 0), i["zz"]]])
    It = Q @ Ib @ Q.T
    r["inertia_kg_mm2"] = {"xx": It[0, 0], "yy": It[1, 1], "zz": It[2, 2], "xy": -It[0, 1],
                           "yz": -It[1, 2], "xz": -It[0, 2]}
    for name, b in d["mounts"].items():
        rb = r["mounts"][name]
        rb["location_mm"] = (Q @ np.array(b["location_mm"])).tolist()
        yaw, pitch, roll = np.deg2rad(b.get("axes_deg", [0.0, 0.0, 0.0]))
        Rn = Q @ _zyx(yaw, pitch, roll)
        rb["axes_deg"] = Rotation.from_matrix(Rn).as_euler("ZYX", degrees=True).tolist()
    for name, lk in d.get("links", {}).items():
        r["links"][name]["chassis_mm"] = (Q @ np.array(lk["chassis_mm"])).tolist()
        r["links"][name]["powertrain_mm"] = (Q @ np.array(lk["powertrain_mm"])).tolist()
    return r


@pytest.mark.parametrize("which", ["a", "b", "c"])
def test_rotating_the_whole_design_leaves_mount_frame_outputs_unchanged(which):
    """Q applied to mount locations, mount axes, the centre of mass, the inertia, the rods and
    the drive (gravity off, since it would not turn with the design): every mount-frame and
    rod output changes by at most 1e-9 of the channel's peak."""
    from scipy.spatial.transform import Rotation
    d = case_dict(which)
    d["gravity_m_per_s2"] = 0.0
    Q = Rotation.from_euler("ZYX", [37.0, -21.0, 58.0], degrees=True).as_matrix()
    dq = _rotate_design(d, Q)
    drv = chassis_drive(points(d), seconds=1.0, seed=13)
    drv_q = chassis_drive(points(d), seconds=1.0, seed=13, Q=Q)
    a = shake(drv, load_powertrain(d), substeps=16)
    b = shake(drv_q, load_powertrain(dq), substeps=16)
    names = [n for n in a.loads.names if n.startswith(("F_", "defl_", "L_"))]
    assert len(names) >= 13
    worst = 0.0
    for n in names:
        x, y = a.loads[n].data, b.loads[n].data
        rel = np.max(np.abs(x - y)) / np.max(np.abs(x))
        worst = max(worst, rel)
        assert rel <= 1e-9, (n, rel)
    # the P-frame forces do turn with Q
    if "Fg_A_x" in a.loads.names:
        Fa = np.column_stack([a.loads[f"Fg_A_{k}"].data for k in "xyz"])
        Fb = np.column_stack([b.loads[f"Fg_A_{k}"].data for k in "xyz"])
        np.testing.assert_allclose(Fb, Fa @ Q.T, atol=1e-9 * np.abs(Fa).max())
    np.testing.assert_allclose(modes(load_powertrain(dq)).frequencies_hz,
                               modes(load_powertrain(d)).frequencies_hz, rtol=1e-9)
    print(which, "worst relative change", worst)
