"""The answer of a run: which design to build, for which heights, and how well it fits (no files).

* :func:`wearer_fit` — does a design (rest lengths and tendon rule as in its file) keep every
  McKibben limit for each wearer (held-out wearers included)?
* :func:`design_fit_shares` — the same design over the study's fit draws;
* :func:`recommend` — the one recommended design: the size of the size chart that serves the
  reference height, from the candidates ordered by preference (the polished knee point when it is
  feasible and dominates its start, then the knee point, then the rest of the ``both`` set);
  without a chart, the knee point itself.

Shapes: B designs, S wearers, 6 muscles.
"""
from __future__ import annotations

import sys
import threading
from contextlib import contextmanager
from dataclasses import dataclass, replace
from typing import TYPE_CHECKING

import numpy as np

from ..kinematics import as_batch, peaks, prepare_gait
from ..robustness import fit_shares
from ..sizing import within_limits
from .progress import NO_PHASES

if TYPE_CHECKING:   # annotations only: this module imports pandas, the study and the problem lazily
    import pandas as pd

    from ..gait.population import GaitSet
    from ..geometry import Design
    from ..sizes import SizeChart
    from ..study import Study
    from .problem import Evaluation, Problem


def design_limits(problem, designs) -> tuple[np.ndarray, np.ndarray]:
    """McKibben limits [B, 6] (fractions, no margin) of designs' muscle sizes under a study."""
    sizes = np.array([[m.size or problem.space.fixed_sizes[i] for i, m in enumerate(d.muscles)] for d in designs],
                     dtype=object)
    par = problem.size_parameters(sizes)
    return par["max_contraction"], par["max_stretch"]


def wearer_fit(problem, designs, gaitsets: dict, margins: bool = False) -> dict:
    """Per gait, [B, S] bool: every muscle of the wearer inside its limits, tendon ≥ 0.

    ``margins`` True checks against the limits less the study's margins instead.
    """
    designs = list(designs)
    kmax, smax = design_limits(problem, designs)
    if margins:
        kmax, smax = problem.sizing_limits({"max_contraction": kmax, "max_stretch": smax})
    batch = as_batch(designs)
    out = {}
    for g, gs in gaitsets.items():
        if gs is None or gs.n_subjects == 0:
            continue
        pk = peaks(batch, gs)
        out[g] = within_limits(pk.max_contraction, pk.max_stretch, pk.tendon_length, kmax[:, None, :],
                               smax[:, None, :]).all(axis=2)
    return out


def design_fit_shares(problem, design, gaitsets: dict | None = None):
    """:class:`~exodesign.robustness.FitShares` of one design file over the study's fit draws, on
    ``gaitsets`` (default: the wearers searched on); None without fit draws."""
    if problem.fit_draws is None:
        return None
    gaitsets = {g: gd.gaitset for g, gd in problem.gaits.items()} if gaitsets is None else gaitsets
    own = {id(gd.gaitset): gd.prepared for gd in problem.gaits.values()}        # the problem's wearers: prepared
    prepared = [own.get(id(gs)) or prepare_gait(gs) for gs in gaitsets.values() if gs is not None and gs.n_subjects]
    batch = as_batch([design])
    kmax, smax = design_limits(problem, [design])
    mode = problem.fit_tendon_mode if design.tendon == "standing" else "keep"
    tendon = None
    if mode == "keep":
        tendon = np.concatenate([peaks(batch, p).tendon_length for p in prepared], axis=1)
    return fit_shares(batch, problem.fit_draws, problem.points, prepared, rest_length=batch.rest_length,
                      max_contraction=kmax, max_stretch=smax, tendon_mode=mode, tendon_length=tendon,
                      standing_length_change=batch.standing_length_change)


def gaits_in_range(gaitsets: dict, height_range_m) -> dict:
    """The wearers of each gait whose height lies in [low, high] m (None where none)."""
    lo, hi = height_range_m
    out: dict[str, GaitSet | None] = {}
    for g, gs in gaitsets.items():
        if gs is None:
            out[g] = None
            continue
        h = np.asarray(gs.height_m, float)
        mask = (h >= lo - 1e-9) & (h <= hi + 1e-9)
        out[g] = gs.select(mask=mask) if mask.any() else None
    return out


@dataclass(frozen=True)
class Recommendation:
    """The design the report tells you to build.

    Attributes
    ----------
    design : Design — geometry, rest lengths and tendon rule (``designs/recommended.yaml``)
    candidate : int — index into the candidates the chart was built from
    candidate_name : str — "polished trial N", "trial N"
    trial : int — the trial its geometry comes from
    polished : bool
    height_range_m : (low, high) m or None — the heights of its size (None: no chart)
    size_number : int or None
    reason : str — why this design, in words
    """

    design: Design
    candidate: int
    candidate_name: str
    trial: int
    polished: bool
    height_range_m: tuple | None
    size_number: int | None
    reason: str


def recommend(chart, candidates: list, reference_height_m: float, knee_reason: str) -> Recommendation | None:
    """The size of ``chart`` that serves the reference height (or the nearest grid height).

    ``candidates``: list of dicts with ``name``, ``trial``, ``polished``, in the order the chart
    preferred them; the first also with ``design`` (sized on the searched population), the answer
    without a chart or when no size serves the reference height.
    """
    if not candidates:
        return None
    first = candidates[0]
    if chart is None or not chart.sizes:
        return Recommendation(first["design"], 0, first["name"], first["trial"], first["polished"], None, None,
                              knee_reason + "; no size chart")
    grid = np.asarray(chart.heights_m)
    k = int(np.argmin(np.abs(grid - reference_height_m)))
    size = next((s for s in chart.sizes if s.grid[0] <= k <= s.grid[1]), None)
    if size is None:
        return Recommendation(first["design"], 0, first["name"], first["trial"], first["polished"], None, None,
                              knee_reason + f"; no size of the chart serves {100 * grid[k]:.1f} cm")
    c = candidates[size.candidate]
    lo, hi = size.height_range_m
    if size.candidate == 0:
        why = f"{first['name']}: {knee_reason}; its geometry serves {100 * lo:.1f}–{100 * hi:.1f} cm"
    else:
        own = [s for s in chart.sizes if s.candidate == 0]
        reach = ("; ".join(f"{100 * s.height_range_m[0]:.1f}–{100 * s.height_range_m[1]:.1f} cm" for s in own)
                 if own else "no height range of the chart on its own")
        why = (f"the size chart's size for the reference height {100 * grid[k]:.1f} cm: {c['name']} serves "
               f"{100 * lo:.1f}–{100 * hi:.1f} cm, farther than {first['name']} ({knee_reason}), which serves {reach}")
    return Recommendation(size.design, size.candidate, c["name"], c["trial"], c["polished"], (lo, hi), size.number, why)


