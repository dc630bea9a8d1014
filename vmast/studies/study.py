"""Running a design study: sampling (stage 1 modal objectives and constraints in-process),
optional optimisation, stage 2 damage-equivalent loads through a caller-supplied evaluator,
the best design(s) and the JSON / CSV / TOML outputs.

Every random choice derives from the study's ``seed`` (``numpy.random.SeedSequence``), so the
same study file on the same powertrain gives the identical ``study.json``.
"""

from __future__ import annotations

import csv
import hashlib
import io
import math
import warnings
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any, Protocol

import numpy as np

from vmast import __version__
from vmast.config import load_powertrain
from vmast.config.powertrain import PowertrainConfig
from vmast.errors import ConfigError, VmastError
from vmast.studies.fastmodes import study_modes
from vmast.studies.objectives import constraint_violation, modal_objective, modal_summary
from vmast.studies.spec import StudySpec
from vmast.studies.variables import Variable, apply_design, get_value

__all__ = ["Design", "StudyProblem", "StudyResult", "DelEvaluator", "run_study", "sample_unit",
           "pareto_front", "StudyCancelled", "PENALTY", "MAX_BEST_FILES"]

Progress = Callable[[float, str], None]

#: objective value the optimisers see for a design that cannot be evaluated
PENALTY = 1e12
#: at most this many best designs are written as powertrain files
MAX_BEST_FILES = 100


class StudyCancelled(VmastError):
    """The study was cancelled (``should_stop`` returned True)."""


@dataclass
class Design:
    """One evaluated design: its variable values, objectives (minimised), constraint
    violations [Hz or %] and modal summary; ``dels`` and ``jobs`` from stage 2."""

    index: int
    source: str  # "sample" | "optimise"
    unit: list[float]
    values: list[float]
    objectives: list[float | None]
    violations: list[float]
    modal: dict | None = None
    error: str | None = None
    stage: int = 1
    generation: int | None = None
    dels: dict[str, Any] | None = None
    jobs: list[int] = field(default_factory=list)

    @property
    def passes_stage1(self) -> bool:
        return self.error is None and all(v == 0.0 for v in self.violations)

    @property
    def feasible(self) -> bool:
        return self.passes_stage1 and all(o is not None and math.isfinite(o)
                                          for o in self.objectives)

    def to_dict(self, variables: Sequence[Variable]) -> dict[str, Any]:
        return {
            "index": self.index, "source": self.source, "generation": self.generation,
            "variables": {v.path: x for v, x in zip(variables, self.values, strict=True)},
            "objectives": self.objectives,
            "violations": [v if math.isfinite(v) else None for v in self.violations],
            "feasible": self.feasible, "error": self.error, "modal": self.modal,
            "del": self.dels, "jobs": self.jobs,
        }


class DelEvaluator(Protocol):
    """Stage 2: fills ``dels`` (channel → schedule result), the DEL objectives and ``jobs`` of
    the designs (all of which passed stage 1), or sets ``error``."""

    def __call__(self, designs: list[Design], powertrains: list[PowertrainConfig],
                 progress: Progress) -> None: ...


