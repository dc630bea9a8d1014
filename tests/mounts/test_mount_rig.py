"""The virtual bushing rig against analytic answers written from the equations.

* linear viscoelastic + hydro (slip off, gap 0): ``K*(ω)`` of the issue, closed form;
* slip elements: the describing function of an elastic–perfectly-plastic (Jenkins) element,
  ``K′ = (k/π)(β − ½ sin 2β)``, ``K″ = (4f/(πA))(1 − f/(kA))``, ``cos β = 1 − 2f/(kA)``
  (stuck, ``K = k``, while ``kA ≤ f``), summed over the parallel elements;
* energy per cycle: the loop area ``∮F dx`` against what the dashpots, sliders and fluid
  dissipate.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from vmast.mounts import MountAxisModel, sine_test
from vmast.mounts.elements import decoupler, maxwell_update, slip_update

# the example axis: static 400 N/mm, two Maxwell branches, two slip elements, hydro
MAXWELL = ((300.0, 1.2), (150.0, 0.08))
SLIP = ((400.0, 25.0), (200.0, 60.0))
HYDRO = (200.0, 30.0, 0.5, 0.0)
FREQS = [0.5, 1.0, 2.0, 5.0, 8.0, 10.0, 12.0, 13.0, 15.0, 20.0, 30.0, 50.0, 70.0, 100.0]


def analytic_kstar(f_hz, k=400.0, c=0.0, maxwell=MAXWELL, hydro=HYDRO, stuck=()):
    """Complex stiffness [N/mm] written from the issue's formula (independent of the code)."""
    w = 2 * math.pi * f_hz
    K = complex(k, w * c)
    for ki, ci in maxwell:
        tau = ci / ki
        K += ki * 1j * w * tau / (1 + 1j * w * tau)
    K += sum(stuck)
    if hydro:
        kh, mh, ch, _ = hydro
        kh_si, ch_si = kh * 1e3, ch * 1e3
        K += kh * (-mh * w**2 + 1j * w * ch_si) / (kh_si - mh * w**2 + 1j * w * ch_si)
    return K


def jenkins_harmonic(k, f, A):
    """First-harmonic stiffness [N/mm] of one Jenkins element (k [N/mm], f [N], A [mm])."""
    if k * A <= f:
        return complex(k, 0.0)
    beta = math.acos(1.0 - 2.0 * f / (k * A))
    return complex(k / math.pi * (beta - 0.5 * math.sin(2 * beta)),
                   4.0 * f / (math.pi * A) * (1.0 - f / (k * A)))


@pytest.mark.parametrize("amp", [0.1, 1.0])
def test_rig_matches_analytic_complex_stiffness(amp):
    model = MountAxisModel(400.0, 0.0, MAXWELL, (), HYDRO)
    worst_k = worst_d = 0.0
    for f in FREQS:
        r = sine_test(model, f, amp)
        K = analytic_kstar(f)
        assert model.complex_stiffness(f) == pytest.approx(K, rel=1e-12)
        worst_k = max(worst_k, abs(r.stiffness_n_per_mm / abs(K) - 1))
        worst_d = max(worst_d, abs(r.loss_angle_deg - math.degrees(math.atan2(K.imag, K.real))))
    assert worst_k < 1e-3      # 0.1 %
    assert worst_d < 0.05      # 0.05°


def test_rig_with_viscous_damping_and_static_rate():
    model = MountAxisModel(250.0, 0.3, MAXWELL[:1], (), None)
    for f in (1.0, 30.0, 100.0):
        r = sine_test(model, f, 0.3)
        K = analytic_kstar(f, k=250.0, c=0.3, maxwell=MAXWELL[:1], hydro=None)
        assert r.stiffness_n_per_mm == pytest.approx(abs(K), rel=1e-3)
        assert r.loss_angle_deg == pytest.approx(math.degrees(np.angle(K)), abs=0.05)


