"""Hard kills: a worker killed with SIGKILL mid-run, a writer killed holding the journal lock or an
open PostgreSQL transaction, and 10 runs killed at a random moment and resumed — nothing finished
is lost, nothing is stored twice, the study still completes its budget."""
from __future__ import annotations

import json
import os
import random
import re
import signal
import time

import pytest
from optuna.trial import TrialState

from ._helpers import (assert_complete_exactly_once, child, count_stored, group_gone, key, run_child, stored_trials,
                       wait_for, worker_pids)

pytestmark = pytest.mark.slow


def test_sigkill_one_of_four_workers_mid_run(tmp_path, shared_storage):
    """The killed worker leaves no RUNNING trial (it only ever stores finished trials, in one atomic
    write), the generation it was evaluating is simply not stored, the other three complete the budget.

    The worker to kill is provably alive: the first worker past its third generation writes its pid
    to a flag file and then sleeps inside its evaluation until it is killed."""
    kind, url = shared_storage
    run = tmp_path / "run"
    flag = tmp_path / "hung.pid"
    # the 3 others: 10 designs per 0.1 s sleep each, ≤ 300 trials/s, so 1200 trials last ≥ 4 s
    budget = 1200
    p = child("launch", run, "--workers", 4, "--trials", budget, "--pop", 10, "--delay", 0.1,
              "--hang-flag", flag, "--hang-after", 3, *(["--storage", url] if url else []))
    try:
        pid = wait_for(lambda: flag.exists() and flag.read_text().endswith("\n") and int(flag.read_text()), 90,
                       "a worker to hang", p)
        index = wait_for(lambda: [k for k, v in worker_pids(run, url).items() if v == pid], 30,
                         "the hung worker's registry record", p)[0]
        before = {t.number: key(t) for t in stored_trials(run, url)}
        assert 0 < len(before) < budget
        os.kill(pid, signal.SIGKILL)
        # right after the kill: nothing RUNNING, nothing half-written
        mid = stored_trials(run, url)
        assert all(t.state == TrialState.COMPLETE for t in mid)
        out, err = p.communicate(timeout=120)
    finally:
        if p.poll() is None:
            os.killpg(p.pid, signal.SIGKILL)
    assert p.returncode == 0, err[-3000:]
    summary = json.loads(out.strip().splitlines()[-1])
    assert summary["status"] == "completed" and summary["n_trials"] == budget
    assert any(f"worker {index} was killed by signal 9" in n for n in summary["notes"])
    trials = stored_trials(run, url)
    assert_complete_exactly_once(trials, budget)
    assert all(key(trials[n]) == k for n, k in before.items())           # every trial stored before, unchanged
    assert not any(t.user_attrs["worker"] == index and t.number not in before for t in trials)
    info = json.loads((run / "run.json").read_text())
    killed = [w for w in info["sessions"][-1]["workers"] if w["index"] == index][0]
    assert "killed by signal 9" in killed["status"]
    assert info["status"] == "completed"


def test_writer_killed_holding_the_journal_lock_and_mid_append(tmp_path):
    """A writer SIGKILLed while holding the journal lock, half a record written: the next writer
    removes the stale lock at once (no 30 s optuna grace period) and cuts the partial record."""
    run = tmp_path / "run"
    code, out, err = run_child("launch", run, "--workers", 2, "--trials", 60, "--pop", 10)
    assert code == 0, err
    journal = run / "study.journal"
    p = child("die-holding-lock", journal, "--partial")
    p.communicate(timeout=60)
    assert p.returncode == -signal.SIGKILL
    assert os.path.lexists(str(journal) + ".lock") and not journal.read_bytes().endswith(b"\n")
    before = {t.number: key(t) for t in stored_trials(run, None)}     # optuna's reader ignores the partial line
    os.utime(str(journal) + ".lock", (time.time() - 5,) * 2, follow_symlinks=False)  # as if it died 5 s ago
    code, out, err = run_child("launch", run, "--workers", 2, "--trials", 120, "--pop", 10, "--resume")
    assert code == 0, err[-3000:]
    notes = " ".join(out["notes"])
    assert "stale journal lock" in notes and "partial last record" in notes
    age = int(re.search(r"stale journal lock \S+ \((\d+) s old", notes).group(1))
    assert 5 <= age < 30                  # broken at exodesign's stale age, not after optuna's 30 s grace
    trials = stored_trials(run, None)
    assert_complete_exactly_once(trials, 120)
    assert all(key(trials[n]) == k for n, k in before.items())
    assert not os.path.lexists(str(journal) + ".lock")


def test_journal_lock_of_a_killed_writer_mid_run(tmp_path):
    """Same, while 2 workers run: they wait at most the stale age, then go on to the budget."""
    import subprocess

    run = tmp_path / "run"
    run.mkdir()
    k = child("die-holding-lock", run / "study.journal", "--partial", "--wait-stdin", stdin=subprocess.PIPE)
    assert k.stdout.readline().strip() == "ready"
    # 2 workers × 10 designs per 0.1 s sleep: ≤ 200 trials/s, so 800 trials last ≥ 4 s of evaluation
    p = child("launch", run, "--workers", 2, "--trials", 800, "--pop", 10, "--delay", 0.1)
    try:
        wait_for(lambda: count_stored(run, None) >= 40, 90, "40 stored trials", p)
        k.stdin.write("go\n")
        k.stdin.flush()
        assert k.stdout.readline().strip() == "holding"
        k.wait(timeout=60)
        assert k.returncode == -signal.SIGKILL
        assert p.poll() is None                          # the lock died while the workers were running
        out, err = p.communicate(timeout=120)
    finally:
        for q in (p, k):
            if q.poll() is None:
                os.killpg(q.pid, signal.SIGKILL)
    assert p.returncode == 0, err[-3000:]
    notes = " ".join(json.loads(out.strip().splitlines()[-1])["notes"])
    assert "stale journal lock" in notes and "partial last record" in notes
    assert_complete_exactly_once(stored_trials(run, None), 800)


