"""Known optimum (c): on a small discretised design space the optimizer's Pareto set reaches
≥ 99 % of the hypervolume of the brute-force front (every grid design evaluated)."""
from __future__ import annotations

import itertools

import numpy as np
import pytest

from exodesign.optimize.pareto import hypervolume, pareto_mask
from exodesign.optimize.runner import run_study
from exodesign.optimize.setup import build_problem
from exodesign.study import study_from_dict

pytestmark = pytest.mark.fast

STUDY = {
    "name": "grid",
    "population": {"subjects": ["wbds-walk-s0*", "lencioni-walk-s2*", "fukuchi-run-g01s0*"]},
    "design_space": {
        "base": "paper",
        "variables": [
            {"muscles": ["quadriceps"], "points": ["via"], "coordinates": ["offset"],
             "delta_m": [-0.02, 0.03], "step_m": 0.005},
            {"muscles": ["quadriceps"], "points": ["insertion"], "coordinates": ["along", "offset"],
             "delta_m": [-0.03, 0.03], "step_m": 0.01},
            {"muscles": ["tibialis_anterior"], "points": ["insertion"], "coordinates": ["along"],
             "delta_m": [-0.03, 0.03], "step_m": 0.01},
        ],
    },
    "objectives": ["walking_velocity", "running_velocity", "volume"],
    "optimizer": {"algorithm": "nsga2", "population_size": 40, "trials": 1200, "seed": 3},
}


def test_optimizer_reaches_the_brute_force_hypervolume(tmp_path):
    study = study_from_dict(STUDY)
    problem = build_problem(study)
    space = problem.space
    axes = [np.round(np.arange(v.low, v.high + 0.5 * v.step, v.step), 12) for v in space.variables]
    grid = np.array(list(itertools.product(*axes)))
    assert 2000 < len(grid) < 5000         # small enough to enumerate, large enough to search
    assert study.optimizer.trials < 0.5 * len(grid)
    ev = problem.evaluate(grid)
    F_all = ev.F[ev.feasible]
    assert len(F_all) > 10
    ref = np.max(F_all, axis=0) * 1.1       # a reference point every feasible grid design dominates
    hv_brute = hypervolume(F_all[pareto_mask(F_all)], ref)

    result = run_study(study, problem, tmp_path / "run", seed=3, progress=False)
    trials = [t for t in result.study.trials if t.values is not None]
    feasible = [t for t in trials if all(c <= 0 for c in dict(t.constraints).values())]
    F_opt = np.array([t.values for t in feasible])
    hv_opt = hypervolume(F_opt[pareto_mask(F_opt)], ref)
    assert len(trials) == study.optimizer.trials
    assert hv_opt >= 0.99 * hv_brute, (hv_opt, hv_brute)
    # every optimizer design lies on the grid
    X = np.array([[t.params[n] for n in space.names] for t in feasible])
    for j, ax in enumerate(axes):
        assert np.all(np.min(np.abs(X[:, j, None] - ax[None, :]), axis=1) < 1e-9)
