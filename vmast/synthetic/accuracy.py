"""Accuracy of a drive-file result against a synthetic event's ground truth.

One definition, shared by the tests, ``vmast demo`` and the service (issue 3 targets):

* drive displacement error, per channel: ``RMS(bp(result − truth)) / RMS(bp(truth))`` with
  ``bp`` a zero-phase Butterworth band-pass, 2–50 Hz by default; reported per channel, mean
  and worst;
* roll, pitch, yaw error: the same ratio with a 1–15 Hz band-pass;
* the largest change of a mount-to-mount distance in the result (a rigid frame with small
  flexibility keeps it well under 1 mm), beside the truth's.

The band-pass is ``scipy.signal.butter(order, band, "bandpass", output="sos")`` applied with
``sosfiltfilt`` (odd padding over ``3 / low`` seconds, so the filter's start-up transient
stays out of the record); both signals go through the same filter.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from scipy import signal

from vmast.config import VehicleConfig
from vmast.errors import InputError
from vmast.io.channel import ChannelSet

__all__ = ["accuracy", "band_rms_error", "distance_change", "TARGETS"]

#: The acceptance targets of issue 3 for the ``accurate`` preset (fractions, and mm).
TARGETS: dict[str, float] = {
    "drive_mean": 0.01, "drive_worst": 0.02, "roll": 0.01, "pitch": 0.01, "yaw": 0.03,
    "distance_change_mm": 1.0,
}


def _bandpass(x: np.ndarray, band_hz: tuple[float, float], fs_hz: float, order: int,
              what: str) -> np.ndarray:
    lo, hi = (float(v) for v in band_hz)
    if not 0.0 < lo < hi:
        raise InputError(f"{what}: need 0 < low < high, got {band_hz!r} Hz")
    if hi >= 0.5 * fs_hz:
        raise InputError(f"{what}: upper edge {hi:g} Hz is not below the Nyquist frequency "
                         f"{0.5 * fs_hz:g} Hz")
    sos = signal.butter(order, [lo, hi], btype="bandpass", fs=fs_hz, output="sos")
    n = x.shape[0]
    padlen = min(n - 1, int(math.ceil(3.0 * fs_hz / lo)))
    return signal.sosfiltfilt(sos, x, axis=0, padtype="odd", padlen=padlen)


def band_rms_error(result: np.ndarray, truth: np.ndarray, band_hz: tuple[float, float],
                   fs_hz: float, *, order: int = 4) -> np.ndarray:
    """Per-column ``RMS(bp(result − truth)) / RMS(bp(truth))``.

    Parameters
    ----------
    result, truth : (n_samples, n_channels) arrays [any unit, the same for both]
    band_hz : (low, high) [Hz]
    fs_hz : float [Hz]
    order : int
        Butterworth order of the band-pass design (applied forward and backward).

    Returns
    -------
    (n_channels,) array [1]
        NaN where the band-passed truth is identically zero.
    """
    r = np.asarray(result, dtype=np.float64)
    t = np.asarray(truth, dtype=np.float64)
    if r.ndim == 1:
        r, t = r[:, None], t[:, None]
    if r.shape != t.shape:
        raise InputError(f"result shape {r.shape} does not match truth shape {t.shape}")
    if r.shape[0] < 8:
        raise InputError(f"need at least 8 samples to compare, got {r.shape[0]}")
    bt = _bandpass(t, band_hz, fs_hz, order, "band")
    be = _bandpass(r - t, band_hz, fs_hz, order, "band")
    num = np.sqrt(np.mean(be * be, axis=0))
    den = np.sqrt(np.mean(bt * bt, axis=0))
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.where(den > 0.0, num / np.where(den > 0.0, den, 1.0), np.nan)


def distance_change(drive: ChannelSet, vehicle: VehicleConfig) -> dict[str, np.ndarray]:
    """Change of each mount-to-mount distance [mm] implied by a drive file.

    Parameters
    ----------
    drive : ChannelSet
        ``<mount>_x, _y, _z`` global displacements [mm].
    vehicle : VehicleConfig
        Gives the initial mount locations [mm].

    Returns
    -------
    dict
        ``{"AB": (n,) array, ...}``: ``|p_A(t) − p_B(t)| − |p_A(0) − p_B(0)|`` [mm].
    """
    names = list(vehicle.mounts)
    pos = {}
    for m in names:
        d = drive.to_array([f"{m}_x", f"{m}_y", f"{m}_z"])
        pos[m] = np.asarray(vehicle.mounts[m].location_mm)[None, :] + d
    out = {}
    for i, a in enumerate(names):
        for b in names[i + 1:]:
            dist = np.linalg.norm(pos[a] - pos[b], axis=1)
            d0 = np.linalg.norm(np.subtract(vehicle.mounts[a].location_mm,
                                            vehicle.mounts[b].location_mm))
            out[a + b] = dist - d0
    return out


def _check_like(result: ChannelSet, truth: ChannelSet, what: str) -> None:
    missing = [k for k in truth.names if k not in result]
    if missing:
        raise InputError(f"{what}: result has no channel(s) {', '.join(missing)} "
                         f"(has {', '.join(result.names) or 'none'})")
    if result.n != truth.n:
        raise InputError(f"{what}: result has {result.n} samples but the truth has {truth.n}")
    if abs(result.dt - truth.dt) > 1e-6 * truth.dt:
        raise InputError(f"{what}: result is sampled at {result.fs:g} Hz but the truth at "
                         f"{truth.fs:g} Hz")


def _num(x: float) -> float | None:
    return None if not math.isfinite(x) else float(x)


def accuracy(result_drive: ChannelSet, result_euler: ChannelSet | None, ev: Any, *,
             drive_band_hz: tuple[float, float] = (2.0, 50.0),
             euler_band_hz: tuple[float, float] = (1.0, 15.0), order: int = 4) -> dict:
    """Errors of a drive-file result against a synthetic event's truth (JSON-able dict).

    Parameters
    ----------
    result_drive : ChannelSet
        The computed drive file, channels ``A_x … C_z`` [mm] (as ``DriveFileResult.drive``).
    result_euler : ChannelSet or None
        The computed ``roll, pitch, yaw`` [deg] (``DriveFileResult.arrays["euler"]``);
        ``None`` skips the angle errors.
    ev : SyntheticEvent
        The event with its truth.
    drive_band_hz, euler_band_hz : (low, high) [Hz]
        Band-pass of the comparisons (issue 3: 2–50 Hz and 1–15 Hz).
    order : int
        Butterworth order of the band-pass design.

    Returns
    -------
    dict
        ``drive``: ``per_channel`` (dict), ``mean``, ``worst``, ``worst_channel``,
        ``band_hz``; ``euler``: ``roll``, ``pitch``, ``yaw``, ``band_hz`` (or ``None``);
        ``distance_change_mm``: largest ``|change|`` per mount pair in the result and in
        the truth, ``max_result``, ``max_truth``; ``targets`` and ``meets_targets`` (dict of
        bools, and ``all``). Errors are fractions (0.01 = 1 %); a channel whose band-passed
        truth is zero gets ``None``.
    """
    truth = ev.truth_drive
    _check_like(result_drive, truth, "drive accuracy")
    fs = truth.fs
    err = band_rms_error(result_drive.to_array(truth.names), truth.to_array(), drive_band_hz,
                         fs, order=order)
    per = {k: _num(v) for k, v in zip(truth.names, err, strict=True)}
    valid = {k: v for k, v in per.items() if v is not None}
    worst_ch = max(valid, key=lambda k: valid[k]) if valid else None
    out: dict[str, Any] = {
        "drive": {
            "band_hz": [float(drive_band_hz[0]), float(drive_band_hz[1])],
            "per_channel": per,
            "mean": _num(float(np.mean(list(valid.values())))) if valid else None,
            "worst": valid[worst_ch] if worst_ch else None,
            "worst_channel": worst_ch,
        },
        "euler": None,
    }
    if result_euler is not None:
        te = ev.truth_euler
        _check_like(result_euler, te, "Euler-angle accuracy")
        e = band_rms_error(result_euler.to_array(te.names), te.to_array(), euler_band_hz, fs,
                           order=order)
        out["euler"] = {"band_hz": [float(euler_band_hz[0]), float(euler_band_hz[1])],
                        **{k: _num(v) for k, v in zip(te.names, e, strict=True)}}
    res_d = distance_change(result_drive, ev.vehicle)
    tru_d = distance_change(truth, ev.vehicle)
    out["distance_change_mm"] = {
        "result": {k: float(np.max(np.abs(v))) for k, v in res_d.items()},
        "truth": {k: float(np.max(np.abs(v))) for k, v in tru_d.items()},
        "max_result": float(max((np.max(np.abs(v)) for v in res_d.values()), default=0.0)),
        "max_truth": float(max((np.max(np.abs(v)) for v in tru_d.values()), default=0.0)),
    }
    meets: dict[str, bool] = {}
    d = out["drive"]
    meets["drive_mean"] = d["mean"] is not None and d["mean"] <= TARGETS["drive_mean"]
    meets["drive_worst"] = d["worst"] is not None and d["worst"] <= TARGETS["drive_worst"]
    if out["euler"] is not None:
        for k in ("roll", "pitch", "yaw"):
            v = out["euler"].get(k)
            meets[k] = v is not None and v <= TARGETS[k]
    meets["distance_change_mm"] = (out["distance_change_mm"]["max_result"]
                                   <= TARGETS["distance_change_mm"])
    meets["all"] = all(meets.values())
    out["targets"] = dict(TARGETS)
    out["meets_targets"] = meets
    return out
