"""Search quality: exodesign's NSGA-II against pymoo's on a study's problem, and the reference fronts.

Run by hand::

    python bench/search.py [--studies default assisted] [--seeds 1 2 3] [--trials 5000] [--no-pymoo]
    python bench/search.py --reference --studies default --trials 50000 [--seeds 1]

Default mode: for each study and sampler seed (the problem — fit draws, held-out wearers — stays the
study's own), :func:`exodesign.runs.search` and pymoo's ``NSGA2(pop_size)`` (its defaults: SBX,
polynomial mutation, feasibility-first tournament; the raw objectives and constraints of
``Problem.evaluate``) with the same budget. Per run, over all its evaluations: the first generation
with a feasible design (0-based), the feasible share, the sizes of the walking / running / both
Pareto sets (:func:`exodesign.optimize.pareto.pareto_sets`), the hypervolume of the both set at the
study's reference point, its share of the reference front's hypervolume
(``<front dir>/<study>.json`` when its problem digest matches), and the search's wall time [s].

``--reference``: our search with ``--trials`` per seed (default seed 1); writes
``<front dir>/<study>.json`` — the non-dominated set of those runs' feasible objective vectors and
of the existing front of the same problem, if any (a front only gets better).

Works against an older exodesign without ``exodesign.optimize.fronts`` (``PYTHONPATH=… python
bench/search.py --front-dir …``): the front file is then read directly and its digest not checked.
Prints a table, then ONE JSON object on its last line.
"""
from __future__ import annotations

import argparse
import json
import shlex
import shutil
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import pandas as pd

import exodesign
from exodesign.files import write_text
from exodesign.optimize.pareto import (OBJECTIVE_COLUMNS, STORED_SIGN, hypervolume, objective_matrix, pareto_mask,
                                       pareto_sets, study_reference_point, trials_table)
from exodesign.optimize.setup import build_problem
from exodesign.runs import search
from exodesign.study import load_study

try:
    from exodesign.optimize.fronts import ReferenceFront, fronts_folder, problem_digest
except ImportError:                       # an exodesign from before the reference fronts
    ReferenceFront = fronts_folder = problem_digest = None  # type: ignore[assignment,misc]

STUDIES = Path(__file__).resolve().parents[1] / "studies"
BIG = 1e30                                 # what pymoo sees instead of a non-finite value


def default_front_dir() -> Path:
    if fronts_folder is not None:
        return Path(str(fronts_folder()))
    return Path(__file__).resolve().parents[1] / "exodesign" / "data" / "fronts"


def digest(study, problem) -> str | None:
    if problem_digest is None:
        return None
    return problem_digest(study, {g: gd.gaitset for g, gd in problem.gaits.items()})


def read_front(path: Path, study, want: str | None) -> dict | None:
    """The front file's JSON if it is for this problem (digest unchecked when ``want`` is None)."""
    if not path.is_file():
        return None
    d = json.loads(path.read_text())
    if tuple(d.get("objectives", ())) != tuple(study.objectives) or \
            not np.array_equal(d.get("reference_point"), study_reference_point(study)):
        return None
    if want is not None and d.get("problem_digest") != want:
        return None
    return d


def first_feasible(generation: np.ndarray, feasible: np.ndarray) -> int | None:
    g = generation[feasible]
    return int(g.min()) if len(g) else None


def metrics(table: pd.DataFrame, n_trials: int, first_gen: int | None, study, ref_hv: float | None,
            wall_s: float) -> dict:
    """A run's row from its trials table (``feasible``, ``number``, the objective columns)."""
    sets = pareto_sets(table, study.objectives)
    hv = hypervolume(sets["both"].F, study_reference_point(study))
    row = {"trials": int(n_trials), "first_feasible_generation": first_gen,
           "feasible_share": float(table["feasible"].sum()) / n_trials if n_trials else 0.0}
    row.update({f"pareto_{n}": len(sets[n]) if n in sets else None for n in ("walking", "running", "both")})
    row.update(hypervolume_both=hv, hypervolume_share=hv / ref_hv if ref_hv else None, wall_s=round(wall_s, 2))
    return row


def run_ours(study, problem, seed: int, trials: int) -> tuple[pd.DataFrame, dict]:
    run_dir = Path(tempfile.mkdtemp(prefix="exodesign-bench-search-"))
    try:
        t = time.perf_counter()
        r = search(study, problem, run_dir / "run", seed=seed, trials=trials, progress=False)
        wall = time.perf_counter() - t
        table = trials_table(r.study, problem)
    finally:
        shutil.rmtree(run_dir, ignore_errors=True)
    first = next((g.generation for g in r.generations if g.feasible > 0), None)
    return table, {"n_trials": r.n_trials, "first_gen": first, "wall_s": wall}


