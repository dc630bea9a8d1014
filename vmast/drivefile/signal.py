"""Signal-processing building blocks of drive-file generation.

All functions work on arrays shaped ``(n_samples, n_channels)`` (or 1-D), time on
axis 0, and return new arrays. Units are those of the input; integration multiplies by
[s] per order.

* :func:`initial_processing` — ``none``, ``offset``, ``detrend``, ``offset+detrend``.
* :func:`lowpass` — zero-phase Butterworth (second-order sections, forward and backward:
  the numbers of ``scipy.signal.sosfiltfilt``, from a compiled pass over all channels).
* :func:`running_mean` / :func:`running_mean_removal` — the thesis's running mean
  (window ``m = 2n + 1`` samples) with the edge modes of thesis 2.2.3.
* :func:`cumulative_integral` — trapezoidal time integration starting at 0.
* :func:`fd_integrate`, :func:`fd_highpass`, :func:`derivative` — exact
  frequency-domain integration / high-pass / derivative with a zero-phase Butterworth
  magnitude high-pass (``|H|² = 1 / (1 + (fc/f)^(2N))``, the gain of ``sosfiltfilt``
  with an order-N filter).
"""

from __future__ import annotations

from functools import lru_cache

import numba
import numpy as np
from scipy import fft as sfft
from scipy import signal as ss

from vmast.errors import ConfigError, InputError

__all__ = [
    "initial_processing", "lowpass", "lowpass_columns", "running_mean", "running_mean_removal",
    "cumulative_integral", "fd_integrate", "fd_highpass", "fd_filter", "derivative",
    "second_derivative", "bandpass", "sosfiltfilt", "rms", "mean0", "channel_major", "FDSpectrum",
    "fit_sums", "fd_outputs", "transform_all",
]


def rms(x: np.ndarray, axis: int = 0) -> np.ndarray:
    """Root mean square along ``axis``."""
    x = np.asarray(x, dtype=np.float64)
    if x.ndim == 2 and axis == 0:      # no squared copy of the record
        return np.sqrt(np.einsum("ij,ij->j", x, x) / x.shape[0])
    return np.sqrt(np.mean(np.square(x), axis=axis))


def mean0(x: np.ndarray) -> np.ndarray:
    """``x.mean(axis=0)``, the same numbers.

    For a C-ordered (n, m ≥ 2) array numpy sums row after row (the reduced axis is not the
    contiguous one), at some 10 ns a sample with so few columns; the compiled loop adds in
    the same order, ten times faster. Anything else goes to numpy.
    """
    x = np.asarray(x, dtype=np.float64)
    if x.ndim != 2 or x.shape[1] < 2 or x.shape[0] == 0 or not x.flags.c_contiguous:
        return x.mean(axis=0)
    return _column_sums(x) / x.shape[0]


@numba.njit(cache=True)
def _column_sums(x):  # pragma: no cover - compiled
    # each column summed row after row, as numpy does; four columns at a time in scalar
    # accumulators (the additions of one column form one chain: kept in registers, not
    # stored and reloaded every row)
    n, m = x.shape
    s = np.zeros(m)
    for j0 in range(0, m - 3, 4):
        a0 = a1 = a2 = a3 = 0.0
        for i in range(n):
            a0 += x[i, j0]
            a1 += x[i, j0 + 1]
            a2 += x[i, j0 + 2]
            a3 += x[i, j0 + 3]
        s[j0], s[j0 + 1], s[j0 + 2], s[j0 + 3] = a0, a1, a2, a3
    j0 = m - m % 4
    if m - j0 == 3:
        a0 = a1 = a2 = 0.0
        for i in range(n):
            a0 += x[i, j0]
            a1 += x[i, j0 + 1]
            a2 += x[i, j0 + 2]
        s[j0], s[j0 + 1], s[j0 + 2] = a0, a1, a2
    elif m - j0 == 2:
        a0 = a1 = 0.0
        for i in range(n):
            a0 += x[i, j0]
            a1 += x[i, j0 + 1]
        s[j0], s[j0 + 1] = a0, a1
    elif m - j0 == 1:
        a0 = 0.0
        for i in range(n):
            a0 += x[i, j0]
        s[j0] = a0
    return s


def fit_sums(meas: np.ndarray, rigid: np.ndarray, rep: np.ndarray, resid: np.ndarray
             ) -> tuple[np.ndarray, ...]:
    """Column sums of the drive file's fit statistics over four (n, m) arrays, in one pass.

    Returns ``(Σ meas², Σ rigid², Σ rep², Σ resid², Σ dm², Σ dr², Σ dm·dr)`` per column,
    with ``dm = meas − mean0(meas)``, ``dr = rigid − mean0(rigid)``: the numbers of
    ``np.einsum("ij,ij->j", ·, ·)`` of those arrays (which adds row after row, as this
    loop does), without making ``dm``, ``dr`` or reading each array once per sum.
    """
    a, b, r, e = (np.ascontiguousarray(v, dtype=np.float64).reshape(np.shape(v)[0], -1)
                  for v in (meas, rigid, rep, resid))
    out = np.zeros((7, a.shape[1]))
    _fit_sums(a, b, r, e, mean0(a), mean0(b), out)
    return tuple(out)


