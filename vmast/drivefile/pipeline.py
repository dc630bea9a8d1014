"""Drive-file generation: accelerations of N chassis accelerometers → global mount displacements.

:func:`make_drive_file` runs the steps of ``docs/drivefile.md`` (thesis Chapter 4 and the
corrected method) with the ``thesis`` or ``accurate`` parameters and returns a
:class:`DriveFileResult`. SI inside; mm, g and degrees at the boundary.
"""

from __future__ import annotations

import hashlib
import time
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from vmast.config.params import DriveFileParams, params_for_preset
from vmast.config.vehicle import VehicleConfig
from vmast.drivefile import signal as sg
from vmast.drivefile.kinematics import (
    angle_terms,
    body_rates,
    euler_rates,
    heun_euler,
    place,
    rotate,
    rotate_blocks,
    rotation_matrices,
)
from vmast.drivefile.rigid import centripetal, distance_changes, project, rigid_fit
from vmast.errors import ConfigError, InputError, ModelError
from vmast.io.channel import Channel, ChannelSet

__all__ = ["DriveFileResult", "make_drive_file", "G0"]

#: standard gravity [m/s²]
G0 = 9.80665
_UNIT_SCALE = {"g": G0, "mm/s^2": 1e-3, "m/s^2": 1.0}

ProgressFn = Callable[[float, str], None]

THESIS_ERROR_NOTE = (
    "Eq. 4.9 compares only RMS values of the reproduced and measured accelerations; it "
    "ignores phase and frequency content and scores the thesis recipe better than far more "
    "accurate drive files. It is a plausibility figure, not an accuracy measure: judge a "
    "drive file by the rigid-fit residuals, the relative displacements and, on synthetic "
    "data, by the error against the known truth.")


@dataclass(frozen=True)
class DriveFileResult:
    """Result of :func:`make_drive_file`.

    Attributes
    ----------
    drive : ChannelSet
        Global displacements of the frame-side mount points ``<mount>_x, _y, _z`` [mm]
        from their initial positions (the drive file).
    report : dict
        JSON-able diagnostics (see ``docs/drivefile.md``).
    arrays : dict of str to ChannelSet
        Plot data: ``accel_measured``, ``accel_rigid``, ``accel_reproduced``, ``accel_residual``
        (measured − rigid),
        (``<accelerometer>_x…`` [g], chassis frame), ``euler`` (``roll``, ``pitch``, ``yaw``
        [deg]), ``flex`` (``<accelerometer>_x…`` [mm], chassis frame), ``relative``
        (``AB``, ``AC``, ``BC`` … change of accelerometer-to-accelerometer distance [mm]),
        and ``locations`` (``<name>_x…`` [mm]) when the vehicle file defines additional
        chassis locations.
    """

    drive: ChannelSet
    report: dict[str, Any]
    arrays: dict[str, ChannelSet] = field(default_factory=dict)

    @property
    def locations(self) -> ChannelSet | None:
        """Global displacements of the additional chassis locations [mm], if any."""
        return self.arrays.get("locations")


# --------------------------------------------------------------------------- input

def _gather(event: ChannelSet | Iterable[Channel], vehicle: VehicleConfig,
            use_gyro: bool) -> tuple[list[Channel], list[Channel] | None, str]:
    if isinstance(event, ChannelSet):
        chans = list(event.channels)
        ev_name = event.name
    else:
        chans = list(event)
        ev_name = ""
    where = f"event {ev_name!r}" if ev_name else "event"
    by_name: dict[str, Channel] = {}
    for ch in chans:
        if ch.name in by_name:
            raise InputError(f"{where}: channel {ch.name!r} appears more than once")
        by_name[ch.name] = ch

    def pick(ids: Iterable[str], what: str) -> list[Channel]:
        out = []
        for axis, cid in zip("xyz", ids, strict=True):
            if cid not in by_name:
                raise InputError(
                    f"{where}: channel {cid!r} ({what} {axis}) is missing; the event has "
                    f"{', '.join(sorted(by_name)) or 'no channels'}")
            out.append(by_name[cid])
        return out

    acc: list[Channel] = []
    for name, a in vehicle.accelerometers.items():
        acc += pick(a.channels, f"accelerometers.{name}")
    gyro = None
    if use_gyro and vehicle.gyro is not None:
        gyro = pick(vehicle.gyro.channels, "gyro")
    ref = acc[0]
    for ch in acc + (gyro or []):
        if not np.isclose(ch.dt, ref.dt, rtol=1e-6, atol=0.0):
            raise InputError(
                f"{where}: channel {ch.name!r} is sampled at {ch.fs:g} Hz but channel "
                f"{ref.name!r} at {ref.fs:g} Hz; all channels need one sample rate")
        if ch.n != ref.n:
            raise InputError(
                f"{where}: channel {ch.name!r} has {ch.n} samples but channel {ref.name!r} "
                f"has {ref.n}; all channels need one length")
    if ref.n < 16:
        raise InputError(f"{where}: {ref.n} samples are too few for drive-file generation")
    return acc, gyro, ev_name


