"""Fronts, hypervolume, knee point and the trials table (exodesign.optimize.pareto)."""
from __future__ import annotations

import numpy as np
import optuna
import pytest

from exodesign.optimize import pareto as P

from .helpers import fill

pytestmark = pytest.mark.fast


def brute_force_nondominated(F):
    n = len(F)
    out = np.ones(n, dtype=bool)
    for i in range(n):
        for j in range(n):
            if i != j and np.all(F[j] <= F[i]) and np.any(F[j] < F[i]):
                out[i] = False
                break
    return out


@pytest.mark.parametrize("k", [1, 2, 3, 4, 5])
@pytest.mark.parametrize("seed", [0, 1, 2])
def test_pareto_mask_matches_brute_force(k, seed):
    rng = np.random.default_rng(seed)
    F = rng.random((150, k))
    F[::7] = F[3]                                  # exact duplicates are kept (not dominated)
    F[::11, 0] = np.round(F[::11, 0], 1)           # ties in one coordinate
    np.testing.assert_array_equal(P.pareto_mask(F), brute_force_nondominated(F))


def test_pareto_mask_edge_cases():
    assert P.pareto_mask(np.zeros((0, 3))).shape == (0,)
    F = np.array([[1.0, 2.0], [np.nan, 0.0], [2.0, 1.0], [3.0, 3.0]])
    np.testing.assert_array_equal(P.pareto_mask(F), [True, False, True, False])


def test_hypervolume_hand_computed_2d():
    # staircase of (1, 3), (2, 2), (3, 1) up to (4, 4): 3·1 + 2·1 + 1·1 = 6
    F = np.array([[1.0, 3.0], [2.0, 2.0], [3.0, 1.0]])
    assert P.hypervolume(F, [4.0, 4.0]) == pytest.approx(6.0, abs=1e-12)
    # a dominated point and a point outside the reference box change nothing
    F2 = np.vstack([F, [[3.5, 3.5], [0.5, 5.0]]])
    assert P.hypervolume(F2, [4.0, 4.0]) == pytest.approx(6.0, abs=1e-12)
    assert P.hypervolume(np.zeros((0, 2)), [4.0, 4.0]) == 0.0
    assert P.hypervolume(np.array([[1.0]]), [3.0]) == pytest.approx(2.0)


def test_reference_point_constants():
    names = ["walking_velocity", "running_velocity", "volume", "torque_margin"]
    np.testing.assert_array_equal(P.reference_point(names), [2.0, 4.0, 1e-3, 1.0])
    np.testing.assert_array_equal(P.reference_point(["volume", "walking_velocity"]), [1e-3, 2.0])
    with pytest.raises(ValueError):
        P.reference_point(["speed"])


def test_set_objectives():
    s = P.set_objectives(["walking_velocity", "running_velocity", "volume"])
    assert s == {"walking": ("walking_velocity", "volume"), "running": ("running_velocity", "volume"),
                 "both": ("walking_velocity", "running_velocity", "volume")}
    assert set(P.set_objectives(["running_velocity", "volume"])) == {"running", "both"}


@pytest.mark.parametrize("seed", range(5))
def test_knee_point_invariants(seed):
    rng = np.random.default_rng(seed)
    F = rng.random((200, 3))
    front = F[P.pareto_mask(F)]
    i, why = P.knee_point(front)
    assert 0 <= i < len(front) and "utopia" in why
    # on the front: nothing in the full set dominates it
    assert not np.any(np.all(F <= front[i], axis=1) & np.any(F < front[i], axis=1))
    # invariant to scaling (and shifting) an objective
    scaled = front * np.array([1e-6, 1.0, 250.0]) + np.array([0.0, 3.0, -7.0])
    assert P.knee_point(scaled)[0] == i
    # the closest point to the utopia point after normalisation
    Z = (front - front.min(0)) / (front.max(0) - front.min(0))
    assert i == int(np.argmin(np.linalg.norm(Z, axis=1)))


