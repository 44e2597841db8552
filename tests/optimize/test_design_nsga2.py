"""DesignNSGAII (``optimizer.operators: exodesign``): its SBX and polynomial mutation, determinism,
the base design first, the repair by muscle, scaled violations — and, on the default study's real
problem, the muscle blocks and the separability of the per-muscle constraints the repair relies on."""
from __future__ import annotations

import math
from collections import Counter
from pathlib import Path

import numpy as np
import optuna
import pytest
from optuna.distributions import CategoricalDistribution, FloatDistribution
from optuna.trial import TrialState

from exodesign.geometry import MUSCLE_NAMES
from exodesign.optimize import nsga2
from exodesign.optimize.loop import Space, search_space
from exodesign.optimize.nsga2 import DesignNSGAII, polynomial_mutation, sbx
from exodesign.optimize.runner import run_study
from exodesign.optimize.samplers import (CONSTRAINTS_PREFIX, GENERATION_KEY, NativeNSGAII, _rank_population,
                                         _Rec)

from ._synthetic import SyntheticProblem, synthetic_study

pytestmark = pytest.mark.fast

STUDY_FILE = Path(__file__).parents[2] / "studies" / "default.yaml"


# ---- helpers -----------------------------------------------------------------------------------
def _space(variables, sizes=(), constraints=(), n_obj=2, blocks=(), base=None, scales=None) -> Space:
    """A hand-made Space: variables (name, low, high), sizes (name, choices)."""
    variables = [(n, float(lo), float(hi), None) for n, lo, hi in variables]
    sizes = [(n, tuple(c)) for n, c in sizes]
    dists = {n: FloatDistribution(lo, hi) for n, lo, hi, _ in variables}
    dists.update({n: CategoricalDistribution(c) for n, c in sizes})
    return Space(variables, sizes, dists, list(constraints), n_obj, operators="exodesign", scales=scales,
                 blocks=tuple(blocks), base=base)


def _trial(space: Space, params: dict, values, constraints: dict, gen: int = 0):
    """A finished trial as the runner stores it (NativeNSGAII.tell): the sampler generation and
    one ``constraints:<name>`` system attr per constraint."""
    sys_attrs = {GENERATION_KEY: gen, **{f"{CONSTRAINTS_PREFIX}{c}": float(g) for c, g in constraints.items()}}
    return optuna.trial.create_trial(state=TrialState.COMPLETE, values=list(values), params=dict(params),
                                     distributions={n: space.dists[n] for n in params}, system_attrs=sys_attrs)


def _rows(trials):
    return [(t.state, tuple(t.params.items()), tuple(t.values or ()), tuple(t.constraints.items()),
             t.system_attrs.get(GENERATION_KEY)) for t in trials]


def _random_box(rng, n):
    low = rng.uniform(-2.0, 1.0, n)
    return low, low + rng.uniform(1e-3, 3.0, n)


# ---- SBX ---------------------------------------------------------------------------------------
@pytest.mark.parametrize("eta", [1.0, nsga2.ETA_CROSSOVER, 100.0])
def test_sbx_children_stay_in_the_box(eta):
    """Every SBX child lies in [low, high], also for parents on the bounds (the bounded form's point)."""
    rng = np.random.RandomState(0)
    n = 40_000
    low, high = _random_box(rng, n)
    x0, x1 = rng.uniform(low, high), rng.uniform(low, high)
    k = n // 8                                            # parents on the bounds, alone and together
    x0[:k], x1[k:2 * k] = low[:k], high[k:2 * k]
    x0[2 * k:3 * k], x1[2 * k:3 * k] = low[2 * k:3 * k], high[2 * k:3 * k]
    x0[3 * k:4 * k], x1[3 * k:4 * k] = high[3 * k:4 * k], high[3 * k:4 * k]
    for prob_var in (0.5, 1.0):
        c = sbx(rng, x0, x1, low, high, eta=eta, prob_var=prob_var)
        assert c.shape == x0.shape and np.all(np.isfinite(c))
        assert np.all((low <= c) & (c <= high))