@numba.njit(cache=True)
def _fit_sums(a, b, r, e, ma, mb, out):  # pragma: no cover - compiled
    n, m = a.shape
    for i in range(n):
        for j in range(m):
            da = a[i, j] - ma[j]
            db = b[i, j] - mb[j]
            out[0, j] += a[i, j] * a[i, j]
            out[1, j] += b[i, j] * b[i, j]
            out[2, j] += r[i, j] * r[i, j]
            out[3, j] += e[i, j] * e[i, j]
            out[4, j] += da * da
            out[5, j] += db * db
            out[6, j] += da * db


def channel_major(x: np.ndarray, c: float = 1.0, *, divide: bool = False,
                  out: np.ndarray | None = None) -> np.ndarray:
    """``x * c`` (``x / c`` with ``divide``) for an (n, m) ``x``, as an (n, m) view of a
    C-ordered (m, n) array: each channel's column contiguous, ready for :class:`Channel`
    without a strided copy each. One compiled pass that reads ``x`` in its own order.
    ``out``: the C-ordered (m, n) array to write (e.g. rows of a larger block)."""
    x = np.ascontiguousarray(x, dtype=np.float64)
    x2 = x.reshape(x.shape[0], -1)
    n, m = x2.shape
    if out is None:
        out = np.empty((m, n))
    if not divide:
        _scaled_transpose(x2, float(c), False, out)
        return out.T
    # a division is four to eight times dearer than a product unless vectorised: numpy's
    # divide over contiguous blocks of rows (the same quotients), then the transpose
    rows = max(1, _CM_BLOCK // max(1, m))
    buf = np.empty((min(rows, n), m))
    for i in range(0, n, rows):
        blk = buf[:min(rows, n - i)]
        np.divide(x2[i:i + rows], float(c), out=blk)
        _transpose_into(blk, out, i)
    return out.T


#: elements per block of channel_major's divisions (half a megabyte: in the L2 cache)
_CM_BLOCK = 1 << 16


@numba.njit(cache=True)
def _transpose_into(b, out, i0):  # pragma: no cover - compiled
    n, m = b.shape
    for i in range(n):
        for j in range(m):
            out[j, i0 + i] = b[i, j]


@numba.njit(cache=True)
def _scaled_transpose(x, c, divide, out):  # pragma: no cover - compiled
    n, m = x.shape
    for i in range(n):
        for j in range(m):
            out[j, i] = x[i, j] / c if divide else x[i, j] * c


def initial_processing(x: np.ndarray, mode: str, *, copy: bool = True) -> np.ndarray:
    """Thesis 4.5 initial processing of raw channels (time on axis 0).

    ``none``; ``offset`` subtracts the first sample; ``detrend`` removes the
    least-squares straight line over the whole record; ``offset+detrend`` does both.
    Returns a new array; with ``copy=False`` a float64 ``x`` the caller owns is worked on
    (and, for ``none`` and ``offset``, returned) in place.
    """
    x = np.array(x, dtype=np.float64, copy=True) if copy else np.asarray(x, dtype=np.float64)
    if mode in ("offset", "offset+detrend"):
        x -= x[:1]
    if mode in ("detrend", "offset+detrend"):
        x = ss.detrend(x, axis=0, type="linear")
    elif mode not in ("none", "offset"):
        raise ConfigError(f"initial_processing = {mode!r}: expected none, offset, detrend "
                          f"or offset+detrend")
    return x


def _check_cutoff(name: str, fc: float, fs: float) -> None:
    if not 0.0 < fc < fs / 2.0:
        raise ConfigError(f"{name} = {fc!r} Hz must be above 0 and below the Nyquist "
                          f"frequency {fs / 2.0:g} Hz (sample rate {fs:g} Hz)")


def _butter_sos(order: int, wn: float | tuple[float, float], btype: str, fs: float
                ) -> np.ndarray:
    """``scipy.signal.butter(order, wn, btype, fs=fs, output="sos")``, designed once per
    set of arguments (a design costs a quarter to half a millisecond, six of them a drive
    file); a fresh, writable copy each call (the compiled passes take writable arrays)."""
    return _butter_design(order, wn, btype, fs).copy()


@lru_cache(maxsize=64)
def _butter_design(order: int, wn: float | tuple[float, float], btype: str, fs: float
                   ) -> np.ndarray:
    sos = ss.butter(order, list(wn) if isinstance(wn, tuple) else wn, btype=btype, fs=fs,
                    output="sos")
    sos.setflags(write=False)
    return sos


def lowpass(x: np.ndarray, fc: float, fs: float, *, order: int = 4,
            name: str = "lowpass_hz") -> np.ndarray:
    """Zero-phase Butterworth low-pass, ``sosfiltfilt`` along axis 0.

    Parameters
    ----------
    x : (n_samples, ...) array
    fc : float
        Cut-off frequency [Hz] (−3 dB of the single pass; −6 dB zero-phase).
    fs : float
        Sample rate [Hz].
    """
    _check_cutoff(name, fc, fs)
    sos = _butter_sos(int(order), float(fc), "low", float(fs))
    return sosfiltfilt(sos, x)


def lowpass_columns(columns: list[np.ndarray], scale: np.ndarray, fc: float, fs: float, *,
                    order: int = 4, name: str = "lowpass_hz") -> np.ndarray:
    """``lowpass(np.column_stack(columns) * scale, fc, fs, order=order)`` for float64
    columns, the same numbers, without the stacked copy: the columns are written straight
    into the middle of :func:`sosfiltfilt`'s padded array, scaled and extended there, and
    filtered in place (returns the (n, m) view of its middle)."""
    _check_cutoff(name, fc, fs)
    sos = _butter_sos(int(order), float(fc), "low", float(fs))
    n, m = columns[0].shape[0], len(columns)
    ntaps = 2 * sos.shape[0] + 1 - min(int((sos[:, 2] == 0).sum()), int((sos[:, 5] == 0).sum()))
    edge = 3 * ntaps
    if n <= edge:
        raise ValueError(f"The length of the input vector x must be greater than padlen, "
                         f"which is {edge}.")
    y = np.empty((n + 2 * edge, m))
    mid = y[edge:edge + n]
    for j, c in enumerate(columns):
        mid[:, j] = c
    mid *= scale
    # sosfiltfilt's odd extension: 2 x[0] − x[edge:0:-1] and 2 x[−1] − x[-2:-(edge + 2):-1]
    np.subtract(2 * mid[:1], mid[edge:0:-1], out=y[:edge])
    np.subtract(2 * mid[-1:], mid[-2:-(edge + 2):-1], out=y[edge + n:])
    _sosfiltfilt_inplace(np.ascontiguousarray(sos, dtype=np.float64), y)
    return y[edge:edge + n]


def bandpass(x: np.ndarray, band: tuple[float, float], fs: float, *, order: int = 4,
             name: str = "band") -> np.ndarray:
    """Zero-phase Butterworth band-pass (``sosfiltfilt``) along axis 0 [Hz]."""
    lo, hi = band
    _check_cutoff(f"{name} low", lo, fs)
    _check_cutoff(f"{name} high", hi, fs)
    sos = _butter_sos(int(order), (float(lo), float(hi)), "band", float(fs))
    return sosfiltfilt(sos, x)


def sosfiltfilt(sos: np.ndarray, x: np.ndarray, *, padded: bool = True) -> np.ndarray:
    """``scipy.signal.sosfiltfilt(sos, x, axis=0)`` (``padded=False``: ``padtype=None``).

    The same steps and the same arithmetic, sample by sample (odd extension by
    ``3 · ntaps`` samples, initial states ``sosfilt_zi · first sample`` forward and
    ``· last sample`` backward), so the same numbers; but one compiled pass filters every
    channel of a sample at once (the channels are independent, so they pipeline) on a
    C-ordered copy, instead of one channel after another: 2–3 times faster for 3–9 channels.
    Returns a new C-ordered array shaped like ``x``.
    """
    sos = np.ascontiguousarray(sos, dtype=np.float64)
    x = np.asarray(x, dtype=np.float64)
    n = x.shape[0]
    edge = 0
    if padded:
        ntaps = 2 * sos.shape[0] + 1 - min(int((sos[:, 2] == 0).sum()),
                                           int((sos[:, 5] == 0).sum()))
        edge = 3 * ntaps
        if n <= edge:
            raise ValueError(f"The length of the input vector x must be greater than padlen, "
                             f"which is {edge}.")
    shape = x.shape
    x2 = x.reshape(n, -1)
    if edge:
        y = np.concatenate((2 * x2[:1] - x2[edge:0:-1], x2,
                            2 * x2[-1:] - x2[-2:-(edge + 2):-1]), axis=0)
    else:
        y = np.array(x2, order="C", copy=True)
    _sosfiltfilt_inplace(sos, y)
    if edge:
        y = y[edge:edge + n]
    return y.reshape(shape)


def _sosfiltfilt_inplace(sos: np.ndarray, y: np.ndarray) -> None:
    """The forward and backward passes of :func:`sosfiltfilt` over the (C-ordered, already
    padded) ``y`` (N, m), in place."""
    zi = _sosfilt_zi(sos.tobytes(), sos.shape[0])[:, :, None]   # (sections, 2, 1) · (1, m)
    for reverse, edge in ((False, y[:1]), (True, y[-1:])):
        z = np.ascontiguousarray(zi * edge)
        if sos.shape[0] == 2:
            # two sections (the order-4 baselines): three channels at a time, their states
            # in registers -- the same arithmetic, twice as fast as the general loop for
            # the few channels those have
            m = y.shape[1]
            for j0 in range(0, m, 3):
                _sos2_lanes3(sos, y, z, reverse, j0, min(j0 + 1, m - 1), min(j0 + 2, m - 1))
        else:
            _sosfilt_rows(sos, y, z, reverse)


@lru_cache(maxsize=64)
def _sosfilt_zi(sos_bytes: bytes, sections: int) -> np.ndarray:
    """``scipy.signal.sosfilt_zi`` of the sections in ``sos_bytes`` (float64, (sections, 6)),
    solved once per filter (a quarter of a millisecond each, six a drive file); read-only."""
    zi = ss.sosfilt_zi(np.frombuffer(sos_bytes, dtype=np.float64).reshape(sections, 6))
    zi.setflags(write=False)
    return zi


@numba.njit(cache=True)
def _sosfilt_rows(sos, x, zi, reverse):  # pragma: no cover - compiled
    # scipy.signal._sosfilt's direct form II transposed, term for term, along axis 0 of
    # x (N, m) (backwards with reverse), all m channels of a sample per section
    N, m = x.shape
    for i in range(N):
        k = N - 1 - i if reverse else i
        for s in range(sos.shape[0]):
            b0, b1, b2, a1, a2 = sos[s, 0], sos[s, 1], sos[s, 2], sos[s, 4], sos[s, 5]
            for j in range(m):
                x_cur = x[k, j]
                x_new = b0 * x_cur + zi[s, 0, j]
                zi[s, 0, j] = b1 * x_cur - a1 * x_new + zi[s, 1, j]
                zi[s, 1, j] = b2 * x_cur - a2 * x_new
                x[k, j] = x_new


@numba.njit(cache=True)
def _sos2_lanes3(sos, x, zi, reverse, j0, j1, j2):  # pragma: no cover - compiled
    # _sosfilt_rows for two sections on the channels j0, j1, j2 (a channel may repeat: each
    # sample's three inputs are read before any is written, and a repeated lane computes
    # the same numbers), every state a local scalar; zi is read, not updated
    N = x.shape[0]
    b00, b01, b02, a01, a02 = sos[0, 0], sos[0, 1], sos[0, 2], sos[0, 4], sos[0, 5]
    b10, b11, b12, a11, a12 = sos[1, 0], sos[1, 1], sos[1, 2], sos[1, 4], sos[1, 5]
    p0, q0, r0 = zi[0, 0, j0], zi[0, 0, j1], zi[0, 0, j2]
    p1, q1, r1 = zi[0, 1, j0], zi[0, 1, j1], zi[0, 1, j2]
    u0, v0, w0 = zi[1, 0, j0], zi[1, 0, j1], zi[1, 0, j2]
    u1, v1, w1 = zi[1, 1, j0], zi[1, 1, j1], zi[1, 1, j2]
    for i in range(N):
        k = N - 1 - i if reverse else i
        xa, xb, xc = x[k, j0], x[k, j1], x[k, j2]
        # section 0
        ya = b00 * xa + p0
        p0 = b01 * xa - a01 * ya + p1
        p1 = b02 * xa - a02 * ya
        yb = b00 * xb + q0
        q0 = b01 * xb - a01 * yb + q1
        q1 = b02 * xb - a02 * yb
        yc = b00 * xc + r0
        r0 = b01 * xc - a01 * yc + r1
        r1 = b02 * xc - a02 * yc
        # section 1
        za = b10 * ya + u0
        u0 = b11 * ya - a11 * za + u1
        u1 = b12 * ya - a12 * za
        zb = b10 * yb + v0
        v0 = b11 * yb - a11 * zb + v1
        v1 = b12 * yb - a12 * zb
        zc = b10 * yc + w0
        w0 = b11 * yc - a11 * zc + w1
        w1 = b12 * yc - a12 * zc
        x[k, j0] = za
        x[k, j1] = zb
        x[k, j2] = zc


def check_window(window: int, n: int, name: str) -> int:
    """Validate a running-mean window against the record length."""
    if window < 3 or window % 2 == 0:
        raise ConfigError(f"{name} = {window!r}: the running-mean window must be an odd "
                          f"number of samples >= 3 (m = 2n + 1)")
    if window > n:
        raise ConfigError(f"{name} = {window!r} samples is longer than the record "
                          f"({n} samples)")
    return window


def running_mean(x: np.ndarray, window: int, *, mode: str = "edge") -> np.ndarray:
    """Centred running mean over ``window = 2n + 1`` samples (thesis 2.2.3).

    Edge treatment for the first and last ``n`` samples:

    * ``edge`` — pad with the first / last value;
    * ``zero`` — pad with zeros;
    * ``mean`` — average over the part of the window inside the record (equivalent to
      padding with the mean of that subset);
    * ``window`` — pad the start with the first half-window ``x[:n]`` and the end with
      the last half-window ``x[-n:]`` (copied, not mirrored).

    Computed with cumulative sums, O(n_samples) per channel.
    """
    x = np.asarray(x, dtype=np.float64)
    n_samp = x.shape[0]
    check_window(window, n_samp, "window")
    h = window // 2
    if mode == "mean":
        c = np.cumsum(x, axis=0)
        c = np.concatenate([np.zeros((1,) + x.shape[1:]), c], axis=0)
        idx = np.arange(n_samp)
        lo = np.clip(idx - h, 0, n_samp)
        hi = np.clip(idx + h + 1, 0, n_samp)
        cnt = (hi - lo).reshape((-1,) + (1,) * (x.ndim - 1))
        return (c[hi] - c[lo]) / cnt
    if mode == "edge":
        pad_lo = np.repeat(x[:1], h, axis=0)
        pad_hi = np.repeat(x[-1:], h, axis=0)
    elif mode == "zero":
        pad_lo = np.zeros((h,) + x.shape[1:])
        pad_hi = pad_lo
    elif mode == "window":
        pad_lo = x[:h]
        pad_hi = x[n_samp - h:]
    else:
        raise ConfigError(f"edge_mode = {mode!r}: expected edge, zero, mean or window")
    xp = np.concatenate([pad_lo, x, pad_hi], axis=0)
    c = np.cumsum(xp, axis=0)
    c = np.concatenate([np.zeros((1,) + x.shape[1:]), c], axis=0)
    return (c[window:] - c[:-window]) / window


def running_mean_removal(x: np.ndarray, window: int, *, mode: str = "edge") -> np.ndarray:
    """``x`` minus its :func:`running_mean`."""
    return np.asarray(x, dtype=np.float64) - running_mean(x, window, mode=mode)


def cumulative_integral(x: np.ndarray, dt: float) -> np.ndarray:
    """Trapezoidal integral along axis 0, starting at 0 [units·s]."""
    x = np.asarray(x, dtype=np.float64)
    out = np.empty_like(x)
    out[:1] = 0.0
    np.cumsum(0.5 * dt * (x[1:] + x[:-1]), axis=0, out=out[1:])
    return out


def _fft_length(n: int, dt: float, fc: float) -> int:
    """Zero padding of eight cut-off periods (at least n/4): no wrap-around of the
    integrator's decaying response, at a fraction of the cost of doubling the length."""
    pad = max(n // 4, int(np.ceil(8.0 / (fc * dt))))
    return sfft.next_fast_len(n + pad, real=True)


@lru_cache(maxsize=32)
def _gain(nfft: int, dt: float, fc: float, order: int, times: int) -> np.ndarray:
    f = sfft.rfftfreq(nfft, dt)
    g = np.zeros(f.shape, dtype=complex)
    nz = f > 0
    g[nz] = 1.0 / (1.0 + (fc / f[nz]) ** (2 * order))
    if times:
        g[nz] /= (2j * np.pi * f[nz]) ** times
    g.setflags(write=False)
    return g


def _baseline_geometry(n: int, dt: float, highpass_hz: float) -> tuple[int, int, float] | None:
    """``(pad, q, fb)`` of :func:`_baseline` for ``n`` samples, or None when it is zero."""
    fs = 1.0 / dt
    fb = 0.5 * highpass_hz
    if not 0.0 < fb < 0.5 * fs or n < 8:
        return None
    pad = int(min(n - 1, np.ceil(3.0 * fs / fb)))
    q = int(max(1, min(n // 4, round(fs / 32.0))))
    return pad, q, fb


def _baseline(x: np.ndarray, dt: float, highpass_hz: float) -> np.ndarray:
    """The slow baseline (drift, offset) below half the high-pass cut-off.

    A zero-phase order-4 Butterworth low-pass at ``fc/2`` whose odd padding is anchored
    on the mean of the first and last 1/32 s (not on one noisy sample; short enough to
    follow in-band content, so a record that does not start at rest keeps its value). Removing
    it before zero-padding means the record's ends carry no step of drift or offset,
    which the integration would turn into transients of ``step / (2π fc)²``. Its gain is
    below 2·10⁻⁵ at 2·fc, so in-band content is untouched.
    """
    n = x.shape[0]
    geo = _baseline_geometry(n, dt, highpass_hz)
    if geo is None:
        return np.zeros_like(x)
    pad, q, fb = geo
    m0 = x[:q].mean(axis=0, keepdims=True)
    m1 = x[-q:].mean(axis=0, keepdims=True)
    xe = np.concatenate([2.0 * m0 - x[pad:0:-1], x, 2.0 * m1 - x[-2:-pad - 2:-1]], axis=0)
    sos = _butter_sos(4, float(fb), "low", 1.0 / dt)
    # sosfiltfilt(sos, xe, axis=0, padtype=None), filtering the fresh xe in place
    shape = xe.shape
    xe = xe.reshape(xe.shape[0], -1)
    _sosfiltfilt_inplace(np.ascontiguousarray(sos), xe)
    return xe.reshape(shape)[pad:pad + n]


@numba.njit(cache=True)
def _extend_centred(x, mu, m0, m1, pad, xe):  # pragma: no cover - compiled
    # _baseline's odd extension of xc = x − mu, written in one pass over x (the numbers of
    # np.concatenate([2 m0 − xc[pad:0:-1], xc, 2 m1 − xc[-2:-pad-2:-1]]) without xc)
    n, m = x.shape
    if m == 3:      # unrolled: the compiler vectorises the rows
        m0_, m1_, m2_ = mu[0], mu[1], mu[2]
        for i in range(n):
            xe[pad + i, 0] = x[i, 0] - m0_
            xe[pad + i, 1] = x[i, 1] - m1_
            xe[pad + i, 2] = x[i, 2] - m2_
    else:
        for i in range(n):
            for j in range(m):
                xe[pad + i, j] = x[i, j] - mu[j]
    for k in range(pad):
        for j in range(m):
            xe[k, j] = 2.0 * m0[j] - (x[pad - k, j] - mu[j])
            xe[pad + n + k, j] = 2.0 * m1[j] - (x[n - 2 - k, j] - mu[j])


@numba.njit(cache=True)
def _centre_less_base(x, mu, xe, pad, out):  # pragma: no cover - compiled
    # out[j, i] = (x[i, j] − mu[j]) − baseline[i, j], the baseline being xe[pad + i, j]
    n, m = x.shape
    for i in range(n):
        for j in range(m):
            out[j, i] = (x[i, j] - mu[j]) - xe[pad + i, j]


class FDSpectrum:
    """One record's spectrum, from which :func:`fd_integrate`'s outputs are made on demand.

    The mean (and with ``baseline`` the slow baseline) is removed and the record transformed
    once; :meth:`output` then costs one inverse FFT per order asked for, so an output that
    is never asked for costs nothing.

    The record is transformed as the rows of one C-ordered (m, nfft) array, already
    zero-padded to ``nfft``, in one call along its last axis (``X`` holds one spectrum per
    row), and the outputs likewise: the same numbers as one transform per channel (pocketfft
    does each row alike; it only runs several rows side by side, some 30 % faster than a
    Python loop of one-row calls at these lengths, 128 000 for a 200 s record at 512 Hz),
    while pocketfft's path along axis 0 of the (n, m) array is 2–3 times slower, and
    scipy's own zero padding costs half a transform more. Since pocketfft runs rows two at
    a time, independent records of the same length are best transformed together
    (:meth:`batch`, :func:`fd_outputs`): a three-channel record's odd row then has a partner.
    """

    def __init__(self, x: np.ndarray, dt: float, *, highpass_hz: float, order: int = 4,
                 baseline: bool = False, mean: np.ndarray | None = None,
                 _transform: bool = True) -> None:
        x = np.asarray(x, dtype=np.float64)
        self.n, self.shape = x.shape[0], x.shape
        self.key = (float(dt), float(highpass_hz), int(order))
        self.nfft = _fft_length(self.n, dt, highpass_hz)
        # mean: mean0(x) if already at hand (the same numbers), else computed here
        self._x, self._baseline, self._mean = x, bool(baseline), mean
        self.m = int(np.prod(x.shape[1:], dtype=np.int64))
        self.X: np.ndarray | None = None
        if _transform:
            buf = np.empty((self.m, self.nfft))
            self._fill(buf)
            self.X = sfft.rfft(buf, axis=1)

    @classmethod
    def batch(cls, records: list[tuple[np.ndarray, dict]], dt: float) -> list[FDSpectrum]:
        """``[FDSpectrum(x, dt, **kw) for x, kw in records]``, the records of one FFT length
        transformed by one call (the same numbers)."""
        specs = [cls(x, dt, **kw, _transform=False) for x, kw in records]
        transform_all(specs)
        return specs

    def _fill(self, buf: np.ndarray) -> None:
        """The record, channel by channel, mean-free (less the baseline) and zero-padded,
        into the rows of ``buf`` (m, nfft); the record is then dropped."""
        x, n = self._x, self.n
        mu = mean0(x) if self._mean is None else self._mean
        x2 = np.ascontiguousarray(x).reshape(n, -1)
        mu1 = np.ascontiguousarray(np.reshape(mu, -1), dtype=np.float64)
        buf[:, n:] = 0.0
        geo = (_baseline_geometry(n, self.key[0], self.key[1]) if self._baseline else None)
        if geo is not None:
            # the numbers of _baseline(x − mu) and of (x − mu) less it, without the centred
            # copy: the odd extension written from x in one pass, filtered in place
            pad, q, fb = geo
            m0 = np.reshape((x[:q] - mu).mean(axis=0), -1)
            m1 = np.reshape((x[-q:] - mu).mean(axis=0), -1)
            xe = np.empty((n + 2 * pad, x2.shape[1]))
            _extend_centred(x2, mu1, np.ascontiguousarray(m0, dtype=np.float64),
                            np.ascontiguousarray(m1, dtype=np.float64), pad, xe)
            _sosfiltfilt_inplace(np.ascontiguousarray(_butter_sos(4, float(fb), "low",
                                                                  1.0 / self.key[0])), xe)
            if x2.shape[1] == 3:
                _centre_less_base3(x2, mu1, xe, pad, buf[0], buf[1], buf[2])
            else:
                _centre_less_base(x2, mu1, xe, pad, buf)
            del xe
        else:
            # (x − mean).T written into buf[:, :n] in one pass over x (a zero baseline
            # changes no number: (x − mu) − 0.0 is x − mu)
            if x2.shape[1] == 3:
                _centre_rows3(x2, mu1, buf[0], buf[1], buf[2])
            else:
                _centre_rows(x2, mu1, np.zeros((0, 0)), buf)
        self._x = None

    def output(self, times: int) -> np.ndarray:
        """``times`` = 0 (high-pass), 1 (integral) or 2 (double integral) of the record."""
        return self.outputs((times,))[0]

    def outputs(self, times: tuple[int, ...]) -> tuple[np.ndarray, ...]:
        """:meth:`output` for each entry of ``times``, from one inverse transform of all
        their rows (see :func:`fd_outputs`)."""
        return fd_outputs([(self, k) for k in times])


def transform_all(specs: list[FDSpectrum]) -> None:
    """Transform the spectra made with ``_transform=False``: those of one FFT length by one
    call over all their rows (pocketfft runs rows two at a time; the same numbers)."""
    todo = list({id(s): s for s in specs if s.X is None}.values())
    for nfft in {s.nfft for s in todo}:
        group = [s for s in todo if s.nfft == nfft]
        buf = np.empty((sum(s.m for s in group), nfft))
        row = 0
        for s in group:
            s._fill(buf[row:row + s.m])
            row += s.m
        X = sfft.rfft(buf, axis=1)
        del buf
        row = 0
        for s in group:
            s.X = X[row:row + s.m]
            row += s.m


def fd_outputs(items: list[tuple[FDSpectrum, int]]) -> tuple[np.ndarray, ...]:
    """``spec.output(times)`` for each ``(spec, times)`` of ``items``, from one inverse
    transform of all their rows when they share an FFT length: pocketfft runs rows two at a
    time, so a three-channel record's odd row is paired with the next output's (two
    three-channel outputs cost about 0.8 of two calls); each row is transformed alike, so
    the same numbers."""
    transform_all([s for s, _ in items])
    if len({s.nfft for s, _ in items}) > 1:
        return tuple(o for s, k in items for o in fd_outputs([(s, k)]))
    nfft = items[0][0].nfft
    rows = [s.X.shape[0] for s, _ in items]
    # the products are a temporary: the inverse may overwrite it
    prod = np.empty((sum(rows), items[0][0].X.shape[1]), dtype=complex)
    r = 0
    for (s, k), m in zip(items, rows, strict=True):
        np.multiply(s.X, _gain(nfft, *s.key, int(k)), out=prod[r:r + m])
        r += m
    y = sfft.irfft(prod, n=nfft, axis=1, overwrite_x=True)
    del prod
    outs = []
    r = 0
    for (s, _), m in zip(items, rows, strict=True):
        out = np.empty((s.n, m))
        if m == 3:
            _transpose_head3(y[r], y[r + 1], y[r + 2], out)
        else:
            _transpose_head(y[r:r + m], out)
        outs.append(out.reshape(s.shape))
        r += m
    return tuple(outs)


@numba.njit(cache=True)
def _transpose_head(y, out):  # pragma: no cover - compiled
    # out[i, j] = y[j, i] for the first n = out.shape[0] samples of each row of y (m, nfft)
    n, m = out.shape
    for i in range(n):
        for j in range(m):
            out[i, j] = y[j, i]


# the three-channel records (vectors: angles, rates) with each row of the (3, nfft) side
# its own contiguous 1-D array: the compiler then sees unit strides and vectorises the
# interleaving, about three times faster than the general loops; the same numbers
@numba.njit(cache=True)
def _transpose_head3(y0, y1, y2, out):  # pragma: no cover - compiled
    for i in range(out.shape[0]):
        out[i, 0] = y0[i]
        out[i, 1] = y1[i]
        out[i, 2] = y2[i]


@numba.njit(cache=True)
def _centre_rows3(x, mu, o0, o1, o2):  # pragma: no cover - compiled
    m0, m1, m2 = mu[0], mu[1], mu[2]
    for i in range(x.shape[0]):
        o0[i] = x[i, 0] - m0
        o1[i] = x[i, 1] - m1
        o2[i] = x[i, 2] - m2


@numba.njit(cache=True)
def _centre_less_base3(x, mu, xe, pad, o0, o1, o2):  # pragma: no cover - compiled
    m0, m1, m2 = mu[0], mu[1], mu[2]
    for i in range(x.shape[0]):
        o0[i] = (x[i, 0] - m0) - xe[pad + i, 0]
        o1[i] = (x[i, 1] - m1) - xe[pad + i, 1]
        o2[i] = (x[i, 2] - m2) - xe[pad + i, 2]


@numba.njit(cache=True)
def _centre_rows(x, mu, base, out):  # pragma: no cover - compiled
    # out[j, i] = x[i, j] − mu[j] (mu given) or x[i, j] − base[i, j], reading x row by row
    n, m = x.shape
    by_base = base.shape[0] > 0
    for i in range(n):
        for j in range(m):
            out[j, i] = x[i, j] - base[i, j] if by_base else x[i, j] - mu[j]


def fd_filter(x: np.ndarray, dt: float, *, times: tuple[int, ...], highpass_hz: float,
              order: int = 4, baseline: bool = False) -> tuple[np.ndarray, ...]:
    """Several outputs of :func:`fd_integrate` (one per entry of ``times``) from one FFT."""
    spec = FDSpectrum(x, dt, highpass_hz=highpass_hz, order=order, baseline=baseline)
    return spec.outputs(tuple(times))


def fd_integrate(x: np.ndarray, dt: float, *, times: int = 1, highpass_hz: float,
                 order: int = 4, baseline: bool = False) -> np.ndarray:
    """Integrate ``times`` times in the frequency domain with a zero-phase high-pass.

    ``X(f) · H(f) / (i 2π f)^times`` with the zero-phase Butterworth gain
    ``H = 1 / (1 + (fc/f)^(2N))`` (that of ``sosfiltfilt`` with an order-N filter). The
    mean is removed and the record zero-padded by eight cut-off periods (no
    wrap-around). Exact for content well above ``fc`` (no trapezoid gain error: the
    trapezoid rule loses 2 % per integration at fs/13). The record's ends are where the
    unknown integration constants show: expect transients of about ``1/fc`` seconds there
    when the record does not start and end near rest.

    Parameters
    ----------
    x : (n_samples, ...) array
    dt : float
        Sample interval [s].
    times : int
        0 (high-pass only), 1 (velocity from acceleration) or 2 (displacement).
    highpass_hz : float
        High-pass cut-off ``fc`` [Hz].
    order : int
        Butterworth order N.
    baseline : bool
        First subtract the slow baseline of :func:`_baseline` (for measured signals with
        drift and offsets; not needed for signals that are already high-passed).
    """
    return fd_filter(x, dt, times=(times,), highpass_hz=highpass_hz, order=order,
                     baseline=baseline)[0]


def fd_highpass(x: np.ndarray, dt: float, *, highpass_hz: float, order: int = 4,
                baseline: bool = False) -> np.ndarray:
    """The zero-phase high-pass of :func:`fd_integrate` without integration."""
    return fd_integrate(x, dt, times=0, highpass_hz=highpass_hz, order=order,
                        baseline=baseline)


def derivative(x: np.ndarray, dt: float) -> np.ndarray:
    """Time derivative: interior by the 4th-order central difference [units/s].

    (A spectral derivative of a non-periodic record rings at the ends; the five-point
    stencil is accurate to 0.1 % up to fs/8 and needs no padding.)
    """
    x = np.asarray(x, dtype=np.float64)
    d = np.empty_like(x)
    d[2:-2] = (x[:-4] - 8.0 * x[1:-3] + 8.0 * x[3:-1] - x[4:]) / (12.0 * dt)
    d[:2] = np.gradient(x[:3], dt, axis=0)[:2]
    d[-2:] = np.gradient(x[-3:], dt, axis=0)[-2:]
    return d


def second_derivative(x: np.ndarray, dt: float) -> np.ndarray:
    """Second time derivative by the 4th-order five-point stencil [units/s²]."""
    x = np.asarray(x, dtype=np.float64)
    if x.shape[0] < 5:
        raise InputError(f"second_derivative needs at least 5 samples, got {x.shape[0]}")
    d = np.empty(x.shape)
    _second_derivative(np.ascontiguousarray(x).reshape(x.shape[0], -1), float(dt),
                       d.reshape(x.shape[0], -1))
    return d


@numba.njit(cache=True)
def _second_derivative(x, dt, d):  # pragma: no cover - compiled
    n, m = x.shape
    c = 1.0 / (12.0 * dt * dt)
    e = 1.0 / (dt * dt)
    for k in range(2, n - 2):          # row after row: one pass over the C-ordered arrays
        for j in range(m):
            d[k, j] = (-x[k - 2, j] + 16.0 * x[k - 1, j] - 30.0 * x[k, j] + 16.0 * x[k + 1, j]
                       - x[k + 2, j]) * c
    for j in range(m):
        d[1, j] = (x[0, j] - 2.0 * x[1, j] + x[2, j]) * e
        d[n - 2, j] = (x[n - 3, j] - 2.0 * x[n - 2, j] + x[n - 1, j]) * e
        d[0, j] = d[1, j]
        d[n - 1, j] = d[n - 2, j]
