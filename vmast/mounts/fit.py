"""Fitting a mount-axis model to bushing test data ("fit the test by simulating the test").

Model (:class:`vmast.mounts.model.MountAxisModel`): static rate k (fitted, or fixed by
``static_rate``), viscous c, ``n_maxwell`` Maxwell branches, ``n_slip`` slip elements and
optionally a hydro branch. Steps (``docs/mounts.md``):

1. **Seed.** Maxwell relaxation times τ_i log-spaced over the tested band
   (``1/(2π f_max) … 1/(2π f_min)``), slip deflections ``f_j/k_j`` log-spaced over the tested
   amplitudes, and for a hydromount a grid of fluid natural frequencies around the loss-angle
   peak and damping ratios. At fixed τ_i, ``f_j/k_j`` and fluid (ω_n, ζ) the test's K* is linear
   in the non-negative rates (k, c, k_i, k_j, k_h): solved by NNLS on the storage and loss
   stiffness relative to |K*| (the best grid point wins).
2. **Refine.** Bounded least squares (``scipy.optimize.least_squares``, trust region
   reflective) over all parameters in log form (so all stay positive) on the relative complex
   residual ``(K*_model − K*_test)/|K*_test|`` of every row; the model's K* of a row is the
   steady-state first harmonic of the sine test, which for these parallel branches without
   decoupler gap is exact in closed form (:meth:`MountAxisModel.harmonic_stiffness`).
3. **Check by simulation.** Every row (and any held-out amplitude) is then run through the
   virtual bushing rig (:func:`vmast.mounts.rig.sine_test`, the shake's own force code); the
   report's errors are the rig's, with the hysteresis-loop energy against ``π K″ A²``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.optimize import least_squares, nnls

from vmast import __version__
from vmast.errors import InputError
from vmast.mounts.data import TestTable
from vmast.mounts.model import MountAxisModel, jenkins_harmonic
from vmast.mounts.rig import sine_test

__all__ = ["FitResult", "fit_mount", "amplitude_groups", "fit_errors", "prediction_rows"]

MM = 1e-3
AMPLITUDE_TOLERANCE = 0.05   # amplitudes within 5 % are one amplitude level


@dataclass(frozen=True, eq=False)
class FitResult:
    """Result of :func:`fit_mount`.

    Attributes
    ----------
    model : MountAxisModel  the fitted axis (boundary units)
    report : dict           JSON-able fit report: options, parameters, per-row data / fit /
        simulated values and errors, RMS and worst errors per amplitude, held-out errors
    """

    model: MountAxisModel
    report: dict

    def tables(self, mount: str, axis: str) -> dict:
        """``{"mounts": {mount: {"dynamic": {axis: …}, "hydro": {axis: …}, "static": {axis: …}}}}``:
        the fitted tables as a TOML-able mount fragment (``static`` holds the fitted static
        rate and viscous damping of the axis, which in a powertrain file go into
        ``stiffness_n_per_mm`` / ``damping_n_s_per_mm``)."""
        t = self.model.to_tables()
        frag: dict = {k: {axis: v} for k, v in t.items()}
        frag["static"] = {axis: {"stiffness_n_per_mm": self.model.static_rate_n_per_mm,
                                 "damping_n_s_per_mm": self.model.damping_n_s_per_mm}}
        return {"mounts": {mount: frag}}


def amplitude_groups(amplitude_mm: np.ndarray) -> np.ndarray:
    """Amplitude level of each row: amplitudes within 5 % of the previous (sorted) one share a
    level (sine tests never hit the nominal amplitude exactly). Returns the level's median
    amplitude per row [mm]."""
    a = np.asarray(amplitude_mm, float)
    order = np.argsort(a)
    level = np.empty(a.size, int)
    g = 0
    for n, i in enumerate(order):
        if n and a[i] > a[order[n - 1]] * (1 + AMPLITUDE_TOLERANCE):
            g += 1
        level[i] = g
    med = np.array([np.median(a[level == j]) for j in range(g + 1)])
    return med[level]


# ---------------------------------------------------------------------------------------------
# model evaluation from a parameter vector

@dataclass(frozen=True)
class _Layout:
    fixed_k: float | None
    n_maxwell: int
    n_slip: int
    hydro: bool

    @property
    def size(self) -> int:
        return (self.fixed_k is None) + 1 + 2 * self.n_maxwell + 2 * self.n_slip + 3 * self.hydro

    def model(self, theta: np.ndarray) -> MountAxisModel:
        """Parameters (natural logs): [k], c, (k_i, τ_i)…, (k_j, x_j = f_j/k_j)…, (k_h, ω_n, ζ)."""
        v = np.exp(theta)
        i = 0
        if self.fixed_k is None:
            k = v[0]
            i = 1
        else:
            k = self.fixed_k
        c = v[i]
        i += 1
        mx = []
        for _ in range(self.n_maxwell):
            mx.append((float(v[i]), float(v[i] * v[i + 1])))
            i += 2
        sl = []
        for _ in range(self.n_slip):
            sl.append((float(v[i]), float(v[i] * v[i + 1])))
            i += 2
        hy = None
        if self.hydro:
            kh, wn, zeta = v[i], v[i + 1], v[i + 2]
            # m_h [kg] = k_h [N/m] / ω_n²; c_h [N·s/mm] = 2 ζ k_h [N/mm] / ω_n
            hy = (float(kh), float(kh / MM / wn**2), float(2 * zeta * kh / wn), 0.0)
        return MountAxisModel(float(k), float(c), tuple(mx), tuple(sl), hy)


def _hydro_shape(w: np.ndarray, wn: float, zeta: float) -> np.ndarray:
    """K_h*/k_h as a function of ω for natural frequency ω_n and damping ratio ζ."""
    r = w / wn
    num = -r * r + 2j * zeta * r
    return num / (1.0 - r * r + 2j * zeta * r)


def _seed(table: TestTable, lay: _Layout, amp: np.ndarray) -> np.ndarray:
    f = table.frequency_hz
    w = 2 * np.pi * f
    Kd = table.complex_stiffness
    scale = np.abs(Kd)
    fmin, fmax = float(f.min()), float(f.max())
    taus = 1.0 / (2 * np.pi * np.geomspace(fmin, fmax, lay.n_maxwell)[::-1]) \
        if lay.n_maxwell > 1 else np.array([1.0 / (2 * np.pi * math.sqrt(fmin * fmax))])
    amin, amax = float(amp.min()), float(amp.max())
    xys = np.geomspace(0.3 * amin, 0.8 * amax, lay.n_slip) if lay.n_slip > 1 else \
        np.array([0.5 * math.sqrt(amin * amax)])

    def columns(wn, zeta):
        cols = []
        if lay.fixed_k is None:
            cols.append(np.ones_like(w) + 0j)
        cols.append(1j * w)
        for tau in taus[: lay.n_maxwell]:
            cols.append(1j * w * tau / (1 + 1j * w * tau))
        for xy in xys[: lay.n_slip]:
            cols.append(jenkins_harmonic(1.0, xy, amp))   # k = 1 N/mm, f = x_y
        if lay.hydro:
            cols.append(_hydro_shape(w, wn, zeta))
        return np.column_stack(cols)

    target = Kd - (lay.fixed_k or 0.0)

    def solve(wn=1.0, zeta=0.1):
        C = columns(wn, zeta) / scale[:, None]
        t = target / scale
        Ar = np.vstack([C.real, C.imag])
        br = np.concatenate([t.real, t.imag])
        x, rn = nnls(Ar, br, maxiter=50 * Ar.shape[1])
        return x, rn

    best = (None, np.inf, 1.0, 0.1)
    if lay.hydro:
        # loss-angle peak of the smallest amplitude (the rubber's own loss is flat there)
        small = amp == amp.min()
        fpk = float(f[small][np.argmax(table.loss_angle_deg[small])])
        for fn in np.geomspace(0.5 * fpk, 1.5 * fpk, 25):
            for zeta in np.geomspace(0.03, 1.0, 16):
                x, rn = solve(2 * np.pi * fn, zeta)
                if rn < best[1]:
                    best = (x, rn, 2 * np.pi * fn, zeta)
    else:
        x, rn = solve()
        best = (x, rn, 1.0, 0.1)
    x, _, wn, zeta = best
    med = float(np.median(scale))
    floor = 1e-4 * med
    theta = []
    i = 0
    if lay.fixed_k is None:
        theta.append(math.log(max(x[0], floor)))
        i = 1
    theta.append(math.log(max(x[i], 1e-6 * med / (2 * np.pi * fmax))))   # c [N·s/mm]
    i += 1
    for tau in taus[: lay.n_maxwell]:
        theta += [math.log(max(x[i], floor)), math.log(tau)]
        i += 1
    for xy in xys[: lay.n_slip]:
        theta += [math.log(max(x[i], floor)), math.log(xy)]
        i += 1
    if lay.hydro:
        theta += [math.log(max(x[i], floor)), math.log(wn), math.log(zeta)]
    return np.array(theta)


def _bounds(table: TestTable, lay: _Layout, amp: np.ndarray, theta0: np.ndarray):
    f = table.frequency_hz
    med = float(np.median(table.stiffness_n_per_mm))
    fmin, fmax = float(f.min()), float(f.max())
    lo, hi = [], []
    kb = (math.log(1e-6 * med), math.log(1e3 * med))
    if lay.fixed_k is None:
        lo.append(kb[0])
        hi.append(kb[1])
    lo.append(math.log(1e-9 * med / (2 * np.pi * fmax)))
    hi.append(math.log(1e2 * med / (2 * np.pi * fmin)))
    for _ in range(lay.n_maxwell):
        lo += [kb[0], math.log(0.1 / (2 * np.pi * fmax))]
        hi += [kb[1], math.log(10.0 / (2 * np.pi * fmin))]
    for _ in range(lay.n_slip):
        lo += [kb[0], math.log(0.01 * float(amp.min()))]
        hi += [kb[1], math.log(3.0 * float(amp.max()))]
    if lay.hydro:
        lo += [kb[0], math.log(2 * np.pi * 0.3 * fmin), math.log(1e-3)]
        hi += [kb[1], math.log(2 * np.pi * 3.0 * fmax), math.log(10.0)]
    lo_a, hi_a = np.array(lo), np.array(hi)
    return lo_a, hi_a, np.clip(theta0, lo_a + 1e-9, hi_a - 1e-9)


def _check(table: TestTable, lay: _Layout, amp: np.ndarray) -> None:
    src = table.source
    if lay.n_maxwell < 0 or lay.n_slip < 0:
        raise InputError(f"{src}: the numbers of Maxwell and slip elements must not be negative")
    if lay.fixed_k is not None and not (math.isfinite(lay.fixed_k) and lay.fixed_k >= 0):
        raise InputError(f"--static-rate must be a non-negative number of N/mm, got "
                         f"{lay.fixed_k!r}")
    levels = np.unique(amp)
    if lay.n_slip and levels.size < 2:
        raise InputError(
            f"{src}: rows {table.rows[0]}–{table.rows[-1]}, column amplitude_mm: one amplitude "
            f"only ({levels[0]:g} mm); slip elements model the amplitude dependence and need "
            "test points at two or more amplitudes (or fit with --slip 0)")
    if len(table) < lay.size:
        raise InputError(
            f"{src}: {len(table)} test point(s) (rows {table.rows[0]}–{table.rows[-1]}, columns "
            f"stiffness_n_per_mm, loss_angle_deg) for {lay.size} model parameters; give at "
            "least as many points as parameters, or fewer Maxwell/slip elements")
    if table.preload_n is not None and np.ptp(table.preload_n) > max(
            1.0, 0.02 * float(np.max(np.abs(table.preload_n)))):
        vals = ", ".join(f"{v:.4g}" for v in np.unique(np.round(table.preload_n, 1))[:6])
        raise InputError(f"{src}: column preload_n: several preloads ({vals} N); one parameter "
                         "set is fitted per preload: select one preload's rows (--preload)")


def _prune(model: MountAxisModel, table: TestTable) -> tuple[MountAxisModel, list[str]]:
    """Drop elements whose largest contribution over the tested band and amplitudes is below
    1e-5 of the median |K*| (what NNLS and the bounds left at their floor)."""
    tol = 1e-5 * float(np.median(table.stiffness_n_per_mm))
    wmax = 2 * np.pi * float(table.frequency_hz.max())
    pruned = []
    c = model.damping_n_s_per_mm
    if wmax * c < tol:
        if c > 0:
            pruned.append(f"viscous damping {c:.3g} N·s/mm")
        c = 0.0
    mx = []
    for i, (k, ci) in enumerate(model.maxwell):
        tau = ci / k
        if k * min(1.0, wmax * tau) < tol:
            pruned.append(f"Maxwell branch {i + 1} ({k:.3g} N/mm, {ci:.3g} N·s/mm)")
        else:
            mx.append((k, ci))
    sl = []
    for j, (k, f) in enumerate(model.slip):
        if k < tol:
            pruned.append(f"slip element {j + 1} ({k:.3g} N/mm, {f:.3g} N)")
        else:
            sl.append((k, f))
    return MountAxisModel(model.static_rate_n_per_mm, c, tuple(mx), tuple(sl), model.hydro), \
        pruned


def prediction_rows(model: MountAxisModel, table: TestTable, *, simulate: bool = True,
                    heldout: np.ndarray | None = None) -> list[dict]:
    """Per test row: data, model (closed form) and simulated (virtual rig) |K*| and δ, errors,
    loop energy against π K″ A²."""
    Kf = model.harmonic_stiffness(table.frequency_hz, table.amplitude_mm)
    out = []
    for i in range(len(table)):
        row = {"row": int(table.rows[i]), "source": table.row_sources[i] if table.row_sources
               else table.source,
               "frequency_hz": float(table.frequency_hz[i]),
               "amplitude_mm": float(table.amplitude_mm[i]),
               "test_stiffness_n_per_mm": float(table.stiffness_n_per_mm[i]),
               "test_loss_angle_deg": float(table.loss_angle_deg[i]),
               "fit_stiffness_n_per_mm": float(abs(Kf[i])),
               "fit_loss_angle_deg": float(np.degrees(np.angle(Kf[i]))),
               "heldout": bool(heldout[i]) if heldout is not None else False}
        ks, ds = row["fit_stiffness_n_per_mm"], row["fit_loss_angle_deg"]
        if simulate:
            r = sine_test(model, table.frequency_hz[i], table.amplitude_mm[i],
                          steps_per_cycle=256, measure_cycles=2)
            ks, ds = r.stiffness_n_per_mm, r.loss_angle_deg
            row.update(sim_stiffness_n_per_mm=ks, sim_loss_angle_deg=ds,
                       loop_energy_n_mm=r.loop_energy_n_mm,
                       harmonic_energy_n_mm=r.harmonic_energy_n_mm)
        row["stiffness_error_pct"] = 100.0 * (ks / row["test_stiffness_n_per_mm"] - 1.0)
        row["loss_angle_error_deg"] = ds - row["test_loss_angle_deg"]
        out.append(row)
    return out


def fit_errors(rows: list[dict]) -> dict:
    """RMS and worst |K*| [%] and δ [deg] errors, overall and per amplitude level."""
    def summary(rs):
        ek = np.array([r["stiffness_error_pct"] for r in rs])
        ed = np.array([r["loss_angle_error_deg"] for r in rs])
        return {"points": len(rs),
                "rms_stiffness_error_pct": float(np.sqrt(np.mean(ek**2))),
                "worst_stiffness_error_pct": float(ek[np.argmax(np.abs(ek))]),
                "rms_loss_angle_error_deg": float(np.sqrt(np.mean(ed**2))),
                "worst_loss_angle_error_deg": float(ed[np.argmax(np.abs(ed))])}

    if not rows:
        return {}
    lev = amplitude_groups(np.array([r["amplitude_mm"] for r in rows]))
    per = []
    for a in np.unique(lev):
        rs = [r for r, la in zip(rows, lev, strict=True) if la == a]
        per.append({"amplitude_mm": float(a), **summary(rs)})
    return {"overall": summary(rows), "per_amplitude": per}


def fit_mount(table: TestTable, *, n_maxwell: int = 3, n_slip: int = 0, hydro: bool = False,
              static_rate_n_per_mm: float | None = None,
              holdout_amplitude_mm: float | None = None, simulate: bool = True,
              axis: str = "z") -> FitResult:
    """Fit a mount-axis model to a test table (see the module docstring).

    Parameters
    ----------
    table : TestTable
    n_maxwell, n_slip : int       numbers of Maxwell branches and slip elements
    hydro : bool                  fit a hydro (fluid column) branch too
    static_rate_n_per_mm : float, optional [N/mm]  fix the static rate (from a quasi-static
        test) instead of fitting it
    holdout_amplitude_mm : float, optional [mm]  leave this amplitude level out of the fit and
        report the model's prediction of it
    simulate : bool               check every row on the virtual rig (the report's errors)
    axis : str                    recorded in the report

    Raises
    ------
    InputError
        One amplitude with slip elements, fewer points than parameters, several preloads,
        an unknown held-out amplitude.
    """
    lay = _Layout(None if static_rate_n_per_mm is None else float(static_rate_n_per_mm),
                  int(n_maxwell), int(n_slip), bool(hydro))
    levels_all = amplitude_groups(table.amplitude_mm)
    held = np.zeros(len(table), bool)
    if holdout_amplitude_mm is not None:
        lv = np.unique(levels_all)
        j = int(np.argmin(np.abs(np.log(lv / float(holdout_amplitude_mm)))))
        if abs(lv[j] / float(holdout_amplitude_mm) - 1) > AMPLITUDE_TOLERANCE:
            raise InputError(f"{table.source}: column amplitude_mm: no rows at the held-out "
                             f"amplitude {holdout_amplitude_mm:g} mm (levels: "
                             f"{', '.join(f'{a:g}' for a in lv)} mm)")
        held = levels_all == lv[j]
    train = table.subset(~held)
    amp = amplitude_groups(train.amplitude_mm)
    _check(train, lay, amp)
    amp_t = train.amplitude_mm
    theta0 = _seed(train, lay, amp_t)
    lo, hi, theta0 = _bounds(train, lay, amp_t, theta0)
    Kd = train.complex_stiffness
    scale = np.abs(Kd)

    def resid(theta):
        m = lay.model(theta)
        r = (m.harmonic_stiffness(train.frequency_hz, amp_t) - Kd) / scale
        return np.concatenate([r.real, r.imag])

    sol = least_squares(resid, theta0, bounds=(lo, hi), method="trf", x_scale=1.0,
                        xtol=1e-12, ftol=1e-12, gtol=1e-12, max_nfev=400 * lay.size)
    model, pruned = _prune(lay.model(sol.x), train)
    rows = prediction_rows(model, table, simulate=simulate, heldout=held)
    fit_rows = [r for r in rows if not r["heldout"]]
    held_rows = [r for r in rows if r["heldout"]]
    report = {
        "kind": "mount_fit",
        "version": __version__,
        "source": table.source,
        "axis": axis,
        "options": {"maxwell": lay.n_maxwell, "slip": lay.n_slip, "hydro": lay.hydro,
                    "static_rate_n_per_mm": lay.fixed_k,
                    "holdout_amplitude_mm": holdout_amplitude_mm},
        "method": "NNLS seed at log-spaced relaxation times / slip deflections (and a fluid "
                  "grid), then bounded least squares on the relative complex stiffness; errors "
                  + ("from the virtual bushing rig (time-domain sine test, first harmonic)"
                     if simulate else "from the closed-form first harmonic"),
        "parameters": {"static_rate_n_per_mm": model.static_rate_n_per_mm,
                       "damping_n_s_per_mm": model.damping_n_s_per_mm, **model.to_tables()},
        "relaxation_times_ms": [1e3 * c / k for k, c in model.maxwell],
        "slip_deflections_mm": [f / k for k, f in model.slip],
        "fluid_natural_frequency_hz": (None if model.hydro is None else float(
            math.sqrt(model.hydro[0] / MM / model.hydro[1]) / (2 * math.pi))),
        "pruned": pruned,
        "optimizer": {"success": bool(sol.success), "message": str(sol.message),
                      "evaluations": int(sol.nfev), "cost": float(sol.cost)},
        "points": len(table), "fitted_points": len(fit_rows),
        "amplitudes_mm": [float(a) for a in np.unique(levels_all)],
        "rows": rows,
        "errors": fit_errors(fit_rows),
        "heldout_errors": fit_errors(held_rows) if held_rows else None,
    }
    return FitResult(model=model, report=report)
