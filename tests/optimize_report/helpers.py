"""A tiny real study and an optuna study filled by ask/tell (no runner involved)."""
from __future__ import annotations

import optuna

from exodesign.optimize.pareto import design_inputs
from exodesign.optimize.setup import build_problem
from exodesign.study import study_from_dict

#: Three walkers and three runners; the hamstring's via point and insertion move ±10 cm (so many
#: designs break the moment-arm or sizing constraint), its size is searched.
STUDY = {
    "name": "tiny",
    "population": {"subjects": ["wbds-walk-s0[1-3]", "fukuchi-run-g01s0[1-3]"]},
    "design_space": {
        "variables": [{"muscles": ["hamstring"], "points": ["via", "insertion"],
                       "coordinates": ["offset", "along"], "delta_m": [-0.1, 0.1]}],
        "sizes": {"all": ["20mm"], "hamstring": ["10mm", "20mm", "40mm"]},
    },
    "requirements": [{"action": "knee_flexion", "gait": "walking", "torque_nm": 3.0}],
    "objectives": ["walking_velocity", "running_velocity", "volume", "torque_margin"],
    "optimizer": {"population_size": 10, "trials": 80},
}


def make_study(**changes):
    data = {**STUDY, **changes}
    return study_from_dict(data)


def make_problem(study):
    return build_problem(study, ".")


def distributions(space):
    d = {n: optuna.distributions.FloatDistribution(float(lo), float(hi)) for n, (lo, hi) in zip(space.names, space.bounds)}
    for (_, choices), n in zip(space.size_choices, space.size_names):
        d[n] = optuna.distributions.CategoricalDistribution(list(choices))
    return d


def fill(problem, n_trials: int = 80, seed: int = 0, storage=None, name: str = "tiny", n_failed: int = 1,
         population: int = 10):
    """An optuna study with ``n_trials`` COMPLETE trials told as the runner does (values = F,
    constraints by name, generation as a user attribute) and ``n_failed`` FAIL trials."""
    study = optuna.create_study(study_name=name, storage=storage, directions=["minimize"] * len(problem.objective_names),
                                sampler=optuna.samplers.RandomSampler(seed=seed))
    dist = distributions(problem.space)
    trials = [study.ask(dist) for _ in range(n_trials)]
    import pandas as pd

    ev = None
    if trials:
        X, SI = design_inputs(pd.DataFrame([t.params for t in trials]), problem.space)
        ev = problem.evaluate(X, SI)
    for k, t in enumerate(trials):
        t.set_user_attr("generation", k // population)
        for c, g in zip(problem.constraint_names, ev.G[k]):
            t.set_constraint(c, float(g))
        study.tell(t, [float(v) for v in ev.F[k]])
    for _ in range(n_failed):
        study.tell(study.ask(dist), state=optuna.trial.TrialState.FAIL)
    return study, ev
