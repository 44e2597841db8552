"""Processes for the reliability tests: ``python -m tests.reliability._child MODE …`` (from the repo root).

launch RUN_DIR   — :func:`run_workers` on the synthetic problem; last stdout line: a JSON summary;
                   exit 0 done, 2 StorageError (message on stderr), 130 interrupted
worker           — one :func:`run_worker` in this process (``--storage`` required)
die-holding-lock JOURNAL [--partial] [--wait-stdin] — take the shared journal lock (and write half a record), then SIGKILL itself
die-in-transaction URL STUDY — hold the study row lock in an open transaction with new rows, then SIGKILL itself
"""
from __future__ import annotations

import argparse
import json
import os
import resource
import signal
import sys


def _study_and_problem(a):
    from tests.optimize._synthetic import SyntheticProblem, synthetic_study

    return (synthetic_study(name=a.name, population_size=a.pop, trials=a.trials, seed=a.seed, algorithm=a.algorithm,
                            deterministic=a.deterministic),
            SyntheticProblem(n_var=a.n_var, delay_s=a.delay, hang_flag=a.hang_flag, hang_after=a.hang_after))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("mode")
    ap.add_argument("target", nargs="?")
    ap.add_argument("extra", nargs="?")
    ap.add_argument("--storage", default=None)
    ap.add_argument("--workers", type=int, default=1)
    ap.add_argument("--trials", type=int, default=200)
    ap.add_argument("--pop", type=int, default=20)
    ap.add_argument("--delay", type=float, default=0.0)
    ap.add_argument("--algorithm", default="nsga2")
    ap.add_argument("--seed", type=int, default=3)
    ap.add_argument("--n-var", type=int, default=6)
    ap.add_argument("--name", default="t")
    ap.add_argument("--resume", action="store_true")
    ap.add_argument("--deterministic", action="store_true")
    ap.add_argument("--partial", action="store_true")
    ap.add_argument("--wait-stdin", action="store_true", help="die-holding-lock, hammer: wait for a line on stdin first")
    ap.add_argument("--hang-flag", default=None, help="the first worker past --hang-after calls hangs (pid → file)")
    ap.add_argument("--hang-after", type=int, default=0)
    ap.add_argument("--fsize-limit", type=int, default=None, help="RLIMIT_FSIZE [bytes] (a full disk)")
    ap.add_argument("--drop-to-uid", type=int, default=None, help="become this user after the imports (root only)")
    a = ap.parse_args(argv)

    if a.fsize_limit is not None:
        signal.signal(signal.SIGXFSZ, signal.SIG_IGN)      # writes past the limit fail with EFBIG instead
        resource.setrlimit(resource.RLIMIT_FSIZE, (a.fsize_limit, a.fsize_limit))

    if a.mode == "die-holding-lock":
        from exodesign.optimize.storage import SharedJournalLock

        if a.wait_stdin:                    # imported and ready: take the lock when told to
            print("ready", flush=True)
            sys.stdin.readline()
        lock = SharedJournalLock(a.target)
        lock.acquire()
        if a.partial:
            with open(a.target, "ab") as f:
                f.write(b'{"op_code":4,"worker_id":"dying","study_id":0,"stat')
                f.flush()
                os.fsync(f.fileno())
        print("holding", flush=True)
        os.kill(os.getpid(), signal.SIGKILL)

    if a.mode == "die-in-transaction":
        import optuna
        import sqlalchemy as sa
        from optuna.storages._rdb import models
        from optuna.trial import TrialState

        from exodesign.optimize.storage import _rdb_lock_study

        storage = optuna.storages.RDBStorage(a.target)
        sid = storage.get_study_id_from_name(a.extra)
        session = storage.scoped_session()
        _rdb_lock_study(session, sid)
        session.execute(sa.insert(models.TrialModel.__table__),
                        [{"number": 10_000 + i, "study_id": sid, "state": TrialState.COMPLETE} for i in range(5)])
        session.flush()
        print("holding", flush=True)
        os.kill(os.getpid(), signal.SIGKILL)

    if a.mode == "hammer":
        # commit batches of `pop` finished trials as fast as possible until the budget is full
        import optuna
        from optuna.distributions import FloatDistribution

        from exodesign.optimize.storage import SharedStore, open_storage

        optuna.logging.set_verbosity(optuna.logging.WARNING)
        handle = open_storage(a.storage, shared=True)
        sid = handle.storage.get_study_id_from_name(a.name)
        store = SharedStore(handle, sid)
        if a.wait_stdin:                    # all writers start together when told to
            print("ready", flush=True)
            sys.stdin.readline()
        n = 0
        while True:
            batch = [optuna.trial.create_trial(params={"x": (os.getpid() % 1000) / 1000}, values=[float(i), 1.0],
                                               distributions={"x": FloatDistribution(0, 1)},
                                               user_attrs={"generation": n, "worker": os.getpid()})
                     for i in range(a.pop)]
            got = store.commit(batch, a.trials)
            n += len(got)
            if len(got) < len(batch):
                break
        print(json.dumps({"pid": os.getpid(), "written": n}), flush=True)
        return 0

    from exodesign.errors import ExodesignError
    from exodesign.optimize.workers import run_worker, run_workers

    study, problem = _study_and_problem(a)
    if a.drop_to_uid is not None:            # root ignores permission bits: be an ordinary user from here on
        import moocore  # noqa: F401 — what the run imports lazily, while the files are still readable
        import pwd

        os.setgid(pwd.getpwuid(a.drop_to_uid).pw_gid)
        os.setuid(a.drop_to_uid)
    try:
        if a.mode == "launch":
            res = run_workers(study, problem, a.target, storage_url=a.storage, workers=a.workers, resume=a.resume,
                              progress=False)
            out = {"n_trials": res.n_trials, "n_feasible": res.n_feasible, "status": res.status,
                   "stopped_by": res.stopped_by, "notes": res.notes, "wall_s": res.wall_time_s}
        elif a.mode == "worker":
            res = run_worker(study, problem, a.storage, trials=a.trials)
            out = res.record()
        else:
            ap.error(f"unknown mode {a.mode}")
    except ExodesignError as e:
        print(f"error: {e}", file=sys.stderr, flush=True)
        return 2
    except KeyboardInterrupt:
        return 130
    print(json.dumps(out, default=str), flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
