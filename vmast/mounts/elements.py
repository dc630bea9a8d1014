"""Compiled force elements of a dynamic mount axis: Maxwell branches, slip (Jenkins) elements and
the hydromount fluid branch.

One mount axis (an axis of the mount frame M) carries, on top of its static spring and viscous
dashpot, ``nmx`` Maxwell branches, ``nsl`` slip elements and at most one hydro branch
(``docs/mounts.md``; ``../shared/reference/mount-models.md``). The functions here are written
for a caller that integrates the mount's deflection ``x`` [m] with a fixed-step method and
keeps, per axis, a slice of a flat parameter array ``p`` and of a flat state array ``s``:

parameters at ``p[po:]`` (SI)
    Maxwell ``(k_i [N/m], τ_i [s])`` × nmx, then slip ``(k_j [N/m], f_j [N])`` × nsl, then
    hydro ``(k_h [N/m], m_h [kg], c_h [N·s/m], g [m], ε [m])`` if nhy = 1.
states at ``s[so:]``
    Maxwell forces ``F_i`` [N] × nmx, slip forces ``F_j`` [N] × nsl, then the fluid coordinate
    ``y`` [m] and its rate ``ẏ`` [m/s] if nhy = 1 (:func:`n_states`).

Two kinds of state, two update rules:

* **Maxwell and slip states are history variables.** Over a step of length ``t`` from
  ``(x0, v0)`` to ``(x, v)`` their value is given in closed form (:func:`maxwell_update`,
  :func:`slip_update`); a caller evaluates the force of any intermediate stage from the states
  at the start of the step (the stage states' rates are zero, :func:`axis_force_rates`) and
  writes the new states once the step is done (:func:`axis_commit`). The Maxwell update is the
  exact solution of ``Ḟ = k ẋ − F/τ`` for a deflection that is the cubic Hermite interpolant of
  ``(x0, v0)`` and ``(x, v)`` over the step; for ``v0 = v = (x − x0)/t`` it is the reference's
  ``F ← e^(−t/τ) F + k τ (1 − e^(−t/τ)) Δx/t``. It is stable for any ``t/τ``. The slip update
  is the elastic trial ``F + k Δx`` clipped to ``±f`` (exact for a monotonic step).
* **The hydro states are ordinary ODE states**: :func:`axis_force_rates` writes ``ẏ`` and
  ``ÿ = (k_h·d_g(x − y) − c_h ẏ)/m_h`` for the caller's integrator (RK4 or Heun).

Decoupler smoothing: with a gap ``g > 0`` the branch transmits only the part of ``d = x − y``
beyond ±g. The exact dead zone has kinks at ±g, which would cost a fixed-step integrator its
order; we use the C^∞ dead zone

    d_g(d) = ½[(d − g) + √((d − g)² + ε²)] + ½[(d + g) − √((d + g)² + ε²)],   ε = 0.1 g,

odd in d, within ε²/(4g) of the exact dead zone away from the corners, slope ε²/(2g²) ≈ 0.005
at d = 0 and 1 far outside. With ``g = 0`` it is d itself.
"""

from __future__ import annotations

import math

from numba import njit

__all__ = ["n_params", "n_states", "maxwell_update", "slip_update", "decoupler",
           "axis_force_rates", "axis_commit", "axis_dissipation", "GAP_SMOOTHING"]

# same fast-math flags as the shaking kernels (no 'nnan'/'ninf', so isfinite checks survive)
_FM = {"nsz", "arcp", "contract", "afn", "reassoc"}

#: width ε of the smoothed decoupler corners as a fraction of the gap g
GAP_SMOOTHING = 0.1


def n_params(nmx: int, nsl: int, nhy: int) -> int:
    """Length of one axis's parameter slice."""
    return 2 * nmx + 2 * nsl + 5 * nhy


def n_states(nmx: int, nsl: int, nhy: int) -> int:
    """Length of one axis's state slice."""
    return nmx + nsl + 2 * nhy


@njit(cache=True, fastmath=_FM, error_model="numpy", inline="always")
def _exp_moments(t, tau):
    """``I_n = ∫_0^t e^(−u/τ) u^n du`` for n = 0, 1, 2 and ``E = e^(−t/τ)``.

    Series for small ``t/τ`` (where the closed forms cancel), closed forms otherwise.
    """
    r = t / tau
    E = math.exp(-r)
    if r < 0.05:
        # I_n = t^(n+1) Σ_m (−r)^m / (m! (n + m + 1)), eight terms: error < r^8/8! ≈ 1e-15
        i0 = 0.0
        i1 = 0.0
        i2 = 0.0
        term = 1.0
        for m in range(8):
            i0 += term / (m + 1)
            i1 += term / (m + 2)
            i2 += term / (m + 3)
            term *= -r / (m + 1)
        return i0 * t, i1 * t * t, i2 * t * t * t, E
    i0 = tau * (1.0 - E)
    i1 = tau * tau * (1.0 - E * (1.0 + r))
    i2 = tau * tau * tau * (2.0 - E * (2.0 + r * (2.0 + r)))
    return i0, i1, i2, E


