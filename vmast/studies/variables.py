"""Design variables: numeric values of the powertrain file addressed by a dotted path.

``mounts.A.stiffness_n_per_mm[2]`` is the third value of the list ``stiffness_n_per_mm`` of
table ``mounts.A``; ``mass_kg`` a top-level value; ``mounts.A.curve.z.force_n[3]`` one point
of a force–deflection curve. The path works on the parsed TOML dict, so any numeric value
the file holds (also keys added by later model extensions, such as mount orientation angles)
can be a variable; a path that does not exist or does not lead to a number is refused naming
the path and what is there instead.
"""

from __future__ import annotations

import copy
import math
import re
from dataclasses import dataclass
from typing import Any

from vmast.errors import ConfigError

__all__ = ["parse_path", "get_value", "set_value", "Variable", "apply_design"]

_KEY = r"[A-Za-z_][A-Za-z0-9_\-]*"
_PATH_RE = re.compile(rf"^{_KEY}(?:\.{_KEY}|\[\d+\])*$")
_PART_RE = re.compile(rf"\.?({_KEY})|\[(\d+)\]")


def parse_path(path: str, *, where: str = "path") -> tuple[str | int, ...]:
    """``"mounts.A.stiffness_n_per_mm[2]"`` → ``("mounts", "A", "stiffness_n_per_mm", 2)``."""
    if not isinstance(path, str) or not _PATH_RE.match(path):
        raise ConfigError(f"{where} = {path!r}: not a value path (dotted keys with list "
                          "indices, e.g. \"mounts.A.stiffness_n_per_mm[2]\")")
    parts: list[str | int] = []
    for m in _PART_RE.finditer(path):
        parts.append(m.group(1) if m.group(1) is not None else int(m.group(2)))
    return tuple(parts)


def _describe(v: Any) -> str:
    if isinstance(v, dict):
        return f"a table (keys {', '.join(map(str, v)) or 'none'})"
    if isinstance(v, list):
        return f"a list of {len(v)} values"
    if isinstance(v, bool):
        return f"a boolean ({v!r})"
    return f"{type(v).__name__} {v!r}"


def _walk(data: dict, parts: tuple[str | int, ...], path: str, where: str, source: str):
    cur: Any = data
    done = ""
    for p in parts[:-1]:
        cur = _step(cur, p, done, path, where, source)
        done = f"{done}[{p}]" if isinstance(p, int) else (f"{done}.{p}" if done else p)
    return cur, done


def _step(cur: Any, p: str | int, done: str, path: str, where: str, source: str) -> Any:
    here = done or "the top level"
    if isinstance(p, int):
        if not isinstance(cur, list):
            raise ConfigError(f"{where} = {path!r}: {source} has no list at {here} "
                              f"(it is {_describe(cur)})")
        if p >= len(cur):
            raise ConfigError(f"{where} = {path!r}: index [{p}] is out of range: {source} "
                              f"{here} has {len(cur)} values")
        return cur[p]
    if not isinstance(cur, dict):
        raise ConfigError(f"{where} = {path!r}: {source} {here} is {_describe(cur)}, "
                          f"not a table with key {p!r}")
    if p not in cur:
        raise ConfigError(f"{where} = {path!r}: {source} has no key {p!r} in {here} "
                          f"(keys there: {', '.join(map(str, cur)) or 'none'})")
    return cur[p]


def get_value(data: dict, path: str, *, where: str = "path",
              source: str = "the powertrain") -> float:
    """The number at ``path``; :class:`ConfigError` naming the path if absent or not numeric."""
    parts = parse_path(path, where=where)
    parent, done = _walk(data, parts, path, where, source)
    v = _step(parent, parts[-1], done, path, where, source)
    if isinstance(v, bool) or not isinstance(v, (int, float)):
        raise ConfigError(f"{where} = {path!r}: {source} holds {_describe(v)} there, "
                          "not a number")
    if not math.isfinite(v):
        raise ConfigError(f"{where} = {path!r}: {source} holds {v!r} there, not a finite number")
    return float(v)


def set_value(data: dict, path: str, value: float) -> None:
    """Set the number at ``path`` (checked by :func:`get_value` beforehand) in place."""
    parts = parse_path(path)
    parent, _ = _walk(data, parts, path, "path", "the powertrain")
    parent[parts[-1]] = float(value)


@dataclass(frozen=True)
class Variable:
    """One design variable: its path, range, scale, linked paths and baseline values."""

    path: str
    min: float
    max: float
    scale: str  # "linear" | "log"
    link: tuple[str, ...]
    baseline: float
    link_baselines: tuple[float, ...]

    def from_unit(self, u: float) -> float:
        """The value at position u ∈ [0, 1] of the range (log-uniform for scale = "log")."""
        u = min(max(float(u), 0.0), 1.0)
        if self.scale == "log":
            lo, hi = math.log(self.min), math.log(self.max)
            return float(math.exp(lo + u * (hi - lo)))
        return float(self.min + u * (self.max - self.min))

    def to_unit(self, v: float) -> float:
        if self.scale == "log":
            lo, hi = math.log(self.min), math.log(self.max)
            return (math.log(v) - lo) / (hi - lo)
        return (v - self.min) / (self.max - self.min)

    def to_dict(self) -> dict:
        return {"path": self.path, "min": self.min, "max": self.max, "scale": self.scale,
                "link": list(self.link), "baseline": self.baseline}


def apply_design(base: dict, variables: list[Variable], values: list[float]) -> dict:
    """A copy of the powertrain dict with the variables set to ``values`` and each variable's
    linked values scaled by the same factor (value / baseline)."""
    data = copy.deepcopy(base)
    for var, v in zip(variables, values, strict=True):
        set_value(data, var.path, v)
        if var.link:
            f = v / var.baseline
            for p, b in zip(var.link, var.link_baselines, strict=True):
                set_value(data, p, b * f)
    return data