def test_postgres_client_killed_inside_its_transaction(tmp_path, pg_url):
    """A client SIGKILLed holding the study row lock with uncommitted trial rows: the server rolls the
    transaction back when the connection drops; the workers go on, none of those rows appear."""
    run = tmp_path / "run"
    code, out, err = run_child("launch", run, "--workers", 1, "--trials", 30, "--pop", 10, "--storage", pg_url)
    assert code == 0, err
    k = child("die-in-transaction", pg_url, "t")
    assert k.stdout.readline().strip() == "holding"
    k.wait(timeout=60)
    code, out, err = run_child("launch", run, "--workers", 2, "--trials", 90, "--pop", 10, "--storage", pg_url,
                               "--resume", timeout=120)
    assert code == 0, err[-3000:]
    trials = stored_trials(run, pg_url)
    assert_complete_exactly_once(trials, 90)
    assert max(t.number for t in trials) == 89


def _kill_and_resume(tmp_path, i, url, rng):
    """Start a run, SIGKILL its whole process group at a random moment while it is provably still
    running, resume it; return (trials stored before the kill, trials lost)."""
    run = tmp_path / f"run{i}"
    # 2 workers × 20 designs per 0.1 s sleep: at most 400 trials/s whatever the machine, so a run of
    # 1200 trials lasts ≥ 3 s of evaluation and a kill with ≤ 400 stored lands ≥ 2 s before its end
    budget, pop, delay = 1200, 20, 0.1
    st = ["--storage", url] if url else []
    p = child("launch", run, "--workers", 2, "--trials", budget, "--pop", pop, "--delay", delay, "--name", "t", *st)
    if i in (2, 5):                                              # while it starts: imports, folder, study, fork
        time.sleep(rng.uniform(0.05, 1.5))
    else:                                                        # while it works: after a random number of trials
        target = rng.randint(1, budget // 3)
        wait_for(lambda: count_stored(run, url) >= target, 120, f"{target} stored trials", p, poll=0.05)
    assert p.poll() is None, f"run {i} ended before the kill"
    os.killpg(p.pid, signal.SIGKILL)
    p.communicate(timeout=60)
    wait_for(lambda: group_gone(p.pid), 30, f"the processes of run {i} to end")
    before = {t.number: key(t) for t in stored_trials(run, url)}
    assert all(t.state == TrialState.COMPLETE for t in stored_trials(run, url))
    # what a user does: --resume; if there is nothing to resume (killed before the study existed), start it
    code, out, err = run_child("launch", run, "--workers", 2, "--trials", budget, "--pop", pop, "--resume", *st)
    if code == 2 and "nothing to resume" in err:
        code, out, err = run_child("launch", run, "--workers", 2, "--trials", budget, "--pop", pop, *st)
    assert code == 0, f"run {i}: {err[-3000:]}"
    trials = stored_trials(run, url)
    assert_complete_exactly_once(trials, budget)
    lost = [n for n, k in before.items() if n >= len(trials) or key(trials[n]) != k]
    return len(before), lost


@pytest.mark.parametrize("i", range(10))
def test_ten_runs_killed_at_a_random_moment_lose_nothing(tmp_path, request, i):
    """10 runs (even: the embedded journal, odd: PostgreSQL), each SIGKILLed — the launcher and all its
    workers — at a random moment, then resumed: 0 finished trials lost, total = budget."""
    url = request.getfixturevalue("pg_url") if i % 2 else None
    n_before, lost = _kill_and_resume(tmp_path, i, url, random.Random(20261213 + i))
    print(f"run {i} ({'postgres' if url else 'journal'}): {n_before} trials stored before the kill")
    assert not lost, lost
    assert n_before > 0 or i in (2, 5)


def test_orphaned_workers_finish_quietly_when_their_launcher_is_killed(tmp_path):
    """SIGKILL of the launcher alone: its workers go on to the budget, then say in one line that
    the launcher is gone — no BrokenPipeError traceback — and `--resume` finds the budget stored."""
    run = tmp_path / "run"
    budget = 300
    p = child("launch", run, "--workers", 2, "--trials", budget, "--pop", 10, "--delay", 0.02)
    try:
        pids = wait_for(lambda: len(worker_pids(run, None)) == 2 and worker_pids(run, None), 90, "two workers", p)
        os.kill(p.pid, signal.SIGKILL)
        out, err = p.communicate(timeout=120)         # returns once the workers closed the inherited stderr
    finally:
        if p.poll() is None:
            os.killpg(p.pid, signal.SIGKILL)
    assert p.returncode == -signal.SIGKILL
    for pid in pids.values():
        wait_for(lambda: not os.path.exists(f"/proc/{pid}") or "zombie" in open(f"/proc/{pid}/status").read().lower(),
                 60, f"worker {pid} to end")
    assert "Traceback" not in err and "BrokenPipeError" not in err, err[-3000:]
    assert err.count("the launcher is gone") == 2, err[-3000:]
    assert_complete_exactly_once(stored_trials(run, None), budget)
    code, summary, err = run_child("launch", run, "--workers", 2, "--trials", budget, "--pop", 10, "--resume")
    assert code == 0, err[-3000:]
    assert summary["n_trials"] == budget and summary["status"] == "completed"