def margins_table(problem, design, gaitsets: dict, result=None):
    """Smallest margin over all wearers per muscle and limit of one design, against the study's
    limits (:func:`exodesign.evaluation.margin_table` over every gait; pandas DataFrame, one row
    per muscle). ``result``: the design's ``evaluate_design`` on ``gaitsets``, when already made."""
    from ..evaluation import evaluate_design

    kmax, smax = design_limits(problem, [design])
    res = evaluate_design(design, gaitsets) if result is None else result
    m = res.margins({"max_contraction": kmax[0], "max_stretch": smax[0]})
    over = "all" if (m["gait"] == "all").any() else m["gait"].iloc[0]
    return m[m["gait"] == over].drop(columns="gait").reset_index(drop=True)


#: A tendon this close to a bound of ``design_space.tendon_length_m``, or beyond it, is on it [m].
TENDON_AT_BOUND_M = 5e-4


def tendon_use(problem, design, gaitsets: dict) -> dict:
    """The tendons l* one design gives the wearers of ``gaitsets`` (its tendon rule at their
    heights) against the study's bounds ``design_space.tendon_length_m``.

    Returns
    -------
    dict with ``bounds_m`` (low, high) m, ``tolerance_m`` (:data:`TENDON_AT_BOUND_M`), ``wearers``
    (S) and ``table``: pandas DataFrame, one row per muscle — ``tendon_min_m``, ``tendon_max_m``
    over the wearers [m] (NaN without wearers), ``at_low`` / ``at_high`` (wearers on the lower /
    upper bound: within the tolerance or beyond), ``below_low`` / ``above_high`` (beyond it).
    """
    import pandas as pd

    from ..geometry import MUSCLE_NAMES

    lo, hi = problem.study.design_space.tendon_length_m
    batch = as_batch([design])
    parts = [peaks(batch, gs).tendon_length[0] for gs in gaitsets.values() if gs is not None and gs.n_subjects]
    lt = np.concatenate(parts) if parts else np.full((0, 6), np.nan)          # [S, 6] m
    tol = TENDON_AT_BOUND_M
    table = pd.DataFrame({
        "muscle": list(MUSCLE_NAMES),
        "tendon_min_m": lt.min(axis=0) if len(lt) else np.full(6, np.nan),
        "tendon_max_m": lt.max(axis=0) if len(lt) else np.full(6, np.nan),
        "at_low": (lt <= lo + tol).sum(axis=0), "below_low": (lt < lo - tol).sum(axis=0),
        "at_high": (lt >= hi - tol).sum(axis=0), "above_high": (lt > hi + tol).sum(axis=0)})
    return {"bounds_m": (float(lo), float(hi)), "tolerance_m": tol, "wearers": int(len(lt)), "table": table}