class StudyProblem:
    """A validated study on one powertrain: variables resolved against the powertrain dict."""

    def __init__(self, spec: StudySpec, powertrain: dict[str, Any], *,
                 label: str = "the powertrain", text: str | None = None,
                 study_label: str = "study"):
        self.spec = spec
        self.base = powertrain
        self.label = label
        self.study_label = study_label
        self.powertrain_sha256 = hashlib.sha256((text or repr(sorted(powertrain.items())))
                                                .encode()).hexdigest()
        try:
            self.baseline_config = load_powertrain(powertrain, name=label)
        except ConfigError as e:
            raise ConfigError(f"{study_label}: powertrain: {e}") from None
        self.variables: list[Variable] = []
        for i, v in enumerate(spec.variables):
            where = f"{study_label}: variables[{i}].path"
            base = get_value(powertrain, v.path, where=where, source=label)
            links = []
            for j, p in enumerate(v.link):
                links.append(get_value(powertrain, p, where=f"{study_label}: variables[{i}]"
                                       f".link[{j}]", source=label))
            if v.link and base == 0.0:
                raise ConfigError(f"{study_label}: variables[{i}].link: the baseline value of "
                                  f"{v.path!r} in {label} is 0, so the linked values cannot "
                                  "be scaled by the same factor")
            self.variables.append(Variable(path=v.path, min=v.min, max=v.max, scale=v.scale,
                                           link=tuple(v.link), baseline=base,
                                           link_baselines=tuple(links)))
        self.inertia_si = self.baseline_config.inertia_kg_mm2.tensor_kg_mm2() * 1e-6
        self.modal_idx = [k for k, o in enumerate(spec.objectives) if o.kind != "del"]
        self.del_idx = [k for k, o in enumerate(spec.objectives) if o.kind == "del"]

    @property
    def dim(self) -> int:
        return len(self.variables)

    def values_of(self, unit: Sequence[float]) -> list[float]:
        return [v.from_unit(u) for v, u in zip(self.variables, unit, strict=True)]

    def design_dict(self, values: Sequence[float]) -> dict[str, Any]:
        return apply_design(self.base, self.variables, list(values))

    def design_config(self, values: Sequence[float], name: str | None = None
                      ) -> PowertrainConfig:
        return load_powertrain(self.design_dict(values), name=name or self.label)

    def stage1(self, unit: Sequence[float] | None, *, index: int, source: str,
               generation: int | None = None, values: Sequence[float] | None = None
               ) -> tuple[Design, PowertrainConfig | None]:
        """Modal objectives and constraints of the design at ``unit`` ∈ [0, 1]^d (or at
        the given ``values``, e.g. the baseline's)."""
        if values is None:
            assert unit is not None
            values = self.values_of(unit)
        else:
            values = [float(v) for v in values]
            unit = [v.to_unit(x) for v, x in zip(self.variables, values, strict=True)]
        n_obj = len(self.spec.objectives)
        d = Design(index=index, source=source, unit=[float(u) for u in unit], values=values,
                   objectives=[None] * n_obj, violations=[], generation=generation)
        try:
            cfg = self.design_config(values, name=f"design {index}")
            res = study_modes(cfg)
        except VmastError as e:
            d.error = str(e)
            d.violations = [math.inf] * len(self.spec.constraints)
            return d, None
        d.modal = modal_summary(res)
        for k in self.modal_idx:
            d.objectives[k] = modal_objective(self.spec.objectives[k], res, self.inertia_si)
        d.violations = [constraint_violation(c, res, self.inertia_si)
                        for c in self.spec.constraints]
        return d, cfg


def _qmc(cls, d: int, rng: np.random.Generator, **kw):
    try:
        return cls(d, rng=rng, **kw)
    except TypeError:  # scipy < 1.15
        return cls(d, seed=rng, **kw)


def sample_unit(spec: StudySpec, rng: np.random.Generator) -> np.ndarray:
    """The design of experiments in [0, 1]^d, one row per design (grid: first variable
    slowest; lhs / sobol: scrambled with ``rng``)."""
    from scipy.stats import qmc

    d = len(spec.variables)
    s = spec.sampling
    if s.method == "grid":
        axis = np.linspace(0.0, 1.0, s.points) if s.points > 1 else np.array([0.5])
        mesh = np.meshgrid(*([axis] * d), indexing="ij")
        return np.stack([m.ravel() for m in mesh], axis=1)
    if s.method == "lhs":
        return _qmc(qmc.LatinHypercube, d, rng).random(s.points)
    with warnings.catch_warnings():  # "balance properties ... power of 2": fine for a DOE
        warnings.simplefilter("ignore", UserWarning)
        return _qmc(qmc.Sobol, d, rng).random(s.points)


def pareto_front(points: np.ndarray) -> list[int]:
    """Indices of the non-dominated rows of ``points`` (all minimised)."""
    n = points.shape[0]
    keep = []
    for i in range(n):
        p = points[i]
        dominated = np.any(np.all(points <= p, axis=1) & np.any(points < p, axis=1))
        if not dominated:
            keep.append(i)
    return keep


