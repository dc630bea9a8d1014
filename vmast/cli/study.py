"""``vmast study STUDY.toml --out DIR [--schedule S.toml --vehicle V.toml --events DIR]``:
a design study over the powertrain file named in the study (``docs/studies.md``).

Writes ``DIR/study.json``, ``DIR/study.csv`` and ``DIR/best_<n>.toml`` (the best design, or
the Pareto set for several objectives, as powertrain files that load in ``vmast shake``);
all files appear together (written to a temporary folder, then moved). Exit status 1 when
no design is feasible (the files are still written, the message says why).
"""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import shutil
import sys
import tempfile
from pathlib import Path

from vmast.cli._common import format_table, progress_bar
from vmast.config import read_toml
from vmast.errors import ConfigError
from vmast.studies import StudyProblem, load_study, run_study


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser(
        "study", help="design study: sample and optimise mount designs",
        description="Sample (grid, Latin hypercube, Sobol) and optionally optimise "
                    "(differential evolution, NSGA-II) values of the powertrain file "
                    "against modal objectives and constraints (stage 1, in-process) and the "
                    "schedule's damage-equivalent loads (stage 2: drive files once per "
                    "event, every design passing stage 1 shaken over every event).")
    p.add_argument("study", metavar="STUDY.toml", help="study file")
    p.add_argument("--out", required=True, metavar="DIR", help="output folder")
    p.add_argument("--powertrain", metavar="PT.toml",
                   help="powertrain file (default: the study's powertrain, relative to the "
                        "study file)")
    p.add_argument("--schedule", metavar="S.toml", help="schedule (for del objectives)")
    p.add_argument("--vehicle", metavar="V.toml", help="vehicle file (for del objectives)")
    p.add_argument("--events", metavar="DIR", help="folder of the schedule's events")
    p.add_argument("--params", metavar="P.toml", help="drive-file parameters (default: "
                                                      "the study's [shaking] preset)")
    p.set_defaults(func=run)


def _powertrain_path(args: argparse.Namespace, spec) -> Path:
    if args.powertrain:
        return Path(args.powertrain)
    if spec.powertrain is None or isinstance(spec.powertrain, int):
        raise ConfigError(f"{args.study}: study key powertrain: a powertrain file path is "
                          "needed (or --powertrain)")
    p = Path(spec.powertrain)
    if not p.is_absolute() and not p.exists():
        rel = Path(args.study).parent / p
        if rel.exists():
            return rel
    return p


def run(args: argparse.Namespace) -> int:
    spec = load_study(args.study)
    pt_path = _powertrain_path(args, spec)
    text = None
    try:
        text = pt_path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise ConfigError(f"{args.study}: study key powertrain = {str(pt_path)!r}: powertrain "
                          "file not found") from None
    base = read_toml(pt_path, kind="powertrain", text=text, label=str(pt_path))
    problem = StudyProblem(spec, base, label=str(pt_path), text=text,
                           study_label=str(args.study))
    evaluator = None
    if problem.del_idx:
        from vmast.studies.stage2 import local_evaluator

        evaluator = local_evaluator(spec, schedule=args.schedule, vehicle=args.vehicle,
                                    events=args.events, params=args.params,
                                    study_label=str(args.study),
                                    powertrain=problem.baseline_config)
    elif args.schedule or args.vehicle or args.events:
        print(f"vmast study: note: {args.study} has no del objective; --schedule, --vehicle "
              "and --events are not used", file=sys.stderr)
    with progress_bar(f"study {spec.name or Path(args.study).stem}") as prog:
        res = run_study(problem, del_evaluator=evaluator, progress=prog)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    d = res.to_dict()
    files = {"study.json": json.dumps(d, indent=1, allow_nan=False) + "\n",
             "study.csv": res.to_csv()}
    for n, idx in enumerate(res.best[:100], start=1):
        files[f"best_{n}.toml"] = res.best_toml(idx)
    for old in out.glob("best_*.toml"):  # a previous run's best designs
        if old.name not in files:
            old.unlink()
    tmp = Path(tempfile.mkdtemp(dir=out, prefix=".study-"))
    try:
        for fn, content in files.items():
            (tmp / fn).write_text(content, encoding="utf-8")
        for fn in files:
            os.replace(tmp / fn, out / fn)
    finally:
        with contextlib.suppress(OSError):
            shutil.rmtree(tmp)
    _print_best(res, problem, spec)
    if evaluator is not None:
        print(f"stage 2: {evaluator.drive_computations} drive files (one per event), "
              f"{sum(x.stage == 2 for x in res.designs)} designs shaken over "
              f"{len(evaluator.drives)} events")
    print(f"{res.message}; wrote study.json, study.csv"
          + (f", best_1.toml … best_{min(len(res.best), 100)}.toml" if len(res.best) > 1
             else ", best_1.toml" if res.best else "") + f" to {out}")
    if not res.best:
        print(f"vmast study: {res.message}", file=sys.stderr)
        return 1
    return 0


def _print_best(res, problem, spec) -> None:
    """The baseline and the best designs (up to 10): objectives and frequencies, then the
    variables with designs as columns (readable for many variables)."""
    shown = res.best[:10]
    base = res.baseline
    cols = ([("baseline", base)] if base is not None else []) + \
        [(f"design {i}", res.designs[i]) for i in shown]
    if not shown:
        return
    rows = []
    for label, d in cols:
        rows.append([label, *("–" if o is None else f"{o:.5g}" for o in d.objectives),
                     " ".join(f"{f:.2f}" for f in (d.modal or {}).get("frequencies_hz", []))])
    print(format_table(rows, ["", *(f"{o.label} [{o.units}]" for o in spec.objectives),
                              "f1 … f6 [Hz]"]))
    print()
    vrows = [[v.path, *(f"{d.values[k]:.5g}" for _, d in cols)]
             for k, v in enumerate(problem.variables)]
    print(format_table(vrows, ["variable", *(label for label, _ in cols)]))
    if len(res.best) > 10:
        print(f"... and {len(res.best) - 10} more designs of the Pareto set (study.csv)")
