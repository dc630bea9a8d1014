"""The drive's spline coefficients: scipy's not-a-knot CubicSpline, bit for bit (compiled,
with scipy's own spline where the elimination would need row interchanges); the Heun
drive's velocities: numpy's second-order gradient, bit for bit."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.interpolate import CubicSpline

from vmast.errors import InputError
from vmast.shaking._spline import spline_rows
from vmast.shaking.simulate import _velocity, spline_coefficients


@pytest.mark.parametrize("n", [4, 5, 6, 17, 5000])
@pytest.mark.parametrize("dt", [1 / 512, 1 / 1024, 0.37])
def test_spline_coefficients_are_scipys_bit_for_bit(n, dt):
    rng = np.random.default_rng(n)
    x = np.arange(n) * dt
    y = rng.standard_normal((n, 12)) * 1e-3
    ref = CubicSpline(x, y[:, 2:11], axis=0).c
    out = np.full((4, n - 1, 12), np.nan)
    spline_coefficients(x, y[:, 2:11], out[:, :, 2:11])     # strided input and output
    assert np.array_equal(out[:, :, 2:11], ref)
    assert np.isnan(out[:, :, :2]).all() and np.isnan(out[:, :, 11:]).all()
    # and a change of one sample changes the result (the comparison is not vacuous)
    y[n // 2, 5] += 1e-9
    spline_coefficients(x, y[:, 2:11], out[:, :, 2:11])
    assert not np.array_equal(out[:, :, 2:11], ref)


def test_uneven_knots_bit_for_bit_in_the_kernel_and_through_scipys_fallback():
    """Unevenly spaced knots: the compiled solve (dgtsv's arithmetic without interchanges)
    where the elimination needs none, scipy's spline itself where it would; both bit for
    bit scipy's coefficients, and both paths are taken."""
    rng = np.random.default_rng(7)
    paths = {0: 0, -1: 0}
    for k in range(300):
        n = int(rng.integers(4, 50))
        x = np.cumsum(rng.uniform(1e-3, 1.0, n) ** (3.0 if k % 2 else 0.2))
        y = rng.standard_normal((n, 3)) * 10.0 ** rng.uniform(-6, 3)
        paths[spline_rows(x, y, np.empty((4, n - 1, 3)))] += 1
        out = np.empty((4, n - 1, 3))
        spline_coefficients(x, y, out)
        assert np.array_equal(out, CubicSpline(x, y, axis=0).c), k
    assert paths[0] > 50 and paths[-1] > 50, paths


def test_spline_coefficients_need_four_samples():
    with pytest.raises(InputError, match="at least 4 samples"):
        spline_coefficients(np.arange(3.0), np.zeros((3, 2)), np.empty((4, 2, 2)))


@pytest.mark.parametrize("n", [3, 4, 7, 5000])
@pytest.mark.parametrize("rotating", [False, True])
def test_heun_velocities_are_numpys_gradient_bit_for_bit(n, rotating):
    """``_velocity`` (the Heun loop's frame-side velocities) is
    ``np.gradient(x, dt, axis=0, edge_order=2)``, signs of zero included (the rotation row is
    zero throughout for a frame side that does not rotate)."""
    rng = np.random.default_rng(n)
    dt = 1 / 512
    x = 0.3 + rng.standard_normal((n, 4, 3)) * 1e-3
    x[:, 3] = rng.standard_normal((n, 3)) * 1e-2 if rotating else 0.0
    ref = np.gradient(x, dt, axis=0, edge_order=2)
    got = _velocity(x, dt)
    assert np.array_equal(got, ref) and np.array_equal(np.signbit(got), np.signbit(ref))
