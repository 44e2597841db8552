"""The generation loop, samplers, constraints, budgets, reproducibility (synthetic problem)."""
from __future__ import annotations

import json

import numpy as np
import optuna
import pytest
from optuna.samplers import NSGAIISampler
from optuna.trial import TrialState

from exodesign.optimize import samplers
from exodesign.optimize.progress import Progress, make_progress
from exodesign.optimize.pareto import REFERENCE_POINT, study_reference_point
from exodesign.optimize.loop import GenerationRecord
from exodesign.optimize.runner import run_study
from exodesign.optimize.storage import load_run_study

from ._synthetic import SyntheticProblem, synthetic_study

pytestmark = pytest.mark.fast


def _journal_study(run_dir, name="t"):
    """The stored study read with optuna's own journal backend (not ours)."""
    storage = optuna.storages.JournalStorage(
        optuna.storages.journal.JournalFileBackend(str(run_dir / "study.journal")))
    return optuna.load_study(study_name=name, storage=storage)


def _signature(trials):
    return [(t.number, tuple(sorted(t.params.items())), tuple(t.values or ()), tuple(sorted(t.constraints.items())))
            for t in trials]


def test_generation_loop_counts(tmp_path):
    problem = SyntheticProblem()
    res = run_study(synthetic_study(population_size=10, trials=35), problem, tmp_path / "run", progress=False)
    # whole generations in ONE evaluate call each; the last one shortened to hit the budget exactly
    assert [c[0] for c in problem.calls] == [10, 10, 10, 5]
    assert [g.evaluations for g in res.generations] == [10, 10, 10, 5]
    assert [g.generation for g in res.generations] == [0, 1, 2, 3]
    assert [g.trials_total for g in res.generations] == [10, 20, 30, 35]
    assert res.n_trials == 35 and res.stopped_by == "trials"
    stored = _journal_study(tmp_path / "run")
    trials = stored.get_trials()
    assert len(trials) == 35 and all(t.state == TrialState.COMPLETE for t in trials)
    assert [t.number for t in trials] == list(range(35))
    # NSGA-II's own generation bookkeeping follows the batches
    gens = [t.system_attrs["NSGAIISampler:generation"] for t in trials]
    assert gens == [0] * 10 + [1] * 10 + [2] * 10 + [3] * 5
    assert [t.user_attrs["generation"] for t in trials] == gens
    # the result's study is the persistent one
    assert len(res.study.trials) == 35 and res.storage_url.startswith("journal:")
    info = json.loads((tmp_path / "run" / "run.json").read_text())
    assert info["status"] == "completed" and info["trials_done"] == 35 and info["study_name"] == "t"
    assert sorted(p.name for p in (tmp_path / "run").iterdir()) == ["run.json", "study.journal"]


def test_constraints_and_attrs_stored(tmp_path):
    problem = SyntheticProblem()
    run_study(synthetic_study(trials=30), problem, tmp_path / "run", progress=False)
    stored = _journal_study(tmp_path / "run")
    names = list(problem.space.names)
    for t in stored.trials:
        assert set(t.constraints) == set(problem.constraint_names)
        x = np.array([[t.params[n] for n in names]])
        ev = problem.evaluate(x)
        assert t.values == pytest.approx(ev.F[0].tolist(), abs=0, rel=1e-15)
        assert [t.constraints[c] for c in problem.constraint_names] == pytest.approx(ev.G[0].tolist(), rel=1e-15)
        # feasibility, total violation (trials table) and rest lengths (report) follow from the
        # constraints and the design: the only user attr per trial is the runner's generation
        assert all(v <= 0 for v in t.constraints.values()) == bool(ev.feasible[0])
        assert set(t.user_attrs) == {"generation"}
        assert isinstance(t.distributions[names[0]], optuna.distributions.FloatDistribution)
    meta = stored.user_attrs["exodesign"]
    assert meta["variables"] == names and meta["constraints"] == list(problem.constraint_names)


def test_best_trials_only_feasible_and_nsga_sees_constraints(tmp_path):
    problem = SyntheticProblem()
    res = run_study(synthetic_study(population_size=20, trials=200), problem, tmp_path / "run", progress=False)
    stored = _journal_study(tmp_path / "run")
    infeasible = [t for t in stored.trials if not all(v <= 0 for v in t.constraints.values())]
    assert infeasible, "the test needs infeasible trials"
    best = stored.best_trials
    assert best and all(all(v <= 0 for v in t.constraints.values()) for t in best)
    # constrained domination: the population is driven into the feasible region
    first, last = res.generations[0], res.generations[-1]
    assert first.feasible_share < 0.8 and last.feasible_share > 0.9
    assert res.n_feasible == len(stored.trials) - len(infeasible)
    assert last.hypervolume > 0 and res.hypervolume == last.hypervolume
    hv = [g.hypervolume for g in res.generations]
    assert all(b >= a - 1e-12 for a, b in zip(hv, hv[1:])), "hypervolume of the front so far never drops"