def test_knee_point_degenerate():
    assert P.knee_point(np.array([[1.0, 2.0]]))[0] == 0
    assert P.knee_point(np.array([[3.0], [1.0], [2.0]]))[0] == 1
    assert P.knee_point(np.array([[1.0, 5.0], [1.0, 4.0]]))[0] == 1      # one constant objective
    with pytest.raises(ValueError):
        P.knee_point(np.zeros((0, 2)))


def test_trials_table(tiny_problem):
    ostudy, ev = fill(tiny_problem, 30, seed=1, n_failed=2)
    t = P.trials_table(ostudy, tiny_problem)
    assert len(t) == 30 and list(t["number"]) == list(range(30))          # FAIL trials left out
    for col in ["walking_velocity_mps", "running_velocity_mps", "volume_m3", "torque_margin", "generation",
                "feasible", "total_violation", *tiny_problem.space.names, *tiny_problem.space.size_names,
                *tiny_problem.constraint_names]:
        assert col in t
    np.testing.assert_allclose(t["torque_margin"], -ev.F[:, 3])            # un-negated
    np.testing.assert_allclose(t["volume_m3"], ev.F[:, 2])
    np.testing.assert_allclose(t[list(tiny_problem.constraint_names)].to_numpy(), ev.G)
    np.testing.assert_array_equal(t["feasible"], ev.feasible)
    np.testing.assert_allclose(t["total_violation"], ev.total_violation)
    assert list(t["generation"]) == [k // 10 for k in range(30)]
    np.testing.assert_allclose(P.objective_matrix(t, tiny_problem.objective_names), ev.F)
    X, SI = P.design_inputs(t, tiny_problem.space)
    np.testing.assert_allclose(tiny_problem.evaluate(X, SI).F, ev.F)


def test_pareto_sets_feasible_and_nondominated(tiny_problem):
    ostudy, ev = fill(tiny_problem, 80, seed=2)
    t = P.trials_table(ostudy, tiny_problem)
    sets = P.pareto_sets(t, tiny_problem.objective_names)
    assert set(sets) == {"walking", "running", "both"}
    assert "running_velocity" not in sets["walking"].objectives and "walking_velocity" not in sets["running"].objectives
    feas = t[t["feasible"]]
    for s in sets.values():
        assert len(s) > 0 and s.trials["feasible"].all()
        Ff = P.objective_matrix(feas, s.objectives)
        expect = set(feas["number"][brute_force_nondominated(Ff)])
        assert set(s.trials["number"]) == expect
        assert s.knee_trial in expect


def test_least_infeasible_and_summary(tiny_problem):
    ostudy, ev = fill(tiny_problem, 40, seed=4)
    t = P.trials_table(ostudy, tiny_problem)
    li = P.least_infeasible(t, 3)
    bad = np.sort(ev.total_violation[~ev.feasible])[:3]
    np.testing.assert_allclose(li["total_violation"], bad)
    for _, r in li.iterrows():
        assert r["violated"] and all(r[c] > 0 for c in r["violated"].split(", "))
    summ = P.constraint_summary(t, tiny_problem.constraint_names)
    np.testing.assert_allclose(summ["share_violating"], (ev.G > 0).mean(axis=0))


def test_old_list_constraints_format(tiny_problem):
    """Constraints stored by a sampler's constraints_func (a list) are read by position."""
    st = optuna.create_study(directions=["minimize"] * 4)
    X = tiny_problem.space.base_vector()[None]
    ev = tiny_problem.evaluate(X, [[1]])
    params = dict(zip(tiny_problem.space.names, X[0]))
    params["hamstring.size"] = "20mm"
    from .helpers import distributions
    tr = optuna.trial.create_trial(params=params, distributions=distributions(tiny_problem.space),
                                   values=list(ev.F[0]), system_attrs={"constraints": list(ev.G[0])})
    st.add_trial(tr)
    t = P.trials_table(st, tiny_problem)
    np.testing.assert_allclose(t[list(tiny_problem.constraint_names)].to_numpy()[0], ev.G[0])
    assert "generation" not in t