def verdict(problem, answer: Recommendation, pareto_designs: dict) -> dict:
    """Everything the report's first lines say about the recommended design.

    Parameters
    ----------
    problem : Problem (searched wearers in ``problem.gaits``, held-out ones in ``problem.holdout``)
    answer : Recommendation
    pareto_designs : dict trial number → Design of the Pareto sets (checked on the held-out wearers)

    Returns
    -------
    dict with ``search`` / ``holdout`` (fits, of; per gait), ``holdout["per_trial"]`` {trial: (fits, of)},
    ``fit_draws`` (shares over the draws, or None), ``margins`` (DataFrame, :func:`margins_table`
    over the searched and held-out wearers in the size's range), ``tolerances`` (DataFrame,
    :func:`exodesign.tolerance.fit_tolerances`), ``tendons`` (:func:`tendon_use` on those wearers),
    ``stand_in_heights_m`` ((low, high) m when no searched wearer lies in the size's range: fit draws,
    margins, tolerances and tendons are then those of the searched wearers given its two end
    heights; else None).
    """
    from ..gait.population import GaitSet
    from ..tolerance import fit_tolerances

    design = answer.design
    searched = {g: gd.gaitset for g, gd in problem.gaits.items()}
    held = dict(problem.holdout)
    rng = answer.height_range_m
    if rng is not None:
        searched_in, held_in = gaits_in_range(searched, rng), gaits_in_range(held, rng)
    else:
        searched_in, held_in = searched, held

    def count(fit: dict) -> dict:
        per = {g: (int(v[0].sum()), int(v.shape[1])) for g, v in fit.items()}
        return {"fits": sum(a for a, _ in per.values()), "of": sum(b for _, b in per.values()), "per_gait": per}

    search: dict = (count(wearer_fit(problem, [design], searched_in)) if any(
        gs is not None for gs in searched_in.values()) else {"fits": 0, "of": 0, "per_gait": {}})
    search["outside_range"] = sum(gs.n_subjects for gs in searched.values()) - search["of"]
    # no searched wearer in the size's range: its fit draws, margins, tolerances and tendons are
    # judged on the searched wearers given the range's two end heights (as the size chart sized it)
    stand_in = None
    judged = searched_in
    if rng is not None and search["of"] == 0:
        from ..sizes import height_group

        def at(h: float) -> dict:
            grp = height_group(searched, h)
            for g, gs in grp.items():              # ids of their own: the same wearers at two heights
                sub = gs.subjects.copy()
                sub["subject_id"] = [f"{i}@{100 * h:.1f}cm" for i in sub["subject_id"]]
                grp[g] = replace(gs, subjects=sub)
            return grp

        ends = [at(float(h)) for h in rng]
        judged = {g: GaitSet.concat(ends[0][g], ends[1][g]) for g in searched}
        stand_in = [float(rng[0]), float(rng[1])]
    holdout = None
    if held:
        holdout = count(wearer_fit(problem, [design], held_in))
        holdout["outside_range"] = sum(gs.n_subjects for gs in held.values()) - holdout["of"]
        trials = list(pareto_designs)
        per_trial = {}
        if trials:
            fit = wearer_fit(problem, [pareto_designs[n] for n in trials], held)
            for b, n in enumerate(trials):
                per_trial[n] = (int(sum(v[b].sum() for v in fit.values())), int(sum(v.shape[1] for v in fit.values())))
        holdout["per_trial"] = per_trial
    draws = None
    if problem.fit_draws is not None:
        rob = problem.study.robustness
        fs = design_fit_shares(problem, design, judged)
        draws = {"n_draws": problem.fit_draws.n_draws, "attachment_mm": rob.attachment_mm,
                 "attachment_mode": rob.attachment_mode, "pelvic_tilt_deg": rob.pelvic_tilt_deg,
                 "segment_scale_sd": rob.segment_scale_sd, "tendon": problem.fit_tendon_mode,
                 "required_share": rob.share, "seed": problem.fit_draws.seed,
                 "min_share": float(fs.min_share[0]), "all_within_share": float(fs.all_within_share[0]),
                 "worst_contraction": fs.worst_contraction[0].tolist(), "worst_stretch": fs.worst_stretch[0].tolist()}
        if any(gs is not None for gs in held_in.values()):
            fh = design_fit_shares(problem, design, {g: gs for g, gs in held_in.items() if gs is not None})
            draws["holdout_min_share"] = float(fh.min_share[0])
            draws["holdout_all_within_share"] = float(fh.all_within_share[0])
    everyone = {g: v for g, v in judged.items() if v is not None}

    for g, gs in held_in.items():
        if gs is not None:
            everyone[g] = GaitSet.concat(everyone[g], gs) if g in everyone else gs
    margins = margins_table(problem, design, everyone)
    kmax, smax = design_limits(problem, [design])
    tol = fit_tolerances(design, everyone, max_contraction=kmax[0], max_stretch=smax[0],
                         tendon=problem.fit_tendon_mode)
    return {"search": search, "holdout": holdout, "fit_draws": draws, "margins": margins, "tolerances": tol,
            "tendons": tendon_use(problem, design, everyone), "stand_in_heights_m": stand_in}


def wearer_sizes(size_ranges, heights_m) -> np.ndarray:
    """[S] int: the number (1-based, in ``size_ranges`` order) of the size whose height range
    (low, high) m holds each height [S] m; 0 where no size's range does."""
    h = np.asarray(heights_m, dtype=np.float64)
    out = np.zeros(h.shape, dtype=int)
    for k, (lo, hi) in reversed(list(enumerate(size_ranges, start=1))):
        out[(h >= lo - 1e-9) & (h <= hi + 1e-9)] = k
    return out


def outside_range(chart, height_range_m, gaitsets: dict) -> dict:
    """Of the wearers of ``gaitsets`` outside ``height_range_m`` (low, high) m: ``outside``, how
    many another size of ``chart`` serves (``other_sizes``) and how many no size does (``no_size``
    = ``below_chart`` + ``above_chart``, shorter / taller than the chart's grid heights, +
    ``in_chart_no_size``, inside the grid but in no size's range); ``chart_heights_m`` (lowest,
    highest grid height) or None."""
    sets = [np.asarray(gs.height_m, float) for gs in gaitsets.values() if gs is not None]
    h = np.concatenate(sets) if sets else np.zeros(0)
    out: dict[str, int | list[float] | None] = {"outside": 0, "other_sizes": 0, "no_size": 0, "below_chart": 0,
                                                "above_chart": 0, "in_chart_no_size": 0, "chart_heights_m": None}
    if height_range_m is None:
        return out
    lo, hi = height_range_m
    h = h[(h < lo - 1e-9) | (h > hi + 1e-9)]
    grid = np.asarray(chart.heights_m, float) if chart is not None else np.zeros(0)
    k = wearer_sizes([s.height_range_m for s in chart.sizes] if chart is not None else [], h)
    none = h[k == 0]
    below = int((none < grid[0] - 1e-9).sum()) if len(grid) else 0
    above = int((none > grid[-1] + 1e-9).sum()) if len(grid) else 0
    out.update(outside=int(len(h)), other_sizes=int((k > 0).sum()), no_size=int(len(none)), below_chart=below,
               above_chart=above, in_chart_no_size=int(len(none)) - below - above,
               chart_heights_m=[float(grid[0]), float(grid[-1])] if len(grid) else None)
    return out


def design_muscles(design) -> dict:
    """Each muscle of a Design as its file holds it: {name: ``size``, ``rest_length_m``,
    ``standing_length_change`` (None unless tendons are set standing), ``tendon_length_m``,
    ``points`` [{``point`` (origin, via0…, insertion), ``segment``, ``along_m``, ``offset_m``,
    ``along_scaling``, ``offset_scaling``}]} (m, at the design's reference height)."""
    out = {}
    for m in design.muscles:
        names = ["origin"] + [f"via{k}" for k in range(len(m.via))] + ["insertion"]
        out[m.name] = {
            "size": m.size, "rest_length_m": float(m.rest_length),
            "standing_length_change": float(m.standing_length_change) if design.tendon == "standing" else None,
            "tendon_length_m": None if m.tendon_length is None else float(m.tendon_length),
            "points": [{"point": n, "segment": p.segment, "along_m": float(p.along), "offset_m": float(p.offset),
                        "along_scaling": p.along_scaling, "offset_scaling": p.offset_scaling}
                       for n, p in zip(names, m.points)]}
    return out


