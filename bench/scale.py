"""Scaling: designs per second with 1, 2 and 4 workers on one study, and evaluator cost per population size.

Run by hand: ``python bench/scale.py [--designs 4000] [--population 100] [--workers 1,2,4]
[--subjects 10,100,1000] [--modes free,deterministic] [--postgres URL | --no-postgres]``. Prints details, then ONE JSON object
on its last line:

* ``journal``: ``{"1": designs/s, "2": …, "4": …}`` — :func:`exodesign.optimize.workers.run_workers`
  on the embedded journal default, the default study's design space (28 variables, 15
  constraints) over all 98 default-population subjects, NSGA-II, ``--designs`` trials; the wall
  time of the whole call (fork, setup, loop, every worker's sync, the final reload);
* ``postgres``: the same on PostgreSQL (``--postgres URL``, ``EXODESIGN_BENCH_POSTGRES_URL``, or a
  throwaway cluster started here when Debian's server binaries are installed; ``null`` if none);
* ``evaluator``: per population size n (n subjects resampled from the default population, each
  evaluated walking and running: ``subjects`` = 2n gait cycles): ``s_per_design`` and
  ``us_per_design_subject`` (per design and gait cycle) of one ``problem.evaluate`` call on
  ``--population`` designs (best of 3, after a warm-up) — linear growth means a constant
  ``us_per_design_subject``;
* ``deterministic`` (with ``--modes free,deterministic``): ``{"journal": {...}, "postgres": {...}}``,
  the same runs in the deterministic mode (``optimizer.deterministic``), and ``deterministic_cost``:
  free rate / deterministic rate per storage and worker count;
* ``cpu_cores``, ``designs``, ``population_size``, ``subjects``.

Workers beyond the number of cores share them: on a 2-core machine 4 workers cannot be faster
than 2.
"""
from __future__ import annotations

import argparse
import contextlib
import glob
import json
import os
import shutil
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import optuna

from exodesign.optimize.setup import build_problem
from exodesign.optimize.workers import run_workers
from exodesign.study import study_from_dict

ROOT = Path(__file__).resolve().parents[1]


def default_study(designs: int, population_size: int, resample: int | None = None, name="scale"):
    import yaml

    d = yaml.safe_load((ROOT / "studies" / "default.yaml").read_text())
    d["name"] = name
    d["optimizer"].update(trials=designs, population_size=population_size, polish="none")
    if resample:
        d["population"]["resample"] = {"n": resample, "height_mean_m": 1.72, "height_sd_m": 0.09, "seed": 0}
    return study_from_dict(d)


@contextlib.contextmanager
def throwaway_postgres():
    """A PostgreSQL cluster on loopback in a temp folder (as ``postgres`` when root); its URL or None."""
    bins = sorted(glob.glob("/usr/lib/postgresql/*/bin"), reverse=True)
    which = shutil.which("pg_ctl")
    if which:
        bins.append(str(Path(which).resolve().parent))
    bindir = next((Path(b) for b in bins if (Path(b) / "initdb").exists()), None)
    if bindir is None:
        yield None
        return
    tmp = Path(tempfile.mkdtemp(prefix="exodesign-bench-pg-"))
    kw = {}
    if os.geteuid() == 0:
        import pwd

        pw = pwd.getpwnam("postgres")
        os.chown(tmp, pw.pw_uid, pw.pw_gid)
        kw = {"user": pw.pw_uid, "group": pw.pw_gid}
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    run = lambda *a: subprocess.run([str(bindir / a[0]), *a[1:]], capture_output=True, text=True,  # noqa: E731
                                    cwd=tmp, timeout=120, **kw)
    try:
        r = run("initdb", "-D", str(tmp / "data"), "-A", "trust", "-U", "postgres", "--no-sync")
        if r.returncode == 0:
            r = run("pg_ctl", "-D", str(tmp / "data"), "-l", str(tmp / "log"), "-w", "-o",
                    f"-p {port} -k {tmp} -c listen_addresses=127.0.0.1", "start")
        yield f"postgresql://postgres@127.0.0.1:{port}/postgres" if r.returncode == 0 else None
    finally:
        run("pg_ctl", "-D", str(tmp / "data"), "-m", "immediate", "stop")
        shutil.rmtree(tmp, ignore_errors=True)


def rate(study, problem, workers: int, storage_url, root: Path, tag: str) -> float:
    run_dir = root / f"{tag}-{workers}"
    shutil.rmtree(run_dir, ignore_errors=True)
    t = time.perf_counter()
    res = run_workers(study, problem, run_dir, storage_url=storage_url, workers=workers, progress=False)
    wall = time.perf_counter() - t
    assert res.n_trials == study.optimizer.trials, (res.n_trials, study.optimizer.trials)
    r = res.n_trials / wall
    print(f"{tag:8s} {workers} worker(s): {res.n_trials} designs in {wall:6.2f} s = {r:7,.0f} designs/s "
          f"({res.n_feasible} feasible)", flush=True)
    return round(r, 1)


