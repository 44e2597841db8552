"""The run workflow: search a study into a run folder, analyse its trials, write its results.

``exodesign optimize``, ``sweep``, ``worker`` and ``report`` all go through here:

* :func:`search` — the one search loop (``runner.run_study``, or ``workers.run_workers`` when the
  run uses worker processes or a shared storage);
* :func:`report_run` — :func:`exodesign.optimize.results.analyse_run` (no files) and, with
  figures, :func:`exodesign.optimize.views.run_views` (what ``report.html`` shows), then
  :func:`exodesign.report.optimize_report.write_run_folder` (files only);
* :func:`optimize_into` — both, for a run folder that may be fresh or resumed;
* :func:`report_from_run_dir` — the results of a run folder rebuilt from its storage
  (``exodesign report RUN_DIR``).

Every file of a run folder is named and read by :class:`exodesign.optimize.run_folder.RunFolder`.
"""
from __future__ import annotations

import time
from dataclasses import replace

from .errors import InputError
from .optimize.progress import NO_PHASES, Phases
from .optimize.results import analyse_run
from .optimize.run_folder import RunFolder
from .optimize.views import run_views
from .report.optimize_report import write_run_folder

__all__ = ["search", "report_run", "optimize_into", "report_from_run_dir", "height_problem"]


def search(study, problem, run_dir, *, storage_url=None, resume: bool = False, seed=None, trials=None,
           workers: int | None = None, progress=None):
    """Run (or resume) the search of ``study`` into ``run_dir``; returns the loop's RunResult.

    ``workers``: worker processes on this host (None: one process, or the workers' loop with one
    worker when the study is deterministic or the storage is shared — see ``workers.workers_mode``).
    """
    from .optimize.runner import run_study
    from .optimize.workers import run_workers, workers_mode

    seed = study.optimizer.seed if seed is None else seed
    n = workers_mode(run_dir, storage_url, workers, resume, deterministic=study.optimizer.deterministic)
    if n is None:
        return run_study(study, problem, run_dir, storage_url=storage_url, resume=resume, seed=seed, trials=trials,
                         progress=progress)
    return run_workers(study, problem, run_dir, storage_url=storage_url, workers=n, resume=resume, seed=seed,
                       trials=trials, progress=progress)


def run_seeds(optuna_study, seed) -> tuple[int | None, int | None]:
    """(the run's seed, ``seed`` if it is another one) — the run's seed is the ``seed`` of the
    exodesign signature its optuna study was created with, else ``seed``."""
    try:
        stored = (optuna_study.user_attrs.get("exodesign") or {}).get("seed")
    except Exception:  # noqa: BLE001 — a storage that cannot say: the seed given
        stored = None
    if stored is None or isinstance(stored, bool) or not isinstance(stored, int):
        return (None if seed is None else int(seed)), None
    if seed is None or int(seed) == stored:
        return stored, None
    return stored, int(seed)


def report_run(run_dir, study, problem, optuna_study, *, study_path=None, make_figures: bool = True, progress=None,
               search_s: float | None = None, **record) -> dict:
    """Analyse a run's stored trials and write its results into ``run_dir``; returns the metadata.

    ``record``: ``seed``, ``storage_url``, ``command``, ``status``, ``wall_time_s``,
    ``extra_metadata`` for ``metadata.json`` (see ``write_run_folder``). ``progress``: a
    :class:`~exodesign.optimize.progress.Phases` told each phase of the analysis and the writing
    (None: silent). The analysis's and the writing's wall times go to ``metadata.json``
    (``timings_s``) and ``report.md`` beside the search's (``search_s``: this command's search [s],
    None when it searched nothing).

    The seed reported is the run's — the one its stored study was created with (its signature) —
    whatever ``seed`` (this session's, e.g. ``--resume --seed 99``) says; a session seed that
    differs is reported beside it (``session_seed``)."""
    run_seed, session_seed = run_seeds(optuna_study, record.get("seed"))
    if run_seed is not None:
        record["seed"] = run_seed
        if study.optimizer.seed != run_seed:         # the study as searched: its run's seed
            study = study.model_copy(update={"optimizer": study.optimizer.model_copy(update={"seed": run_seed})})
    if session_seed is not None:
        record["extra_metadata"] = {**(record.get("extra_metadata") or {}), "session_seed": session_seed}
    phases = NO_PHASES if progress is None else progress
    t0 = time.perf_counter()
    analysis = analyse_run(study, problem, optuna_study, figures=make_figures, progress=phases)
    if make_figures:                             # what report.html shows (computed, no files)
        phases.begin("report.html views", detail="front, curves and stick figures of the Pareto designs (at most 40)")
        analysis = replace(analysis, views=run_views(analysis))
    t_analysis = time.perf_counter() - t0
    phases.begin("writing", detail="designs, tables" + (", figures, report.html" if make_figures else "")
                 + ", metadata.json, report.md")
    meta = write_run_folder(run_dir, analysis, study_path=study_path, make_figures=make_figures,
                            timings={"analysis_s": t_analysis, "started": t0, "search_this_command_s": search_s},
                            **record)
    phases.end()
    return meta


