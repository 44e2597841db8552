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

from dataclasses import dataclass

import numpy as np

from ..kinematics import as_batch, peaks, prepare_gait
from ..robustness import fit_shares
from ..sizing import within_limits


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
    prepared = [prepare_gait(gs) for gs in gaitsets.values() if gs is not None and gs.n_subjects]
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
    out = {}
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

    design: object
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


def margins_table(problem, design, gaitsets: dict):
    """Smallest margin over all wearers per muscle and limit of one design, against the study's
    limits (:func:`exodesign.evaluation.margin_table` over every gait; pandas DataFrame, one row
    per muscle)."""
    from ..evaluation import evaluate_design

    kmax, smax = design_limits(problem, [design])
    m = evaluate_design(design, gaitsets).margins({"max_contraction": kmax[0], "max_stretch": smax[0]})
    over = "all" if (m["gait"] == "all").any() else m["gait"].iloc[0]
    return m[m["gait"] == over].drop(columns="gait").reset_index(drop=True)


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
    :func:`exodesign.tolerance.fit_tolerances`).
    """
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

    search = count(wearer_fit(problem, [design], searched_in))
    search["outside_range"] = sum(gs.n_subjects for gs in searched.values()) - search["of"]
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
        fs = design_fit_shares(problem, design, searched_in)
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
    everyone = {g: v for g, v in searched_in.items() if v is not None}
    from ..gait.population import GaitSet

    for g, gs in held_in.items():
        if gs is not None:
            everyone[g] = GaitSet.concat(everyone[g], gs) if g in everyone else gs
    margins = margins_table(problem, design, everyone)
    kmax, smax = design_limits(problem, [design])
    tol = fit_tolerances(design, everyone, max_contraction=kmax[0], max_stretch=smax[0],
                         tendon=problem.fit_tendon_mode)
    return {"search": search, "holdout": holdout, "fit_draws": draws, "margins": margins, "tolerances": tol}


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
