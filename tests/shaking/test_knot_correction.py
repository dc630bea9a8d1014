"""ETDRK4 across the knots of stiffness curves (issue 16).

A step's stages continue the PCHIP piece that holds each tabulated deflection at the step's
start (a smooth force law within the step); a knot crossed is corrected after the step by
the force the continued piece missed (``vmast.shaking._etd.run_etd4``). Without it the
tables' second-derivative jumps made the scheme third order and its error erratic in the
step; with it curve models converge at fourth order, as smooth ones do."""

from __future__ import annotations

import numpy as np
import pytest
from shaking_helpers import EX

from vmast.config import load_powertrain, load_vehicle
from vmast.drivefile import make_drive_file
from vmast.shaking import _kernels as kern
from vmast.shaking import build_model, shake
from vmast.shaking.model import extend_frame
from vmast.synthetic import make_event


def _max_error(a, b):
    """Largest |a − b| of any output channel relative to b's AC RMS."""
    worst = 0.0
    for cs_a, cs_b in ((a.loads, b.loads), (a.motion, b.motion)):
        for k in cs_a.names:
            x, y = cs_a[k].data, cs_b[k].data
            ac = np.sqrt(np.mean((y - y.mean()) ** 2))
            if ac > 0.0:
                worst = max(worst, float(np.max(np.abs(x - y)) / ac))
    return worst


@pytest.fixture(scope="module")
def curve_drive():
    """The bench's kind of event (synthetic proving ground, 512 Hz), 10 s, as a drive file."""
    ev = make_event(duration_s=10.0, fs_hz=512.0, seed=0, vehicle=load_vehicle(EX / "vehicle.toml"))
    return make_drive_file(ev.event, ev.vehicle, preset="accurate").drive


def test_curve_models_converge_at_fourth_order_across_knots(curve_drive):
    """PF 2.4 nonlinear against RK4 at 64 steps per sample. Without the correction (the
    stages searching the tables at every stage): 1.1e-5 at 3 steps, 5.9e-6 at 4, 1.5e-6 at
    6 — a third of the step, 7.3 times less error (third order). With it 2.5e-6, 7.7e-7,
    1.8e-7: 14 times (fourth order gives 16)."""
    pt = load_powertrain(EX / "powertrain-nonlinear.toml")
    ref = shake(curve_drive, pt, method="rk4", substeps=64)
    err = {n: _max_error(shake(curve_drive, pt, substeps=n), ref) for n in (3, 4, 6)}
    assert err[3] <= 5e-6 and err[4] <= 1.5e-6, err
    assert err[3] / err[6] >= 11.0, err


def _probe(pt_name="powertrain-nonlinear.toml"):
    model = build_model(load_powertrain(EX / pt_name))
    mp = model.kernel_args()
    xf = extend_frame(model, model.points0)
    vf = np.zeros_like(xf)
    y = np.zeros(model.n_states)
    y[3] = 1.0
    return model, mp, xf, vf, y


def test_the_table_modes_of_the_right_hand_side():
    """Mode 0 (every caller but ETDRK4's steps) and mode 1 (a step's start) evaluate the
    tables alike, bit for bit, and mode 1 records the piece and the deflection; mode 2 (the
    stages) continues the recorded piece past its knot: the same force while the deflection
    stays in it, the piece's polynomial beyond."""
    model, mp, xf, vf, y = _probe()
    nm = model.n_mounts
    ctab, tab_off, tab_x, tab_c = mp[14], mp[15], mp[16], mp[17]
    assert (ctab >= 0).any()
    rng = np.random.default_rng(4)
    for _ in range(20):
        y[0:3] = rng.normal(0.0, 2e-3, 3)        # CM offsets of a few mm: several knots
        y[7:13] = rng.normal(0.0, 0.05, 6)
        dy0, wk0 = model.work_arrays()
        kern.rhs(y, xf, vf, 0.0, mp, dy0, wk0)
        dy1, wk1 = model.work_arrays()
        wk1[6][nm, 0] = 1
        kern.rhs(y, xf, vf, 0.0, mp, dy1, wk1)
        assert np.array_equal(dy0, dy1)
        for i, a in zip(*np.nonzero(ctab >= 0), strict=True):
            k = ctab[i, a]
            d = wk1[7][i, a, 0]
            lo = wk1[6][i, a]
            o, n = tab_off[k], tab_off[k + 1] - tab_off[k]
            knots = tab_x[o:o + n]
            assert lo == (-1 if d <= knots[0] else (n - 1 if d >= knots[-1]
                                                     else np.searchsorted(knots, d, "right") - 1))
        # the stages: the same state, the recorded pieces continued — the same force
        wk1[6][nm, 0] = 2
        dy2 = np.empty_like(dy1)
        kern.rhs(y, xf, vf, 0.0, mp, dy2, wk1)
        assert np.array_equal(dy1, dy2)
        assert np.array_equal(wk1[7][..., 1], wk1[7][..., 0])
    # a piece continued past its knot: its own polynomial, not the next piece's
    i, a = (int(v[0]) for v in np.nonzero(ctab >= 0))
    k = ctab[i, a]
    o = tab_off[k]
    sb = o - k
    j = 2                                      # an inner piece, x_2 ≤ d < x_3
    d = tab_x[o + j + 1] + 0.3 * (tab_x[o + j + 2] - tab_x[o + j + 1])
    t = d - tab_x[o + j]
    own = ((tab_c[sb + j, 0] * t + tab_c[sb + j, 1]) * t + tab_c[sb + j, 2]) * t + tab_c[sb + j, 3]
    assert kern._table_piece(k, j, d, tab_off, tab_x, tab_c) == pytest.approx(own, rel=1e-14)
    held = kern._table_piece(k, kern._table_find(k, d, tab_off, tab_x), d, tab_off, tab_x, tab_c)
    assert abs(held - own) > 1e-9 * abs(held)     # the curves are not one cubic


def test_linear_models_take_no_knot_path():
    """Models without curves run the ETDRK4 loop exactly as before: their results are the
    same whether the tables' modes exist or not (no table: nothing recorded)."""
    model, mp, xf, vf, y = _probe("powertrain.toml")
    assert not (mp[14] >= 0).any()
    y[0:3] = [1e-3, -2e-3, 5e-4]
    dy0, wk0 = model.work_arrays()
    kern.rhs(y, xf, vf, 0.0, mp, dy0, wk0)
    dy1, wk1 = model.work_arrays()
    wk1[6][model.n_mounts, 0] = 2
    kern.rhs(y, xf, vf, 0.0, mp, dy1, wk1)
    assert np.array_equal(dy0, dy1)
    assert not wk1[7].any()