def built_design(problem, answer: Recommendation, chart, v: dict, x, size_index=None, evaluation=None,
                 row: int = 0) -> dict:
    """The built design's numbers (``designs/recommended.yaml``), the one record every file of the
    run folder reads.

    With a size of the chart: its geometry, and the objectives and constraint values of the
    evaluation that sized its rest lengths (the problem on the wearers of its size's grid heights,
    as ``sizes.csv``). Without one: the first candidate's geometry ``x`` [n_var] m (``size_index``)
    sized on the searched wearers, row ``row`` of ``evaluation`` (evaluated here when None).
    Catalogue sizes, rest lengths, ε0 / tendons and attachments as the design file holds them;
    fit draws and wearer counts as the verdict ``v`` gives them (the design file on the searched
    wearers in its range).

    Returns
    -------
    dict with ``design_file``, ``source`` ("polished trial N", "trial N"), ``trial``, ``polished``,
    ``size``, ``height_range_m``, ``sized_for_m`` ((low, high) m of the grid heights its lengths
    were sized for; None: the searched wearers), ``population`` (``rescale``/``binned``/
    ``searched``), ``x_m`` {variable: m}, ``tendon``, ``muscles`` (:func:`design_muscles`),
    ``reference_height_m``, ``objectives`` {name: natural sign, stored units}, ``constraints``
    {name: G}, ``fit_draws`` (``min_share``, ``all_within_share``, ``required_share``,
    ``n_draws``) or None, ``wearers`` {``searched``/``held_out``: ``fits``, ``of`` and
    :func:`outside_range`} (held_out None without held-out wearers).
    """
    from .pareto import STORED_SIGN

    d = answer.design
    size = None
    if answer.size_number is not None and chart is not None:
        size = next(s for s in chart.sizes if s.number == answer.size_number)
    if size is not None:
        objectives, constraints = dict(size.objectives), dict(size.constraints)
        x, sized_for, population = size.x, [float(h) for h in size.sized_on_m], chart.mode
    else:
        ev = evaluation
        if ev is None:
            ev, row = problem.evaluate(np.atleast_2d(x), None if size_index is None else np.atleast_2d(size_index)), 0
        objectives = {o: float(STORED_SIGN[o] * ev.F[row, j]) for j, o in enumerate(problem.objective_names)}
        constraints = {c: float(ev.G[row, k]) for k, c in enumerate(problem.constraint_names)}
        sized_for, population = None, "searched"
    rng = answer.height_range_m
    searched = {g: gd.gaitset for g, gd in problem.gaits.items()}
    wearers = {"searched": {"fits": v["search"]["fits"], "of": v["search"]["of"],
                            **outside_range(chart, rng, searched)}, "held_out": None}
    if v["holdout"] is not None:
        wearers["held_out"] = {"fits": v["holdout"]["fits"], "of": v["holdout"]["of"],
                               **outside_range(chart, rng, dict(problem.holdout))}
    fd = v["fit_draws"]
    return {
        "design_file": "designs/recommended.yaml", "source": answer.candidate_name, "trial": int(answer.trial),
        "polished": bool(answer.polished), "size": answer.size_number,
        "height_range_m": None if rng is None else [float(h) for h in rng], "sized_for_m": sized_for,
        "population": population, "x_m": dict(zip(problem.space.names, (float(u) for u in np.ravel(x)))),
        "reference_height_m": float(d.reference_height), "tendon": d.tendon, "muscles": design_muscles(d),
        "objectives": objectives, "constraints": constraints,
        "fit_draws": None if fd is None else {k: fd[k] for k in ("min_share", "all_within_share", "required_share",
                                                                 "n_draws")},
        "wearers": wearers,
    }


def margin_diagnosis(problem, x, size_index=None) -> list[str]:
    """Which of the study's margins keep one infeasible design from being feasible, in words.

    The design is evaluated again with each margin relaxed alone (contraction margin 0, stretch
    margin 0, torque safety factor 1) and, when none alone is the cause, with all three relaxed;
    each line says what that changes.
    """
    from ..study import Margins

    m = problem.study.margins
    X = np.atleast_2d(x)
    si = None if size_index is None else np.atleast_2d(size_index)
    gaits = {g: gd.gaitset for g, gd in problem.gaits.items()}

    def violated(**relax) -> set:
        study = problem.study.model_copy(update={"margins": Margins(**{**m.model_dump(), **relax})})
        ev = type(problem)(study, problem.space, gaits, fit_draws=problem.fit_draws).evaluate(X, si)
        return {c for c, g in zip(problem.constraint_names, ev.G[0]) if g > 0}

    before = violated()
    relaxations = [(f, v, label) for f, v, label in (
        ("contraction_points", 0.0, f"the contraction margin ({m.contraction_points:g} points)"),
        ("stretch_points", 0.0, f"the stretch margin ({m.stretch_points:g} points)"),
        ("torque_safety_factor", 1.0, f"the torque safety factor ({m.torque_safety_factor:g})"))
        if getattr(m, f) != v]
    lines = []
    for field, value, label in relaxations:
        after = violated(**{field: value})
        if before - after:
            lines.append(f"without {label}: " + ", ".join(f"`{c}`" for c in sorted(before - after)) + " would be met"
                         + (" and the design feasible" if not after else ""))
    if relaxations and not lines:
        after = violated(**{f: v for f, v, _ in relaxations})
        lines.append("no margin alone is the cause" + ("; without any margin the design would be feasible"
                                                      if not after else "; it stays infeasible without any margin"))
    return lines


# ---- the whole analysis of a run (what the run folder's files show) --------------------------------
#: Largest |difference| allowed between the problem's and an exported design's re-evaluated
#: worst contraction / stretch (fractions of rest length).
REPRODUCTION_TOL = 1e-9
#: Least-infeasible trials reported (and exported) when nothing is feasible.
N_LEAST_INFEASIBLE = 5
#: Candidate geometries of the size chart: the knee point and the members of the ``both`` set
#: nearest to it (each costs one problem evaluation per height interval, fit draws included).
MAX_CHART_CANDIDATES = 16
#: Subjects drawn per gait in the recommended design's figures (all if fewer).
FIGURE_SUBJECTS = 400
#: What the report shows of each worker's registry record.
WORKER_FIELDS = ("index", "host", "pid", "seed", "status", "n_written", "n_dropped", "started_at", "stopped_at")


