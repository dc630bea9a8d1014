"""ZYX kinematics, Heun integration and the rigid fit (Eq. 4.1)."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from vmast.drivefile.kinematics import (
    body_rates,
    euler_rates,
    heun_euler,
    rotation_matrices,
    skew,
)
from vmast.drivefile.rigid import centripetal, rigid_fit, rigid_matrix
from vmast.errors import InputError

PF24_R = (np.array([[-590.0, -455.0, 280.0], [-590.0, 490.0, 280.0], [515.0, -225.0, -80.0]])
          - np.array([-223.0, 25.0, 145.0])) * 1e-3


def test_rotation_matrices_match_scipy_zyx() -> None:
    rng = np.random.default_rng(0)
    e = rng.uniform(-0.5, 0.5, (20, 3))
    R = rotation_matrices(e)
    ref = Rotation.from_euler("ZYX", e[:, ::-1]).as_matrix()   # yaw, pitch, roll intrinsic
    np.testing.assert_allclose(R, ref, atol=1e-14)


def test_euler_rates_invert_body_rates() -> None:
    rng = np.random.default_rng(1)
    e = rng.uniform(-0.6, 0.6, (50, 3))
    rates = rng.standard_normal((50, 3))
    np.testing.assert_allclose(euler_rates(e, body_rates(e, rates)), rates, atol=1e-12)


def test_body_rates_match_rotation_derivative() -> None:
    # [ω]× = Rᵀ dR/dt, checked by central differences
    t = np.linspace(0.0, 1.0, 2001)
    e = np.column_stack([0.3 * np.sin(3 * t), 0.2 * np.cos(2 * t), 0.4 * np.sin(t)])
    de = np.column_stack([0.9 * np.cos(3 * t), -0.4 * np.sin(2 * t), 0.4 * np.cos(t)])
    R = rotation_matrices(e)
    h = t[1] - t[0]
    dR = (R[2:] - R[:-2]) / (2 * h)
    W = np.einsum("nji,njk->nik", R[1:-1], dR)
    w_num = np.column_stack([W[:, 2, 1], W[:, 0, 2], W[:, 1, 0]])
    np.testing.assert_allclose(w_num, body_rates(e, de)[1:-1], atol=1e-5)


def test_heun_constant_rate_is_exact() -> None:
    dt = 1 / 512
    w = np.zeros((513, 3))
    w[:, 0] = 0.2   # pure roll rate: φ = 0.2 t
    e = heun_euler(w, dt)
    np.testing.assert_allclose(e[:, 0], 0.2 * dt * np.arange(513), atol=1e-14)
    np.testing.assert_allclose(e[:, 1:], 0.0, atol=1e-14)


def test_heun_second_order_convergence() -> None:
    def run(fs: float) -> float:
        t = np.arange(int(fs) + 1) / fs
        e_true = np.column_stack([0.05 * np.sin(2 * np.pi * t), 0.04 * np.sin(3 * t),
                                  0.03 * np.cos(5 * t) - 0.03])
        de = np.column_stack([0.1 * np.pi * np.cos(2 * np.pi * t), 0.12 * np.cos(3 * t),
                              -0.15 * np.sin(5 * t)])
        w = body_rates(e_true, de)
        return float(np.max(np.abs(heun_euler(w, 1 / fs) - e_true)))
    e1, e2 = run(128.0), run(256.0)
    assert 3.5 < e1 / e2 < 4.5   # halving the step quarters the error


def test_skew_is_cross_product() -> None:
    r = np.array([0.3, -0.2, 0.5])
    v = np.array([1.0, 2.0, -1.0])
    np.testing.assert_allclose(skew(r) @ v, np.cross(r, v))


def test_rigid_fit_recovers_exact_motion() -> None:
    rng = np.random.default_rng(3)
    a_g = rng.standard_normal((100, 3))
    alpha = rng.standard_normal((100, 3))
    acc = np.hstack([a_g + np.cross(alpha, r) for r in PF24_R])
    fit = rigid_fit(PF24_R, names=["A", "B", "C"])
    g, al = fit.solve(acc)
    np.testing.assert_allclose(g, a_g, atol=1e-10)
    np.testing.assert_allclose(al, alpha, atol=1e-10)
    np.testing.assert_allclose(fit.regenerate(g, al), acc, atol=1e-10)
    assert rigid_matrix(PF24_R).shape == (9, 6) and fit.rank == 6


def test_collinear_accelerometers_rejected() -> None:
    r = np.array([[0.0, 0.0, 0.0], [0.5, 0.5, 0.0], [1.0, 1.0, 0.0]])
    with pytest.raises(InputError, match="collinear") as ei:
        rigid_fit(r, names=["A", "B", "C"])
    assert "A, B, C" in str(ei.value)


def test_centripetal_formula() -> None:
    w = np.array([[0.0, 0.0, 2.0]])
    c = centripetal(w, np.array([[1.0, 0.0, 0.0]]))
    np.testing.assert_allclose(c, [[-4.0, 0.0, 0.0]])   # −ω² r towards the axis