def evaluator_cost(n: int, population_size: int) -> dict:
    study = default_study(100, population_size, resample=n)
    problem = build_problem(study, ROOT / "studies")
    subjects = sum(g.prepared.n_subjects for g in problem.gaits.values())
    b = np.asarray(problem.space.bounds)
    X = np.random.default_rng(0).uniform(b[:, 0], b[:, 1], (population_size, len(b)))
    problem.evaluate(X)
    best = np.inf
    for _ in range(3):
        t = time.perf_counter()
        problem.evaluate(X)
        best = min(best, time.perf_counter() - t)
    out = {"subjects": int(subjects), "s_per_call": round(best, 5), "s_per_design": best / population_size,
           "us_per_design_subject": round(1e6 * best / population_size / subjects, 3)}
    print(f"evaluator: {n:5d} subjects resampled per gait ({subjects} gait cycles searched, the held-out share aside): "
          f"{best * 1e3:8.1f} ms per {population_size} designs, {out['us_per_design_subject']:.2f} µs per design·cycle",
          flush=True)
    return out


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--designs", type=int, default=4000)
    ap.add_argument("--population", type=int, default=100)
    ap.add_argument("--workers", default="1,2,4")
    ap.add_argument("--subjects", default="10,100,1000", help="population sizes for the evaluator cost (per gait)")
    ap.add_argument("--postgres", default=os.environ.get("EXODESIGN_BENCH_POSTGRES_URL"))
    ap.add_argument("--no-postgres", action="store_true")
    ap.add_argument("--modes", default="free", help="free, deterministic or both (comma-separated)")
    args = ap.parse_args(argv)
    modes = args.modes.split(",")
    optuna.logging.set_verbosity(optuna.logging.WARNING)
    counts = [int(x) for x in args.workers.split(",")]
    study = default_study(args.designs, args.population)
    problem = build_problem(study, ROOT / "studies")
    problem.evaluate(np.asarray(problem.space.bounds).mean(axis=1)[None, :])      # compile before forking
    subjects = {g: gd.prepared.n_subjects for g, gd in problem.gaits.items()}
    print(f"cores {os.cpu_count()}, optuna {optuna.__version__}; {problem.space.n_variables} variables, "
          f"{len(problem.constraint_names)} constraints, subjects {subjects}; {args.designs} designs, "
          f"population {args.population}", flush=True)
    root = Path(tempfile.mkdtemp(prefix="exodesign-scale-"))
    out = {"cpu_cores": os.cpu_count(), "designs": args.designs, "population_size": args.population,
           "subjects": subjects, "journal": {}, "postgres": None, "evaluator": {}}
    studies = {m: study.model_copy(update={"optimizer": study.optimizer.model_copy(
        update={"deterministic": m == "deterministic"})}) for m in modes}
    found = {m: {"journal": {}, "postgres": None} for m in modes}
    try:
        for m in modes:
            for w in counts:
                found[m]["journal"][str(w)] = rate(studies[m], problem, w, None, root, f"journal-{m}")
        pg = contextlib.nullcontext(args.postgres) if args.postgres or args.no_postgres else throwaway_postgres()
        with pg as url:
            if url and not args.no_postgres:
                import sqlalchemy as sa

                for m in modes:
                    found[m]["postgres"] = {}
                    for w in counts:
                        db = f"scale_{m}_{w}_{os.getpid()}"
                        eng = sa.create_engine(url, isolation_level="AUTOCOMMIT")
                        with eng.connect() as c:
                            c.execute(sa.text(f'DROP DATABASE IF EXISTS "{db}"'))
                            c.execute(sa.text(f'CREATE DATABASE "{db}"'))
                        eng.dispose()
                        found[m]["postgres"][str(w)] = rate(studies[m], problem, w,
                                                            url.rsplit("/", 1)[0] + "/" + db, root, f"postgres-{m}")
            else:
                print("postgres: no server (give --postgres URL or install Debian's postgresql)")
        if "free" in found:
            out.update(found["free"])
        if "deterministic" in found:
            out["deterministic"] = found["deterministic"]
            if "free" in found:
                out["deterministic_cost"] = {
                    kind: {w: round(found["free"][kind][w] / r, 2) for w, r in found["deterministic"][kind].items()}
                    for kind in ("journal", "postgres") if found["free"][kind] and found["deterministic"][kind]}
    finally:
        shutil.rmtree(root, ignore_errors=True)
    for n in [int(x) for x in args.subjects.split(",")]:
        out["evaluator"][str(n)] = evaluator_cost(n, args.population)
    ev = out["evaluator"]
    if len(ev) >= 2:
        ks = sorted(ev, key=int)
        out["evaluator_growth"] = {f"{a}->{b}": round(ev[b]["s_per_design"] / ev[a]["s_per_design"], 2)
                                   for a, b in zip(ks, ks[1:])}
    sys.stdout.flush()
    print(json.dumps(out))


if __name__ == "__main__":
    main()
