"""The run folder of ``exodesign optimize``: tables, Pareto sets, designs, figures and ``report.md``.

:func:`write_run_folder` writes the results next to the optuna storage that lives in the run folder
(it never touches the storage); every file is written atomically (to a temporary name, then
renamed) and ``designs/`` and ``figures/`` are replaced as whole folders, so a reader sees the
previous or the new version of each, never a half-written one. :func:`report_from_run_dir`
reopens a run folder's storage and rewrites the same files (``exodesign report RUN_DIR``).

The files and their columns are documented in ``docs/optimize_report.md``.
"""
from __future__ import annotations

import datetime as _dt
import time
from itertools import combinations
from pathlib import Path

import numpy as np
import pandas as pd

from ..files import atomic_directory, atomic_write, read_json, write_csv, write_json, write_text
from ..geometry import MUSCLE_NAMES
from ..optimize import pareto as P
from ..optimize.results import REPRODUCTION_TOL, design_file_name, design_limits
from ..optimize.run_folder import is_run_design_file, is_run_figure_file, write_resolved_study
from ..optimize.storage import SEED_DERIVATION, stored_url
from ..optimize.pareto import hypervolume_history
from .html_report import write_report_html
from .built_text import outside_text, sized_for_text, source_text, tendon_text
from .markdown import fmt_mm, fmt_num, fmt_pct, md_table, objective_header, objective_text, save_fig
from .output import package_versions
from .pneumatics_report import pneumatics_markdown, pressure_figure, template_gaits
from .size_chart import size_chart_markdown

#: Rows of each Pareto set shown in report.md (the CSV has all).
REPORT_ROWS = 40

METADATA_FORMAT = "exodesign-optimize-run/1"


# ---- re-evaluation of exported designs --------------------------------------------------------------




# ---- timing ------------------------------------------------------------------------------------------
def run_timings(runner: dict, search_s: float | None, given: dict | None, t_write: float) -> dict:
    """``timings_s`` of ``metadata.json``, wall seconds: ``search_s`` (the search, summed over
    ``run.json``'s sessions, or as recorded before), ``search_sessions``, ``search_this_command_s``
    (None: this command searched nothing), this command's ``analysis_s`` and ``writing_s`` (every
    file up to ``metadata.json`` and ``report.md``), and ``total_s``: the search plus this command's
    analysis and writing, measured as one span (None when the analysis start is not known)."""
    now = time.perf_counter()
    given = given or {}
    sessions = [x for x in runner.get("sessions") or [] if x.get("wall_s") is not None]
    post = None if given.get("started") is None else now - given["started"]

    def r(x):
        return None if x is None else round(float(x), 3)

    return {"search_s": r(search_s), "search_sessions": len(sessions) or None,
            "search_this_command_s": r(given.get("search_this_command_s")), "analysis_s": r(given.get("analysis_s")),
            "writing_s": r(now - t_write), "total_s": r(None if post is None else (search_s or 0.0) + post)}


def _timing_section(meta: dict) -> str:
    """The report's timing table (search, analysis, writing, total; wall seconds) of ``metadata.json``."""
    t = meta.get("timings_s")
    if not t:
        return ""
    files = meta.get("files") or []
    figs = any(f.startswith("figures/") for f in files)
    analysis = ", ".join(x for x, on in (
        ("Pareto sets, exported designs and their check", True), ("polishing", bool(meta.get("polished"))),
        ("size chart", meta.get("size_chart") is not None), ("verdict", meta.get("verdict") is not None),
        ("margin diagnosis", bool(meta.get("margin_diagnosis"))), ("pneumatics", "pneumatics.csv" in files),
        ("the figures' and report.html's data", figs)) if on)
    written = ", ".join(x for x, on in (("designs, tables", True), ("figures", figs),
                                        ("report.html", "report.html" in files)) if on)
    n, here = t.get("search_sessions"), t.get("search_this_command_s")
    if t.get("search_s") is None:
        covers = "not recorded"
    elif here is not None and (n or 1) == 1:
        covers = "this command's search"
    elif here is not None:
        covers = f"{n} sessions summed (`run.json`), {here:.1f} s of it this command's"
    elif n:
        covers = f"{n} session{'' if n == 1 else 's'} of the command(s) that searched, summed (`run.json`); none in this command"
    else:
        covers = "as recorded by the command that searched; none in this command"

    def sec(v):
        return "–" if v is None else (f"{v:.2f}" if v < 10 else f"{v:.1f}")

    rows = [["search", sec(t.get("search_s")), covers],
            ["analysis", sec(t.get("analysis_s")), f"this command: {analysis}"],
            ["writing", sec(t.get("writing_s")), f"this command: {written} (up to metadata.json and report.md)"],
            ["total", sec(t.get("total_s")), "search + this command's analysis and writing"]]
    return "Timing:\n\n" + md_table(["phase", "wall time [s]", "covers"], rows) + "\n"


def _workers_section(meta) -> str:
    ws = meta.get("workers")
    if not ws:
        return ""
    s = (f"### Workers\n\n{len(ws)} worker process(es) on {len({w['host'] for w in ws})} host(s) shared the study; "
         f"worker *k* sampled with the seed `{meta['seed_derivation']}` (base seed {meta['seed']}).\n\n")
    rows = [[str(w["index"]), str(w["host"]), str(w["pid"]), str(w["seed"]), str(w["status"]),
             "–" if w["n_written"] is None else str(w["n_written"]), "–" if w["n_dropped"] is None else str(w["n_dropped"])]
            for w in ws]
    return s + md_table(["worker", "host", "pid", "sampler seed", "status", "trials stored", "evaluated, not stored"],
                      rows) + "\n"


