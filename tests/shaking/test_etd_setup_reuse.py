"""The setups of one shake share their φ-functions (``EtdLinearisation.phi``): the step
check's setup, with twice the steps, takes its whole step's from the first setup's half step."""

from __future__ import annotations

import numpy as np

from vmast.shaking.etd import EtdLinearisation, etd_setup, phi_functions


def _lin(seed=0):
    rng = np.random.default_rng(seed)
    ny, nc = 13, 12
    return EtdLinearisation(yref=np.zeros(ny), A=-40.0 * np.eye(ny) + rng.standard_normal((ny, ny)),
                            bx=rng.standard_normal((ny, nc)), bv=rng.standard_normal((ny, nc)),
                            bm=rng.standard_normal(ny), b0=rng.standard_normal(ny))


def test_a_shared_linearisation_gives_the_same_setups_bit_for_bit():
    dt = 1 / 512
    shared = _lin()
    coarse, fine = etd_setup(shared, dt, 3), etd_setup(shared, dt, 6)
    assert len(shared._phi) == 3                  # h/3, h/6 (shared), h/12
    assert shared.phi(dt / 6) is shared.phi(0.5 * (dt / 3))
    for setup, nsub in ((coarse, 3), (fine, 6)):
        alone = etd_setup(_lin(), dt, nsub)
        for name in ("m2t", "qmt", "m4t", "amt", "G"):
            np.testing.assert_array_equal(getattr(setup, name), getattr(alone, name))


def test_phi_is_phi_functions_of_the_scaled_matrix():
    lin = _lin(1)
    for t in (1e-3, 2.5e-4):
        for a, b in zip(lin.phi(t), phi_functions(t * lin.A, 4), strict=True):
            np.testing.assert_array_equal(a, b)
