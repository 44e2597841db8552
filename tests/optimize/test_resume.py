"""Persistence: resume, hard kills, RUNNING leftovers, refusing to mix runs, any-URL storages."""
from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import optuna
import pytest
from optuna.trial import TrialState

from exodesign.optimize.runner import run_study
from exodesign.optimize.storage import (BatchedJournalFileBackend, RunFolderLock, StorageError, load_run_study,
                                        repair_journal_tail)

from ._synthetic import SyntheticProblem, synthetic_study

pytestmark = pytest.mark.fast

REPO = Path(__file__).resolve().parents[2]


def _read_journal(path):
    """Trials of every study in a journal file, read with optuna's own backend."""
    storage = optuna.storages.JournalStorage(optuna.storages.journal.JournalFileBackend(str(path)))
    return {s.study_name: optuna.load_study(study_name=s.study_name, storage=storage).get_trials()
            for s in storage.get_all_studies()}


def _key(t):
    return (t.number, t.state, tuple(sorted(t.params.items())), tuple(t.values or ()),
            tuple(sorted(t.constraints.items())), tuple(sorted((k, str(v)) for k, v in t.user_attrs.items())))


def _param_tuples(trials):
    return {tuple(sorted(t.params.items())) for t in trials}


def test_resume_continues_to_the_total_budget(tmp_path):
    run = tmp_path / "run"
    a = run_study(synthetic_study(population_size=10, trials=30, seed=7), SyntheticProblem(), run, progress=False)
    first = [_key(t) for t in a.study.trials]
    b = run_study(synthetic_study(population_size=10, trials=75, seed=7), SyntheticProblem(), run, resume=True,
                  progress=False)
    trials = b.study.trials
    assert b.n_trials == 75 and b.resumed_from == 30 and b.n_new == 45
    assert [t.number for t in trials] == list(range(75))
    assert [_key(t) for t in trials[:30]] == first                    # the first session is untouched
    assert b.seed == 7 + 30                                           # sampler re-seeded with seed + n_finished
    assert [g.generation for g in b.generations] == [3, 4, 5, 6, 7]   # generation numbering continues
    assert [g.evaluations for g in b.generations] == [10, 10, 10, 10, 5]
    gens = [t.system_attrs["NSGAIISampler:generation"] for t in trials]
    assert gens == sorted(gens) and max(gens) == 7
    info = json.loads((run / "run.json").read_text())
    assert [s["resumed_from"] for s in info["sessions"]] == [None, 30]
    assert info["trials_done"] == 75 and info["status"] == "completed"
    # resuming a finished run does nothing
    c = run_study(synthetic_study(population_size=10, trials=75, seed=7), SyntheticProblem(), run, resume=True,
                  progress=False)
    assert c.n_trials == 75 and c.generations == [] and len(c.study.trials) == 75


@pytest.mark.parametrize("algorithm", ["random", "tpe"])
def test_resumed_seeded_study_does_not_repropose_points(tmp_path, algorithm):
    """optuna users' complaint: a seeded sampler restarted on a loaded study replays its points."""
    run = tmp_path / "run"
    a = run_study(synthetic_study(trials=30, seed=7, algorithm=algorithm), SyntheticProblem(), run, progress=False)
    first = _param_tuples(a.study.trials)
    b = run_study(synthetic_study(trials=60, seed=7, algorithm=algorithm), SyntheticProblem(), run, resume=True,
                  progress=False)
    assert not (_param_tuples(b.study.trials[30:]) & first)
    assert len(_param_tuples(b.study.trials)) == 60


def test_resume_is_deterministic(tmp_path):
    for name in ("a", "b"):
        run_study(synthetic_study(trials=30, seed=2), SyntheticProblem(), tmp_path / name, progress=False)
        run_study(synthetic_study(trials=60, seed=2), SyntheticProblem(), tmp_path / name, resume=True,
                  progress=False)
    a, b = (load_run_study(tmp_path / n).trials for n in ("a", "b"))
    assert [(t.params, t.values) for t in a] == [(t.params, t.values) for t in b]


def test_fresh_run_refuses_an_existing_run(tmp_path):
    run = tmp_path / "run"
    run_study(synthetic_study(trials=10), SyntheticProblem(), run, progress=False)
    before = (run / "study.journal").read_bytes()
    with pytest.raises(StorageError, match="already holds a run"):
        run_study(synthetic_study(trials=10), SyntheticProblem(), run, progress=False)
    # a journal without run.json (run.json lost) also refuses
    (run / "run.json").unlink()
    with pytest.raises(StorageError, match="already holds a run"):
        run_study(synthetic_study(trials=10), SyntheticProblem(), run, progress=False)
    assert (run / "study.journal").read_bytes() == before