# ---- the run folder ---------------------------------------------------------------------------------
def write_run_folder(run_dir, analysis, *, study_path=None, seed=None, storage_url=None, command: str = "",
                     status: str = "completed", wall_time_s: float | None = None, make_figures: bool = True,
                     extra_metadata: dict | None = None, timings: dict | None = None) -> dict:
    """Write a run's results (:func:`exodesign.optimize.results.analyse_run`) into ``run_dir``,
    next to its storage, which is not touched.

    Parameters
    ----------
    run_dir : path of the run folder (created if missing)
    analysis : RunAnalysis of the run
    study_path : the study file it came from (or None)
    seed, storage_url, command, status, wall_time_s : recorded in ``metadata.json`` and ``report.md``
    timings : this command's ``analysis_s``, ``started`` (``time.perf_counter()`` when its analysis
        began) and ``search_this_command_s``, for ``timings_s`` (:func:`run_timings`)

    Returns
    -------
    dict — the metadata written to ``metadata.json`` (files, trial counts, Pareto-set sizes,
    hypervolume, the recommended design, the reproduction check and any warnings).
    """
    a = analysis
    t_write = time.perf_counter()
    study, problem = a.study, a.problem
    run_dir = Path(run_dir)
    run_dir.mkdir(parents=True, exist_ok=True)
    space = problem.space
    table, sets, least, ev, row_of, rec = a.table, a.sets, a.least, a.ev, a.row_of, a.recommended
    files: list[str] = []

    # ---- designs/ (one folder swap) ------------------------------------------------------------------
    design_files = {key: design_file_name(*key) for key in a.designs}
    with atomic_directory(run_dir / "designs", overwrite=True, ours=is_run_design_file) as tmp:
        for key, d in a.designs.items():
            d.to_yaml(tmp / Path(design_files[key]).name)
        for n, d in a.polished_designs.items():
            d.to_yaml(tmp / f"polished_{n}.yaml")
        if a.answer is not None:
            a.answer.design.to_yaml(tmp / "recommended.yaml")
    files += sorted(design_files.values())
    files.append(write_csv(run_dir / "design_check.csv", a.check))
    if a.polished_designs:
        files += [f"designs/polished_{n}.yaml" for n in a.polished_designs]
        files.append(write_csv(run_dir / "polished.csv", pd.DataFrame(a.polished)))
    size_md = "## Size chart\n\nNo feasible design: no size chart.\n\n"
    if a.chart is not None:
        size_md = size_chart_markdown(a.chart, design_files=None if a.answer is None or a.answer.size_number is None
                                      else {a.answer.size_number: "designs/recommended.yaml"})
        files.append(write_csv(run_dir / "sizes.csv", a.chart.table()))
    if a.answer is not None:
        files.append("designs/recommended.yaml")
    verdict = a.verdict
    verdict_files = []
    if verdict is not None:
        verdict_files = [write_csv(run_dir / "margins.csv", verdict["margins"]),
                         write_csv(run_dir / "tolerances.csv", verdict["tolerances"])]
    pneu = a.pneumatics
    if pneu is not None:
        files.append(write_csv(run_dir / "pneumatics.csv", pneu[0]))

    # ---- tables ----------------------------------------------------------------------------------
    files.append(atomic_write(run_dir / "trials.parquet", lambda p: table.to_parquet(p, index=False)))
    for name, s in sets.items():
        out = s.trials.copy()
        out.insert(1, "knee", [i == s.knee for i in range(len(out))])
        out.insert(2, "design_file", [design_files.get((name, int(n)), "") for n in out["number"]])
        source = [rec is not None and rec["feasible"] and int(n) == rec["trial"] for n in out["number"]]
        out.insert(2, "built_design_file", [rec["design_file"] if k else "" for k in source])
        out.insert(2, "recommended_source", source)
        if verdict is not None and verdict["holdout"] is not None:
            hold = verdict["holdout"]["per_trial"]     # every exported Pareto design
            out["holdout_fits"] = [hold.get(int(n), (None, None))[0] for n in out["number"]]
            out["holdout_wearers"] = [hold.get(int(n), (None, None))[1] for n in out["number"]]
        extra: dict[str, list[str] | list[float]] = {}
        idx = [row_of[int(n)] for n in out["number"]]
        for m, mn in enumerate(MUSCLE_NAMES):
            extra[f"size.{mn}"] = [str(ev.sizes[i, m]) for i in idx] if idx else []
            extra[f"rest_length_m.{mn}"] = [float(ev.rest_length[i, m]) for i in idx] if idx else []
            extra[f"max_contraction.{mn}"] = [float(ev.max_contraction[i, m]) for i in idx] if idx else []
            extra[f"max_stretch.{mn}"] = [float(ev.max_stretch[i, m]) for i in idx] if idx else []
            extra[f"contraction_margin.{mn}"] = ([float(a.limits[0][i, m] - ev.max_contraction[i, m]) for i in idx]
                                                 if idx else [])
            extra[f"stretch_margin.{mn}"] = ([float(a.limits[1][i, m] - ev.max_stretch[i, m]) for i in idx]
                                             if idx else [])
        if ev is not None and ev.fit_share is not None:
            extra["fit_share"] = [float(ev.fit_share[i]) for i in idx]
        out = pd.concat([out, pd.DataFrame(extra, index=out.index)], axis=1)
        files.append(write_csv(run_dir / f"pareto_{name}.csv", out))
    files.append(write_json(run_dir / "hypervolume.json", a.hypervolume))

    # ---- figures/ ----------------------------------------------------------------------------------
    fig_files: list[str] = []
    if make_figures:
        fig_files = _write_figures(run_dir, a)
    else:                                         # an earlier report's figures and page show other trials
        _remove_earlier_figures(run_dir)
    files += fig_files
    if a.views is not None:                       # the interactive page (views: runs.report_run, with figures)
        files.append(write_report_html(run_dir, a, a.views))

    # ---- study + metadata ---------------------------------------------------------------------------
    study_dir = None if study_path is None else Path(study_path).resolve().parent
    files.append(write_resolved_study(run_dir, study, study_path))
    runner = read_json(run_dir / "run.json")
    if wall_time_s is None and runner.get("sessions"):
        walls = [x.get("wall_s") for x in runner["sessions"] if x.get("wall_s") is not None]
        wall_time_s = float(sum(walls)) if walls else None
    check = a.check
    n_bad = int((~check["reproduces"]).sum()) if len(check) else 0
    chart = a.chart
    meta = {
        "format": METADATA_FORMAT,
        "study": study.name,
        "study_path": None if study_path is None else str(Path(study_path).resolve()),
        "study_dir": None if study_dir is None else str(study_dir),
        "optuna_study_name": a.optuna_study_name,
        "storage_url": stored_url(storage_url),
        "seed": seed,
        "command": command,
        "status": status,
        "wall_time_s": wall_time_s,
        "written_utc": _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds"),
        "trials": a.counts,
        "n_trials": a.counts.get("complete", 0),
        "n_feasible": a.counts["feasible"],
        "objectives": list(problem.objective_names),
        "constraints": list(problem.constraint_names),
        "variables": list(space.names),
        "size_variables": list(space.size_names),
        "pareto_sets": {k: {"objectives": list(s.objectives), "n": len(s), "knee_trial": s.knee_trial}
                        for k, s in sets.items()},
        "hypervolume": {k: v["hypervolume"] for k, v in a.hypervolume.items()},
        "convergence": a.convergence,
        "recommended": rec,
        "verdict": _verdict_metadata(verdict),
        "built_design": None if verdict is None else verdict["built"],
        "margin_diagnosis": a.diagnosis,
        "polished": a.polished,
        "size_chart": None if chart is None else {"n_sizes": chart.n_sizes, "heights_m": chart.heights_m.tolist(),
                                                  "uncovered_m": chart.uncovered_m, "tendon": chart.tendon},
        "reproduction": {"n_designs": len(check), "n_failing": n_bad, "tolerance": REPRODUCTION_TOL,
                         "max_abs_diff": float(check["max_abs_diff"].max()) if len(check) else None},
        "warnings": list(a.warnings),
        "versions": package_versions(),
    }
    run_keys = {k: runner[k] for k in ("started_at", "stopped_at", "stopped_by", "algorithm", "population_size",
                                       "budget", "embedded") if k in runner}
    if run_keys:
        meta["run"] = run_keys
    if a.workers:
        meta["workers"] = a.workers
        meta["seed_derivation"] = runner.get("seed_derivation", SEED_DERIVATION)
    if extra_metadata:
        meta.update({k: v for k, v in extra_metadata.items() if k not in meta or meta[k] is None})
    files += verdict_files
    files += ["metadata.json", "report.md"]
    meta["files"] = files
    meta["timings_s"] = run_timings(runner, wall_time_s, timings, t_write)
    write_json(run_dir / "metadata.json", meta)

    text = _report_md(study, problem, table, sets, least, ev, row_of, rec, a.hypervolume, check, meta, fig_files,
                      design_files, hold=None if verdict is None or verdict["holdout"] is None
                      else verdict["holdout"]["per_trial"], analysis=a)
    if verdict is not None:
        build = _build_this_md(study, problem, verdict, run_dir)
        text = text.replace("## What was searched", build + "## What was searched", 1)
    if pneu is not None:
        template = template_gaits({g: gd.gaitset for g, gd in problem.gaits.items()}, pneu[1])
        pfigs = [f for f in fig_files if f.startswith("figures/recommended_pressures_") and f.endswith(".png")]
        section = pneumatics_markdown(pneu[0], pneu[1], study.assistance, template, pfigs,
                                      heading=" of the recommended design")
        text = text.replace("## What was searched", section + "## What was searched", 1)
    if size_md:
        text = text.replace("## Exported designs and their check", size_md + "## Exported designs and their check", 1)
    if a.polished:
        text += "\n## Polished with scipy\n\n"
        text += ("Each design below was polished after the search with `scipy.optimize.minimize` (COBYLA): every "
                 "objective in turn minimised with the others held at most at their start values and every "
                 "constraint kept (ε-constraint), so a polished design dominates or equals its start "
                 "(`exodesign.optimize.polish`).\n\n")
        text += md_table(["trial", "design file", "evaluations"] + [f"{o} start → polished" for o in problem.objective_names],
                         [[str(r["trial"]), f"`{r['design_file']}`", str(r["evaluations"])] +
                          [f"{P.objective_with_unit(o, r[o + '.start'])} → {P.objective_with_unit(o, r[o + '.polished'])}"
                           for o in problem.objective_names] for r in a.polished]) + "\n"
    write_text(run_dir / "report.md", text)
    return meta


