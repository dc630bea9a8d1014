"""The study file (TOML; ``docs/studies.md``): variables, sampling, objectives, constraints and
an optional optimisation, validated into a :class:`StudySpec`.

Every problem is one :class:`vmast.errors.ConfigError` naming the file, the key and the value
(``study.toml: study key variables[1].min = 4000.0: min must be below max (1000.0)``).
"""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Any, Literal

from pydantic import Field, ValidationInfo, field_validator, model_validator

from vmast.config._base import Finite, StrictModel, load_model
from vmast.errors import ConfigError
from vmast.studies.variables import parse_path

__all__ = ["StudySpec", "VariableSpec", "SamplingSpec", "ObjectiveSpec", "ConstraintSpec",
           "OptimiseSpec", "load_study", "DIRECTION_ALIASES", "OBJECTIVE_KINDS",
           "CONSTRAINT_KINDS"]

#: study direction names → the modal result's energy directions (``tra``: torque-roll axis)
DIRECTION_ALIASES = {"x": "x", "y": "y", "z": "z", "roll": "rx", "pitch": "ry", "yaw": "rz",
                     "rx": "rx", "ry": "ry", "rz": "rz", "tra": "tra"}
OBJECTIVE_KINDS = ("frequency", "decoupling", "tra_angle", "del")
CONSTRAINT_KINDS = ("frequency_band", "decoupling")


def _path(v: str) -> str:
    parse_path(v, where="path")
    return v


class VariableSpec(StrictModel):
    path: str
    min: Finite
    max: Finite
    scale: Literal["linear", "log"] = "linear"
    link: list[str] = []

    @field_validator("path")
    @classmethod
    def _p(cls, v: str) -> str:
        try:
            return _path(v)
        except ConfigError as e:
            raise ValueError(str(e).split(": ", 1)[1]) from None

    @field_validator("link")
    @classmethod
    def _l(cls, v: list[str]) -> list[str]:
        for p in v:
            try:
                _path(p)
            except ConfigError as e:
                raise ValueError(f"{p!r}: {str(e).split(': ', 1)[1]}") from None
        return v

    @field_validator("max")
    @classmethod
    def _range(cls, v: float, info: ValidationInfo) -> float:
        lo = info.data.get("min")
        if lo is not None and not lo < v:
            raise ValueError(f"must be above min = {lo!r}")
        return v

    @field_validator("scale")
    @classmethod
    def _scale(cls, v: str, info: ValidationInfo) -> str:
        lo = info.data.get("min")
        if v == "log" and lo is not None and lo <= 0:
            raise ValueError(f"a log scale needs a positive min (min = {lo!r})")
        return v


class SamplingSpec(StrictModel):
    method: Literal["grid", "lhs", "sobol"] = "lhs"
    points: int = Field(20, ge=1, le=1_000_000)


def _one_of(value: str, choices, what: str) -> str:
    """``value`` if it is one of ``choices``, else the validation error naming them."""
    if value not in choices:
        raise ValueError(f"unknown {what} (one of {', '.join(choices)})")
    return value


class ObjectiveSpec(StrictModel):
    """One minimised quantity. ``frequency``: |f_mode − target_hz| [Hz]; ``decoupling``:
    100 − kinetic energy [%] of a mode in ``direction`` (the mode most in that direction
    unless ``mode`` is given); ``tra_angle``: angle [deg] between the torque-roll axis and the
    rotation axis of ``mode`` (default the closest rotation mode); ``del``: the schedule's
    damage-equivalent load of ``channel``."""

    kind: str
    mode: int | None = Field(None, ge=1, le=6)
    target_hz: Finite | None = None
    direction: str | None = None
    channel: str | None = None

    @field_validator("kind")
    @classmethod
    def _kind(cls, v: str) -> str:
        return _one_of(v, OBJECTIVE_KINDS, "objective kind")

    @field_validator("direction")
    @classmethod
    def _dir(cls, v: str | None) -> str | None:
        return None if v is None else _one_of(v, DIRECTION_ALIASES, "direction")

    @model_validator(mode="after")
    def _needs(self) -> ObjectiveSpec:
        need = {"frequency": ("mode", "target_hz"), "decoupling": ("direction",),
                "tra_angle": (), "del": ("channel",)}[self.kind]
        for k in need:
            if getattr(self, k) is None:
                raise ValueError(f"a {self.kind} objective needs {k}")
        allowed = {"frequency": {"mode", "target_hz"}, "decoupling": {"mode", "direction"},
                   "tra_angle": {"mode"}, "del": {"channel"}}[self.kind]
        for k in ("mode", "target_hz", "direction", "channel"):
            if k not in allowed and getattr(self, k) is not None:
                raise ValueError(f"{k} is not used by a {self.kind} objective")
        return self

    @property
    def label(self) -> str:
        if self.kind == "frequency":
            return f"|f{self.mode} - {self.target_hz:g} Hz|"
        if self.kind == "decoupling":
            m = f" mode {self.mode}" if self.mode else ""
            return f"100 - decoupling {self.direction}{m}"
        if self.kind == "tra_angle":
            return f"TRA angle{f' mode {self.mode}' if self.mode else ''}"
        return f"DEL {self.channel}"

    @property
    def units(self) -> str:
        return {"frequency": "Hz", "decoupling": "%", "tra_angle": "deg", "del": "N"}[self.kind]


