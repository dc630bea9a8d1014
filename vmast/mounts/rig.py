"""The virtual bushing rig: a displacement-controlled sine test of one mount axis, run through the
same compiled force elements the shake uses (:mod:`vmast.mounts.elements`).

For each frequency f and amplitude A the axis is driven with ``x = A sin ωt`` from the relaxed
state; the fluid states are integrated by classical RK4 and the Maxwell/slip history states by
their closed-form step updates, exactly as in the shaking kernel. After the transient (18 decay
times of the slowest Maxwell branch and of the fluid column, at least two cycles) the first
harmonic of force and displacement over ``measure_cycles`` whole cycles gives
``K* = F₁/X₁`` (|K*| [N/mm], loss angle δ = arg K* [deg]); the hysteresis loop area ``∮F dx``
per cycle and the energy the elements dissipate per cycle (dashpots, sliders, fluid) are
reported too, with ``π K″ A²``, the first harmonic's share.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import njit

from vmast.errors import InputError
from vmast.mounts.elements import _FM, axis_commit, axis_dissipation, axis_force_rates
from vmast.mounts.model import MountAxisModel

__all__ = ["RigPoint", "sine_test", "bushing_rig", "first_harmonic"]

MM = 1e-3
SETTLE_DECAYS = 18.0   # e^-18 ≈ 1.5e-8 of the initial transient left


@njit(cache=True, fastmath=_FM, error_model="numpy")
def _sine_run(p, nmx, nsl, nhy, k0, c0, A, w, h, n_steps, n_keep, xs, vs, fs, es):
    ns = nmx + nsl + 2 * nhy
    s = np.zeros(ns)
    so = np.empty(ns)
    st = np.empty(ns)
    d1 = np.empty(ns)
    d2 = np.empty(ns)
    d3 = np.empty(ns)
    d4 = np.empty(ns)
    dz = np.empty(ns)
    e = 0.0
    first = n_steps - n_keep
    es[0] = 0.0
    for step in range(n_steps):
        t0 = step * h
        x0 = A * math.sin(w * t0)
        v0 = A * w * math.cos(w * t0)
        xm = A * math.sin(w * (t0 + 0.5 * h))
        vm = A * w * math.cos(w * (t0 + 0.5 * h))
        x1 = A * math.sin(w * (t0 + h))
        v1 = A * w * math.cos(w * (t0 + h))
        for q in range(ns):
            so[q] = s[q]
        axis_force_rates(p, 0, nmx, nsl, nhy, s, 0, x0, v0, x0, v0, 0.0, d1)
        for q in range(ns):
            st[q] = s[q] + 0.5 * h * d1[q]
        axis_force_rates(p, 0, nmx, nsl, nhy, st, 0, x0, v0, xm, vm, 0.5 * h, d2)
        for q in range(ns):
            st[q] = s[q] + 0.5 * h * d2[q]
        axis_force_rates(p, 0, nmx, nsl, nhy, st, 0, x0, v0, xm, vm, 0.5 * h, d3)
        for q in range(ns):
            st[q] = s[q] + h * d3[q]
        axis_force_rates(p, 0, nmx, nsl, nhy, st, 0, x0, v0, x1, v1, h, d4)
        for q in range(ns):
            s[q] = s[q] + h / 6.0 * (d1[q] + 2.0 * d2[q] + 2.0 * d3[q] + d4[q])
        axis_commit(p, 0, nmx, nsl, nhy, s, 0, x0, v0, x1, v1, h)
        e += axis_dissipation(p, 0, nmx, nsl, nhy, so, s, 0, x1 - x0, h)
        e += 0.5 * h * c0 * (v0 * v0 + v1 * v1)
        if step == first - 1:
            es[0] = e
        if step >= first:
            i = step - first
            F = axis_force_rates(p, 0, nmx, nsl, nhy, s, 0, x1, v1, x1, v1, 0.0, dz)
            xs[i] = x1
            vs[i] = v1
            fs[i] = F + k0 * x1 + c0 * v1
            es[i + 1] = e


def first_harmonic(signal: np.ndarray, cycles: int) -> complex:
    """Complex first-harmonic amplitude ``X = (2/N) Σ s_n e^(−iωt_n)`` of a uniformly sampled
    record of N samples covering exactly ``cycles`` whole periods (phase relative to the first
    sample). Force and displacement analysed alike give ``K* = F₁/X₁`` independent of that
    reference."""
    n = signal.shape[0]
    ph = np.exp(-2j * np.pi * cycles * np.arange(n) / n)
    return complex(2.0 / n * np.sum(signal * ph))


@dataclass(frozen=True)
class RigPoint:
    """One virtual sine-test point.

    Attributes
    ----------
    frequency_hz, amplitude_mm : float [Hz], [mm]
    stiffness_n_per_mm : float [N/mm]  dynamic stiffness |K*|
    loss_angle_deg : float [deg]       δ = arg K*
    storage_n_per_mm, loss_n_per_mm : float [N/mm]  K′, K″
    loop_energy_n_mm : float [N·mm]    hysteresis loop area ∮F dx per cycle
    dissipated_energy_n_mm : float [N·mm]  energy the elements dissipate per cycle
    harmonic_energy_n_mm : float [N·mm]    π K″ A²
    cycles_settled, steps_per_cycle : int
    """

    frequency_hz: float
    amplitude_mm: float
    stiffness_n_per_mm: float
    loss_angle_deg: float
    storage_n_per_mm: float
    loss_n_per_mm: float
    loop_energy_n_mm: float
    dissipated_energy_n_mm: float
    harmonic_energy_n_mm: float
    cycles_settled: int
    steps_per_cycle: int

    def to_dict(self) -> dict:
        return dict(self.__dict__)


def _settle_time(model: MountAxisModel) -> float:
    taus = [c / k for k, c in model.maxwell]
    t = SETTLE_DECAYS * max(taus, default=0.0)
    rate = model.fluid_decay_rate()
    if model.hydro is not None:
        if rate <= 0.0:
            raise InputError("hydro branch without damping never reaches a steady state; "
                             "give damping_n_s_per_mm > 0")
        t = max(t, SETTLE_DECAYS / rate)
    return t


def sine_test(model: MountAxisModel, frequency_hz: float, amplitude_mm: float, *,
              steps_per_cycle: int = 512, measure_cycles: int = 4,
              settle_cycles: int | None = None) -> RigPoint:
    """Simulate the displacement-controlled sine test ``x = A sin 2πft`` of one axis.

    Parameters
    ----------
    model : MountAxisModel
    frequency_hz : float [Hz]
    amplitude_mm : float [mm]  peak amplitude A (not peak-to-peak)
    steps_per_cycle : int      RK4 steps per cycle (the step is also kept below 1/50 of the
        fluid column's natural period)
    measure_cycles : int       whole cycles of the first-harmonic analysis
    settle_cycles : int, optional  cycles discarded first (default: from the decay times)
    """
    f = float(frequency_hz)
    A = float(amplitude_mm)
    if not (math.isfinite(f) and f > 0.0):
        raise InputError(f"frequency must be positive, got {frequency_hz!r} Hz")
    if not (math.isfinite(A) and A > 0.0):
        raise InputError(f"amplitude must be positive, got {amplitude_mm!r} mm")
    spc = int(steps_per_cycle)
    if model.hydro is not None:
        kh, mh, _ch, _g = model.hydro
        fn = math.sqrt(kh / MM / mh) / (2.0 * math.pi)
        spc = max(spc, int(math.ceil(50.0 * fn / f)))
    if settle_cycles is None:
        settle_cycles = max(2, int(math.ceil(_settle_time(model) * f)))
    n_keep = spc * int(measure_cycles)
    n_steps = spc * int(settle_cycles) + n_keep
    w = 2.0 * math.pi * f
    h = 1.0 / (f * spc)
    nmx, nsl, nhy = model.counts()
    xs, vs, fs = (np.empty(n_keep) for _ in range(3))
    es = np.empty(n_keep + 1)
    _sine_run(model.packed(), nmx, nsl, nhy, model.static_rate_n_per_mm / MM,
              model.damping_n_s_per_mm / MM, A * MM, w, h, n_steps, n_keep, xs, vs, fs, es)
    # the samples are step ends: t_i = (first + i + 1) h, a whole number of cycles after the
    # first kept one, so the DFT bin sees whole cycles; shift the phase reference to t = 0
    X1 = first_harmonic(xs, measure_cycles)
    F1 = first_harmonic(fs, measure_cycles)
    K = F1 / X1 * MM   # [N/mm]
    loop = float(np.sum(fs * vs) * h) / measure_cycles / MM        # ∮F dx [N·mm]
    diss = (es[-1] - es[0]) / measure_cycles / MM                 # [N·mm] per cycle
    return RigPoint(
        frequency_hz=f, amplitude_mm=A, stiffness_n_per_mm=float(abs(K)),
        loss_angle_deg=float(np.degrees(np.angle(K))), storage_n_per_mm=float(K.real),
        loss_n_per_mm=float(K.imag), loop_energy_n_mm=loop, dissipated_energy_n_mm=float(diss),
        harmonic_energy_n_mm=float(np.pi * K.imag * A * A), cycles_settled=int(settle_cycles),
        steps_per_cycle=spc)


def bushing_rig(model: MountAxisModel, frequencies_hz, amplitudes_mm, **kw) -> list[RigPoint]:
    """:func:`sine_test` at every frequency for every amplitude (amplitude-major order)."""
    return [sine_test(model, f, a, **kw) for a in amplitudes_mm for f in frequencies_hz]
