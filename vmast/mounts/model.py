"""One mount axis as a model: static rate, viscous damping, Maxwell branches, slip elements and a
hydro branch, with its analytic complex stiffness and its packing for the compiled elements.

Units: the fields are in the boundary units (N/mm, N·s/mm, N, kg, mm); :meth:`MountAxisModel.packed`
gives the SI arrays of :mod:`vmast.mounts.elements`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from vmast.config.dynamic import DynamicAxisConfig, HydroAxisConfig
from vmast.config.powertrain import BushingConfig, PowertrainConfig
from vmast.errors import ConfigError
from vmast.mounts.elements import GAP_SMOOTHING

__all__ = ["MountAxisModel", "AXES", "axis_model", "mount_axis", "dynamic_axes",
           "describe_dynamic", "jenkins_harmonic"]

AXES = ("x", "y", "z")
MM = 1e-3


@dataclass(frozen=True)
class MountAxisModel:
    """The force law of one mount axis.

    Attributes
    ----------
    static_rate_n_per_mm : float [N/mm]
        Linear static spring k (for a curve axis: its slope at zero deflection).
    damping_n_s_per_mm : float [N·s/mm]
        Viscous dashpot c.
    maxwell : tuple of (k_i [N/mm], c_i [N·s/mm])
    slip : tuple of (k_j [N/mm], f_j [N])
    hydro : (k_h [N/mm], m_h [kg], c_h [N·s/mm], gap [mm]) or None
    """

    static_rate_n_per_mm: float = 0.0
    damping_n_s_per_mm: float = 0.0
    maxwell: tuple[tuple[float, float], ...] = ()
    slip: tuple[tuple[float, float], ...] = ()
    hydro: tuple[float, float, float, float] | None = None

    @property
    def is_dynamic(self) -> bool:
        return bool(self.maxwell or self.slip or self.hydro)

    def complex_stiffness(self, frequency_hz) -> np.ndarray:
        """``K*(ω) = k + iωc + Σ k_i iωτ_i/(1 + iωτ_i) + Σ k_j + K_h*(ω)`` [N/mm] for small
        harmonic motion (every slider stuck, no decoupler gap)."""
        w = 2.0 * np.pi * np.asarray(frequency_hz, float)
        K = self.static_rate_n_per_mm + 1j * w * self.damping_n_s_per_mm * np.ones_like(w)
        for k, c in self.maxwell:
            tau = c / k
            K = K + k * (1j * w * tau) / (1.0 + 1j * w * tau)
        for k, _f in self.slip:
            K = K + k
        if self.hydro is not None:
            kh, mh, ch, _g = self.hydro
            # m_h [kg] with k in N/mm: m ω² [kg/s²] = [N/m] → /1000 for N/mm
            mw2 = mh * w * w * MM
            K = K + kh * (-mw2 + 1j * w * ch) / (kh - mw2 + 1j * w * ch)
        return K

    def harmonic_stiffness(self, frequency_hz, amplitude_mm) -> np.ndarray:
        """Steady-state first-harmonic ``K*`` [N/mm] of the sine test ``x = A sin ωt``.

        Exact for this model without a decoupler gap: the branches are in parallel and see
        the same prescribed x, the linear ones contribute :meth:`complex_stiffness`, each slip
        element its describing function (elastic–perfectly plastic: ``k`` while ``kA ≤ f``,
        else ``K′ = (k/π)(β − ½ sin 2β)``, ``K″ = (4f/πA)(1 − f/kA)``, ``cos β = 1 − 2f/kA``).
        The virtual rig (:mod:`vmast.mounts.rig`) simulates the same test in the time domain.
        """
        f = np.asarray(frequency_hz, float)
        A = np.broadcast_to(np.asarray(amplitude_mm, float), f.shape)
        K = self.complex_stiffness(f)
        for k, fj in self.slip:
            K = K - k + jenkins_harmonic(k, fj, A)
        return K

    def high_frequency_rate_n_per_mm(self) -> float:
        """``k + Σk_i + Σk_j + k_h`` [N/mm]: the axis's instantaneous stiffness (the rate the
        automatic sub-step rule must use)."""
        return (self.static_rate_n_per_mm + sum(k for k, _ in self.maxwell)
                + sum(k for k, _ in self.slip) + (self.hydro[0] if self.hydro else 0.0))

    def counts(self) -> tuple[int, int, int]:
        return len(self.maxwell), len(self.slip), int(self.hydro is not None)

    def packed(self) -> np.ndarray:
        """The SI parameter slice of :mod:`vmast.mounts.elements` (Maxwell, slip, hydro)."""
        p: list[float] = []
        for k, c in self.maxwell:
            p += [k / MM, c / k]
        for k, f in self.slip:
            p += [k / MM, f]
        if self.hydro is not None:
            kh, mh, ch, g = self.hydro
            p += [kh / MM, mh, ch / MM, g * MM, GAP_SMOOTHING * g * MM]
        return np.array(p, float)

    def fluid_decay_rate(self) -> float:
        """Slowest decay rate [1/s] of the free fluid column (0 without a hydro branch)."""
        if self.hydro is None:
            return 0.0
        kh, mh, ch, _g = self.hydro
        k, c = kh / MM, ch / MM
        disc = c * c - 4.0 * mh * k
        if disc < 0.0:
            return c / (2.0 * mh)
        return (c - math.sqrt(disc)) / (2.0 * mh) if c > 0 else 0.0

    def to_tables(self) -> dict:
        """The ``dynamic`` and ``hydro`` tables of this axis (TOML/JSON form, boundary units)."""
        out: dict = {}
        if self.maxwell or self.slip:
            out["dynamic"] = {}
            if self.maxwell:
                out["dynamic"]["maxwell"] = [
                    {"stiffness_n_per_mm": float(k), "damping_n_s_per_mm": float(c)}
                    for k, c in self.maxwell]
            if self.slip:
                out["dynamic"]["slip"] = [
                    {"stiffness_n_per_mm": float(k), "max_force_n": float(f)}
                    for k, f in self.slip]
        if self.hydro is not None:
            kh, mh, ch, g = self.hydro
            out["hydro"] = {"stiffness_n_per_mm": float(kh), "mass_kg": float(mh),
                            "damping_n_s_per_mm": float(ch), "decoupler_gap_mm": float(g)}
        return out

    @classmethod
    def from_tables(cls, *, static_rate_n_per_mm: float = 0.0, damping_n_s_per_mm: float = 0.0,
                    dynamic: DynamicAxisConfig | None = None,
                    hydro: HydroAxisConfig | None = None) -> MountAxisModel:
        mx = tuple((b.stiffness_n_per_mm, b.damping_n_s_per_mm)
                   for b in (dynamic.maxwell if dynamic else []))
        sl = tuple((e.stiffness_n_per_mm, e.max_force_n) for e in (dynamic.slip if dynamic else []))
        hy = None if hydro is None else (hydro.stiffness_n_per_mm, hydro.mass_kg,
                                         hydro.damping_n_s_per_mm, hydro.decoupler_gap_mm)
        return cls(float(static_rate_n_per_mm), float(damping_n_s_per_mm), mx, sl, hy)


def jenkins_harmonic(k: float, f: float, amplitude_mm) -> np.ndarray:
    """First-harmonic stiffness [N/mm] of one Jenkins element (spring ``k`` [N/mm], slider
    ``f`` [N]) at sine amplitude ``amplitude_mm`` [mm] (see
    :meth:`MountAxisModel.harmonic_stiffness`)."""
    A = np.asarray(amplitude_mm, float)
    r = np.where(k * A > f, f / np.maximum(k * A, 1e-300), 1.0)   # f/(kA), ≤ 1 when sliding
    beta = np.arccos(np.clip(1.0 - 2.0 * r, -1.0, 1.0))
    re = k / np.pi * (beta - 0.5 * np.sin(2.0 * beta))
    im = 4.0 * f / (np.pi * np.maximum(A, 1e-300)) * (1.0 - r)
    return np.where(k * A > f, re + 1j * im, k + 0j)


def axis_model(bushing: BushingConfig, axis: str) -> MountAxisModel:
    """The model of ``axis`` ("x", "y" or "z" of the mount frame) of a bushing."""
    i = AXES.index(axis)
    k = bushing.stiffness_diagonal()[i]
    if axis in bushing.curve:
        from scipy.interpolate import PchipInterpolator

        c = bushing.curve[axis]
        d0, d1 = c.deflection_mm[0], c.deflection_mm[-1]
        k = float(PchipInterpolator(c.deflection_mm, c.force_n).derivative()(
            min(max(0.0, d0), d1)))
    return MountAxisModel.from_tables(static_rate_n_per_mm=k,
                                      damping_n_s_per_mm=bushing.damping_diagonal()[i],
                                      dynamic=bushing.dynamic.get(axis),
                                      hydro=bushing.hydro.get(axis))


def dynamic_axes(powertrain: PowertrainConfig) -> dict[str, list[str]]:
    """Per mount, the axes that carry dynamic or hydro elements (for reports and the job page)."""
    out: dict[str, list[str]] = {}
    for name, b in powertrain.mounts.items():
        axes = [a for a in AXES if axis_model(b, a).is_dynamic]
        if axes:
            out[name] = axes
    return out


def mount_axis(powertrain: PowertrainConfig, mount: str, axis: str) -> MountAxisModel:
    """:func:`axis_model` of ``powertrain.mounts[mount]``, with errors naming what is missing."""
    if mount not in powertrain.mounts:
        raise ConfigError(f"{powertrain.source or '<powertrain>'}: no mount {mount!r} "
                          f"(mounts: {', '.join(powertrain.mounts)})")
    if axis not in AXES:
        raise ConfigError(f"axis must be one of x, y, z, got {axis!r}")
    return axis_model(powertrain.mounts[mount], axis)



def describe_dynamic(powertrain: PowertrainConfig) -> dict[str, dict[str, str]]:
    """Per dynamic mount and axis a short description (``"2 Maxwell, 1 slip, hydro"``)."""
    out: dict[str, dict[str, str]] = {}
    for name, axes in dynamic_axes(powertrain).items():
        b = powertrain.mounts[name]
        out[name] = {}
        for a in axes:
            m = axis_model(b, a)
            parts = []
            if m.maxwell:
                parts.append(f"{len(m.maxwell)} Maxwell")
            if m.slip:
                parts.append(f"{len(m.slip)} slip")
            if m.hydro:
                parts.append("hydro" + (f" (gap {m.hydro[3]:g} mm)" if m.hydro[3] > 0 else ""))
            out[name][a] = ", ".join(parts)
    return out