def test_sbx_identical_parents_give_the_parent():
    """Where both parents agree there is nothing to cross: the child is that parent, exactly."""
    rng = np.random.RandomState(1)
    low, high = _random_box(rng, 5_000)
    x = rng.uniform(low, high)
    x[:100] = low[:100]
    x[100:200] = high[100:200]
    assert np.array_equal(sbx(rng, x, x.copy(), low, high, prob_var=1.0), x)


def test_sbx_without_crossing_gives_the_first_parent():
    """``prob_var=0`` crosses no coordinate: the child is the first parent, exactly."""
    rng = np.random.RandomState(2)
    low, high = _random_box(rng, 5_000)
    x0, x1 = rng.uniform(low, high), rng.uniform(low, high)
    assert np.array_equal(sbx(rng, x0, x1, low, high, prob_var=0.0), x0)


@pytest.mark.parametrize("x0, x1, low, high", [(0.3, 0.4, 0.0, 1.0), (-0.2, 0.5, -5.0, 5.0), (2.0, 1.0, -10.0, 10.0)])
def test_sbx_is_symmetric_about_the_parents_midpoint(x0, x1, low, high):
    """Far from the bounds (≥ 3 parent spans away, so the bounded spread factors are 1 − O(7⁻¹⁶)
    and clipping never happens) SBX spreads its two offspring symmetrically about the midpoint and
    picks one at random: the mean child of many crossings is (x0 + x1)/2. Tolerance: 5 standard
    errors of the mean (sample std / √N, N = 200 000), a false alarm rate below 1e-6."""
    rng = np.random.RandomState(3)
    n = 200_000
    c = sbx(rng, np.full(n, x0), np.full(n, x1), np.full(n, low), np.full(n, high), prob_var=1.0)
    se = c.std(ddof=1) / math.sqrt(n)
    assert se > 0
    assert abs(c.mean() - 0.5 * (x0 + x1)) < 5.0 * se