def test_resume_needs_a_run_and_the_same_design_space(tmp_path):
    with pytest.raises(StorageError, match="nothing to resume"):
        run_study(synthetic_study(trials=10), SyntheticProblem(), tmp_path / "empty", resume=True, progress=False)
    assert not (tmp_path / "empty" / "study.journal").exists()        # nothing left behind
    run = tmp_path / "run"
    run_study(synthetic_study(trials=10), SyntheticProblem(), run, progress=False)
    with pytest.raises(StorageError, match="variables changed"):
        run_study(synthetic_study(trials=20), SyntheticProblem(n_var=5), run, resume=True, progress=False)
    with pytest.raises(StorageError, match="population_size changed"):
        run_study(synthetic_study(trials=20, population_size=12), SyntheticProblem(), run, resume=True,
                  progress=False)


def test_one_runner_per_folder(tmp_path):
    run = tmp_path / "run"
    with RunFolderLock(run):
        with pytest.raises(StorageError, match="another exodesign run"):
            run_study(synthetic_study(trials=10), SyntheticProblem(), run, progress=False)
    run_study(synthetic_study(trials=10), SyntheticProblem(), run, progress=False)   # released


def test_sqlite_storage(tmp_path):
    url = f"sqlite:///{tmp_path / 'x.db'}"
    run = tmp_path / "run"
    res = run_study(synthetic_study(trials=25), SyntheticProblem(), run, storage_url=url, progress=False)
    assert res.storage_url == url
    assert not (run / "study.journal").exists()
    st = optuna.load_study(study_name="t", storage=url)
    assert len(st.trials) == 25 and all(t.state == TrialState.COMPLETE for t in st.trials)
    assert set(st.trials[3].constraints) == {"limit.x1", "limit.x0"}
    assert json.loads((run / "run.json").read_text())["storage_url"] == url
    # the same storage with another run folder: the study name is taken
    with pytest.raises(StorageError, match="already holds a study"):
        run_study(synthetic_study(trials=25), SyntheticProblem(), tmp_path / "other", storage_url=url, progress=False)
    # resume finds the storage in run.json
    res = run_study(synthetic_study(trials=40), SyntheticProblem(), run, resume=True, progress=False)
    assert res.storage_url == url and len(optuna.load_study(study_name="t", storage=url).trials) == 40
    assert load_run_study(run).trials[-1].number == 39
    # the study file's storage field works the same way
    res = run_study(synthetic_study(name="u", trials=10, storage=url), SyntheticProblem(), tmp_path / "u",
                    progress=False)
    assert res.storage_url == url and len(optuna.load_study(study_name="u", storage=url).trials) == 10


def test_running_trials_are_marked_fail_on_resume(tmp_path, caplog):
    run = tmp_path / "run"
    run_study(synthetic_study(trials=20), SyntheticProblem(), run, progress=False)
    # another process died with a trial RUNNING in the storage
    storage = optuna.storages.JournalStorage(optuna.storages.journal.JournalFileBackend(str(run / "study.journal")))
    sid = storage.get_study_id_from_name("t")
    storage.create_new_trial(sid)
    with caplog.at_level("WARNING", logger="exodesign.optimize"):
        res = run_study(synthetic_study(trials=40), SyntheticProblem(), run, resume=True, progress=False)
    assert "left RUNNING" in caplog.text
    trials = res.study.trials
    assert trials[20].state == TrialState.FAIL and not trials[20].params
    assert res.n_trials == 40 and len(trials) == 41
    assert sum(t.state == TrialState.COMPLETE for t in trials) == 40
    assert not [t for t in trials if t.state == TrialState.RUNNING]
    info = json.loads((run / "run.json").read_text())
    assert "left RUNNING" in info["sessions"][-1]["notes"][0]


