"""Synthetic events: exact accelerometer readings of a known chassis motion, with ground truth.

See ``docs/synthetic.md`` for the model, the amplitude definitions and the file layout.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from vmast.config import VehicleConfig, dump_toml, load_vehicle
from vmast.config.vehicle import GyroConfig, InputConfig
from vmast.errors import InputError
from vmast.io.channel import Channel, ChannelSet
from vmast.synthetic.kinematics import GRAVITY
from vmast.synthetic.motion import ChassisMotion, MotionState
from vmast.synthetic.signals import band_limited, check_band

__all__ = ["SyntheticEvent", "make_event", "write_event", "default_vehicle", "DEFAULT_VEHICLE"]

#: The PF 2.4 FWD vehicle of the thesis (Table 4.1 / 4.5), identical to
#: ``examples/pf24/vehicle.toml`` (a test checks that).
DEFAULT_VEHICLE: dict[str, Any] = {
    "name": "PF 2.4 FWD",
    "reference_point_mm": [-223.0, 25.0, 145.0],
    "input": {"acceleration_units": "g", "dc_coupled": False},
    "accelerometers": {
        "A": {"location_mm": [-590.0, -455.0, 280.0], "channels": ["1", "2", "3"],
              "polarity": [1, 1, 1]},
        "B": {"location_mm": [-590.0, 490.0, 280.0], "channels": ["4", "5", "6"],
              "polarity": [1, 1, 1]},
        "C": {"location_mm": [515.0, -225.0, -80.0], "channels": ["7", "8", "9"],
              "polarity": [1, 1, 1]},
    },
    "mounts": {
        "A": {"location_mm": [-182.0, -453.0, 370.0], "accelerometer": "A"},
        "B": {"location_mm": [-200.0, 492.0, 391.0], "accelerometer": "B"},
        "C": {"location_mm": [184.0, -131.0, -86.0], "accelerometer": "C"},
    },
}

AXES = ("x", "y", "z")
G_MM = 1000.0   # m → mm
RAD2DEG = 180.0 / math.pi


def default_vehicle() -> VehicleConfig:
    """The PF 2.4 vehicle (``examples/pf24/vehicle.toml``) as a :class:`VehicleConfig`."""
    return load_vehicle(DEFAULT_VEHICLE, name="<default PF 2.4 vehicle>")


@dataclass(frozen=True)
class SyntheticEvent:
    """An artificial event with its exact ground truth.

    Attributes
    ----------
    event : ChannelSet
        The accelerometer channels as a test lab would deliver them: channel ids from the
        vehicle file (``"1"`` … ``"9"`` for PF 2.4) [g], raw polarity (the vehicle file's
        polarity applied), with the disturbances switched on. Gyro channels [deg/s] are
        added when ``gyro=True``.
    vehicle : VehicleConfig
        The vehicle file matching the event (``input.dc_coupled`` as generated,
        ``acceleration_units = "g"``, ``gyro`` only when gyro channels were generated).
    truth_drive : ChannelSet
        The exact drive file: global displacements of the frame-side mount points from their
        initial positions, channels ``<mount>_x, _y, _z`` [mm].
    truth_euler : ChannelSet
        ``roll, pitch, yaw`` [deg].
    truth_flex : ChannelSet
        Flexible displacement of each accelerometer point in the chassis frame,
        ``<acc>_x …`` [mm].
    truth_accel_disp : ChannelSet
        Global displacement of each accelerometer point from its initial position,
        ``<acc>_x …`` [mm] (rigid + flexible).
    truth_relative : ChannelSet
        Change of the distance between each pair of accelerometer points, ``AB, AC, BC`` [mm].
    truth_omega, truth_alpha : ChannelSet
        Body angular velocity ``x, y, z`` [deg/s] and acceleration [deg/s²] (chassis frame).
    truth_ref_accel : ChannelSet
        Reference-point acceleration in chassis components ``Rᵀ ẍ_G``, ``x, y, z`` [g]
        (what the rigid fit estimates, without gravity).
    truth_ref_disp : ChannelSet
        Global displacement of the reference point, ``x, y, z`` [mm].
    exact_accel : ChannelSet
        The readings without disturbances (but with gravity if DC-coupled and the
        vehicle's polarity), channel ids [g].
    motion : ChassisMotion
        The analytic motion; ``motion.state(t)`` evaluates it at any times (SI units).
    params : dict
        Every generation setting (JSON-able), including the seed.
    """

    event: ChannelSet
    vehicle: VehicleConfig
    truth_drive: ChannelSet
    truth_euler: ChannelSet
    truth_flex: ChannelSet
    truth_accel_disp: ChannelSet
    truth_relative: ChannelSet
    truth_omega: ChannelSet
    truth_alpha: ChannelSet
    truth_ref_accel: ChannelSet
    truth_ref_disp: ChannelSet
    exact_accel: ChannelSet
    motion: ChassisMotion
    params: dict = field(default_factory=dict)

    @property
    def truth(self) -> dict[str, ChannelSet]:
        """All ground-truth channel sets by short name (``drive``, ``euler``, ``flex``, …)."""
        return {"drive": self.truth_drive, "euler": self.truth_euler, "flex": self.truth_flex,
                "accel_disp": self.truth_accel_disp, "relative": self.truth_relative,
                "omega": self.truth_omega, "alpha": self.truth_alpha,
                "ref_accel": self.truth_ref_accel, "ref_disp": self.truth_ref_disp,
                "exact_accel": self.exact_accel}

    def state(self) -> MotionState:
        """The exact kinematics on the event's sample grid."""
        return self.motion.state(self.event.t0 + self.event.dt * np.arange(self.event.n))


def _vec3(value: Any, name: str) -> np.ndarray:
    arr = np.asarray(value, dtype=np.float64)
    if arr.ndim == 0:
        arr = np.full(3, float(arr))
    if arr.shape != (3,) or not np.all(np.isfinite(arr)) or np.any(arr < 0.0):
        raise InputError(f"{name}: expected one non-negative number or three (x, y, z), "
                         f"got {value!r}")
    return arr


def _nonneg(value: Any, name: str) -> float:
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise InputError(f"{name}: expected a number, got {value!r}") from None
    if not math.isfinite(v) or v < 0.0:
        raise InputError(f"{name}: must be a non-negative finite number, got {value!r}")
    return v


def make_event(*, duration_s: float = 60.0, fs_hz: float = 512.0,
               rotation_deg: float | tuple[float, float, float] = 1.0,
               translation_mm: float | tuple[float, float, float] = 2.0,
               flex_mm: float = 0.05, noise: bool = True, dc_coupled: bool = False,
               seed: int = 0, vehicle: VehicleConfig | None = None,
               rotation_band_hz: tuple[float, float] = (1.0, 15.0),
               translation_band_hz: tuple[float, float] = (2.0, 40.0),
               flex_band_hz: tuple[float, float] = (10.0, 40.0),
               n_components: int = 40, ramp_s: float = 2.0,
               noise_g: float = 0.002, bias_g: float = 0.02,
               tone_g: float = 0.05, tone_hz: float | None = None,
               drift_g: float = 0.01, drift_hz: float = 0.02,
               gyro: bool = False, gyro_noise_dps: float = 0.02,
               gyro_bias_dps: float = 0.05, name: str = "synthetic") -> SyntheticEvent:
    """Generate a synthetic event with exact ground truth (thesis 4.3.1, done exactly).

    The chassis reference point translates and the chassis rotates (ZYX Euler angles) with
    band-limited sums of sinusoids; each accelerometer point also has a small flexible
    displacement in the chassis frame. All three are faded in and out over ``ramp_s`` so
    the chassis starts and ends at rest in its initial pose (``R(0) = I``). The readings are
    the exact chassis-frame accelerations of the accelerometer points (centripetal and
    Coriolis terms included), in g.

    Parameters
    ----------
    duration_s : float [s]
    fs_hz : float [Hz]
    rotation_deg : float or (3,) [deg]
        **Peak** ``max |angle|`` of roll, pitch and yaw over the record (one value for all
        three or one each).
    translation_mm : float or (3,) [mm]
        Peak global displacement of the reference point along x, y, z.
    flex_mm : float [mm]
        Peak of each component of each accelerometer's flexible displacement (0: rigid).
    noise : bool
        Master switch of the measurement disturbances (white noise, bias, tone, drift and,
        for gyros, their noise and bias). ``False`` gives the exact readings.
    dc_coupled : bool
        Include gravity: the accelerometers read specific force ``Rᵀ (p̈ − g)`` with
        ``g = (0, 0, −9.80665)`` m/s², i.e. +1 g on z when still. The returned vehicle
        says ``dc_coupled = true``.
    seed : int
        Seed of every random choice (frequencies, phases, noise, bias, tone phases).
        The motion, the flexibility and the disturbances use independent streams, so e.g.
        switching the noise off leaves the motion unchanged.
    vehicle : VehicleConfig, optional
        Accelerometer and mount layout, channel ids and polarities; default PF 2.4
        (:data:`DEFAULT_VEHICLE`).
    rotation_band_hz, translation_band_hz, flex_band_hz : (low, high) [Hz]
        Frequency bands of the Euler angles, the translations and the flexibility.
    n_components : int
        Sinusoids per signal (one per equal sub-band; amplitudes ∝ 1/f, random phases).
    ramp_s : float [s]
        Fade-in / fade-out length (0: none; the motion then does not start at rest).
    noise_g : float [g]
        RMS of the white Gaussian noise on each accelerometer channel.
    bias_g : float [g]
        Each channel gets a constant bias drawn uniformly from ``[−bias_g, bias_g]``.
    tone_g, tone_hz : float [g], [Hz]
        A sinusoidal tone (e.g. electrical or engine pick-up) of amplitude ``tone_g``,
        random phase per channel; ``tone_hz`` default 120 Hz, or ``0.4 fs_hz`` when that is
        lower (a tone is above the drive file's band either way).
    drift_g, drift_hz : float [g], [Hz]
        A slow sinusoidal drift of amplitude ``drift_g``, random phase per channel.
    gyro : bool
        Also generate angular-rate channels (the vehicle's ``gyro`` channel ids, or
        ``"10"``, ``"11"``, ``"12"`` in deg/s when it has none).
    gyro_noise_dps, gyro_bias_dps : float [deg/s]
        White-noise RMS and maximum constant bias of the gyro channels (with ``noise``).
    name : str
        Name of the event channel set.

    Returns
    -------
    SyntheticEvent

    Examples
    --------
    >>> ev = make_event(duration_s=10.0, seed=1)
    >>> ev.event.names[:3], ev.truth_drive.names[:3]
    (['1', '2', '3'], ['A_x', 'A_y', 'A_z'])
    """
    # ---- validation ------------------------------------------------------------------
    fs = _nonneg(fs_hz, "fs_hz")
    dur = _nonneg(duration_s, "duration_s")
    if fs <= 0.0:
        raise InputError(f"fs_hz: must be positive, got {fs_hz!r}")
    n = int(round(dur * fs))
    if n < 16:
        raise InputError(f"duration_s = {duration_s!r} at fs_hz = {fs_hz!r} gives {n} samples; "
                         "need at least 16")
    ramp = _nonneg(ramp_s, "ramp_s")
    if 2.0 * ramp > n / fs:
        raise InputError(f"ramp_s = {ramp_s!r}: the two ramps are longer than the record "
                         f"({n / fs:g} s)")
    rot_peak = _vec3(rotation_deg, "rotation_deg") / RAD2DEG
    if np.any(rot_peak >= math.radians(45.0)):
        raise InputError(f"rotation_deg = {rotation_deg!r}: peak rotations must stay below 45° "
                         "(the method assumes small rotations)")
    tr_peak = _vec3(translation_mm, "translation_mm") / G_MM
    flex_peak = _nonneg(flex_mm, "flex_mm") / G_MM
    rot_band = check_band(rotation_band_hz, fs, "rotation_band_hz")
    tr_band = check_band(translation_band_hz, fs, "translation_band_hz")
    fl_band = check_band(flex_band_hz, fs, "flex_band_hz")
    if int(n_components) != n_components or n_components < 1:
        raise InputError(f"n_components: must be a positive integer, got {n_components!r}")
    n_components = int(n_components)
    noise_g, bias_g, tone_g, drift_g = (_nonneg(v, k) for v, k in (
        (noise_g, "noise_g"), (bias_g, "bias_g"), (tone_g, "tone_g"), (drift_g, "drift_g")))
    gyro_noise_dps = _nonneg(gyro_noise_dps, "gyro_noise_dps")
    gyro_bias_dps = _nonneg(gyro_bias_dps, "gyro_bias_dps")
    tone_hz = min(120.0, 0.4 * fs) if tone_hz is None else _nonneg(tone_hz, "tone_hz")
    drift_hz = _nonneg(drift_hz, "drift_hz")
    for v, key in ((tone_hz, "tone_hz"), (drift_hz, "drift_hz")):
        if v >= 0.5 * fs:
            raise InputError(f"{key} = {v:g} Hz is not below the Nyquist frequency {0.5 * fs:g} Hz")
    try:
        seed = int(seed)
    except (TypeError, ValueError):
        raise InputError(f"seed: expected an integer, got {seed!r}") from None
    if seed < 0:
        raise InputError(f"seed: must be non-negative, got {seed!r}")

    veh = default_vehicle() if vehicle is None else vehicle
    if not isinstance(veh, VehicleConfig):
        raise InputError(f"vehicle: expected a VehicleConfig, got {type(veh).__name__}")
    gyro_cfg: GyroConfig | None = None
    if gyro:
        gyro_cfg = veh.gyro or GyroConfig(channels=_free_ids(veh), units="deg/s")
    veh = veh.model_copy(update={
        "input": InputConfig(acceleration_units="g", dc_coupled=bool(dc_coupled)),
        "gyro": gyro_cfg,
    })

    # ---- the motion ------------------------------------------------------------------
    t = np.arange(n) / fs
    acc_names = tuple(veh.accelerometers)
    mount_names = tuple(veh.mounts)
    ref = np.asarray(veh.reference_point_mm) / G_MM
    acc_r = np.array([np.asarray(a.location_mm) / G_MM - ref for a in veh.accelerometers.values()])
    mount_r = np.array([np.asarray(m.location_mm) / G_MM - ref for m in veh.mounts.values()])
    mount_acc = tuple(acc_names.index(m.accelerometer) for m in veh.mounts.values())

    rng_motion = np.random.default_rng([seed, 1])
    rng_flex = np.random.default_rng([seed, 2])
    rng_dist = np.random.default_rng([seed, 3])

    def signal(rng: np.random.Generator, band: tuple[float, float], peak: np.ndarray):
        return band_limited(rng, band, peak.shape[0], n_components=n_components,
                            duration_s=n / fs, ramp_s=ramp, t=t, peak=peak)

    translation = signal(rng_motion, tr_band, tr_peak)
    euler = signal(rng_motion, rot_band, rot_peak)
    flex = signal(rng_flex, fl_band, np.full(3 * len(acc_names), flex_peak))
    motion = ChassisMotion(translation=translation, euler=euler, flex=flex, ref_point=ref,
                           accel_names=acc_names, accel_r=acc_r, mount_names=mount_names,
                           mount_r=mount_r, mount_accel=mount_acc)
    st = motion.state(t)

    # ---- readings --------------------------------------------------------------------
    ids = veh.channel_ids
    pol = np.array([p for a in veh.accelerometers.values() for p in a.polarity], dtype=np.float64)
    true_ms2 = st.accel_body.reshape(n, -1)
    if dc_coupled:
        true_ms2 = true_ms2 + np.tile(st.gravity_body, (1, len(acc_names)))
    exact_g = pol[None, :] * true_ms2 / GRAVITY
    meas_g = exact_g.copy()
    n_ch = exact_g.shape[1]
    # drawn in a fixed order whatever is switched on, so each switch leaves the others alone
    white = rng_dist.standard_normal((n, n_ch))
    bias = rng_dist.uniform(-1.0, 1.0, n_ch)
    tone_phase = rng_dist.uniform(0.0, 2.0 * np.pi, n_ch)
    drift_phase = rng_dist.uniform(0.0, 2.0 * np.pi, n_ch)
    if noise:
        meas_g += noise_g * white + bias_g * bias[None, :]
        meas_g += tone_g * np.sin(2.0 * np.pi * tone_hz * t[:, None] + tone_phase[None, :])
        meas_g += drift_g * np.sin(2.0 * np.pi * drift_hz * t[:, None] + drift_phase[None, :])

    dt = 1.0 / fs
    chans = [Channel(name=cid, units="g", dt=dt, data=meas_g[:, k],
                     meta={"title": f"{name} {acc_names[k // 3]} {AXES[k % 3]}",
                           "accelerometer": acc_names[k // 3], "axis": AXES[k % 3]})
             for k, cid in enumerate(ids)]
    if gyro_cfg is not None:
        per_rad = RAD2DEG if gyro_cfg.units == "deg/s" else 1.0   # rad/s → channel units
        gpol = np.array(gyro_cfg.polarity, dtype=np.float64)
        g_white = rng_dist.standard_normal((n, 3))
        g_bias = rng_dist.uniform(-1.0, 1.0, 3)
        g_data = gpol[None, :] * st.omega * per_rad
        if noise:   # noise and bias are given in deg/s
            g_data = g_data + (per_rad / RAD2DEG) * (gyro_noise_dps * g_white
                                                     + gyro_bias_dps * g_bias[None, :])
        for k, cid in enumerate(gyro_cfg.channels):
            chans.append(Channel(name=cid, units=gyro_cfg.units, dt=dt, data=g_data[:, k],
                                 meta={"title": f"{name} gyro {AXES[k]}", "axis": AXES[k]}))
    event = ChannelSet(chans, name=name)

    # ---- ground truth ----------------------------------------------------------------
    def cs(data: np.ndarray, names: list[str], units: str, what: str) -> ChannelSet:
        return ChannelSet.from_array(data, names, units, dt, name=f"{name} {what}")

    drive = (st.mount_pos - st.mount_pos[:1]).reshape(n, -1) * G_MM
    acc_disp = (st.accel_pos - st.accel_pos[:1]).reshape(n, -1) * G_MM
    pairs, rel = [], []
    for i in range(len(acc_names)):
        for j in range(i + 1, len(acc_names)):
            d = np.linalg.norm(st.accel_pos[:, i] - st.accel_pos[:, j], axis=1)
            pairs.append(acc_names[i] + acc_names[j])
            rel.append((d - d[0]) * G_MM)
    mount_ch = [f"{m}_{a}" for m in mount_names for a in AXES]
    acc_ch = [f"{c}_{a}" for c in acc_names for a in AXES]
    params = {
        "generator": "vmast.synthetic.make_event", "duration_s": n / fs, "fs_hz": fs,
        "n_samples": n, "rotation_deg": (rot_peak * RAD2DEG).tolist(),
        "rotation_definition": "peak |angle| over the record",
        "translation_mm": (tr_peak * G_MM).tolist(), "flex_mm": flex_peak * G_MM,
        "amplitude_definition": "peak |value| over the record",
        "noise": bool(noise), "dc_coupled": bool(dc_coupled), "seed": seed,
        "rotation_band_hz": list(rot_band), "translation_band_hz": list(tr_band),
        "flex_band_hz": list(fl_band), "n_components": n_components, "ramp_s": ramp,
        "noise_g": noise_g, "bias_g": bias_g, "tone_g": tone_g, "tone_hz": tone_hz,
        "drift_g": drift_g, "drift_hz": drift_hz, "gyro": bool(gyro),
        "gyro_noise_dps": gyro_noise_dps, "gyro_bias_dps": gyro_bias_dps,
        "bias_per_channel_g": dict(zip(ids, (bias_g * bias).tolist(), strict=True))
        if noise else {},
        "vehicle": veh.name,
    }
    return SyntheticEvent(
        event=event, vehicle=veh,
        truth_drive=cs(drive, mount_ch, "mm", "truth drive"),
        truth_euler=cs(st.euler * RAD2DEG, ["roll", "pitch", "yaw"], "deg", "truth euler"),
        truth_flex=cs(st.flex.reshape(n, -1) * G_MM, acc_ch, "mm", "truth flex"),
        truth_accel_disp=cs(acc_disp, acc_ch, "mm", "truth accelerometer displacement"),
        truth_relative=cs(np.column_stack(rel) if rel else np.empty((n, 0)), pairs, "mm",
                          "truth relative"),
        truth_omega=cs(st.omega * RAD2DEG, list(AXES), "deg/s", "truth omega"),
        truth_alpha=cs(st.alpha * RAD2DEG, list(AXES), "deg/s^2", "truth alpha"),
        truth_ref_accel=cs(st.a_ref_body / GRAVITY, list(AXES), "g", "truth reference accel"),
        truth_ref_disp=cs((st.x - st.x[:1]) * G_MM, list(AXES), "mm", "truth reference disp"),
        exact_accel=cs(exact_g, ids, "g", "exact readings"),
        motion=motion, params=params,
    )


def _free_ids(veh: VehicleConfig) -> tuple[str, str, str]:
    """Three channel ids following the vehicle's largest numeric id (10, 11, 12 for PF 2.4)."""
    nums = [int(c) for c in veh.channel_ids if c.isdigit()]
    start = max(nums) + 1 if nums else 1
    return (str(start), str(start + 1), str(start + 2))


# ---- files ------------------------------------------------------------------------------

def _io_function(name: str):
    """A writer from vmast.io (or its submodule while it is not re-exported yet)."""
    import importlib

    import vmast.io as vio
    fn = getattr(vio, name, None)
    if fn is not None:
        return fn
    for mod in ("dac", "rpc3", "npz", "formats", "mat", "csv"):
        try:
            m = importlib.import_module(f"vmast.io.{mod}")
        except ImportError:
            continue
        fn = getattr(m, name, None)
        if fn is not None:
            return fn
    return None


def write_event(folder: str | Path, synthetic_event: SyntheticEvent, *,
                name: str = "synthetic") -> Path:
    """Write a synthetic event as an event folder, with its ground truth.

    Layout (``name`` = ``synthetic`` by default)::

        folder/<name>_<channel id>.dac     the readings [g], one DAC per channel
        folder/vehicle.toml                the matching vehicle file
        folder/truth/<name>_drive.npz      exact drive file A_x … C_z [mm]
        folder/truth/<name>_drive.rsp      the same as RPC III (TIME_TYPE DRIVE), if available
        folder/truth/<name>_truth.npz      every truth channel set, prefixed (euler_roll, …)
        folder/truth/<name>_truth.json     generation parameters, channel lists, peaks, files

    The truth lives in a sub-folder so that event discovery in ``folder`` finds only the
    event. An earlier event of the same ``name`` in ``folder`` is replaced as a whole (its
    ``<name>_<id>.dac`` and ``truth/<name>_*`` files that the new event does not have are
    removed); other files are left alone. Every file is written to a temporary name first and renamed at the end, so an
    error leaves no partial output.

    Returns
    -------
    Path
        ``folder``.
    """
    import glob
    import os
    import shutil
    import tempfile

    from vmast import __version__

    if not name or "/" in name or "\\" in name:
        raise InputError(f"write_event: name must be a plain file-name stem, got {name!r}")
    write_dac = _io_function("write_dac")
    if write_dac is None:
        raise InputError("write_event: vmast.io.write_dac is not available in this version")
    write_rpc3 = _io_function("write_rpc3")
    write_npz = _io_function("write_npz")

    ev = synthetic_event
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=".synthetic-", dir=folder))
    try:
        (tmp / "truth").mkdir()
        files: list[str] = []
        for ch in ev.event.channels:
            fn = f"{name}_{ch.name}.dac"
            write_dac(tmp / fn, ch.with_data(ch.data, name=ch.meta.get("title", ch.name)[:24]))
            files.append(fn)
        (tmp / "vehicle.toml").write_text(
            f"# synthetic event vehicle file (vmast {__version__}, seed {ev.params.get('seed')})\n"
            + dump_toml(ev.vehicle), encoding="utf-8")
        files.append("vehicle.toml")

        def npz(path: Path, cs: ChannelSet) -> None:
            if write_npz is not None:
                write_npz(path, cs)
            else:
                np.savez(path, dt=cs.dt, names=np.array(cs.names),
                         units=np.array([c.units for c in cs.channels]),
                         data=cs.to_array())

        npz(tmp / "truth" / f"{name}_drive.npz", ev.truth_drive)
        files.append(f"truth/{name}_drive.npz")
        if write_rpc3 is not None:
            write_rpc3(tmp / "truth" / f"{name}_drive.rsp", ev.truth_drive, time_type="DRIVE")
            files.append(f"truth/{name}_drive.rsp")
        combined = []
        for key, cs in ev.truth.items():
            for ch in cs.channels:
                combined.append(ch.with_data(ch.data, name=f"{key}_{ch.name}"))
        npz(tmp / "truth" / f"{name}_truth.npz", ChannelSet(combined, name=f"{name} truth"))
        files.append(f"truth/{name}_truth.npz")
        files.append(f"truth/{name}_truth.json")
        meta = {
            "name": name, "vmast_version": __version__, "params": ev.params,
            "channels": {cid: ev.event[cid].meta.get("title", cid) for cid in ev.event.names},
            "truth": {k: {"channels": cs.names, "units": [c.units for c in cs.channels],
                          "peak": [float(np.max(np.abs(c.data))) for c in cs.channels]}
                      for k, cs in ev.truth.items()},
            "mount_model": "p_m(t) = x_G(t) + R(t) (r_m + f_i(t)): each mount moves rigidly "
                           "with the flexible displacement f_i of its accelerometer i",
            "files": files,
        }
        (tmp / "truth" / f"{name}_truth.json").write_text(json.dumps(meta, indent=2),
                                                         encoding="utf-8")
        (folder / "truth").mkdir(exist_ok=True)
        # the event is replaced as a whole: channels of an earlier event of this name that
        # the new one does not have would otherwise join it on reading
        stale = [p for p in folder.glob(f"{glob.escape(name)}_*.dac")
                 if p.name not in files and p.stem.rpartition("_")[0] == name]
        stale += [p for p in (folder / "truth").glob(f"{glob.escape(name)}_*")
                  if f"truth/{p.name}" not in files]
        for rel in files:
            os.replace(tmp / rel, folder / rel)
        for p in stale:
            p.unlink(missing_ok=True)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    return folder
