"""The default study's search, timed by part: one generation's evaluation and the work around it.

Run by hand: ``python bench/evaluate.py [--study studies/default.yaml] [--trials 1000] [--repeat 5]``.

1. A search of ``--trials`` trials (:func:`exodesign.optimize.runner.run_study`, the embedded
   journal in a temporary run folder), its wall and CPU time split into ``Problem.evaluate`` and
   the rest: the proposer (``propose``: the sampler's selection and variation; ``tell`` /
   ``finished``: its bookkeeping, the muscle archives), the store's write of each generation
   (``commit``: optuna's journal), and what remains (user attributes, the front, the log).
2. The last generation of that search evaluated again ``--repeat`` times, by part: the nominal
   peaks (``kinematics.peaks``), the fit draws' path lengths (``robustness.draw_path_lengths``),
   the robust sizing LP (``sizing.size_robust``; of it the greedy choice of the draws left out,
   ``sizing._keep_draws``), the fit shares (``robustness.fit_shares``), the torque capacities
   (``Problem.torque_ratios``) and the rest; the median over the repeats.

CPU time is the process's (every thread: the kernels run on all cores), so it stays comparable on
a loaded machine where wall time does not; the load average is printed with the numbers. Prints
a table, then ONE JSON object on its last line with keys ``trials``, ``search`` (``wall_s``,
``cpu_s`` and per part ``{"wall_s", "cpu_s"}``), ``generation`` (designs, per part ``{"wall_ms",
"cpu_ms"}``), ``load_average`` and ``cpus``.
"""
from __future__ import annotations

import argparse
import contextlib
import json
import os
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from exodesign import sizing
from exodesign.optimize import loop
from exodesign.optimize import problem as problem_module
from exodesign.optimize.loop import search_space
from exodesign.optimize.nsga2 import make_proposer
from exodesign.optimize.runner import run_study
from exodesign.optimize.setup import build_problem
from exodesign.study import load_study

STUDY = Path(__file__).resolve().parents[1] / "studies" / "default.yaml"
_MISSING = object()


class Clock:
    """Wall and CPU seconds spent in named parts (nested parts count in their own and the outer)."""

    def __init__(self) -> None:
        self.wall: dict[str, float] = {}
        self.cpu: dict[str, float] = {}

    def wrap(self, name: str, fn):
        def timed(*args, **kwargs):
            w, c = time.perf_counter(), time.process_time()
            try:
                return fn(*args, **kwargs)
            finally:
                self.wall[name] = self.wall.get(name, 0.0) + time.perf_counter() - w
                self.cpu[name] = self.cpu.get(name, 0.0) + time.process_time() - c
        return timed


@contextlib.contextmanager
def patched(targets: list, clock: Clock):
    """Time ``(owner, attribute, part name)`` of ``targets`` while the block runs (an owner's own
    attribute is put back, an inherited or class one uncovered again)."""
    old = [(owner, attr, vars(owner).get(attr, _MISSING)) for owner, attr, _ in targets]
    try:
        for owner, attr, name in targets:
            setattr(owner, attr, clock.wrap(name, getattr(owner, attr)))
        yield clock
    finally:
        for owner, attr, fn in reversed(old):
            if fn is _MISSING:
                delattr(owner, attr)
            else:
                setattr(owner, attr, fn)


def timed_search(study, problem, trials: int):
    """Run the search; (wall s, CPU s, Clock of its parts, the generations' (X, size index))."""
    clock = Clock()
    generations = []
    evaluate = problem.evaluate

    def recording(X, S=None):
        generations.append((np.array(X), None if S is None else np.array(S)))
        return evaluate(X, S)

    opt = study.optimizer
    kind = type(make_proposer(opt.algorithm, opt.population_size, opt.seed, search_space(problem, opt.operators)))
    targets = [(problem, "evaluate", "evaluate"), (kind, "propose", "propose"), (kind, "tell", "tell"),
               (kind, "finished", "finished"), (loop.LocalStore, "commit", "commit")]
    problem.evaluate = recording
    try:
        with tempfile.TemporaryDirectory() as tmp, patched(targets, clock):
            w, c = time.perf_counter(), time.process_time()
            run_study(study, problem, Path(tmp) / "run", trials=trials, progress=False)
            wall, cpu = time.perf_counter() - w, time.process_time() - c
    finally:
        del problem.evaluate                  # the class's method again
    return wall, cpu, clock, generations