def optimize_into(study, problem, run_dir, *, study_path=None, storage_url=None, resume: bool = False, seed=None,
                  trials=None, workers: int | None = None, progress=None, command: str = "",
                  make_figures: bool = True, extra_metadata: dict | None = None):
    """Search ``study`` into ``run_dir`` and write its results; returns (RunResult, metadata).

    ``study.resolved.yaml`` is written first when the folder has none, so that a run killed
    before its results can still be reported (``exodesign report``). ``progress``: as
    :func:`search`'s; a :class:`~exodesign.optimize.progress.Phases` is told the analysis and the
    writing too."""
    folder = RunFolder(run_dir)
    if not folder.resolved_study_file.exists():
        folder.write_resolved_study(study, study_path)
    seed = study.optimizer.seed if seed is None else seed
    result = search(study, problem, run_dir, storage_url=storage_url, resume=resume, seed=seed, trials=trials,
                    workers=workers, progress=progress)
    meta = report_run(run_dir, study, problem, result.study, study_path=study_path, make_figures=make_figures,
                      seed=seed, storage_url=result.storage_url, command=command, status="completed",
                      extra_metadata=extra_metadata, progress=progress if isinstance(progress, Phases) else None,
                      search_s=result.wall_time_s)
    return result, meta


def report_from_run_dir(run_dir, *, make_figures: bool = True, progress=None) -> dict:
    """Reopen a run folder's storage and rewrite its results (``exodesign report RUN_DIR``;
    ``progress``: a :class:`~exodesign.optimize.progress.Phases`, see :func:`report_run`).

    Reads ``metadata.json`` (ours) and ``run.json`` (the runner's; its values win) for the storage
    URL, the optuna study name, seed, command, status and wall time; the study from
    ``study.resolved.yaml``; rebuilds the problem with ``build_problem`` (for a sweep height, on
    that height's population). Returns the new metadata.
    """
    from .optimize.setup import build_problem

    folder = RunFolder(run_dir)
    if not folder.path.is_dir():
        raise InputError(str(folder.path), None, "run folder not found")
    ours, runner = folder.metadata(), folder.run_record()
    meta = folder.record()
    study, study_dir, study_file = folder.load_study()
    problem = build_problem(study, study_dir, str(study_file))
    height = folder.height_marker()
    if height:                                   # one height of a sweep: that height's population
        problem = height_problem(problem, height, (ours.get("sweep") or {}).get("bin_closed", False),
                                 folder.path / "sweep_height.json")
    ostudy = folder.optuna_study(study.name)
    wall = None if runner.get("sessions") else ours.get("wall_time_s")   # None: from run.json's sessions
    return report_run(folder.path, study, problem, ostudy, study_path=meta.get("study_path"),
                      make_figures=make_figures, seed=meta.get("seed"), storage_url=folder.storage_url(),
                      command=meta.get("command") or "", status=meta.get("status") or "unknown", wall_time_s=wall,
                      extra_metadata={"report_command": f"exodesign report {run_dir}" + ("" if make_figures else " --no-figures"),
                                      **({"sweep": ours["sweep"]} if ours.get("sweep") else {})},
                      progress=progress)


def height_problem(problem, marker: dict, closed: bool = False, source="sweep_height.json"):
    """The study's problem on the population of one sweep height (``marker``: ``height_m`` [m],
    ``mode`` rescale|binned, ``mass`` keep|bmi, ``bin_m`` (low, high) [m] in binned mode)."""
    from .optimize.problem import Problem
    from .sizes import group_complete, height_group

    try:
        grp = height_group({g: gd.gaitset for g, gd in problem.gaits.items()}, float(marker["height_m"]),
                           marker.get("mode", "rescale"), marker.get("mass", "keep"), bin_m=marker.get("bin_m"),
                           closed=bool(closed))
    except (KeyError, TypeError, ValueError) as e:
        raise InputError(str(source), "height_m" if isinstance(e, KeyError) else "mode", str(e)) from None
    if not group_complete(grp):
        raise InputError(str(source), "bin_m", "no subject of " + ", ".join(g for g, gs in grp.items() if gs is None)
                         + " in the bin")
    return Problem(problem.study, problem.space, grp, assist_tables=problem.assist_tables)
