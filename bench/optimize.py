"""Runner throughput: designs per second, persisted, through optuna NSGA-II.

Run by hand: ``python bench/optimize.py [--designs 10000] [--population 100] [--naive-trials 300]``.
Prints details, then ONE JSON object on its last line with keys ``designs``, ``subjects``,
``wall_s``, ``designs_per_s``, ``naive_designs_per_s`` (plus a few extra sizes).

* main path: :func:`exodesign.optimize.runner.run_study` — NSGA-II (the native proposer, the same
  trials as optuna's ``NSGAIISampler``), propose a generation, one ``problem.evaluate`` call,
  persist the generation in the embedded journal file (``run_dir/study.journal``, one append +
  fsync per generation); ``designs`` trials over all default-population subjects × walking +
  running; ``wall_s`` is the whole call (setup, loop, persistence, reopening the stored study);
  ``journal_bytes_per_trial`` the journal's size over the trials;
* naive: a plain ``study.optimize(objective, n_trials=…)`` loop on the same problem and the same
  storage kind (optuna's own ``JournalFileBackend``): the objective suggests each variable,
  evaluates one design with ``problem.evaluate``, sets every constraint with
  ``trial.set_constraint`` and returns the objectives.

Both evaluate with the same compiled kernels (warmed up before timing). The run folders go to a
temporary directory (``--run-dir`` to keep them).
"""
from __future__ import annotations

import argparse
import json
import os
import shutil
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import optuna

from exodesign.gait import load_population
from exodesign.optimize.problem import Problem
from exodesign.optimize.runner import run_study
from exodesign.optimize.space import DesignSpaceMap
from exodesign.presets import paper_design
from exodesign.study import study_from_dict


def make_problem(population_size: int, designs: int, seed: int):
    st = study_from_dict({
        "name": "bench",
        "design_space": {"variables": [{"delta_m": [-0.03, 0.03]}]},
        "optimizer": {"algorithm": "nsga2", "population_size": population_size, "trials": designs, "seed": seed},
    })
    pop = load_population()
    gaits = {g: pop.gait(g) for g in ("walking", "running")}
    space = DesignSpaceMap(st.design_space, paper_design())
    return st, Problem(st, space, gaits), {g: gs.n_subjects for g, gs in gaits.items()}


def naive_rate(st, problem, n_trials: int, folder: Path) -> tuple[float, int]:
    space = problem.space
    bounds = np.asarray(space.bounds, float)
    names = list(space.names)
    cnames = list(problem.constraint_names)

    def objective(trial):
        x = np.array([trial.suggest_float(n, float(lo), float(hi)) for n, (lo, hi) in zip(names, bounds)])
        ev = problem.evaluate(x[None, :])
        for c, g in zip(cnames, ev.G[0]):
            trial.set_constraint(c, float(g))
        return tuple(float(f) for f in ev.F[0])

    folder.mkdir(parents=True, exist_ok=True)
    storage = optuna.storages.JournalStorage(optuna.storages.journal.JournalFileBackend(str(folder / "study.journal")))
    study = optuna.create_study(study_name="naive", storage=storage, directions=["minimize"] * len(problem.objective_names),
                                sampler=optuna.samplers.NSGAIISampler(population_size=st.optimizer.population_size,
                                                                      seed=st.optimizer.seed))
    t = time.perf_counter()
    study.optimize(objective, n_trials=n_trials)
    dt = time.perf_counter() - t
    return n_trials / dt, len(study.get_trials(deepcopy=False, states=(optuna.trial.TrialState.COMPLETE,)))


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--designs", type=int, default=10_000)
    ap.add_argument("--population", type=int, default=100)
    ap.add_argument("--naive-trials", type=int, default=300)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--run-dir", default=None, help="keep the run folders here (default: a temporary folder)")
    args = ap.parse_args(argv)
    optuna.logging.set_verbosity(optuna.logging.WARNING)

    st, problem, subjects = make_problem(args.population, args.designs, args.seed)
    n_subjects = sum(subjects.values())
    print(f"problem: {len(problem.space.names)} variables, {len(problem.space.size_choices)} size choices, "
          f"{len(problem.objective_names)} objectives, {len(problem.constraint_names)} constraints; subjects "
          + ", ".join(f"{g} {n}" for g, n in subjects.items()) + f" (total {n_subjects})")
    print(f"cpu cores: {os.cpu_count()}, optuna {optuna.__version__}")
    # warm-up: compiled kernels, caches
    rng = np.random.default_rng(0)
    b = np.asarray(problem.space.bounds)
    Xw = rng.uniform(b[:, 0], b[:, 1], (args.population, len(b)))
    problem.evaluate(Xw[:1])
    t = time.perf_counter()
    problem.evaluate(Xw)
    eval_rate = args.population / (time.perf_counter() - t)
    print(f"problem.evaluate alone: {eval_rate:,.0f} designs/s at {args.population} per call")

    root = Path(args.run_dir) if args.run_dir else Path(tempfile.mkdtemp(prefix="exodesign-bench-"))
    try:
        main_dir = root / "main"
        if main_dir.exists():
            shutil.rmtree(main_dir)
        t = time.perf_counter()
        res = run_study(st, problem, main_dir, trials=args.designs, progress=False)
        wall = time.perf_counter() - t
        journal = main_dir / "study.journal"
        journal_bytes = journal.stat().st_size
        t = time.perf_counter()
        stored = optuna.load_study(study_name=st.name, storage=optuna.storages.JournalStorage(
            optuna.storages.journal.JournalFileBackend(str(journal))))
        n_stored = len(stored.get_trials(deepcopy=False, states=(optuna.trial.TrialState.COMPLETE,)))
        reload_s = time.perf_counter() - t
        print(f"main: {res.n_trials} designs in {wall:.2f} s ({res.n_trials / wall:,.0f}/s), "
              f"{len(res.generations)} generations, {res.n_feasible} feasible, hypervolume {res.hypervolume}")
        print(f"      journal {journal.stat().st_size / 1e6:.1f} MB, {n_stored} COMPLETE trials on reload "
              f"with optuna's JournalFileBackend ({reload_s:.2f} s)")
        assert n_stored == args.designs, (n_stored, args.designs)
        naive, n_naive = naive_rate(st, problem, args.naive_trials, root / "naive")
        print(f"naive: study.optimize one trial at a time, JournalFileBackend: {n_naive} trials, {naive:,.1f}/s")
    finally:
        if not args.run_dir:
            shutil.rmtree(root, ignore_errors=True)
    out = {"designs": int(res.n_trials), "subjects": int(n_subjects), "wall_s": round(wall, 3),
           "designs_per_s": round(res.n_trials / wall, 1), "naive_designs_per_s": round(naive, 1),
           "naive_trials": int(n_naive), "population_size": args.population, "generations": len(res.generations),
           "evaluate_designs_per_s": round(eval_rate, 1),
           "journal_bytes_per_trial": round(journal_bytes / max(1, res.n_trials))}
    sys.stdout.flush()
    print(json.dumps(out))


if __name__ == "__main__":
    main()