class ConstraintSpec(StrictModel):
    """``frequency_band``: the frequencies of ``modes`` (default all six) within
    [min_hz, max_hz]; ``decoupling``: a mode's kinetic energy in ``direction`` ≥ min_percent."""

    kind: str
    min_hz: Finite | None = None
    max_hz: Finite | None = None
    modes: list[Annotated[int, Field(ge=1, le=6)]] | None = None
    direction: str | None = None
    mode: int | None = Field(None, ge=1, le=6)
    min_percent: Finite | None = None

    @field_validator("kind")
    @classmethod
    def _kind(cls, v: str) -> str:
        return _one_of(v, CONSTRAINT_KINDS, "constraint kind")

    @field_validator("direction")
    @classmethod
    def _dir(cls, v: str | None) -> str | None:
        return None if v is None else _one_of(v, DIRECTION_ALIASES, "direction")

    @model_validator(mode="after")
    def _needs(self) -> ConstraintSpec:
        if self.kind == "frequency_band":
            if self.min_hz is None and self.max_hz is None:
                raise ValueError("a frequency_band constraint needs min_hz and/or max_hz")
            if self.min_hz is not None and self.max_hz is not None \
                    and not self.min_hz < self.max_hz:
                raise ValueError(f"min_hz ({self.min_hz!r}) must be below max_hz "
                                 f"({self.max_hz!r})")
            for k in ("direction", "mode", "min_percent"):
                if getattr(self, k) is not None:
                    raise ValueError(f"{k} is not used by a frequency_band constraint")
        else:
            if self.direction is None or self.min_percent is None:
                raise ValueError("a decoupling constraint needs direction and min_percent")
            for k in ("min_hz", "max_hz", "modes"):
                if getattr(self, k) is not None:
                    raise ValueError(f"{k} is not used by a decoupling constraint")
        return self

    @property
    def label(self) -> str:
        if self.kind == "frequency_band":
            lo = "" if self.min_hz is None else f"{self.min_hz:g}"
            hi = "" if self.max_hz is None else f"{self.max_hz:g}"
            which = "all modes" if not self.modes else \
                "modes " + ",".join(map(str, self.modes))
            return f"{which} in [{lo}, {hi}] Hz"
        m = f" mode {self.mode}" if self.mode else ""
        return f"decoupling {self.direction}{m} >= {self.min_percent:g} %"


class OptimiseSpec(StrictModel):
    method: Literal["differential_evolution", "nsga2"] = "differential_evolution"
    generations: int = Field(30, ge=1, le=100_000)
    population: int = Field(20, ge=4, le=100_000)


class FatigueSpec(StrictModel):
    """Rainflow / pseudo-damage settings of the DEL objectives (``vmast.fatigue``)."""

    k: Finite = Field(5.0, gt=0)
    ref: Finite = Field(1.0, gt=0)
    measure: Literal["range", "amplitude"] = "range"
    residue: Literal["half", "repeat"] = "half"
    gate: Finite = Field(0.0, ge=0)


class ShakingSpec(StrictModel):
    """How stage 2 shakes each design (``vmast.shaking.shake``)."""

    method: str = "accurate"
    init: str = "static"
    preset: str | None = None  # drive-file preset when no parameters file is given

    @field_validator("method")
    @classmethod
    def _m(cls, v: str) -> str:
        from vmast.shaking.simulate import METHODS
        if v not in METHODS:
            raise ValueError(f"must be one of {', '.join(METHODS)}")
        return v

    @field_validator("init")
    @classmethod
    def _i(cls, v: str) -> str:
        from vmast.shaking.simulate import INITS
        if v not in INITS:
            raise ValueError(f"must be one of {', '.join(INITS)}")
        return v


class StudySpec(StrictModel):
    name: str = ""
    powertrain: str | int | None = None
    seed: int = 0
    variables: list[VariableSpec]
    sampling: SamplingSpec = SamplingSpec()
    objectives: list[ObjectiveSpec]
    constraints: list[ConstraintSpec] = []
    optimise: OptimiseSpec | None = None
    fatigue: FatigueSpec = FatigueSpec()
    shaking: ShakingSpec = ShakingSpec()

    @field_validator("variables")
    @classmethod
    def _vars(cls, v: list[VariableSpec]) -> list[VariableSpec]:
        if not v:
            raise ValueError("at least one variable is needed")
        seen: dict[str, int] = {}
        for i, var in enumerate(v):
            for p in (var.path, *var.link):
                if p in seen:
                    raise ValueError(f"path {p!r} of variables[{i}] is already set by "
                                     f"variables[{seen[p]}]")
                seen[p] = i
        return v

    @field_validator("objectives")
    @classmethod
    def _objs(cls, v: list[ObjectiveSpec]) -> list[ObjectiveSpec]:
        if not v:
            raise ValueError("at least one objective is needed")
        return v

    @model_validator(mode="after")
    def _opt(self) -> StudySpec:
        if self.sampling.method == "grid":
            n = self.sampling.points ** len(self.variables)
            if n > 1_000_000:
                raise ValueError(f"sampling: a grid of {self.sampling.points} points per "
                                 f"variable over {len(self.variables)} variables is {n} designs "
                                 "(more than 1 000 000); use lhs or sobol")
        if self.optimise is not None and self.optimise.method == "differential_evolution" \
                and len(self.objectives) > 1:
            raise ValueError(f"optimise.method = \"differential_evolution\" minimises one "
                             f"objective but the study has {len(self.objectives)}; use "
                             "\"nsga2\" for a Pareto front")
        return self

    @property
    def has_del(self) -> bool:
        return any(o.kind == "del" for o in self.objectives)

    @property
    def n_samples(self) -> int:
        s = self.sampling
        return s.points ** len(self.variables) if s.method == "grid" else s.points


def load_study(source: str | Path | dict[str, Any], *, text: str | None = None,
               name: str | None = None) -> StudySpec:
    """Read and validate a study file (path, TOML ``text`` or parsed dict)."""
    return load_model(StudySpec, source, kind="study", text=text, name=name)