@dataclass
class StudyResult:
    problem: StudyProblem
    designs: list[Design]
    best: list[int]
    message: str
    optimiser: dict[str, Any] | None = None
    baseline: Design | None = None

    @property
    def spec(self) -> StudySpec:
        return self.problem.spec

    def settings(self) -> dict[str, Any]:
        p = self.problem
        return {"study": p.spec.model_dump(mode="json"), "powertrain": p.label,
                "powertrain_sha256": p.powertrain_sha256,
                "variables": [v.to_dict() for v in p.variables],
                "objectives": [{"kind": o.kind, "label": o.label, "units": o.units}
                               for o in p.spec.objectives],
                "constraints": [{"kind": c.kind, "label": c.label}
                                for c in p.spec.constraints],
                "vmast": __version__}

    def to_dict(self) -> dict[str, Any]:
        n_feasible = sum(d.feasible for d in self.designs)
        return {"name": self.spec.name, "designs": [d.to_dict(self.problem.variables)
                                                   for d in self.designs],
                "best": self.best, "settings": self.settings(),
                "baseline": (self.baseline.to_dict(self.problem.variables)
                             if self.baseline is not None else None),
                "summary": {"designs": len(self.designs), "feasible": n_feasible,
                            "stage2": sum(d.stage == 2 for d in self.designs),
                            "message": self.message, "optimiser": self.optimiser}}

    def to_csv(self) -> str:
        buf = io.StringIO()
        w = csv.writer(buf, lineterminator="\n")
        objs = [f"{o.label} [{o.units}]" for o in self.spec.objectives]
        cons = [f"violation {c.label}" for c in self.spec.constraints]
        w.writerow(["index", "source", "generation", *[v.path for v in self.problem.variables],
                    *objs, *cons, "feasible", "best", *[f"f{j} [Hz]" for j in range(1, 7)],
                    "jobs", "error"])
        best = set(self.best)
        for d in self.designs:
            freqs = d.modal["frequencies_hz"] if d.modal else [""] * 6
            w.writerow([d.index, d.source, "" if d.generation is None else d.generation,
                        *[repr(x) for x in d.values],
                        *["" if o is None else repr(o) for o in d.objectives],
                        *[repr(v) if math.isfinite(v) else "" for v in d.violations],
                        int(d.feasible), int(d.index in best),
                        *[repr(f) if f != "" else "" for f in freqs],
                        " ".join(map(str, d.jobs)), d.error or ""])
        return buf.getvalue()

    def best_toml(self, index: int) -> str:
        """The best design ``index`` as a powertrain file (loads in ``vmast shake``)."""
        import tomli_w

        d = self.designs[index]
        data = self.problem.design_dict(d.values)
        base_name = str(self.problem.base.get("name", "") or "powertrain")
        data["name"] = f"{base_name} (study design {d.index})"
        load_powertrain(data, name=f"design {d.index}")  # it must load
        head = [f"# design {d.index} of study {self.spec.name!r} (vmast study, seed "
                f"{self.spec.seed}) on {self.problem.label}"]
        for v, x in zip(self.problem.variables, d.values, strict=True):
            head.append(f"#   {v.path} = {x!r}" + (f" (linked: {', '.join(v.link)})"
                                                    if v.link else ""))
        for o, val in zip(self.spec.objectives, d.objectives, strict=True):
            head.append(f"#   objective {o.label} = {val!r} {o.units}")
        return "\n".join(head) + "\n" + tomli_w.dumps(data)


def _best(designs: list[Design], n_obj: int) -> list[int]:
    ok = [d for d in designs if d.feasible]
    if not ok:
        return []
    if n_obj == 1:
        b = min(ok, key=lambda d: (d.objectives[0], d.index))
        return [b.index]
    pts = np.array([[float(o) for o in d.objectives] for d in ok])  # type: ignore[arg-type]
    front = [ok[i] for i in pareto_front(pts)]
    front.sort(key=lambda d: (tuple(d.objectives), d.index))
    return [d.index for d in front]


def _closest_message(problem: StudyProblem, designs: list[Design]) -> str:
    if not designs:
        return "no designs were evaluated"
    errs = [d for d in designs if d.error is not None]
    if len(errs) == len(designs):
        return (f"no feasible design: all {len(designs)} designs failed (design "
                f"{errs[0].index}: {errs[0].error})")
    cands = [d for d in designs if d.error is None]
    if problem.spec.constraints and all(not d.passes_stage1 for d in cands):
        c = min(cands, key=lambda d: (sum(d.violations), d.index))
        worst = int(np.argmax(c.violations))
        con = problem.spec.constraints[worst]
        return (f"no feasible design: every design violates the constraints; the closest, "
                f"design {c.index}, is outside constraints[{worst}] ({con.kind}: {con.label}) "
                f"by {c.violations[worst]:.4g} {'Hz' if con.kind == 'frequency_band' else '%'}")
    bad = [d for d in cands if d.passes_stage1 and not d.feasible]
    if bad:
        return (f"no feasible design: stage 2 failed for every design passing stage 1 "
                f"(design {bad[0].index}: {bad[0].error})")
    return "no feasible design"


