"""Dynamic shaking: the powertrain's response to a drive file (thesis Chapter 5).

See ``docs/shaking.md`` for the model, the integrators and the output channels.
"""

from __future__ import annotations

import math
import platform
import time as _time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from scipy.interpolate import CubicSpline
from scipy.spatial.transform import Rotation

from vmast.config.powertrain import PowertrainConfig
from vmast.errors import InputError, ModelError
from vmast.io.channel import Channel, ChannelSet
from vmast.shaking import _aot as aot
from vmast.shaking import _kernels as kern
from vmast.shaking._rotfit import best_rotations
from vmast.shaking._threads import blas_one_thread
from vmast.shaking.etd import etd_linearise, etd_setup
from vmast.shaking.model import (
    AXES,
    DEG,
    MM,
    ShakingModel,
    build_model,
    extend_frame,
    linearise,
    state_from_pose,
    static_equilibrium,
)

__all__ = ["shake", "ShakeResult", "simulate", "Simulation", "METHODS", "INITS",
           "half_shaft_torque"]

METHODS = ("accurate", "heun", "rk4")
INITS = ("static", "undeflected")

#: sanity bounds beyond which a simulation counts as diverged
MAX_DEFLECTION_M = 0.1
MAX_PITCH_RAD = 60.0 * DEG
#: accuracy target of the automatic RK4 step: |λ|max · h ≤ this (PF 2.4: 13 steps per sample
#: basic, 23 nonlinear; 0.07 until issue 16 gave 16 and 30 for the same convergence test). RK4's
#: energy loss per unit time grows as h⁵: the undamped check (tests/shaking/test_physics.py,
#: < 1e-6 of the swing) is what bounds it, not the 1e-4 convergence (met at twice this step)
RK4_LAMBDA_H = 0.09
#: accuracy target of the automatic ETDRK4 step of ``accurate`` (:mod:`vmast.shaking._etd`):
#: ω·h ≤ this, ω the fastest oscillating mode or the drive's rate (:func:`auto_etd_substeps`);
#: for stiffness curves ω·h ≤ this / ``ETD_NONLINEAR_FACTOR``. Calibrated for ten times the
#: margin of the convergence test (tests/shaking/test_integrators.py: halving the step changes
#: no output by more than 1e-4 of its AC RMS) on harsh drives (2 mm RMS): PF 2.4 basic, 2
#: steps per sample on 30 and 60 Hz drives (3e-6; one step gives 5e-5) and 4 on white
#: displacement noise; PF 2.4 nonlinear 9–15 (the fastest mode depends on the curves' rates at
#: the drive's first sample) and 24 on white noise: 1.1e-6 to 7.1e-6 on 30, 45 and 60 Hz and
#: white drives of three seeds, against RK4 at 64 steps. A static start first tries half of
#: it, a third for curve models (the measured step, ``ETD_CHECK_TOL``). Curve models' errors
#: were erratic in the step before the knot correction of run_etd4 (the PCHIP tables' second
#: derivatives jump at their knots, which made the scheme third order there): half the rule's
#: count, which they ran unchecked before, changed by 7.5e-6 to 1.9e-4 when halved on 24
#: harsh drives (30 and 60 Hz, seeds 0-11; above the convergence test's 1e-4 on one). With
#: the correction, on five harsh drives (30 and 60 Hz, seeds 0, 4, 5, 11) halving a third of
#: the rule changes the outputs by 1.3e-5 to 2.2e-4 (the check rejects it), and the rule's
#: count is 1.5e-7 to 1.3e-6 from RK4 at 64 steps
ETD_OMEGA_H = 0.45
ETD_NONLINEAR_FACTOR = 6.0
#: the measured step of ``accurate`` (:func:`_step_check`, static start): half the rule's steps
#: are kept when halving them changes no output on the event's most active windows by more
#: than this share of its AC RMS (a tenth of the convergence test's 1e-4, the margin the rule
#: is calibrated for); otherwise the rule's count is run
ETD_CHECK_TOL = 1e-5
#: ... and the share of the rule's steps the check tries: half for linear springs, a third
#: for stiffness curves, whose rule has ETD_NONLINEAR_FACTOR's margin for harsh drives (with
#: the knot correction of :func:`vmast.shaking._etd.run_etd4` their error is fourth order in
#: the step, as the linear models' remainder)
ETD_CHECK_DIVISOR_CURVES = 3
#: the windows of that check: this many, each this many slowest decay times of the mount
#: system long (within the bounds in seconds), where the CM accelerations' second differences
#: are largest
ETD_CHECK_WINDOWS = 8
ETD_CHECK_DECAYS = 20.0
ETD_CHECK_WINDOW_S = (0.25, 4.0)
#: more automatic RK4 steps per sample than this means stiffness or damping far beyond a
#: powertrain mount's (PF 2.4: 13); refused rather than run for hours (``substeps=`` overrides)
MAX_AUTO_SUBSTEPS = 4096


@dataclass(frozen=True, eq=False)
class Simulation:
    """Raw result of :func:`simulate` (SI).

    ``outputs`` (n, n_out) in the layout of :mod:`vmast.shaking._kernels` (a transposed view
    of the kernels' (n_out, n) array, a channel per row; :func:`shake` converts it in place), ``states`` (n, 13),
    ``substeps`` RK4 steps per sample (1 for Heun), ``seconds`` wall time of the time loop
    (the step check's included), ``step_check`` what :func:`_step_check` measured (``None``:
    no check).
    """

    outputs: np.ndarray
    states: np.ndarray
    substeps: int
    seconds: float
    step_check: dict | None = None


def half_shaft_torque(event: ChannelSet, powertrain: PowertrainConfig) -> Channel | None:
    """The half-shaft torque about P's y axis [N·mm] from an event's channels.

    ``powertrain.half_shaft.scale_n_mm × Σ channels``; ``None`` when the powertrain file has no
    ``[half_shaft]`` section.

    Raises
    ------
    InputError
        If the event lacks one of the named channels.
    """
    hs = powertrain.half_shaft
    if hs is None:
        return None
    missing = [c for c in hs.channels if c not in event]
    if missing:
        raise InputError(
            f"event {event.name or ''}: no torque channel(s) {', '.join(map(repr, missing))} "
            f"(the powertrain file's half_shaft.channels); has {', '.join(event.names)}")
    chans = [event[c] for c in hs.channels]
    data = hs.scale_n_mm * np.sum([c.data for c in chans], axis=0)
    return Channel(name="+".join(hs.channels), units="N·mm", dt=chans[0].dt, data=data,
                   t0=chans[0].t0)


