"""Property tests (hypothesis) of the linearised mount system: for any positive bushing rates the
modes are those of the analytic M⁻¹K, and they do not depend on where the origin of G is."""

from __future__ import annotations

import copy

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.linalg import eig
from shaking_helpers import PF24, analytic_matrices

from vmast.config import load_powertrain
from vmast.shaking import modes

rates = st.lists(st.floats(200.0, 20000.0), min_size=9, max_size=9)
shift = st.lists(st.floats(-2000.0, 2000.0), min_size=3, max_size=3)


def _pt(k, gravity=0.0, offset=(0.0, 0.0, 0.0)):
    d = copy.deepcopy(PF24)
    d["gravity_m_per_s2"] = gravity
    d["cm_mm"] = list(np.add(d["cm_mm"], offset))
    for i, m in enumerate(d["mounts"].values()):
        m["stiffness_n_per_mm"] = k[3 * i:3 * i + 3]
        m["location_mm"] = list(np.add(m["location_mm"], offset))
    return load_powertrain(d)


def _separated(f, gap=0.01):
    """Modes whose neighbours are more than ``gap`` (relative) away: their shapes are unique."""
    f = np.asarray(f)
    d = np.diff(f) / f[1:]
    left = np.r_[np.inf, d]
    right = np.r_[d, np.inf]
    return (left > gap) & (right > gap)


@settings(max_examples=25, deadline=None)
@given(rates)
def test_modes_are_the_eigenvalues_of_MinvK_for_any_rates(k):
    pt = _pt(k)
    M, K, *_ = analytic_matrices(pt)
    w2 = np.sort(eig(K, M)[0].real)
    res = modes(pt)
    np.testing.assert_allclose(res.frequencies_hz, np.sqrt(w2) / (2 * np.pi), rtol=1e-6)
    np.testing.assert_allclose(res.energy_percent.sum(axis=1), 100.0)
    ok = _separated(res.frequencies_hz)
    np.testing.assert_allclose((res.shapes.T @ M @ res.shapes)[np.ix_(ok, ok)],
                               np.eye(6)[np.ix_(ok, ok)], atol=1e-6)


@settings(max_examples=15, deadline=None)
@given(rates, shift)
def test_modes_do_not_depend_on_the_origin(k, offset):
    """Moving the centre of mass and every mount by the same vector changes nothing (gravity on)."""
    a = modes(_pt(k, 9.80665))
    b = modes(_pt(k, 9.80665, offset))
    np.testing.assert_allclose(b.frequencies_hz, a.frequencies_hz, rtol=1e-6)
    ok = _separated(a.frequencies_hz)
    np.testing.assert_allclose(b.energy_percent[ok], a.energy_percent[ok], atol=1e-4)
    np.testing.assert_allclose(np.subtract(b.equilibrium["cm_mm"], a.equilibrium["cm_mm"]),
                               offset, atol=1e-6)
