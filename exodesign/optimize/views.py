"""What the results page (``report.html``) shows of a run's designs, computed (no files, no plotting).

* :func:`stick_pose` — the points of leg, exoskeleton attachments and muscle paths of one design
  in one pose (the stick figures of ``report/figures.py`` and of the page draw these);
* :func:`design_views` — per design: stick-figure frames over the walking and running mean cycle
  at the population's mean height, the mean (and 10–90 % band) length-change and velocity curves
  with the McKibben limits, the per-wearer fit and the per-muscle margins;
* :func:`run_views` — both for a run: the ``both`` Pareto set plus the recommended design.

SI units throughout (m, m/s, rad, length changes as fractions of rest length); the page converts
to display units at its edge. Shapes: B designs, S wearers, T samples, F frames, 6 muscles.
"""
from __future__ import annotations

import numpy as np

from ..anthropometry import segment_lengths
from ..evaluation import evaluate_design
from ..geometry import MUSCLE_NAMES
from ..kinematics import as_batch, design_tendon_lengths, evaluate, peaks
from ..reference import pose
from . import pareto as P
from .results import design_limits, figure_gaitsets, gaits_in_range, margins_table, wearer_fit, wearer_sizes

#: Frames of the stick-figure animation per cycle (every 2 % of the cycle).
N_FRAMES = 50
#: Percentiles of the band drawn around the mean curves.
BAND_PERCENTILES = (10.0, 90.0)
#: Designs evaluated at once for the curves (bounds the memory of [B, S, T, 6] arrays).
CHUNK = 8
#: Most Pareto designs whose views a run's page embeds (a larger set: :func:`pareto.spread_subset`,
#: its knee and the recommended design's trial first); every design keeps its file in ``designs/``.
MAX_VIEWS = 40


# ---- the stick figure's geometry ------------------------------------------------------------------
def split_path(xy, tendon_length):
    """Split a polyline [N, 2] into the muscle part (from the origin) and the tendon (the last
    ``tendon_length`` metres, toward the insertion)."""
    xy = np.asarray(xy, dtype=np.float64)
    seg = np.diff(xy, axis=0)
    cum = np.concatenate([[0.0], np.cumsum(np.hypot(seg[:, 0], seg[:, 1]))])
    cut = max(cum[-1] - max(tendon_length, 0.0), 0.0)
    k = min(int(np.searchsorted(cum, cut, side="right")) - 1, len(seg) - 1)
    frac = (cut - cum[k]) / (cum[k + 1] - cum[k]) if cum[k + 1] > cum[k] else 0.0
    point = xy[k] + frac * seg[k]
    return np.vstack([xy[: k + 1], point]), np.vstack([point, xy[k + 1:]])


def stick_pose(design, height: float, q, tendons) -> dict:
    """Leg, attachments and muscle paths of ``design`` for a wearer of ``height`` [m] in pose ``q``
    (hip flexion, knee flexion, ankle dorsiflexion) [rad], tendons ``tendons`` [6] m.

    Returns a dict of points [2] m (x anterior, z superior, hip centre 0): ``hip``, ``knee``,
    ``ankle``, ``heel``, ``toe``, ``pelvis`` (the two pelvic origins), and per muscle [6] the path
    points ``points`` [n, 2] (origin, via points, insertion), the ``muscle`` part and the
    ``tendon`` part (the last l* metres of the path, toward the insertion).
    """
    q = np.asarray(q, dtype=np.float64)
    seg = segment_lengths(height)
    p = pose(design, height, q)
    A, K, N = (p["joints"][n][0] for n in ("hip", "knee", "ankle"))
    phi_f = q[0] - q[1] + q[2]
    rot = np.array([[np.cos(phi_f), -np.sin(phi_f)], [np.sin(phi_f), np.cos(phi_f)]])
    heel = N + rot @ np.array([-0.25 * float(seg.foot_length), -float(seg.ankle_height)])
    toe = N + rot @ np.array([0.75 * float(seg.foot_length), -float(seg.ankle_height)])
    pelvis = [pt[0] for m in p["muscles"][:2] for pt in m[:1]]
    points, muscle, tendon = [], [], []
    for m, pts in enumerate(p["muscles"]):
        xy = np.array([pt[0] for pt in pts])
        mu, te = split_path(xy, float(tendons[m]))
        points.append(xy)
        muscle.append(mu)
        tendon.append(te)
    return {"hip": A, "knee": K, "ankle": N, "heel": heel, "toe": toe, "pelvis": pelvis,
            "points": points, "muscle": muscle, "tendon": tendon}


