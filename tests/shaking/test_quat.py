"""The equilibrium's and linearisation's quaternion arithmetic (``vmast.shaking._quat``) is
scipy's ``Rotation`` arithmetic bit for bit: rotation vectors of every size (the small-angle
series and the large-angle formula), products with their normalisation, matrices and the
rotation vector back."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from vmast.shaking import _quat


def _vectors(rng, n):
    """Rotation vectors from 1e-12 to 3 rad, a seventh of them tiny in every component."""
    for k in range(n):
        v = rng.standard_normal(3)
        if k % 7 == 0:
            yield v * 1e-7
        else:
            yield v * (10.0 ** rng.uniform(-12, 0.5) / np.linalg.norm(v))


def test_from_rotvec_compose_matrix_and_rotvec_are_scipys_bit_for_bit():
    rng = np.random.default_rng(3)
    small = 0
    for v in _vectors(rng, 4000):
        w = rng.standard_normal(3) * 10.0 ** rng.uniform(-9, 0)
        small += np.linalg.norm(v) <= 1e-3
        assert np.array_equal(np.array(_quat.from_rotvec(v)), Rotation.from_rotvec(v).as_quat())
        ref = Rotation.from_rotvec(v) * Rotation.from_rotvec(w)
        got = _quat.compose(_quat.from_rotvec(v), _quat.from_rotvec(w))
        assert np.array_equal(np.array(got), ref.as_quat())
        assert np.array_equal(_quat.as_matrix(got), ref.as_matrix())
        assert np.array_equal(_quat.as_rotvec(got), ref.as_rotvec())
        first = Rotation.identity() * Rotation.from_rotvec(w)       # the equilibrium's start
        assert np.array_equal(np.array(_quat.compose(_quat.IDENTITY, _quat.from_rotvec(w))),
                              first.as_quat())
    assert 500 < small < 3500          # both branches of the series were taken
    assert np.array_equal(_quat.as_matrix(_quat.IDENTITY), np.eye(3))


def test_as_rotvec_takes_the_canonical_quaternion():
    """A quaternion with w < 0 (the same rotation as its negative) gives the rotation vector
    of angle at most π, as scipy's."""
    q = _quat.from_rotvec(np.array([0.3, -2.9, 0.4]))
    neg = tuple(-c for c in q)
    assert np.array_equal(_quat.as_rotvec(neg),
                          Rotation(np.array(neg), normalize=False).as_rotvec())
    assert np.linalg.norm(_quat.as_rotvec(neg)) <= np.pi


def test_a_zero_product_is_refused_as_scipy_refuses_it():
    with pytest.raises(ValueError, match="zero norm"):
        _quat.compose((0.0, 0.0, 0.0, 0.0), _quat.IDENTITY)
