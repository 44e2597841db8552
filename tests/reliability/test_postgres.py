"""Against a real PostgreSQL server: the bulk writer is optuna-identical, the budget is exact under
racing writers, and the single-process runner works on it."""
from __future__ import annotations

import json
import subprocess

import optuna
import pytest
from optuna.trial import TrialState

from exodesign.optimize.runner import run_study
from exodesign.optimize.storage import SharedStore, open_storage
from tests.optimize._synthetic import SyntheticProblem, synthetic_study

from ._helpers import child

pytestmark = pytest.mark.fast


def _full(t):
    return (t.number, t.state, t.params, t.distributions, t.values, t.user_attrs, t.system_attrs,
            t.datetime_start, t.datetime_complete)


def test_bulk_writer_stores_what_optuna_add_trials_stores(tmp_path, pg_url):
    src = run_study(synthetic_study(population_size=20, trials=60), SyntheticProblem(n_var=5, sizes=True,
                    nan_share=0.2), tmp_path / "src", progress=False).study.get_trials()
    assert any(t.state == TrialState.FAIL for t in src)                  # NaN objectives → FAIL trials too
    handle = open_storage(pg_url, shared=True)
    ours = optuna.create_study(study_name="ours", storage=handle.storage, directions=["minimize"] * 2)
    ref = optuna.create_study(study_name="ref", storage=handle.storage, directions=["minimize"] * 2)
    ref.add_trials(src)
    store = SharedStore(handle, ours._study_id)
    assert store.commit(src[:25], budget=None) == list(range(25))
    assert store.commit(src[25:], budget=50) == list(range(25, 50))     # the budget cuts the batch
    assert store.commit(src[50:], budget=50) == []
    back = optuna.load_study(study_name="ours", storage=pg_url).get_trials()
    assert [_full(t) for t in back] == [_full(t) for t in ref.get_trials()[:50]]
    assert [_full(t) for t in back] == [_full(t) for t in src[:50]]
    assert store.n_evaluated() == 50
    # the incremental reader builds exactly what optuna's RDBStorage reader builds
    mine, n_skipped = store.new_trials(skip={3, 4})
    assert n_skipped == 2 and [t.number for t in mine] == [n for n in range(50) if n not in (3, 4)]
    optunas = [t for t in handle.storage.get_all_trials(ours._study_id) if t.number not in (3, 4)]
    assert [(_full(a), a._trial_id) for a in mine] == [(_full(b), b._trial_id) for b in optunas]
    assert mine == optunas
    assert store.new_trials() == ([], 0)


@pytest.mark.slow
@pytest.mark.parametrize("kind", ["journal", "postgres"])
def test_racing_writers_never_pass_the_budget(tmp_path, request, kind):
    """6 processes commit batches of 7 as fast as they can into one study: exactly the budget is
    stored, numbers unique and contiguous, each batch whole or cut only at the budget."""
    url = request.getfixturevalue("pg_url") if kind == "postgres" else f"journal:{tmp_path / 'j.journal'}"
    handle = open_storage(url, shared=True)
    optuna.create_study(study_name="t", storage=handle.storage, directions=["minimize"] * 2)
    budget = 1000
    procs = [child("hammer", "--storage", url, "--trials", budget, "--pop", 7, "--wait-stdin", stdin=subprocess.PIPE)
             for _ in range(6)]
    assert all(p.stdout.readline().strip() == "ready" for p in procs)      # imported, storage open
    for p in procs:                                                        # then all at once
        p.stdin.write("go\n")
        p.stdin.flush()
    outs = [json.loads(p.communicate(timeout=180)[0].strip().splitlines()[-1]) for p in procs]
    assert all(p.returncode == 0 for p in procs)
    assert sum(o["written"] for o in outs) == budget
    storage = (optuna.storages.RDBStorage(url) if kind == "postgres" else optuna.storages.JournalStorage(
        optuna.storages.journal.JournalFileBackend(str(tmp_path / "j.journal"))))
    trials = optuna.load_study(study_name="t", storage=storage).get_trials()
    assert len(trials) == budget and [t.number for t in trials] == list(range(budget))
    assert len({t.user_attrs["worker"] for t in trials}) >= 2          # they did race
    # each commit is one contiguous block of 7: runs of one writer's numbers are multiples of 7,
    # except the run that ends at the budget (the one cut short)
    runs, start = [], 0
    for i in range(1, budget + 1):
        if i == budget or trials[i].user_attrs["worker"] != trials[start].user_attrs["worker"]:
            runs.append((start, i))
            start = i
    assert all((b - a) % 7 == 0 or b == budget for a, b in runs), runs


@pytest.mark.slow
def test_single_process_runner_on_postgres(tmp_path, pg_url):
    """run_study (no --workers) on PostgreSQL: one bulk transaction per generation."""
    res = run_study(synthetic_study(population_size=50, trials=500), SyntheticProblem(n_var=24), tmp_path / "run",
                    storage_url=pg_url, progress=False)
    trials = optuna.load_study(study_name="t", storage=pg_url).get_trials()
    assert res.n_trials == 500 and len(trials) == 500 and [x.number for x in trials] == list(range(500))
    assert all(x.state == TrialState.COMPLETE for x in trials)
    res = run_study(synthetic_study(population_size=50, trials=600), SyntheticProblem(n_var=24), tmp_path / "run",
                    resume=True, progress=False)
    assert res.n_trials == 600 and res.resumed_from == 500


def test_a_commit_whose_acknowledgement_was_lost_is_not_stored_twice(tmp_path, pg_url, monkeypatch):
    """The connection drops after the server committed: the retry finds the generation stored and
    does not store it again (exactly once); a failure before the commit is retried normally."""
    import contextlib

    from optuna.storages._rdb import storage as rdb

    src = run_study(synthetic_study(population_size=10, trials=30), SyntheticProblem(), tmp_path / "src",
                    progress=False).study.get_trials()
    handle = open_storage(pg_url, shared=True)
    st = optuna.create_study(study_name="s", storage=handle.storage, directions=["minimize"] * 2)
    store = SharedStore(handle, st._study_id)
    real = rdb._create_scoped_session
    plan = []

    @contextlib.contextmanager
    def flaky(scoped, *a, **k):
        with real(scoped, *a, **k) as session:
            yield session
            if plan and plan[0] == "before":
                plan.pop(0)
                raise optuna.exceptions.StorageInternalError("lost before COMMIT")
        if plan and plan[0] == "after":           # committed, then the acknowledgement is lost
            plan.pop(0)
            raise optuna.exceptions.StorageInternalError("lost after COMMIT")

    monkeypatch.setattr(rdb, "_create_scoped_session", flaky)
    monkeypatch.setattr("exodesign.optimize.storage.RDB_RETRY_S", (0.01, 0.01))
    plan[:] = ["after"]
    assert store.commit(src[:10], budget=25) == list(range(10))
    plan[:] = ["before"]
    assert store.commit(src[10:20], budget=25) == list(range(10, 20))
    plan[:] = ["after"]
    assert store.commit(src[20:30], budget=25) == list(range(20, 25))     # cut at the budget, once
    monkeypatch.setattr(rdb, "_create_scoped_session", real)
    back = optuna.load_study(study_name="s", storage=pg_url).get_trials()
    assert [t.number for t in back] == list(range(25))
    assert [t.params for t in back] == [t.params for t in src[:25]]
