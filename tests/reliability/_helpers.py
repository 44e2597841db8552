"""Shared helpers of the reliability tests."""
from __future__ import annotations

import json
import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import optuna
from optuna.trial import TrialState

REPO = Path(__file__).resolve().parents[2]
ENV = dict(os.environ, PYTHONPATH=str(REPO) + os.pathsep + os.environ.get("PYTHONPATH", ""))


def child(*args, **kw) -> subprocess.Popen:
    """Start ``python -m tests.reliability._child ARGS`` (own session: killpg reaches its workers)."""
    kw.setdefault("stdout", subprocess.PIPE)
    kw.setdefault("stderr", subprocess.PIPE)
    return subprocess.Popen([sys.executable, "-m", "tests.reliability._child", *map(str, args)], cwd=REPO, env=ENV,
                            start_new_session=True, text=True, **kw)


def run_child(*args, timeout=180) -> tuple[int, dict | None, str]:
    p = child(*args)
    out, err = p.communicate(timeout=timeout)
    last = out.strip().splitlines()[-1] if out.strip() else ""
    try:
        summary = json.loads(last)
    except ValueError:
        summary = None
    return p.returncode, summary, err


_RDB: dict = {}


def storage_of(run_dir, url):
    """An optuna storage to check with — optuna's OWN journal backend and RDB reader, not ours."""
    if url is not None:
        if url not in _RDB:
            _RDB[url] = optuna.storages.RDBStorage(url)
        return _RDB[url]
    return optuna.storages.JournalStorage(optuna.storages.journal.JournalFileBackend(str(Path(run_dir) / "study.journal")))


def stored_trials(run_dir, url, name="t"):
    if url is None and not (Path(run_dir) / "study.journal").exists():
        return []
    storage = storage_of(run_dir, url)
    if name not in [s.study_name for s in storage.get_all_studies()]:
        return []
    return optuna.load_study(study_name=name, storage=storage).get_trials()


def key(t):
    return (t.number, t.state, tuple(sorted(t.params.items())), tuple(t.values or ()),
            tuple(sorted(t.constraints.items())), tuple(sorted((k, str(v)) for k, v in t.user_attrs.items())))


def params_key(t):
    return tuple(sorted(t.params.items()))


def assert_complete_exactly_once(trials, budget):
    """Stored: budget trials, numbers 0…budget−1, all evaluated (COMPLETE), no RUNNING, none twice."""
    assert len(trials) == budget, f"{len(trials)} trials stored, budget {budget}"
    assert sorted(t.number for t in trials) == list(range(budget))
    assert all(t.state == TrialState.COMPLETE for t in trials), {t.state for t in trials}
    assert all("generation" in t.user_attrs and "worker" in t.user_attrs for t in trials)


def brute_force_pareto(trials) -> set[int]:
    """Numbers of the feasible non-dominated trials, by plain pairwise comparison."""
    feas = [t for t in trials if t.state == TrialState.COMPLETE and all(v <= 0 for v in t.constraints.values())]
    F = np.array([t.values for t in feas], dtype=float)
    keep = set()
    for i, t in enumerate(feas):
        dominated = np.any(np.all(F <= F[i], axis=1) & np.any(F < F[i], axis=1))
        if not dominated:
            keep.add(t.number)
    return keep


def wait_for(predicate, timeout, what, proc=None, poll=0.02):
    t = time.monotonic()
    while time.monotonic() - t < timeout:
        v = predicate()
        if v:
            return v
        if proc is not None and proc.poll() is not None:
            raise AssertionError(f"the process ended before {what}: {proc.stderr.read()[-3000:] if proc.stderr else ''}")
        time.sleep(poll)
    raise AssertionError(f"timed out waiting for {what}")


def group_gone(pgid: int) -> bool:
    """No process of process group ``pgid`` is left but zombies (``/proc``): a killed run's
    launcher, fork server and workers have all ended."""
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:
            state, _, group = stat.read_text().rsplit(")", 1)[1].split()[:3]
        except (OSError, IndexError):
            continue                                   # ended while being read
        if int(group) == pgid and state != "Z":
            return False
    return True


def count_stored(run_dir, url, name="t") -> int:
    """Finished trials stored so far, cheaply (the kill tests poll it): PostgreSQL one COUNT query;
    the journal its trial-creation records (every finished trial is one ``{"op_code":4,…}`` line)."""
    try:
        if url is None:
            with open(Path(run_dir) / "study.journal", "rb") as f:
                return sum(1 for line in f if line.startswith(b'{"op_code":4,') and line.endswith(b"\n"))
        import sqlalchemy as sa

        engine = _ENGINES.get(url) or _ENGINES.setdefault(url, sa.create_engine(url, poolclass=sa.pool.NullPool))
        with engine.connect() as c:
            return int(c.execute(sa.text("SELECT count(*) FROM trials t JOIN studies s USING (study_id) "
                                         "WHERE s.study_name = :n AND t.state = 'COMPLETE'"), {"n": name}).scalar())
    except Exception:  # noqa: BLE001 — not created yet / being written
        return 0


_ENGINES: dict = {}


def worker_pids(run_dir, url, name="t") -> dict[int, int]:
    """Registry index → pid of the workers whose record says running."""
    try:
        storage = storage_of(run_dir, url)
        st = optuna.load_study(study_name=name, storage=storage)
    except Exception:  # noqa: BLE001
        return {}
    out = {}
    for k, v in storage.get_study_system_attrs(st._study_id).items():
        if k.startswith("exodesign:worker:") and v.get("status") == "running":
            out[int(k.rsplit(":", 1)[1])] = int(v["pid"])
    return out
