"""Linear equivalents of a powertrain with dynamic mounts: for modal analysis (the storage
stiffness Re K*(ω) at each mode's own frequency, iterated) and for the integrator's sub-step
rule (the high-frequency rate).

An axis with Maxwell, slip or hydro elements is replaced by a linear spring and dashpot:

* at frequency f: ``k = Re K*(2πf)``, ``c = Im K*(2πf)/(2πf)`` (every slider stuck, no decoupler
  gap: the small-motion limit a modal analysis describes);
* at high frequency: ``k = k_s + Σk_i + Σk_j + k_h``, the instantaneous stiffness of the axis.

An axis with a force–deflection curve is linearised at zero deflection (its curve is replaced
by the slope there) in these equivalents; the static equilibrium of the shake keeps the curve.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from vmast.config.powertrain import PowertrainConfig
from vmast.mounts.model import AXES, MountAxisModel, axis_model, dynamic_axes

__all__ = ["equivalent_powertrain", "high_frequency_powertrain", "dynamic_modes",
           "DynamicModalResult", "MODAL_NOTE"]

MODAL_NOTE = ("dynamic mounts: each mode uses the storage stiffness Re K*(ω) and the "
              "equivalent damping Im K*(ω)/ω of its dynamic mount axes at its own natural "
              "frequency, iterated to convergence (sliders stuck, no decoupler gap)")


def _replace(powertrain: PowertrainConfig, rates) -> PowertrainConfig:
    """A copy with the given axes' (k [N/mm], c [N·s/mm]) and without their dynamic tables."""
    mounts = {}
    for name, b in powertrain.mounts.items():
        axes = rates.get(name)
        if not axes:
            mounts[name] = b
            continue
        curve = dict(b.curve)
        upd: dict = {}
        km = getattr(b, "stiffness_matrix_n_per_mm", None)
        cm = getattr(b, "damping_matrix_n_s_per_mm", None)
        k = [list(r) for r in km] if km is not None else list(b.stiffness_n_per_mm)
        c = [list(r) for r in cm] if cm is not None else list(b.damping_n_s_per_mm)
        for a, (ka, ca) in axes.items():
            i = AXES.index(a)
            if km is not None:
                k[i][i] = float(ka)
            else:
                k[i] = float(ka)
            if cm is not None:
                c[i][i] = float(ca)
            else:
                c[i] = float(ca)
            curve.pop(a, None)
        upd["stiffness_matrix_n_per_mm" if km is not None else "stiffness_n_per_mm"] = \
            tuple(tuple(r) for r in k) if km is not None else tuple(k)
        upd["damping_matrix_n_s_per_mm" if cm is not None else "damping_n_s_per_mm"] = \
            tuple(tuple(r) for r in c) if cm is not None else tuple(c)
        upd.update(curve=curve, dynamic={a: v for a, v in b.dynamic.items() if a not in axes},
                   hydro={a: v for a, v in b.hydro.items() if a not in axes})
        mounts[name] = b.model_copy(update=upd)
    out = powertrain.model_copy(update={"mounts": mounts})
    out._source = powertrain.source
    return out


def _strip(powertrain: PowertrainConfig) -> PowertrainConfig:
    """A copy without dynamic and hydro tables (static springs, curves and dashpots kept)."""
    mounts = {n: b.model_copy(update={"dynamic": {}, "hydro": {}})
              for n, b in powertrain.mounts.items()}
    out = powertrain.model_copy(update={"mounts": mounts})
    out._source = powertrain.source
    return out


def _axis_models(powertrain: PowertrainConfig) -> dict[str, dict[str, MountAxisModel]]:
    return {m: {a: axis_model(powertrain.mounts[m], a) for a in axes}
            for m, axes in dynamic_axes(powertrain).items()}


def equivalent_powertrain(powertrain: PowertrainConfig, frequency_hz: float) -> PowertrainConfig:
    """The powertrain with every dynamic axis replaced by ``Re K*`` and ``Im K*/ω`` at
    ``frequency_hz`` [Hz]."""
    w = 2 * math.pi * float(frequency_hz)
    rates = {}
    for m, axes in _axis_models(powertrain).items():
        rates[m] = {}
        for a, model in axes.items():
            K = complex(model.complex_stiffness(frequency_hz))
            rates[m][a] = (max(K.real, 0.0), max(K.imag / w, 0.0) if w > 0 else 0.0)
    return _replace(powertrain, rates)