@dataclass
class RunAnalysis:
    """Everything a run's report shows, computed from its stored trials (no files written).

    Attributes
    ----------
    study, problem : the validated Study and its Problem
    optuna_study_name : str
    table : DataFrame — every trial (``pareto.trials_table``), one row per trial
    sets : dict set name → ParetoSet (``walking``, ``running``, ``both``)
    least : DataFrame — least-infeasible trials (empty when any trial is feasible)
    exported : list[int] — trial numbers exported (every Pareto member + ``least``), E of them
    X [E, n_var] m, SI [E, n_size] or None, ev : the problem's evaluation of ``exported`` (None if E = 0)
    row_of : dict trial number → row of ``X``/``ev``
    limits : (max contraction, max stretch) [E, 6] of the exported designs' sizes, or None
    designs : dict (set name, trial) → Design, in the order of the set members (``designs/<set>_<n>.yaml``)
    check : DataFrame — the reproduction check of each exported design (as read back from its YAML)
    polished : list of dicts (one per polished trial) ; polished_designs : dict trial → Design
    chart : SizeChart or None ; answer : Recommendation or None (``design``: the file's design)
    recommended : dict — the recommended design as recorded in ``metadata.json`` (None: no trial)
    verdict : dict or None — :func:`verdict` plus ``answer`` and ``built`` (:func:`built_design`)
    diagnosis : list[str] or None — why the least-infeasible trial fails, when nothing is feasible
    pneumatics : (table, profiles) of the recommended design, or None
    figure_design : (Design, EvaluationResult) — the recommended (or least-infeasible) design on at
        most ``FIGURE_SUBJECTS`` wearers per gait, for its figures; None without figures or design
    hypervolume : dict set name → hypervolume record (``hypervolume.json``)
    counts : dict trial state → count (+ total, feasible) ; workers : list of worker records
    warnings : list[str]
    views : dict or None — what ``report.html`` shows (:func:`exodesign.optimize.views.run_views`);
        set by the run workflow (``runs.report_run``) when figures are made, None otherwise
    """

    study: Study
    problem: Problem
    optuna_study_name: str
    table: pd.DataFrame
    sets: dict
    least: pd.DataFrame
    exported: list
    X: np.ndarray
    SI: np.ndarray | None
    ev: Evaluation | None
    row_of: dict
    limits: tuple | None
    designs: dict
    check: pd.DataFrame
    polished: list
    polished_designs: dict
    chart: SizeChart | None
    answer: Recommendation | None
    recommended: dict | None
    verdict: dict | None
    diagnosis: list | None
    pneumatics: tuple | None
    figure_design: tuple | None
    hypervolume: dict
    counts: dict
    workers: list
    warnings: list
    views: dict | None = None
    convergence: dict | None = None


def run_convergence(study, problem, table, both) -> dict | None:
    """How converged a run is (:func:`exodesign.optimize.fronts.convergence` on the ``both`` set):
    ``sentence``, ``share`` of the reference front's hypervolume (None without one), ``growth`` over
    the last generations, ``converged``, ``first_feasible_generation`` (None: no feasible trial) and
    ``generations``; None for a one-objective study."""
    from .fronts import convergence, load_reference_front
    from .pareto import hypervolume_history

    if len(both.objectives) < 2 or not len(table):
        return None
    hist = hypervolume_history(table, both.objectives)
    feasible_gens = hist["generation"][hist["n_feasible"] > 0]          # n_feasible counts up to each generation
    front = load_reference_front(study, {g: gd.gaitset for g, gd in problem.gaits.items()})
    c = convergence(hist["hypervolume"].tolist(), front, both.F if front is not None else None)
    first = int(feasible_gens.iloc[0]) if len(feasible_gens) else None
    return {"sentence": c.sentence(), "share": c.share, "growth": c.growth, "window": c.window,
            "converged": c.converged, "first_feasible_generation": first, "generations": int(len(hist)),
            "reference_front_trials": None if front is None else front.trials}


def _read_back(design, source: str):
    """``design`` as its YAML file gives it back (the file's floats, its schema's checks; parsed with
    libyaml's safe loader when PyYAML has it: the same data, faster)."""
    import yaml

    from ..geometry import Design

    loader = getattr(yaml, "CSafeLoader", yaml.SafeLoader)
    return Design.from_dict(yaml.load(design.to_yaml(), Loader=loader), source=source)  # noqa: S506 — a safe loader


def design_file_name(set_name: str, trial: int) -> str:
    """Run-folder path of an exported design: ``designs/<set>_<trial>.yaml``."""
    return f"designs/{set_name}_{int(trial)}.yaml"


def trial_counts(optuna_study) -> dict:
    """Trials per state (lower-case names) and ``total`` of an optuna study."""
    counts: dict = {}
    for t in optuna_study.get_trials(deepcopy=False):
        counts[t.state.name.lower()] = counts.get(t.state.name.lower(), 0) + 1
    counts["total"] = sum(counts.values())
    return counts


def worker_registry(optuna_study) -> list[dict]:
    """The workers that worked on the study (as the storage records them now), or []."""
    from .optuna_private import study_id, study_storage
    from .storage import WORKER_KEY

    attrs = study_storage(optuna_study).get_study_system_attrs(study_id(optuna_study))
    recs = sorted((int(k[len(WORKER_KEY):]), v) for k, v in attrs.items() if k.startswith(WORKER_KEY))
    return [{f: rec.get(f, k if f == "index" else None) for f in WORKER_FIELDS} for k, rec in recs]