def _verdict_metadata(v) -> dict | None:
    if v is None:
        return None
    out = {k: v[k] for k in ("search", "fit_draws") if v[k] is not None}
    if v["holdout"] is not None:
        out["holdout"] = {k: (val if k != "per_trial" else {str(n): list(c) for n, c in val.items()})
                          for k, val in v["holdout"].items()}
    m = v["margins"]
    out["smallest_contraction_margin"] = float(m["contraction_margin"].min())
    out["smallest_stretch_margin"] = float(m["stretch_margin"].min())
    t = v["tolerances"]["tolerance_m"]
    out["smallest_attachment_tolerance_m"] = float(t.min()) if len(t) else None
    return out


def _build_this_md(study, problem, v, run_dir: Path) -> str:
    """The report's first section: what to build, for which heights, and how well it fits."""
    a = v["answer"]
    d = a.design
    s = "## Build this\n\n"
    rng = ("every height of the population" if a.height_range_m is None else
           f"wearers **{100 * a.height_range_m[0]:.1f}–{100 * a.height_range_m[1]:.1f} cm**"
           + (f" (size {a.size_number} of the size chart)" if a.size_number is not None else ""))
    b = v["built"]
    s += (f"Build **`designs/recommended.yaml`** for {rng}: the geometry of {source_text(b)}, tendons "
          f"{tendon_text(d.tendon)}. Why this design: {a.reason}.\n\n")
    s += (f"Its objectives over the wearers its rest lengths were sized for ({sized_for_text(b)}): "
          + ", ".join(f"`{o}` **{P.objective_with_unit(o, val)}**" for o, val in b["objectives"].items())
          + ". Its attachment coordinates per size: *Result*.\n\n")
    se = v["search"]
    out = outside_text(b["wearers"]["searched"])
    line = [f"It fits **{se['fits']} of {se['of']}** searched wearers in its range" + (f" ({out})" if out else "")]
    h = v["holdout"]
    if h is not None:
        out = outside_text(b["wearers"]["held_out"])
        line.append(f"**{h['fits']} of {h['of']}** held-out wearers in its range, whom the search never saw "
                    f"({study.holdout.share:.0%} of the population, stratified by dataset and height"
                    + (f"; {out}" if out else "") + ")")
    fd = v["fit_draws"]
    if fd is not None:
        line.append(f"and keeps every McKibben limit for every wearer in **{fd['all_within_share']:.1%}** of the "
                    f"{fd['n_draws']} fit draws (the least-served wearer in {fd['min_share']:.1%}; required "
                    f"{fd['required_share']:.0%}) at ±{fd['attachment_mm']:g} mm attachment error "
                    f"({fd['attachment_mode'].replace('_', ' ')}), ±{fd['pelvic_tilt_deg']:g}° pelvic tilt and "
                    f"{100 * fd['segment_scale_sd']:g} % SD segment lengths")
    s += "; ".join(line) + ".\n\n"
    if v.get("stand_in_heights_m"):
        lo, hi = v["stand_in_heights_m"]
        s += (f"No searched wearer is {100 * lo:.1f}–{100 * hi:.1f} cm tall: its fit draws, margins, tolerances and "
              f"tendons below are those of the searched wearers given {100 * lo:.1f} and {100 * hi:.1f} cm, the "
              "size's end heights (as the size chart sized it).\n\n")
    mg = study.margins
    s += (f"Sized with margins of {mg.contraction_points:g} points of contraction and {mg.stretch_points:g} of "
          f"stretch, torque requirements × {mg.torque_safety_factor:g}.\n\n")
    rows = []
    m = v["margins"]
    for k, mn in enumerate(MUSCLE_NAMES):
        mu = d.muscles[k]
        eps = f"{fmt_pct(mu.standing_length_change, 2)}" if d.tendon == "standing" else "–"
        r = m.iloc[k]
        rows.append([mn, mu.size or "–", fmt_mm(mu.rest_length), eps,
                     f"{fmt_pct(r['max_contraction'])} / {fmt_pct(r['contraction_limit'], 0)}",
                     f"{100 * r['contraction_margin']:.2f}",
                     f"{fmt_pct(r['max_stretch'])} / {fmt_pct(r['stretch_limit'], 0)}", f"{100 * r['stretch_margin']:.2f}"])
    s += md_table(["muscle", "size", "rest length [mm]", "ε0 (standing)", "max contraction / limit",
                 "contraction margin [points]", "max stretch / limit", "stretch margin [points]"], rows)
    s += ("\nMargins: the smallest over every wearer in the range (searched and held out), limit − worst value "
          "(`margins.csv`).\n\n")
    s += _tendons_md(v["tendons"])
    from ..tolerance import tolerance_markdown

    tol = v["tolerances"]
    s += ("How far each attachment coordinate may be off on its own before some wearer reaches a McKibben "
          "limit (`tolerances.csv`; the five smallest):\n\n")
    s += tolerance_markdown(tol.nsmallest(5, "tolerance_m")) + "\n"
    rd = run_dir.as_posix()
    s += ("Check and export it (each command runs as printed; `--format osim` also works with the engines "
          "extra, `pip install 'exodesign[engines]'`):\n\n```bash\n"
          f"exodesign evaluate {rd}/designs/recommended.yaml --gait both --out {rd}/check-recommended\n"
          f"exodesign export {rd} --design recommended --format mjcf --out {rd}/recommended.xml\n```\n\n")
    return s


