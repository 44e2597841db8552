"""Known optimum (b): one joint, one muscle on a pulley of radius r (a constant moment arm).

Knee angle θ(t) = θ0 + A·sin(2πt/T). The muscle's path length is L = L* − r·θ, so its stroke is
2·A·r and its peak speed r·2πA/T. Sized by the LP (closed form), its contraction runs over
[−s, κ] across the cycle; at full contraction κ the Tondu–Lopez force at p_max is F(κ), the
smallest over the cycle, so the torque it can give everywhere is r·F(κ). With the requirement
r·F(κ) ≥ τ and the objective "minimise peak speed" the optimum is on the constraint:

    r* = τ / F(κ),       v* = r*·2πA/T.

The optimizer, through the same runner, storage and constraint handling as a real study, must
find r within 1 % of r* (NSGA-II: 60 generations of 25; TPE: 400 trials).
"""
from __future__ import annotations

import math
import numpy as np
import pytest

from exodesign.actuators import get_size, mckibben_force
from exodesign.optimize.runner import run_study
from exodesign.sizing import SizingLimits, size_closed_form
from exodesign.study import study_from_dict

from ..optimize._synthetic import SyntheticEvaluation

pytestmark = pytest.mark.fast

A, T, TAU = math.radians(30.0), 1.1, 10.0         # amplitude [rad], period [s], required torque [N·m]
SIZE = get_size("20mm")
KAPPA, STRETCH, P = 0.20, 0.04, 6.0e5


class _Space:
    names = ["pulley_radius"]
    bounds = np.array([[0.005, 0.15]])
    size_names: list = []
    size_choices: list = []
    steps = [None]
    n_variables = 1


class OneJointProblem:
    space = _Space()
    objective_names = ("velocity",)
    constraint_names = ("torque", "sizing")

    def evaluate(self, X, size_index=None):
        r = np.asarray(X, float)[:, 0]                                   # [B] m
        t = np.linspace(0.0, T, 201)
        theta = 0.6 + A * np.sin(2 * np.pi * t / T)
        L = 0.5 - r[:, None] * theta[None, :]                            # [B, T] m
        lim = SizingLimits.make(KAPPA, STRETCH)
        sz = size_closed_form(L.max(1)[:, None, None].repeat(6, 2), L.min(1)[:, None, None].repeat(6, 2), lim)
        l0, lt = sz.rest_length[:, 0], sz.tendon_length[:, 0, 0]
        kappa = (l0[:, None] - (L - lt[:, None])) / l0[:, None]          # contraction over the cycle
        F = mckibben_force(kappa, P, SIZE.diameter, SIZE.braid_angle, SIZE.k, clip=True)
        capacity = (r[:, None] * F).min(axis=1)
        v = r * A * 2 * np.pi / T
        return SyntheticEvaluation(F=v[:, None], G=np.stack([1.0 - capacity / TAU, sz.violation[:, 0]], 1),
                                   objective_names=self.objective_names, constraint_names=self.constraint_names,
                                   rest_length=sz.rest_length)


def analytic_optimum():
    F_min = float(mckibben_force(KAPPA, P, SIZE.diameter, SIZE.braid_angle, SIZE.k, clip=True))
    return TAU / F_min


@pytest.mark.parametrize("algorithm, population, trials", [("nsga2", 25, 1500), ("tpe", 20, 400)])
def test_optimizer_finds_the_analytic_pulley_radius(tmp_path, algorithm, population, trials):
    r_star = analytic_optimum()
    assert 0.005 < r_star < 0.15
    study = study_from_dict({"name": "one-joint", "gaits": {"walking": {}},
                             "design_space": {"variables": [{"delta_m": [-0.01, 0.01]}]},
                             "objectives": ["walking_velocity"],
                             "optimizer": {"algorithm": algorithm, "population_size": population,
                                           "trials": trials, "seed": 5}})
    result = run_study(study, OneJointProblem(), tmp_path / "run", seed=5, progress=False)
    best = [t for t in result.study.trials
            if t.values is not None and all(c <= 0 for c in dict(t.constraints).values())]
    r_best = min(best, key=lambda t: t.values[0]).params["pulley_radius"]
    assert r_star <= r_best * (1 + 1e-9)                  # a feasible design is never below r*
    assert abs(r_best - r_star) <= 0.01 * r_star, (r_best, r_star)
    # and the optimum is where the theory says: feasible just above r*, infeasible just below
    ev = OneJointProblem().evaluate(np.array([[r_star * 1.001], [r_star * 0.999]]))
    assert ev.feasible.tolist() == [True, False]