def _torque_si(torque: Channel) -> np.ndarray:
    """Half-shaft torque channel in N·m (units N·mm unless the channel says N·m / kN·m)."""
    u = torque.units.strip().replace(" ", "").replace("·", "").replace("*", "").replace(".", "")
    u = u.lower()
    if u in ("", "nmm"):
        f = MM
    elif u == "nm":
        f = 1.0
    elif u == "knm":
        f = 1e3
    else:
        raise InputError(f"torque channel {torque.name!r}: unknown units {torque.units!r} "
                         "(expected N·mm or N·m)")
    return torque.data * f


_STATUS = {
    kern.NONFINITE: "the state became non-finite",
    kern.DEFLECTION: f"a bushing deflection exceeded {MAX_DEFLECTION_M / MM:g} mm",
    kern.ROTATION: f"the powertrain pitch exceeded {MAX_PITCH_RAD / DEG:g}°",
}


def _high_frequency_model(model: ShakingModel) -> ShakingModel:
    """The model with each dynamic axis at its high-frequency rate and no internal states."""
    import dataclasses

    klin = model.klin.copy()
    for m, axes in model.dyn.axes.items():
        i = model.mounts.index(m)
        for ax, am in axes.items():
            klin[i, AXES.index(ax)] += (am.high_frequency_rate_n_per_mm()
                                        - am.static_rate_n_per_mm) * 1e3
    return dataclasses.replace(model, klin=klin, dyn=None)


def _fluid_rate(model: ShakingModel) -> float:
    """Largest ``√(k_h/m_h)``, ``c_h/m_h`` [1/s] of the hydromounts' fluid columns."""
    lam = 0.0
    for axes in model.dyn.axes.values():
        for am in axes.values():
            if am.hydro is not None:
                kh, mh, ch, _g = am.hydro
                lam = max(lam, math.sqrt(kh * 1e3 / mh), ch * 1e3 / mh)
    return lam


def relaxed_internal_states(model: ShakingModel, y: np.ndarray, frame0: np.ndarray,
                            chassis0: np.ndarray | None = None) -> np.ndarray:
    """The internal states of the dynamic mounts at rest in the pose ``y`` (13,) with the
    driven points at ``frame0`` (nm + nl, 3) [m]: Maxwell forces 0, sliders unloaded, the
    fluid at rest at the mount-frame deflection (the static equilibrium is the relaxed
    state)."""
    if not model.dyn.active:
        return np.zeros(0)
    dy, wk = model.work_arrays()
    npts = model.n_mounts + model.n_links
    aot.rhs(np.ascontiguousarray(y[:13], float), extend_frame(model, frame0[:npts], chassis0),
             np.zeros((npts + 1, 3)), 0.0, model.kernel_args(), dy, wk)
    F, D, FG = wk[0], wk[1], wk[3]
    mount_frames(model, FG, D, F)
    return model.dyn.relaxed_states(D)


def mount_frames(model: ShakingModel, FG: np.ndarray, D: np.ndarray, F: np.ndarray) -> None:
    """The mount-frame forces ``F = R_PMᵀ FG`` and deflections ``D`` (in P) → ``R_PMᵀ D``,
    in place, after one :func:`vmast.shaking._kernels.rhs` call (what the time loops' outputs
    do per sample; numpy here, nothing to compile for the few Python-side evaluations)."""
    rot = np.asarray(model.rotated, bool)
    F[:] = FG
    if rot.any():
        rt = np.swapaxes(model.rpm[rot], 1, 2)
        F[rot] = np.einsum("mij,mj->mi", rt, FG[rot])
        D[rot] = np.einsum("mij,mj->mi", rt, D[rot])


def spline_coefficients(x: np.ndarray, y: np.ndarray, out: np.ndarray) -> np.ndarray:
    """``scipy.interpolate.CubicSpline(x, y, axis=0).c`` (not-a-knot) of ``y`` (n, m),
    n ≥ 4, written into ``out`` (4, n − 1, m): scipy's own operations in its order, so
    bit-identical (tested), compiled (:func:`vmast.shaking._spline.spline_rows`: one pass
    for the slopes and the right-hand sides, LAPACK dgtsv's elimination along the rows, one
    pass for the coefficients) instead of scipy's generic handling, banded solve down
    strided columns and a dozen temporaries: a 200 s drive's nine columns in 11 ms instead
    of 33. Unevenly spaced knots whose elimination needs row interchanges (never a drive's):
    scipy's spline itself."""
    n = x.shape[0]
    if n < 4:
        raise InputError(f"the drive must have at least 4 samples, got {n}")
    if aot.spline_rows(x, y, out) != 0:
        out[...] = CubicSpline(x, y, axis=0).c
    return out


def _drive_spline(t: np.ndarray, cols: np.ndarray) -> np.ndarray:
    """The not-a-knot spline coefficients (4, n − 1, m) of the drive's columns ``cols``
    (n, m) (:func:`spline_coefficients`). Columns that are zero throughout (a frame side that
    does not rotate, no half-shaft torque) have a zero spline: only the others are solved
    for, as one slice when they are one run of columns."""
    n, m = cols.shape
    live = np.flatnonzero(np.any(cols != 0.0, axis=0))
    cd = np.zeros((4, n - 1, m))
    if live.size:
        lo, hi = int(live[0]), int(live[-1]) + 1
        if hi - lo == live.size:
            spline_coefficients(t, cols[:, lo:hi], cd[:, :, lo:hi])
        else:
            cd[:, :, live] = spline_coefficients(t, cols[:, live],
                                                 np.empty((4, n - 1, live.size)))
    return cd


def _dynamic_description(model: ShakingModel) -> dict:
    """Per dynamic mount and axis what it carries (``"2 Maxwell, 1 slip, hydro"``), for the
    summary and the job page; empty for a static model."""
    out: dict = {}
    for m, axes in model.dyn.axes.items():
        out[m] = {}
        for ax, am in axes.items():
            parts = [f"{len(am.maxwell)} Maxwell"] if am.maxwell else []
            parts += [f"{len(am.slip)} slip"] if am.slip else []
            if am.hydro is not None:
                parts.append("hydro" + (f" (gap {am.hydro[3]:g} mm)" if am.hydro[3] > 0 else ""))
            out[m][ax] = ", ".join(parts)
    return out


def auto_substeps(model: ShakingModel, dt: float, *, lin=None) -> int:
    """RK4 steps per sample interval so that |λ|max·h ≤ ``RK4_LAMBDA_H`` for the linearised
    system's fastest eigenvalue (undamped and damped) and at least 2."""
    lin = lin or linearise(model)
    lam_fluid = 0.0
    if model.dyn.active:
        # dynamic mounts: the instantaneous (high-frequency) rates k + Σk_i + Σk_j + k_h set
        # the fastest mode, not the static ones; the fluid columns have their own rates
        lin = linearise(_high_frequency_model(model), lin.equilibrium)
        lam_fluid = _fluid_rate(model)
    lam = max(float(np.max(np.abs(lin.state_eigenvalues()))), lam_fluid)
    return _rk4_steps(model, lam, dt)


