"""An independent implementation of the method (ZYX Euler angles as the attitude state, plain
numpy, scipy's adaptive DOP853 at tight tolerances) held against ``method="accurate"``.

Written from ``method.md`` without the package's kernels: only the drive interpolation (cubic
spline, not-a-knot) and the bushing curve interpolation (PCHIP, linear extrapolation) are shared
conventions.
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy.integrate import solve_ivp
from scipy.interpolate import CubicSpline, PchipInterpolator
from scipy.spatial.transform import Rotation
from shaking_helpers import EX, random_drive, variant

from vmast.config import load_powertrain
from vmast.io import Channel
from vmast.shaking import shake

G = 9.80665
D2R = np.pi / 180


def _cross(a, b):
    return np.array([a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2],
                     a[0] * b[1] - a[1] * b[0]])


def _rot(e):
    """R = Rz(ψ) Ry(θ) Rx(φ) for e = (φ, θ, ψ)."""
    f, t, p = e
    cf, sf, ct, st, cp, sp = np.cos(f), np.sin(f), np.cos(t), np.sin(t), np.cos(p), np.sin(p)
    rz = np.array([[cp, -sp, 0], [sp, cp, 0], [0, 0, 1]])
    ry = np.array([[ct, 0, st], [0, 1, 0], [-st, 0, ct]])
    rx = np.array([[1, 0, 0], [0, cf, -sf], [0, sf, cf]])
    return rz @ ry @ rx


class Reference:
    def __init__(self, pt, drive, torque_nmm):
        self.m = pt.mass_kg
        self.I = pt.inertia_kg_mm2.tensor_kg_mm2() * 1e-6
        self.Iinv = np.linalg.inv(self.I)
        cm = np.array(pt.cm_mm) * 1e-3
        self.names = list(pt.mounts)
        self.r, self.loc, self.k, self.c, self.kr, self.cr, self.fk = [], [], [], [], [], [], []
        for nm in self.names:
            b = pt.mounts[nm]
            loc = np.array(b.location_mm) * 1e-3
            self.loc.append(loc)
            self.r.append(loc - cm)
            self.c.append(np.array(b.damping_n_s_per_mm) * 1e3)
            self.kr.append(np.array(b.rotational_stiffness_n_mm_per_deg) * 1e-3 / D2R)
            self.cr.append(np.array(b.rotational_damping_n_mm_s_per_deg) * 1e-3 / D2R)
            fk = []
            for i, ax in enumerate("xyz"):
                if ax in b.curve:
                    d = np.array(b.curve[ax].deflection_mm) * 1e-3
                    f = np.array(b.curve[ax].force_n)
                    fk.append(self._curve(d, f))
                else:
                    fk.append(lambda x, k=b.stiffness_n_per_mm[i] * 1e3: k * x)
            self.fk.append(fk)
        t = np.arange(drive.n) * drive.dt
        self.sp = CubicSpline(t, np.column_stack([drive[f"{nm}_{a}"].data for nm in self.names
                                                  for a in "xyz"]) * 1e-3, axis=0)
        self.dsp = self.sp.derivative()
        self.has_rot = any(np.any(k) for k in self.kr + self.cr)
        self.tq = CubicSpline(t, torque_nmm * 1e-3)

    @staticmethod
    def _curve(d, f):
        pp = PchipInterpolator(d, f)
        s0, s1 = pp.derivative()(d[0]), pp.derivative()(d[-1])

        def fk(x):
            if x < d[0]:
                return f[0] + s0 * (x - d[0])
            if x > d[-1]:
                return f[-1] + s1 * (x - d[-1])
            return float(pp(x))
        return fk

    def forces(self, t, y):
        e, x, w, v = y[0:3], y[3:6], y[6:9], y[9:12]
        R = _rot(e)
        Fs, Ds, Ts = [], [], []
        th = Rotation.from_matrix(R).as_rotvec() if self.has_rot else np.zeros(3)
        xfa = self.sp(t)
        vfa = self.dsp(t)
        for i in range(len(self.names)):
            xf = self.loc[i] + xfa[3 * i:3 * i + 3]
            vf = vfa[3 * i:3 * i + 3]
            xe = x + R @ self.r[i]
            ve = v + R @ _cross(w, self.r[i])
            dl = R.T @ (xf - xe)
            dv = R.T @ (vf - ve)
            F = np.array([self.fk[i][a](dl[a]) for a in range(3)]) + self.c[i] * dv
            Fs.append(F)
            Ds.append(dl)
            # the thesis's frame side does not rotate: relative rotation = the body's own
            Ts.append(-self.kr[i] * th - self.cr[i] * w)
        return R, np.array(Fs), np.array(Ds), np.array(Ts)

    def deriv(self, t, y):
        e, w, v = y[0:3], y[6:9], y[9:12]
        R, F, _, T = self.forces(t, y)
        vdot = R @ F.sum(axis=0) / self.m + np.array([0, 0, -G])
        M = sum(_cross(self.r[i], F[i]) for i in range(len(self.names))) + T.sum(axis=0)
        M = M + np.array([0.0, float(self.tq(t)), 0.0])
        wdot = self.Iinv @ (M - _cross(w, self.I @ w))
        f, th = e[0], e[1]
        edot = np.array([w[0] + (w[1] * np.sin(f) + w[2] * np.cos(f)) * np.tan(th),
                         w[1] * np.cos(f) - w[2] * np.sin(f),
                         (w[1] * np.sin(f) + w[2] * np.cos(f)) / np.cos(th)])
        return np.concatenate([edot, v, wdot, vdot])


ROT_DAMPED = {"rotational_stiffness_n_mm_per_deg": [2.0e6, 5.0e6, 1.0e6],
              "rotational_damping_n_mm_s_per_deg": [4.0e3, 8.0e3, 2.0e3]}


@pytest.mark.parametrize("file", ["powertrain.toml",
                                  pytest.param("powertrain-nonlinear.toml",
                                               marks=pytest.mark.slow),
                                  pytest.param("rotational-damped", marks=pytest.mark.slow)])
def test_independent_reference_agrees_with_accurate(file):
    if file == "rotational-damped":   # PF 2.4 basic + rotational stiffness and damping on A, B
        pt = variant(mounts={"A": ROT_DAMPED, "B": ROT_DAMPED})
    else:
        pt = load_powertrain(EX / file)
    drive = random_drive(0.3, rms_mm=2.0, band_hz=40.0, seed=17)
    t = np.arange(drive.n) * drive.dt
    tq = 2e5 * np.sin(2 * np.pi * 9 * t) + 5e4           # N·mm
    res = shake(drive, pt, torque=Channel("T", "N·mm", drive.dt, tq))
    ref = Reference(pt, drive, tq)
    # the same static equilibrium as the start (checked separately); Euler angles from it
    s0 = res.states[0]
    e0 = Rotation.from_quat([*s0[4:7], s0[3]]).as_euler("ZYX")[::-1]
    y0 = np.concatenate([e0, s0[0:3], np.zeros(3), np.zeros(3)])
    # at rest at the static equilibrium: without the drive's initial velocity (damping) and
    # the torque's initial value no net force would act
    _, F0, _, _ = ref.forces(0.0, y0)
    np.testing.assert_allclose(F0[:, 0], [res.loads[f"F_{m}_x"].data[0] for m in ref.names])
    sol = solve_ivp(ref.deriv, (0, t[-1]), y0, method="DOP853", t_eval=t, rtol=1e-9,
                    atol=1e-11)
    assert sol.success
    got = {}
    for j, tj in enumerate(t):
        y = sol.y[:, j]
        R, F, D, _ = ref.forces(tj, y)
        dy = ref.deriv(tj, y)
        a = R.T @ dy[9:12]
        al = dy[6:9]
        w = y[6:9]
        row = {}
        for i, nm in enumerate(ref.names):
            for k, ax in enumerate("xyz"):
                row[f"F_{nm}_{ax}"] = F[i, k]
                row[f"defl_{nm}_{ax}"] = D[i, k] * 1e3
            acc = a + np.cross(al, ref.r[i]) + np.cross(w, np.cross(w, ref.r[i]))
            for k, ax in enumerate("xyz"):
                row[f"acc_{nm}_{ax}"] = acc[k] * 1e3
        for k, nme in enumerate(("roll", "pitch", "yaw")):
            row[nme] = y[k] / D2R
        for k, ax in enumerate("xyz"):
            row[f"cm_a_{ax}"] = a[k] * 1e3
            row[f"cm_alpha_{ax}"] = al[k] / D2R
        for key, val in row.items():
            got.setdefault(key, []).append(val)
    worst = {}
    for key, vals in got.items():
        cs = res.loads if key in res.loads else res.motion
        x = cs[key].data
        ac = np.sqrt(np.mean((x - x.mean()) ** 2))
        worst[key] = np.sqrt(np.mean((np.array(vals) - x) ** 2)) / ac
    bad = {k: v for k, v in worst.items() if not v < 1e-4}   # target 0.1 %: ten times tighter
    assert not bad, bad
