"""The interval cover behind the size chart: greedy against exhaustive search on synthetic tables."""
from __future__ import annotations

import numpy as np
import pytest

from exodesign.cover import (brute_force_cover, certificate, downward_closure, greedy_cover, is_downward_closed, reach,
                             servable)

pytestmark = pytest.mark.fast


def random_closed_table(rng, G: int, n: int, p_none: float = 0.15) -> np.ndarray:
    """F [G, n, n] obeying monotonicity: each geometry serves the sub-intervals of a few random
    maximal intervals (so some points may be served by nobody)."""
    F = np.zeros((G, n, n), dtype=bool)
    for g in range(G):
        for _ in range(int(rng.integers(0, 4))):
            i = int(rng.integers(0, n))
            j = int(rng.integers(i, n))
            if rng.random() < p_none:
                continue
            for a in range(i, j + 1):
                F[g, a, a:j + 1] = True
    return F


def check_cover(F, pieces, uncovered):
    n = F.shape[1]
    covered = np.zeros(n, dtype=bool)
    for g, i, j in pieces:
        assert F[g, i, j], (g, i, j)
        assert not covered[i:j + 1].any(), "greedy pieces do not overlap"
        covered[i:j + 1] = True
    coverable = F.diagonal(axis1=1, axis2=2).any(axis=0)
    assert np.array_equal(covered, coverable)
    assert sorted(uncovered) == [int(p) for p in np.flatnonzero(~coverable)]


@pytest.mark.parametrize("seed", range(300))
def test_greedy_equals_brute_force_on_random_monotone_tables(seed):
    rng = np.random.default_rng(seed)
    G, n = int(rng.integers(1, 4)), int(rng.integers(1, 8))
    F = random_closed_table(rng, G, n)
    assert is_downward_closed(F)
    pieces, uncovered = greedy_cover(F)
    check_cover(F, pieces, uncovered)
    k, best = brute_force_cover(F)
    assert len(pieces) == k
    for g, i, j in best:
        assert F[g, i, j]


@pytest.mark.parametrize("seed", range(100))
def test_on_random_raw_tables_the_cover_of_the_servable_table_is_the_exact_minimum(seed):
    """Raw tables need not be monotone (the torque check); pieces inside a raw-feasible interval are
    servable with its lengths, and the greedy over them equals exhaustive search over raw pieces."""
    rng = np.random.default_rng(1000 + seed)
    G, n = int(rng.integers(1, 4)), int(rng.integers(1, 7))
    T = np.triu(rng.random((G, n, n)) < rng.uniform(0.05, 0.6))
    F = servable(T)
    assert is_downward_closed(F)
    assert not (T & ~F).any(), "servable only adds intervals"
    assert np.array_equal(servable(F), F)
    for g, i, j in zip(*np.nonzero(F)):
        a, b = certificate(T, g, i, j)
        assert a <= i <= j <= b and T[g, a, b]
    pieces, uncovered = greedy_cover(F)
    check_cover(F, pieces, uncovered)
    assert len(pieces) == brute_force_cover(F)[0] == brute_force_cover(T)[0]
    # the intersection closure is never better (it drops pieces)
    assert len(greedy_cover(downward_closure(T))[0]) + len(greedy_cover(downward_closure(T))[1]) >= len(pieces)


def test_a_hand_made_case():
    # 5 heights; geometry 0 serves 0–2, geometry 1 serves 1–4, nobody alone covers everything
    F = np.zeros((2, 5, 5), dtype=bool)
    for a in range(0, 3):
        F[0, a, a:3] = True
    for a in range(1, 5):
        F[1, a, a:5] = True
    pieces, uncovered = greedy_cover(F)
    assert pieces == [(0, 0, 2), (1, 3, 4)] and uncovered == []
    assert brute_force_cover(F)[0] == 2
    assert reach(F)[:, 0].tolist() == [2, -1] and reach(F)[:, 1].tolist() == [2, 4]


def test_uncovered_points_split_the_cover():
    F = np.zeros((1, 5, 5), dtype=bool)
    for a in (0, 1):
        F[0, a, a:2] = True
    for a in (3, 4):
        F[0, a, a:5] = True
    pieces, uncovered = greedy_cover(F)
    assert pieces == [(0, 0, 1), (0, 3, 4)] and uncovered == [2]
    assert brute_force_cover(F)[0] == 2


def test_tie_break_is_used_only_among_equal_reach():
    F = np.zeros((3, 3, 3), dtype=bool)
    F[:, 0, 0] = F[:, 1, 1] = F[:, 2, 2] = True
    F[1, 0, :] = F[2, 0, :] = True
    F[1, 1, 1:] = F[2, 1, 1:] = True
    seen = []
    pieces, _ = greedy_cover(F, tie_break=lambda c, i, j: (seen.append((tuple(c), i, j)), c[-1])[1])
    assert pieces == [(2, 0, 2)]
    assert seen == [((1, 2), 0, 2)]


def test_a_long_feasible_interval_certifies_its_sub_intervals():
    T = np.zeros((2, 3, 3), dtype=bool)
    T[0, 0, 0] = True                # geometry 0 serves only the first height...
    T[1, 0, 2] = True                # geometry 1 serves all three together, but none alone (torque)
    F = servable(T)
    assert F[1].sum() == 6 and certificate(T, 1, 1, 1) == (0, 2)
    assert greedy_cover(F) == ([(1, 0, 2)], [])
    assert greedy_cover(downward_closure(T))[1] == [1, 2]     # the intersection closure would lose them
