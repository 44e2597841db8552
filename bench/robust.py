"""The default study with its fit draws: wall time of the persisted search.

Run by hand: ``python bench/robust.py [--draws 64] [--trials 5000] [--study studies/default.yaml]``.
Prints details, then ONE JSON object on its last line with keys ``draws``, ``trials``,
``subjects``, ``wall_s`` (setup + search + persistence through
:func:`exodesign.optimize.runner.run_study`, the embedded journal in a temporary run folder),
``designs_per_s``, ``n_feasible``, ``evaluation_ms_per_design`` (one generation through
``Problem.evaluate``, the fit draws included) and ``evaluation_nominal_ms_per_design`` (the
same generation without the draws).
"""
from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from exodesign.optimize.pareto import trials_table
from exodesign.optimize.runner import run_study
from exodesign.optimize.setup import build_problem
from exodesign.study import load_study


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--study", default=str(Path(__file__).resolve().parents[1] / "studies" / "default.yaml"))
    ap.add_argument("--draws", type=int, default=64)
    ap.add_argument("--trials", type=int, default=5000)
    args = ap.parse_args(argv)
    study, folder = load_study(args.study)
    rob = study.robustness.model_copy(update={"draws": args.draws})
    study = study.model_copy(update={"robustness": rob,
                                     "optimizer": study.optimizer.model_copy(update={"trials": args.trials})})
    t0 = time.perf_counter()
    problem = build_problem(study, folder, args.study)
    setup_s = time.perf_counter() - t0
    n = study.optimizer.population_size
    rng = np.random.default_rng(0)
    lo, hi = problem.space.bounds.T
    X = lo + (hi - lo) * rng.random((n, len(lo)))
    problem.evaluate(X[:2])                                   # compile
    t = time.perf_counter()
    problem.evaluate(X)
    eval_ms = 1000 * (time.perf_counter() - t) / n
    nominal = problem.with_gaits({g: gd.gaitset for g, gd in problem.gaits.items()}, fit_draws=False)
    nominal.evaluate(X[:2])
    t = time.perf_counter()
    nominal.evaluate(X)
    nominal_ms = 1000 * (time.perf_counter() - t) / n
    with tempfile.TemporaryDirectory() as tmp:
        t = time.perf_counter()
        result = run_study(study, problem, Path(tmp) / "run")
        search_s = time.perf_counter() - t
        feasible = int(trials_table(result.study, problem)["feasible"].sum())
    out = {"draws": args.draws, "trials": args.trials, "subjects": {g: gd.prepared.n_subjects for g, gd in problem.gaits.items()},
           "setup_s": round(setup_s, 3), "search_s": round(search_s, 2), "wall_s": round(setup_s + search_s, 2),
           "designs_per_s": round(args.trials / search_s, 1), "n_feasible": feasible,
           "evaluation_ms_per_design": round(eval_ms, 3), "evaluation_nominal_ms_per_design": round(nominal_ms, 4),
           "cpus": os.cpu_count()}
    print(f"default study, {args.draws} fit draws, {args.trials} trials: search {search_s:.1f} s "
          f"({out['designs_per_s']} designs/s), {feasible} feasible; one design {eval_ms:.2f} ms with the draws, "
          f"{nominal_ms:.3f} ms without", file=sys.stderr)
    print(json.dumps(out))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
