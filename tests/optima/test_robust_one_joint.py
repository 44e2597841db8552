"""Known optimum (c): one joint, one muscle on a pulley, sized robustly over fit draws.

Model. Knee angle θ(t) = θ0 + A·sin(2πt/T), standing at θs; the path length is L = L* − r·θ
(a pulley of moment arm r). A fit draw d moves the attachment so that the moment arm is r + δ_d,
δ uniform on [−h, h] (D scrambled-Sobol draws, seeded): L_d = L* − (r + δ_d)·θ. Tendons are set
standing on each fit (``refit``), so only length changes from standing matter. With
a = θs − θmin, c = θmax − θs (a + c = Δθ):

    nominal fit:  A = r·a,        C = r·c             (held to κm, sm: the limits less the margins)
    draw d:       A_d = (r+δ_d)·a, C_d = (r+δ_d)·c    (held to κ, s: the McKibben limits)

The LP in (l0, e = ε0·l0) is C − κm·l0 ≤ e ≤ sm·l0 − A and C_d − κ·l0 ≤ e ≤ s·l0 − A_d for every
kept d (packaging bounds loose). An e exists iff every lower bound is ≤ every upper bound, so l0*
is the largest of

    rΔθ/(κm + sm),  ρΔθ/(κ + s),  (r·c + ρ·a)/(κm + s),  (ρ·c + r·a)/(κ + sm)       (ρ = r + δ_(k))

with δ_(k) the largest kept δ: every term grows with δ (a, c ≥ 0). The greedy rule leaves out
the draws holding the maxima of A_d and C_d, i.e. the largest δ (one draw holds both), n_drop
times (n_drop = ``draws_left_out(share, D)``), so δ_(k) is the (n_drop + 1)-th largest δ. The two
cross terms (a nominal line against a draw's) are dominated when the margins are equal and θs is
mid-range (each is then the mediant of the other two), not in general: with the default margins
(3 and 2.5 points) the third term binds for r ≈ 4 cm even at mid-range (asserted below), so
max(rΔθ/(κm + sm), ρΔθ/(κ + s)) alone would be up to 10 % short. Of the admissible e the
package takes the largest (the longest muscle): e* = min(sm·l0* − A, s·l0* − A_(k)). The
minimum volume is π·Dm²/4·l0*.

Optimum over r. The nominal worst contraction is κw = (C − e*)/l0* (≤ κm), so the torque the
muscle can give over the cycle is r·F(κw(r)) (F: Tondu–Lopez at 6 bar, smallest at the largest
contraction); it grows with r (checked on a grid), and so does the volume. The smallest volume
under r·F(κw(r)) ≥ τ is therefore at r* = the root of r·F(κw(r)) = τ (or at r_lo):
volume* = π·Dm²/4·l0*(r*) (r* ≈ 3.6 cm, where the third term binds). The optimizer, through the
real runner, must find it within 1 % (NSGA-II: 30 generations of 16; TPE: 200 trials; ~1 s each).
"""
from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.optimize import brentq
from scipy.stats import qmc

from exodesign.actuators import get_size, mckibben_force
from exodesign.optimize.runner import run_study
from exodesign.sizing import DrawLengths, SizingLimits, draws_left_out, size_robust
from exodesign.study import study_from_dict

from ..optimize._synthetic import SyntheticEvaluation

pytestmark = pytest.mark.fast

SIZE = get_size("20mm")
K, S = SIZE.max_contraction, SIZE.max_stretch                  # McKibben limits (the draws')
MARGIN_K, MARGIN_S = 0.03, 0.025                               # the default study's margins
THETA0, AMP, PERIOD = 0.6, math.radians(30.0), 1.1             # rad, rad, s
L_STAR = 0.50                                                  # m
HALF = 0.010                                                   # attachment error: δ ∈ [−10, 10] mm
N_DRAWS, SHARE = 64, 0.95
TAU = 7.0                                                      # N·m
R_LO, R_HI = 0.015, 0.08                                       # m
T_GRID = np.linspace(0.0, PERIOD, 201)
THETA = THETA0 + AMP * np.sin(2 * np.pi * T_GRID / PERIOD)


def deltas(n: int = N_DRAWS, seed: int = 3) -> np.ndarray:
    """n moment-arm errors δ [m], uniform on [−h, h] from a scrambled Sobol sequence."""
    u = qmc.Sobol(d=1, scramble=True, seed=np.random.default_rng(seed)).random(n)[:, 0]
    return HALF * (2.0 * u - 1.0)


def _six(a):
    return np.repeat(np.asarray(a)[..., None], 6, axis=-1)


