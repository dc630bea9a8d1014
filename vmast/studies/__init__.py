"""Design studies: sample and optimise mount designs over the mount system's modes (stage 1,
in-process) and the schedule's damage-equivalent loads (stage 2). ``docs/studies.md``.

* :func:`load_study` — the study file (:class:`StudySpec`);
* :class:`StudyProblem` — a study resolved against one powertrain file (variables by path);
* :func:`run_study` — sampling, optimisation, best designs (:class:`StudyResult`);
* :func:`fast_modes` — :func:`vmast.shaking.modes` without its Python overhead.
"""

from vmast.studies.fastmodes import fast_linearise, fast_modes
from vmast.studies.spec import StudySpec, load_study
from vmast.studies.study import (
    DelEvaluator,
    Design,
    StudyCancelled,
    StudyProblem,
    StudyResult,
    pareto_front,
    run_study,
    sample_unit,
)

__all__ = ["Design", "DelEvaluator", "StudyCancelled", "StudyProblem", "StudyResult",
           "StudySpec", "fast_linearise", "fast_modes", "load_study", "pareto_front",
           "run_study", "sample_unit"]
