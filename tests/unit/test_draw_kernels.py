"""The fit draws' compiled passes give the numbers of their plain forms, bit for bit:

* :func:`exodesign.robustness.draw_path_lengths` — :func:`exodesign.kinematics.peaks` (numba and
  numpy engines) of the :func:`~exodesign.robustness.displace`-d designs, on the default study's
  wearers and on a design with longer via-point chains;
* ``sizing._keep_draws`` (numba, design by design) — ``sizing._keep_draws_numpy``, on the default
  study's draws and on random scenario lines shaped so that the greedy rule leaves many draws out,
  its lists run past ``top`` and wearers tie exactly (where the numpy form decides);
* the kept draws' extremes and :func:`exodesign.robustness.fit_shares` — their numpy forms;
* ``sizing._pairwise_sum`` — numpy's ``add.reduce`` of a row.
"""
from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from exodesign import sizing
from exodesign.geometry import Attachment
from exodesign.kinematics import DesignBatch, concat_prepared, peaks, prepare_gait
from exodesign.presets import paper_design
from exodesign.robustness import displace, draw_fit_errors, draw_path_lengths, fit_shares, point_map

pytestmark = pytest.mark.fast

REPO = Path(__file__).resolve().parents[2]


def _same(a, b) -> bool:
    """Equal bit for bit (signed zeros and NaNs included)."""
    a, b = np.ascontiguousarray(a), np.ascontiguousarray(b)
    return a.shape == b.shape and a.dtype == b.dtype and a.tobytes() == b.tobytes()


@pytest.fixture(scope="module")
def default_study():
    """The default study's problem, 30 designs drawn in its bounds, their draws' path lengths."""
    from exodesign.optimize.setup import build_problem
    from exodesign.study import load_study

    study, folder = load_study(REPO / "studies" / "default.yaml")
    problem = build_problem(study, folder)
    lo, hi = problem.space.bounds.T
    X = np.random.default_rng(11).uniform(lo, hi, (30, len(lo)))
    batch = problem.space.to_batch(X)
    prepared = [gd.prepared for gd in problem.gaits.values()]
    drawn = draw_path_lengths(batch, problem.fit_draws, problem.points, prepared)
    return problem, X, batch, prepared, drawn


@pytest.mark.parametrize("engine", ["numba", "numpy"])
def test_draw_path_lengths_are_the_peaks_of_the_displaced_designs(default_study, engine):
    problem, X, batch, prepared, drawn = default_study
    B, D = len(X), problem.fit_draws.n_draws
    pk = peaks(displace(batch, problem.fit_draws, problem.points), concat_prepared(prepared), engine=engine)
    for got, name in zip(drawn, ("path_length_max", "path_length_min", "path_length_standing")):
        want = getattr(pk, name).reshape(B, D, -1, 6)
        assert _same(got, want), name


def test_draw_path_lengths_with_longer_chains():
    """Via points on both segments of a muscle, chains of unequal length (padded) and attachments
    of fixed size: every (draw, wearer, muscle) as the peak kernel has it."""
    base = paper_design()
    ms = list(base.muscles)
    q, g = ms[3], ms[4]          # quadriceps: a second thigh via point; gastrocnemius: a foot via point
    ms[3] = replace(q, via=q.via + (Attachment("thigh", 0.36, 0.06, along_scaling="fixed"),))
    ms[4] = replace(g, via=(Attachment("shank", 0.2, -0.06), Attachment("foot", -0.04, -0.02)))
    design = replace(base, muscles=tuple(ms))
    batch = DesignBatch.from_designs([design, base, design])
    assert batch.prox_scaled.shape[2] >= 3 and batch.dist_scaled.shape[2] >= 2
    pm = point_map(design)
    draws = draw_fit_errors(pm, 16, attachment_m=0.01, pelvic_tilt_rad=np.radians(3), segment_scale_sd=0.03, seed=5)
    from exodesign.gait import load_population

    walkers = load_population("default").gait("walking")
    prep = prepare_gait(walkers.select(subject_ids=walkers.subject_ids[:7]))
    got = draw_path_lengths(batch, draws, pm, [prep])
    pk = peaks(displace(batch, draws, pm), prep)
    for a, name in zip(got, ("path_length_max", "path_length_min", "path_length_standing")):
        assert _same(a, getattr(pk, name).reshape(3, 16, 7, 6)), name


# ---- the draws left out -----------------------------------------------------------------------------
def _lines(seed: int, B: int = 6, D: int = 24, S: int = 9, tie: bool = False):
    """Scenario lines A', C' [B, D, S, 6] m: a common level, a spread per wearer and heavy upper tails
    (a few draws stand far out, so that leaving them out pays); with ``tie`` wearer 1 repeats
    wearer 0 exactly in every design."""
    rng = np.random.default_rng(seed)
    level = rng.uniform(0.01, 0.05, (B, 1, 1, 6))
    A = level + 0.004 * rng.standard_exponential((B, D, S, 6)) * rng.uniform(0.3, 1.5, (B, 1, S, 1))
    C = level + 0.004 * rng.standard_exponential((B, D, S, 6)) * rng.uniform(0.3, 1.5, (B, 1, S, 1))
    if tie:
        A[:, :, 1], C[:, :, 1] = A[:, :, 0], C[:, :, 0]
    kd = np.full((B, 6), 0.25)
    sd = rng.choice([0.03, 0.04, 0.05], (B, 6))
    return A, C, kd, sd