# ---- polynomial mutation -------------------------------------------------------------------------
@pytest.mark.parametrize("eta", [1.0, nsga2.ETA_MUTATION, 100.0])
def test_polynomial_mutation_stays_in_the_box(eta):
    """Every mutant lies in [low, high], also from points on the bounds."""
    rng = np.random.RandomState(4)
    n = 40_000
    low, high = _random_box(rng, n)
    x = rng.uniform(low, high)
    x[: n // 4], x[n // 4: n // 2] = low[: n // 4], high[n // 4: n // 2]
    y = polynomial_mutation(rng, x, low, high, prob=1.0, eta=eta)
    assert np.all(np.isfinite(y)) and np.all((low <= y) & (y <= high))


def test_polynomial_mutation_prob_zero_returns_x():
    """``prob=0`` mutates nothing: x comes back exactly."""
    rng = np.random.RandomState(5)
    low, high = _random_box(rng, 5_000)
    x = rng.uniform(low, high)
    assert np.array_equal(polynomial_mutation(rng, x, low, high, prob=0.0), x)


def test_polynomial_mutation_prob_one_changes_every_coordinate():
    """``prob=1`` mutates every coordinate of an interior point (on a bound a step outwards is a
    zero step of the bounded form, so the points keep 1 % of the width from both bounds)."""
    rng = np.random.RandomState(6)
    n = 50_000
    low, high = _random_box(rng, n)
    w = high - low
    x = rng.uniform(low + 0.01 * w, high - 0.01 * w)
    y = polynomial_mutation(rng, x, low, high, prob=1.0)
    assert np.all(y != x)


def test_polynomial_mutation_stays_near_the_parent():
    """With η = 20 a mutant is near its parent: from the centre of the box, |Δ|/width has the CDF
    F(t) = (1 − (1 − t)^(η+1)) / (1 − 2^−(η+1)) on [0, ½] (the bounded form's inverse CDF); the
    empirical CDF matches it within the DKW bound (α = 1e-6), and the median |Δ| (≈ 3 % of the
    width) is far below a uniform redraw's (¼ of the width)."""
    eta, n = nsga2.ETA_MUTATION, 100_000
    rng = np.random.RandomState(7)
    low, high = np.full(n, -0.04), np.full(n, 0.06)
    width = high - low
    x = 0.5 * (low + high)
    t = np.sort(np.abs(polynomial_mutation(rng, x, low, high, prob=1.0, eta=eta) - x) / width)
    c = 0.5 ** (eta + 1.0)
    cdf = (1.0 - (1.0 - t) ** (eta + 1.0)) / (1.0 - c)
    ecdf_hi, ecdf_lo = np.arange(1, n + 1) / n, np.arange(n) / n
    ks = max(np.max(ecdf_hi - cdf), np.max(cdf - ecdf_lo))
    assert ks < math.sqrt(math.log(2.0 / 1e-6) / (2.0 * n))
    uniform = np.median(np.abs(rng.uniform(low, high) - x) / width)      # ≈ ¼
    assert np.median(t) < uniform / 5.0


# ---- determinism ---------------------------------------------------------------------------------
def test_runner_is_deterministic_per_seed(tmp_path):
    """Two runs of one seeded synthetic study (operators exodesign) store identical trials —
    params, values, named constraints, states, sampler generations; another seed stores others."""
    def run(folder, seed):
        st = synthetic_study(population_size=10, trials=60, seed=seed, operators="exodesign")
        return run_study(st, SyntheticProblem(sizes=True, nan_share=0.1), folder,
                         progress=False).study.get_trials(deepcopy=False)

    a, b, c = run(tmp_path / "a", 4), run(tmp_path / "b", 4), run(tmp_path / "c", 5)
    assert len(a) == len(b) == 60
    assert {t.state for t in a} == {TrialState.COMPLETE, TrialState.FAIL}
    assert max(t.system_attrs[GENERATION_KEY] for t in a) >= 3
    assert _rows(a) == _rows(b)
    assert [t.user_attrs for t in a] == [t.user_attrs for t in b]
    assert not any(ta.params == tc.params for ta, tc in zip(a, c))


# ---- the base design first ---------------------------------------------------------------------
@pytest.fixture(scope="module")
def default_study():
    from exodesign.study import load_study

    return load_study(STUDY_FILE)


@pytest.fixture(scope="module")
def default_problem(default_study):
    """The default study's problem (fit draws included; ~3 s)."""
    from exodesign.optimize.setup import build_problem

    study, folder = default_study
    return build_problem(study, folder)


def test_base_design_is_the_first_trial_of_a_run(default_problem):
    """A fresh DesignNSGAII proposes the base design (search_space's ``base``) first, and the rest
    of generation 0 is the uniform stream NativeNSGAII draws with the same seed."""
    space = search_space(default_problem, "exodesign")
    assert space.base == dict(zip(default_problem.space.names, default_problem.space.base_vector().tolist()))
    batch = DesignNSGAII(8, 11, space).propose(8)
    assert batch.handles[0].params == space.base
    assert batch.X[0].tolist() == [space.base[n] for n, *_ in space.variables]
    uniform = NativeNSGAII(8, 11, space).propose(8)
    assert [h.params for h in batch.handles[1:]] == [h.params for h in uniform.handles[1:]]
    assert uniform.handles[0].params != space.base


def test_base_design_first_on_a_hand_made_space_and_not_after_a_resume():
    """With ``Space(base=...)`` the first trial is the base (variables and sizes); a proposer that
    already holds finished trials (a resume) does not propose it again."""
    base = {"x": 0.25, "y": -0.5, "s": "b"}
    space = _space([("x", 0.0, 1.0), ("y", -1.0, 1.0)], [("s", ("a", "b", "c"))], ["g"], base=base)
    p = DesignNSGAII(6, 0, space)
    first = p.propose(6)
    assert first.handles[0].params == base
    assert all(h.params != base for h in first.handles[1:])
    resumed = DesignNSGAII(6, 0, space)
    resumed.add([_trial(space, h.params, [0.0, 0.0], {"g": -1.0}) for h in first.handles[:3]])
    assert all(h.params != base for h in resumed.propose(3).handles)


# ---- the repair by muscle ----------------------------------------------------------------------
def test_children_take_each_muscle_from_the_parent_that_keeps_it(monkeypatch):
    """Parent A violates muscle 1's constraints and keeps muscle 2's, parent B the reverse: every
    crossover child (crossover_prob = 1, no mutation) takes muscle 1 — coordinates and size —
    from B and muscle 2 from A. Muscle 4 is violated by both: the child takes it from the parent
    with the smaller *scaled* violation (A: 0.005 m / 0.01 = 0.5 < B: 0.0009 m / 0.001 = 0.9, the
    reverse of the plain sum). Muscle 3, kept by both, is crossed by SBX (children off both
    parents' values, sizes from either)."""
    sizes = ("10mm", "20mm", "40mm")
    blocks = [(("m1.a", "m1.b"), ("m1.size",), ("sizing.m1", "moment_arm.m1"), (0,)),
              (("m2.a", "m2.b"), ("m2.size",), ("sizing.m2", "torque.t2"), (1,)),
              (("m3.a", "m3.b"), ("m3.size",), ("sizing.m3",), (2,)),
              (("m4.a",), (), ("sizing.m4", "moment_arm.m4"), (3,))]
    variables = [("m1.a", 0.0, 1.0), ("m1.b", -1.0, 1.0), ("m2.a", 0.0, 2.0), ("m2.b", 0.0, 1.0),
                 ("m3.a", 0.0, 1.0), ("m3.b", 0.0, 1.0), ("m4.a", 0.0, 1.0)]
    cons = [c for b in blocks for c in b[2]]
    space = _space(variables, [(f"m{i}.size", sizes) for i in (1, 2, 3)], cons, blocks=blocks,
                   scales={"sizing.m4": 0.01, "moment_arm.m4": 0.001})
    A = {"m1.a": 0.1, "m1.b": -0.5, "m2.a": 0.3, "m2.b": 0.2, "m3.a": 0.2, "m3.b": 0.3, "m4.a": 0.1,
         "m1.size": "10mm", "m2.size": "10mm", "m3.size": "10mm"}
    B = {"m1.a": 0.9, "m1.b": 0.5, "m2.a": 1.7, "m2.b": 0.8, "m3.a": 0.8, "m3.b": 0.7, "m4.a": 0.9,
         "m1.size": "40mm", "m2.size": "40mm", "m3.size": "40mm"}
    gA = {"sizing.m1": 0.5, "moment_arm.m1": -0.1, "sizing.m2": -0.2, "torque.t2": -0.3, "sizing.m3": -0.1,
          "sizing.m4": 0.005, "moment_arm.m4": -0.001}
    gB = {"sizing.m1": -0.1, "moment_arm.m1": -0.2, "sizing.m2": -0.1, "torque.t2": 0.4, "sizing.m3": -0.1,
          "sizing.m4": -0.01, "moment_arm.m4": 0.0009}
    p = DesignNSGAII(2, 3, space, crossover_prob=1.0)
    monkeypatch.setattr(nsga2, "polynomial_mutation", lambda rng, x, low, high, prob, eta=None: x)
    monkeypatch.setattr(p, "n_params", math.inf)          # no size resampling either (probability 1/n_params)
    p.add([_trial(space, A, [1.0, 2.0], gA), _trial(space, B, [2.0, 1.0], gB)])
    batch = p.propose(60)
    assert batch.gen == 1
    kids = [h.params for h in batch.handles]
    for kid in kids:
        assert [kid[n] for n in ("m1.a", "m1.b", "m1.size")] == [B[n] for n in ("m1.a", "m1.b", "m1.size")]
        assert [kid[n] for n in ("m2.a", "m2.b", "m2.size")] == [A[n] for n in ("m2.a", "m2.b", "m2.size")]
        assert kid["m4.a"] == A["m4.a"]
        assert all(lo <= kid[n] <= hi for n, lo, hi in variables)
    crossed = [k for k in kids if k["m3.a"] not in (A["m3.a"], B["m3.a"]) or k["m3.b"] not in (A["m3.b"], B["m3.b"])]
    assert len(crossed) > len(kids) // 4
    assert {k["m3.size"] for k in kids} == {"10mm", "40mm"}


# ---- scaled violations -------------------------------------------------------------------------
def test_scaled_violations_set_the_penalty_and_the_ranking():
    """With scales a trial's penalty is Σ max(0, g)/scale (unlisted constraints: scale 1), without
    them optuna's plain Σ max(0, g); two infeasible trials swap ranks accordingly — in the ranking
    itself and in the elite a sampler keeps (DesignNSGAII reads the Space's scales, NativeNSGAII
    sums plainly)."""
    scales = {"a": 0.01}
    g1, g2 = {"a": 0.02, "b": -1.0}, {"a": -1.0, "b": 1.0}
    plain = [_Rec(0, True, [1.0, 1.0], g1, 0, {}), _Rec(1, True, [2.0, 2.0], g2, 0, {})]
    scaled = [_Rec(0, True, [1.0, 1.0], g1, 0, {}, scales), _Rec(1, True, [2.0, 2.0], g2, 0, {}, scales)]
    assert plain[0].penalty == pytest.approx(0.02, rel=1e-15) and plain[1].penalty == 1.0
    assert scaled[0].penalty == pytest.approx(0.02 / 0.01, rel=1e-15) and scaled[1].penalty == 1.0
    both = _Rec(2, True, [1.0, 1.0], {"a": 0.03, "b": 0.5, "c": -2.0}, 0, {}, scales)
    assert both.penalty == pytest.approx(0.03 / 0.01 + 0.5, rel=1e-15)
    assert not any(r.feasible for r in plain + scaled)
    assert [[r.number for r in rank] for rank in _rank_population(plain, True)] == [[0], [1]]
    assert [[r.number for r in rank] for rank in _rank_population(scaled, True)] == [[1], [0]]

    space = _space([("x", 0.0, 1.0)], constraints=["a", "b"], scales=scales)
    trials = [_trial(space, {"x": 0.2}, [1.0, 1.0], g1), _trial(space, {"x": 0.7}, [2.0, 2.0], g2)]
    for proposer, kept in ((NativeNSGAII(1, 0, space), 0.2), (DesignNSGAII(1, 0, space), 0.7)):
        proposer.add(trials)
        assert [r.params["x"] for r in proposer._parent_population(1)] == [kept]


# ---- the real problem: muscle blocks and separability ------------------------------------------
def test_muscle_blocks_cover_the_space_and_name_each_muscles_constraints(default_study, default_problem):
    """Every variable (and size) is in exactly one block, every block's variables are one muscle's,
    and its constraints are that muscle's sizing., moment_arm. and torque.<action>.<gait> (the
    action's muscle per ACTION_MUSCLE); every such constraint is in exactly one block, robust.fit
    in none."""
    from exodesign.study import ACTION_MUSCLE

    study, _ = default_study
    problem = default_problem
    blocks = problem.muscle_blocks()
    assert Counter(v for var, *_ in blocks for v in var) == Counter(problem.space.names)
    assert Counter(s for _, sz, *_ in blocks for s in sz) == Counter(problem.space.size_names)
    seen = []
    for var, sizes, cons, moved in blocks:
        muscles = {v.split(".")[0] for v in var} | {s.split(".")[0] for s in sizes}
        assert len(muscles) == 1
        m = muscles.pop()
        i = MUSCLE_NAMES.index(m)
        want = {f"sizing.{m}", f"moment_arm.{m}"} | {f"torque.{r.action}.{r.gait}" for r in study.requirements
                                                     if ACTION_MUSCLE[r.action] == i}
        assert set(cons) == want and len(cons) == len(want) and moved == (i,)
        seen += cons
    per_muscle = [c for c in problem.constraint_names if c.split(".")[0] in ("sizing", "moment_arm", "torque")]
    assert Counter(seen) == Counter(per_muscle)
    assert "robust.fit" in problem.constraint_names and "robust.fit" not in seen
    space = search_space(problem, "exodesign")
    assert space.blocks == blocks and space.scales == problem.violation_scales


def _swapped_constraints(problem, n=8, seed=0):
    """G of n random designs X, of donors Y (X rolled by one) and of X with one block's coordinates
    taken from Y, block by block: (blocks, constraint names, G_X, G_Y, [G_hybrid per block])."""
    names, cn = list(problem.space.names), list(problem.constraint_names)
    blocks = problem.muscle_blocks()
    rng = np.random.default_rng(seed)
    b = problem.space.bounds
    X = rng.uniform(b[:, 0], b[:, 1], (n, len(b)))
    Y = np.roll(X, 1, axis=0)
    H = []
    for var, *_ in blocks:
        idx = [names.index(v) for v in var]
        h = X.copy()
        h[:, idx] = Y[:, idx]
        H.append(h)
    G = problem.evaluate(np.vstack([X, Y] + H)).G
    return blocks, cn, G[:n], G[n:2 * n], [G[(k + 2) * n:(k + 3) * n] for k in range(len(blocks))]


@pytest.mark.parametrize("symmetry", ["none", "antagonist"])
def test_per_muscle_constraints_are_separable_without_fit_draws(default_study, symmetry):
    """The repair's premise, on the default study without ``robustness`` (no fit draws, whose
    greedy leave-out picks draws jointly over muscles): taking one block's coordinates from another
    design gives that block the donor's sizing./moment_arm./torque. constraints and leaves every
    other block's unchanged (≤ 1e-12), for 8 random designs — also with antagonist symmetry
    (blocks of muscle pairs)."""
    from exodesign.optimize.setup import build_problem

    study, folder = default_study
    study = study.model_copy(update={"robustness": None, "design_space": study.design_space.model_copy(
        update={"symmetry": symmetry})})
    problem = build_problem(study, folder)
    assert "robust.fit" not in problem.constraint_names
    blocks, cn, GX, GY, GH = _swapped_constraints(problem)
    assert len(blocks) == (6 if symmetry == "none" else 3)
    for k, (_, _, cons_k, _) in enumerate(blocks):
        own = [cn.index(c) for c in cons_k]
        np.testing.assert_allclose(GH[k][:, own], GY[:, own], rtol=0, atol=1e-12)
        others = [cn.index(c) for j, (_, _, cons_j, _) in enumerate(blocks) if j != k for c in cons_j]
        np.testing.assert_allclose(GH[k][:, others], GX[:, others], rtol=0, atol=1e-12)
    assert np.any(GX[:, :6] > 0) and np.any(GX[:, :6] <= 0)         # the designs are not all alike


def test_moment_arms_are_separable_with_fit_draws(default_problem):
    """With the fit draws the sizing (and so the torque) of a muscle may depend on the others
    (the draws left out are chosen jointly), but the moment-arm constraints are geometry only:
    swapping one block changes no other block's moment_arm. constraint and gives the block the
    donor's."""
    blocks, cn, GX, GY, GH = _swapped_constraints(default_problem)
    for k, (_, _, cons_k, _) in enumerate(blocks):
        for j, (_, _, cons_j, _) in enumerate(blocks):
            cols = [cn.index(c) for c in cons_j if c.startswith("moment_arm.")]
            np.testing.assert_allclose(GH[k][:, cols], (GY if j == k else GX)[:, cols], rtol=0, atol=1e-12)