@njit(cache=True, fastmath=_FM, error_model="numpy", inline="always")
def maxwell_update(F, k, tau, x0, v0, x, v, t):
    """Force [N] of a Maxwell branch (spring ``k`` [N/m] in series with a dashpot ``k·τ``)
    after a step of ``t`` [s] from force ``F`` [N], deflection ``x0`` [m] and rate ``v0``
    [m/s] to ``x``, ``v``: the exact solution of ``Ḟ = k ẋ − F/τ`` with ``x`` the cubic Hermite
    interpolant over the step."""
    if t <= 0.0:
        return F
    D = x - x0
    # ẋ(s) = v0 + b s + c s² with ẋ(t) = v, ∫ẋ = D; written in the age u = t − s:
    # ẋ = v − (b + 2 c t) u + c u²
    c = (3.0 * (v0 + v) * t - 6.0 * D) / (t * t * t)
    b = (v - v0) / t - c * t
    i0, i1, i2, E = _exp_moments(t, tau)
    return E * F + k * (v * i0 - (b + 2.0 * c * t) * i1 + c * i2)


@njit(cache=True, fastmath=_FM, error_model="numpy", inline="always")
def slip_update(F, k, f, dx):
    """Force [N] of a slip (Jenkins) element, spring ``k`` [N/m] in series with a Coulomb
    slider ``f`` [N], after a deflection increment ``dx`` [m]: the elastic trial clipped to
    ±f."""
    Ft = F + k * dx
    if Ft > f:
        return f
    if Ft < -f:
        return -f
    return Ft


@njit(cache=True, fastmath=_FM, error_model="numpy", inline="always")
def decoupler(d, g, eps):
    """Smoothed dead zone [m]: the part of ``d`` beyond ±``g`` (corners rounded over ``eps``);
    ``d`` itself when ``g`` is 0. See the module docstring."""
    if g <= 0.0:
        return d
    a = d - g
    b = d + g
    return 0.5 * (a + math.sqrt(a * a + eps * eps)) + 0.5 * (b - math.sqrt(b * b + eps * eps))


@njit(cache=True, fastmath=_FM, error_model="numpy", inline="always")
def axis_force_rates(p, po, nmx, nsl, nhy, s, so, x0, v0, x, v, t, ds):
    """Force [N] of the dynamic elements of one axis at a stage ``t`` [s] into the step that
    started at ``(x0, v0)`` with states ``s[so:]``; the stage deflection is ``x`` [m], rate ``v``
    [m/s]. Writes the state rates to ``ds[so:]`` (0 for the history states, ``ẏ, ÿ`` for the
    fluid). Static spring and viscous dashpot are not included."""
    Ftot = 0.0
    j = po
    q = so
    for _ in range(nmx):
        Ftot += maxwell_update(s[q], p[j], p[j + 1], x0, v0, x, v, t)
        ds[q] = 0.0
        j += 2
        q += 1
    dx = x - x0
    for _ in range(nsl):
        Ftot += slip_update(s[q], p[j], p[j + 1], dx)
        ds[q] = 0.0
        j += 2
        q += 1
    if nhy > 0:
        kh = p[j]
        mh = p[j + 1]
        ch = p[j + 2]
        y = s[q]
        yd = s[q + 1]
        Fh = kh * decoupler(x - y, p[j + 3], p[j + 4])
        Ftot += Fh
        ds[q] = yd
        ds[q + 1] = (Fh - ch * yd) / mh
    return Ftot


@njit(cache=True, fastmath=_FM, error_model="numpy", inline="always")
def axis_commit(p, po, nmx, nsl, nhy, s, so, x0, v0, x, v, t):
    """Write the history states of one axis after a completed step of ``t`` [s] from
    ``(x0, v0)`` to ``(x, v)``; the fluid states are left to the integrator."""
    j = po
    q = so
    for _ in range(nmx):
        s[q] = maxwell_update(s[q], p[j], p[j + 1], x0, v0, x, v, t)
        j += 2
        q += 1
    dx = x - x0
    for _ in range(nsl):
        s[q] = slip_update(s[q], p[j], p[j + 1], dx)
        j += 2
        q += 1


@njit(cache=True, fastmath=_FM, error_model="numpy", inline="always")
def axis_dissipation(p, po, nmx, nsl, nhy, s_old, s_new, so, dx, t):
    """Energy [J] the dynamic elements of one axis dissipate over a step of ``t`` [s] between
    the states ``s_old`` and ``s_new`` with deflection increment ``dx`` [m]: dashpots
    ``∫F²/c dt`` (trapezoidal), sliders ``f·|slip|`` (exact), fluid ``∫c_h ẏ² dt``
    (trapezoidal). For the virtual rig's energy balance."""
    e = 0.0
    j = po
    q = so
    for _ in range(nmx):
        c = p[j] * p[j + 1]
        e += 0.5 * t * (s_old[q] * s_old[q] + s_new[q] * s_new[q]) / c
        j += 2
        q += 1
    for _ in range(nsl):
        k = p[j]
        slip = dx - (s_new[q] - s_old[q]) / k
        e += p[j + 1] * abs(slip)
        j += 2
        q += 1
    if nhy > 0:
        ch = p[j + 2]
        e += 0.5 * t * ch * (s_old[q + 1] * s_old[q + 1] + s_new[q + 1] * s_new[q + 1])
    return e