def _event_quality(p: DriveFileParams, acc: list[Channel], gyro: list[Channel] | None,
                   ev_name: str, known: Mapping[str, Sequence[dict]] | None = None
                   ) -> tuple[dict[str, Any], list[Channel], list[Channel] | None]:
    """Step 0 (``docs/quality.md``): find faults (or take them from ``known``, when it has
    every channel); refuse or repair them as ``p.qa`` says.

    Returns the report's ``quality`` entry and the (possibly repaired) channels; then
    every sample must be finite.
    """
    from vmast.quality import check_channels, repair_channels, report_from_flags

    chans = acc + (gyro or [])
    if known is not None and all(ch.name in known for ch in chans):
        rep = report_from_flags(chans, known)
    else:
        rep = check_channels(chans)
    where = f"event {ev_name!r}" if ev_name else "event"
    if p.qa == "refuse" and rep.flags:
        raise InputError(f"{where}: qa = 'refuse' and the quality check found "
                         f"{rep.summary(limit=20)}")
    if p.qa == "repair" and rep.flags:
        fixed, rep = repair_channels(chans, rep)
        chans = list(fixed.channels)
    for ch in chans:
        ch.check_finite(where=ch.meta.get("source") or where)
    out = {"mode": p.qa, **rep.to_dict(), "summary": rep.unrepaired().summary(limit=5)}
    na = len(acc)
    return out, chans[:na], (chans[na:] if gyro is not None else None)


def _check_params(p: DriveFileParams, fs: float, n: int) -> None:
    nyq = fs / 2.0
    for name, v in (("lowpass_hz", p.lowpass_hz), ("highpass_hz", p.highpass_hz),
                    ("flex_highpass_hz", p.flex_highpass_hz),
                    ("rms_band_hz (high)", p.rms_band_hz[1])):
        if v and v >= nyq:
            raise ConfigError(f"{name} = {v!r} Hz is not below the Nyquist frequency "
                              f"{nyq:g} Hz (sample rate {fs:g} Hz)")
    if p.integration == "running_mean":
        sg.check_window(p.velocity_window, n, "velocity_window")
        if p.flexibility:
            sg.check_window(p.flex_window, n, "flex_window")


def _hash(ch: Channel) -> str:
    h = ch.meta.get("sha256")
    if h:
        return str(h)
    # the array's buffer itself (no bytes copy); the same digest as of .tobytes()
    return hashlib.sha256(np.ascontiguousarray(ch.data, dtype="<f8")).hexdigest()


# --------------------------------------------------------------------------- steps

def _scale_factors(p: DriveFileParams, accel: np.ndarray, vel: np.ndarray, dt: float
                   ) -> np.ndarray:
    """Eq. 4.6–4.7: ``s = RMS(a) / RMS(d v_filtered / dt)`` per component."""
    if p.rms_recovery == "none":
        return np.ones(accel.shape[1])
    dv = np.gradient(vel, dt, axis=0)
    if p.rms_recovery == "bandpass":
        a = sg.bandpass(accel, p.rms_band_hz, 1.0 / dt, order=p.rms_band_order, name="rms_band_hz")
        dv = sg.bandpass(dv, p.rms_band_hz, 1.0 / dt, order=p.rms_band_order, name="rms_band_hz")
    else:
        a = accel
    den = sg.rms(dv)
    num = sg.rms(a)
    return np.where(den > 0, num / np.where(den > 0, den, 1.0), 1.0)