def _tendons_md(t) -> str:
    """*Build this*: each muscle's tendon range over the wearers and a line for each tendon on a bound
    of ``design_space.tendon_length_m`` (``t``: :func:`exodesign.optimize.results.tendon_use`)."""
    lo, hi = t["bounds_m"]
    n = t["wearers"]
    s = (f"Tendons over the {n} wearers in the range (`design_space.tendon_length_m` {1000 * lo:g}–"
         f"{1000 * hi:g} mm; on a bound: within {1000 * t['tolerance_m']:g} mm of it or beyond):\n\n")
    rows = [[r.muscle, fmt_mm(r.tendon_min_m), fmt_mm(r.tendon_max_m), str(r.at_low), str(r.at_high)]
            for r in t["table"].itertuples()]
    s += md_table(["muscle", "shortest tendon [mm]", "longest tendon [mm]", "wearers on the lower bound",
                   "wearers on the upper bound"], rows) + "\n"
    lines = []
    for r in t["table"].itertuples():
        for k, beyond, side, bound, fix in (
                (r.at_low, r.below_low, "lower", lo, "widen `design_space.tendon_length_m` (shorter end fittings) "
                                                     "or move the attachments"),
                (r.at_high, r.above_high, "upper", hi, "widen `design_space.tendon_length_m` or move the attachments")):
            if k:
                past = f" ({beyond} {'below' if side == 'lower' else 'above'} it)" if beyond else ""
                lines.append(f"- **{r.muscle}** tendon at the {1000 * bound:g} mm {side} bound for {k} of {n} "
                             f"wearers{past}: {fix}.\n")
    return s + ("".join(lines) if lines else "No tendon sits on a bound.\n") + "\n"


def _remove_earlier_figures(run_dir: Path) -> None:
    """Remove the figures and ``report.html`` an earlier report wrote (files of a run only; a user's
    own file in ``figures/`` stays, and so does the folder then)."""
    page = run_dir / "report.html"
    if page.is_file() and not page.is_symlink():
        page.unlink()
    folder = run_dir / "figures"
    if folder.is_dir() and not folder.is_symlink():
        for f in folder.iterdir():
            if is_run_figure_file(f.name) and f.is_file() and not f.is_symlink():
                f.unlink()
        if not any(folder.iterdir()):
            folder.rmdir()


def _write_figures(run_dir: Path, a) -> list[str]:
    from . import figures, optimize_figures as OF

    out: list[str] = []
    problem, table, rec = a.problem, a.table, a.recommended
    objs = list(problem.objective_names)
    both = a.sets["both"]
    with atomic_directory(run_dir / "figures", overwrite=True, ours=is_run_figure_file) as tmp:
        knee = rec["trial"] if rec else None
        if len(objs) == 1:
            out += save_fig(OF.objective_history(table, objs[0], both.trials, knee), tmp, f"pareto_{objs[0]}")
        for x, y in combinations(objs, 2):
            fig = OF.pareto_pair(table, x, y, both.trials, knee,
                                 title=f"{x} vs {y}: {len(table)} complete trials")
            out += save_fig(fig, tmp, f"pareto_{x}__{y}")
        if len(objs) > 1 and len(both):
            out += save_fig(OF.front_zoomed(table, objs, both.trials, knee), tmp, "pareto_front")
        hist = (a.views or {}).get("hypervolume_history") or {n: hypervolume_history(table, s.objectives)
                                                               for n, s in a.sets.items()}
        if any(len(h) for h in hist.values()):
            out += save_fig(OF.convergence(hist, {n: v["units"] for n, v in a.hypervolume.items()}), tmp, "convergence")
        if a.figure_design is not None:
            design, result = a.figure_design
            prefix = "recommended" if rec["feasible"] else "least_infeasible"
            names = {"walking": "fig5_walking", "running": "fig6_running"}
            limits = design_limits(problem, [design])
            for g, r in result.gaits.items():
                out += save_fig(figures.joint_and_length_change(r.kinematics, r.gait, g,
                                                                limits=(limits[0][0], limits[1][0])), tmp,
                                f"{prefix}_{names.get(g, 'fig_' + g)}")
                h = float(np.mean(r.gait.height_m))
                mean_cycle = np.asarray(r.gait.angles).mean(axis=0)
                shown = (f"recommended design (geometry of {a.answer.candidate_name})" if a.answer is not None
                         else f"trial {rec['trial']} ({prefix.replace('_', ' ')})")
                out += save_fig(figures.stick_figure(design, h, mean_cycle, phase_grid=r.gait.phase,
                                                     title=f"{shown}, {g}: mean cycle at {100 * h:.1f} cm"),
                                tmp, f"{prefix}_stick_{g}")
            out += save_fig(figures.velocities({g: (r.kinematics, r.gait) for g, r in result.gaits.items()}),
                            tmp, f"{prefix}_fig7_velocities")
            if a.pneumatics is not None:
                pmax = problem.size_parameters(np.array([[m.size for m in design.muscles]], dtype=object))
                for g, prof in a.pneumatics[1].items():
                    out += save_fig(pressure_figure(prof, g, f"recommended design, {g}: moments and pressures over "
                                                             f"{prof['pressure'].shape[0]} wearers",
                                                    pmax["max_pressure"][0] / 1e5), tmp, f"recommended_pressures_{g}")
    return out


