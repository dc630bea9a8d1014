"""Measurement faults in proving-ground channels: find them, and repair the short ones.

Real test data has spikes (one bad sample from a connector or a telemetry bit error),
drop-outs (the logger writes zeros or holds the last value), clipping (the amplifier or
the ADC saturates), offset jumps and drift (a sensor or bridge shifts its zero) and
non-finite samples. Fatigue damage is peak-dominated, so a single spike can decide a
design ranking: :func:`check_channel` finds each fault, :func:`repair_channels` replaces
spikes and drop-outs up to ``max_repair_s`` (20 ms) by interpolation and leaves longer
faults alone (flagged, not invented). Conventions and thresholds: ``docs/quality.md``.

Every detector works on one channel and returns :class:`QualityFlag` rows with the
channel, the start and end time [s], the kind and a size in the channel's units.
"""

from __future__ import annotations

import functools
import hashlib
import json
import math
from collections.abc import Iterable, Mapping
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any, Literal

import numba
import numpy as np

from vmast.errors import InputError
from vmast.io.channel import Channel, ChannelSet

__all__ = ["QualityFlag", "QualitySettings", "QualityReport", "Repair", "check_channel",
           "check_channels", "repair_channels", "FAULT_KINDS", "QA_MODES"]

FAULT_KINDS = ("spike", "dropout", "clipping", "offset_jump", "drift", "non_finite")
#: what the drive-file parameter ``qa`` may say
QA_MODES = ("warn", "refuse", "repair")
#: the kinds :func:`repair_channels` interpolates (when no longer than ``max_repair_s``)
REPAIRABLE = ("spike", "dropout", "non_finite")

Kind = Literal["spike", "dropout", "clipping", "offset_jump", "drift", "non_finite"]


@dataclass(frozen=True)
class QualitySettings:
    """Detector thresholds (``docs/quality.md`` explains each).

    Attributes
    ----------
    spike_threshold : float
        A sample is a spike when its distance from the 5-sample running median exceeds
        this many robust standard deviations of that residual **and**
        ``spike_min_sigma`` standard deviations of the channel [-].
    spike_min_sigma : float
        See above [-] (keeps a noise-free channel from flagging rounding).
    spike_max_samples : int
        Longer runs of outlying samples are not spikes (they are events) [samples].
    dropout_min_s : float
        A run of one repeated value (exact zeros or a held value) at least this long is a
        drop-out [s] (at least 3 samples).
    quantized_dropout_min_s : float
        The same for a quantised channel (integer-coded data repeats values naturally) [s].
    clip_min_samples : int
        Quantised data: samples at the channel's extreme value, in runs of at least 2,
        that mark clipping (continuous data: any 2 samples exactly at the extreme).
    offset_window_s : float
        Window of the running medians compared before and after each sample [s].
    offset_threshold : float
        An offset jump changes the windowed median by more than this many robust standard
        deviations of that change **and** ``offset_min_sigma`` channel standard deviations.
    offset_min_sigma : float
        See above [-].
    drift_min_sigma : float
        Drift: the straight line through 10 segment medians changes by more than this
        many channel standard deviations over the record [-] ...
    drift_threshold : float
        ... and by more than this many times the scatter of the segment medians about it.
    max_repair_s : float
        ``repair`` interpolates spikes, drop-outs and non-finite runs up to this long [s].
    """

    spike_threshold: float = 9.0
    spike_min_sigma: float = 2.5
    spike_max_samples: int = 3
    dropout_min_s: float = 0.004
    quantized_dropout_min_s: float = 0.05
    clip_min_samples: int = 3
    offset_window_s: float = 2.0
    offset_threshold: float = 7.0
    offset_min_sigma: float = 0.3
    drift_min_sigma: float = 0.5
    drift_threshold: float = 6.0
    max_repair_s: float = 0.020

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)