def test_partial_last_record_and_stale_lock_are_repaired(tmp_path):
    run = tmp_path / "run"
    run_study(synthetic_study(trials=20), SyntheticProblem(), run, progress=False)
    journal = run / "study.journal"
    lines = journal.read_bytes().splitlines(keepends=True)
    # a kill cut the last batch: one whole record of it written, the next one half
    last = lines[-1]
    journal.write_bytes(b"".join(lines) + last[: len(last) // 2])
    os.symlink(str(journal), str(journal) + ".lock")
    old = time.time() - 60
    os.utime(str(journal) + ".lock", (old, old), follow_symlinks=False)
    res = run_study(synthetic_study(trials=30), SyntheticProblem(), run, resume=True, progress=False)
    # removed by exodesign's repair (its note), not after optuna's 30 s lock grace period
    assert any("partial last record" in n for n in res.notes) and any("stale" in n for n in res.notes)
    assert res.n_trials == 30 and len(_read_journal(journal)["t"]) == 30
    assert not os.path.lexists(str(journal) + ".lock")


def test_repair_journal_tail(tmp_path):
    p = tmp_path / "j"
    p.write_bytes(b'{"a":1}\n{"b":2}\n{"c":')
    assert repair_journal_tail(p) == 5 and p.read_bytes() == b'{"a":1}\n{"b":2}\n'
    assert repair_journal_tail(p) == 0
    p.write_bytes(b'{"c":')
    assert repair_journal_tail(p) == 5 and p.read_bytes() == b""


def test_batched_backend_one_append_per_generation(tmp_path):
    run = tmp_path / "run"
    res = run_study(synthetic_study(population_size=10, trials=50), SyntheticProblem(), run, progress=False)
    lines = (run / "study.journal").read_bytes().splitlines()
    ops = [json.loads(x)["op_code"] for x in lines]
    # create study + study user attr, then exactly one record (CREATE_TRIAL with everything) per trial
    assert ops[:2] == [0, 2] and ops[2:] == [4] * 50
    # and readable by stock optuna, which counts no partial records
    assert len(_read_journal(run / "study.journal")["t"]) == 50
    # the backend itself: a batch is a single physical append
    b = BatchedJournalFileBackend(tmp_path / "j")
    with b.batch():            # whole create-study records: the backend replays only what optuna can
        b.append_logs([{"op_code": 0, "worker_id": "w", "study_name": "a", "directions": [1], "x": 1}])
        b.append_logs([{"op_code": 0, "worker_id": "w", "study_name": "b", "directions": [1], "x": 2}])
        assert [log["x"] for log in b.read_logs(0)] == [1, 2]
        assert (tmp_path / "j").read_bytes() == b""
    assert b.n_appends == 1 and [log["x"] for log in b.read_logs(1)] == [2]
    assert len(res.generations) == 5


_CHILD = textwrap.dedent("""
    import sys
    from tests.optimize._synthetic import SyntheticProblem, synthetic_study
    from exodesign.optimize.runner import run_study
    pop, trials, delay = int(sys.argv[2]), int(sys.argv[3]), float(sys.argv[4])
    run_study(synthetic_study(population_size=pop, trials=trials, seed=11), SyntheticProblem(delay_s=delay),
              sys.argv[1], progress=False)
""")


@pytest.mark.slow
@pytest.mark.parametrize("pop, budget, delay, kill_after, resumed",
                         [(10, 400, 0.03, 40, 400), (50, 20000, 0.0, 300, 1000)])
def test_sigkill_mid_run_then_resume_loses_and_repeats_nothing(tmp_path, pop, budget, delay, kill_after, resumed):
    """Kill -9 while evaluating (slow problem) or while bookkeeping/writing (fast problem), then
    resume: to the budget, or ``resumed`` trials past the stored ones if that comes first (the
    fast problem's budget only keeps it running until the kill)."""
    run = tmp_path / "run"
    journal = run / "study.journal"
    env = dict(os.environ, PYTHONPATH=str(REPO) + os.pathsep + os.environ.get("PYTHONPATH", ""))
    err = open(tmp_path / "child.err", "wb")
    proc = subprocess.Popen([sys.executable, "-c", _CHILD, str(run), str(pop), str(budget), str(delay)], cwd=REPO, env=env,
                            stdout=subprocess.DEVNULL, stderr=err)
    try:
        deadline = time.time() + 60
        n = 0
        while time.time() < deadline:
            if journal.exists() and journal.stat().st_size:
                # trial records so far (one create-trial line each), counted in the raw bytes: the
                # fast problem writes thousands of trials a second
                n = journal.read_bytes().count(b'\n{"op_code":4,')
                if n >= kill_after:
                    break
            if proc.poll() is not None:
                pytest.fail(f"the run ended before the kill: {(tmp_path / 'child.err').read_text()[-2000:]}")
            time.sleep(0.01)
        assert n >= kill_after, "the run did not get going"
        os.kill(proc.pid, signal.SIGKILL)
    finally:
        proc.wait(timeout=30)
        err.close()
    assert proc.returncode == -signal.SIGKILL
    persisted = _read_journal(journal)["t"]
    assert kill_after <= len(persisted) < budget
    assert all(t.state == TrialState.COMPLETE for t in persisted)        # nothing RUNNING after the kill
    assert [t.number for t in persisted] == list(range(len(persisted)))
    assert json.loads((run / "run.json").read_text())["status"] == "running"   # it did not get to say more
    before = {t.number: _key(t) for t in persisted}

    total = min(budget, len(persisted) + resumed)
    res = run_study(synthetic_study(population_size=pop, trials=total, seed=11), SyntheticProblem(), run,
                    resume=True, progress=False)
    final = _read_journal(journal)["t"]
    assert res.n_trials == total and len(final) == total
    assert [t.number for t in final] == list(range(total))
    assert all(t.state == TrialState.COMPLETE for t in final)
    assert all(_key(final[k]) == v for k, v in before.items())          # every persisted trial, unchanged
    assert res.resumed_from == len(persisted)
    info = json.loads((run / "run.json").read_text())
    assert info["status"] == "completed" and len(info["sessions"]) == 2