# ---- report.md ----------------------------------------------------------------------------------------
def _searched_section(study, problem) -> str:
    space = problem.space
    ds = study.design_space
    s = "## What was searched\n\n"
    s += (f"Base design: `{ds.base}` ({space.base.name}); symmetry: {ds.symmetry}; cuffs keep "
          f"|offset| ≥ {fmt_mm(ds.min_abs_offset_m)} mm; tendons: **{ds.tendon}**; rest length "
          f"{fmt_mm(ds.rest_length_m[0], 0)}–{fmt_mm(ds.rest_length_m[1], 0)} mm, tendon "
          f"{fmt_mm(ds.tendon_length_m[0], 0)}–{fmt_mm(ds.tendon_length_m[1], 0)} mm.\n\n")
    rows = []
    for v in space.variables:
        fol = ", ".join(f"{MUSCLE_NAMES[j]} point {k} {c} ×{f:+g}" for j, k, c, f in v.followers) or "–"
        rows.append([f"`{v.name}`", fmt_mm(v.base), fmt_mm(v.low), fmt_mm(v.high), fol])
    s += f"{len(space.variables)} continuous variables (attachment coordinates at the reference height " \
         f"{space.base.reference_height * 100:.2f} cm):\n\n"
    s += md_table(["variable", "base [mm]", "low [mm]", "high [mm]", "moves with it"], rows) + "\n"
    if space.size_choices:
        s += "Sizes searched: " + "; ".join(f"{MUSCLE_NAMES[i]} ∈ {{{', '.join(c)}}}" for i, c in space.size_choices)
        s += ". "
    fixed = [f"{MUSCLE_NAMES[i]} {space.fixed_sizes[i]}" for i in range(6)
             if i not in {i for i, _ in space.size_choices}]
    if fixed:
        s += "Fixed sizes: " + ", ".join(fixed) + "."
    s += "\n\n### Population\n\n"
    pop = study.population
    s += f"Population `{pop.name}`" + (f", subjects matching {pop.subjects}" if pop.subjects else "")
    s += (", adults only" if pop.adults_only else "") + (f", heights {pop.height_range_m} m" if pop.height_range_m else "")
    if pop.resample is not None:
        r = pop.resample
        s += f"; resampled to {r.n} wearers per gait, height N({r.height_mean_m} m, {r.height_sd_m} m), seed {r.seed}"
    s += ".\n\n"
    rows = []
    for g, gd in problem.gaits.items():
        sub = gd.gaitset.subjects
        h = np.asarray(gd.gaitset.height_m, float)
        ds_counts = sub["dataset"].astype(str).value_counts().to_dict() if "dataset" in sub else {}
        dur = study.gaits[g].duration_s
        rows.append([g, gd.gaitset.n_subjects, ", ".join(f"{k} {v}" for k, v in sorted(ds_counts.items())),
                     f"{h.min():.2f}–{h.max():.2f}", f"{np.nanmin(gd.mass_kg):.0f}–{np.nanmax(gd.mass_kg):.0f}",
                     "from the data" if dur is None else f"{dur} s (study)"])
    s += md_table(["gait", "subjects", "datasets", "height [m]", "mass [kg]", "cycle duration"], rows) + "\n"
    s += "### Limits and requirements\n\n"
    used = sorted({str(x) for x in space.fixed_sizes} | {c for _, ch in space.size_choices for c in ch})
    par = problem.size_parameters(np.array([[u] * 6 for u in used], dtype=object))
    rows = [[u, fmt_pct(par["max_contraction"][r, 0]), fmt_pct(par["max_stretch"][r, 0]),
             f"{par['max_pressure'][r, 0] / 1e5:.2f}", fmt_mm(par["diameter"][r, 0])] for r, u in enumerate(used)]
    s += md_table(["size", "max contraction", "max stretch", "max pressure [bar]", "diameter [mm]"], rows)
    s += (f"\nEvery muscle keeps a moment arm ≥ {fmt_mm(study.limits.min_moment_arm_m)} mm in its own sense "
          "over every cycle. Limits are the catalogue values of each size unless the study overrides them.\n\n")
    if study.requirements:
        rows = [[r.action, r.gait, f"{r.phase_percent[0]:g}–{r.phase_percent[1]:g} %",
                 f"{r.torque_nm} N·m" if r.torque_nm is not None else f"{r.torque_nm_per_kg} N·m/kg"]
                for r in study.requirements]
        s += "Torque requirements (at the size's maximum pressure, every subject):\n\n"
        s += md_table(["action", "gait", "phase window", "torque"], rows) + "\n"
    else:
        s += "No torque requirements.\n\n"
    s += "### Objectives and optimizer\n\n"
    s += "Minimised: " + ", ".join(
        f"`{o}` [{P.OBJECTIVE_UNITS[o]}]" + (" (maximised margin, stored negated)" if o == "torque_margin" else "")
        for o in problem.objective_names) + ".\n\n"
    o = study.optimizer
    s += (f"Optimizer {o.algorithm}, population {o.population_size}, budget "
          f"{o.trials if o.trials is not None else '–'} trials / "
          f"{(str(o.time_budget_s) + ' s') if o.time_budget_s is not None else 'no time limit'}, seed {o.seed}.\n\n")
    return s


def _pareto_table(s, problem, ev, row_of, hold=None) -> str:
    space = problem.space
    rows = []
    for pos, (_, r) in enumerate(s.trials.head(REPORT_ROWS).iterrows()):
        i = row_of[int(r["number"])]
        cells = [f"{int(r['number'])}" + (" ★" if pos == s.knee else "")]
        cells += [objective_text(o, float(r[P.OBJECTIVE_COLUMNS[o]])) for o in problem.objective_names]
        cells += [str(r[n]) for n in space.size_names]
        cells += [f"{1000 * ev.rest_length[i].sum():.0f}"]
        par = problem.size_parameters(ev.sizes[i:i + 1])
        cells += [f"{100 * (par['max_contraction'][0] - ev.max_contraction[i]).min():.2f}",
                  f"{100 * (par['max_stretch'][0] - ev.max_stretch[i]).min():.2f}"]
        if ev.fit_share is not None:
            cells += [fmt_pct(ev.fit_share[i])]
        if problem.holdout and hold is not None:
            h = hold.get(int(r["number"]))
            cells += ["–" if h is None else f"{h[0]} / {h[1]}"]
        rows.append(cells)
    head = (["trial"] + [objective_header(o) for o in problem.objective_names] + list(space.size_names)
            + ["Σ rest length [mm]", "smallest contraction margin [points]", "smallest stretch margin [points]"]
            + (["fit draws kept (least-served wearer)"] if ev.fit_share is not None else [])
            + (["held-out wearers fitted"] if problem.holdout and hold is not None else []))
    more = f"\n({len(s) - REPORT_ROWS} more rows in the CSV.)\n" if len(s) > REPORT_ROWS else ""
    return md_table(head, rows) + more