def sized(r, theta_s, delta, share, margins=(MARGIN_K, MARGIN_S)):
    """size_robust on the pulley model for moment arms r [B]: one wearer, the six muscles equal.
    Returns (RobustSizing, nominal path lengths [B, T])."""
    r = np.atleast_1d(np.asarray(r, float))
    L = L_STAR - r[:, None] * THETA[None, :]                                          # [B, T]
    Ld = L_STAR - (r[:, None, None] + delta[None, :, None]) * THETA[None, None, :]    # [B, D, T]
    nominal = [_six(v[:, None]) for v in (L.max(1), L.min(1), L_STAR - r * theta_s)]  # [B, 1, 6]
    drawn = [_six(v[:, :, None]) for v in (Ld.max(2), Ld.min(2), L_STAR - (r[:, None] + delta) * theta_s)]
    B = len(r)
    lim = SizingLimits.make(np.full((B, 6), K - margins[0]), S - margins[1])          # no packaging bound
    draws = DrawLengths(*drawn, max_contraction=np.full((B, 6), K), max_stretch=np.full((B, 6), S),
                        tendon_mode="refit", n_drop=draws_left_out(share, len(delta)))
    return size_robust(*nominal[:2], lim, draws, tendon="standing", path_length_standing=nominal[2]), L


def analytic(r, theta_s, delta, share, margins=(MARGIN_K, MARGIN_S)):
    """(l0*, e*, index of the binding term, the four terms) of the module docstring."""
    km, sm = K - margins[0], S - margins[1]
    a, c = theta_s - THETA.min(), THETA.max() - theta_s
    rho = r + np.sort(delta)[::-1][draws_left_out(share, len(delta))]
    terms = [r * (a + c) / (km + sm), rho * (a + c) / (K + S), (r * c + rho * a) / (km + S),
             (rho * c + r * a) / (K + sm)]
    l0 = max(terms)
    return l0, min(sm * l0 - r * a, S * l0 - rho * a), int(np.argmax(terms)), terms


def volume(l0):
    return np.pi * SIZE.diameter ** 2 / 4.0 * l0


def force(kappa):
    return mckibben_force(kappa, SIZE.max_pressure, SIZE.diameter, SIZE.braid_angle, SIZE.k, clip=True)


def capacity(r, theta_s, delta, share):
    """r·F(κw): the torque the robustly sized muscle gives at its nominal worst contraction [N·m]."""
    l0, e, _, _ = analytic(r, theta_s, delta, share)
    return r * float(force((r * (THETA.max() - theta_s) - e) / l0))


STANDING = {"mid-range": THETA0, "flexed": THETA0 + 0.8 * AMP, "extended": THETA0 - 0.5 * AMP}


@pytest.mark.parametrize("share", [1.0, SHARE])
@pytest.mark.parametrize("standing", list(STANDING))
def test_size_robust_reaches_the_analytic_rest_length(standing, share):
    """size_robust on the pulley model: l0*, the volume and ε0 of the closed form above within 1e-6
    relative, every muscle feasible, and the draws left out exactly the n_drop largest δ."""
    theta_s, delta = STANDING[standing], deltas()
    n_drop = draws_left_out(share, N_DRAWS)
    assert n_drop == (0 if share == 1.0 else 3)
    r = np.array([0.02, 0.03, 0.04, 0.06, 0.08])
    res, _ = sized(r, theta_s, delta, share)
    assert res.feasible.all()
    for i, ri in enumerate(r):
        l0, e, _, _ = analytic(ri, theta_s, delta, share)
        np.testing.assert_allclose(res.rest_length[i], l0, rtol=1e-6, atol=0)
        np.testing.assert_allclose(volume(res.rest_length[i, 0]), volume(l0), rtol=1e-6, atol=0)
        np.testing.assert_allclose(res.standing_length_change[i] * res.rest_length[i], e, rtol=1e-6, atol=0)
        left_out = set(np.nonzero(~res.kept[i, :, 0])[0])
        assert left_out == set(np.argsort(-delta)[:n_drop]), (left_out, np.argsort(-delta)[:n_drop])