class _Orientation:
    """Angular velocity and Euler angles from α (or gyro ω), per the parameters."""

    def __init__(self, p: DriveFileParams, dt: float) -> None:
        self.p, self.dt = p, dt
        self.scale = np.ones(3)
        self._state: tuple[np.ndarray, np.ndarray] | None = None

    def _hp(self, x: np.ndarray, baseline: bool = False) -> np.ndarray:
        return sg.fd_highpass(x, self.dt, highpass_hz=self.p.highpass_hz,
                              order=self.p.highpass_order, baseline=baseline)

    def _int(self, x: np.ndarray, baseline: bool = False) -> np.ndarray:
        return sg.fd_integrate(x, self.dt, times=1, highpass_hz=self.p.highpass_hz,
                               order=self.p.highpass_order, baseline=baseline)

    def base_rate(self, alpha: np.ndarray, gyro: np.ndarray | None, *, defer: bool = False
                  ) -> np.ndarray | sg.FDSpectrum:
        """ω with its integration constant removed (running mean or high-pass).

        ``defer=True``: the frequency-domain integral of α may come back as its spectrum
        not yet transformed (an :class:`~vmast.drivefile.signal.FDSpectrum` whose output 1
        is ω): :meth:`euler` transforms it together with its first high-pass.
        """
        p, dt = self.p, self.dt
        if defer and gyro is None and p.integration != "running_mean":
            return sg.FDSpectrum(alpha, dt, highpass_hz=p.highpass_hz, order=p.highpass_order,
                                 baseline=True, _transform=False)
        if gyro is not None:
            if p.integration == "running_mean":
                return sg.running_mean_removal(gyro, p.velocity_window, mode=p.edge_mode)
            return self._hp(gyro, baseline=True)
        if p.integration == "running_mean":
            w = sg.running_mean_removal(sg.cumulative_integral(alpha, dt), p.velocity_window,
                                        mode=p.edge_mode)
            self.scale = _scale_factors(p, alpha, w, dt)
            return w * self.scale
        return self._int(alpha, baseline=True)

    def release(self) -> None:
        """Drop the last call's angles and spectrum (kept for a warm start)."""
        self._state = None

    def euler(self, w_base: np.ndarray | sg.FDSpectrum, *, warm: bool = False,
              again: bool = False) -> tuple[np.ndarray, np.ndarray]:
        """Euler angles [rad] (n, 3) and the body rate ω [rad/s] actually used.

        ``warm=True`` starts from the previous call's angles (the centripetal refits change
        ω only slightly), so one kinematic iteration less is needed. ``again=True`` says a
        warm call follows: its Euler rates Ė are then made together with the angles.
        """
        p, dt = self.p, self.dt
        pending = w_base if isinstance(w_base, sg.FDSpectrum) else None
        warm = warm and self._state is not None
        if pending is not None and not (warm and p.restore_dc_rate):
            w_base = pending.output(1)      # no high-pass to transform it with
            pending = None
        if p.euler_integrator == "heun" and not p.restore_dc_rate:
            return heun_euler(w_base, dt), w_base
        w = w_base
        start = 0
        if warm:
            E, edot = self._state
            start = 1
        else:
            E = np.zeros_like(w_base)
            edot = E.copy
        last = max(p.kinematic_iterations, start + 1) - 1
        for k in range(start, last + 1):
            # sin, cos, tan of these angles, once for both the body and the Euler rates
            terms = angle_terms(E) if k > 0 else None
            if p.restore_dc_rate and k > 0:
                # the slow part of ω that the kinematics of the (zero-mean) angles produce:
                # ωx ⊃ −ψ̇ sin θ, ... ; high-passing ω removed it, put it back.
                sums = np.zeros(3)       # ω_kin's column sums, for its mean
                w_kin = body_rates(E, edot(), terms=terms, sums=sums)
                # the high-pass of ω_kin (fd_highpass's numbers, the mean already at hand)
                hp = sg.FDSpectrum(w_kin, dt, highpass_hz=p.highpass_hz,
                                   order=p.highpass_order, mean=sums / w_kin.shape[0],
                                   _transform=False)
                if pending is not None:
                    # the base rate's spectrum and this high-pass's are independent: one
                    # transform each way for both (pocketfft pairs rows; the same numbers)
                    sg.transform_all([pending, hp])
                    w_base, w_hp = sg.fd_outputs([(pending, 1), (hp, 0)])
                    pending = None
                else:
                    w_hp = hp.output(0)
                w = w_base + (w_kin - w_hp)
            if p.euler_integrator == "heun":
                E = self._hp(heun_euler(w, dt))
                edot = _Value(sg.derivative(E, dt))
            else:
                # at E = 0 (the cold start) the Euler rates are ω itself
                mu = None
                if k == 0:
                    rates = w
                else:
                    sums = np.zeros(3)
                    rates = euler_rates(E, w, terms=terms, sums=sums)
                    mu = sums / rates.shape[0]
                spec = sg.FDSpectrum(rates, dt, highpass_hz=p.highpass_hz,
                                     order=p.highpass_order, mean=mu)
                if p.restore_dc_rate and (k < last or again):
                    # a later iteration asks for Ė: made with E by one inverse transform
                    E, E_dot = spec.outputs((1, 0))
                    edot = _Value(E_dot)
                else:
                    E = spec.output(1)
                    # Ė only if asked for (the last iteration's never is)
                    edot = _Lazy(spec.output, 0)
        self._state = (E, edot)
        return E, w


