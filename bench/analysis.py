"""Time of the analysis after the search, phase by phase, on a run folder (run by hand).

    python bench/analysis.py RUN_DIR [--repeat 1] [--keep OUT_DIR] [--no-figures]

Runs what ``exodesign report RUN_DIR`` runs (``runs.report_from_run_dir``) on a copy of the run
folder (RUN_DIR itself is never written; ``--keep`` keeps the copy) and times each phase, wall
and CPU: ``cpu_s`` of the whole process while the phase ran (``time.process_time``, every
thread), ``thread_cpu_s`` of the thread that ran it (``time.thread_time``; numba's kernel threads
not counted):

* ``load`` — the study, its problem (the population prepared) and the optuna storage (the
  total less the phases below);
* ``analyse`` — :func:`exodesign.optimize.results.analyse_run`, of which ``polish`` (scipy
  COBYLA on the knee point, in a thread of its own beside the design files, their check and the
  size chart's rows of the unpolished candidates: its wall and its thread's CPU are its own, and
  it is not subtracted from the rest), ``size_chart`` (the rest of the chart), ``verdict`` (fit,
  margins, tolerances) and the rest (trials table, the exported designs' evaluation, design files
  and their check, the chart rows beside the polish, the figures' design);
* ``views`` — :func:`exodesign.optimize.views.run_views` (what ``report.html`` shows);
* ``write`` — :func:`exodesign.report.optimize_report.write_run_folder`, of which ``figures``
  (matplotlib, PNG + PDF), ``html`` (``report.html``) and the rest (CSV, YAML, JSON, report.md).

Also counted: ``Problem.evaluate`` calls and the designs they evaluated. The machine's load
average before and after is printed with the numbers (timings on a shared machine are noisy:
compare CPU times). Prints details, then ONE JSON object on its last line.
"""
from __future__ import annotations

import argparse
import json
import os
import shutil
import sys
import tempfile
import time
from contextlib import contextmanager
from dataclasses import replace
from pathlib import Path


class Clock:
    """Wall, process CPU and calling-thread CPU seconds accumulated per phase name."""

    def __init__(self):
        self.wall: dict = {}
        self.cpu: dict = {}
        self.thread_cpu: dict = {}

    @contextmanager
    def phase(self, name: str):
        w, c, t = time.perf_counter(), time.process_time(), time.thread_time()
        try:
            yield
        finally:
            self.wall[name] = self.wall.get(name, 0.0) + time.perf_counter() - w
            self.cpu[name] = self.cpu.get(name, 0.0) + time.process_time() - c
            self.thread_cpu[name] = self.thread_cpu.get(name, 0.0) + time.thread_time() - t

    def wrap(self, owner, attr: str, name: str, results: dict | None = None):
        """Time every call of ``owner.attr`` as phase ``name``, keeping its last result in
        ``results[name]`` if given; returns the undo."""
        original = getattr(owner, attr)
        clock = self

        def timed(*args, **kw):
            with clock.phase(name):
                out = original(*args, **kw)
            if results is not None:
                results[name] = out
            return out

        setattr(owner, attr, timed)
        return lambda: setattr(owner, attr, original)


#: Phases run in a thread of their own, beside the rest of their parent phase (not subtracted from it).
OVERLAPPING = ("analyse.polish",)


