"""4 workers × N trials on one study, on PostgreSQL and on the embedded journal: every trial
exactly once, total = budget, Pareto set = the one computed from all trials; seeds recorded."""
from __future__ import annotations

import json
from collections import Counter

import optuna
import pytest

from exodesign.optimize import pareto as P
from exodesign.optimize.workers import worker_seed
from tests.optimize._synthetic import SyntheticProblem

from ._helpers import assert_complete_exactly_once, brute_force_pareto, params_key, run_child, stored_trials

pytestmark = pytest.mark.slow


@pytest.mark.parametrize("algorithm, budget, pop", [("nsga2", 600, 25), ("random", 400, 20)])
def test_four_workers_every_trial_exactly_once(tmp_path, shared_storage, algorithm, budget, pop):
    kind, url = shared_storage
    run = tmp_path / "run"
    args = ["launch", run, "--workers", 4, "--trials", budget, "--pop", pop, "--delay", 0.03,
            "--algorithm", algorithm, "--seed", 5]
    code, out, err = run_child(*args, *(["--storage", url] if url else []))
    assert code == 0, err[-3000:]
    assert out["n_trials"] == budget and out["status"] == "completed"
    trials = stored_trials(run, url)
    assert_complete_exactly_once(trials, budget)
    by_worker = Counter(t.user_attrs["worker"] for t in trials)
    assert set(by_worker) <= {0, 1, 2, 3} and len(by_worker) >= 2, by_worker     # several workers did the work
    if algorithm == "random":
        # independent streams: no design proposed twice (a duplicated write would repeat a whole block)
        assert len({params_key(t) for t in trials}) == budget
    # the Pareto set: optuna's, the report's (pareto_sets over the trials table) and brute force agree
    study = optuna.load_study(study_name="t", storage=url or optuna.storages.JournalStorage(
        optuna.storages.journal.JournalFileBackend(str(run / "study.journal"))))
    expected = brute_force_pareto(trials)
    assert expected
    assert {t.number for t in study.best_trials} == expected
    sets = P.pareto_sets(P.trials_table(study, SyntheticProblem(n_var=6)), SyntheticProblem().objective_names)
    assert set(sets["both"].trials["number"].astype(int)) == expected
    # seeds: SeedSequence(seed, spawn_key=(k,)), recorded in run.json and in the storage's registry
    info = json.loads((run / "run.json").read_text())
    assert info["mode"] == "workers" and info["status"] == "completed" and info["trials_done"] == budget
    ws = info["sessions"][-1]["workers"]
    assert [w["index"] for w in ws] == [0, 1, 2, 3]
    assert [w["seed"] for w in ws] == [worker_seed(5, k) for k in range(4)]
    assert len({w["seed"] for w in ws}) == 4
    assert sum(w["n_written"] for w in ws) == budget
    assert sorted(r["index"] for r in info["workers_registry"]) == [0, 1, 2, 3]
    assert all(r["status"] == "completed" for r in info["workers_registry"])
    dropped = sum(w["n_dropped"] for w in ws)
    assert dropped <= 3 * pop             # the documented waste bound: ≤ one generation per other worker


def test_resume_adds_new_workers_with_new_seeds(tmp_path, shared_storage):
    kind, url = shared_storage
    run = tmp_path / "run"
    st = ["--storage", url] if url else []
    code, out, err = run_child("launch", run, "--workers", 2, "--trials", 100, "--pop", 10, *st)
    assert code == 0, err[-2000:]
    first = {t.number: t for t in stored_trials(run, url)}
    code, out, err = run_child("launch", run, "--workers", 2, "--trials", 220, "--pop", 10, "--resume", *st)
    assert code == 0, err[-2000:]
    trials = stored_trials(run, url)
    assert_complete_exactly_once(trials, 220)
    assert all(trials[n].params == t.params and trials[n].values == t.values for n, t in first.items())
    info = json.loads((run / "run.json").read_text())
    assert [[w["index"] for w in s["workers"]] for s in info["sessions"]] == [[0, 1], [2, 3]]
    assert info["sessions"][1]["resumed_from"] == 100
    assert {t.user_attrs["worker"] for t in trials[100:]} <= {2, 3}
    # a fresh run on the same storage/folder refuses
    code, out, err = run_child("launch", run, "--workers", 2, "--trials", 220, *st)
    assert code == 2 and "already holds" in err


def test_one_worker_is_deterministic(tmp_path):
    """--workers 1 (shared mode) with the same seed proposes the same trials."""
    runs = []
    for name in ("a", "b"):
        code, out, err = run_child("launch", tmp_path / name, "--workers", 1, "--trials", 60, "--pop", 10)
        assert code == 0, err
        runs.append([(t.params, t.values) for t in stored_trials(tmp_path / name, None)])
    assert runs[0] == runs[1]