@pytest.mark.parametrize("n_drop,top", [(1, 64), (3, 64), (3, 6), (7, 20), (2, 2)])
def test_keep_draws_compiled_equals_numpy(n_drop, top, monkeypatch):
    A, C, kd, sd = _lines(n_drop * 100 + top)
    calls = []
    reference = sizing._keep_draws_numpy
    monkeypatch.setattr(sizing, "_keep_draws_numpy", lambda *a, **k: calls.append(1) or reference(*a, **k))
    got = sizing._keep_draws(sizing._Spans(A, C), kd, sd, n_drop, top)
    assert not calls                         # no ties: every design through the compiled rule
    want = reference(A, C, kd, sd, n_drop, top)
    assert _same(got, want)
    assert (~want).sum() >= 2 * A.shape[0]   # the rule left draws out
    assert ((~want).sum(axis=1) <= n_drop).all()


def test_keep_draws_ties_go_through_numpy(monkeypatch):
    """Exactly equal values in a term's list: the design goes to the numpy form (whose order of
    equal values is its selection algorithm's), so the result is numpy's."""
    A, C, kd, sd = _lines(3, tie=True)
    calls = []
    reference = sizing._keep_draws_numpy
    monkeypatch.setattr(sizing, "_keep_draws_numpy", lambda *a, **k: calls.append(a[0].shape[0]) or reference(*a, **k))
    got = sizing._keep_draws(sizing._Spans(A, C), kd, sd, 3)
    assert calls and all(n == 1 for n in calls)
    assert _same(got, reference(A, C, kd, sd, 3))


def test_keep_draws_on_the_default_study(default_study):
    """The default study's draws (tendons refit: A', C' formed inside the kernel from the draws' L
    max, L standing, L min): the numba rule, the numpy rule on the formed arrays, the same draws."""
    problem, X, batch, prepared, (Lmax, Lmin, L0) = default_study
    par = problem.size_parameters(problem.space.sizes_of(None, len(X)))
    kd, sd = par["max_contraction"], par["max_stretch"]
    n_drop = sizing.draws_left_out(problem.study.robustness.share, problem.fit_draws.n_draws)
    spans = sizing._Spans(Lmax, L0, Lmin)
    got = sizing._keep_draws(spans, kd, sd, n_drop)
    want = sizing._keep_draws_numpy(Lmax - L0, L0 - Lmin, kd, sd, n_drop)
    assert _same(got, want)
    assert (~want).any()
    a, c, q = sizing._kept_extremes(spans, L0, want)
    masked = lambda v, fill: np.where(want[..., None], v, fill)  # noqa: E731
    assert _same(a, masked(Lmax - L0, -np.inf).max(axis=(1, 2)))
    assert _same(c, masked(L0 - Lmin, -np.inf).max(axis=(1, 2)))
    assert _same(q, masked(L0, np.inf).min(axis=(1, 2)))


def test_kept_extremes_of_given_lines_and_none_kept():
    A, C, _, _ = _lines(9)
    kept = np.random.default_rng(2).random(A.shape[:3]) < 0.7
    kept[0, :, :] = False                         # a design that keeps no draw: −inf
    a, c, q = sizing._kept_extremes(sizing._Spans(A, C), None, kept)
    assert q is None
    assert _same(a, np.where(kept[..., None], A, -np.inf).max(axis=(1, 2)))
    assert _same(c, np.where(kept[..., None], C, -np.inf).max(axis=(1, 2)))
    assert np.all(a[0] == -np.inf)


# ---- fit shares -------------------------------------------------------------------------------------
@pytest.mark.parametrize("mode", ["refit", "keep"])
def test_fit_shares_compiled_equals_numpy(default_study, mode):
    """Rest lengths around the sized ones, limits with a muscle left unchecked (NaN), both tendon modes."""
    problem, X, batch, prepared, drawn = default_study
    ev = problem.evaluate(X)
    rng = np.random.default_rng(4)
    rest = ev.rest_length * rng.uniform(0.97, 1.03, ev.rest_length.shape)
    kmax = np.full((len(X), 6), 0.25)
    smax = np.full((len(X), 6), 0.04)
    kmax[::3, 2] = np.nan
    smax[1::4, 5] = np.nan
    tendon = np.concatenate([ev.tendon_length[g] for g in problem.gaits], axis=1)
    kw = dict(rest_length=rest, max_contraction=kmax, max_stretch=smax, tendon_mode=mode, lengths=drawn,
              tendon_length=tendon, standing_length_change=ev.standing_length_change)
    got = fit_shares(batch, problem.fit_draws, problem.points, prepared, engine="numba", **kw)
    want = fit_shares(batch, problem.fit_draws, problem.points, prepared, engine="numpy", **kw)
    for f in ("within", "share", "worst_contraction", "worst_stretch", "excess"):
        assert _same(getattr(got, f), getattr(want, f)), f
    assert 0.0 < want.within.mean() < 1.0


# ---- sums as numpy adds them ------------------------------------------------------------------------
def test_pairwise_sum_adds_as_numpy():
    rng = np.random.default_rng(0)
    for n in list(range(1, 40)) + [63, 64, 65, 100, 127, 128]:
        for _ in range(30):
            a = rng.standard_normal(n) * 10.0 ** rng.integers(-12, 3, n)
            assert sizing._pairwise_sum(a, n) == np.add.reduce(a), n