def _rk4_steps(model: ShakingModel, lam: float, dt: float) -> int:
    """RK4 steps per sample for the fastest rate ``lam`` [1/s]; refused beyond
    ``MAX_AUTO_SUBSTEPS`` (a unit error)."""
    # a nonlinear curve may stiffen: allow a factor two on the stiffest rate
    if model.nonlinear:
        lam *= 2.0
    n = max(2, int(math.ceil(lam * dt / RK4_LAMBDA_H)))
    if n > MAX_AUTO_SUBSTEPS:
        raise ModelError(
            f"powertrain{' ' + repr(model.name) if model.name else ''}: the fastest mode of the mount system "
            f"(|λ| = {lam:.3g} 1/s, {lam / (2 * math.pi):.3g} Hz) would need {n} RK4 steps per "
            f"sample at {1 / dt:g} Hz (more than {MAX_AUTO_SUBSTEPS}): the stiffness or damping "
            "is far beyond a mount's for this mass and inertia; check the units "
            "(N/mm, N·s/mm, kg, kg·mm²) or pass substeps explicitly")
    return n


def integration_scheme(model: ShakingModel, method: str) -> str:
    """The time integrator behind ``method``: ``accurate`` is ETDRK4 (:mod:`._etd`) for
    models without dynamic mount states and RK4 for those (their history states follow the
    RK4 stages); ``rk4`` is always RK4, ``heun`` the thesis's scheme."""
    if method == "accurate":
        return "rk4" if model.dyn.active else "etdrk4"
    return method


def drive_rate(frame: np.ndarray, dt: float) -> float:
    """The drive's characteristic rate [1/s]: ``sqrt(Σ ẍ² / Σ ẋ²)`` over the driven points'
    positions ``frame`` (n, rows, 3) by finite differences (the velocity spectrum's RMS
    frequency × 2π; a 30 Hz band-limited drive ≈ 140/s, white displacement ≈ 900/s at 512 Hz)."""
    x = np.asarray(frame, float).reshape(frame.shape[0], -1)
    if x.shape[0] < 3:
        return 0.0
    v = np.diff(x, axis=0)
    a = np.diff(v, axis=0)
    sv = float(np.sum(v * v))
    return 0.0 if sv == 0.0 else math.sqrt(float(np.sum(a * a)) / sv) / dt


def auto_etd_substeps(model: ShakingModel, dt: float, frame: np.ndarray | None = None, *,
                      lin=None) -> int:
    """ETDRK4 steps per sample interval: ``ω h ≤ ETD_OMEGA_H`` (a sixth of that for models
    with stiffness curves, ``ETD_NONLINEAR_FACTOR``) with ω the larger of the fastest
    oscillating mode's |λ| and the drive's rate (:func:`drive_rate`); at least 1. The linear
    dynamics are exact at any step (the overdamped fast modes cost nothing): the step only
    has to follow the nonlinear remainder, which moves at the response's and the drive's
    frequencies. This is the count for harsh drives and for a start away from the static
    equilibrium (``init="undeflected"``, whose settling sweeps stiffness curves far into
    their nonlinear range: PF 2.4 nonlinear on a 30 Hz drive, 1.7e-6 of the AC RMS against
    RK4 at 64 steps); a static start first tries half of it (:func:`_step_check`)."""
    lin = lin or linearise(model)
    lam = lin.state_eigenvalues()
    # the same sanity bound as RK4's: rates that would need thousands of RK4 steps per
    # sample are a unit error (N/m typed as N/mm), refused rather than simulated
    _rk4_steps(model, float(np.max(np.abs(lam))), dt)
    osc = lam[np.abs(lam.imag) > 1e-9 * np.abs(lam)]
    omega = float(np.max(np.abs(osc))) if osc.size else 0.0
    if frame is not None:
        omega = max(omega, drive_rate(frame, dt))
    c = ETD_OMEGA_H / (ETD_NONLINEAR_FACTOR if model.nonlinear else 1.0)
    n = max(1, int(math.ceil(omega * dt / c)))
    if n > MAX_AUTO_SUBSTEPS:
        raise ModelError(
            f"powertrain{' ' + repr(model.name) if model.name else ''}: the fastest mode of the "
            f"mount system ({omega / (2 * math.pi):.3g} Hz) would need {n} ETDRK4 steps per "
            f"sample at {1 / dt:g} Hz (more than {MAX_AUTO_SUBSTEPS}): the stiffness is far "
            "beyond a mount's for this mass and inertia; check the units (N/mm, N·s/mm, kg, "
            "kg·mm²) or pass substeps explicitly")
    return n


def check_window_s(lin) -> float:
    """Length [s] of the windows of the step check (:func:`_step_check`):
    ``ETD_CHECK_DECAYS`` slowest decay times of the linearised mount system, within
    ``ETD_CHECK_WINDOW_S``."""
    lam = lin.state_eigenvalues()
    slow = float(np.min(np.abs(lam.real)))
    lo, hi = ETD_CHECK_WINDOW_S
    return hi if slow <= 0.0 else min(hi, max(lo, ETD_CHECK_DECAYS / slow))


def _velocity(x: np.ndarray, dt: float) -> np.ndarray:
    """``np.gradient(x, dt, axis=0, edge_order=2)`` of ``x`` (n, ...), n ≥ 3: numpy's
    operations in its order, so bit-identical (tested), written into one array without its
    temporaries (a sixth of its time on a 200 s drive)."""
    v = np.empty_like(x)
    mid = v[1:-1]
    np.subtract(x[2:], x[:-2], out=mid)
    np.divide(mid, 2.0 * dt, out=mid)
    # second-order one-sided differences at the ends (numpy's coefficients)
    v[0] = -1.5 / dt * x[0] + 2.0 / dt * x[1] + -0.5 / dt * x[2]
    v[-1] = 0.5 / dt * x[-3] + -2.0 / dt * x[-2] + 1.5 / dt * x[-1]
    return v