@pytest.mark.parametrize("amp", [0.02, 0.05, 0.1, 0.2, 0.5, 1.0, 1.4])
def test_rig_slip_matches_describing_function(amp):
    model = MountAxisModel(400.0, 0.0, MAXWELL, SLIP, None)
    for f in (1.0, 10.0, 50.0, 100.0):
        r = sine_test(model, f, amp)
        K = analytic_kstar(f, hydro=None) + sum(jenkins_harmonic(k, fj, amp) for k, fj in SLIP)
        assert r.stiffness_n_per_mm == pytest.approx(abs(K), rel=5e-3)
        assert r.loss_angle_deg == pytest.approx(math.degrees(np.angle(K)), abs=0.2)


@pytest.mark.parametrize("amp", [0.05, 0.3, 1.0])
def test_energy_per_cycle_equals_loop_area(amp):
    model = MountAxisModel(400.0, 0.2, MAXWELL, SLIP, HYDRO)
    for f in (1.0, 13.0, 60.0):
        r = sine_test(model, f, amp)
        assert r.loop_energy_n_mm > 0
        assert r.dissipated_energy_n_mm == pytest.approx(r.loop_energy_n_mm, rel=5e-3)
        assert r.harmonic_energy_n_mm == pytest.approx(r.loop_energy_n_mm, rel=5e-3)
    # one Jenkins element alone: 4 f (A − f/k) per cycle
    k, fj = SLIP[0]
    r = sine_test(MountAxisModel(0.0, 0.0, (), (SLIP[0],), None), 5.0, amp)
    expect = 4 * fj * (amp - fj / k) if k * amp > fj else 0.0
    assert r.loop_energy_n_mm == pytest.approx(expect, rel=5e-3, abs=1e-9)


def test_maxwell_update_is_exact_for_cubic_deflection():
    k, tau = 3e5, 4e-3
    a0, a1, a2, a3 = 1e-4, 0.02, -3.0, 400.0
    x = lambda t: a0 + a1 * t + a2 * t**2 + a3 * t**3          # noqa: E731
    v = lambda t: a1 + 2 * a2 * t + 3 * a3 * t**2              # noqa: E731
    for t in (1e-5, 3e-4, 4e-3, 0.05):
        sol = solve_ivp(lambda s, F: k * v(s) - F / tau, (0, t), [12.0], rtol=1e-12, atol=1e-12)
        got = maxwell_update(12.0, k, tau, x(0), v(0), x(t), v(t), t)
        assert got == pytest.approx(sol.y[0, -1], rel=1e-8, abs=1e-9)
    assert maxwell_update(7.0, k, tau, 0.0, 0.0, 1.0, 1.0, 0.0) == 7.0


def test_slip_update_clips():
    assert slip_update(0.0, 1e5, 10.0, 5e-5) == pytest.approx(5.0)
    assert slip_update(8.0, 1e5, 10.0, 5e-5) == 10.0
    assert slip_update(-8.0, 1e5, 10.0, -5e-5) == -10.0
    assert slip_update(10.0, 1e5, 10.0, -5e-5) == pytest.approx(5.0)


def test_decoupler_smoothing():
    g = 1e-3
    eps = 0.1 * g
    assert decoupler(0.5, 0.0, 0.0) == 0.5
    assert decoupler(0.0, g, eps) == 0.0
    assert decoupler(10 * g, g, eps) == pytest.approx(9 * g, abs=eps * eps / g)
    assert decoupler(-10 * g, g, eps) == pytest.approx(-9 * g, abs=eps * eps / g)
    assert abs(decoupler(0.5 * g, g, eps)) < eps * eps / g
    d = np.linspace(-3 * g, 3 * g, 2001)
    y = np.array([decoupler(x, g, eps) for x in d])
    assert np.all(np.diff(y) > 0)                   # monotonic: a stable spring


def test_decoupler_gap_makes_small_amplitudes_rubber_like():
    gapped = MountAxisModel(400.0, 0.0, (), (), (200.0, 30.0, 0.5, 0.5))
    small = sine_test(gapped, 13.0, 0.1)
    large = sine_test(gapped, 13.0, 3.0)
    assert small.loss_angle_deg < 1.0               # the fluid column is hardly excited
    assert large.loss_angle_deg > 10.0
    assert small.dissipated_energy_n_mm == pytest.approx(small.loop_energy_n_mm, rel=5e-3)