class _Runner:
    def __init__(self, problem: StudyProblem, del_evaluator: DelEvaluator | None,
                 progress: Progress, should_stop: Callable[[], bool] | None):
        self.p = problem
        self.del_eval = del_evaluator
        self.progress = progress
        self.should_stop = should_stop
        self.designs: list[Design] = []
        self.cache: dict[tuple[float, ...], Design] = {}
        self.pending_baseline: tuple[Design, PowertrainConfig] | None = None

    def check(self) -> None:
        if self.should_stop is not None and self.should_stop():
            raise StudyCancelled("the study was cancelled")

    def evaluate(self, units: np.ndarray, *, source: str, generation: int | None,
                 lo: float, hi: float, what: str) -> list[Design]:
        """Stage 1 for every row, then stage 2 for those passing it; cached by position."""
        out: list[Design] = []
        fresh: list[tuple[Design, PowertrainConfig]] = []
        n = len(units)
        mid = lo + (hi - lo) * (0.1 if self.p.del_idx else 1.0)
        for i, u in enumerate(units):
            key = tuple(float(x) for x in u)
            d = self.cache.get(key)
            if d is None:
                d, cfg = self.p.stage1(key, index=len(self.designs), source=source,
                                       generation=generation)
                self.designs.append(d)
                self.cache[key] = d
                if cfg is not None and d.passes_stage1 and self.p.del_idx:
                    fresh.append((d, cfg))
            out.append(d)
            if i % 16 == 0 or i == n - 1:
                self.check()
                self.progress(lo + (mid - lo) * (i + 1) / n, f"{what}: stage 1 {i + 1}/{n}")
        if fresh and self.del_eval is not None and self.pending_baseline is not None:
            fresh.insert(0, self.pending_baseline)
            self.pending_baseline = None
        if fresh and self.del_eval is not None:
            def prog(f: float, msg: str) -> None:
                self.check()
                self.progress(mid + (hi - mid) * min(max(f, 0.0), 1.0), f"{what}: {msg}")
            self.del_eval([d for d, _ in fresh], [c for _, c in fresh], prog)
            for d, _ in fresh:
                d.stage = 2
        return out

    def scalar(self, d: Design) -> np.ndarray:
        if d.error is not None or any(o is None or not math.isfinite(o)
                                      for o in d.objectives):
            return np.full(len(self.p.spec.objectives), PENALTY)
        return np.array([float(o) for o in d.objectives])  # type: ignore[arg-type]

    def violation(self, d: Design) -> np.ndarray:
        return np.array([PENALTY if not math.isfinite(v) else v for v in d.violations])


def _optimise_de(run: _Runner, rng: np.random.Generator, lo: float, hi: float) -> dict:
    from scipy.optimize import NonlinearConstraint, differential_evolution
    from scipy.stats import qmc

    spec = run.p.spec
    opt = spec.optimise
    assert opt is not None
    dim = run.p.dim
    gen = [0]
    total = opt.generations + 2

    def batch(X: np.ndarray) -> list[Design]:
        X = np.atleast_2d(X)
        g = gen[0]
        f0 = lo + (hi - lo) * min(g, total) / total
        f1 = lo + (hi - lo) * min(g + 1, total) / total
        return run.evaluate(np.clip(X, 0.0, 1.0), source="optimise", generation=g, lo=f0,
                            hi=f1, what=f"optimise generation {g}")

    def func(x: np.ndarray) -> np.ndarray | float:
        if x.ndim == 1:
            return float(run.scalar(batch(x[None, :])[0])[0])
        vals = np.array([run.scalar(d)[0] for d in batch(x.T)])
        gen[0] += 1
        return vals

    def cons(x: np.ndarray) -> np.ndarray:
        if x.ndim == 1:
            return run.violation(batch(x[None, :])[0])
        return np.stack([run.violation(d) for d in batch(x.T)], axis=1)

    constraints = ()
    if spec.constraints:
        constraints = (NonlinearConstraint(cons, -np.inf, 0.0),)
    init = _qmc(qmc.LatinHypercube, dim, rng).random(max(opt.population, 5))
    res = differential_evolution(
        func, [(0.0, 1.0)] * dim, maxiter=opt.generations, init=init, tol=0.0, atol=0.0,
        rng=rng, polish=not run.p.del_idx, vectorized=True, updating="deferred",
        constraints=constraints)
    return {"method": "differential_evolution", "generations": int(res.nit),
            "evaluations": int(res.nfev), "message": str(res.message),
            "x": run.p.values_of(np.clip(res.x, 0.0, 1.0)), "fun": float(res.fun)}