def run_pymoo(problem, seed: int, trials: int, pop_size: int) -> tuple[pd.DataFrame, dict]:
    from pymoo.algorithms.moo.nsga2 import NSGA2
    from pymoo.core.problem import Problem as PymooProblem
    from pymoo.optimize import minimize

    evaluated: list[tuple[np.ndarray, np.ndarray]] = []    # (F, G) of each generation, as evaluated
    n_con = len(problem.constraint_names)
    bounds = np.asarray(problem.space.bounds, float)

    class Wrapped(PymooProblem):
        def __init__(self) -> None:
            super().__init__(n_var=len(bounds), n_obj=len(problem.objective_names), n_ieq_constr=n_con,
                             xl=bounds[:, 0], xu=bounds[:, 1])

        def _evaluate(self, x, out, *args, **kwargs) -> None:
            ev = problem.evaluate(x, None)
            F, G = np.asarray(ev.F, float), np.asarray(ev.G, float).reshape(len(x), n_con)
            evaluated.append((F, G))
            out["F"] = np.where(np.isfinite(F), F, BIG)
            if n_con:
                out["G"] = np.where(np.isnan(G), BIG, G)

    t = time.perf_counter()
    minimize(Wrapped(), NSGA2(pop_size=pop_size), ("n_eval", trials), seed=seed)
    wall = time.perf_counter() - t
    gen = np.concatenate([np.full(len(F), i) for i, (F, _) in enumerate(evaluated)])[:trials]
    F = np.concatenate([F for F, _ in evaluated])[:trials]
    G = np.concatenate([G for _, G in evaluated])[:trials]
    feasible = np.all(G <= 0.0, axis=1) & np.isfinite(F).all(axis=1)
    table = pd.DataFrame({"number": np.arange(len(F)), "feasible": feasible})
    for j, name in enumerate(problem.objective_names):
        table[OBJECTIVE_COLUMNS[name]] = STORED_SIGN[name] * F[:, j]
    return table, {"n_trials": len(F), "first_gen": first_feasible(gen, feasible), "wall_s": wall}


def setup(name: str):
    study, folder = load_study(STUDIES / f"{name}.yaml")
    problem = build_problem(study, folder)
    bounds = np.asarray(problem.space.bounds, float)
    problem.evaluate(bounds.mean(axis=1)[None, :], None)   # compile the kernels before any timing
    return study, problem


def compare(args) -> dict:
    rows, fronts = [], {}
    if problem_digest is None:
        print("this exodesign has no problem_digest: each reference front is used without checking its digest")
    for name in args.studies:
        study, problem = setup(name)
        front = read_front(args.front_dir / f"{name}.json", study, digest(study, problem))
        ref_hv = hypervolume(np.asarray(front["points"], float), study_reference_point(study)) if front else None
        fronts[name] = {"points": len(front["points"]) if front else None, "hypervolume": ref_hv,
                        "trials": front["trials"] if front else None, "digest_checked": problem_digest is not None}
        operators = getattr(study.optimizer, "operators", "optuna (no optimizer.operators)")
        for seed in args.seeds:
            for optimizer in ["exodesign"] + (["pymoo"] if args.pymoo else []):
                if optimizer == "exodesign":
                    table, info = run_ours(study, problem, seed, args.trials)
                else:
                    table, info = run_pymoo(problem, seed, args.trials, study.optimizer.population_size)
                row = {"study": name, "optimizer": optimizer, "seed": seed,
                       "operators": operators if optimizer == "exodesign" else "pymoo NSGA2 defaults"}
                row.update(metrics(table, info["n_trials"], info["first_gen"], study, ref_hv, info["wall_s"]))
                rows.append(row)
                print(f"{name} {optimizer} seed {seed}: {row['trials']} trials in {row['wall_s']:.1f} s",
                      file=sys.stderr, flush=True)
    print_table(rows)
    return {"mode": "compare", "package": exodesign.__file__, "trials": args.trials, "seeds": args.seeds,
            "fronts": fronts, "runs": rows}


def fmt(v, spec: str) -> str:
    return "–" if v is None or v != v else format(v, spec)


def mean(values: list) -> float | None:
    """Mean of the values, None if any is None (a metric not defined for every seed)."""
    return None if any(v is None for v in values) else float(np.mean(values))