def recommended_pneumatics(study, problem, design):
    """(table, profiles) of :func:`exodesign.pneumatics.design_pneumatics` for ``design`` on the
    searched wearers of every assisted gait and, in the table (``wearers`` = ``held_out``), the
    held-out ones, with the study's supply and bottle."""
    import pandas as pd

    from ..pneumatics import design_pneumatics, table_options

    kw = table_options(study.assistance)
    gaitsets = {g: gd.gaitset for g, gd in problem.gaits.items()}
    table, profiles = design_pneumatics(design, gaitsets, problem.asked, **kw)
    table.insert(1, "wearers", "searched")
    held = {g: gs for g, gs in problem.holdout.items() if g in problem.asked}
    if held:
        hold, _ = design_pneumatics(design, held, {g: problem.asked_of(g, gs) for g, gs in held.items()}, **kw)
        hold.insert(1, "wearers", "held_out")
        table = pd.concat([table, hold], ignore_index=True)
    return table, profiles


def figure_gaitsets(problem) -> dict:
    """The searched wearers of each gait, at most ``FIGURE_SUBJECTS`` of them (evenly spaced)."""
    out = {}
    for g, gd in problem.gaits.items():
        gs = gd.gaitset
        if gs.n_subjects > FIGURE_SUBJECTS:
            pick = np.linspace(0, gs.n_subjects - 1, FIGURE_SUBJECTS).round().astype(int)
            gs = gs.select(subject_ids=[gs.subject_ids[i] for i in np.unique(pick)])
        out[g] = gs
    return out


class InThread:
    """``fn(*args)`` run in a thread of its own from now on (a daemon: an interrupted run does not
    wait for it); :meth:`result` waits for it and returns its value, or raises what it raised.
    With ``threaded`` False it runs here and now, in the caller's thread."""

    def __init__(self, fn, *args, threaded: bool = True):
        self._out: dict = {}
        self.threaded = threaded

        def run():
            try:
                self._out["value"] = fn(*args)
            except BaseException as e:  # noqa: BLE001 — handed to the caller by result()
                self._out["error"] = e

        self._thread = None
        if threaded:
            self._thread = threading.Thread(target=run, name=f"exodesign-{getattr(fn, '__name__', 'work')}",
                                            daemon=True)
            self._thread.start()
        else:
            run()

    def result(self):
        if self._thread is not None:
            self._thread.join()
        if "error" in self._out:
            raise self._out["error"]
        return self._out["value"]


def kernels_take_two_threads() -> bool:
    """numba's threading layer takes parallel kernels launched from two threads at once (``omp``,
    ``tbb``; not ``workqueue``, which aborts the process)."""
    try:
        import numba

        numba.get_num_threads()                      # starts the threading layer
        return numba.threading_layer() in ("omp", "tbb")
    except Exception:  # noqa: BLE001 — no numba, or no threading layer: say no
        return False


@contextmanager
def _short_switch_interval(seconds: float = 5e-4):
    """Python's thread switch interval shortened inside the block: a thread coming back from a
    compiled kernel (which runs without the interpreter lock) gets the interpreter within
    ``seconds`` instead of 5 ms while the other thread runs Python."""
    before = sys.getswitchinterval()
    sys.setswitchinterval(seconds)
    try:
        yield
    finally:
        sys.setswitchinterval(before)


def _one_thread_if(condition: bool):
    """numba's kernels on one thread inside the block if ``condition`` (:func:`polish.one_thread`)."""
    from contextlib import nullcontext

    from .polish import one_thread

    return one_thread() if condition else nullcontext()


def _polish_all(problem, starts: list, max_evaluations: int) -> list:
    """[(trial, :class:`~exodesign.optimize.polish.Polished`)] of each (trial, x [n_var] m, size index)."""
    from .polish import polish

    return [(n, polish(problem, x, si, max_evaluations=max_evaluations)) for n, x, si in starts]


