"""Compiled kernels of the rainflow counter (numba, ``cache=True``).

Three steps, each a loop over the previous step's output (after the ``rainflow``
reference package, which reads the same way):

1. :func:`reversals_kernel` — turning points of the raw samples (first and last sample
   included, plateaus reported at their last sample);
2. :func:`gate_kernel` — hysteresis: drops excursions smaller than the gate;
3. :func:`count_half_kernel` (ASTM E1049-85 §5.4.4, residue as half cycles) or
   :func:`count_repeat_kernel` (§5.4.5, history repeated, full cycles only).

They take and return plain arrays; validation and the result object live in
:mod:`vmast.fatigue._counting`.
"""

from __future__ import annotations

import numpy as np
from numba import njit


@njit(cache=True, nogil=True)
def reversals_kernel(x):  # pragma: no cover - compiled
    """Indices of the reversals of ``x`` (1-D float64, finite, ``len(x) >= 2``).

    Same rule as ``rainflow.reversals`` 3.2: the first sample is a reversal; a sample is a
    reversal where the slope changes sign (a plateau is reported at its last sample); the
    last sample is a reversal. Two differences, both deliberate: a two-sample history
    gives both samples (the package gives only the first), and the sign test compares
    signs instead of multiplying slopes (no underflow to 0 for tiny slopes).
    """
    n = x.shape[0]
    out = np.empty(n, dtype=np.int64)
    out[0] = 0
    k = 1
    cur = x[1]
    d_last = cur - x[0]
    for j in range(2, n):
        xn = x[j]
        if xn == cur:
            continue
        d_next = xn - cur
        if (d_last > 0.0 and d_next < 0.0) or (d_last < 0.0 and d_next > 0.0):
            out[k] = j - 1
            k += 1
        cur = xn
        d_last = d_next
    out[k] = n - 1
    k += 1
    return out[:k]


@njit(cache=True, nogil=True)
def gate_kernel(idx, x, gate):  # pragma: no cover - compiled
    """Hysteresis filter over reversals ``idx`` of ``x``: keep excursions of at least ``gate``.

    Until the first excursion of at least ``gate`` the direction is unknown and the running
    maximum and minimum are tracked; when they are ``gate`` apart the earlier of the two is
    the first kept point and the later one the first candidate extreme. A candidate is
    replaced by a more extreme point in its direction and is kept once the history has
    retreated from it by at least ``gate``; the last candidate is kept at the end. With
    ``gate == 0`` the reversals pass unchanged.
    """
    m = idx.shape[0]
    out = np.empty(m, dtype=np.int64)
    k = 0
    hi = idx[0]
    lo = idx[0]
    cand = idx[0]
    direction = 0
    for p in range(1, m):
        i = idx[p]
        v = x[i]
        if direction == 0:
            if v > x[hi]:
                hi = i
            if v < x[lo]:
                lo = i
            if x[hi] > x[lo] and x[hi] - x[lo] >= gate:
                if i == hi:
                    out[k] = lo
                    direction = 1
                else:
                    out[k] = hi
                    direction = -1
                k += 1
                cand = i
        elif direction == 1:
            if v > x[cand]:
                cand = i
            elif x[cand] - v >= gate:
                out[k] = cand
                k += 1
                cand = i
                direction = -1
        else:
            if v < x[cand]:
                cand = i
            elif v - x[cand] >= gate:
                out[k] = cand
                k += 1
                cand = i
                direction = 1
    if direction != 0:
        out[k] = cand
        k += 1
    else:
        out[k] = idx[0]  # no excursion reaches the gate: a single point, no cycles
        k += 1
    return out[:k]


@njit(cache=True, nogil=True, inline="always")
def _record(x, ia, ib, count, rng, mean, cnt, i1, i2, c):  # pragma: no cover - compiled
    """Store the cycle between samples ``ia`` and ``ib`` (range, mean, count, indices) at
    slot ``c``; return the next free slot."""
    rng[c] = abs(x[ia] - x[ib])
    mean[c] = 0.5 * (x[ia] + x[ib])
    cnt[c] = count
    i1[c] = ia
    i2[c] = ib
    return c + 1