# ---- the views of designs -------------------------------------------------------------------------
def mean_cycle(gaitset, n_frames: int = N_FRAMES):
    """(frame phases [F] fractions 0..1 (the cycle's end left out: it is its start), mean joint
    angles [F, 3] rad, mean rates [F, 3] rad/s) of a GaitSet, interpolated from its samples."""
    phase = np.asarray(gaitset.phase, dtype=np.float64)
    ang = np.asarray(gaitset.angles).mean(axis=0)
    rate = np.asarray(gaitset.rates).mean(axis=0)
    fp = np.linspace(float(phase[0]), float(phase[-1]), n_frames, endpoint=False)
    q = np.stack([np.interp(fp, phase, ang[:, j]) for j in range(3)], axis=1)
    qd = np.stack([np.interp(fp, phase, rate[:, j]) for j in range(3)], axis=1)
    return fp, q, qd


def _band(arr) -> dict:
    """Mean and 10–90 % band over the wearers (axis 0) of [S, T, 6]."""
    low, high = np.percentile(arr, BAND_PERCENTILES, axis=0)
    return {"mean": arr.mean(axis=0), "low": low, "high": high}


def _curves(designs, gaitset) -> list[dict]:
    """Per design: :func:`_band` of length change ε [T, 6] (fraction) and velocity [T, 6] m/s."""
    out = []
    for s in range(0, len(designs), CHUNK):
        kin = evaluate(designs[s:s + CHUNK], gaitset)
        eps = kin.length_change
        for b in range(eps.shape[0]):
            out.append({"length_change": _band(eps[b]), "velocity": _band(kin.velocity[b])})
    return out


def _worst_curves(result) -> dict:
    """{gait: ``contraction`` / ``stretch`` [T, 6] — per muscle the length change ε of the wearer who
    contracts (stretches) it most over the cycle, and ``contraction_subject`` / ``stretch_subject``
    [6] who} of one design's ``evaluate_design`` result (over the wearers its margins are over)."""
    out = {}
    for g, r in result.gaits.items():
        gs = r.gait
        eps = r.kinematics.length_change[0]                    # [S, T, 6]
        kc, ks = eps.min(axis=1).argmin(axis=0), eps.max(axis=1).argmax(axis=0)
        m = np.arange(eps.shape[2])
        ids = list(gs.subject_ids)
        out[g] = {"contraction": eps[kc, :, m].T, "stretch": eps[ks, :, m].T,
                  "contraction_subject": [ids[i] for i in kc], "stretch_subject": [ids[i] for i in ks]}
    return out


def _wearers(searched: dict, held: dict) -> dict:
    """Per gait: the searched wearers, then the held-out ones (``subject_id``, ``height_m``, ``held_out``)."""
    out = {}
    for g, gs in searched.items():
        ids, h, ho = list(gs.subject_ids), list(np.asarray(gs.height_m, float)), [False] * gs.n_subjects
        if g in held:
            ids += list(held[g].subject_ids)
            h += list(np.asarray(held[g].height_m, float))
            ho += [True] * held[g].n_subjects
        out[g] = {"subject_id": ids, "height_m": np.array(h), "held_out": np.array(ho, dtype=bool)}
    return out


def _fit(problem, designs, searched: dict, held: dict, kmax, smax) -> dict:
    """Per gait [B, S] (searched then held-out wearers): ``fits`` (:func:`results.wearer_fit`), the
    smallest margin over muscles and limits ``worst_margin`` (fraction; < 0 over a limit) and where
    it is ``worst`` ("<muscle> contraction|stretch")."""
    out = {}
    batch = as_batch(designs)
    for g, gs in searched.items():
        sets = [gs] + ([held[g]] if g in held else [])
        fits, worst, where = [], [], []
        for part in sets:
            fits.append(wearer_fit(problem, designs, {g: part})[g])
            pk = peaks(batch, part)
            mk = kmax[:, None, :] - pk.max_contraction                  # [B, S, 6]
            ms = smax[:, None, :] - pk.max_stretch
            both = np.concatenate([mk, ms], axis=2)                      # [B, S, 12]
            j = both.argmin(axis=2)
            worst.append(np.take_along_axis(both, j[..., None], axis=2)[..., 0])
            where.append(np.array([[f"{MUSCLE_NAMES[k % 6]} {'contraction' if k < 6 else 'stretch'}" for k in row]
                                   for row in j], dtype=object).reshape(j.shape))
        out[g] = {"fits": np.concatenate(fits, axis=1), "worst_margin": np.concatenate(worst, axis=1),
                  "worst": np.concatenate(where, axis=1)}
    return out