def _size_table(muscles: dict, tendon: str) -> str:
    """Every muscle's attachments [mm] as a design file holds them (:func:`results.design_muscles`),
    its catalogue size, rest length and ε0 (standing tendons) or tendon length."""
    rows = []
    for name, m in muscles.items():
        for k, p in enumerate(m["points"]):
            tail = ["", "", ""]
            if k == 0:
                tail = [m["size"] or "–", fmt_mm(m["rest_length_m"]),
                        fmt_pct(m["standing_length_change"], 2) if tendon == "standing" else fmt_mm(m["tendon_length_m"])]
            rows.append([name if k == 0 else "", p["point"], p["segment"], fmt_mm(p["along_m"]), fmt_mm(p["offset_m"])]
                        + tail)
    return md_table(["muscle", "point", "segment", "along [mm]", "offset [mm]", "size", "rest length [mm]",
                     "ε0" if tendon == "standing" else "tendon [mm]"], rows)


def _built_md(problem, a, table, rec) -> str:
    """The built design and every size of the chart: attachments as their files hold them [mm],
    rest lengths, the tendon rule; its design variables and objectives beside its search trial's."""
    from ..optimize.results import design_muscles

    b, chart = a.verdict["built"], a.chart
    href = 100 * b["reference_height_m"]
    s = "### The built design: attachment coordinates per size, ready to machine\n\n"
    scalings = {(p["along_scaling"], p["offset_scaling"]) for m in b["muscles"].values() for p in m["points"]}
    scale = (f"each scaled by the wearer's height / {href:.2f} cm" if scalings == {("height", "height")} else
             "each scaled with the wearer's height as the file's `along_scaling` / `offset_scaling` say")
    s += (f"Coordinates as the design files hold them: along the segment and perpendicular to it (offset), in mm at "
          f"the reference height {href:.2f} cm, {scale}; rest lengths in mm; tendons {tendon_text(b['tendon'])}"
          + (" (ε0 per muscle)" if b["tendon"] == "standing" else "") + ".\n\n")
    sizes = list(chart.sizes) if chart is not None else []
    if b["size"] is None:
        s += (f"#### `designs/recommended.yaml` — every height of the population\n\nGeometry of {source_text(b)}, "
              f"lengths sized for {sized_for_text(b)}; no size of the chart serves the reference height.\n\n")
        s += _size_table(b["muscles"], b["tendon"]) + "\n"
        if sizes:
            s += ("The size chart's sizes, each with its own geometry and lengths (no design file of their own in this "
                  "run; `sizes.csv`):\n\n")
    elif len(sizes) > 1:
        s += (f"`designs/recommended.yaml` is size {b['size']} of {len(sizes)}, the one for the reference height; "
              "the other sizes have no design file of their own in this run (their numbers: here and `sizes.csv`).\n\n")
    for z in sizes:
        lo, hi = (100 * h for h in z.height_range_m)
        mine = z.number == b["size"]
        s += f"#### Size {z.number} — {lo:.1f}–{hi:.1f} cm" + (" — `designs/recommended.yaml`" if mine else "") + "\n\n"
        if mine:
            s += f"Geometry of {source_text(b)}, lengths sized for {sized_for_text(b)}.\n\n"
            s += _size_table(b["muscles"], b["tendon"]) + "\n"
        elif z.design is not None:
            s += (f"Geometry of {z.candidate_name}, lengths sized for {100 * z.sized_on_m[0]:.1f}–"
                  f"{100 * z.sized_on_m[1]:.1f} cm.\n\n")
            s += _size_table(design_muscles(z.design), z.design.tendon) + "\n"
    n = rec["trial"]
    r = table[table["number"] == n].iloc[0]
    space = problem.space
    rows = []
    for v in space.variables:
        x = b["x_m"][v.name]
        rows.append([f"`{v.name}`", fmt_mm(v.base), fmt_mm(x), f"{1000 * (x - v.base):+.1f}",
                     f"{fmt_mm(v.low)}–{fmt_mm(v.high)}", "at bound" if min(x - v.low, v.high - x) < 1e-4 else "",
                     fmt_mm(float(r[v.name]))])
    s += (f"Design variables of the built geometry against the base design and the search bounds (at the reference "
          f"height), with search trial {n}'s as searched{' (before polishing)' if b['polished'] else ''}:\n\n")
    s += md_table(["variable", "base [mm]", "built [mm]", "Δ built − base [mm]", "bounds [mm]", "",
                   f"trial {n} as searched [mm]"], rows) + "\n"
    s += (f"Objectives of the built design over the wearers its rest lengths were sized for ({sized_for_text(b)}), "
          f"and of search trial {n} as searched (sized on the searched wearers):\n\n")
    s += md_table(["objective", "built design", f"trial {n} as searched"],
                  [[f"`{o}`", P.objective_with_unit(o, b["objectives"][o]),
                    P.objective_with_unit(o, float(r[P.OBJECTIVE_COLUMNS[o]]))] for o in problem.objective_names]) + "\n"
    return s


