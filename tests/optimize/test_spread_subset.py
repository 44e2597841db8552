"""pareto.spread_subset: which Pareto designs a results page embeds when the set is large."""
from __future__ import annotations

import numpy as np
import pytest

from exodesign.optimize.pareto import spread_subset

pytestmark = pytest.mark.fast


def _front(n: int, seed: int = 0) -> np.ndarray:
    """n points of a 3-objective linear front (minimised), in random order."""
    w = np.random.default_rng(seed).dirichlet(np.ones(3), size=n)
    return w * np.array([0.3, 0.4, 3e-4]) + np.array([0.25, 0.38, 3.3e-4])


def test_a_small_front_is_kept_whole():
    F = _front(7)
    np.testing.assert_array_equal(spread_subset(F, 7), np.arange(7))
    np.testing.assert_array_equal(spread_subset(F, 40, first=[3]), np.arange(7))


def test_the_subset_keeps_the_first_rows_and_each_objectives_best():
    F = _front(300, seed=1)
    rows = spread_subset(F, 25, first=[17, 123])
    assert len(rows) == 25 == len(set(rows.tolist())) and np.all(np.diff(rows) > 0)
    assert {17, 123} <= set(rows.tolist())
    assert set(np.argmin(F, axis=0).tolist()) <= set(rows.tolist())
    np.testing.assert_array_equal(rows, spread_subset(F, 25, first=[17, 123]))      # deterministic


def test_the_subset_covers_the_front_better_than_its_first_rows():
    """Farthest-point sampling: every point of the front lies closer (in objectives scaled to
    [0, 1]) to the subset than to the same number of rows taken in order."""
    F = _front(400, seed=2)
    Z = (F - F.min(0)) / (F.max(0) - F.min(0))

    def coverage(rows):
        return float(np.max(np.min(np.linalg.norm(Z[:, None] - Z[rows][None], axis=2), axis=1)))

    rows = spread_subset(F, 30)
    assert coverage(rows) < 0.5 * coverage(np.arange(30))


def test_flat_objectives_and_out_of_range_first_rows_are_harmless():
    F = np.column_stack([np.linspace(0, 1, 50), np.full(50, 2.0)])     # the second objective is constant
    rows = spread_subset(F, 5, first=[-1, 99, 10])
    assert len(rows) == 5 and 10 in rows and 0 in rows
