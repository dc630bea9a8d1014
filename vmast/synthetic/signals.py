"""Band-limited signals with exact analytic derivatives.

A :class:`SineSum` is a sum of sinusoids ``Σ_k A_k sin(2π f_k t + φ_k)`` per output column,
optionally multiplied by a smooth fade-in/fade-out window ``w(t)`` (quintic smoothstep,
``w = w' = w'' = 0`` at both ends of the record) so that the motion starts and ends at rest
at zero. The value, first and second derivatives are evaluated analytically at any time,
which is what makes the synthetic events' ground truth exact.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import cast

import numpy as np

from vmast.errors import InputError

__all__ = ["SineSum", "smooth_window", "band_limited", "check_band"]


def check_band(band_hz: tuple[float, float], fs_hz: float, name: str) -> tuple[float, float]:
    """Validate a frequency band ``(low, high)`` [Hz] against the Nyquist frequency."""
    try:
        lo, hi = (float(v) for v in band_hz)
    except (TypeError, ValueError):
        raise InputError(f"{name}: expected a (low, high) pair in Hz, got {band_hz!r}") from None
    if not (np.isfinite(lo) and np.isfinite(hi)) or not 0.0 < lo < hi:
        raise InputError(f"{name}: need 0 < low < high, got {band_hz!r} Hz")
    if hi >= 0.5 * fs_hz:
        raise InputError(f"{name}: upper frequency {hi:g} Hz is not below the Nyquist frequency "
                         f"{0.5 * fs_hz:g} Hz (fs = {fs_hz:g} Hz)")
    return lo, hi


def smooth_window(t: np.ndarray, duration_s: float, ramp_s: float
                  ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Fade-in/fade-out window and its first two derivatives.

    ``w(t) = s(t / ramp_s) · s((duration_s − t) / ramp_s)`` with the quintic smoothstep
    ``s(u) = 10u³ − 15u⁴ + 6u⁵`` on [0, 1] (0 below, 1 above), so ``w``, ``w'`` and ``w''``
    vanish at ``t = 0`` and ``t = duration_s`` and ``w = 1`` in between the ramps.

    Parameters
    ----------
    t : (n,) array [s]
    duration_s : float [s]
    ramp_s : float [s]
        Length of each ramp; 0 gives ``w = 1`` everywhere.

    Returns
    -------
    w, dw, ddw : (n,) arrays [1], [1/s], [1/s²]
    """
    t = np.asarray(t, dtype=np.float64)
    if ramp_s <= 0.0:
        return np.ones_like(t), np.zeros_like(t), np.zeros_like(t)

    def step(u: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        inside = (u > 0.0) & (u < 1.0)
        uc = np.clip(u, 0.0, 1.0)
        s = uc ** 3 * (10.0 - 15.0 * uc + 6.0 * uc ** 2)
        ds = np.where(inside, 30.0 * uc ** 2 * (1.0 - uc) ** 2, 0.0)
        dds = np.where(inside, 60.0 * uc * (1.0 - uc) * (1.0 - 2.0 * uc), 0.0)
        return s, ds, dds

    a, da, dda = step(t / ramp_s)
    b, db, ddb = step((duration_s - t) / ramp_s)
    # d/dt of the second factor carries a factor −1/ramp_s per derivative
    da, dda = da / ramp_s, dda / ramp_s ** 2
    db, ddb = -db / ramp_s, ddb / ramp_s ** 2
    return a * b, da * b + a * db, dda * b + 2.0 * da * db + a * ddb


@dataclass(frozen=True)
class SineSum:
    """``y_j(t) = scale_j · w(t) · Σ_k amplitude[k, j] · sin(2π freq_hz[k, j] t + phase[k, j])``.

    Attributes
    ----------
    freq_hz : (k, m) array [Hz]
    amplitude : (k, m) array [output unit]
    phase : (k, m) array [rad]
    duration_s, ramp_s : float [s]
        Window parameters (see :func:`smooth_window`).
    """

    freq_hz: np.ndarray
    amplitude: np.ndarray
    phase: np.ndarray
    duration_s: float
    ramp_s: float

    @property
    def n_outputs(self) -> int:
        return int(self.freq_hz.shape[1])

    def value(self, t: np.ndarray) -> np.ndarray:
        """The value alone at times ``t`` (n, m) [unit]: cheaper than :meth:`evaluate`."""
        t = np.asarray(t, dtype=np.float64).reshape(-1)
        grid = _uniform_grid(t)
        if grid is not None:
            s = self._sums_grid(t.shape[0], *grid, derivatives=False)[0]
        else:
            s = self._sums_direct(t, derivatives=False)[0]
        return smooth_window(t, self.duration_s, self.ramp_s)[0][:, None] * s

    def evaluate(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Value and exact first and second time derivatives at times ``t``.

        Equally spaced times (a sample grid) take a fast path that factors each phasor as
        ``exp(iω(t_b + c dt)) = exp(iω t_b) · exp(iω c dt)`` over blocks ``b`` and offsets
        ``c`` and sums the components with one complex matrix product; it agrees with the
        direct evaluation to rounding (a test checks it).

        Parameters
        ----------
        t : (n,) array [s]

        Returns
        -------
        y, dy, ddy : (n, m) arrays [unit], [unit/s], [unit/s²]
        """
        t = np.asarray(t, dtype=np.float64).reshape(-1)
        grid = _uniform_grid(t)
        if grid is not None:
            s, ds_, dds_ = self._sums_grid(t.shape[0], *grid, derivatives=True)
        else:
            s, ds_, dds_ = self._sums_direct(t, derivatives=True)
        ds, dds = cast(np.ndarray, ds_), cast(np.ndarray, dds_)
        win, dwin, ddwin = smooth_window(t, self.duration_s, self.ramp_s)
        win, dwin, ddwin = win[:, None], dwin[:, None], ddwin[:, None]
        return win * s, dwin * s + win * ds, ddwin * s + 2.0 * dwin * ds + win * dds

    def _sums_direct(self, t: np.ndarray, *, derivatives: bool
                     ) -> tuple[np.ndarray, np.ndarray | None, np.ndarray | None]:
        n, m = t.shape[0], self.n_outputs
        s = np.zeros((n, m))
        ds = np.zeros((n, m)) if derivatives else None
        dds = np.zeros((n, m)) if derivatives else None
        arg = np.empty((n, m))
        sn = np.empty((n, m))
        cs = np.empty((n, m)) if derivatives else None
        tcol = t[:, None]
        for k in range(self.freq_hz.shape[0]):
            w = 2.0 * np.pi * self.freq_hz[k]           # (m,)
            a = self.amplitude[k]
            np.multiply(tcol, w, out=arg)
            arg += self.phase[k]
            np.sin(arg, out=sn)
            if ds is not None and dds is not None and cs is not None:
                np.cos(arg, out=cs)
                ds += cs * (a * w)
                dds -= sn * (a * w * w)
            sn *= a
            s += sn
        return s, ds, dds

    def _sums_grid(self, n: int, t0: float, dt: float, *, derivatives: bool
                   ) -> tuple[np.ndarray, np.ndarray | None, np.ndarray | None]:
        m = self.n_outputs
        block = max(1, int(np.ceil(np.sqrt(n))))
        n_blocks = -(-n // block)
        tb = t0 + dt * block * np.arange(n_blocks)      # block start times
        c = dt * np.arange(block)                       # offsets within a block
        s = np.empty((n, m))
        ds = np.empty((n, m)) if derivatives else None
        dds = np.empty((n, m)) if derivatives else None
        for j in range(m):
            w = 2.0 * np.pi * self.freq_hz[:, j]        # (k,)
            a = self.amplitude[:, j]
            P = np.exp(1j * (tb[:, None] * w[None, :] + self.phase[None, :, j]))  # (nb, k)
            Q = np.exp(1j * (c[:, None] * w[None, :])).T                          # (k, B)
            s[:, j] = ((P * a) @ Q).imag.reshape(-1)[:n]
            if ds is not None and dds is not None:
                ds[:, j] = ((P * (a * w)) @ Q).real.reshape(-1)[:n]
                dds[:, j] = -((P * (a * w * w)) @ Q).imag.reshape(-1)[:n]
        return s, ds, dds

    def scaled(self, factor: np.ndarray) -> SineSum:
        """The same signal with each output column multiplied by ``factor[j]``."""
        f = np.broadcast_to(np.asarray(factor, dtype=np.float64), (self.n_outputs,))
        return SineSum(self.freq_hz, self.amplitude * f[None, :], self.phase,
                       self.duration_s, self.ramp_s)


def _uniform_grid(t: np.ndarray) -> tuple[float, float] | None:
    """``(t0, dt)`` if ``t`` is an equally spaced increasing grid (to rounding), else None."""
    n = t.shape[0]
    if n < 64:
        return None
    dt = (t[-1] - t[0]) / (n - 1)
    if not dt > 0.0:
        return None
    ideal = t[0] + dt * np.arange(n)
    if np.max(np.abs(t - ideal)) > 1e-12 * max(1.0, abs(t[-1]), abs(t[0])):
        return None
    return float(t[0]), float(dt)


def band_limited(rng: np.random.Generator, band_hz: tuple[float, float], n_outputs: int, *,
                 n_components: int, duration_s: float, ramp_s: float, t: np.ndarray,
                 peak: np.ndarray) -> SineSum:
    """A random band-limited :class:`SineSum` scaled to a given peak on the sample grid.

    The band is split into ``n_components`` equal bins and each output gets one frequency
    drawn uniformly in each bin, a uniform random phase and an amplitude ``∝ 1/f``
    (a displacement spectrum falling as f⁻², like a road profile). Each column is then
    scaled so that ``max |y(t)|`` over the samples ``t`` equals ``peak[j]`` (a zero
    peak gives a zero signal). Scaling is exact, so the derivatives stay exact.
    """
    lo, hi = band_hz
    edges = np.linspace(lo, hi, n_components + 1)
    u = rng.uniform(size=(n_components, n_outputs))
    freq = edges[:-1, None] + u * np.diff(edges)[:, None]
    phase = rng.uniform(0.0, 2.0 * np.pi, size=(n_components, n_outputs))
    amp = 1.0 / freq
    raw = SineSum(freq, amp, phase, float(duration_s), float(ramp_s))
    y = raw.value(t)
    cur = np.max(np.abs(y), axis=0) if y.shape[0] else np.ones(n_outputs)
    peak = np.broadcast_to(np.asarray(peak, dtype=np.float64), (n_outputs,))
    factor = np.where(cur > 0.0, peak / np.where(cur > 0.0, cur, 1.0), 0.0)
    return raw.scaled(factor)
