"""The native NSGA-II (exodesign.optimize.samplers.NativeNSGAII) proposes exactly the trials of
optuna's stock ``NSGAIISampler`` with the same seed: params, values, named constraints and the
sampler generation of every trial, over several generations with feasible, infeasible and FAIL
trials, a stepped float, categoricals (one with a single choice) — and after a resume."""
from __future__ import annotations

import numpy as np
import optuna
import pytest
from optuna.samplers import NSGAIISampler
from optuna.trial import TrialState

from exodesign.optimize import samplers
from exodesign.optimize.loop import Space, evaluate_outcomes
from exodesign.optimize.runner import run_study
from exodesign.optimize.samplers import GENERATION_KEY, NativeNSGAII

from ._synthetic import SyntheticProblem, synthetic_study

pytestmark = pytest.mark.fast


def _space(problem, step=None):
    sp = problem.space
    variables = [(n, float(lo), float(hi), step if i == 1 else None) for i, (n, (lo, hi)) in
                 enumerate(zip(sp.names, sp.bounds))]
    sizes = [(n, tuple(c)) for n, (_, c) in zip(sp.size_names, sp.size_choices)] + [("one.size", ("20mm",))]
    dists = {n: optuna.distributions.FloatDistribution(lo, hi, step=st) for n, lo, hi, st in variables}
    dists.update({n: optuna.distributions.CategoricalDistribution(c) for n, c in sizes})
    return Space(variables, sizes, dists, list(problem.constraint_names), len(problem.objective_names))


def _evaluate(problem, space, X, S):
    n_real = len(problem.space.size_names)
    return evaluate_outcomes(problem, X, None if S is None else S[:, :n_real], 0, space.constraint_names,
                             space.n_obj)


def _stock_generations(problem, space, pop, seed, batches, history=None):
    """Plain optuna: ask a batch, suggest in the runner's order, set constraints, tell."""
    study = optuna.create_study(directions=["minimize"] * space.n_obj,
                                sampler=NSGAIISampler(population_size=pop, seed=seed))
    if history:
        study.add_trials(history)
        top = max((t.system_attrs.get(GENERATION_KEY, 0) for t in history if t.state == TrialState.COMPLETE),
                  default=0)
        for g in range(1, top + 1):            # the runner's resume: parents recomputed in order
            study.sampler.get_parent_population(study, g)
    for B in batches:
        trials = [study.ask() for _ in range(B)]
        X, S = [], []
        for t in trials:                        # the runner's order: a trial's variables, then its sizes
            X.append([t.suggest_float(n, lo, hi, step=st) for n, lo, hi, st in space.variables])
            S.append([c.index(t.suggest_categorical(n, c)) for n, c in space.sizes])
        X, S = np.array(X), np.array(S)
        for t, o in zip(trials, _evaluate(problem, space, X, S)):
            for c, g in o["constraints"]:
                t.set_constraint(c, g)
            if o["values"] is None:
                study.tell(t, state=TrialState.FAIL)
            else:
                study.tell(t, o["values"])
    return study.get_trials(deepcopy=False)


def _native_generations(problem, space, pop, seed, batches, history=None):
    p = NativeNSGAII(pop, seed, space)
    out = list(history or [])
    if history:
        p.add(history)
        p.warm()
    for B in batches:
        batch = p.propose(B)
        for j, o in enumerate(_evaluate(problem, space, batch.X, batch.S)):
            p.tell(batch, j, o)
        out += p.finished(batch)
    return out


def _rows(trials):
    return [(t.state, tuple(t.params.items()), tuple(t.values or ()), tuple(t.constraints.items()),
             t.system_attrs.get(GENERATION_KEY)) for t in trials]


@pytest.mark.parametrize("seed", [0, 7])
def test_native_nsga2_gives_the_stock_sampler_trials(seed):
    problem = SyntheticProblem(n_var=5, sizes=True, nan_share=0.25)
    space = _space(problem, step=0.05)
    batches = [12] * 9 + [5]
    stock = _stock_generations(problem, space, 12, seed, batches)
    native = _native_generations(problem, space, 12, seed, batches)
    states = [t.state for t in stock]
    assert TrialState.FAIL in states and TrialState.COMPLETE in states
    feasible = [all(v <= 0 for v in t.constraints.values()) for t in stock if t.state == TrialState.COMPLETE]
    assert any(feasible) and not all(feasible)
    assert max(t.system_attrs[GENERATION_KEY] for t in stock) >= 4
    assert _rows(native) == _rows(stock)


def test_native_nsga2_resumes_as_the_stock_sampler():
    problem = SyntheticProblem(n_var=4, sizes=True, nan_share=0.25)
    space = _space(problem)
    first = _stock_generations(problem, space, 10, 3, [10] * 4 + [6])      # a partial last generation
    history = [optuna.trial.create_trial(state=t.state, values=t.values, params=t.params,
                                         distributions=t.distributions, user_attrs=t.user_attrs,
                                         system_attrs=t.system_attrs) for t in first]
    stock = _stock_generations(problem, space, 10, 3 + len(history), [10] * 4, history)
    native = _native_generations(problem, space, 10, 3 + len(history), [10] * 4, history)
    assert _rows(native) == _rows(stock)


def test_runner_native_equals_runner_stock_with_a_resume(tmp_path, monkeypatch):
    def run(folder):
        st = synthetic_study(population_size=10, trials=45, seed=2, operators="optuna")
        run_study(st, SyntheticProblem(sizes=True, nan_share=0.1), folder, progress=False)
        return run_study(st, SyntheticProblem(sizes=True, nan_share=0.1), folder, trials=110, resume=True,
                         progress=False).study.get_trials(deepcopy=False)

    native = run(tmp_path / "native")
    monkeypatch.setattr(samplers, "NATIVE_NSGA2", False)
    monkeypatch.setattr(samplers, "make_sampler",
                        lambda alg, pop, seed, space: NSGAIISampler(population_size=pop, seed=seed))
    stock = run(tmp_path / "stock")
    assert len(native) == 110
    assert _rows(native) == _rows(stock)
    assert [t.user_attrs for t in native] == [t.user_attrs for t in stock]