def test_same_seed_same_trials(tmp_path):
    a = run_study(synthetic_study(trials=60, seed=3), SyntheticProblem(), tmp_path / "a", progress=False)
    b = run_study(synthetic_study(trials=60, seed=3), SyntheticProblem(), tmp_path / "b", progress=False)
    c = run_study(synthetic_study(trials=60, seed=4), SyntheticProblem(), tmp_path / "c", progress=False)
    assert _signature(a.study.trials) == _signature(b.study.trials)
    assert _signature(a.study.trials) != _signature(c.study.trials)
    pa = sorted(tuple(t.values) for t in a.study.best_trials)
    pb = sorted(tuple(t.values) for t in b.study.best_trials)
    assert pa == pb


@pytest.mark.parametrize("algorithm", ["nsga2", "nsga3", "tpe", "random"])
def test_fast_samplers_propose_what_stock_optuna_proposes(tmp_path, monkeypatch, algorithm):
    fast = run_study(synthetic_study(trials=50, seed=5, algorithm=algorithm, operators="optuna"), SyntheticProblem(sizes=True),
                     tmp_path / "fast", progress=False)

    def stock(alg, pop, seed, space):
        if alg == "tpe":
            return optuna.samplers.TPESampler(seed=seed, multivariate=True)
        if alg == "random":
            return optuna.samplers.RandomSampler(seed=seed)
        if alg == "nsga3":
            with pytest.warns(optuna.exceptions.ExperimentalWarning):
                return optuna.samplers.NSGAIIISampler(population_size=pop, seed=seed)
        return NSGAIISampler(population_size=pop, seed=seed)

    monkeypatch.setattr(samplers, "make_sampler", stock)
    monkeypatch.setattr(samplers, "NATIVE_NSGA2", False)
    slow = run_study(synthetic_study(trials=50, seed=5, algorithm=algorithm, operators="optuna"), SyntheticProblem(sizes=True),
                     tmp_path / "stock", progress=False)
    assert _signature(fast.study.trials) == _signature(slow.study.trials)


def test_resume_recomputes_the_parents_optuna_used():
    """The parent population of every generation, rebuilt from the stored trials as a resume does,
    equals what the uninterrupted NSGA-II run selected (optuna's own cache, by trial id)."""
    from optuna.distributions import FloatDistribution

    space = {f"x{i}": FloatDistribution(0.0, 1.0) for i in range(3)}
    problem = SyntheticProblem(n_var=3)
    study = optuna.create_study(directions=["minimize"] * 2, sampler=NSGAIISampler(population_size=8, seed=0))
    for _ in range(12):
        batch = [study.ask(space) for _ in range(8)]
        ev = problem.evaluate([[t.params[f"x{i}"] for i in range(3)] for t in batch])
        for t, f, g in zip(batch, ev.F, ev.G):
            for name, v in zip(problem.constraint_names, g):
                t.set_constraint(name, float(v))
            study.tell(t, f.tolist())
    prefix = NSGAIISampler._PARENT_CACHE_KEY_PREFIX
    original = {int(k[len(prefix):]): sorted(v) for k, v in
                study._storage.get_study_system_attrs(study._study_id).items() if k.startswith(prefix)}
    assert sorted(original) == list(range(1, 12))
    copy = optuna.create_study(directions=["minimize"] * 2)
    copy.add_trials(study.get_trials())
    sampler = samplers.make_sampler("nsga2", 8, 123, space)
    samplers.warm_ga_sampler(sampler, copy)
    for g, ids in original.items():
        assert sorted(t.number for t in sampler.get_parent_population(copy, g)) == ids   # ids == numbers here


def test_sizes_are_categorical_and_passed_as_indices(tmp_path):
    problem = SyntheticProblem(sizes=True)
    res = run_study(synthetic_study(trials=20), problem, tmp_path / "run", progress=False)
    t = res.study.trials[0]
    assert isinstance(t.distributions["m0.size"], optuna.distributions.CategoricalDistribution)
    assert t.distributions["m0.size"].choices == ("10mm", "20mm", "40mm")
    assert t.params["m0.size"] in ("10mm", "20mm", "40mm")
    B, S = problem.calls[0]
    assert S.shape == (10, 2) and S.dtype.kind == "i"
    first = res.study.trials[:10]
    assert S[:, 0].tolist() == [("10mm", "20mm", "40mm").index(t.params["m0.size"]) for t in first]
    assert S[:, 1].tolist() == [("20mm", "40mm").index(t.params["m3.size"]) for t in first]


@pytest.mark.parametrize("algorithm", ["nsga2", "tpe", "random"])
def test_single_objective(tmp_path, algorithm):
    st = synthetic_study(trials=40, algorithm=algorithm, objectives=["walking_velocity"])
    res = run_study(st, SyntheticProblem(n_obj=1), tmp_path / "run", progress=False)
    assert res.n_trials == 40
    best = res.study.best_trial
    assert all(v <= 0 for v in best.constraints.values())
    assert res.generations[-1].hypervolume is None
    assert res.generations[-1].best == pytest.approx(best.value)


