"""Fatigue settings: the exponent, reference, measure, residue rule and gate that every
fatigue number depends on, kept together and stored with each result."""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, fields
from typing import Any

from vmast.errors import ConfigError

__all__ = ["FatigueSettings", "MEASURES", "RESIDUES"]

MEASURES = ("range", "amplitude")
RESIDUES = ("half", "repeat")


def _number(name: str, value: Any) -> float:
    if isinstance(value, bool) or isinstance(value, str) or not hasattr(value, "__float__"):
        raise ConfigError(f"fatigue setting {name} must be a number, got {value!r}")
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise ConfigError(f"fatigue setting {name} must be a number, got {value!r}") from None
    if not math.isfinite(v):
        raise ConfigError(f"fatigue setting {name} must be finite, got {value!r}")
    return v


@dataclass(frozen=True)
class FatigueSettings:
    """How a pseudo-damage ("fatigue number") is computed.

    ``D = Σ n_j · (S_j / ref)^k`` over the rainflow cycles, ``S_j`` the range
    (``measure="range"``) or the amplitude = range / 2 (``measure="amplitude"``),
    ``n_j`` = ½ for half cycles.

    Parameters
    ----------
    k : float, optional [-]
        S–N (Basquin / Wöhler) slope exponent, > 0. Default 5. Typical values: 3 for welded
        steel joints, about 5–8 for notched components, up to 10–12 for smooth steel; use the
        value of the component's own S–N curve when there is one.
    ref : float, optional [units of the signal, e.g. N or N·mm]
        Reference range / amplitude that makes ``D`` dimensionless, > 0. Default 1.
    measure : {"range", "amplitude"}, optional
        Default ``"range"``.
    residue : {"half", "repeat"}, optional
        Residue rule of the rainflow count (ASTM E1049-85 §5.4.4 half cycles, or §5.4.5
        repeating history). Default ``"half"``.
    gate : float, optional [units of the signal]
        Hysteresis gate, >= 0: excursions smaller than it are not counted. Default 0.

    Raises
    ------
    ConfigError
        Naming the setting and the bad value.
    """

    k: float = 5.0
    ref: float = 1.0
    measure: str = "range"
    residue: str = "half"
    gate: float = 0.0

    def __post_init__(self) -> None:
        k = _number("k", self.k)
        if k <= 0.0:
            raise ConfigError(f"fatigue setting k (S-N exponent) must be > 0, got {self.k!r}")
        ref = _number("ref", self.ref)
        if ref <= 0.0:
            raise ConfigError(f"fatigue setting ref (reference range) must be > 0, got {self.ref!r}")
        gate = _number("gate", self.gate)
        if gate < 0.0:
            raise ConfigError(f"fatigue setting gate must be >= 0, got {self.gate!r}")
        if self.measure not in MEASURES:
            raise ConfigError(f"fatigue setting measure must be one of "
                              f"{', '.join(map(repr, MEASURES))}, got {self.measure!r}")
        if self.residue not in RESIDUES:
            raise ConfigError(f"fatigue setting residue must be one of "
                              f"{', '.join(map(repr, RESIDUES))}, got {self.residue!r}")
        object.__setattr__(self, "k", k)
        object.__setattr__(self, "ref", ref)
        object.__setattr__(self, "gate", gate)

    def to_dict(self) -> dict[str, Any]:
        """JSON-able dict ``{"k", "ref", "measure", "residue", "gate"}``."""
        return asdict(self)

    @classmethod
    def from_dict(cls, d: dict[str, Any] | None) -> FatigueSettings:
        """Settings from a dict (e.g. the API's JSON); unknown keys are an error."""
        if d is None:
            return cls()
        if isinstance(d, FatigueSettings):
            return d
        if not isinstance(d, dict):
            raise ConfigError(f"fatigue settings must be a mapping, got {type(d).__name__}")
        known = {f.name for f in fields(cls)}
        extra = sorted(set(d) - known)
        if extra:
            raise ConfigError(f"unknown fatigue setting(s) {', '.join(map(repr, extra))}; "
                              f"known: {', '.join(sorted(known))}")
        return cls(**d)

    def describe(self, units: str = "") -> str:
        """One line, e.g. ``"k=5, ref=1 N, range, residue half, gate 0 N"``."""
        u = f" {units}" if units else ""
        return (f"k={self.k:g}, ref={self.ref:g}{u}, {self.measure}, residue {self.residue}, "
                f"gate {self.gate:g}{u}")


def as_settings(settings: FatigueSettings | dict | None) -> FatigueSettings:
    """Accept settings, a dict of them, or None (defaults)."""
    return FatigueSettings.from_dict(settings) if not isinstance(settings, FatigueSettings) \
        else settings
