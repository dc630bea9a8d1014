"""The matrices of the exponential integrator of ``method="accurate"`` (:mod:`._etd`).

Everything here depends on the design, the reference state and the step only, not on the
drive's history: the Jacobians of the right-hand side (central differences of the compiled
:func:`vmast.shaking._kernels.rhs`) and the ``φ``-functions of ``hA`` (one matrix exponential
of an augmented matrix, Al-Mohy & Higham's block form). The split is exact whatever the
Jacobians' accuracy: the nonlinear remainder is the full right-hand side minus the very
linearisation used here, so a less accurate ``A`` only makes the remainder larger.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from scipy.linalg import expm

from vmast.shaking import _aot as aot
from vmast.shaking._etd import LANES, NP0

__all__ = ["EtdLinearisation", "EtdSetup", "Forcing", "ForcingColumns", "etd_linearise", "etd_setup",
           "phi_functions"]


def phi_functions(X: np.ndarray, p: int) -> list[np.ndarray]:
    """``[φ₀(X), …, φ_p(X)]`` with ``φ₀ = e^X``, ``φ_j(X) = Σ_k X^k / (k + j)!``, from the
    exponential of the block matrix ``[[X, I, 0…], [0, 0, I…], …]`` (its first block row)."""
    n = X.shape[0]
    big = np.zeros((n * (p + 1), n * (p + 1)))
    big[:n, :n] = X
    for j in range(p):
        big[n * j:n * (j + 1), n * (j + 1):n * (j + 2)] = np.eye(n)
    ex = expm(big)
    return [ex[:n, :n]] + [ex[:n, n * j:n * (j + 1)] for j in range(1, p + 1)]


@dataclass(frozen=True, eq=False)
class EtdSetup:
    """The ETDRK4 matrices of one design, reference state and step ``h = dt / nsub`` (see
    :func:`vmast.shaking._etd.run_etd4`), transposed and padded for its products
    (:func:`vmast.shaking._etd._colsum`): ``m2t = [E₂ Q]ᵀ``, ``qmt = Qᵀ``,
    ``m4t = [E F₁ 2F₂ F₃]ᵀ``, ``amt = Aᵀ``, with the columns multiplying the remainder's zero
    position rows (and A's rows there) left out; and the forcing map ``G`` (4 nc + 5 rows): a segment's spline
    coefficients ``S`` (4 nc + 4: drive, then torque, highest power first) and a 1 give its
    steps' forcing terms ``[S 1] G`` (:meth:`forcing_terms`; the last row is the affine
    part)."""

    nsub: int
    h: float
    yref: np.ndarray
    m2t: np.ndarray
    qmt: np.ndarray
    m4t: np.ndarray
    amt: np.ndarray
    G: np.ndarray

    def forcing_terms(self, cd: np.ndarray, ct: np.ndarray,
                      out: np.ndarray | None = None,
                      columns: ForcingColumns | None = None) -> np.ndarray:
        """Per step of the segments ``cd`` (4, nseg, nc) / ``ct`` (4, nseg) (spline
        coefficients, highest power first): ``(nseg, nsub, 6, ny)`` = the exact forcing
        integrals over the first half step, the second half and the whole step, and the
        forcing at the step's start, middle and end. They are affine in a segment's 4 nc + 4
        coefficients: one matrix product with the map, its affine part a column of ones
        (written into ``out`` when given, a C-contiguous array of that shape). Coefficients
        that are zero throughout take no part in the product: those of these segments, or
        of the whole drive when its ``columns`` (:meth:`columns`) are given."""
        columns = self.columns(cd, ct) if columns is None else columns.on(self)
        nseg = cd.shape[1]
        S = np.empty((nseg, columns.index.size))
        for d0, d1, src, s0 in columns.runs:
            if src < 4:
                S[:, d0:d1] = cd[src, :, s0:s0 + d1 - d0]
            elif src == 4:
                S[:, d0:d1] = ct[s0:s0 + d1 - d0].T
            else:
                S[:, d0:d1] = 1.0
        shape = (nseg, self.nsub, 6, self.yref.shape[0])
        if out is None:
            out = np.empty(shape)
        np.matmul(S, columns.G, out=out.reshape(nseg, -1))
        return out

    def columns(self, cd: np.ndarray, ct: np.ndarray) -> ForcingColumns:
        """The coefficients of the segments ``cd``/``ct`` that are not zero throughout (no
        torque, a frame side that does not rotate, a constant coordinate), and the map's rows
        that multiply them: one pass over a drive, so that its blocks' products skip the
        search (and all have the same columns)."""
        nc = cd.shape[2]
        # Σ c² per coefficient (a third of np.any's time along that axis; a coefficient below
        # 1e-154 throughout, whose square underflows, counts as zero: its forcing would be
        # below 1e-150 of the map's terms)
        live = np.concatenate([np.einsum("jik,jik->jk", cd, cd).ravel() > 0.0,
                               np.any(ct, axis=1), [True]])
        index = np.flatnonzero(live)
        # runs of consecutive coefficients from one source (cd[j], ct, the ones column)
        src = np.minimum(index // nc, 4)
        off = index - src * nc
        src[index == 4 * nc + 4] = 5
        runs = []
        for d, (sj, oj) in enumerate(zip(src.tolist(), off.tolist(), strict=True)):
            if runs and runs[-1][2] == sj and runs[-1][3] + runs[-1][1] - runs[-1][0] == oj:
                runs[-1][1] = d + 1
            else:
                runs.append([d, d + 1, sj, oj])
        return ForcingColumns(index=index, runs=tuple(tuple(r) for r in runs),
                              G=np.ascontiguousarray(self.G[index]), setup=self)

    def forcing(self, cd: np.ndarray, ct: np.ndarray,
                columns: ForcingColumns | None = None) -> Forcing:
        """The forcing terms of the whole drive (``cd`` (4, n-1, nc), ``ct`` (4, n-1)),
        computed on demand in fixed blocks of segments (so that chunking the time loop cannot
        change a bit: a matrix product's rounding may depend on how many rows it has), with
        the drive's ``columns`` (:meth:`columns`, of any setup of this drive) when known."""
        return Forcing(self, cd, ct, columns)


@dataclass(frozen=True, eq=False)
class ForcingColumns:
    """The columns of :meth:`EtdSetup.forcing_terms`' product (:meth:`EtdSetup.columns`):
    ``index`` into a segment's ``[S 1]``, the ``runs`` ``(first, end, source, offset)``
    that copy them (source 0–3: ``cd[j]``, 4: ``ct``, 5: the ones) and the rows ``G`` of
    the map of ``setup`` there."""

    index: np.ndarray
    runs: tuple
    G: np.ndarray
    setup: EtdSetup

    def on(self, setup: EtdSetup) -> ForcingColumns:
        """The same columns for another setup (step) of the same drive."""
        if setup is self.setup:
            return self
        return ForcingColumns(index=self.index, runs=self.runs,
                              G=np.ascontiguousarray(setup.G[self.index]), setup=setup)


def _forcing_terms(bx, bv, bm, b0, W, V, h, nsub, cd, ct) -> np.ndarray:
    """:meth:`EtdSetup.forcing_terms` from the linearised forcing ``b = b0 + B_x x_f +
    B_v v_f + b_m M_H`` and the exact-integral matrices ``W`` (half step) and ``V`` (whole
    step) of its polynomial terms, directly (it builds the map from unit segments)."""
    ny = b0.shape[0]
    # β_j: b(τ) = Σ β_j τ^j in each segment (x = c0 τ³ + c1 τ² + c2 τ + c3, v = x')
    c0, c1, c2, c3 = cd
    bxt, bvt = bx.T, bv.T
    beta = np.empty((4, cd.shape[1], ny))
    beta[3] = c0 @ bxt + np.outer(ct[0], bm)
    beta[2] = c1 @ bxt + 3.0 * (c0 @ bvt) + np.outer(ct[1], bm)
    beta[1] = c2 @ bxt + 2.0 * (c1 @ bvt) + np.outer(ct[2], bm)
    beta[0] = c3 @ bxt + c2 @ bvt + np.outer(ct[3], bm) + b0
    pre = np.empty((cd.shape[1], nsub, 6, ny))
    hh = 0.5 * h
    for s in range(nsub):
        g = _shift(beta, s * h)
        gm = _shift(beta, (s + 0.5) * h)
        pre[:, s, 0] = sum(g[j] @ W[j].T for j in range(4))
        pre[:, s, 1] = sum(gm[j] @ W[j].T for j in range(4))
        pre[:, s, 2] = sum(g[j] @ V[j].T for j in range(4))
        pre[:, s, 3] = g[0]
        pre[:, s, 4] = gm[0]
        pre[:, s, 5] = ((gm[3] * hh + gm[2]) * hh + gm[1]) * hh + gm[0]
    return pre


class Forcing:
    """:meth:`EtdSetup.forcing_terms` of a drive, by blocks of ``BLOCK`` segments."""

    BLOCK = 1024

    def __init__(self, setup: EtdSetup, cd: np.ndarray, ct: np.ndarray,
                 columns: ForcingColumns | None = None):
        self.setup, self.cd, self.ct = setup, cd, ct
        self.columns = setup.columns(cd, ct) if columns is None else columns.on(setup)
        self._blocks: dict[int, np.ndarray] = {}

    def rows(self, a: int, b: int, buf: np.ndarray | None = None) -> np.ndarray:
        """``(b − a, nsub, 6, ny)`` for the segments a..b-1 (in ``buf[:b − a]`` when given, a
        C-contiguous array of at least b − a rows): the blocks that lie wholly in a..b-1 are
        computed straight into the result (the time loop's chunks are whole blocks), the
        others once, kept for the next chunk, and copied in part."""
        B = self.BLOCK
        st = self.setup
        res = (np.empty((b - a, st.nsub, 6, st.yref.shape[0])) if buf is None
               else buf[:b - a])
        nseg = self.cd.shape[1]
        for k in range(a // B, (b - 1) // B + 1):
            lo, hi = k * B, min((k + 1) * B, nseg)
            if a <= lo and hi <= b:
                st.forcing_terms(self.cd[:, lo:hi], self.ct[:, lo:hi], out=res[lo - a:hi - a],
                                 columns=self.columns)
                continue
            if k not in self._blocks:
                self._blocks = {j: v for j, v in self._blocks.items() if j >= k - 1}
                self._blocks[k] = st.forcing_terms(self.cd[:, lo:hi], self.ct[:, lo:hi],
                                                   columns=self.columns)
            blk = self._blocks[k]
            i0, i1 = max(a, lo), min(b, hi)
            res[i0 - a:i1 - a] = blk[i0 - lo:i1 - lo]
        return res


def _shift(beta: np.ndarray, t: float) -> np.ndarray:
    """Coefficients of ``Σ β_j (t + σ)^j`` in powers of σ."""
    b0, b1, b2, b3 = beta
    return np.stack([((b3 * t + b2) * t + b1) * t + b0, (3.0 * b3 * t + 2.0 * b2) * t + b1,
                     3.0 * b3 * t + b2, b3])


def _f(model, args, y, xf, vf, mh):
    dy, wk = model.work_arrays()
    aot.rhs(y, xf, vf, float(mh), args, dy, wk)
    return dy


@dataclass(frozen=True, eq=False)
class EtdLinearisation:
    """``f`` linearised about ``(yref, xref, vref, mref)``: the Jacobians ``A`` (ny, ny),
    ``bx``/``bv`` (ny, nc) of the driven points' positions / velocities and ``bm`` (ny,) of
    the half-shaft torque, and the affine forcing ``b0`` (:func:`etd_linearise`); what the
    ETDRK4 matrices of every step share, with the φ-functions of ``t A`` computed so far
    (:meth:`phi`)."""

    yref: np.ndarray
    A: np.ndarray
    bx: np.ndarray
    bv: np.ndarray
    bm: np.ndarray
    b0: np.ndarray
    _phi: dict = field(default_factory=dict, repr=False)

    def phi(self, t: float) -> list[np.ndarray]:
        """``phi_functions(t A, 4)``, once per ``t``: a setup's half step is the whole step
        of the setup with twice its steps (the step check's), the same float exactly."""
        if t not in self._phi:
            self._phi[t] = phi_functions(t * self.A, 4)
        return self._phi[t]


def etd_linearise(model, yref: np.ndarray, xref: np.ndarray, vref: np.ndarray,
                  mref: float) -> EtdLinearisation:
    """Linearise ``f`` about ``(yref, xref, vref, mref)`` (``xref``/``vref`` (nrow, 3), the
    kernel's driven-point rows including the frame side's rotation): central differences of
    the compiled right-hand side."""
    args = model.kernel_args()
    yref = np.ascontiguousarray(yref, float)
    xref = np.ascontiguousarray(xref, float)
    vref = np.ascontiguousarray(vref, float)
    ny = yref.shape[0]
    nc = xref.size
    fref = _f(model, args, yref, xref, vref, mref).copy()
    # central differences; steps ~ 1e-6 of the variables' scales (m, rad, m/s, rad/s)
    A = np.empty((ny, ny))
    for j in range(ny):
        e = 1e-6 if j < 7 else 1e-4
        yp, ym = yref.copy(), yref.copy()
        yp[j] += e
        ym[j] -= e
        A[:, j] = (_f(model, args, yp, xref, vref, mref)
                   - _f(model, args, ym, xref, vref, mref)) / (2 * e)
    bx = np.empty((ny, nc))
    bv = np.empty((ny, nc))
    for c in range(nc):
        for B, e, which in ((bx, 1e-6, 0), (bv, 1e-4, 1)):
            p = [xref.copy(), vref.copy()]
            m = [xref.copy(), vref.copy()]
            p[which].flat[c] += e
            m[which].flat[c] -= e
            B[:, c] = (_f(model, args, yref, p[0], p[1], mref)
                       - _f(model, args, yref, m[0], m[1], mref)) / (2 * e)
    em = 1.0
    bm = (_f(model, args, yref, xref, vref, mref + em)
          - _f(model, args, yref, xref, vref, mref - em)) / (2 * em)
    b0 = fref - bx @ xref.ravel() - bv @ vref.ravel() - bm * mref
    return EtdLinearisation(yref=yref, A=A, bx=bx, bv=bv, bm=bm, b0=b0)


def etd_setup(lin: EtdLinearisation, dt: float, nsub: int) -> EtdSetup:
    """The ETDRK4 matrices of the linearisation ``lin`` (:func:`etd_linearise`) for ``nsub``
    steps per sample interval ``dt`` [s]."""
    h = dt / nsub
    yref, A, bx, bv, bm, b0 = lin.yref, lin.A, lin.bx, lin.bv, lin.bm, lin.b0
    ny = yref.shape[0]
    nc = bx.shape[1]
    full = lin.phi(h)
    half = lin.phi(0.5 * h)
    q = 0.5 * h * half[1]
    m4 = np.hstack([full[0], h * (full[1] - 3 * full[2] + 4 * full[3]),
                    2 * h * (full[2] - 2 * full[3]), h * (4 * full[3] - full[2])])
    W = np.stack([math.factorial(j) * (0.5 * h) ** (j + 1) * half[j + 1] for j in range(4)])
    V = np.stack([math.factorial(j) * h ** (j + 1) * full[j + 1] for j in range(4)])
    # the forcing map, from the terms of unit segments (and of a zero one: the affine part)
    m = 4 * nc + 4
    basis = np.eye(m)
    ucd = np.stack([basis[:, j * nc:(j + 1) * nc] for j in range(4)])
    g0 = _forcing_terms(bx, bv, bm, b0, W, V, h, nsub, np.zeros((4, 1, nc)),
                        np.zeros((4, 1))).reshape(1, -1)
    G = _forcing_terms(bx, bv, bm, b0, W, V, h, nsub, ucd, basis[:, 4 * nc:].T).reshape(m, -1) - g0
    G = np.vstack([G, g0])      # the affine part as the last row (a column of ones in S)
    # N's position rows are zero (ẋ = v is linear): the kernel keeps its rows NP0: only,
    # and the matrices multiplying N their columns NP0:
    p0 = NP0
    m4 = np.hstack([m4[:, :ny]] + [m4[:, ny * j + p0:ny * (j + 1)] for j in (1, 2, 3)])
    if ny > LANES:
        raise ValueError(f"the ETDRK4 kernel takes at most {LANES} states, not {ny}")

    def lanes(M):
        """Mᵀ, each of its rows (M's columns) padded with zeros to LANES elements."""
        t = np.zeros((M.shape[1], LANES))
        t[:, :M.shape[0]] = M.T
        return t
    return EtdSetup(nsub=nsub, h=h, yref=yref, m2t=lanes(np.hstack([half[0], q[:, p0:]])),
                    qmt=lanes(q[:, p0:]), m4t=lanes(m4), amt=lanes(A[p0:]),
                    G=np.ascontiguousarray(G))