def test_the_cross_terms_bind_with_unequal_margins():
    """The derivation's claim about which term binds: with the default margins a cross term (a
    nominal line against a draw's) sets l0* at mid-range standing, r = 4 cm, so the two-term form
    max(rΔθ/(κm+sm), ρΔθ/(κ+s)) is short; with equal margins at mid-range it is exact (the cross
    terms are mediants)."""
    delta = deltas()
    _, _, binding, terms = analytic(0.04, THETA0, delta, SHARE)
    assert binding == 2 and terms[2] > max(terms[0], terms[1]) * (1 + 1e-3)
    for r in (0.02, 0.04, 0.08):
        _, _, binding, terms = analytic(r, THETA0, delta, SHARE, margins=(0.02, 0.02))
        assert max(terms[2], terms[3]) <= max(terms[0], terms[1]) * (1 + 1e-12)
        res, _ = sized(r, THETA0, delta, SHARE, margins=(0.02, 0.02))
        np.testing.assert_allclose(res.rest_length[0, 0], max(terms[0], terms[1]), rtol=1e-6)


# ---- the optimum over r, through the real runner -------------------------------------------------
class _Space:
    names = ["pulley_radius"]
    bounds = np.array([[R_LO, R_HI]])
    size_names: list = []
    size_choices: list = []
    steps = [None]
    n_variables = 1


class RobustPulleyProblem:
    """Minimise the volume of the robustly sized pulley muscle (standing mid-range, 95 % of 64
    draws) subject to its torque at the worst nominal contraction ≥ τ, over r ∈ [r_lo, r_hi]."""

    space = _Space()
    objective_names = ("volume",)
    constraint_names = ("torque", "sizing")

    def __init__(self):
        self.delta = deltas()

    def evaluate(self, X, size_index=None):
        r = np.asarray(X, float)[:, 0]
        res, L = sized(r, THETA0, self.delta, SHARE)
        l0, lt = res.rest_length[:, 0], res.tendon_length[:, 0, 0]
        kappa = (l0[:, None] - (L - lt[:, None])) / l0[:, None]            # over the cycle
        cap = (r[:, None] * force(kappa)).min(axis=1)
        G = np.stack([1.0 - cap / TAU, res.violation[:, 0]], axis=1)
        return SyntheticEvaluation(F=volume(l0)[:, None], G=G, objective_names=self.objective_names,
                                   constraint_names=self.constraint_names, rest_length=res.rest_length)


def analytic_optimum():
    """(r*, volume*): the smallest r with r·F(κw(r)) ≥ τ (the torque grows with r), or r_lo."""
    delta = deltas()
    grid = np.linspace(R_LO, R_HI, 400)
    cap = np.array([capacity(r, THETA0, delta, SHARE) for r in grid])
    assert np.all(np.diff(cap) > 0), "the torque must grow with r for the optimum to be its root"
    vol = np.array([volume(analytic(r, THETA0, delta, SHARE)[0]) for r in grid])
    assert np.all(np.diff(vol) > 0)
    if cap[0] >= TAU:
        r_star = R_LO
    else:
        r_star = brentq(lambda r: capacity(r, THETA0, delta, SHARE) - TAU, R_LO, R_HI, xtol=1e-14, rtol=1e-14)
    return r_star, volume(analytic(r_star, THETA0, delta, SHARE)[0])


@pytest.mark.parametrize("algorithm, population, trials", [("nsga2", 16, 480), ("tpe", 10, 200)])
def test_optimizer_finds_the_analytic_robust_volume(tmp_path, algorithm, population, trials):
    """The best feasible volume the runner finds is volume* within 1 %, never below it."""
    r_star, v_star = analytic_optimum()
    assert R_LO < r_star < R_HI
    _, _, binding, _ = analytic(r_star, THETA0, deltas(), SHARE)
    assert binding != 0, "at r* the draws must set the rest length, or the draws are not tested"
    # the problem agrees with the analysis: feasible just above r*, infeasible just below, volume*
    ev = RobustPulleyProblem().evaluate(np.array([[r_star * 1.001], [r_star * 0.999], [r_star]]))
    assert ev.feasible[:2].tolist() == [True, False]
    np.testing.assert_allclose(ev.F[2, 0], v_star, rtol=1e-6)
    study = study_from_dict({"name": "robust-one-joint", "gaits": {"walking": {}},
                             "design_space": {"variables": [{"delta_m": [-0.01, 0.01]}]},
                             "objectives": ["volume"],
                             "optimizer": {"algorithm": algorithm, "population_size": population,
                                           "trials": trials, "seed": 5}})
    result = run_study(study, RobustPulleyProblem(), tmp_path / "run", seed=5, progress=False)
    best = [t for t in result.study.trials
            if t.values is not None and all(c <= 0 for c in dict(t.constraints).values())]
    v_best = min(t.values[0] for t in best)
    assert v_star <= v_best * (1 + 1e-9)                  # a feasible design is never below volume*
    assert v_best - v_star <= 0.01 * v_star, (v_best, v_star)