def simulate(model: ShakingModel, frame: np.ndarray, y0: np.ndarray, dt: float, *,
             method: str = "accurate", torque: np.ndarray | None = None,
             substeps: int | None = None, progress: Callable[[float, str], None] | None = None,
             chunk_samples: int = 1 << 14,
             chassis_rotation: np.ndarray | None = None,
             step_check: float | None = None, _frame_ext: np.ndarray | None = None) -> Simulation:
    """Integrate the model for driven-point positions ``frame`` (n, nm + nl, 3) [m, G] from
    ``y0``.

    Parameters
    ----------
    model : ShakingModel
    frame : (n_samples, n_mounts + n_links, 3) array [m]
        Absolute positions in G at the samples of the mounts' frame-side points, then of the
        links' chassis ends.
    y0 : (13,) array
        Initial state (see :mod:`vmast.shaking._kernels`).
    dt : float [s]
        Sample interval.
    method : {"accurate", "heun", "rk4"}
    torque : (n_samples,) array [N·m], optional
        Half-shaft torque about P's y axis.
    substeps : int, optional
        Steps per sample interval (``accurate``: ETDRK4, default :func:`auto_etd_substeps`;
        ``rk4``: default :func:`auto_substeps`).
    progress : callable(fraction, message), optional
        Called between compiled chunks of ``chunk_samples`` samples.
    chassis_rotation : (n_samples, 3) array [rad], optional
        Rotation vector of the frame side, the reference of rotational bushings (default:
        not rotating, the thesis).
    step_check : float, optional
        ETDRK4 only (``substeps`` ≥ 2): first run at half of ``substeps`` and keep that when
        halving it changes no output on the event's most active windows of this length [s] by
        more than ``ETD_CHECK_TOL`` of its AC RMS (:func:`_step_check`); otherwise run at
        ``substeps``.

    Raises
    ------
    ModelError
        If the simulation diverges (non-finite state, deflection beyond 100 mm, pitch beyond
        60°).
    """
    nm = model.n_mounts
    npts = nm + model.n_links
    if _frame_ext is not None and frame.base is _frame_ext and _frame_ext.shape[1:] == (
            npts + 1, 3):
        # (shake(): the frame already is the driven-point rows of the extended array)
        ext = _frame_ext
        n = ext.shape[0]
    else:
        frame = np.ascontiguousarray(frame, float)
        n = frame.shape[0]
        if frame.shape != (n, npts, 3):
            raise InputError(f"frame positions must have shape (n, {npts}, 3), got "
                             f"{frame.shape}")
        ext = None
    if n < 4:
        raise InputError(f"the drive must have at least 4 samples, got {n}")
    mh = np.zeros(n) if torque is None else np.ascontiguousarray(torque, float)
    # (n, npts + 1, 3): the driven points, then the frame side's rotation vector
    if ext is None:
        ext = np.zeros((n, npts + 1, 3))
        ext[:, :npts] = frame
    if chassis_rotation is not None:
        ext[:, npts] = np.asarray(chassis_rotation, float).reshape(n, 3)
    frame = ext
    n_out = kern.n_outputs(nm, model.n_links)
    # a channel per row (the kernels write a sample's outputs as a column): packaging the
    # results takes the rows as they are. Rows n_out apart in memory by a multiple of 4 KiB
    # would put a sample's writes into one L1 cache set: the row stride is 512 k + 8 doubles
    ld = n + (-n) % 512 + 8
    out = np.empty((n_out, ld))[:, :n]
    y0 = np.ascontiguousarray(y0, float)
    if y0.shape[0] == 13 and model.dyn.active:
        y0 = np.concatenate([y0, relaxed_internal_states(
            model, y0, frame[0, :npts], None if chassis_rotation is None
            else np.asarray(chassis_rotation, float).reshape(n, 3)[0])])
    if y0.shape[0] != model.n_states:
        raise InputError(f"the initial state must have {model.n_states} elements, got "
                         f"{y0.shape[0]}")
    states = np.empty((n, model.n_states))
    args = model.kernel_args(dynamic=True)
    prog = progress or (lambda f, m: None)
    # the time loop runs compiled, in chunks so that progress can be reported between them;
    # each chunk starts from the state recorded at the last sample of the previous one, so
    # chunking does not change the result
    chunk = max(int(chunk_samples), 16)
    bounds = list(range(0, n - 1, chunk)) + [n - 1]
    if method == "heun":
        vf = _velocity(frame, dt)
        nsub = 1
    elif method in ("accurate", "rk4"):
        t = np.arange(n) * dt
        cd = _drive_spline(t, frame.reshape(n, 3 * (npts + 1)))
        ct = _drive_spline(t, mh.reshape(n, 1)).reshape(4, n - 1)
        scheme = integration_scheme(model, method)
        nsub = int(substeps) if substeps is not None else (
            # the driven points only (frame's last row is now the rotation), as shake() does
            auto_etd_substeps(model, dt, frame[:, :npts]) if scheme == "etdrk4"
            else auto_substeps(model, dt))
        if nsub < 1:
            raise InputError(f"substeps must be at least 1, got {substeps!r}")
        if scheme == "etdrk4":
            # linearised about the initial state and the drive's first sample (cd[3, 0] is
            # the spline's value, cd[2, 0] its slope there)
            xref = cd[3, 0].reshape(npts + 1, 3)
            vref = cd[2, 0].reshape(npts + 1, 3)
            mref = float(ct[3, 0])
    else:
        raise InputError(f"method must be one of {', '.join(METHODS)}, got {method!r}")
    t_start = _time.perf_counter()
    check = None
    # one BLAS thread for the time loops: the ETD pass's forcing products (a few ms apart,
    # between the kernel's chunks) would wake OpenBLAS's other threads each time, which then
    # spin on the other cores while the single-threaded kernel runs (blas_one_thread)
    with blas_one_thread():
        if method == "heun":
            status, k = _chunks(bounds, y0, dt, prog, lambda y, a, b: aot.run_heun(
                y, frame[a:b + 1], vf[a:b + 1], mh[a:b + 1], float(dt), args, MAX_DEFLECTION_M,
                MAX_PITCH_RAD, out[:, a:b + 1], states[a:b + 1]), states)
        elif scheme == "etdrk4":
            full = nsub
            if step_check is not None and nsub >= 2:
                nsub = max(1, nsub // (ETD_CHECK_DIVISOR_CURVES if model.nonlinear else 2))
            # the Jacobians once, for every step size this shake sets up
            lin = etd_linearise(model, y0, xref, vref, mref)
            etd = etd_setup(lin, dt, nsub)
            # the drive's coefficients that are not zero throughout: the forcing products' columns
            cols = etd.columns(cd, ct)

            def etd_pass(setup, fprog):
                forcing = setup.forcing(cd, ct, cols)
                fbuf = np.empty((forcing.BLOCK, setup.nsub, 6, y0.shape[0]))
                return _chunks(bounds, y0, dt, fprog, lambda y, a, b: _etd_span(
                    setup, lambda a2, b2: forcing.rows(a2, b2, fbuf), forcing.BLOCK, y, a, b, cd,
                    ct, dt, args, out, states, 0), states)
            status, k = etd_pass(etd, (lambda f, m: prog(0.97 * f, m)) if nsub < full else prog)
            if nsub < full:
                fine = etd_setup(lin, dt, 2 * nsub)
                check = (_step_check(fine, cd, ct, dt, args, out, states, step_check, nm, cols)
                         if status == kern.OK else {"max_change": math.inf})
                check["substeps_tried"] = nsub
                if check["max_change"] <= ETD_CHECK_TOL:
                    prog(1.0, f"{(n - 1) * dt:.1f} s of {(n - 1) * dt:.1f} s")
                else:
                    nsub = full
                    setup = fine if full == 2 * check["substeps_tried"] else etd_setup(lin, dt, full)
                    status, k = etd_pass(setup, lambda f, m: prog(
                        0.97 + 0.03 * f, f"{m} (again at {full} steps per sample)"))
        else:
            status, k = _chunks(bounds, y0, dt, prog, lambda y, a, b: aot.run_rk4(
                y, np.ascontiguousarray(cd[:, a:b, :]), np.ascontiguousarray(ct[:, a:b]),
                float(dt), nsub, args, MAX_DEFLECTION_M, MAX_PITCH_RAD, out[:, a:b + 1],
                states[a:b + 1]), states)
    seconds = _time.perf_counter() - t_start
    if status != kern.OK:
        raise ModelError(
            f"the shaking simulation diverged at t = {k * dt:.4f} s (sample {k}): "
            f"{_STATUS.get(status, 'unknown failure')} (method {method!r}); check the "
            "powertrain's stiffness, damping and mass, and the drive file's amplitude")
    return Simulation(outputs=out.T, states=states, substeps=nsub, seconds=seconds,
                      step_check=check)


def _chunks(bounds, y0, dt, prog, run, states):
    """Run ``run(y, a, b)`` (a time loop over the samples a..b from the state y at a,
    returning (status, sample index relative to a)) chunk by chunk, each from the state
    recorded at the previous chunk's last sample (so chunking does not change a bit),
    reporting progress in between; (status, absolute sample index)."""
    y = y0
    end = bounds[-1]
    for a, b in zip(bounds[:-1], bounds[1:], strict=True):
        status, k = run(y, a, b)
        if status != kern.OK:
            return status, k + a
        y = states[b].copy()
        prog(b / end, f"{b * dt:.1f} s of {end * dt:.1f} s")
    return kern.OK, end + 1


def _etd_span(setup, rows, fb, y, a, b, cd, ct, dt, args, out, states, off):
    """ETDRK4 over the samples a..b (segments a..b-1) from the state y at sample a, by the
    blocks of ``fb`` segments of the forcing terms ``rows(a2, b2)`` (each consumed right after
    its product, while it is still in the cache), into ``out[:, a - off:b - off + 1]`` and
    ``states[a - off:b - off + 1]``; (status, sample index relative to a)."""
    a2 = a
    while a2 < b:
        b2 = min(b, (a2 // fb + 1) * fb)
        status, k = aot.run_etd4(
            y, setup.yref, np.ascontiguousarray(cd[:, a2:b2, :]),
            np.ascontiguousarray(ct[:, a2:b2]), float(dt), setup.nsub, args, setup.m2t,
            setup.qmt, setup.m4t, setup.amt, rows(a2, b2), MAX_DEFLECTION_M,
            MAX_PITCH_RAD, out[:, a2 - off:b2 - off + 1], states[a2 - off:b2 - off + 1])
        if status != kern.OK:
            return status, k + a2 - a
        y = states[b2 - off].copy()
        a2 = b2
    return kern.OK, b - a + 1


def _step_check(fine, cd, ct, dt, args, out, states, window_s, nm, columns) -> dict:
    """How much halving the step changes the outputs ``out`` (n_out, n) of an ETDRK4 run:
    on the ``ETD_CHECK_WINDOWS`` windows of ``window_s`` seconds where the second
    differences of the CM's accelerations (relative to their AC RMS) are largest (``nm``
    mounts: the rows of the kernels' output layout), the window of the largest mount
    deflection and the last window (to the drive's end), each run again with the
    ``fine`` setup (twice the steps) from the run's own state at the window's start. The
    mount system forgets within a few decay times (the windows are many of them long), so a
    window's change is the step's whole error there (``columns``: the drive's forcing
    columns, :meth:`vmast.shaking.etd.EtdSetup.columns`). Returns ``max_change`` (the largest
    |change| of a channel relative to its AC RMS over the whole run), the worst channel's row
    and the windows' starts [s]."""
    n = out.shape[1]
    L = max(1, min(n - 3, int(round(window_s / dt))))
    # each channel's AC RMS in two passes without temporaries (Σx, Σx²: the channels' means
    # are a few times their AC RMS at most, far from cancelling in float64)
    mean = out.sum(axis=1) / n
    ac = np.sqrt(np.maximum(np.einsum("ij,ij->i", out, out) / n - mean * mean, 0.0))
    live = np.flatnonzero(ac > 1e-6 * np.abs(mean))
    # per window, the largest second difference of the CM's accelerations (linear and
    # angular: a fourth difference of the motion) relative to its AC RMS
    c0 = 9 * nm + 3
    nwin = (n - 3) // L
    x = out[c0:c0 + 6, :nwin * L + 2]
    d2 = x[:, 2:] - x[:, 1:-1]
    d2 -= x[:, 1:-1]
    d2 += x[:, :-2]
    np.abs(d2, out=d2)
    d2 /= np.maximum(ac[c0:c0 + 6, None], 1e-300)
    act = d2.reshape(6, nwin, L).max(axis=(0, 2))
    # the most active windows (roughest motion), ...
    pick = set(np.argsort(-act, kind="stable")[:ETD_CHECK_WINDOWS].tolist())
    # ... the window of the largest deflection of any mount (relative to its AC RMS), where
    # stiffness curves are furthest into their nonlinear range, and the last one, which runs
    # on to the drive's end (where the drive's spline has its end conditions: on short harsh
    # drives the largest error of a step can be in its last samples)
    big, at = -1.0, 0
    for r in range(3 * nm, 6 * nm):
        if ac[r] > 0.0:
            dev = np.abs(out[r, :nwin * L] - mean[r])
            j = int(np.argmax(dev))
            if dev[j] / ac[r] > big:
                big, at = float(dev[j] / ac[r]), j
    pick.add(at // L)
    pick.add(nwin - 1)
    pick = sorted(pick)
    # the windows' forcing terms straight from their segments (the check needs no blocks),
    # with the drive's columns
    fbuf = np.empty((L + 2, fine.nsub, 6, states.shape[1]))
    cols = columns.on(fine)

    def rows(a2, b2):
        return fine.forcing_terms(cd[:, a2:b2], ct[:, a2:b2], out=fbuf[:b2 - a2],
                                  columns=cols)
    lw = n - (nwin - 1) * L      # the last window's samples (L + 1 to 2 L + 3)
    ld = lw + (-lw) % 512 + 8
    o2 = np.empty((out.shape[0], ld))
    s2 = np.empty((lw, states.shape[1]))
    worst, row = 0.0, -1
    starts = []
    for i in pick:
        a = int(i) * L
        b = n - 1 if i == nwin - 1 else a + L
        starts.append(a * dt)
        status, _ = _etd_span(fine, rows, L, states[a].copy(), a, b, cd, ct, dt, args, o2, s2,
                              a)
        if status != kern.OK:
            return {"max_change": math.inf, "row": -1, "window_starts_s": starts,
                    "window_s": L * dt}
        ch = np.max(np.abs(o2[live, :b - a + 1] - out[live, a:b + 1]), axis=1) / ac[live]
        j = int(np.argmax(ch))
        if ch[j] > worst:
            worst, row = float(ch[j]), int(live[j])
    return {"max_change": worst, "row": row, "window_starts_s": starts, "window_s": L * dt}


@dataclass(frozen=True, eq=False)
class ShakeResult:
    """Result of :func:`shake`.

    Attributes
    ----------
    loads : ChannelSet
        ``F_<m>_<axis>`` [N] and ``defl_<m>_<axis>`` [mm], in P, static preload included
        (and ``M_<m>_<axis>`` [N·mm] when a bushing has rotational stiffness or damping).
    motion : ChannelSet
        ``roll, pitch, yaw`` [deg]; ``cm_a_x..z`` [mm/s²]; ``cm_alpha_x..z`` [deg/s²];
        ``acc_<m>_<axis>`` [mm/s²]; P frame, accelerations without gravity.
    summary : dict
        JSON-able: per-channel max/min/RMS, method, initial state, static equilibrium,
        settings, versions, timing.
    states : (n, 13) array
        SI state history (x [m], quaternion, v [m/s], ω [rad/s]; see ``docs/shaking.md``).
    """

    loads: ChannelSet
    motion: ChannelSet
    summary: dict
    states: np.ndarray


def chassis_rotation(model: ShakingModel, frame: np.ndarray) -> np.ndarray:
    """Rotation vector [rad] of the rigid motion best fitting the frame-side points.

    Per sample, the least-squares rotation (Kabsch) taking the bushing locations to the
    frame-side positions ``frame[:, :nm]`` (n, nm(+ nl), 3) [m]; the reference of rotational bushings with
    ``rotational_reference = "chassis"``.

    Raises
    ------
    ModelError
        With fewer than three non-collinear mounts (the rotation is undetermined).
    """
    p0 = model.frame0 - model.frame0.mean(axis=0)
    sv = np.linalg.svd(p0, compute_uv=False)
    if p0.shape[0] < 3 or sv[1] < 1e-6 * max(sv[0], 1e-300):
        raise ModelError(
            "rotational_reference = 'chassis' needs at least three non-collinear mounts to "
            f"determine the frame-side rotation; the powertrain has {p0.shape[0]}")
    # the mounts' frame-side points are frame's first n_mounts (centred in the kernel)
    return _best_rotation(p0, frame)


def _best_rotation(p0: np.ndarray, q: np.ndarray) -> np.ndarray:
    """Rotation vectors (n, 3) of the proper rotations R minimising Σ |R p0_i − q_n,i|² for
    the centred point set ``p0`` (m, 3) and the first m points of each sample of ``q``
    (n, ≥ m, 3) (centred in the kernel): Horn's quaternion method, compiled
    (:func:`vmast.shaking._rotfit.best_rotations`, Theobald's QCP): the same optimum as the
    SVD (Kabsch) to round-off, in one pass per sample (a 200 s drive: 10 ms; 36 ms as the
    vectorised numpy of before, 49 ms with scipy's rotation vectors)."""
    out = np.empty((q.shape[0], 3))
    best_rotations(np.ascontiguousarray(p0, float), np.ascontiguousarray(q, float), out)
    return out


def _drive_frame(drive: ChannelSet, model: ShakingModel, *,
                 extended: bool = False) -> np.ndarray:
    """Absolute driven-point positions (n, nm + nl, 3) [m] from the drive's channels: the
    mounts' ``<m>_x, _y, _z`` and the links' chassis points ``<point>_x, _y, _z`` [mm].
    ``extended``: (n, nm + nl + 1, 3), the last row zero (the time loops' layout, its last
    row the frame side's rotation: :func:`simulate` then takes it as it is, without a copy)."""
    missing = [f"{m}_{a}" for m in model.mounts for a in AXES if f"{m}_{a}" not in drive]
    if missing:
        raise InputError(
            f"drive {drive.name or ''}: lacks channel(s) {', '.join(missing)} for the "
            f"powertrain's mounts {', '.join(model.mounts)}; has {', '.join(drive.names)}")
    for lname, pt in zip(model.links, model.link_points, strict=True):
        lmiss = [f"{pt}_{a}" for a in AXES if f"{pt}_{a}" not in drive]
        if lmiss:
            raise InputError(
                f"drive {drive.name or ''}: link {lname!r} follows chassis point {pt!r}, but "
                f"the drive has no channel(s) {', '.join(lmiss)} [mm]; write them with "
                f"`vmast drivefile` from a vehicle file with [locations.{pt}]; has "
                f"{', '.join(drive.names)}")
    n = drive.n
    points = list(model.mounts) + list(model.link_points)
    chans = [drive[f"{m}_{ax}"] for m in points for ax in AXES]
    # the channels as rows first (sequential copies, each row scaled and offset while it is
    # in cache: the same x · MM + point0 as before), then one transposed copy into the
    # (n, points, 3) layout, instead of a strided column write per channel and two
    # broadcast passes over the whole array
    rows = np.array([ch.data for ch in chans], dtype=float)
    # one finiteness check for the whole drive: a sum is finite only if every sample is (a
    # finite sum that overflows only sends it to the channel-by-channel checks below, in
    # their order, units first, which name the failing channel)
    if (not all(ch.units.strip().lower() in ("mm", "") for ch in chans)
            or not math.isfinite(float(np.add.reduce(rows, axis=None)))):
        for ch in chans:
            if ch.units.strip().lower() not in ("mm", ""):
                raise InputError(f"drive channel {ch.name!r}: units {ch.units!r}, expected mm")
            ch.check_finite(drive.name or None)
    p0 = model.points0.reshape(-1)
    for j in range(rows.shape[0]):
        r = rows[j]
        r *= MM
        r += p0[j]
    k = len(points)
    disp = np.empty((n, k + extended, 3))
    disp[:, :k] = rows.T.reshape(n, k, 3)
    disp[:, k:] = 0.0
    return disp


def _versions() -> dict:
    import numba
    import scipy

    from vmast import __version__
    return {"vmast": __version__, "numpy": np.__version__, "scipy": scipy.__version__,
            "numba": numba.__version__, "python": platform.python_version()}


def shake(drive: ChannelSet, powertrain: PowertrainConfig, *, method: str = "accurate",
          init: str = "static", torque: Channel | None = None, substeps: int | None = None,
          progress: Callable[[float, str], None] | None = None) -> ShakeResult:
    """Simulate the powertrain on its bushings driven by a drive file.

    Parameters
    ----------
    drive : ChannelSet
        Frame-side displacements ``<mount>_x/y/z`` [mm], global, from the initial positions.
    powertrain : PowertrainConfig
    method : {"accurate", "heun", "rk4"}
        ``accurate`` (default): ETDRK4 on cubic-spline interpolants of the drive (exact linear
        part, automatic steps; RK4 for models with dynamic mounts); ``rk4``: classical RK4 on
        the same interpolants, automatic sub-steps; ``heun``: the thesis's ODE2 at the sample
        step.
    init : {"static", "undeflected"}
        ``static`` (default): at rest at the static equilibrium for the drive's first sample;
        ``undeflected``: at rest with all bushings undeflected (the thesis).
    torque : Channel, optional
        Half-shaft torque about P's y axis [N·mm, or N·m if its units say so], sampled like
        the drive.
    substeps : int, optional
        Override of the automatic step count (``accurate`` and ``rk4``).
    progress : callable(fraction, message), optional

    Returns
    -------
    ShakeResult

    Raises
    ------
    InputError
        Missing drive channels, torque at another rate or length, unknown method/init.
    ModelError
        No static equilibrium, or the simulation diverged.
    """
    if method not in METHODS:
        raise InputError(f"method must be one of {', '.join(METHODS)}, got {method!r}")
    if init not in INITS:
        raise InputError(f"init must be one of {', '.join(INITS)}, got {init!r}")
    prog = progress or (lambda f, m: None)
    model = build_model(powertrain)
    # the driven points, in the time loops' layout (a last row for the frame side's rotation)
    ext = _drive_frame(drive, model, extended=True)
    frame = ext[:, :model.n_mounts + model.n_links]
    dt, n = drive.dt, drive.n
    nm = model.n_mounts
    mh = None
    if torque is not None:
        if abs(torque.dt - dt) > 1e-6 * dt:
            raise InputError(
                f"torque channel {torque.name!r} is sampled at {torque.fs:g} Hz but the drive "
                f"at {drive.fs:g} Hz: resample one of them")
        if torque.n != n:
            raise InputError(
                f"torque channel {torque.name!r} has {torque.n} samples but the drive has {n}")
        torque.check_finite()
        mh = _torque_si(torque)
    prog(0.0, "static equilibrium")
    m0 = 0.0 if mh is None else float(mh[0])
    chassis = None
    has_rot = bool(np.any(model.krot) or np.any(model.crot))
    if powertrain.rotational_reference == "chassis" and has_rot:
        chassis = chassis_rotation(model, frame)
    # how far the frame side turns (the rigid rotation fitted to the drive's frame-side
    # points): with the "fixed" reference this rotation twists the rotational bushings
    frame_rot_peak = None
    if has_rot:
        fitted = chassis
        if fitted is None:
            try:
                fitted = chassis_rotation(model, frame)
            except ModelError:        # fewer than three non-collinear mounts
                fitted = None
        if fitted is not None:
            frame_rot_peak = float(np.max(np.linalg.norm(fitted - fitted[0], axis=1)) / DEG)
    c0 = None if chassis is None else chassis[0]
    eq = static_equilibrium(model, frame=frame[0], torque=m0, chassis_rotation=c0)
    if init == "static":
        y0 = state_from_pose(model, eq.x, eq.rotvec)
    else:
        # undeflected (thesis): at rest, unrotated, the powertrain-side points on the
        # frame-side ones (exactly so when the drive starts at zero or with a common offset;
        # otherwise the mean offset of the first sample is used)
        y0 = state_from_pose(model, model.cm0 + (frame[0, :nm] - model.frame0).mean(axis=0),
                             np.zeros(3))
    substeps_used = None
    check_s = None
    if method in ("accurate", "rk4"):
        lin = linearise(model, eq, frame=frame[0], torque=m0, chassis_rotation=c0)
        etd = integration_scheme(model, method) == "etdrk4"
        substeps_used = substeps or (
            auto_etd_substeps(model, dt, frame, lin=lin)
            if etd else auto_substeps(model, dt, lin=lin))
        if etd and not substeps and init == "static":
            check_s = check_window_s(lin)
    prog(0.05, f"integrating ({method})")
    sim = simulate(model, frame, y0, dt, method=method, torque=mh, substeps=substeps_used,
                   progress=lambda f, msg: prog(0.05 + 0.85 * f, msg),
                   chassis_rotation=chassis, step_check=check_s, _frame_ext=ext)
    prog(0.9, "outputs")
    return _package(drive, model, sim, eq, method=method, init=init, torque=torque,
                    progress=prog, chassis0=c0,
                    reference=powertrain.rotational_reference, frame_rot_peak=frame_rot_peak)


_INTEGRATORS = {
    "etdrk4": "ETDRK4 (exponential, exact linear part) on cubic-spline drive interpolation",
    "rk4": "RK4 on cubic-spline drive interpolation",
    "heun": "Heun (ODE2) at the sample step, 3-point velocities",
}


def _check_summary(check: dict | None, row_names: dict) -> dict | None:
    """The summary's account of the step check (:func:`_step_check`), or ``None``."""
    if check is None:
        return None
    tried = check["substeps_tried"]
    kept = check["max_change"] <= ETD_CHECK_TOL
    return {
        "substeps_tried": tried, "kept": kept, "checked_against": 2 * tried,
        "max_change_of_ac_rms": (None if not math.isfinite(check["max_change"])
                                 else check["max_change"]),
        "worst_channel": row_names.get(check.get("row", -1)),
        "tolerance": ETD_CHECK_TOL,
        "windows": len(check.get("window_starts_s", ())),
        "window_s": check.get("window_s"),
        "window_starts_s": list(check.get("window_starts_s", ())),
    }


def _package(drive, model, sim, eq, *, method, init, torque, progress, chassis0,
             reference, frame_rot_peak=None) -> ShakeResult:
    # each channel is a contiguous row of the kernels' (n_out, n) array (sim.outputs is its
    # transposed view): the Channels are views of the rows, converted in place, by block
    out = sim.outputs.T
    dt, t0 = drive.dt, drive.t0
    names = model.mounts
    nm = len(names)
    has_rot = bool(np.any(model.krot) or np.any(model.crot))
    # column blocks of the kernel's output row (vmast.shaking._kernels): F, δ, T (3 nm each),
    # roll/pitch/yaw, CM acceleration, angular acceleration (3 each), mount-point
    # accelerations, forces in P (3 nm each), link forces, link length changes (nl each)
    c_defl, c_torque, c_euler = 3 * nm, 6 * nm, 9 * nm
    c_acc = c_euler + 9
    c_fg = c_acc + 3 * nm
    c_link = c_fg + 3 * nm
    nl = len(model.links)
    # SI → the channels' units: each row is divided by its scale in place right before its
    # statistics below (one pass over a row while it is in cache; rows that are no channel,
    # such as the torques without rotational bushings, are left alone)
    scale = np.ones(out.shape[0])
    for lo, hi, sc in ((c_defl, c_defl + 3 * nm, MM), (c_torque, c_euler, MM),
                       (c_euler, c_euler + 3, DEG), (c_euler + 3, c_euler + 6, MM),
                       (c_euler + 6, c_acc, DEG), (c_acc, c_fg, MM),
                       (c_link + nl, c_link + 2 * nl, MM)):
        scale[lo:hi] = sc
    # name → (row of out, units)
    cols = {}
    mount_axes = [(m, a) for m in names for a in AXES]
    for j, (m, a) in enumerate(mount_axes):
        cols[f"F_{m}_{a}"] = (j, "N")
    for j, (m, a) in enumerate(mount_axes):
        cols[f"defl_{m}_{a}"] = (c_defl + j, "mm")
    if has_rot:
        for j, (m, a) in enumerate(mount_axes):
            cols[f"M_{m}_{a}"] = (c_torque + j, "N·mm")
    mot = {}
    for j, k in enumerate(("roll", "pitch", "yaw")):
        mot[k] = (c_euler + j, "deg")
    for j, a in enumerate(AXES):
        mot[f"cm_a_{a}"] = (c_euler + 3 + j, "mm/s²")
    for j, a in enumerate(AXES):
        mot[f"cm_alpha_{a}"] = (c_euler + 6 + j, "deg/s²")
    for j, (m, a) in enumerate(mount_axes):
        mot[f"acc_{m}_{a}"] = (c_acc + j, "mm/s²")
    # forces in P: only when a mount frame is inclined (otherwise they equal F_<m>_<axis>)
    inclined = bool(np.any(model.rotated))
    if inclined:
        for j, (m, a) in enumerate(mount_axes):
            cols[f"Fg_{m}_{a}"] = (c_fg + j, "N")
    for j, lk in enumerate(model.links):
        cols[f"F_{lk}"] = (c_link + j, "N")
    for j, lk in enumerate(model.links):
        cols[f"L_{lk}"] = (c_link + nl + j, "mm")
    base = drive.name or "drive"
    chan_stats = {}
    sq = np.empty(drive.n)      # the squares, one channel at a time into one array
    sets = []
    for group in (cols, mot):
        chans = []
        for k, (row, u) in group.items():
            d = out[row]
            if scale[row] != 1.0:
                np.divide(d, scale[row], out=d)
            np.multiply(d, d, out=sq)
            # np.mean's own sum and division (bit-identical), without an array per channel
            chan_stats[k] = {"units": u, "max": float(d.max()), "min": float(d.min()),
                             "rms": float(np.sqrt(np.add.reduce(sq) / d.size))}
            chans.append(Channel(name=k, units=u, dt=dt, data=d, t0=t0))
        sets.append(chans)
    loads = ChannelSet(sets[0], name=f"{base}_loads")
    motion = ChannelSet(sets[1], name=f"{base}_motion")
    # static preload at the equilibrium (first sample's frame positions)
    y_eq = state_from_pose(model, eq.x, eq.rotvec)
    dy, wk = model.work_arrays()
    F, D, FG, LO = wk[0], wk[1], wk[3], wk[4]
    points = list(names) + list(model.link_points)
    xf0 = model.points0 + np.array([[drive[f"{m}_{a}"].data[0] for a in AXES]
                                    for m in points]).reshape(-1, 3) * MM
    mh0 = 0.0 if torque is None else float(_torque_si(torque)[0])
    npts = len(points)
    aot.rhs(y_eq, extend_frame(model, xf0, chassis0), np.zeros((npts + 1, 3)), mh0,
             model.kernel_args(), dy, wk)
    mount_frames(model, FG, D, F)
    euler = Rotation.from_rotvec(eq.rotvec).as_euler("ZYX") / DEG  # yaw, pitch, roll
    static = {
        "cm_mm": (eq.x / MM).tolist(),
        "sag_mm": ((eq.x - model.cm0) / MM).tolist(),
        "roll_deg": float(euler[2]), "pitch_deg": float(euler[1]), "yaw_deg": float(euler[0]),
        "newton_iterations": eq.iterations,
        "residual": eq.residual,
        "force_n": {m: F[i].tolist() for i, m in enumerate(names)},
        "deflection_mm": {m: (D[i] / MM).tolist() for i, m in enumerate(names)},
    }
    if inclined:
        static["force_powertrain_frame_n"] = {m: FG[i].tolist() for i, m in enumerate(names)}
    if model.n_links:
        static["link_force_n"] = {lk: float(LO[j, 0]) for j, lk in enumerate(model.links)}
        static["link_length_change_mm"] = {lk: float(LO[j, 1] / MM)
                                           for j, lk in enumerate(model.links)}
    summary = {
        "drive": drive.name,
        "powertrain": model.name,
        "method": method,
        "initial_state": init,
        "static_equilibrium": static,
        "settings": {
            "method": method, "init": init,
            "integrator": _INTEGRATORS[integration_scheme(model, method)],
            "substeps_per_sample": sim.substeps,
            "step_s": dt / sim.substeps,
            "step_check": _check_summary(sim.step_check,
                                         {row: k for k, (row, _) in (cols | mot).items()}),
            "fs_hz": 1.0 / dt, "n_samples": drive.n, "duration_s": drive.n * dt,
            "gravity_m_per_s2": model.gravity,
            "half_shaft_torque": None if torque is None else torque.name,
            "max_deflection_mm": MAX_DEFLECTION_M / MM,
            "rotational_reference": reference,
            "frame_side_rotation_peak_deg": frame_rot_peak,
        },
        "channels": chan_stats,
        "dynamic_mounts": _dynamic_description(model),
        "runtime_s": sim.seconds,
        "versions": _versions(),
    }
    progress(1.0, "done")
    return ShakeResult(loads=loads, motion=motion, summary=summary, states=sim.states)