def analyse_run(study, problem, optuna_study, figures: bool = True, progress=None) -> RunAnalysis:
    """The analysis behind a run folder: Pareto sets, the exported designs and their reproduction
    check, polishing, the size chart, the one recommended design and its verdict (fit, margins,
    tolerances), pneumatics and hypervolume — computed from the stored trials, no file written.
    ``figures``: also evaluate the design the figures show (``RunAnalysis.figure_design``);
    ``progress``: a :class:`~exodesign.optimize.progress.Phases` told each phase (None: silent)."""
    import warnings as _warnings
    from dataclasses import replace

    import pandas as pd

    from ..evaluation import reevaluate_extremes_of
    from ..geometry import MUSCLE_NAMES
    from . import pareto as P

    space = problem.space
    warn: list[str] = []
    phases = NO_PHASES if progress is None else progress
    phases.begin("trials and Pareto sets")
    table = P.trials_table(optuna_study, problem)
    sets = P.pareto_sets(table, problem.objective_names)
    any_feasible = bool(table["feasible"].any()) if len(table) else False
    least = P.least_infeasible(table, N_LEAST_INFEASIBLE) if not any_feasible else P.least_infeasible(table.iloc[:0])

    # every exported trial, evaluated once with the problem
    exported = sorted({int(n) for s in sets.values() for n in s.trials["number"]} | {int(n) for n in least["number"]})
    phases.begin("exported designs", detail=f"{len(exported)} designs evaluated, written back and checked")
    ex_rows = table.set_index("number").loc[exported].reset_index() if exported else table.iloc[:0]
    X, SI = P.design_inputs(ex_rows, space)
    ev = problem.evaluate(X, SI) if len(ex_rows) else None
    row_of = {n: i for i, n in enumerate(exported)}
    limits = None
    if ev is not None:
        F_stored = P.objective_matrix(ex_rows, problem.objective_names)
        if not np.allclose(ev.F, F_stored, rtol=1e-9, atol=1e-12, equal_nan=True):
            bad = np.abs(ev.F - F_stored).max()
            warn.append(f"the stored objectives of {int((~np.isclose(ev.F, F_stored, rtol=1e-9, atol=1e-12)).any(axis=1).sum())} "
                        f"exported trials differ from a re-evaluation with this study (max |Δ| {bad:.3g}): "
                        "was the study or the population changed after the run?")
        par = problem.size_parameters(ev.sizes)     # McKibben limits [E, 6]: margin = limit − the worst wearer's value
        limits = (par["max_contraction"], par["max_stretch"])

    # polishing with scipy (optional): in a thread of its own from here on, while this one writes the
    # design files, checks them and computes the size chart's table of the unpolished candidates
    # (one after the other where numba's threading layer cannot take kernels from two threads)
    both = sets["both"]
    polishing = None
    if study.optimizer.polish != "none" and both.knee is not None:
        todo = [both.knee_trial] if study.optimizer.polish == "recommended" else [int(n) for n in both.trials["number"]]
        polishing = InThread(_polish_all, problem, [(n, X[row_of[n]], None if SI is None else SI[row_of[n]]) for n in todo],
                             study.optimizer.polish_evaluations, threaded=kernels_take_two_threads())

    # the exported designs, each as its file gives it back, and their reproduction check
    designs: dict = {}
    first_design: dict = {}
    members = [(name, s.trials) for name, s in sets.items()] + [("least_infeasible", least)]
    for set_name, rows in members:
        for n in rows["number"]:
            n = int(n)
            i = row_of[n]
            assert ev is not None  # every member is exported, and the exported trials are evaluated
            stem = f"{set_name}_{n}"
            d = problem.design(X, SI, index=i, name=f"{study.name}-{stem}", evaluation=ev)
            objs = ", ".join(f"{o} {P.objective_with_unit(o, P.STORED_SIGN[o] * ev.F[i, j])}"
                             for j, o in enumerate(problem.objective_names))
            label = ("Pareto set " + set_name) if set_name != "least_infeasible" else "least infeasible (NOT feasible)"
            d = replace(d, description=f"exodesign optimize, study {study.name}: trial {n}, {label}; {objs}")
            designs[(set_name, n)] = _read_back(d, design_file_name(set_name, n))
            first_design.setdefault(n, (design_file_name(set_name, n), designs[(set_name, n)]))
    gaitsets = {g: gd.gaitset for g, gd in problem.gaits.items()}
    check_rows = []
    extremes = reevaluate_extremes_of([loaded for _, loaded in first_design.values()], gaitsets)
    for b, (n, (fname, loaded)) in enumerate(first_design.items()):
        i = row_of[n]
        assert ev is not None  # every member is exported, and the exported trials are evaluated
        kmax, smax = extremes[0][b], extremes[1][b]
        dk = np.abs(kmax - ev.max_contraction[i])
        ds = np.abs(smax - ev.max_stretch[i])
        row = {"number": n, "design_file": fname, "max_abs_diff": float(max(dk.max(), ds.max())),
               "reproduces": bool(max(dk.max(), ds.max()) <= REPRODUCTION_TOL)}
        for m, name in enumerate(MUSCLE_NAMES):
            row[f"max_contraction.{name}.problem"] = float(ev.max_contraction[i, m])
            row[f"max_contraction.{name}.design"] = float(kmax[m])
            row[f"max_stretch.{name}.problem"] = float(ev.max_stretch[i, m])
            row[f"max_stretch.{name}.design"] = float(smax[m])
        check_rows.append(row)
    check = pd.DataFrame(check_rows)
    n_bad = int((~check["reproduces"]).sum()) if len(check) else 0
    if n_bad:
        msg = (f"{n_bad} of {len(check)} exported design files do NOT reproduce the optimizer's worst "
               f"contraction/stretch (max |Δ| {check['max_abs_diff'].max():.3g} > {REPRODUCTION_TOL:g})")
        if study.design_space.tendon == "per_subject":
            msg += ("; expected with design_space.tendon = per_subject: a design file has one tendon rule for "
                    "every wearer, not the LP's tendon per subject")
        warn.append(msg)
        _warnings.warn(msg, RuntimeWarning, stacklevel=2)

    # the size chart's candidates: the knee point first (polished, when that is feasible and dominates
    # its start), then the other members by their distance from it (normalised objectives)
    order: list = []
    if both.knee is not None:
        Fb = P.normalise_front(both.F)
        dist = np.linalg.norm(Fb - Fb[both.knee][None, :], axis=1)
        numbers = [int(n) for n in both.trials["number"]]
        order = [numbers[k] for k in np.argsort(dist, kind="stable")][:MAX_CHART_CANDIDATES]
    if polishing is not None:
        phases.begin("polishing", detail=f"{len(todo)} design{'' if len(todo) == 1 else 's'} (scipy COBYLA)")
    known = None
    if polishing is not None and polishing.threaded and order:
        from ..sizes import chart_rows
        from .polish import one_thread

        rows = [row_of[n] for n in order]
        with one_thread(), _short_switch_interval():     # two threads on the cores: numba's kernels on one each
            known = chart_rows(problem, X[rows], size_index=None if SI is None else SI[rows])

    polished: list = []
    polished_designs: dict = {}
    polished_x: dict = {}
    polished_ev: dict = {}                    # trial → the problem's Evaluation of its polished x (or None)
    for n, p in (polishing.result() if polishing is not None else []):
        i = row_of[n]
        stem = f"polished_{n}"
        polished_ev[n] = p.evaluation
        d = problem.design(p.x[None, :], None if SI is None else SI[i:i + 1], index=0, name=f"{study.name}-{stem}",
                           evaluation=p.evaluation)
        d = replace(d, description=f"exodesign optimize, study {study.name}: trial {n} polished with scipy COBYLA")
        polished_designs[n] = d
        feasible = bool(p.feasible)          # polish keeps only points that meet every constraint
        polished_x[n] = (p.x, feasible and p.dominates)
        polished.append({"trial": n, "design_file": f"designs/{stem}.yaml", "evaluations": p.evaluations,
                         "dominates_start": p.dominates, "feasible": feasible,
                         **{f"{o}.start": float(P.STORED_SIGN[o] * p.F0[j]) for j, o in enumerate(problem.objective_names)},
                         **{f"{o}.polished": float(P.STORED_SIGN[o] * p.F[j]) for j, o in enumerate(problem.objective_names)}})

    # the size chart and the one recommended design
    candidates, cand_X, cand_SI = [], [], []
    if both.knee is not None:
        kx = polished_x.get(both.knee_trial)
        if kx is not None and kx[1]:
            i = row_of[both.knee_trial]
            candidates.append({"name": f"polished trial {both.knee_trial}", "trial": both.knee_trial, "polished": True})
            cand_X.append(kx[0])
            cand_SI.append(None if SI is None else SI[i])
        for n in order:
            i = row_of[n]
            candidates.append({"name": f"trial {n}", "trial": n, "polished": False})
            cand_X.append(X[i])
            cand_SI.append(None if SI is None else SI[i])
    chart = None
    if candidates:
        from ..sizes import size_chart

        phases.begin("size chart", detail=f"{len(candidates)} candidate geometries")

        CX = np.array(cand_X)
        CSI = None if SI is None else np.array(cand_SI)
        # the first candidate as sized on the searched wearers: the answer when no size serves the reference height
        # (with the evaluation of its geometry already made: the polish's, or the exported trials')
        first = candidates[0]
        rec_name = f"{study.name}-recommended"
        if not first["polished"]:
            first["design"] = problem.design(X, SI, index=row_of[first["trial"]], name=rec_name, evaluation=ev)
        else:
            first["design"] = problem.design(CX[:1], None if CSI is None else CSI[:1], index=0, name=rec_name,
                                             evaluation=polished_ev.get(first["trial"]))
        # with the unpolished candidates' rows known, what is left is one design at a time: one thread
        with _one_thread_if(known is not None):
            chart = size_chart(problem, CX, size_index=CSI, names=[c["name"] for c in candidates], prefer="order",
                               known=known)
    rec, answer = None, None
    if candidates:
        knee_reason = both.knee_reason + (" (polished with COBYLA: feasible and dominating its start)"
                                          if candidates[0]["polished"] else "")
        answer = recommend(chart, candidates, problem.space.base.reference_height, knee_reason)
        assert answer is not None  # recommend answers whenever there are candidates
        rec_design = replace(answer.design, name=f"{study.name}-recommended",
                             description=f"exodesign optimize, study {study.name}: the recommended design — "
                                         f"{answer.reason}")
        rec = {"set": "both", "trial": answer.trial, "polished": answer.polished, "reason": answer.reason,
               "design_file": "designs/recommended.yaml", "geometry": answer.candidate_name,
               "trial_design_file": design_file_name("both", answer.trial), "feasible": True,
               "size": answer.size_number,
               "height_range_m": None if answer.height_range_m is None else list(answer.height_range_m)}
        answer = replace(answer, design=_read_back(rec_design, "designs/recommended.yaml"))
    elif len(least):
        n = int(least["number"].iloc[0])
        rec = {"set": "least_infeasible", "trial": n, "design_file": design_file_name("least_infeasible", n),
               "reason": "nothing is feasible: the trial with the smallest total constraint violation",
               "feasible": False}
    v = None
    if answer is not None:
        pareto = {n: d for (set_name, n), d in sorted(designs.items()) if set_name != "least_infeasible"}
        phases.begin("verdict", detail=", ".join(x for x, on in (
            ("held-out wearers", bool(problem.holdout)), ("fit draws", problem.fit_draws is not None),
            ("margins", True), ("tolerances", True)) if on))
        v = verdict(problem, answer, pareto)
        v["answer"] = answer
        v["built"] = built_design(problem, answer, chart, v, cand_X[answer.candidate], cand_SI[answer.candidate],
                                  *((polished_ev.get(answer.trial), 0) if answer.polished else (ev, row_of[answer.trial])))
    diagnosis = None
    if not any_feasible and len(least):
        phases.begin("margin diagnosis")
        i = row_of[int(least["number"].iloc[0])]
        diagnosis = margin_diagnosis(problem, X[i], None if SI is None else SI[i])

    # pressures, air and valves of the recommended design
    pneu = None
    if study.assistance is not None and problem.asked and answer is not None:
        phases.begin("pneumatics")
        pneu = recommended_pneumatics(study, problem, answer.design)

    fig = None
    if figures and rec is not None:
        from ..evaluation import evaluate_design

        phases.begin("figures' design", detail=f"at most {FIGURE_SUBJECTS} wearers per gait")
        shown = answer.design if answer is not None else designs[("least_infeasible", rec["trial"])]
        fig = (shown, evaluate_design(shown, figure_gaitsets(problem)))

    phases.begin("hypervolume and convergence")
    hv = {}
    for name, s in sets.items():
        ref = P.reference_point(s.objectives)
        hv[name] = {
            "objectives": list(s.objectives),
            "reference_point": ref.tolist(),
            "reference_point_by_objective": dict(zip(s.objectives, ref.tolist())),
            "hypervolume": P.hypervolume(s.F, ref),
            "n_points": len(s),
            "n_points_better_than_reference": int((s.F < ref[None, :]).all(axis=1).sum()) if len(s) else 0,
            "units": " × ".join(P.OBJECTIVE_UNITS[o] for o in s.objectives),
            "form": "stored (minimised): torque_margin as −margin",
        }
    counts = trial_counts(optuna_study)
    counts["feasible"] = int(table["feasible"].sum()) if len(table) else 0
    conv = run_convergence(study, problem, table, sets["both"]) if "both" in sets else None
    phases.end()
    return RunAnalysis(study=study, problem=problem, optuna_study_name=optuna_study.study_name, table=table,
                       sets=sets, least=least, exported=exported, X=X, SI=SI, ev=ev, row_of=row_of, limits=limits,
                       designs=designs, check=check, polished=polished, polished_designs=polished_designs,
                       chart=chart, answer=answer, recommended=rec, verdict=v, diagnosis=diagnosis, pneumatics=pneu,
                       figure_design=fig, hypervolume=hv, counts=counts, workers=worker_registry(optuna_study), warnings=warn,
                       convergence=conv)