def _recommended_section(study, problem, table, rec, ev, row_of, design_files, alone: bool = True) -> str:
    """A trial as searched: its file, objectives, muscles, attachment coordinates and binding
    constraints; ``alone`` False leaves out what the built design's section shows beside it."""
    space = problem.space
    n = rec["trial"]
    i = row_of[n]
    r = table[table["number"] == n].iloc[0]
    base = space.base
    if rec["feasible"]:
        s = (f"Trial **{n}** — `{rec.get('trial_design_file', rec['design_file'])}`: the search trial the built "
             "design's geometry came from, as the search evaluated it (sized on the searched wearers). Not the "
             "design to build: that is `designs/recommended.yaml` (above).\n\n")
    else:
        s = f"Trial **{n}** — `{rec.get('trial_design_file', rec['design_file'])}`. Why: {rec['reason']}.\n\n"
    if alone:
        s += md_table(["objective", "value"], [[f"`{o}`", P.objective_with_unit(o, float(r[P.OBJECTIVE_COLUMNS[o]]))]
                                             for o in problem.objective_names]) + "\n"
    par = problem.size_parameters(ev.sizes[i:i + 1])
    tendon_mode = study.design_space.tendon
    rows = []
    for m, mn in enumerate(MUSCLE_NAMES):
        if ev.standing_length_change is not None:
            tcell = f"ε0 {fmt_pct(ev.standing_length_change[i, m], 2)}"
        elif ev.shared_tendon is not None:
            tcell = f"{fmt_mm(ev.shared_tendon[i, m])} mm"
        else:
            all_t = np.concatenate([t[i, :, m] for t in ev.tendon_length.values()])
            tcell = f"{fmt_mm(all_t.min())}–{fmt_mm(all_t.max())} mm"
        vel = " / ".join(f"{ev.velocity_max[g][i, m]:.3f}" for g in problem.gaits)
        rows.append([mn, f"{ev.sizes[i, m]} ({base.muscles[m].size or '–'})",
                     f"{fmt_mm(ev.rest_length[i, m])} ({fmt_mm(base.muscles[m].rest_length)})", tcell,
                     str(ev.binding[i, m]),
                     f"{fmt_pct(ev.max_contraction[i, m])} / {fmt_pct(par['max_contraction'][0, m], 0)}",
                     f"{fmt_pct(ev.max_stretch[i, m])} / {fmt_pct(par['max_stretch'][0, m], 0)}", vel])
    tname = {"standing": "standing length change", "shared": "shared tendon", "per_subject": "tendon range"}[tendon_mode]
    s += md_table(["muscle", "size (base)", "rest length [mm] (base)", tname, "rest length set by",
                 "max contraction / limit", "max stretch / limit",
                 "v_max " + " / ".join(problem.gaits) + " [m/s]"], rows) + "\n"
    if alone:
        rows = []
        for v in space.variables:
            x = float(r[v.name])
            rows.append([f"`{v.name}`", fmt_mm(v.base), fmt_mm(x), f"{1000 * (x - v.base):+.1f}",
                         f"{fmt_mm(v.low)}–{fmt_mm(v.high)}", "at bound" if min(x - v.low, v.high - x) < 1e-4 else ""])
        s += "Attachment coordinates (reference height) against the base design:\n\n"
        s += md_table(["variable", "base [mm]", f"trial {n} [mm]", "Δ [mm]", "bounds [mm]", ""], rows) + "\n"
    G = ev.G[i]
    near = P.near_bound(G, problem.constraint_names, ev.rest_length[i], problem.min_moment_arm)
    if near:
        s += f"Constraints within 1 % of their bound (binding) for trial {n}: " + ", ".join(
            f"`{c}` ({fmt_num(G[problem.constraint_names.index(c)])} {P.CONSTRAINT_UNITS[c.split('.')[0]]})" for c in near) + ".\n"
    else:
        s += f"No constraint is within 1 % of its bound for trial {n}.\n"
    lim = []
    for m, mn in enumerate(MUSCLE_NAMES):
        k = ev.max_contraction[i, m] >= (1 - P.NEAR_BOUND) * par["max_contraction"][0, m]
        t = ev.max_stretch[i, m] >= (1 - P.NEAR_BOUND) * par["max_stretch"][0, m]
        if k or t:
            lim.append(f"{mn} ({' and '.join(x for x, y in (('contraction', k), ('stretch', t)) if y)})")
    if lim:
        s += ("McKibben limits reached within 1 % (the sizing makes each muscle as short as its limits allow): "
              + ("every muscle, both limits" if len(lim) == 6 and all(" and " in x for x in lim) else ", ".join(lim))
              + ".\n")
    return s + "\n"


def identical_sets(sets: dict) -> bool:
    """Whether a run's (two or more, non-empty) Pareto sets hold the same trials."""
    members = {tuple(sorted(int(n) for n in ps.trials["number"])) for ps in sets.values()}
    return len(sets) > 1 and len(members) == 1 and all(len(ps) for ps in sets.values())


