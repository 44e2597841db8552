"""SIGKILL of the real ``exodesign optimize`` at random moments — during start-up, the search or
the report; one process and four workers — ten times each, then ``--resume`` to the end: no
finished trial lost or changed, the budget exact, the report written. The seed of the kill
moments is printed (``EXODESIGN_KILL_SEED`` replays one)."""
from __future__ import annotations

import json
import os
import random
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
import yaml
from optuna.trial import TrialState

from ._helpers import key, stored_trials

pytestmark = pytest.mark.slow

ROOT = Path(__file__).resolve().parents[2]
BUDGET = 2400
KILLS = 10


def kill_seed() -> int:
    seed = int(os.environ.get("EXODESIGN_KILL_SEED", random.SystemRandom().randrange(1 << 31)))
    print(f"kill moments drawn with EXODESIGN_KILL_SEED={seed}")
    return seed


def small_study(tmp_path: Path, name: str, **optimizer) -> Path:
    """The default study (its population, design space, limits), without fit draws and held-out
    wearers, a population of 40 and a budget of 2,400: a run lasts seconds."""
    d = yaml.safe_load((ROOT / "studies" / "default.yaml").read_text())
    d.update(name=name, robustness=None, holdout=None)
    d["optimizer"].update({"trials": BUDGET, "population_size": 40, "polish": "none", "seed": 4, **optimizer})
    path = tmp_path / f"{name}.yaml"
    path.write_text(yaml.safe_dump(d, sort_keys=False))
    return path


def cli(*args) -> subprocess.Popen:
    env = dict(os.environ, MPLBACKEND="Agg", PYTHONWARNINGS="ignore")
    return subprocess.Popen([sys.executable, "-m", "exodesign.cli", *map(str, args)], cwd=ROOT, env=env,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, start_new_session=True)


def finish(p: subprocess.Popen, timeout=600) -> tuple[int, str, str]:
    out, err = p.communicate(timeout=timeout)
    return p.returncode, out, err


def kill_loop(study: Path, run: Path, name: str, extra: list, seed: int, max_delay_s: float) -> dict:
    """Start, SIGKILL the process group after a random delay, check, ``--resume``; ``KILLS`` times."""
    rng = random.Random(seed)
    seen: dict[int, tuple] = {}
    moments = []
    for i in range(KILLS):
        args = ["optimize", study, "--out", run, "--quiet", *extra] + (["--resume"] if i else [])
        delay = rng.uniform(0.2, max_delay_s)
        p = cli(*args)
        t = time.monotonic()
        while p.poll() is None and time.monotonic() - t < delay:
            time.sleep(0.01)
        done = p.poll() is not None
        if not done:
            os.killpg(p.pid, signal.SIGKILL)
        code, out, err = finish(p)
        assert done or code == -signal.SIGKILL, (seed, i, code, err[-2000:])
        if done:                                   # it finished (or refused) before the kill
            assert code == 0, (seed, i, err[-3000:])
        moments.append((round(delay, 2), len(seen)))
        trials = stored_trials(run, None, name=name)
        # nothing half-written, nothing RUNNING, numbers 0…n−1, every earlier trial unchanged
        assert all(t.state == TrialState.COMPLETE for t in trials), (seed, i)
        assert [t.number for t in trials] == list(range(len(trials))), (seed, i)
        assert all(key(trials[n]) == k for n, k in seen.items()), (seed, i, "a stored trial changed")
        assert len(trials) >= len(seen) and len(trials) <= BUDGET, (seed, i)
        seen = {t.number: key(t) for t in trials}
    code, out, err = finish(cli("optimize", study, "--out", run, "--quiet", *extra, "--resume"))
    assert code == 0, (seed, moments, err[-3000:])
    trials = stored_trials(run, None, name=name)
    assert len(trials) == BUDGET and [t.number for t in trials] == list(range(BUDGET)), (seed, moments)
    assert all(t.state == TrialState.COMPLETE for t in trials)
    assert all(key(trials[n]) == k for n, k in seen.items()), (seed, moments)
    info = json.loads((run / "run.json").read_text())
    assert info["status"] == "completed" and info["trials_done"] == BUDGET
    assert (run / "report.md").is_file() and (run / "designs" / "recommended.yaml").is_file()
    assert not [p.name for p in run.rglob("*") if ".partial-" in p.name or ".old-" in p.name or ".tmp-" in p.name]
    print(f"kills at (delay s, trials stored before): {moments}")
    return {t.number: t for t in trials}


def test_sigkill_the_single_process_cli_ten_times(tmp_path):
    seed = kill_seed()
    study = small_study(tmp_path, "kill1")
    kill_loop(study, tmp_path / "run", "kill1", [], seed, max_delay_s=14.0)


def test_sigkill_four_workers_ten_times_deterministic(tmp_path):
    """Launcher and workers killed together; the deterministic mode also ends with exactly the
    trials of an undisturbed single-process run."""
    seed = kill_seed()
    study = small_study(tmp_path, "kill4", deterministic=True)
    trials = kill_loop(study, tmp_path / "run", "kill4", ["--workers", 4], seed, max_delay_s=16.0)
    code, out, err = finish(cli("optimize", study, "--out", tmp_path / "ref", "--quiet"))
    assert code == 0, err[-3000:]
    ref = stored_trials(tmp_path / "ref", None, name="kill4")

    def outcome(t):
        return (t.number, tuple(sorted(t.params.items())), t.values, tuple(sorted(t.constraints.items())))

    assert [outcome(t) for t in ref] == [outcome(trials[n]) for n in range(BUDGET)], seed
