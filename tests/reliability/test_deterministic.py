"""The deterministic mode: the same seed gives the same trials — numbers, designs, objectives,
constraints — for any number of workers, on the journal and on PostgreSQL, after a resume and
after a worker killed holding a chunk of a generation."""
from __future__ import annotations

import json
import os
import signal

import pytest

from exodesign.optimize.workers import chunk_bounds, deterministic_chunks, generation_seed

from ._helpers import assert_complete_exactly_once, child, run_child, stored_trials, wait_for

pytestmark = pytest.mark.fast


def outcome(t):
    """What a rerun must reproduce (not the evaluating worker's index, not the wall-clock times)."""
    attrs = {k: v for k, v in t.user_attrs.items() if k != "worker"}
    return (t.number, t.state, tuple(sorted(t.params.items())), tuple(t.values or ()),
            tuple(sorted(t.constraints.items())), json.dumps(attrs, sort_keys=True))


def launch(run, url, *args):
    code, out, err = run_child("launch", run, "--deterministic", "--seed", 11, *args,
                               *(["--storage", url] if url else []), timeout=300)
    assert code == 0, err[-3000:]
    return out


@pytest.mark.slow
@pytest.mark.parametrize("algorithm", ["nsga2", "tpe"])
def test_same_seed_same_trials_for_one_two_and_four_workers(tmp_path, shared_storage, algorithm):
    kind, url = shared_storage
    if kind == "postgres" and algorithm == "tpe":
        pytest.skip("the storage does not depend on the sampler: TPE is checked on the journal")
    budget, pop = 160, 30                      # 5 generations of 30, and a 6th cut to 10 by the budget
    runs = {}
    for name, workers in (("w4a", 4), ("w4b", 4), ("w1", 1), ("w2", 2)):
        run = tmp_path / name
        # each run its own PostgreSQL study name (one database), the same seed
        out = launch(run, url, "--workers", workers, "--trials", budget, "--pop", pop, "--algorithm", algorithm,
                     "--name", f"t{name}")
        assert out["status"] == "completed" and out["n_trials"] == budget
        trials = stored_trials(run, url, name=f"t{name}")
        assert_complete_exactly_once(trials, budget)
        runs[name] = [outcome(t) for t in trials]
        info = json.loads((run / "run.json").read_text())
        assert info["deterministic"] is True and "spawn_key=(0x67656e, generation)" in info["seed_derivation"]
    assert runs["w4a"] == runs["w4b"] == runs["w1"] == runs["w2"]
    assert len({o[2] for o in runs["w1"]}) > budget // 2                 # a search, not one design repeated


@pytest.mark.slow
def test_resume_continues_the_same_sequence(tmp_path, shared_storage):
    """Stopped at 150 trials and resumed with another worker count to 300: the trials of a run
    straight to 300 (a resume neither re-proposes nor changes the stream)."""
    kind, url = shared_storage
    straight = tmp_path / "straight"
    launch(straight, url, "--workers", 2, "--trials", 300, "--pop", 25, "--name", "ta")
    parts = tmp_path / "parts"
    launch(parts, url, "--workers", 1, "--trials", 150, "--pop", 25, "--name", "tb")
    launch(parts, url, "--workers", 3, "--trials", 300, "--pop", 25, "--name", "tb", "--resume")
    a = [outcome(t) for t in stored_trials(straight, url, name="ta")]
    b = [outcome(t) for t in stored_trials(parts, url, name="tb")]
    assert len(a) == 300 and a == b


@pytest.mark.slow
def test_a_worker_killed_holding_a_chunk_changes_nothing(tmp_path):
    """One of three workers hangs inside its chunk and is SIGKILLed: the others see that its
    process is gone, evaluate its chunk, and the run equals an undisturbed one."""
    ref = tmp_path / "ref"
    launch(ref, None, "--workers", 1, "--trials", 400, "--pop", 40)
    run = tmp_path / "run"
    flag = tmp_path / "hung.pid"
    p = child("launch", run, "--deterministic", "--seed", 11, "--workers", 3, "--trials", 400, "--pop", 40,
              "--delay", 0.02, "--hang-flag", flag, "--hang-after", 3)
    try:
        pid = wait_for(lambda: flag.exists() and flag.read_text().endswith("\n") and int(flag.read_text()), 90,
                       "a worker to hang", p)
        os.kill(pid, signal.SIGKILL)
        out, err = p.communicate(timeout=180)
    finally:
        if p.poll() is None:
            os.killpg(p.pid, signal.SIGKILL)
    assert p.returncode == 0, err[-3000:]
    assert "evaluating it here" in err
    assert [outcome(t) for t in stored_trials(run, None)] == [outcome(t) for t in stored_trials(ref, None)]


@pytest.mark.slow
def test_a_free_run_is_not_resumed_deterministically(tmp_path):
    run = tmp_path / "run"
    code, out, err = run_child("launch", run, "--workers", 2, "--trials", 40, "--pop", 10)
    assert code == 0, err
    code, out, err = run_child("launch", run, "--workers", 2, "--trials", 80, "--pop", 10, "--resume",
                               "--deterministic")
    assert code == 2
    assert "it ran in the free (not deterministic) mode; set optimizer.deterministic: false" in err


def test_generation_seeds_and_chunks():
    seeds = [generation_seed(11, g) for g in range(50)]
    assert len(set(seeds)) == 50 and all(0 <= s < 2 ** 32 for s in seeds)
    assert seeds == [generation_seed(11, g) for g in range(50)]
    assert generation_seed(12, 0) != seeds[0]
    for B in (1, 7, 30, 100):
        for n in (1, 3, 8, 200):
            bounds = chunk_bounds(B, n)
            assert bounds[0][0] == 0 and bounds[-1][1] == B
            assert all(b[1] == c[0] for b, c in zip(bounds, bounds[1:]))
            sizes = [hi - lo for lo, hi in bounds]
            assert min(sizes) >= 1 and max(sizes) - min(sizes) <= 1
    assert deterministic_chunks(100) == 2 and deterministic_chunks(100, 4) == 8 and deterministic_chunks(100, 6) == 12
    assert deterministic_chunks(100, 1, shared_storage=True) == 8 and deterministic_chunks(5, 4) == 5
