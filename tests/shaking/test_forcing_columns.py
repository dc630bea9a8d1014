"""The forcing products of ETDRK4 skip the drive's coefficients that are zero throughout
(``vmast.shaking.etd.EtdSetup.columns``): found once per drive, not per block of segments."""

from __future__ import annotations

import numpy as np

from vmast.shaking.etd import EtdLinearisation, etd_setup

NY, NC = 13, 12


def _setup(nsub, seed=0):
    rng = np.random.default_rng(seed)
    A = -40.0 * np.eye(NY) + rng.standard_normal((NY, NY))
    A[:7] = 0.0                     # the kernel's layout: no dynamics in the position rows
    A[:3, 7:10] = np.eye(3)
    lin = EtdLinearisation(yref=np.r_[np.zeros(3), 1.0, np.zeros(9)], A=A,
                           bx=rng.standard_normal((NY, NC)), bv=rng.standard_normal((NY, NC)),
                           bm=rng.standard_normal(NY), b0=rng.standard_normal(NY))
    return etd_setup(lin, 1 / 512, nsub)


def _drive(nseg=600, seed=1):
    """Spline coefficients of a drive whose last three coordinates never move, without
    torque, and whose coordinate 4 moves only in the second half."""
    rng = np.random.default_rng(seed)
    cd = rng.standard_normal((4, nseg, NC)) * 1e-3
    cd[:, :, 9:] = 0.0
    cd[:, : nseg // 2, 4] = 0.0
    return cd, np.zeros((4, nseg))


def _full_product(setup, cd, ct):
    """``[S 1] G`` with every column, the way the map is defined."""
    nseg = cd.shape[1]
    S = np.hstack([cd[0], cd[1], cd[2], cd[3], ct.T, np.ones((nseg, 1))])
    return (S @ setup.G).reshape(nseg, setup.nsub, 6, NY)


def test_the_drive_columns_leave_out_what_is_zero_throughout_and_nothing_else():
    setup = _setup(3)
    cd, ct = _drive()
    cols = setup.columns(cd, ct)
    want = [j * NC + c for j in range(4) for c in range(9)] + [4 * NC + 4]
    assert cols.index.tolist() == want       # coordinate 4 kept: it moves in the second half
    assert cols.runs == ((0, 9, 0, 0), (9, 18, 1, 0), (18, 27, 2, 0), (27, 36, 3, 0),
                         (36, 37, 5, 4))
    np.testing.assert_array_equal(cols.G, setup.G[want])


def test_a_block_with_the_drive_columns_equals_the_full_product():
    """The first half's blocks hold coordinate 4 at zero: with the drive's columns they keep
    it (a zero term), the per-block search drops it; both are the full product."""
    setup = _setup(3)
    cd, ct = _drive()
    cols = setup.columns(cd, ct)
    full = _full_product(setup, cd, ct)
    scale = np.abs(full).max()
    for lo, hi in ((0, 256), (256, 512), (512, 600)):
        a = setup.forcing_terms(cd[:, lo:hi], ct[:, lo:hi], columns=cols)
        b = setup.forcing_terms(cd[:, lo:hi], ct[:, lo:hi])
        assert np.max(np.abs(a - full[lo:hi])) <= 1e-13 * scale
        assert np.max(np.abs(b - full[lo:hi])) <= 1e-13 * scale
    forcing = setup.forcing(cd, ct, cols)
    assert forcing.columns is cols
    assert np.max(np.abs(forcing.rows(100, 300) - full[100:300])) <= 1e-13 * scale


def test_the_columns_serve_another_step_of_the_same_drive():
    coarse, fine = _setup(3), _setup(6)
    cd, ct = _drive()
    cols = coarse.columns(cd, ct).on(fine)
    assert cols.setup is fine and cols.on(fine) is cols
    np.testing.assert_array_equal(cols.G, fine.G[cols.index])
    got = fine.forcing_terms(cd[:, 300:400], ct[:, 300:400], columns=cols)
    full = _full_product(fine, cd[:, 300:400], ct[:, 300:400])
    assert got.shape == (100, 6, 6, NY)
    assert np.max(np.abs(got - full)) <= 1e-13 * np.abs(full).max()