@dataclass(frozen=True)
class QualityFlag:
    """One fault on one channel.

    Attributes
    ----------
    channel : str
        Channel id.
    kind : str
        One of :data:`FAULT_KINDS`.
    start_s, end_s : float
        Time of the first and last affected sample [s].
    size : float
        Spike: peak deviation from the local median; drop-out, clipping: the held value;
        offset jump: the change of level; drift: the change over the record; non-finite:
        the number of samples — in ``units`` (samples for non-finite).
    units : str
    samples : int
        Affected samples.
    detail : str
        One line for people ("spike of 12.3 σ", "drop-out: 51 samples (100 ms) at 0").
    repaired : bool
        True when :func:`repair_channels` replaced these samples.
    """

    channel: str
    kind: str
    start_s: float
    end_s: float
    size: float
    units: str
    samples: int
    detail: str
    repaired: bool = False
    start_index: int = field(default=0, repr=False)

    def to_dict(self) -> dict[str, Any]:
        d = asdict(self)
        d["size"] = _finite(d["size"])
        return d

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> QualityFlag:
        """The flag of :meth:`to_dict` (a size it wrote as None, not finite, is NaN again)."""
        return cls(**{**d, "size": math.nan if d.get("size") is None else d["size"]})

    @property
    def duration_s(self) -> float:
        return self.end_s - self.start_s


@dataclass(frozen=True)
class Repair:
    """What :func:`repair_channels` changed: ``samples`` samples of ``channel`` from
    ``start_s`` to ``end_s`` [s], replaced by cubic interpolation, because of ``kind``."""

    channel: str
    kind: str
    start_s: float
    end_s: float
    samples: int

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)


@dataclass(frozen=True)
class QualityReport:
    """Flags of several channels, and the repairs made (``repair`` mode only)."""

    flags: tuple[QualityFlag, ...]
    channels: tuple[str, ...]
    duration_s: float
    settings: QualitySettings
    repairs: tuple[Repair, ...] = ()

    def to_dict(self) -> dict[str, Any]:
        counts: dict[str, int] = {}
        for f in self.flags:
            counts[f.kind] = counts.get(f.kind, 0) + 1
        return {"flags": [f.to_dict() for f in self.flags], "counts": counts,
                "channels": list(self.channels), "duration_s": self.duration_s,
                "repairs": [r.to_dict() for r in self.repairs],
                "settings": self.settings.to_dict()}

    def unrepaired(self) -> QualityReport:
        """The same report without the flags that were repaired."""
        return QualityReport(flags=tuple(f for f in self.flags if not f.repaired),
                             channels=self.channels, duration_s=self.duration_s,
                             settings=self.settings, repairs=self.repairs)

    def summary(self, *, limit: int = 5) -> str:
        """``"3 flags: spike on 2 at 10.41 s (12 σ); …"`` (at most ``limit`` listed)."""
        if not self.flags:
            return "no faults found"
        parts = [f"{f.kind.replace('_', ' ')} on {f.channel} at {f.start_s:.3f} s "
                 f"({f.detail})" for f in self.flags[:limit]]
        more = len(self.flags) - limit
        n = len(self.flags)
        return (f"{n} flag{'s' if n != 1 else ''}: " + "; ".join(parts)
                + (f"; and {more} more" if more > 0 else ""))


def _finite(x: float) -> float | None:
    return float(x) if math.isfinite(x) else None


def _runs(mask: np.ndarray) -> list[tuple[int, int]]:
    """(start, stop) index pairs of the True runs of ``mask`` (stop exclusive)."""
    if not mask.any():
        return []
    m = np.concatenate([[False], mask, [False]]).astype(np.int8)
    d = np.diff(m)
    starts = np.flatnonzero(d == 1)
    stops = np.flatnonzero(d == -1)
    return list(zip(starts.tolist(), stops.tolist(), strict=True))


#: elements per block where a whole-channel temporary would otherwise be made
_BLOCK = 1 << 18


def _any_nan(a: np.ndarray) -> bool:
    flat = a.reshape(-1) if a.flags.c_contiguous else a
    if flat.ndim != 1:
        return bool(np.isnan(a).any())
    return any(np.isnan(flat[i:i + _BLOCK]).any() for i in range(0, flat.size, _BLOCK))


def _sorted_median(s: np.ndarray) -> np.ndarray:
    """``np.median(·, axis=-1)`` of rows already sorted along the last axis (no NaN): the
    middle value, or the mean ``(a + b) / 2`` of the two middle values, as numpy takes it."""
    k = s.shape[-1]
    h = k // 2
    if k % 2:
        return s[..., h].copy()
    return (s[..., h - 1] + s[..., h]) / 2.0