def _optimise_nsga2(run: _Runner, seed: int, lo: float, hi: float) -> dict:
    from pymoo.algorithms.moo.nsga2 import NSGA2
    from pymoo.core.problem import Problem
    from pymoo.operators.sampling.lhs import LHS
    from pymoo.optimize import minimize

    spec = run.p.spec
    opt = spec.optimise
    assert opt is not None
    n_obj = len(spec.objectives)
    n_con = len(spec.constraints)
    gen = [0]

    class _P(Problem):
        def __init__(self) -> None:
            super().__init__(n_var=run.p.dim, n_obj=n_obj, n_ieq_constr=n_con, xl=0.0, xu=1.0)

        def _evaluate(self, X, out, *args, **kwargs):
            g = gen[0]
            total = opt.generations
            ds = run.evaluate(np.clip(X, 0.0, 1.0), source="optimise", generation=g,
                              lo=lo + (hi - lo) * min(g, total) / total,
                              hi=lo + (hi - lo) * min(g + 1, total) / total,
                              what=f"optimise generation {g}")
            gen[0] += 1
            out["F"] = np.stack([run.scalar(d) for d in ds])
            if n_con:
                out["G"] = np.stack([run.violation(d) for d in ds])

    res = minimize(_P(), NSGA2(pop_size=opt.population, sampling=LHS()),
                   ("n_gen", opt.generations), seed=seed, verbose=False)
    return {"method": "nsga2", "generations": gen[0],
            "evaluations": int(res.algorithm.evaluator.n_eval),
            "message": "done"}


def run_study(problem: StudyProblem, *, del_evaluator: DelEvaluator | None = None,
              progress: Progress | None = None,
              should_stop: Callable[[], bool] | None = None) -> StudyResult:
    """Sample, evaluate (stage 1, then stage 2 for DEL objectives), optimise, pick the best.

    Parameters
    ----------
    problem : StudyProblem
    del_evaluator : DelEvaluator, optional
        Needed when the study has ``del`` objectives.
    progress : callable(fraction, message), optional
    should_stop : callable() -> bool, optional
        Polled between designs; True stops the study with :class:`StudyCancelled`.
    """
    spec = problem.spec
    if problem.del_idx and del_evaluator is None:
        k = problem.del_idx[0]
        raise ConfigError(f"{problem.study_label}: objectives[{k}].kind = \"del\" needs a "
                          "schedule, a vehicle and events (vmast study --schedule S.toml "
                          "--vehicle V.toml --events DIR)")
    prog = progress or (lambda f, m: None)
    ss = np.random.SeedSequence(spec.seed)
    s_sample, s_opt = ss.spawn(2)
    run = _Runner(problem, del_evaluator, prog, should_stop)
    # the baseline (the powertrain file as it is): reported beside the designs, and shaken
    # with the first stage-2 batch so that every DEL has its reference
    baseline, base_cfg = problem.stage1(None, index=-1, source="baseline",
                                        values=[v.baseline for v in problem.variables])
    if base_cfg is not None and problem.del_idx:
        run.pending_baseline = (baseline, base_cfg)
    units = sample_unit(spec, np.random.default_rng(s_sample))
    share = 0.3 if spec.optimise is not None else 1.0
    run.evaluate(units, source="sample", generation=None, lo=0.0, hi=share, what="sampling")
    optimiser = None
    if spec.optimise is not None:
        if spec.optimise.method == "differential_evolution":
            optimiser = _optimise_de(run, np.random.default_rng(s_opt), share, 1.0)
        else:
            optimiser = _optimise_nsga2(run, int(s_opt.generate_state(1)[0] % (2**31 - 1)),
                                        share, 1.0)
    best = _best(run.designs, len(spec.objectives))
    if best:
        msg = (f"{sum(d.feasible for d in run.designs)} of {len(run.designs)} designs feasible; "
               + (f"best design {best[0]}" if len(best) == 1
                  else f"Pareto set of {len(best)} designs"))
    else:
        msg = _closest_message(problem, run.designs)
    prog(1.0, "done")
    if run.pending_baseline is not None and del_evaluator is not None:  # nothing shaken yet
        run.del_eval([baseline], [run.pending_baseline[1]], lambda f, m: None)
        baseline.stage = 2
    return StudyResult(problem=problem, designs=run.designs, best=best, message=msg,
                       optimiser=optimiser, baseline=baseline)