def high_frequency_powertrain(powertrain: PowertrainConfig) -> PowertrainConfig:
    """The powertrain with every dynamic axis at its high-frequency rate ``k + Σk_i + Σk_j +
    k_h`` (and its viscous damping plus the Maxwell dashpots' high-frequency limit 0)."""
    rates = {m: {a: (model.high_frequency_rate_n_per_mm(), model.damping_n_s_per_mm)
                 for a, model in axes.items()}
             for m, axes in _axis_models(powertrain).items()}
    return _replace(powertrain, rates)


def fluid_rate(powertrain: PowertrainConfig) -> float:
    """Largest eigenvalue magnitude [1/s] of the fluid columns on their own (``√(k_h/m_h)``,
    ``c_h/m_h``), for the sub-step rule; 0 without hydro branches."""
    lam = 0.0
    for axes in _axis_models(powertrain).values():
        for model in axes.values():
            if model.hydro is not None:
                kh, mh, ch, _g = model.hydro
                lam = max(lam, math.sqrt(kh * 1e3 / mh), ch * 1e3 / mh)
    return lam


@dataclass(frozen=True, eq=False)
class DynamicModalResult:
    """Modes of a powertrain with dynamic mounts: a :class:`vmast.shaking.modal.ModalResult`
    whose mode j is that of the linear equivalent at its own frequency f_j, with how it was
    found (``dynamic``: the note, per-mode iterations, convergence)."""

    result: object
    dynamic: dict = field(default_factory=dict)

    def __getattr__(self, name):
        return getattr(self.result, name)

    def to_dict(self) -> dict:
        d = self.result.to_dict()
        d["mount_stiffness"] = self.dynamic
        return d


def dynamic_modes(powertrain: PowertrainConfig, *, rtol: float = 1e-7,
                  max_iterations: int = 50) -> DynamicModalResult:
    """Modes with the dynamic mounts' storage stiffness at each mode's frequency, iterated.

    For mode j (in ascending order): start from the modes at the static rates, then repeat
    ``f_j ← f_j(Re K*(2π f_j))`` until it changes by less than ``rtol`` relative; mode j's shape,
    energy distribution and damping are those of the equivalent at the converged f_j.
    """
    from vmast.shaking.modal import ModalResult, modes

    static = modes(_strip(powertrain))  # the static springs as they are: the equilibrium
    base = equivalent_powertrain(powertrain, 1e-9)   # ω → 0: static rates, no dashpot share
    start = modes(base)
    n = len(start.frequencies_hz)
    per_mode = []
    results = []
    for j in range(n):
        f = float(start.frequencies_hz[j])
        hist = [f]
        res = start
        converged = False
        for _ in range(max_iterations):
            res = modes(equivalent_powertrain(powertrain, f))
            f_new = float(res.frequencies_hz[j])
            hist.append(f_new)
            if abs(f_new - f) <= rtol * max(f, 1e-12):
                f = f_new
                converged = True
                break
            f = f_new
        results.append(res)
        per_mode.append({"mode": j + 1, "frequency_hz": f, "iterations": len(hist) - 1,
                         "converged": converged, "static_rate_frequency_hz":
                             float(start.frequencies_hz[j]),
                         "history_hz": hist})
    freq = np.array([r.frequencies_hz[j] for j, r in enumerate(results)])
    order = np.argsort(freq, kind="stable")
    pick = [(results[j], j) for j in order]
    shapes = np.column_stack([r.shapes[:, j] for r, j in pick])
    energy = np.vstack([r.energy_percent[j] for r, j in pick])
    zeta = np.array([r.damping_ratio[j] for r, j in pick])
    ang = np.array([r.tra_angle_deg[j] for r, j in pick])
    rot_share = energy[:, 3:].sum(axis=1)
    cand = [j for j in range(n) if rot_share[j] >= 50.0] or list(range(n))
    closest = min(cand, key=lambda j: ang[j])
    merged = ModalResult(
        frequencies_hz=freq[order], shapes=shapes, energy_percent=energy, damping_ratio=zeta,
        torque_roll_axis=start.torque_roll_axis, tra_angle_deg=ang,
        tra_closest_mode=int(closest), equilibrium=static.equilibrium,
        stiffness_asymmetry=max(float(r.stiffness_asymmetry) for r in results),
        name=powertrain.name)
    info = {"method": MODAL_NOTE, "dynamic_axes": dynamic_axes(powertrain),
            "modes": [per_mode[j] for j in order],
            "converged": all(p["converged"] for p in per_mode)}
    return DynamicModalResult(result=merged, dynamic=info)