def print_table(rows: list[dict]) -> None:
    head = (f"{'study':<9} {'optimizer':<10} {'seed':>4} {'1st feas':>8} {'feas %':>7} {'walk':>5} {'run':>5} "
            f"{'both':>5} {'HV both':>10} {'% ref HV':>8} {'wall s':>7}")
    print(head)
    print("-" * len(head))
    keys = ("first_feasible_generation", "feasible_share", "pareto_walking", "pareto_running", "pareto_both",
            "hypervolume_both", "hypervolume_share", "wall_s")
    groups: dict[tuple, list[dict]] = {}
    for r in rows:
        groups.setdefault((r["study"], r["optimizer"]), []).append(r)
    for (study, optimizer), grp in groups.items():
        for label, r in [(str(r["seed"]), r) for r in grp] + [("mean", {k: mean([r[k] for r in grp]) for k in keys})]:
            share = None if r["hypervolume_share"] is None else 100 * r["hypervolume_share"]
            n = ".1f" if label == "mean" else "d"
            sizes = " ".join(f"{fmt(r[f'pareto_{k}'], n):>5}" for k in ("walking", "running", "both"))
            print(f"{study:<9} {optimizer:<10} {label:>4} {fmt(r['first_feasible_generation'], n):>8} "
                  f"{100 * r['feasible_share']:7.2f} {sizes} {r['hypervolume_both']:10.4g} {fmt(share, '.2f'):>8} "
                  f"{r['wall_s']:7.1f}")


def reference(args) -> dict:
    if ReferenceFront is None:
        raise SystemExit("--reference needs exodesign.optimize.fronts (this exodesign has none)")
    command = "python " + shlex.join(sys.argv)
    out = {}
    for name in args.studies:
        study, problem = setup(name)
        want = digest(study, problem)
        assert want is not None
        path = args.front_dir / f"{name}.json"
        points, trials, runs = [], 0, []
        for seed in args.seeds:
            table, info = run_ours(study, problem, seed, args.trials)
            points.append(objective_matrix(table[table["feasible"].astype(bool)], study.objectives))
            trials += int(info["n_trials"])
            runs.append({"seed": seed, "trials": int(info["n_trials"]), "feasible": int(table["feasible"].sum()),
                         "wall_s": round(info["wall_s"], 1)})
            print(f"{name} seed {seed}: {info['n_trials']} trials, {runs[-1]['feasible']} feasible, "
                  f"{info['wall_s']:.1f} s", file=sys.stderr, flush=True)
        old = read_front(path, study, want)
        if old is not None:
            points.append(np.asarray(old["points"], float).reshape(-1, len(study.objectives)))
            trials += int(old["trials"])
        P = np.concatenate(points) if points else np.zeros((0, len(study.objectives)))
        P = np.unique(P[pareto_mask(P) & np.isfinite(P).all(axis=1)], axis=0)
        front = ReferenceFront(study=name, digest=want, objectives=tuple(study.objectives),
                               reference_point=study_reference_point(study), points=P, trials=trials,
                               command=command)
        path.parent.mkdir(parents=True, exist_ok=True)
        write_text(path, front_text(front.to_json()))
        old_hv = hypervolume(np.asarray(old["points"], float), front.reference_point) if old else None
        out[name] = {"path": str(path), "points": len(P), "hypervolume": front.hypervolume, "trials": trials,
                     "merged_existing": old is not None, "previous_hypervolume": old_hv, "runs": runs}
        print(f"{name}: {len(P)} points, hypervolume {front.hypervolume:.6g} (previous "
              f"{fmt(old_hv, '.6g')}), {trials} trials → {path}")
    return {"mode": "reference", "package": exodesign.__file__, "command": command, "fronts": out}


def front_text(d: dict) -> str:
    """The front's JSON: its fields indented, one point a line."""
    head = json.dumps({k: v for k, v in d.items() if k != "points"}, indent=2)[:-2]
    points = ",\n    ".join(json.dumps(p) for p in d["points"])
    return head + (f',\n  "points": [\n    {points}\n  ]\n}}\n' if points else ',\n  "points": []\n}\n')


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--studies", nargs="+", default=None, help="study names in studies/ (default: default assisted; "
                                                              "--reference: default)")
    ap.add_argument("--seeds", nargs="+", type=int, default=None,
                    help="sampler seeds (default 1 2 3; --reference: 1)")
    ap.add_argument("--trials", type=int, default=None, help="trials per run (default 5000; --reference: 50000)")
    ap.add_argument("--pymoo", action=argparse.BooleanOptionalAction, default=True,
                    help="also run pymoo's NSGA-II (default: yes)")
    ap.add_argument("--reference", action="store_true", help="build the reference fronts instead")
    ap.add_argument("--front-dir", type=Path, default=None, help="folder of <study>.json reference fronts "
                                                                 "(default: the package's)")
    args = ap.parse_args(argv)
    args.studies = args.studies or (["default"] if args.reference else ["default", "assisted"])
    args.seeds = args.seeds or ([1] if args.reference else [1, 2, 3])
    args.trials = args.trials or (50_000 if args.reference else 5000)
    args.front_dir = args.front_dir or default_front_dir()
    import optuna

    optuna.logging.set_verbosity(optuna.logging.WARNING)
    out = reference(args) if args.reference else compare(args)
    sys.stdout.flush()
    print(json.dumps(out))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