class _Value:
    def __init__(self, v: np.ndarray) -> None:
        self.v = v

    def __call__(self) -> np.ndarray:
        return self.v


class _Lazy:
    def __init__(self, fn: Callable[[int], np.ndarray], arg: int) -> None:
        self.fn, self.arg, self.v = fn, arg, None

    def __call__(self) -> np.ndarray:
        if self.v is None:
            self.v = self.fn(self.arg)
        return self.v


def _translation(p: DriveFileParams, a_glob: np.ndarray, dt: float
                 ) -> tuple[np.ndarray, np.ndarray]:
    """Global displacement [m] of the reference point and the three velocity scale factors."""
    if p.integration == "running_mean":
        v = sg.running_mean_removal(sg.cumulative_integral(a_glob, dt), p.velocity_window,
                                    mode=p.edge_mode)
        s = _scale_factors(p, a_glob, v, dt)
        return sg.cumulative_integral(v * s, dt), s
    return sg.fd_integrate(a_glob, dt, times=2, highpass_hz=p.highpass_hz,
                           order=p.highpass_order, baseline=True), np.ones(3)


def _flex(p: DriveFileParams, resid: np.ndarray, dt: float, window: int) -> np.ndarray:
    """Flexible displacements [m] (chassis frame) from the rigid-fit residual [m/s²].

    ``resid`` may be given in a basis of the residual subspace (:func:`_residual_basis`):
    every step here is linear and acts on each column alike, so the result is then in that
    basis too.
    """
    if p.integration == "running_mean":
        # thesis 4.4.3: "the running mean removal is applied on the intermediate integration
        # result in order to prevent drifting in the final result" -- once, on the velocity
        v = sg.running_mean_removal(sg.cumulative_integral(resid, dt), window, mode=p.edge_mode)
        return sg.cumulative_integral(v, dt)
    return sg.fd_integrate(resid, dt, times=2, highpass_hz=p.flex_highpass_hz,
                           order=p.highpass_order, baseline=True)


def _residual_basis(fit) -> np.ndarray:
    """Orthonormal basis Q (3N, 3N − 6) of the rigid fit's residual subspace.

    The residual ``a − M M⁺ a`` of the least-squares fit lies in the range of the projector
    ``I − M M⁺`` (rank 3N − 6; 3 for three accelerometers), so ``resid = (resid Q) Qᵀ``
    and the flexibility needs its integration on 3N − 6 columns instead of 3N.
    """
    proj = np.eye(fit.matrix.shape[0]) - fit.matrix @ fit.pinv
    u, sv, _ = np.linalg.svd(proj)
    return u[:, sv > 0.5]


def _rotate(R: np.ndarray, v: np.ndarray) -> np.ndarray:
    return rotate(R, v)


# --------------------------------------------------------------------------- main

