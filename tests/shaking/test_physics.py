"""Verification of the shaking model against analytic solutions (no other program needed)."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.linalg import eig
from scipy.spatial.transform import Rotation
from shaking_helpers import NAMES, analytic_matrices, random_drive, variant, zero_drive

from vmast.errors import ModelError
from vmast.io import Channel, ChannelSet
from vmast.shaking import build_model, modes, shake, simulate
from vmast.shaking.model import state_from_pose, static_equilibrium

G = 9.80665


def _rotvecs(states):
    q = states[:, 3:7]
    return Rotation.from_quat(np.column_stack([q[:, 1:], q[:, :1]])).as_rotvec()


def test_final_sag_equals_linear_static_solution(pf24):
    """Chassis still, undeflected start: the powertrain sags and settles at K⁻¹ (m g)."""
    res = shake(zero_drive(2.0), pf24, init="undeflected")
    M, K, *_ = analytic_matrices(pf24)
    q_lin = np.linalg.solve(K, np.array([0, 0, -pf24.mass_kg * G, 0, 0, 0]))
    x_end = res.states[-1, :3] - np.array(pf24.cm_mm) * 1e-3
    th_end = _rotvecs(res.states[-1:])[0]
    # the linear solution neglects the preload's geometric stiffness (second order)
    np.testing.assert_allclose(x_end, q_lin[:3], atol=2e-3 * np.abs(q_lin[:3]).max())
    np.testing.assert_allclose(th_end, q_lin[3:], atol=2e-3 * np.abs(q_lin[3:]).max())
    # and exactly (to the integration tolerance) at the nonlinear static equilibrium
    eq = static_equilibrium(build_model(pf24))
    np.testing.assert_allclose(res.states[-1, :3], eq.x, atol=1e-9)
    np.testing.assert_allclose(th_end, eq.rotvec, atol=1e-9)
    # the start-up transient is there (the thesis's initial state)
    assert abs(res.motion["cm_a_z"].data[0] + G * 1e3) < 1e-6 * G * 1e3
    # the static summary reports the same equilibrium
    np.testing.assert_allclose(res.summary["static_equilibrium"]["cm_mm"], eq.x * 1e3)


def test_static_init_stays_at_rest(pf24):
    res = shake(zero_drive(1.0), pf24, init="static")
    for k in ("cm_a_x", "cm_a_y", "cm_a_z", "cm_alpha_x", "acc_A_z", "acc_C_x"):
        assert np.max(np.abs(res.motion[k].data)) < 1e-6, k
    # the bushings carry the weight: ΣF_z (in P, nearly G) = m g
    fz = sum(res.loads[f"F_{m}_z"].data[-1] for m in "ABC")
    assert fz == pytest.approx(pf24.mass_kg * G, rel=1e-4)


@pytest.mark.parametrize("mode", range(6))
def test_free_decay_at_eigenfrequencies_of_MinvK(mode):
    """Undamped, no gravity: a start along mode j oscillates as φ_j cos(ω_j t)."""
    pt = variant(gravity_m_per_s2=0.0, all_mounts={"damping_n_s_per_mm": [0.0, 0.0, 0.0]})
    M, K, *_ = analytic_matrices(pt)
    w2, phi = eig(K, M)
    order = np.argsort(w2.real)
    w = np.sqrt(w2.real[order])
    phi = phi[:, order].real
    model = build_model(pt)
    eps = 2e-5 / np.abs(phi[:, mode]).max()          # 20 µm or 20 µrad at most
    q0 = eps * phi[:, mode]
    y0 = state_from_pose(model, model.cm0 + q0[:3], q0[3:])
    fs, n = 512.0, 512
    frame = np.repeat(model.frame0[None], n, axis=0)
    sim = simulate(model, frame, y0, 1 / fs, method="accurate")
    t = np.arange(n) / fs
    q = np.column_stack([sim.states[:, :3] - model.cm0, _rotvecs(sim.states)])
    expect = np.outer(np.cos(w[mode] * t), q0)
    # after 1 s (20–50 cycles) the phase still matches: a 1e-4 frequency error would show
    assert np.max(np.abs(q - expect)) < 2e-3 * np.abs(q0).max()


def test_modes_match_eigenvalues_of_MinvK():
    pt = variant(gravity_m_per_s2=0.0)
    M, K, C, *_ = analytic_matrices(pt)
    w2 = np.sort(eig(K, M)[0].real)
    res = modes(pt)
    np.testing.assert_allclose(res.frequencies_hz, np.sqrt(w2) / (2 * np.pi), rtol=1e-7)
    np.testing.assert_allclose(res.energy_percent.sum(axis=1), 100.0)
    # mass-normalised shapes, M-orthogonal
    np.testing.assert_allclose(res.shapes.T @ M @ res.shapes, np.eye(6), atol=1e-7)
    tra = np.linalg.solve(M[3:, 3:], [0, 1, 0])
    np.testing.assert_allclose(res.torque_roll_axis, tra / np.linalg.norm(tra))
    # with gravity the preload shifts the frequencies only slightly
    g = modes(variant())
    np.testing.assert_allclose(g.frequencies_hz, res.frequencies_hz, rtol=5e-3)


def test_newton_and_euler_laws_at_every_sample():
    """m R a = R ΣF + m g and I α = Σ r×F + ΣT + M_H e_y − ω×Iω from the output channels,
    and the outputs consistent with the integrated motion."""
    pt = variant(mounts={"A": {"rotational_stiffness_n_mm_per_deg": [2e6, 5e6, 1e6],
                               "rotational_damping_n_mm_s_per_deg": [2e3, 2e3, 2e3]}})
    drive = random_drive(3.0, rms_mm=1.0, band_hz=20.0, seed=3)
    n, dt = drive.n, drive.dt
    t = np.arange(n) * dt
    torque = Channel("T_y", "N·mm", dt, 3e5 * np.sin(2 * np.pi * 7 * t) + 1e5)
    res = shake(drive, pt, torque=torque)
    L, Mo = res.loads, res.motion
    eul = np.column_stack([Mo[k].data for k in ("yaw", "pitch", "roll")])
    R = Rotation.from_euler("ZYX", eul, degrees=True).as_matrix()
    F = np.stack([np.column_stack([L[f"F_{m}_{a}"].data for a in "xyz"]) for m in "ABC"], 1)
    Fsum = F.sum(axis=1)
    a_p = np.column_stack([Mo[f"cm_a_{a}"].data for a in "xyz"]) * 1e-3
    m = pt.mass_kg
    lhs = m * np.einsum("nij,nj->ni", R, a_p)
    rhs = np.einsum("nij,nj->ni", R, Fsum) + np.array([0, 0, -m * G])
    scale = np.abs(rhs).max()
    assert np.max(np.abs(lhs - rhs)) < 1e-9 * scale
    # Euler
    cm = np.array(pt.cm_mm) * 1e-3
    r = np.array([pt.mounts[k].location_mm for k in "ABC"]) * 1e-3 - cm
    mom = np.cross(r[None], F).sum(axis=1)
    mom += np.column_stack([sum(L[f"M_{k}_{a}"].data for k in "ABC") for a in "xyz"]) * 1e-3
    mom[:, 1] += torque.data * 1e-3
    I = pt.inertia_kg_mm2.tensor_kg_mm2() * 1e-6
    w = res.states[:, 10:13]
    alpha = np.column_stack([Mo[f"cm_alpha_{a}"].data for a in "xyz"]) * np.pi / 180
    resid = alpha @ I.T - (mom - np.cross(w, w @ I.T))
    assert np.max(np.abs(resid)) < 1e-9 * np.abs(mom).max()
    # the outputs agree with the integrated motion: d v / dt = R a (central differences)
    v = res.states[:, 7:10]
    dv = (v[2:] - v[:-2]) / (2 * dt)
    a_g = np.einsum("nij,nj->ni", R, a_p)[1:-1]
    err = np.sqrt(np.mean((dv - a_g) ** 2, axis=0)) / np.sqrt(np.mean(a_g ** 2, axis=0))
    assert np.all(err < 2e-2), err
    # mount-point accelerations: rigid-body kinematics of the CM motion
    ax = np.column_stack([Mo[f"acc_B_{a}"].data for a in "xyz"]) * 1e-3
    expect = a_p + np.cross(alpha, r[1]) + np.cross(w, np.cross(w, r[1]))
    np.testing.assert_allclose(ax, expect, atol=1e-9 * np.abs(expect).max())
    # deflection definition δ = Rᵀ(x_f − x − R r)
    xf = np.array(pt.mounts["C"].location_mm) * 1e-3 + np.column_stack(
        [drive[f"C_{a}"].data for a in "xyz"]) * 1e-3
    x = res.states[:, :3]
    dC = np.einsum("nji,nj->ni", R, xf - x) - r[2]
    np.testing.assert_allclose(np.column_stack([L[f"defl_C_{a}"].data for a in "xyz"]),
                               dC * 1e3, atol=1e-9)


def test_transmissibility_of_3hz_vertical_sinusoid(pf24):
    fs, f, amp = 512.0, 3.0, 0.2e-3
    n = int(5 * fs)
    t = np.arange(n) / fs
    z = amp * np.sin(2 * np.pi * f * t)
    data = np.zeros((n, 9))
    for i in range(3):
        data[:, 3 * i + 2] = z * 1e3
    drive = ChannelSet.from_array(data, NAMES, "mm", 1 / fs, name="sine3")
    res = shake(drive, pf24)
    M, K, C, BK, BC = analytic_matrices(pf24)
    w = 2 * np.pi * f
    u = np.zeros(9, complex)
    u[[2, 5, 8]] = 1.0
    H = np.linalg.solve(-w * w * M + 1j * w * C + K, (BK + 1j * w * BC) @ u)  # per metre
    eq = static_equilibrium(build_model(pf24))
    q = np.column_stack([res.states[:, :3] - eq.x,
                         (Rotation.from_quat(np.column_stack([res.states[:, 4:7],
                                                              res.states[:, 3]]))
                          * Rotation.from_rotvec(eq.rotvec).inv()).as_rotvec()])
    sel = t >= 3.0   # transients (ζ ≥ 0.45, ≥ 19 Hz) long gone
    A = np.column_stack([np.sin(w * t[sel]), np.cos(w * t[sel])])
    coef, *_ = np.linalg.lstsq(A, q[sel], rcond=None)
    got = (coef[0] + 1j * coef[1]) / amp   # complex amplitude relative to sin
    expect = H * 1.0
    # vertical transmissibility ~1 at 3 Hz; every coordinate's complex response matches
    assert abs(got[2] - expect[2]) < 2e-3 * abs(expect[2])
    scale = np.abs(expect).max()
    assert np.max(np.abs(got - expect)) < 5e-3 * scale
    # vertical bushing force transmissibility: F_z amplitude = |Σ k (z_f − z_e)| ...
    fz = sum(res.loads[f"F_{m}_z"].data for m in "ABC")
    cz, *_ = np.linalg.lstsq(A, fz[sel] - fz[sel].mean(), rcond=None)
    # ... equals m ω² × CM vertical amplitude (Newton, in the linear limit)
    assert np.hypot(*cz) == pytest.approx(pf24.mass_kg * w * w * abs(got[2]) * amp, rel=5e-3)


def _energy(res, pt):
    s = res.states
    m = pt.mass_kg
    I = pt.inertia_kg_mm2.tensor_kg_mm2() * 1e-6
    kin = 0.5 * m * np.sum(s[:, 7:10] ** 2, axis=1) + 0.5 * np.einsum(
        "ni,ij,nj->n", s[:, 10:13], I, s[:, 10:13])
    defl = np.column_stack([res.loads[f"defl_{k}_{a}"].data for k in "ABC" for a in "xyz"])
    pot = 0.5 * 2e6 * np.sum((defl * 1e-3) ** 2, axis=1) + m * G * s[:, 2]
    return kin + pot, kin.max()


def test_energy_conserved_without_damping():
    """Isotropic bushings (δ × Kδ = 0), no damping, no drive: the method's model is
    conservative. RK4's numerical dissipation is ~1e-7 of the oscillation energy per second.
    Heun at the sample step amplifies every undamped mode (|1 + iωh − (ωh)²/2| > 1) and its
    growth is caught as divergence, not written out as NaN."""
    pt = variant(all_mounts={"damping_n_s_per_mm": [0.0, 0.0, 0.0]})
    E, swing = _energy(shake(zero_drive(2.0), pt, init="undeflected"), pt)
    assert swing > 0.1  # it does oscillate (J)
    assert np.max(np.abs(E - E[0])) < 1e-6 * swing
    with pytest.raises(ModelError, match="diverged"):
        shake(zero_drive(2.0), pt, init="undeflected", method="heun")


def test_linear_table_equals_linear_bushing():
    """A force–deflection table on a straight line reproduces the linear bushing (PCHIP is
    exact on linear data; extrapolation is linear)."""
    d = [-1.0, -0.5, 0.0, 0.5, 1.0]      # deliberately narrower than the motion
    curve = {"deflection_mm": d, "force_n": [2000.0 * x for x in d]}
    pt_tab = variant(all_mounts={"curve": {"x": curve, "y": curve, "z": curve}})
    drive = random_drive(1.0, rms_mm=1.5, seed=5)
    a = shake(drive, variant(), method="heun")
    b = shake(drive, pt_tab, method="heun")
    assert np.abs(a.loads["defl_A_z"].data).max() > 1.0   # beyond the table
    for k in a.loads.names:
        np.testing.assert_allclose(b.loads[k].data, a.loads[k].data, rtol=0,
                                   atol=1e-9 * np.abs(a.loads[k].data).max() + 1e-12)


def test_nonlinear_curve_forces_follow_the_table():
    from scipy.interpolate import PchipInterpolator

    d = [-8.0, -4.0, -2.0, 0.0, 2.0, 4.0, 8.0]
    f = [-36480.0, -10560.0, -4320.0, 0.0, 4320.0, 10560.0, 36480.0]
    pt = variant(all_mounts={"damping_n_s_per_mm": [0.0, 0.0, 0.0],
                             "curve": {"z": {"deflection_mm": d, "force_n": f}}})
    res = shake(random_drive(1.0, rms_mm=3.0, seed=2), pt)
    pp = PchipInterpolator(d, f)
    dpp = pp.derivative()

    def expect(x):  # PCHIP inside, linear extrapolation with the end slopes outside
        y = pp(np.clip(x, d[0], d[-1]))
        y = np.where(x < d[0], f[0] + dpp(d[0]) * (x - d[0]), y)
        return np.where(x > d[-1], f[-1] + dpp(d[-1]) * (x - d[-1]), y)

    dz_all = np.concatenate([res.loads[f"defl_{m}_z"].data for m in "ABC"])
    assert np.abs(dz_all).max() > 8.0     # the extrapolation is exercised too
    for m in "ABC":
        dz = res.loads[f"defl_{m}_z"].data
        np.testing.assert_allclose(res.loads[f"F_{m}_z"].data, expect(dz), rtol=1e-9,
                                   atol=1e-6)
        # linear axes: k δ
        np.testing.assert_allclose(res.loads[f"F_{m}_x"].data,
                                   2000.0 * res.loads[f"defl_{m}_x"].data, rtol=1e-12)


def test_rotational_stiffness_static_torque():
    """Constant half-shaft torque, no gravity: (K + K_rot) θ = M_H e_y at equilibrium."""
    pt = variant(gravity_m_per_s2=0.0,
                 mounts={m: {"rotational_stiffness_n_mm_per_deg": [2e6, 5e6, 1e6]}
                         for m in "AB"})
    M, K, *_ = analytic_matrices(pt)
    mh = 200.0  # N·m
    q_lin = np.linalg.solve(K, [0, 0, 0, 0, mh, 0])
    eq = static_equilibrium(build_model(pt), torque=mh)
    np.testing.assert_allclose(eq.x - np.array(pt.cm_mm) * 1e-3, q_lin[:3],
                               atol=5e-3 * np.abs(q_lin[:3]).max())
    np.testing.assert_allclose(eq.rotvec, q_lin[3:], atol=5e-3 * np.abs(q_lin[3:]).max())
    # and shake(init="static") with that torque stays put; the bushing torques balance
    drive = zero_drive(0.5)
    tq = Channel("T", "N·m", drive.dt, np.full(drive.n, mh))
    res = shake(drive, pt, torque=tq)
    assert np.max(np.abs(res.motion["cm_alpha_y"].data)) < 1e-6
    my = sum(res.loads[f"M_{m}_y"].data[-1] for m in "ABC") * 1e-3
    assert my < 0 and abs(my) < mh


@pytest.mark.parametrize("offset_mm", [(5.0, 0.0, 0.0), (-3.0, 7.0, 2.5)])
def test_rigid_drive_offset_moves_the_powertrain_not_the_loads(pf24, offset_mm):
    """Invariance: a constant translation of every frame-side point translates the static
    equilibrium and the motion with it and leaves loads, angles and accelerations unchanged."""
    drive = random_drive(0.5, rms_mm=1.0, seed=9)
    off = np.tile(offset_mm, 3)
    shifted = ChannelSet.from_array(drive.to_array() + off, NAMES, "mm", drive.dt)
    a, b = shake(drive, pf24), shake(shifted, pf24)
    for cs_a, cs_b in ((a.loads, b.loads), (a.motion, b.motion)):
        for k in cs_a.names:
            x = cs_a[k].data
            np.testing.assert_allclose(cs_b[k].data, x, rtol=0,
                                       atol=1e-7 * np.abs(x).max() + 1e-12, err_msg=k)
    np.testing.assert_allclose(b.states[:, :3] - a.states[:, :3],
                               np.broadcast_to(np.array(offset_mm) * 1e-3, (drive.n, 3)),
                               atol=1e-12)


def _rigid_rotation_drive(pt, rotvec_t, fs):
    """Drive channels [mm] of frame-side points moving with a chassis rotating by rotvec_t
    (n, 3) [rad] about the origin of G."""
    loc = np.array([pt.mounts[m].location_mm for m in "ABC"]) * 1e-3
    R = Rotation.from_rotvec(rotvec_t)
    disp = np.stack([R.apply(loc[i]) - loc[i] for i in range(3)], axis=1)  # (n, 3, 3)
    return ChannelSet.from_array(disp.reshape(len(rotvec_t), 9) * 1e3, NAMES, "mm", 1 / fs)


def test_chassis_rotation_is_recovered_from_the_drive(pf24):
    from vmast.shaking.simulate import chassis_rotation

    model = build_model(pf24)
    t = np.arange(200) / 512
    rv = np.column_stack([0.01 * np.sin(3 * t), -0.02 * t, 0.005 * np.cos(7 * t)])
    drive = _rigid_rotation_drive(pf24, rv, 512.0)
    frame = model.frame0[None] + drive.to_array().reshape(-1, 3, 3) * 1e-3
    np.testing.assert_allclose(chassis_rotation(model, frame), rv, atol=1e-12)


@pytest.mark.parametrize("m", [3, 4, 6])
def test_best_rotation_equals_the_svd_kabsch_solution(m):
    """The vectorised quaternion (QCP) fit gives the SVD's least-squares rotation on deformed,
    noisy point sets, large rotations included (up to 170°), coplanar and spatial sets."""
    from vmast.shaking.simulate import _best_rotation

    rng = np.random.default_rng(m)
    p = rng.normal(0.0, 0.3, (m, 3))
    if m == 3:
        p[:, 2] = 0.0                      # three points are always coplanar
    p0 = p - p.mean(axis=0)
    n = 2000
    rv = rng.normal(0.0, 1.0, (n, 3))
    rv *= (rng.uniform(0.0, np.radians(170.0), n) / np.linalg.norm(rv, axis=1))[:, None]
    q = Rotation.from_rotvec(rv).as_matrix() @ p0.T               # (n, 3, m)
    q = np.transpose(q, (0, 2, 1)) + rng.normal(0.0, 0.02, (n, m, 3))
    q -= q.mean(axis=1, keepdims=True)
    H = np.einsum("ia,nib->nab", p0, q)
    U, _, Vt = np.linalg.svd(H)
    d = np.sign(np.linalg.det(U @ Vt))
    Dm = np.zeros((n, 3, 3))
    Dm[:, 0, 0] = Dm[:, 1, 1] = 1.0
    Dm[:, 2, 2] = d
    R_svd = np.transpose(Vt, (0, 2, 1)) @ Dm @ np.transpose(U, (0, 2, 1))
    R_qcp = Rotation.from_rotvec(_best_rotation(p0, q)).as_matrix()
    np.testing.assert_allclose(R_qcp, R_svd, atol=1e-10)


def test_rotational_bushings_against_the_chassis_or_fixed():
    """A slowly rotating chassis (up to 1° at 0.5 Hz), no gravity: with the chassis as reference
    the powertrain turns with it and the rotational bushings barely twist; with the thesis's
    non-rotating frame side they carry −K_r θ."""
    mounts = {m: {"rotational_stiffness_n_mm_per_deg": [2e6, 5e6, 1e6]} for m in "AB"}
    fixed = variant(gravity_m_per_s2=0.0, mounts=mounts)
    chassis = variant(gravity_m_per_s2=0.0, mounts=mounts, rotational_reference="chassis")
    fs = 512.0
    t = np.arange(int(2 * fs)) / fs
    th = np.radians(0.5) * (1 - np.cos(2 * np.pi * 0.5 * t))   # starts at rest
    drive = _rigid_rotation_drive(fixed, np.column_stack([0 * th, th, 0 * th]), fs)
    a = shake(drive, fixed)
    b = shake(drive, chassis)
    assert b.summary["settings"]["rotational_reference"] == "chassis"
    # both report how far the frame side turns (what twists the bushings under "fixed")
    for r in (a, b):
        assert r.summary["settings"]["frame_side_rotation_peak_deg"] == pytest.approx(
            1.0, rel=1e-6)
    ma = np.abs(a.loads["M_A_y"].data).max()
    mb = np.abs(b.loads["M_A_y"].data).max()
    assert ma > 0.3 * 5e6 * 1.0            # a good part of K_r × 1° [N·mm]
    assert mb < 0.01 * ma
    # the powertrain follows the chassis pitch in both cases (translational bushings)
    np.testing.assert_allclose(b.motion["pitch"].data, np.degrees(th), atol=1e-3)