def test_nsga3_and_random_multi_objective(tmp_path):
    for alg in ("nsga3", "random"):
        res = run_study(synthetic_study(trials=40, algorithm=alg, name=f"s-{alg}"), SyntheticProblem(),
                        tmp_path / alg, progress=False)
        assert res.n_trials == 40 and res.study.best_trials
        assert all(all(v <= 0 for v in t.constraints.values()) for t in res.study.best_trials)


def test_time_budget_finishes_the_generation(tmp_path):
    problem = SyntheticProblem(delay_s=0.05)
    res = run_study(synthetic_study(population_size=10, trials=10_000), problem, tmp_path / "run",
                    time_budget_s=0.12, progress=False)
    assert res.stopped_by == "time"
    assert res.n_trials % 10 == 0 and 10 <= res.n_trials <= 50
    assert all(g.evaluations == 10 for g in res.generations)
    assert len(res.study.trials) == res.n_trials


def test_time_budget_only(tmp_path):
    st = synthetic_study(population_size=10, trials=None, time_budget_s=0.2)
    res = run_study(st, SyntheticProblem(delay_s=0.02), tmp_path / "run", progress=False)
    assert res.stopped_by == "time" and res.n_trials >= 10


def test_nonfinite_objectives_fail_and_count(tmp_path):
    problem = SyntheticProblem(nan_share=0.3)
    res = run_study(synthetic_study(population_size=10, trials=40), problem, tmp_path / "run", progress=False)
    trials = res.study.trials
    failed = [t for t in trials if t.state == TrialState.FAIL]
    assert failed and all(t.user_attrs["fail_reason"] == "objective not finite" for t in failed)
    assert len(trials) == 40 and res.n_trials == 40
    assert all(t.state == TrialState.COMPLETE for t in res.study.best_trials)


def test_real_problem_interface(tmp_path):
    from exodesign.optimize.setup import build_problem
    from exodesign.study import study_from_dict

    st = study_from_dict({"name": "t", "design_space": {"variables": [{"delta_m": [-0.03, 0.03]}]},
                          "optimizer": {"population_size": 20, "trials": 40, "seed": 1}})
    problem = build_problem(st)
    res = run_study(st, problem, tmp_path / "run", progress=False)
    assert res.n_trials == 40
    stored = load_run_study(tmp_path / "run")
    t = stored.trials[-1]
    assert set(t.constraints) == set(problem.constraint_names)
    assert set(t.user_attrs) == {"generation", "muscle_objectives"}
    parts = np.asarray(t.user_attrs["muscle_objectives"])          # [6, n_obj]: peaks and sums of the muscles
    agg = problem.objective_aggregates
    assert parts.shape == (6, len(problem.objective_names))
    np.testing.assert_allclose([parts[:, j].max() if a == "max" else parts[:, j].sum() for j, a in enumerate(agg)],
                               t.values, rtol=1e-12, atol=0)
    assert set(t.params) == set(problem.space.names)


def test_reference_point():
    st = synthetic_study(objectives=["walking_velocity", "running_velocity"])
    assert study_reference_point(st).tolist() == [2.0, 4.0]
    assert REFERENCE_POINT["volume"] == 1e-3 and REFERENCE_POINT["torque_margin"] == 1.0


def test_progress_quiet_without_terminal(capsys):
    p = make_progress(None, 100)       # pytest's stderr is not a terminal
    assert not p.enabled
    assert not make_progress(False, 100).enabled
    rec = GenerationRecord(3, 10, 40, 5, 20, 0.5, None, 1.0)
    p.update(rec)
    p.close()
    assert capsys.readouterr().err == ""
    bar = make_progress(True, 100)
    bar.update(rec)
    bar.close()
    err = capsys.readouterr().err
    assert "gen=3" in err and "hv=0.5" in err and "feasible=50.0%" in err
    assert isinstance(bar, Progress)


def test_journal_records_replay_to_the_trials_held_in_memory(tmp_path):
    """The journal commit puts FrozenTrials into the storage's replay state instead of replaying
    its own lines: they equal, field by field, what plain optuna reads back from the file — every
    trial, values, named constraints, params, distributions, attrs, datetimes, ids."""
    res = run_study(synthetic_study(population_size=10, trials=95, seed=3, operators="optuna"),
                    SyntheticProblem(sizes=True, nan_share=0.2), tmp_path / "run", progress=False)
    held = res.study.get_trials(deepcopy=False)
    plain = _journal_study(tmp_path / "run").get_trials(deepcopy=False)
    assert len(held) == len(plain) == 95
    assert {t.state for t in plain} == {TrialState.COMPLETE, TrialState.FAIL}
    for a, b in zip(held, plain):
        assert a.__dict__ == b.__dict__
    line = (tmp_path / "run" / "study.journal").read_bytes().splitlines()[-1]
    assert line.startswith(b'{"op_code":4,') and b" " not in line.split(b'"params"')[0][:200]
