"""Rainflow counting per ASTM E1049-85 on unbinned data, and rainflow matrices.

Conventions (also in ``docs/fatigue.md``):

* **Reversals.** The first and the last sample are reversals; interior reversals are the
  samples where the slope changes sign; a plateau counts once, at its last sample (as in the
  ``rainflow`` package, which the tests use as the reference).
* **Gate** (hysteresis) ``g >= 0`` in the units of the signal: excursions smaller than
  ``g`` are removed before counting, so no counted range is smaller than ``g``. ``g = 0``
  removes nothing.
* **Residue** ``"half"`` (default, §5.4.4): the three-point rule; what is left at the end
  is counted as half cycles. ``"repeat"`` (§5.4.5): the history is treated as repeating —
  rotated to start and end at its extreme of greatest magnitude — and every range is a
  full cycle.
* **Degenerate input.** NaN or infinite samples raise :class:`~vmast.errors.InputError`
  naming the first bad index. Fewer than two samples, or a constant signal, have no cycles
  (an empty result). Two different samples are one half cycle.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import numpy as np

from vmast.errors import InputError
from vmast.fatigue import _kernels as K

__all__ = ["RainflowResult", "RainflowMatrix", "rainflow", "reversals", "rainflow_matrix",
           "range_histogram"]

Residue = Literal["half", "repeat"]
RESIDUES = ("half", "repeat")


def _as_signal(x, where: str = "signal") -> tuple[np.ndarray, str]:
    """1-D finite float64 copy of ``x`` (array-like or :class:`~vmast.io.Channel`)."""
    name = where
    data = getattr(x, "data", None)
    if data is not None and hasattr(x, "name") and hasattr(x, "dt"):
        name = f"channel {x.name!r}"
        src = getattr(x, "meta", {}).get("source")
        if src:
            name = f"{src}: {name}"
        x = data
    try:
        arr = np.asarray(x, dtype=np.float64)
    except (TypeError, ValueError) as e:
        raise InputError(f"{name}: cannot be read as numbers ({e})") from None
    if arr.ndim != 1:
        raise InputError(f"{name}: rainflow counting needs a 1-D time history, "
                         f"got an array of shape {arr.shape}")
    bad = ~np.isfinite(arr)
    if bad.any():
        i = int(np.argmax(bad))
        raise InputError(f"{name}: {int(bad.sum())} non-finite sample(s), the first at index "
                         f"{i} (value {float(arr[i])}); rainflow counting needs finite data")
    return np.ascontiguousarray(arr), name


def _check_gate(gate: float) -> float:
    try:
        g = float(gate)
    except (TypeError, ValueError):
        raise InputError(f"gate must be a number, got {gate!r}") from None
    if not np.isfinite(g) or g < 0.0:
        raise InputError(f"gate must be finite and >= 0 (in the units of the signal), got {gate!r}")
    return g


def _check_residue(residue: str) -> Residue:
    if residue not in RESIDUES:
        raise InputError(f"residue must be one of {', '.join(map(repr, RESIDUES))}, got {residue!r}")
    return residue  # type: ignore[return-value]


@dataclass(frozen=True, eq=False)
class RainflowResult:
    """Cycles counted from one time history.

    Attributes
    ----------
    range : (n_cycles,) ndarray [units of the signal]
        Cycle range ``|peak − valley|``.
    mean : (n_cycles,) ndarray [units of the signal]
        Cycle mean ``(peak + valley) / 2``.
    count : (n_cycles,) ndarray [-]
        0.5 for a half cycle, 1.0 for a full cycle.
    start, end : (n_cycles,) int ndarray
        Sample indices of the two reversals that bound the cycle (``start`` is the one
        counted first). For ``residue="repeat"`` a cycle may wrap, ``start > end``.
    residue : {"half", "repeat"}
        The residue rule used.
    gate : float [units of the signal]
        The gate used.
    n_samples : int
        Length of the counted history.
    """

    range: np.ndarray
    mean: np.ndarray
    count: np.ndarray
    start: np.ndarray
    end: np.ndarray
    residue: str = "half"
    gate: float = 0.0
    n_samples: int = 0

    def __len__(self) -> int:
        return int(self.range.shape[0])

    @property
    def total_count(self) -> float:
        """Number of cycles, half cycles counting ½ [-]."""
        return float(self.count.sum())

    @property
    def max_range(self) -> float:
        """Largest counted range [units of the signal]; 0 when there are no cycles."""
        return float(self.range.max()) if self.range.size else 0.0

    def cycles(self) -> list[tuple[float, float, float, int, int]]:
        """Cycles as ``(range, mean, count, start, end)`` tuples, in counting order
        (the form of ``rainflow.extract_cycles``)."""
        return [(float(r), float(m), float(c), int(a), int(b)) for r, m, c, a, b in
                zip(self.range, self.mean, self.count, self.start, self.end, strict=True)]

    def sorted_counts(self) -> list[tuple[float, float]]:
        """``(range, total count)`` pairs sorted by range (the form of
        ``rainflow.count_cycles``)."""
        if not self.range.size:
            return []
        u, inv = np.unique(self.range, return_inverse=True)
        tot = np.bincount(inv, weights=self.count, minlength=u.size)
        return [(float(a), float(b)) for a, b in zip(u, tot, strict=True)]


def _empty(residue: str, gate: float, n: int) -> RainflowResult:
    z = np.empty(0)
    zi = np.empty(0, dtype=np.int64)
    return RainflowResult(z, z.copy(), z.copy(), zi, zi.copy(), residue, gate, n)


def _reversal_indices(x: np.ndarray, gate: float) -> np.ndarray:
    n = x.shape[0]
    if n == 0:
        return np.empty(0, dtype=np.int64)
    if n == 1:
        return np.zeros(1, dtype=np.int64)
    idx = K.reversals_kernel(x)
    if idx.shape[0] == 2 and x[idx[0]] == x[idx[1]]:
        idx = idx[:1]  # constant signal
    if gate > 0.0 and idx.shape[0] > 1:
        idx = K.gate_kernel(idx, x, gate)
    return idx


def reversals(x, *, gate: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
    """Reversals (turning points) of a time history, after an optional gate.

    Parameters
    ----------
    x : (n_samples,) array_like or Channel [any unit]
        The time history; finite.
    gate : float, optional [units of ``x``]
        Hysteresis: excursions smaller than ``gate`` are removed. Default 0 (none).

    Returns
    -------
    index : (n_reversals,) int ndarray
        Sample indices of the reversals.
    value : (n_reversals,) ndarray [units of ``x``]
        Their values.

    Examples
    --------
    >>> reversals([0.0, 1.0, 2.0, 1.0, 3.0])[1].tolist()
    [0.0, 2.0, 1.0, 3.0]
    """
    arr, _ = _as_signal(x)
    idx = _reversal_indices(arr, _check_gate(gate))
    return idx, arr[idx]


def rainflow(x, *, residue: Residue | str = "half", gate: float = 0.0) -> RainflowResult:
    """Rainflow cycles of a time history per ASTM E1049-85, unbinned.

    Parameters
    ----------
    x : (n_samples,) array_like or Channel [any unit]
        The time history. NaN or infinite samples raise :class:`~vmast.errors.InputError`.
    residue : {"half", "repeat"}, optional
        ``"half"`` (default): §5.4.4, the residue counted as half cycles. ``"repeat"``:
        §5.4.5, the history is treated as repeating; it is rotated to start and end at its
        extreme of greatest magnitude and every cycle is a full cycle.
    gate : float, optional [units of ``x``]
        Hysteresis gate: excursions smaller than ``gate`` are removed before counting.
        Default 0.

    Returns
    -------
    RainflowResult
        Arrays ``range``, ``mean``, ``count`` (0.5 / 1.0), ``start``, ``end``.
        A history of fewer than two samples or a constant one gives no cycles.

    Examples
    --------
    The example of ASTM E1049-85 (Fig. 6):

    >>> r = rainflow([-2, 1, -3, 5, -1, 3, -4, 4, -2])
    >>> r.sorted_counts()
    [(3.0, 0.5), (4.0, 1.5), (6.0, 0.5), (8.0, 1.0), (9.0, 0.5)]
    >>> rainflow([-2, 1, -3, 5, -1, 3, -4, 4, -2], residue="repeat").sorted_counts()
    [(3.0, 1.0), (4.0, 1.0), (7.0, 1.0), (9.0, 1.0)]
    """
    residue = _check_residue(residue)
    g = _check_gate(gate)
    arr, _ = _as_signal(x)
    n = arr.shape[0]
    if residue == "half":
        idx = _reversal_indices(arr, g)
        if idx.shape[0] < 2:
            return _empty(residue, g, n)
        rng, mean, cnt, i1, i2 = K.count_half_kernel(idx, arr)
        return RainflowResult(rng, mean, cnt, i1, i2, residue, g, n)

    # repeat: close the loop on the extreme of greatest magnitude, then count
    idx = _reversal_indices(arr, 0.0)
    if idx.shape[0] < 2:
        return _empty(residue, g, n)
    k = int(np.argmax(np.abs(arr[idx])))
    loop_ids = np.concatenate([idx[k:], idx[:k], idx[k:k + 1]])
    y = np.ascontiguousarray(arr[loop_ids])
    pos = K.reversals_kernel(y)
    if g > 0.0:
        pos = K.gate_kernel(pos, y, g)
    if pos.shape[0] < 3:
        return _empty(residue, g, n)
    rng, mean, cnt, p1, p2 = K.count_repeat_kernel(pos, y)
    return RainflowResult(rng, mean, cnt, loop_ids[p1], loop_ids[p2], residue, g, n)


@dataclass(frozen=True, eq=False)
class RainflowMatrix:
    """A range × mean rainflow matrix.

    Attributes
    ----------
    counts : (n_range_bins, n_mean_bins) ndarray [-]
        Cycles per bin (half cycles count ½).
    range_edges : (n_range_bins + 1,) ndarray [units of the signal]
    mean_edges : (n_mean_bins + 1,) ndarray [units of the signal]
    """

    counts: np.ndarray
    range_edges: np.ndarray
    mean_edges: np.ndarray

    def to_dict(self) -> dict:
        """JSON-able form (lists)."""
        return {"counts": self.counts.tolist(), "range_edges": self.range_edges.tolist(),
                "mean_edges": self.mean_edges.tolist()}


def _edges(bins, lo: float, hi: float, what: str) -> np.ndarray:
    if np.ndim(bins) == 0:
        nb = int(bins)
        if nb < 1:
            raise InputError(f"{what}: number of bins must be >= 1, got {bins!r}")
        if not hi > lo:
            hi = lo + 1.0
        return np.linspace(lo, hi, nb + 1)
    e = np.asarray(bins, dtype=np.float64)
    if e.ndim != 1 or e.size < 2 or not np.all(np.isfinite(e)) or np.any(np.diff(e) <= 0):
        raise InputError(f"{what}: bin edges must be a finite increasing sequence of at least "
                         f"two values, got {bins!r}")
    return e


def rainflow_matrix(cycles: RainflowResult, *, range_bins=32, mean_bins=32,
                    range_max: float | None = None,
                    mean_limits: tuple[float, float] | None = None) -> RainflowMatrix:
    """Bin counted cycles into a range × mean matrix.

    Parameters
    ----------
    cycles : RainflowResult
        From :func:`rainflow`.
    range_bins, mean_bins : int or sequence of float, optional
        Number of equal bins, or the bin edges [units of the signal]. Default 32 each.
    range_max : float, optional [units of the signal]
        Upper edge of the range axis when ``range_bins`` is a number (lower edge 0).
        Default: the largest range.
    mean_limits : (float, float), optional [units of the signal]
        Limits of the mean axis when ``mean_bins`` is a number. Default: the smallest and
        largest mean.

    Returns
    -------
    RainflowMatrix
        Bins are closed on the left, the last one on both sides (``numpy.histogram2d``);
        cycles outside the edges are not counted.
    """
    r, m, c = cycles.range, cycles.mean, cycles.count
    rmax = float(range_max) if range_max is not None else (float(r.max()) if r.size else 1.0)
    if mean_limits is not None:
        mlo, mhi = map(float, mean_limits)
    else:
        mlo, mhi = (float(m.min()), float(m.max())) if m.size else (0.0, 1.0)
    re = _edges(range_bins, 0.0, rmax, "range_bins")
    me = _edges(mean_bins, mlo, mhi, "mean_bins")
    counts, _, _ = np.histogram2d(r, m, bins=[re, me], weights=c)
    return RainflowMatrix(counts, re, me)


def range_histogram(cycles: RainflowResult, edges) -> np.ndarray:
    """Cycles per range bin (half cycles count ½).

    Parameters
    ----------
    cycles : RainflowResult
        From :func:`rainflow`.
    edges : int or sequence of float [units of the signal]
        Bin edges (increasing), or a number of equal bins from 0 to the largest range.

    Returns
    -------
    (n_bins,) ndarray [-]
        ``numpy.histogram`` convention: bins closed on the left, the last on both sides.
    """
    e = _edges(edges, 0.0, cycles.max_range, "edges")
    h, _ = np.histogram(cycles.range, bins=e, weights=cycles.count)
    return h