def generation_parts(problem, X, S, repeat: int) -> dict:
    """Median wall and CPU ms of each part of ``problem.evaluate(X, S)`` over ``repeat`` runs."""
    targets = [(problem_module, "peaks", "nominal peaks"),
               (problem_module, "draw_path_lengths", "draw path lengths"),
               (problem_module, "size_robust", "size_robust"),
               (sizing, "_keep_draws", "size_robust: _keep_draws"),
               (problem_module, "fit_shares", "fit_shares"),
               (problem, "torque_ratios", "torque ratios")]
    runs = []
    for _ in range(repeat):
        clock = Clock()
        with patched(targets, clock):
            w, c = time.perf_counter(), time.process_time()
            problem.evaluate(X, S)
            clock.wall["evaluate"], clock.cpu["evaluate"] = time.perf_counter() - w, time.process_time() - c
        for k in ("wall", "cpu"):
            d = getattr(clock, k)
            d["rest"] = d["evaluate"] - sum(v for n, v in d.items() if n != "evaluate" and ":" not in n)
        runs.append(clock)
    names = list(runs[0].wall)
    return {n: {"wall_ms": round(1000 * float(np.median([r.wall.get(n, 0.0) for r in runs])), 2),
                "cpu_ms": round(1000 * float(np.median([r.cpu.get(n, 0.0) for r in runs])), 2)} for n in names}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--study", default=str(STUDY))
    ap.add_argument("--trials", type=int, default=1000, help="trials of the timed search (default 1000)")
    ap.add_argument("--repeat", type=int, default=5, help="evaluations of the last generation (default 5)")
    args = ap.parse_args(argv)
    import optuna

    optuna.logging.set_verbosity(optuna.logging.WARNING)
    study, folder = load_study(args.study)
    problem = build_problem(study, folder, args.study)
    problem.evaluate(problem.space.base_vector()[None, :], None)          # compile the kernels first
    load = os.getloadavg()
    wall, cpu, clock, generations = timed_search(study, problem, args.trials)
    parts = {n: {"wall_s": round(clock.wall[n], 3), "cpu_s": round(clock.cpu[n], 3)} for n in clock.wall}
    parts["rest"] = {"wall_s": round(wall - sum(clock.wall.values()), 3),
                     "cpu_s": round(cpu - sum(clock.cpu.values()), 3)}
    X, S = generations[-1]
    gen = generation_parts(problem, X, S, args.repeat)
    load = [round(max(a, b), 2) for a, b in zip(load, os.getloadavg())]
    print(f"search of {args.trials} trials: wall {wall:.2f} s, CPU {cpu:.2f} s (load average {load[0]})",
          file=sys.stderr)
    for n, v in parts.items():
        print(f"  {n:<12} wall {v['wall_s']:8.3f} s   CPU {v['cpu_s']:8.3f} s", file=sys.stderr)
    print(f"one generation ({len(X)} designs), median of {args.repeat}:", file=sys.stderr)
    for n, v in gen.items():
        print(f"  {n:<26} wall {v['wall_ms']:8.1f} ms   CPU {v['cpu_ms']:8.1f} ms", file=sys.stderr)
    print(json.dumps({"trials": args.trials, "search": {"wall_s": round(wall, 3), "cpu_s": round(cpu, 3), **parts},
                      "generation": {"designs": len(X), **gen}, "load_average": load, "cpus": os.cpu_count()}))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