@njit(cache=True, nogil=True)
def count_half_kernel(idx, x):  # pragma: no cover - compiled
    """ASTM E1049-85 §5.4.4 over reversals ``idx`` of ``x``; the residue as half cycles.

    Returns ``(range, mean, count, start, end)``, cycles in the order the standard counts
    them (the order of ``rainflow.extract_cycles``).
    """
    m = idx.shape[0]
    nmax = max(m - 1, 0)
    rng = np.empty(nmax)
    mean = np.empty(nmax)
    cnt = np.empty(nmax)
    i1 = np.empty(nmax, dtype=np.int64)
    i2 = np.empty(nmax, dtype=np.int64)
    stack = np.empty(m, dtype=np.int64)
    bottom = 0  # stack[bottom:top] holds the points not yet counted
    top = 0
    c = 0
    for p in range(m):
        stack[top] = idx[p]
        top += 1
        while top - bottom >= 3:
            a = x[stack[top - 3]]
            b = x[stack[top - 2]]
            d = x[stack[top - 1]]
            X = abs(d - b)
            Y = abs(b - a)
            if X < Y:
                break
            if top - bottom == 3:
                # Y contains the starting point: half a cycle, drop the start
                ia = stack[bottom]
                ib = stack[bottom + 1]
                c = _record(x, ia, ib, 0.5, rng, mean, cnt, i1, i2, c)
                bottom += 1
            else:
                ia = stack[top - 3]
                ib = stack[top - 2]
                c = _record(x, ia, ib, 1.0, rng, mean, cnt, i1, i2, c)
                stack[top - 3] = stack[top - 1]
                top -= 2
    for q in range(bottom, top - 1):
        ia = stack[q]
        ib = stack[q + 1]
        c = _record(x, ia, ib, 0.5, rng, mean, cnt, i1, i2, c)
    return rng[:c], mean[:c], cnt[:c], i1[:c], i2[:c]


@njit(cache=True, nogil=True)
def count_repeat_kernel(idx, x):  # pragma: no cover - compiled
    """ASTM E1049-85 §5.4.5 over a closed sequence of reversals (start = end = the
    extreme of greatest magnitude): the three-point rule without the starting-point
    rule, every range a full cycle. ``idx`` may repeat sample indices (the loop closes
    on its first point)."""
    m = idx.shape[0]
    nmax = max(m - 1, 0)
    rng = np.empty(nmax)
    mean = np.empty(nmax)
    cnt = np.empty(nmax)
    i1 = np.empty(nmax, dtype=np.int64)
    i2 = np.empty(nmax, dtype=np.int64)
    stack = np.empty(m, dtype=np.int64)
    top = 0
    c = 0
    for p in range(m):
        stack[top] = idx[p]
        top += 1
        while top >= 3:
            a = x[stack[top - 3]]
            b = x[stack[top - 2]]
            d = x[stack[top - 1]]
            if abs(d - b) < abs(b - a):
                break
            ia = stack[top - 3]
            ib = stack[top - 2]
            c = _record(x, ia, ib, 1.0, rng, mean, cnt, i1, i2, c)
            stack[top - 3] = stack[top - 1]
            top -= 2
    # A loop that starts and ends on its largest extreme leaves that one point; anything
    # else left (only possible for a degenerate loop) is counted as full cycles too.
    for q in range(0, top - 1):
        ia = stack[q]
        ib = stack[q + 1]
        if x[ia] != x[ib]:
            c = _record(x, ia, ib, 1.0, rng, mean, cnt, i1, i2, c)
    return rng[:c], mean[:c], cnt[:c], i1[:c], i2[:c]


@njit(cache=True, nogil=True)
def damage_sum_kernel(rng, cnt, scale, k):  # pragma: no cover - compiled
    """``Σ cnt · (rng · scale)^k``."""
    s = 0.0
    for j in range(rng.shape[0]):
        r = rng[j] * scale
        if r > 0.0:
            s += cnt[j] * r ** k
    return s