def _report_md(study, problem, table, sets, least, ev, row_of, rec, hv, check, meta, fig_files, design_files,
               hold=None, analysis=None) -> str:
    c = meta["trials"]
    s = f"# exodesign optimize — {study.name}\n\n"
    if study.description:
        s += study.description.strip() + "\n\n"
    s += (f"Status: **{meta['status']}**; {c.get('complete', 0)} complete trials"
          + "".join(f", {c[k]} {k}" for k in ("pruned", "fail", "running", "waiting") if c.get(k))
          + f", **{c['feasible']} feasible**"
          + f". Seed {meta['seed']}"
          + (f" (the run's; the last session was resumed with seed {meta['session_seed']})"
             if meta.get("session_seed") is not None else "")
          + f"; storage `{meta['storage_url']}` (optuna study `{meta['optuna_study_name']}`).\n\n")
    if meta.get("command"):
        s += f"Command: `{meta['command']}`\n\n"
    s += _timing_section(meta)
    for w in meta["warnings"]:
        s += f"> **WARNING:** {w}\n\n"
    s += _searched_section(study, problem)
    s += _workers_section(meta)

    s += "## Result\n\n"
    if rec is None:
        s += "No complete trial to report.\n\n"
    elif rec["feasible"] and analysis is not None and analysis.verdict is not None:
        s += _built_md(problem, analysis, table, rec)
        s += f"### Its search trial as searched (trial {rec['trial']}; not the built design)\n\n"
        s += _recommended_section(study, problem, table, rec, ev, row_of, design_files, alone=False)
    elif rec["feasible"]:
        s += f"### The recommended design's search trial (trial {rec['trial']}, as searched)\n\n"
        s += _recommended_section(study, problem, table, rec, ev, row_of, design_files)
    else:
        s += ("### No feasible design\n\n**No trial satisfies every constraint.** The least-infeasible "
              "trials (smallest total violation Σ max(G, 0)) and what they violate:\n\n")
        rows = []
        for _, r in least.iterrows():
            viol = [f"`{cn}` {fmt_num(r[cn])}" for cn in P.violated(r, problem.constraint_names)]
            rows.append([int(r["number"]), fmt_num(r["total_violation"]), "; ".join(viol),
                         design_files[("least_infeasible", int(r["number"]))]])
        s += md_table(["trial", "total violation", "violated constraints (value)", "design file"], rows) + "\n"
        if meta.get("margin_diagnosis"):
            s += ("Margins (`margins:` in the study) and the closest design: "
                  + "; ".join(meta["margin_diagnosis"]) + ".\n\n")
        s += ("Relax the limits, margins or requirements these constraints come from, or widen the design space. "
              "Details of the closest design:\n\n")
        s += _recommended_section(study, problem, table, rec, ev, row_of, design_files)

    s += "## Pareto sets\n\n"
    s += ("Feasible trials not dominated in the set's objectives (minimisation; torque margin maximised). "
          "★ marks the knee point (closest to the utopia point after min–max normalising each objective "
          "over the set).\n\n")
    if identical_sets(sets):
        ps = sets["both"]
        s += (f"### {', '.join(f'`{n}`' for n in sets)}: identical — {len(ps)} design{'' if len(ps) == 1 else 's'}\n\n"
              f"The {', '.join(sets)} Pareto sets hold the same designs (each in its `pareto_<set>.csv`); shown "
              "once, ★ the knee point of `both`:\n\n")
        s += _pareto_table(ps, problem, ev, row_of, hold) + "\n"
    else:
        for name, ps in sets.items():
            s += f"### `{name}`: {', '.join(ps.objectives)} — {len(ps)} design{'' if len(ps) == 1 else 's'} (`pareto_{name}.csv`)\n\n"
            if len(ps):
                s += _pareto_table(ps, problem, ev, row_of, hold) + "\n"
            else:
                s += "Empty: no feasible trial.\n\n"
    s += "### Hypervolume\n\n"
    rows = [[f"`{k}`", fmt_num(v["hypervolume"], 6), ", ".join(f"{o} {fmt_num(x)}" for o, x in v["reference_point_by_objective"].items()),
             f"{v['n_points_better_than_reference']} / {v['n_points']}", v["units"]] for k, v in hv.items()]
    s += ("Of each set, in the minimised form (torque margin as −margin), up to its reference point "
          "(`exodesign.optimize.pareto.REFERENCE_POINT`, stored units):\n\n")
    s += md_table(["set", "hypervolume", "reference point", "points better than it", "units"], rows) + "\n"
    conv = meta.get("convergence")
    if conv:
        first = conv["first_feasible_generation"]
        s += (f"**Convergence** (`both`): {conv['sentence']}. First feasible design in generation "
              f"{'–' if first is None else first} of {conv['generations']}"
              + (f"; the reference front comes from {conv['reference_front_trials']:,} trials "
                 "(`exodesign/data/fronts/`)" if conv["reference_front_trials"] else "") + ".\n\n")

    s += "## Constraints: which bind\n\n"
    summ = P.constraint_summary(table, problem.constraint_names)
    s += (f"Share of the {len(table)} complete trials violating each constraint (G > 0; `sizing.*` [m]: the "
          "rest-length interval is empty by that much, `moment_arm.*` [m]: the smallest moment arm is below "
          "the minimum by that much, `torque.*` [-]: 1 − capacity/required of the worst subject"
          + (", `assist.*` [-]: pressure, share delivered and valve against their bounds, `docs/pneumatics.md`"
             if any(c.startswith("assist.") for c in problem.constraint_names) else "") + "):\n\n")
    rows = []
    cols = []                       # (header, G [n_con], near-bound names)
    built = analysis.verdict["built"] if analysis is not None and analysis.verdict is not None else None
    if built is not None:
        Gb = np.array([built["constraints"][c] for c in problem.constraint_names])
        l0 = np.array([built["muscles"][m]["rest_length_m"] for m in MUSCLE_NAMES])
        cols.append(("built design (`designs/recommended.yaml`)", Gb,
                     P.near_bound(Gb, problem.constraint_names, l0, problem.min_moment_arm)))
    if rec is not None:
        i = row_of[rec["trial"]]
        cols.append((f"trial {rec['trial']} as searched" if rec["feasible"] else "least-infeasible trial "
                     f"{rec['trial']}", ev.G[i], P.near_bound(ev.G[i], problem.constraint_names, ev.rest_length[i],
                                                              problem.min_moment_arm)))
    for j, (_, r) in enumerate(summ.iterrows()):
        rows.append([f"`{r['constraint']}`", r["unit"], f"{r['n_violating']}", fmt_pct(r["share_violating"]),
                     f"{r['only_violation']}", fmt_num(r["max_value"])]
                    + [fmt_num(G[j]) + (" **binding**" if r["constraint"] in near else "") for _, G, near in cols])
    s += md_table(["constraint", "unit", "violating", "share", "only violation", "worst value"]
                  + [h for h, _, _ in cols], rows) + "\n"
    if built is not None:
        s += (f"The built design's values: the evaluation that sized its rest lengths, over "
              f"{sized_for_text(built)}; its fit on the searched wearers in its range is in *Build this*.\n\n")
    binding = [r["constraint"] for _, r in summ.iterrows() if r["n_violating"] > 0]
    if binding:
        s += "Constraints violated by some trial: " + ", ".join(f"`{b}`" for b in binding) + ".\n\n"
    else:
        s += "No trial violates any constraint.\n\n"

    s += "## Exported designs and their check\n\n"
    if len(check):
        ok = int(check["reproduces"].sum())
        s += (f"{len(design_files)} design files in `designs/` ({len(check)} distinct trials). Each was reloaded and "
              f"re-evaluated with `exodesign.kinematics.evaluate` on the problem's gait data: {ok} of "
              f"{len(check)} reproduce the optimizer's worst max contraction and stretch of every muscle to "
              f"{REPRODUCTION_TOL:g} (largest difference {check['max_abs_diff'].max():.2g}; `design_check.csv`).\n\n")
        if ok < len(check):
            s += "> **WARNING: some exported designs do not reproduce the optimizer's numbers** — see `design_check.csv`.\n\n"
    else:
        s += "No design exported.\n\n"
    if fig_files:
        s += "## Figures\n\n" + "".join(f"- `{f}`\n" for f in fig_files if f.endswith(".png")) + "\n"
        pngs = [f for f in fig_files if f.endswith(".png")]
        s += "".join(f"![{Path(f).stem}]({f})\n" for f in pngs) + "\n"
    elif "report.html" not in meta["files"]:
        s += ("## Figures\n\nNot written (`--no-figures`; an earlier report's figures and interactive page, which "
              "showed other trials, were removed): `exodesign report RUN_DIR` writes them.\n\n")
    if "report.html" in meta["files"]:
        s += ("## Interactive page\n\n`report.html` (one file, works offline): the front zoomed, parallel "
              "coordinates, hypervolume per generation and every Pareto design's stick figure, curves, fit and "
              "export command; click a design to select it.\n\n")
    s += "## Files\n\n" + "".join(f"- `{f}`\n" for f in meta["files"] if not f.startswith(("designs/", "figures/")))
    s += "- `designs/` (one YAML per design of each Pareto set)" + (
        ", `figures/` (PNG + PDF)\n" if any(f.startswith("figures/") for f in meta["files"]) else "\n")
    s += "\nColumns and units: `docs/optimize_report.md`.\n"
    return s