def _median_rows(a: np.ndarray) -> np.ndarray:
    """``np.median(a, axis=-1)`` (no NaN in ``a``), the same numbers, from a sort.

    numpy's median partitions a copy with two k-th values, which for float64 takes the
    generic introselect; its sort has the vectorised (AVX-512 / AVX2) path and is two to
    seven times faster at the row lengths of these detectors (4 … 10⁵ samples)."""
    if a.shape[-1] == 0:
        return np.median(a, axis=-1)
    return _sorted_median(np.sort(a, axis=-1))


def _nanmedian_rows(a: np.ndarray) -> np.ndarray:
    """``np.nanmedian(a, axis=1)``; without NaN the same numbers from :func:`_median_rows`
    (numpy's nanmedian loops over the rows in Python). Rows are taken a block at a time, so
    the copy a median makes is one block, not the whole array (row medians are independent)."""
    fn = (lambda b: np.nanmedian(b, axis=1)) if _any_nan(a) else _median_rows
    rows = max(1, _BLOCK // max(1, a.shape[1]))
    if a.shape[0] <= rows:
        return fn(a)
    return np.concatenate([fn(a[i:i + rows]) for i in range(0, a.shape[0], rows)])


def _robust_std(x: np.ndarray) -> float:
    """1.4826 × median absolute deviation: the standard deviation of a Gaussian core."""
    if x.size == 0:
        return 0.0
    return _robust_std_inplace(np.array(x, dtype=np.float64, copy=True))


def _robust_std_inplace(x: np.ndarray) -> float:
    """:func:`_robust_std` overwriting ``x`` (sorting it; ``x`` holds no NaN).

    One sort: the median is its middle, and the deviations ``|x − median|`` of the sorted
    values fall towards the median and rise after it, so their median is found by merging
    those two sorted runs up to the middle (a compiled walk over half the samples), not by
    a second selection. The same numbers as ``np.median(np.abs(x − np.median(x)))``."""
    if x.size == 0:
        return 0.0
    x = x.reshape(-1)
    x.sort()
    med = float(_sorted_median(x))
    return float(1.4826 * _mad_sorted(x, med))


@numba.njit(cache=True)
def _mad_sorted(s, med):  # pragma: no cover - compiled
    # median of |s - med| for ascending s: below index p the deviations rise walking left,
    # from p on they rise walking right; merge the two walks to the middle of n
    n = s.size
    lo, hi = 0, n                  # p = np.searchsorted(s, med): the first s[p] >= med
    while lo < hi:
        mid = (lo + hi) // 2
        if s[mid] < med:
            lo = mid + 1
        else:
            hi = mid
    p = lo
    i = p - 1
    j = p
    h = n // 2
    prev = 0.0
    cur = 0.0
    for _ in range(h + 1):
        if j >= n or (i >= 0 and abs(s[i] - med) <= abs(s[j] - med)):
            v = abs(s[i] - med)
            i -= 1
        else:
            v = abs(s[j] - med)
            j += 1
        prev = cur
        cur = v
    if n % 2:
        return cur
    return (prev + cur) / 2.0


def _quantum_sorted(u: np.ndarray, n: int) -> float:
    """:func:`_quantum` of data already sorted (``u``, ``n`` values): the distinct values
    are those where the sorted data changes, their steps the non-zero steps of it."""
    count, step = _distinct_steps(np.ascontiguousarray(u, dtype=np.float64))
    if count < 2 or count > 0.5 * n:
        return 0.0
    return step


@numba.njit(cache=True)
def _distinct_steps(u):  # pragma: no cover - compiled
    # the number of distinct values of the sorted u and its smallest non-zero step, in one
    # pass (no difference array)
    count = 1 if u.size else 0
    step = np.inf
    for i in range(u.size - 1):
        d = u[i + 1] - u[i]
        if d != 0:
            count += 1
            if d < step:
                step = d
    return count, step


@numba.njit(cache=True)
def _at_extreme(s, level, tol, from_end):  # pragma: no cover - compiled
    # how many of the sorted s lie within tol of level (their largest or smallest value):
    # |s − level| only grows away from that end, so they are a run there
    n = s.size
    c = 0
    while c < n and abs(s[n - 1 - c if from_end else c] - level) <= tol:
        c += 1
    return c


def _quantum(x: np.ndarray) -> float:
    """The quantisation step of integer-coded data, or 0 for continuous data."""
    return _quantum_sorted(np.sort(x), x.size)


def _flag(ch: Channel, kind: str, i0: int, i1: int, size: float, detail: str) -> QualityFlag:
    return QualityFlag(channel=ch.name, kind=kind, start_s=ch.t0 + i0 * ch.dt,
                       end_s=ch.t0 + (i1 - 1) * ch.dt, size=float(size), units=ch.units,
                       samples=int(i1 - i0), detail=detail, start_index=int(i0))


def _ms(n: int, dt: float) -> str:
    return f"{n * dt * 1e3:.0f} ms"


# --------------------------------------------------------------------------- detectors

def _non_finite(ch: Channel, x: np.ndarray, finite: np.ndarray | None = None
                ) -> list[QualityFlag]:
    bad = ~(np.isfinite(x) if finite is None else finite)
    return [_flag(ch, "non_finite", a, b, float(b - a),
                  f"{b - a} non-finite sample{'s' if b - a > 1 else ''} ({_ms(b - a, ch.dt)})")
            for a, b in _runs(bad)]


def _repeated_runs(x: np.ndarray) -> list[tuple[int, int]]:
    """Runs (start, stop) of at least 2 samples holding exactly one value."""
    same = np.zeros(x.size, dtype=bool)
    eq = x[1:] == x[:-1]
    same[1:] |= eq
    same[:-1] |= eq
    out = []
    for a, b in _runs(same):
        # split a run where the value changes (two held values back to back)
        k = a
        for j in range(a + 1, b):
            if x[j] != x[j - 1]:
                if j - k >= 2:
                    out.append((k, j))
                k = j
        if b - k >= 2:
            out.append((k, b))
    return out


def _dropouts_and_clipping(ch: Channel, x: np.ndarray, sigma: float, s: QualitySettings,
                           *, all_finite: bool = False,
                           repeated: list[tuple[int, int]] | None = None
                           ) -> tuple[list[QualityFlag], np.ndarray]:
    """``all_finite``: the caller knows ``x`` has no NaN or inf; ``repeated``: its
    :func:`_repeated_runs`, if already at hand."""
    flags: list[QualityFlag] = []
    covered = np.zeros(x.size, dtype=bool)
    if all_finite:
        xf = x.copy()   # sorted in place below
    else:
        finite = np.isfinite(x)
        if not finite.any():
            return flags, covered
        xf = x[finite]  # a copy: sorted in place below
    hi, lo = float(xf.max()), float(xf.min())
    span = hi - lo
    if span <= 0.0:
        flags.append(_flag(ch, "dropout", 0, x.size, hi,
                           f"the whole channel holds one value ({hi:g} {ch.units})"))
        covered[:] = True
        return flags, covered
    xf.sort()
    q = _quantum_sorted(xf, xf.size)
    tol = max(0.5 * q, 1e-9 * span)
    # how many samples are at either extreme, from the sorted values: fewer than two can
    # make no clipping flag, and then the mask over the channel is not needed
    at_level = {"upper": _at_extreme(xf, hi, tol, True),
                "lower": _at_extreme(xf, lo, tol, False)}
    del xf
    # clipping: samples at the channel's extreme value, in runs of >= 2
    for side, level in (("upper", hi), ("lower", lo)):
        if level == 0.0:
            continue   # exact zeros at an extreme: a drop-out (below), not saturation
        if at_level[side] < 2:
            continue   # no run of >= 2 samples there, and fewer than 2 samples in all
        at = np.empty(x.size, dtype=bool)
        for i in range(0, x.size, _BLOCK):
            at[i:i + _BLOCK] = np.abs(x[i:i + _BLOCK] - level) <= tol
        if q == 0.0:
            # continuous data never repeats its extreme value exactly: two samples do it
            runs = _runs(at)
            hit = at.sum() >= 2
        else:
            runs = [(a, b) for a, b in _runs(at) if b - a >= 2]
            hit = sum(b - a for a, b in runs) >= s.clip_min_samples
        if hit:
            for a, b in runs:
                flags.append(_flag(ch, "clipping", a, b, level,
                                   f"{side} clipping at {level:.4g} {ch.units}: {b - a} samples "
                                   f"({_ms(b - a, ch.dt)})"))
                covered[a:b] = True
    min_s = s.quantized_dropout_min_s if q > 0 and sigma < 1000 * q else s.dropout_min_s
    min_n = max(3, int(math.ceil(min_s / ch.dt - 1e-9)))
    for a, b in (_repeated_runs(x) if repeated is None else repeated):
        if b - a < min_n or covered[a:b].any():
            continue
        v = float(x[a])
        what = "zeros" if v == 0.0 else f"held value {v:.4g} {ch.units}"
        flags.append(_flag(ch, "dropout", a, b, v,
                           f"drop-out: {b - a} samples ({_ms(b - a, ch.dt)}) of {what}"))
        covered[a:b] = True
    return flags, covered


def _residual(x: np.ndarray, i: int, j: int) -> np.ndarray:
    """``(x - median_filter(x, size=5, mode="nearest"))[i:j]`` from ``x[i-2:j+2]`` alone
    (the same five samples give the same median; the ends of ``x`` are extended alike).

    A compiled five-sample selection network: the median is one of the five samples, so
    the numbers are those of ``scipy.ndimage.median_filter``, at a fraction of its cost."""
    i, j = max(0, int(i)), min(x.size, int(j))
    out = np.empty(max(0, j - i))
    if out.size:
        _median5_residual(np.ascontiguousarray(x, dtype=np.float64), i, j, out)
    return out


@numba.njit(cache=True)
def _median5_residual(x, i, j, out):  # pragma: no cover - compiled
    n = x.size
    for k in range(i, j):
        a = x[max(k - 2, 0)]
        b = x[max(k - 1, 0)]
        c = x[k]
        d = x[min(k + 1, n - 1)]
        e = x[min(k + 2, n - 1)]
        # without the smallest and the largest of the four neighbours a, b, d, e, the
        # median of the five is the median of the centre c and the two values left
        # (min/max only: no branches to mispredict)
        f = max(min(a, b), min(d, e))
        g = min(max(a, b), max(d, e))
        out[k - i] = c - max(min(c, f), min(max(c, f), g))


def _spikes(ch: Channel, x: np.ndarray, sigma: float, skip: np.ndarray, s: QualitySettings
            ) -> list[QualityFlag]:
    if x.size < 7 or sigma <= 0:
        return []
    # the residual r = x - (5-sample running median) a block at a time: only the samples
    # that set the robust scale are held at once, not the residual beside them
    n = x.size
    keep = ~skip
    # the first block's residual is kept for the second pass (a record of one block, as
    # most are, has its residual computed once)
    first = _residual(x, 0, min(n, _BLOCK))

    def block(i: int) -> np.ndarray:
        return first if i == 0 else _residual(x, i, min(n, i + _BLOCK))

    n_keep = int(keep.sum())
    if n_keep == n and n <= _BLOCK:
        sel = first.copy()     # every sample kept: a plain copy, no boolean selection
    else:
        sel = np.empty(n_keep)
        o = 0
        for i in range(0, n, _BLOCK):
            ri = block(i)[keep[i:i + _BLOCK]]
            sel[o:o + ri.size] = ri
            o += ri.size
    scale = _robust_std_inplace(sel)
    del sel
    thr = max(s.spike_threshold * scale, s.spike_min_sigma * sigma)
    out = np.empty(n, dtype=bool)
    for i in range(0, n, _BLOCK):
        out[i:i + _BLOCK] = np.abs(block(i)) > thr
    out &= keep
    flags = []
    for a, b in _runs(out):
        if b - a > s.spike_max_samples:
            continue
        r = _residual(x, a, b)
        k = int(np.argmax(np.abs(r)))
        dev = float(r[k])
        flags.append(_flag(ch, "spike", a, b, dev,
                           f"spike of {abs(dev) / sigma:.1f} σ ({dev:+.4g} {ch.units})"))
    return flags


def _offsets(ch: Channel, x: np.ndarray, sigma: float, skip: np.ndarray, s: QualitySettings
             ) -> list[QualityFlag]:
    w = max(8, int(round(s.offset_window_s / ch.dt)))
    n = x.size
    if n < 4 * w or sigma <= 0:
        return []
    y = np.where(skip, np.nan, x) if skip.any() else x
    # medians of non-overlapping blocks of w/4 samples, then windows of 4 blocks either side
    b = max(2, w // 4)
    nb = n // b
    blocks = y[:nb * b].reshape(nb, b)
    with np.errstate(all="ignore"):
        import warnings
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)
            bm = _nanmedian_rows(blocks)
    k = 4
    if nb < 2 * k + 1:
        return []
    # level before/after each block boundary j: median of the k block medians either side
    from numpy.lib.stride_tricks import sliding_window_view
    win = sliding_window_view(bm, k)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        lev = _nanmedian_rows(win)  # lev[i] = level of blocks i..i+k-1
    before = lev[:-k]
    after = lev[k:]
    d = after - before   # change at boundary j = i + k (block index)
    ok = np.isfinite(d)
    if ok.sum() < 8:
        return []
    scale = _robust_std(d[ok])
    thr = max(s.offset_threshold * scale, s.offset_min_sigma * sigma)
    hit = np.zeros(d.size, dtype=bool)
    hit[ok] = np.abs(d[ok]) > thr
    flags = []
    for a, c in _runs(hit):
        j = a + int(np.argmax(np.abs(np.where(ok[a:c], d[a:c], 0.0))))
        step = float(d[j])
        i_step = _refine_step(x, (j + k) * b, b)
        i0 = max(0, i_step - 1)
        i1 = min(n, i_step + 1)
        flags.append(_flag(ch, "offset_jump", i0, i1, step,
                           f"offset jump of {step:+.4g} {ch.units} ({abs(step) / sigma:.2f} σ)"))
    return flags


def _refine_step(x: np.ndarray, guess: int, b: int) -> int:
    """The sample within ``b`` of ``guess`` that best splits two means over ``2b`` samples."""
    n = x.size
    L = 2 * b
    lo, hi = max(L, guess - b), min(n - L, guess + b)
    if hi <= lo:
        return guess
    # the running sum c[j] = sum(x[:j]) (sequential, as np.cumsum) for j in lo-L..hi+L only,
    # a block at a time carrying the total, so no whole-channel array is made
    j0, j1 = lo - L, hi + L + 1
    c = np.empty(j1 - j0)
    total = 0.0
    for a in range(0, j1 - 1, _BLOCK):
        b_ = min(a + _BLOCK, j1 - 1)
        cs = np.cumsum(np.concatenate([[total], x[a:b_]]))  # cs[m] = c[a + m]
        lo_m, hi_m = max(j0 - a, 0), min(j1 - a, cs.size)
        if hi_m > lo_m:
            c[a + lo_m - j0:a + hi_m - j0] = cs[lo_m:hi_m]
        total = cs[-1]
    k = np.arange(lo, hi + 1) - j0
    d = (c[k + L] - c[k]) / L - (c[k] - c[k - L]) / L
    return int(lo + np.argmax(np.abs(d)))


def _drift(ch: Channel, x: np.ndarray, sigma: float, skip: np.ndarray, s: QualitySettings,
           jumps: list[QualityFlag]) -> list[QualityFlag]:
    n = x.size
    nseg = 10
    if n < 50 * nseg or sigma <= 0 or jumps:
        return []
    y = np.where(skip, np.nan, x) if skip.any() else x
    seg = y[:n // nseg * nseg].reshape(nseg, -1)
    import warnings
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        m = _nanmedian_rows(seg)
    ok = np.isfinite(m)
    if ok.sum() < 5:
        return []
    t = (np.arange(nseg) + 0.5)[ok]
    coef = np.polyfit(t, m[ok], 1)
    change = float(coef[0] * nseg)
    resid = m[ok] - np.polyval(coef, t)
    scatter = float(np.std(resid, ddof=2)) if ok.sum() > 2 else 0.0
    if abs(change) > s.drift_min_sigma * sigma and abs(change) > s.drift_threshold * scatter:
        return [_flag(ch, "drift", 0, n, change,
                      f"drift of {change:+.4g} {ch.units} over the record "
                      f"({abs(change) / sigma:.2f} σ)")]
    return []


def check_channel(channel: Channel, *, settings: QualitySettings | None = None
                  ) -> list[QualityFlag]:
    """Find spikes, drop-outs, clipping, offset jumps, drift and non-finite samples.

    Parameters
    ----------
    channel : Channel
        Any units; ``dt`` [s] sets the time scales.
    settings : QualitySettings, optional

    Returns
    -------
    list of QualityFlag
        In time order.

    Examples
    --------
    >>> import numpy as np
    >>> from vmast.io import Channel
    >>> rng = np.random.default_rng(0)
    >>> x = rng.standard_normal(5120); x[1000] += 12.0
    >>> [f.kind for f in check_channel(Channel("1", "g", 1 / 512, x))]
    ['spike']
    """
    s = settings or QualitySettings()
    x = np.asarray(channel.data, dtype=np.float64)
    if x.size == 0:
        return []
    finite = np.isfinite(x)
    all_finite = bool(finite.all())
    flags = [] if all_finite else _non_finite(channel, x, finite)
    # without non-finite samples, x serves as itself (no copies of the channel)
    xf = x if all_finite else np.where(finite, x, 0.0)
    if not all_finite and finite.any():
        idx = np.arange(x.size)
        xf[~finite] = np.interp(idx[~finite], idx[finite], x[finite])
    sigma = (float(np.std(x if all_finite else x[finite])) if finite.sum() > 1 else 0.0)
    # held values (drop-outs, clipping plateaus) and their borders are not spikes
    held = np.zeros(x.size, dtype=bool)
    repeated = _repeated_runs(x)
    for a, b in repeated:
        if b - a >= 3:
            held[max(0, a - 2):b + 2] = True
    spikes = _spikes(channel, xf, sigma, held if all_finite else held | ~finite, s)
    flags += spikes
    # the level of clipping is the extreme of the channel without its spikes
    xc = x.copy() if spikes else x
    for f in spikes:
        xc[f.start_index:f.start_index + f.samples] = np.nan
    # without spikes xc is x itself: its finiteness and repeated runs are known
    runs, covered = (_dropouts_and_clipping(channel, xc, sigma, s, all_finite=all_finite,
                                            repeated=repeated)
                     if xc is x else _dropouts_and_clipping(channel, xc, sigma, s))
    del xc
    flags += runs
    skip = covered if all_finite else covered | ~finite
    for f in spikes:
        skip[f.start_index:f.start_index + f.samples] = True
    # the detectors below do not write into their input: copy only to fill faults
    fill = bool(skip.any()) and not bool(skip.all())
    xs = xf.copy() if fill else xf
    if fill:
        # fill the known faults so that the running medians do not see them
        idx = np.arange(x.size)
        xs[skip] = np.interp(idx[skip], idx[~skip], xf[~skip])
    jumps = _offsets(channel, xs, sigma, skip, s)
    flags += jumps
    flags += _drift(channel, xs, sigma, skip, s, jumps)
    flags.sort(key=lambda f: (f.start_s, f.kind))
    return flags


def _channels(channels: ChannelSet | Iterable[Channel]) -> list[Channel]:
    chans = list(channels.channels) if isinstance(channels, ChannelSet) else list(channels)
    if not chans:
        raise InputError("quality check: no channels given")
    return chans


def check_channels(channels: ChannelSet | Iterable[Channel], *,
                   settings: QualitySettings | None = None) -> QualityReport:
    """:func:`check_channel` on every channel; one :class:`QualityReport`."""
    s = settings or QualitySettings()
    chans = _channels(channels)
    return _report(chans, [f for ch in chans for f in check_channel(ch, settings=s)], s)


def _report(chans: list[Channel], flags: list[QualityFlag],
            settings: QualitySettings) -> QualityReport:
    flags.sort(key=lambda f: (f.start_s, f.channel, f.kind))
    return QualityReport(flags=tuple(flags), channels=tuple(c.name for c in chans),
                         duration_s=max(c.duration for c in chans), settings=settings)


@functools.cache
def check_key() -> str:
    """What :func:`check_channels` with the default settings computes, as a key: a digest of
    the detectors' source (this module) and of the default settings. Flags stored with this
    key beside the samples they were found on (the service does at upload) can stand in for
    a new check of those very samples (:func:`report_from_flags`); any change of the
    detectors or their defaults changes the key, and such flags are found again."""
    try:
        h = hashlib.sha256(Path(__file__).read_bytes())
    except OSError:       # no source beside the bytecode: the package version stands in
        import vmast

        h = hashlib.sha256(vmast.__version__.encode())
    h.update(json.dumps(QualitySettings().to_dict(), sort_keys=True).encode())
    return h.hexdigest()[:32]


def report_from_flags(channels: ChannelSet | Iterable[Channel],
                      flags: Mapping[str, Iterable[dict[str, Any]]]) -> QualityReport:
    """The :class:`QualityReport` that :func:`check_channels` (default settings) gives for
    ``channels``, from the flags it found on them before (``flags``: channel name → the
    flags' ``to_dict()``, e.g. stored at upload under :func:`check_key`)."""
    chans = _channels(channels)
    return _report(chans, [QualityFlag.from_dict(d) for ch in chans for d in flags[ch.name]],
                   QualitySettings())


def _interpolate(x: np.ndarray, good: np.ndarray, a: int, b: int, *, support: int
                 ) -> np.ndarray | None:
    """A cubic through ``support`` good samples either side of x[a:b] (linear with fewer
    than two on a side); None when there are none."""
    from scipy.interpolate import CubicSpline

    gi = np.flatnonzero(good)
    left = gi[gi < a][-support:]
    right = gi[gi >= b][:support]
    idx = np.concatenate([left, right])
    if idx.size == 0:
        return None
    if left.size < 2 or right.size < 2:
        return np.interp(np.arange(a, b), idx, x[idx])
    return CubicSpline(idx, x[idx])(np.arange(a, b))


def repair_channels(channels: ChannelSet | Iterable[Channel], report: QualityReport, *,
                    name: str | None = None) -> tuple[ChannelSet, QualityReport]:
    """Replace spikes, drop-outs and non-finite runs up to ``max_repair_s`` by interpolation.

    Each repaired run becomes a cubic through the 8 good samples either side of it; longer
    faults and the other kinds (clipping, offset jumps, drift) are left as they are and
    stay flagged: a repair must not invent data it does not have.

    Returns
    -------
    (ChannelSet, QualityReport)
        The repaired channels (same names, units, ``dt``), and the report with
        ``repaired=True`` on the flags that were fixed and the list of repairs.
    """
    s = report.settings
    chans = _channels(channels)
    by_name = {c.name: c.data.copy() for c in chans}
    repaired_flags = []
    repairs = []
    for f in report.flags:
        ch = next(c for c in chans if c.name == f.channel) if f.channel in by_name else None
        n_max = int(math.floor(s.max_repair_s / ch.dt + 1e-9)) + 1 if ch is not None else 0
        if ch is None or f.kind not in REPAIRABLE or f.samples > n_max:
            repaired_flags.append(f)
            continue
        x = by_name[f.channel]
        a = f.start_index
        b = a + f.samples
        good = np.isfinite(x)
        good[a:b] = False
        y = _interpolate(x, good, a, b, support=8)
        if y is None:
            repaired_flags.append(f)
            continue
        x[a:b] = y
        repaired_flags.append(QualityFlag(**{**asdict(f), "repaired": True}))
        repairs.append(Repair(channel=f.channel, kind=f.kind, start_s=f.start_s,
                              end_s=f.end_s, samples=f.samples))
    out = [Channel(name=c.name, units=c.units, dt=c.dt, data=by_name[c.name], t0=c.t0,
                   meta=dict(c.meta)) for c in chans]
    cs_name = name if name is not None else (channels.name if isinstance(channels, ChannelSet)
                                             else "")
    new = QualityReport(flags=tuple(repaired_flags), channels=report.channels,
                        duration_s=report.duration_s, settings=s, repairs=tuple(repairs))
    return ChannelSet(out, name=cs_name), new