def make_drive_file(event: ChannelSet | Iterable[Channel], vehicle: VehicleConfig,
                    params: DriveFileParams | None = None, *, preset: str | None = None,
                    progress: ProgressFn | None = None,
                    known_quality: Mapping[str, Sequence[dict]] | None = None
                    ) -> DriveFileResult:
    """Generate the drive file of one event.

    Parameters
    ----------
    event : ChannelSet (or iterable of Channel)
        The accelerometer channels (ids as in the vehicle file), in the vehicle file's
        ``input.acceleration_units``; angular-rate channels too if the vehicle file names
        them (``[gyro]``).
    vehicle : VehicleConfig
        Accelerometer, reference-point and mount locations [mm], channel map, polarities.
    params : DriveFileParams, optional
        Processing parameters; default: those of ``preset``.
    preset : {"accurate", "thesis"}, optional
        Used when ``params`` is not given (default ``accurate``).
    progress : callable ``progress(fraction, message)``, optional
    known_quality : mapping of channel id to a list of flag dicts, optional
        The faults :func:`vmast.quality.check_channels` (default settings) found on these very
        channels before, e.g. stored at upload under :func:`vmast.quality.check_key`; they
        stand in for step 0's check when every channel the drive file reads is in it (the
        service passes them: a batch of jobs on one event checks it once).

    Returns
    -------
    DriveFileResult

    Raises
    ------
    InputError
        Missing/duplicated channel, unequal rate or length, non-finite samples, collinear
        accelerometers.
    ConfigError
        A cut-off at or above Nyquist, a running-mean window even or longer than the record.
    ModelError
        The Euler angles approach the ZYX singularity (pitch near ±90°).
    """
    t_start = time.perf_counter()
    def report_progress(fraction: float, message: str = "") -> None:
        if progress is not None:
            progress(fraction, message)

    if params is None:
        params = params_for_preset(preset)
    p = params
    report_progress(0.0, "checking input")
    acc_ch, gyro_ch, ev_name = _gather(event, vehicle, p.use_gyro)
    report_progress(0.02, "checking event quality")
    quality, acc_ch, gyro_ch = _event_quality(p, acc_ch, gyro_ch, ev_name,
                                              known_quality)
    dt = acc_ch[0].dt
    fs = 1.0 / dt
    n = acc_ch[0].n
    _check_params(p, fs, n)

    acc_names = list(vehicle.accelerometers)
    n_acc = len(acc_names)
    ref = np.asarray(vehicle.reference_point_mm) * 1e-3
    r = np.array([vehicle.accelerometers[a].location_mm for a in acc_names]) * 1e-3 - ref
    fit = rigid_fit(r, names=acc_names)
    gravity = (p.gravity_compensation == "on"
               or (p.gravity_compensation == "auto" and vehicle.input.dc_coupled))

    # step 1: preprocessing ---------------------------------------------------------
    pol = np.array([s for a in acc_names for s in vehicle.accelerometers[a].polarity], float)
    to_si = np.array([_UNIT_SCALE[u] for a in acc_names
                      for u in (vehicle.accelerometers[a].units
                                or (vehicle.input.acceleration_units,) * 3)])
    columns = [c.data for c in acc_ch]
    if (p.initial_processing == "none" and p.lowpass_hz > 0.0
            and all(np.asarray(c).dtype == np.float64 for c in columns)):
        # stacked, scaled and padded in the low-pass's own array (the same numbers as the
        # steps below, one copy of the record less)
        a_meas = sg.lowpass_columns(columns, to_si * pol, p.lowpass_hz, fs,
                                    order=p.lowpass_order)
    else:
        raw = np.column_stack(columns)
        # raw is a new array of our own: processed in place, not copied once more
        a_meas = sg.initial_processing(raw, p.initial_processing, copy=False)
        # large intermediates are released once used: the plot arrays made at the end
        # then reuse their memory instead of the process taking (and faulting in) fresh
        # pages
        del raw
        a_meas *= to_si * pol
        if gravity and p.initial_processing != "none":
            # the chassis frame equals G at t = 0, so a DC-coupled accelerometer then read
            # +1 g on its z axis; offset/detrend removed that static gravity: put it back
            # so that R·f + g is the kinematic acceleration again.
            a_meas[:, 2::3] += G0
        if p.lowpass_hz > 0.0:
            a_meas = sg.lowpass(a_meas, p.lowpass_hz, fs, order=p.lowpass_order)
    del columns
    gyro = None
    if gyro_ch is not None and vehicle.gyro is not None:
        g = np.column_stack([c.data for c in gyro_ch])
        g = g * np.asarray(vehicle.gyro.polarity, float)
        if vehicle.gyro.units == "deg/s":
            g = np.deg2rad(g)
        if p.lowpass_hz > 0.0:
            g = sg.lowpass(g, p.lowpass_hz, fs, order=p.lowpass_order)
        gyro = g
    report_progress(0.15, "rigid fit")

    # steps 2–3: rigid fit and orientation, refitted with the centripetal terms ----------
    orient = _Orientation(p, dt)
    a_g, alpha = fit.solve(a_meas)
    w_base = orient.base_rate(alpha, gyro)
    euler, omega = orient.euler(w_base, again=p.centripetal_iterations > 0)
    cent = np.zeros_like(a_meas)
    for k in range(p.centripetal_iterations):
        report_progress(0.2 + 0.3 * k / max(1, p.centripetal_iterations),
                        f"centripetal refit {k + 1}")
        cent = centripetal(omega, r)
        a_g, alpha = fit.solve(a_meas, minus=cent)
        if gyro is None:
            w_base = orient.base_rate(alpha, gyro, defer=True)
        euler, omega = orient.euler(w_base, warm=True,
                                    again=k + 1 < p.centripetal_iterations)
    a_rigid = fit.regenerate(a_g, alpha, plus=cent)
    del cent, alpha, w_base, omega
    orient.release()
    if np.max(np.abs(euler[:, 1])) > np.deg2rad(80.0):
        raise ModelError(
            f"event {ev_name!r}: the pitch angle reaches "
            f"{np.rad2deg(np.max(np.abs(euler[:, 1]))):.1f}°, near the ZYX singularity at "
            f"±90°; the small-rotation method does not apply (check the input units and the "
            f"running-mean/high-pass settings)")
    R = rotation_matrices(euler)
    report_progress(0.55, "reference-point displacement")

    # step 4: global displacement of the reference point ----------------------------------
    a_glob = _rotate(R, a_g)
    if gravity:
        a_glob[:, 2] -= G0
    z = flex_z = None
    if p.flexibility:
        Q = _residual_basis(fit)
        # the residual's coordinates in the basis, (a_meas − a_rigid) Q row by row (the
        # numbers of project(resid, Q)); resid itself is made below, once x_g's transforms
        # are freed (a lower peak: the plot arrays then reuse memory, not fresh pages)
        z = project(a_meas, Q, minus=a_rigid)
    if p.flexibility and p.integration != "running_mean":
        # the reference point's and the flexibility's double integrals are independent:
        # one transform each way for both (pocketfft pairs rows; the same numbers as
        # _translation and _flex)
        specs = sg.FDSpectrum.batch(
            [(a_glob, {"highpass_hz": p.highpass_hz, "order": p.highpass_order,
                       "baseline": True}),
             (z, {"highpass_hz": p.flex_highpass_hz, "order": p.highpass_order,
                  "baseline": True})], dt)
        x_g, flex_z = sg.fd_outputs([(specs[0], 2), (specs[1], 2)])
        s_trans = np.ones(3)
        del specs, z
    else:
        x_g, s_trans = _translation(p, a_glob, dt)
    x_g = x_g - x_g[:1]
    del a_glob, a_g
    resid = a_meas - a_rigid

    # step 5: flexibility ------------------------------------------------------------------
    report_progress(0.7, "flexibility")
    flex_window = p.flex_window
    pair_idx = [(i, j) for i in range(n_acc) for j in range(i + 1, n_acc)]
    pair_names = [acc_names[i] + acc_names[j] for i, j in pair_idx]

    def relative(pos: np.ndarray) -> np.ndarray:  # change of distance [m] (n, n_pairs)
        return distance_changes(pos, r, pair_idx)

    if p.flexibility:
        u = project(flex_z if flex_z is not None else _flex(p, z, dt, flex_window), Q.T)
        del flex_z
        pos = place(R, x_g, r, u)  # accelerometer positions (n, n_acc, 3) [m], relative to G0
        rel = relative(pos)
        if p.flex_window_auto and p.integration == "running_mean":
            while np.max(np.abs(rel)) * 1e3 > p.relative_limit_mm and flex_window > 3:
                flex_window = max(3, (flex_window // 2) | 1)
                u = project(_flex(p, z, dt, flex_window), Q.T)
                pos = place(R, x_g, r, u)
                rel = relative(pos)
    else:
        u = np.zeros_like(a_meas)
        pos = place(R, x_g, r, u)
        rel = relative(pos)

    # the drive file: mounts carried with their accelerometers --------------------------
    drive_cols: list[Channel] = []
    mounts = list(vehicle.mounts.items())
    # x_g + R (r_m + u_i) − r_m for every mount at once, (n, mounts, 3)
    d_all = place(R, x_g, [np.asarray(m.location_mm) * 1e-3 - ref for _, m in mounts], u,
                  [acc_names.index(m.accelerometer) for _, m in mounts], relative=True)
    d_mm = sg.channel_major(d_all, 1e3)           # (n, 3 · mounts) [mm]
    del d_all
    for q, (m_name, _m) in enumerate(mounts):
        for k, axis in enumerate("xyz"):
            drive_cols.append(Channel(name=f"{m_name}_{axis}", units="mm", dt=dt,
                                      data=d_mm[:, 3 * q + k], t0=acc_ch[0].t0,
                                      meta={"title": f"{m_name}_{axis}",
                                            "description": f"mount {m_name} global {axis} "
                                                           f"displacement"}))
    drive = ChannelSet(drive_cols, name=f"{ev_name}_drive" if ev_name else "drive")

    # additional chassis locations (thesis 4.5, Eq. 4.10) ----------------------------------
    loc_cols: list[Channel] = []
    for l_name, loc in vehicle.locations.items():
        rl = np.asarray(loc.location_mm) * 1e-3 - ref
        ul = np.zeros((n, 3))
        for a_name, ratio in loc.flex_ratios.items():
            i = acc_names.index(a_name)
            ul += ratio * u[:, 3 * i:3 * i + 3]
        d = place(R, x_g, rl, ul, relative=True)[:, 0]
        for k, axis in enumerate("xyz"):
            loc_cols.append(Channel(name=f"{l_name}_{axis}", units="mm", dt=dt,
                                    data=d[:, k] * 1e3, t0=acc_ch[0].t0))

    # step 6: quality -----------------------------------------------------------------------
    report_progress(0.85, "diagnostics")
    acc_pos = sg.second_derivative(pos.reshape(n, 3 * n_acc), dt).reshape(n, n_acc, 3)
    del pos
    a_rep = rotate_blocks(R, acc_pos.reshape(n, 3 * n_acc), transpose=True)
    del acc_pos
    if gravity:
        a_rep += np.tile(G0 * R[:, 2, :], (1, n_acc))
    del R, x_g
    # per channel, all columns at once, in one pass: the RMS values, and the Pearson
    # correlation of the fit (the numbers of sg.rms and of einsum over the centred arrays)
    ss_m, ss_rig, ss_rep, ss_res, ss_dm, ss_dr, cov = sg.fit_sums(a_meas, a_rigid, a_rep, resid)
    rms_m = np.sqrt(ss_m / n)
    rms_rep = np.sqrt(ss_rep / n)
    rms_rig = np.sqrt(ss_rig / n)
    with np.errstate(divide="ignore", invalid="ignore"):
        thesis_error = float(np.sqrt(np.sum((rms_m / rms_rep - 1.0) ** 2)))
    ch_names = [f"{a}_{ax}" for a in acc_names for ax in "xyz"]
    sm = np.sqrt(ss_dm)
    sr = np.sqrt(ss_dr)
    res_rms = np.sqrt(ss_res / n)
    fit_rows: dict[str, dict[str, float]] = {}
    for k, nm in enumerate(ch_names):
        ok = rms_m[k] > 0
        fit_rows[nm] = {
            "rms_ratio": float(rms_rig[k] / rms_m[k]) if ok else float("nan"),
            "residual_ratio": float(res_rms[k] / rms_m[k]) if ok else float("nan"),
            "correlation": (float(np.clip(cov[k] / (sm[k] * sr[k]), -1.0, 1.0))
                            if sm[k] > 0 and sr[k] > 0 else float("nan")),
            "reproduced_rms_ratio": float(rms_rep[k] / rms_m[k]) if ok else float("nan"),
        }
    euler_deg = np.rad2deg(euler.T).T       # channel-major, as the plot arrays take it
    max_euler = {nm: float(np.max(np.abs(euler_deg[:, k])))
                 for k, nm in enumerate(("roll", "pitch", "yaw"))}
    rel_mm = sg.channel_major(rel, 1e3)
    rel_max = {nm: float(np.max(np.abs(rel_mm[:, k]))) for k, nm in enumerate(pair_names)}
    max_rel = max(rel_max.values()) if rel_max else 0.0
    warnings: list[str] = []
    big = [f"{k} {v:.2f}°" for k, v in max_euler.items() if v > p.small_rotation_limit_deg]
    if big:
        warnings.append(f"small-rotation assumption violated: largest {', '.join(big)} "
                        f"exceed {p.small_rotation_limit_deg:g}°")
    if max_rel > p.relative_limit_mm:
        worst = max(rel_max, key=rel_max.get)  # type: ignore[arg-type]
        warnings.append(f"rigidity limit violated: the distance {worst} changes by up to "
                        f"{max_rel:.3g} mm, more than relative_limit_mm = "
                        f"{p.relative_limit_mm:g} mm")
    worst_fit = [nm for nm, row in fit_rows.items() if row["residual_ratio"] > 0.5]
    if worst_fit:
        warnings.append("poor rigid fit (residual above 50 % of the measured RMS) on "
                        f"{', '.join(worst_fit)}: check channel map, polarity and units")
    if quality["flags"]:
        left = [f for f in quality["flags"] if not f["repaired"]]
        fixed = len(quality["flags"]) - len(left)
        if left:
            warnings.append(f"event quality: {quality['summary']}")
        if fixed:
            warnings.append(f"event quality: {fixed} fault(s) repaired by interpolation "
                            "(qa = repair; listed under quality.repairs)")
    if gyro_ch is None and vehicle.gyro is not None and not p.use_gyro:
        warnings.append("the vehicle file names gyro channels but use_gyro = false")

    from vmast import __version__
    inputs = [{"channel": c.name, "source": str(c.meta.get("source", "")), "sha256": _hash(c)}
              for c in acc_ch + (gyro_ch or [])]
    report: dict[str, Any] = {
        "event": ev_name,
        "vehicle": vehicle.name,
        "preset": p.preset,
        "n_samples": n,
        "fs_hz": fs,
        "duration_s": n * dt,
        "drive_channels": drive.names,
        "thesis_error": thesis_error,
        "thesis_error_note": THESIS_ERROR_NOTE,
        "rigid_fit": fit_rows,
        "rigid_fit_condition": fit.condition,
        "scale_factors": {
            "v_x": float(s_trans[0]), "v_y": float(s_trans[1]), "v_z": float(s_trans[2]),
            "w_x": float(orient.scale[0]), "w_y": float(orient.scale[1]),
            "w_z": float(orient.scale[2]),
        },
        "max_euler_deg": max_euler,
        "relative_displacement_mm": rel_max,
        "max_relative_displacement_mm": max_rel,
        "relative_limit_mm": p.relative_limit_mm,
        "flex_window": flex_window if p.integration == "running_mean" else None,
        "max_drive_mm": {c.name: float(np.max(np.abs(c.data))) for c in drive_cols},
        "gravity_compensation": bool(gravity),
        "gyro_used": gyro is not None,
        "warnings": warnings,
        "quality": quality,
        "params": p.model_dump(mode="json"),
        "version": __version__,
        "inputs": inputs,
        "additional_locations": {nm: {"location_mm": list(loc.location_mm),
                                      "flex_ratios": dict(loc.flex_ratios)}
                                 for nm, loc in vehicle.locations.items()},
    }

    # plot arrays ---------------------------------------------------------------------------
    t0 = acc_ch[0].t0

    def cs(data: np.ndarray, names: list[str], units: str, name: str) -> ChannelSet:
        return ChannelSet.from_array(data, names, units, dt, t0=t0, name=name)

    # the four acceleration plot arrays are rows of one block (one large allocation the
    # allocator maps on its own, instead of four that grow and shrink its heap every
    # call); each source released once its rows are written
    m_acc = 3 * n_acc
    acc_block = np.empty((4 * m_acc, n))
    arrays = {"accel_measured": cs(sg.channel_major(a_meas, G0, divide=True,
                                                    out=acc_block[:m_acc]),
                                   ch_names, "g", "accel_measured")}
    del a_meas
    arrays["accel_rigid"] = cs(sg.channel_major(a_rigid, G0, divide=True,
                                                out=acc_block[m_acc:2 * m_acc]),
                               ch_names, "g", "accel_rigid")
    del a_rigid
    arrays["accel_reproduced"] = cs(sg.channel_major(a_rep, G0, divide=True,
                                                     out=acc_block[2 * m_acc:3 * m_acc]),
                                    ch_names, "g", "accel_reproduced")
    del a_rep
    arrays["accel_residual"] = cs(sg.channel_major(resid, G0, divide=True,
                                                   out=acc_block[3 * m_acc:]),
                                  ch_names, "g", "accel_residual")
    del resid, acc_block
    arrays["euler"] = cs(euler_deg, ["roll", "pitch", "yaw"], "deg", "euler")
    arrays["flex"] = cs(sg.channel_major(u, 1e3), ch_names, "mm", "flex")
    del u
    arrays["relative"] = cs(rel_mm, pair_names, "mm", "relative")
    if loc_cols:
        arrays["locations"] = ChannelSet(loc_cols, name="locations")
    report["elapsed_s"] = time.perf_counter() - t_start
    report_progress(1.0, "done")
    return DriveFileResult(drive=drive, report=_json_safe(report), arrays=arrays)


def drive_with_locations(result: DriveFileResult) -> ChannelSet:
    """``result.drive`` (the mount channels) followed by the additional chassis locations'
    channels ``<name>_x, _y, _z`` [mm], if the vehicle file has any: the drive of a powertrain
    with torque rods (``[links]``) following those locations."""
    locs = result.locations
    if locs is None:
        return result.drive
    return ChannelSet(list(result.drive.channels) + list(locs.channels), name=result.drive.name)


def _json_safe(obj: Any) -> Any:
    """NaN/inf → None, numpy scalars → Python numbers, tuples → lists (strict JSON)."""
    if isinstance(obj, dict):
        return {str(k): _json_safe(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_json_safe(v) for v in obj]
    if isinstance(obj, (bool, np.bool_)):
        return bool(obj)
    if isinstance(obj, (int, np.integer)):
        return int(obj)
    if isinstance(obj, (float, np.floating)):
        v = float(obj)
        return v if np.isfinite(v) else None
    return obj