def design_views(problem, designs: dict, *, height_ranges: dict | None = None, size_ranges=None,
                 n_frames: int = N_FRAMES) -> dict:
    """What the results page shows of each design (SI units, no files).

    Parameters
    ----------
    problem : Problem (searched wearers in ``problem.gaits``, held-out ones in ``problem.holdout``)
    designs : dict key (trial number, or a name such as ``"recommended"``) → Design
    height_ranges : dict key → (low, high) m of the wearers a design is meant for (its size); the
        others count as outside its range in its fit and are left out of its margins. Default: everyone.
    size_ranges : list of (low, high) m — the size chart's sizes: a wearer outside a design's range
        belongs to another size when one of these holds the wearer's height, else to no size
    n_frames : frames of the stick figure per cycle

    Returns
    -------
    dict with ``height_m`` (the searched population's mean height, the stick figures' wearer),
    ``gaits``, ``muscles``, ``phase`` {gait: [T] fractions}, ``frame_phase`` {gait: [F]},
    ``angles`` {gait: [F, 3] rad, the mean cycle}, ``wearers`` {gait: subject_id [S], height_m [S],
    held_out [S]} and ``designs`` {key: view}. Each view: ``name``, ``sizes`` [6],
    ``rest_length_m`` [6], ``tendon``, ``height_range_m``, ``limits`` (``max_contraction``,
    ``max_stretch``: the McKibben limits [6]; ``sizing_contraction``, ``sizing_stretch``: less the
    study's margins), ``stick`` {gait: per frame the points of :func:`stick_pose` and
    ``length_change`` [F, 6] of each muscle}, ``curves`` {gait: ``length_change`` / ``velocity``
    {``mean``, ``low``, ``high``: [T, 6]}, ``n_subjects``, ``worst`` (:func:`_worst_curves` over the
    wearers of its margins, or None)}, ``fit`` {gait: ``fits`` [S] (None:
    outside its height range), ``outside`` [S] ("other size", "no size" or None inside it),
    ``worst_margin`` [S], ``worst`` [S]}, ``fit_counts`` (``searched``, ``held_out``: [fits, of];
    ``outside_range`` = ``other_sizes`` + ``no_size``) and ``margins``
    (records of :func:`results.margins_table` over its wearers, searched and held out).
    """
    from ..gait.population import GaitSet

    keys = list(designs)
    ds = [designs[k] for k in keys]
    ranges = height_ranges or {}
    searched = {g: gd.gaitset for g, gd in problem.gaits.items()}
    held = {g: gs for g, gs in problem.holdout.items() if g in searched}
    shown = figure_gaitsets(problem)
    height = float(np.concatenate([np.asarray(gs.height_m, float) for gs in searched.values()]).mean())
    out: dict = {"height_m": height, "gaits": list(searched), "muscles": list(MUSCLE_NAMES),
                 "phase": {g: np.asarray(gs.phase, float) for g, gs in searched.items()},
                 "frame_phase": {}, "angles": {}, "wearers": _wearers(searched, held), "designs": {}}
    if not ds:
        return out
    kmax, smax = design_limits(problem, ds)
    kmar, smar = problem.sizing_limits({"max_contraction": kmax, "max_stretch": smax})
    cycles = {g: mean_cycle(gs, n_frames) for g, gs in searched.items()}
    for g, (fp, q, _) in cycles.items():
        out["frame_phase"][g], out["angles"][g] = fp, q
    frame_eps = {g: evaluate(ds, q[None], rates=qd[None], heights=[height]).length_change[:, 0]   # [B, F, 6]
                 for g, (_, q, qd) in cycles.items()}
    curves = {g: _curves(ds, gs) for g, gs in shown.items()}
    fit = _fit(problem, ds, searched, held, kmax, smax)
    everyone = {g: GaitSet.concat(gs, held.get(g)) for g, gs in searched.items()}
    for b, (key, d) in enumerate(zip(keys, ds)):
        tendons = design_tendon_lengths(d, height)
        stick = {}
        for g, (fp, q, _) in cycles.items():
            frames = [stick_pose(d, height, q[f], tendons) for f in range(len(fp))]
            st: dict = {name: [fr[name] for fr in frames] for name in frames[0]}
            st["length_change"] = frame_eps[g][b]
            st["tendon_length_m"] = np.asarray(tendons, dtype=np.float64)
            stick[g] = st
        rng = ranges.get(key)
        fit_b: dict = {}
        counts: dict = {"searched": [0, 0], "held_out": [0, 0], "outside_range": 0, "other_sizes": 0, "no_size": 0}
        for g, f in fit.items():
            h = out["wearers"][g]["height_m"]
            inside = np.ones(len(h), bool) if rng is None else (h >= rng[0] - 1e-9) & (h <= rng[1] + 1e-9)
            fits = [bool(v) if i else None for v, i in zip(f["fits"][b], inside)]
            sized = wearer_sizes(size_ranges or [], h) > 0
            where = [None if i else ("other size" if k else "no size") for i, k in zip(inside, sized)]
            fit_b[g] = {"fits": fits, "outside": where, "worst_margin": f["worst_margin"][b], "worst": list(f["worst"][b])}
            for v, ho, w in zip(fits, out["wearers"][g]["held_out"], where):
                if v is None:
                    counts["outside_range"] += 1
                    counts["other_sizes" if w == "other size" else "no_size"] += 1
                else:
                    c = counts["held_out" if ho else "searched"]
                    c[0], c[1] = c[0] + int(v), c[1] + 1
        wearers = everyone if rng is None else {g: gs for g, gs in gaits_in_range(everyone, rng).items()
                                                if gs is not None}
        evaluated = evaluate_design(d, wearers) if wearers else None      # margins and worst curves
        margins = margins_table(problem, d, wearers, evaluated).to_dict("records") if wearers else []
        worst = _worst_curves(evaluated) if wearers else {}
        out["designs"][key] = {
            "name": d.name, "sizes": [m.size for m in d.muscles], "rest_length_m": np.array(d.rest_lengths),
            "tendon": d.tendon, "height_range_m": None if rng is None else [float(rng[0]), float(rng[1])],
            "limits": {"max_contraction": kmax[b], "max_stretch": smax[b], "sizing_contraction": kmar[b],
                       "sizing_stretch": smar[b]},
            "stick": stick,
            "curves": {g: {**curves[g][b], "n_subjects": shown[g].n_subjects, "worst": worst.get(g)} for g in shown},
            "fit": fit_b, "fit_counts": counts, "margins": margins,
        }
    return out


