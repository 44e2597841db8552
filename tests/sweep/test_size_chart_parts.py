"""The size chart computed in parts gives the numbers of one whole computation: the fit draws' path
lengths taken group by group, and table rows computed before the chart (``known``)."""
from __future__ import annotations

import numpy as np
import pytest

from exodesign.kinematics import shared_peaks
from exodesign.optimize.setup import build_problem
from exodesign.robustness import draw_path_lengths
from exodesign.sizes import GroupDraws, chart_rows, height_groups, problem_on, size_chart
from exodesign.study import study_from_dict

from .conftest import STUDY

pytestmark = pytest.mark.fast

ROBUST = {**STUDY, "name": "tiny-sweep-robust",
          "robustness": {"draws": 8, "attachment_mm": 5.0, "pelvic_tilt_deg": 2.0, "segment_scale_sd": 0.02,
                         "share": 0.75}}
GRID = np.round(np.arange(1.55, 1.96, 0.1), 3)          # 5 heights


@pytest.fixture(scope="module")
def robust_problem():
    return build_problem(study_from_dict(ROBUST), ".")


@pytest.fixture(scope="module")
def candidates(robust_problem):
    rng = np.random.default_rng(4)
    b = robust_problem.space.bounds
    return np.vstack([robust_problem.space.base_vector()] + [rng.uniform(b[:, 0], b[:, 1]) for _ in range(3)])


def test_group_draws_are_the_lengths_of_the_whole_interval(robust_problem, candidates):
    pr = robust_problem
    groups = height_groups({g: gd.gaitset for g, gd in pr.gaits.items()}, GRID)
    draws = GroupDraws(pr, groups)
    # rows in order, a subset, a reordering with a repeated row: each against one call on the interval
    cases = (([0, 1, 2, 3], (0, 0)), ([0, 1, 2, 3], (1, 3)), ([2], (0, 4)), ([3, 1, 3, 0], (2, 4)))
    with shared_peaks():
        for rows, (i, j) in cases:
            pb = problem_on(pr, groups[i:j + 1], draws)
            batch = pr.space.to_batch(candidates[rows])
            prepared = [pb.gaits[g].prepared for g in pb.gaits]
            got = pb.drawn_path_lengths(batch, prepared)
            want = draw_path_lengths(batch, pr.fit_draws, pr.points, prepared)
            for a, b in zip(got, want):
                assert a.shape == b.shape and np.array_equal(a, b)
        # one call per group and gait with rows not yet seen: group 0, groups 1, 2, 3 (all rows), group 4
        # (row 2), group 4 again (rows 3, 1, 0)
        assert draws.kernel_calls == 6 * len(pr.gaits)
        for rows, (i, j) in cases:
            problem_on(pr, groups[i:j + 1], draws).drawn_path_lengths(pr.space.to_batch(candidates[rows]), [])
        assert draws.kernel_calls == 6 * len(pr.gaits), "asked again: nothing computed again"


def test_group_draws_change_no_evaluation(robust_problem, candidates):
    pr = robust_problem
    groups = height_groups({g: gd.gaitset for g, gd in pr.gaits.items()}, GRID)
    draws = GroupDraws(pr, groups)
    with shared_peaks():
        for i, j in ((0, 1), (1, 4), (3, 3)):
            a = problem_on(pr, groups[i:j + 1], draws).evaluate(candidates)
            b = problem_on(pr, groups[i:j + 1]).evaluate(candidates)
            assert np.array_equal(a.G, b.G) and np.array_equal(a.F, b.F)
            assert np.array_equal(a.rest_length, b.rest_length)
            assert np.array_equal(a.standing_length_change, b.standing_length_change)


def _same_chart(a, b):
    assert np.array_equal(a.raw, b.raw) and np.array_equal(a.evaluated, b.evaluated)
    assert np.array_equal(a.feasible, b.feasible)
    assert a.table().equals(b.table())
    assert [s.design for s in a.sizes] == [s.design for s in b.sizes]
    assert [(s.lower, s.upper) for s in a.sizes] == [(s.lower, s.upper) for s in b.sizes]


def test_known_rows_give_the_chart_of_one_computation(robust_problem, candidates):
    pr = robust_problem
    whole = size_chart(pr, candidates, GRID, prefer="order")
    assert whole.sizes, "the case charts at least one size"
    known = chart_rows(pr, candidates[1:], GRID)
    assert np.array_equal(known.raw, whole.raw[1:]) and np.array_equal(known.evaluated, whole.evaluated[1:])
    parts = size_chart(pr, candidates, GRID, prefer="order", known=known)
    _same_chart(parts, whole)
    # rows known for other geometries are not used
    other = chart_rows(pr, candidates[1:] + 1e-3, GRID)
    _same_chart(size_chart(pr, candidates, GRID, prefer="order", known=other), whole)


def test_known_rows_of_another_setting_are_refused(robust_problem, candidates):
    known = chart_rows(robust_problem, candidates[1:], GRID)
    with pytest.raises(ValueError, match="another problem or chart setting"):
        size_chart(robust_problem, candidates, GRID, mode="binned", known=known)
