"""The ``thesis`` preset against an independent, step-by-step reference implementation.

The reference below is written from method.md / thesis Chapter 4 with different building
blocks (``lstsq`` instead of ``pinv``, ``np.convolve`` running means, scipy's trapezoid and
Rotation, a plain-Python Heun loop), so that the order of the steps and every constant of
the preset are checked, not just "it runs".
"""

from __future__ import annotations

import numpy as np
from scipy import integrate, signal
from scipy.spatial.transform import Rotation

from vmast.drivefile import make_drive_file
from vmast.synthetic import make_event

G0 = 9.80665


def _rmr(x: np.ndarray, m: int) -> np.ndarray:
    h = m // 2
    xp = np.pad(x, ((h, h), (0, 0)), mode="edge")
    k = np.ones(m) / m
    return x - np.column_stack([np.convolve(xp[:, j], k, mode="valid") for j in range(x.shape[1])])


def _ctr(x: np.ndarray, dt: float) -> np.ndarray:
    return integrate.cumulative_trapezoid(x, dx=dt, axis=0, initial=0.0)


def _rms(x: np.ndarray) -> np.ndarray:
    return np.sqrt(np.mean(x ** 2, axis=0))


def _rates(e, w):
    f, t = e[0], e[1]
    a = w[1] * np.sin(f) + w[2] * np.cos(f)
    return np.array([w[0] + a * np.tan(t), w[1] * np.cos(f) - w[2] * np.sin(f), a / np.cos(t)])


def thesis_reference(raw_g: np.ndarray, vehicle, fs: float) -> np.ndarray:
    dt = 1.0 / fs
    pol = np.array([p for a in vehicle.accelerometers.values() for p in a.polarity], float)
    a = (raw_g - raw_g[0]) * G0 * pol                                    # offset, g → SI
    a = signal.sosfiltfilt(signal.butter(4, 50.0, fs=fs, output="sos"), a, axis=0)
    ref = np.array(vehicle.reference_point_mm) / 1e3
    names = list(vehicle.accelerometers)
    r = [np.array(vehicle.accelerometers[n].location_mm) / 1e3 - ref for n in names]
    M = np.vstack([np.hstack([np.eye(3), -np.array([[0, -ri[2], ri[1]], [ri[2], 0, -ri[0]],
                                                      [-ri[1], ri[0], 0]])]) for ri in r])
    q = np.linalg.lstsq(M, a.T, rcond=None)[0].T
    a_g, alpha = q[:, :3], q[:, 3:]
    wf = _rmr(_ctr(alpha, dt), 513)
    w = wf * (_rms(alpha) / _rms(np.gradient(wf, dt, axis=0)))
    E = np.zeros_like(w)
    for k in range(len(w) - 1):                                          # Heun
        d1 = _rates(E[k], w[k])
        d2 = _rates(E[k] + dt * d1, w[k + 1])
        E[k + 1] = E[k] + 0.5 * dt * (d1 + d2)
    R = Rotation.from_euler("ZYX", E[:, ::-1]).as_matrix()
    ag = np.einsum("nij,nj->ni", R, a_g)
    vf = _rmr(_ctr(ag, dt), 513)
    x = _ctr(vf * (_rms(ag) / _rms(np.gradient(vf, dt, axis=0))), dt)
    resid = a - q @ M.T
    u = _ctr(_rmr(_ctr(resid, dt), 129), dt)                             # 4.4.3: once, on v
    out = []
    for m in vehicle.mounts.values():
        i = names.index(m.accelerometer)
        rm = np.array(m.location_mm) / 1e3 - ref
        out.append(x + np.einsum("nij,nj->ni", R, rm + u[:, 3 * i:3 * i + 3]) - rm)
    return np.hstack(out) * 1e3


def test_thesis_preset_matches_reference() -> None:
    ev = make_event(duration_s=6.0, seed=4, ramp_s=1.0)
    raw = ev.event.to_array(ev.vehicle.channel_ids)
    expected = thesis_reference(raw, ev.vehicle, ev.event.fs)
    got = make_drive_file(ev.event, ev.vehicle, preset="thesis").drive.to_array()
    scale = np.max(np.abs(expected))
    np.testing.assert_allclose(got, expected, rtol=0, atol=1e-9 * scale)