# ---- convergence ----------------------------------------------------------------------------------
def run_views(analysis, max_views: int = MAX_VIEWS) -> dict:
    """The views of a run (:class:`results.RunAnalysis`): :func:`design_views` of the ``both`` Pareto
    set (keys: trial numbers; at most ``max_views`` of them, spread over the front by
    :func:`pareto.spread_subset` with its knee and the recommended design's trial first) and of the
    recommended design (key ``"recommended"``, its size's height range), or of the least-infeasible
    trials when nothing is feasible; plus ``set`` (which designs), ``n_set`` (how many it has),
    ``recommended_trial`` and ``hypervolume_history`` {set name: :func:`pareto.hypervolume_history`
    over the set's objectives}."""
    a = analysis
    both = a.sets["both"]
    set_name = "both" if len(both) else "least_infeasible"
    rows = both.trials if len(both) else a.least
    n_set = len(rows)
    if len(both) and len(rows) > max_views:
        numbers = rows["number"].to_numpy(dtype=int)
        first = [int(np.flatnonzero(numbers == t)[0]) for t in (both.knee_trial,
                 None if a.recommended is None else int(a.recommended["trial"])) if t is not None and t in numbers]
        rows = rows.iloc[P.spread_subset(both.F, max_views, first)]
    designs: dict = {int(n): a.designs[(set_name, int(n))] for n in rows["number"]}
    ranges = {}
    if a.answer is not None:
        designs["recommended"] = a.answer.design
        if a.answer.height_range_m is not None:
            ranges["recommended"] = a.answer.height_range_m
    v = design_views(a.problem, designs, height_ranges=ranges,
                     size_ranges=None if a.chart is None else [z.height_range_m for z in a.chart.sizes])
    v["set"] = set_name
    v["n_set"] = n_set
    v["recommended_trial"] = None if a.recommended is None else int(a.recommended["trial"])
    v["hypervolume_history"] = {name: P.hypervolume_history(a.table, s.objectives) for name, s in a.sets.items()}
    return v