def run_once(run_dir: Path, make_figures: bool) -> dict:
    from exodesign import runs, sizes
    from exodesign.optimize import polish, results
    from exodesign.optimize.problem import Problem
    from exodesign.report import optimize_report

    clock = Clock()
    calls = {"evaluate_calls": 0, "evaluated_designs": 0}
    evaluate = Problem.evaluate

    def counted(self, X, size_index=None):
        calls["evaluate_calls"] += 1
        calls["evaluated_designs"] += len(X) if getattr(X, "ndim", 1) > 1 else 1
        return evaluate(self, X, size_index)

    kept: dict = {}
    undo = [clock.wrap(runs, "analyse_run", "analyse", kept), clock.wrap(runs, "run_views", "views"),
            clock.wrap(runs, "write_run_folder", "write"),
            clock.wrap(polish, "polish", "analyse.polish"), clock.wrap(sizes, "size_chart", "analyse.size_chart"),
            clock.wrap(results, "verdict", "analyse.verdict"),
            clock.wrap(optimize_report, "_write_figures", "write.figures"),
            clock.wrap(optimize_report, "write_report_html", "write.html")]
    Problem.evaluate = counted
    try:
        with clock.phase("total"):
            runs.report_from_run_dir(run_dir, make_figures=make_figures)
    finally:
        for u in reversed(undo):
            u()
        Problem.evaluate = evaluate
    analysis = kept["analyse"]
    for d in (clock.wall, clock.cpu, clock.thread_cpu):
        d["load"] = d["total"] - sum(d.get(k, 0.0) for k in ("analyse", "views", "write"))
    out = {}
    for name in clock.wall:
        out[name] = {"wall_s": round(clock.wall[name], 3), "cpu_s": round(clock.cpu[name], 3),
                     "thread_cpu_s": round(clock.thread_cpu[name], 3)}
    for parent in ("analyse", "write"):
        subs = [k for k in out if k.startswith(parent + ".") and k not in OVERLAPPING]
        if parent in out:
            out[parent + ".rest"] = {k: round(out[parent][k] - sum(out[s][k] for s in subs), 3)
                                     for k in ("wall_s", "cpu_s", "thread_cpu_s")}
    return {"phases": dict(sorted(out.items())), **calls,
            "polish_evaluations": [p["evaluations"] for p in analysis.polished],
            "size_chart_problem_calls": None if analysis.chart is None else analysis.chart.n_problem_calls}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("run_dir", type=Path)
    ap.add_argument("--repeat", type=int, default=1)
    ap.add_argument("--keep", type=Path, default=None, help="keep the rewritten copy here")
    ap.add_argument("--no-figures", action="store_true")
    a = ap.parse_args(argv)
    if not (a.run_dir / "study.journal").exists() and not (a.run_dir / "run.json").exists():
        ap.error(f"{a.run_dir} is not a run folder")
    import numba

    runs_out = []
    for r in range(a.repeat):
        tmp = Path(tempfile.mkdtemp(prefix="exodesign-bench-analysis-"))
        copy = tmp / a.run_dir.name
        shutil.copytree(a.run_dir, copy)
        load0 = os.getloadavg()
        res = run_once(copy, not a.no_figures)
        res["loadavg_before"], res["loadavg_after"] = [round(v, 2) for v in load0], [round(v, 2) for v in os.getloadavg()]
        runs_out.append(res)
        for name, v in res["phases"].items():
            print(f"run {r}: {name:20s} wall {v['wall_s']:8.2f} s   cpu {v['cpu_s']:8.2f} s   "
                  f"thread cpu {v['thread_cpu_s']:8.2f} s", file=sys.stderr)
        print(f"run {r}: Problem.evaluate {res['evaluate_calls']} calls, {res['evaluated_designs']} designs; "
              f"load average {res['loadavg_before']} → {res['loadavg_after']}", file=sys.stderr)
        if a.keep is not None and r == a.repeat - 1:
            if a.keep.exists():
                shutil.rmtree(a.keep)
            shutil.move(str(copy), a.keep)
        shutil.rmtree(tmp, ignore_errors=True)
    out = {"run_dir": str(a.run_dir), "cpus": os.cpu_count(), "numba_threads": numba.config.NUMBA_NUM_THREADS,
           "runs": runs_out,
           "total_wall_s_min": min(r["phases"]["total"]["wall_s"] for r in runs_out),
           "total_cpu_s_min": min(r["phases"]["total"]["cpu_s"] for r in runs_out)}
    print(json.dumps(out))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
