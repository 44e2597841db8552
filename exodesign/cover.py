"""Covering a height grid with the fewest pieces: pure combinatorics on feasibility tables.

Tables are boolean arrays [G, n, n] over G candidate geometries and n grid points (the upper
triangle, i ≤ j, is the interval [i, j] of grid points). A raw table T says whether geometry g
is feasible on the wearers of [i, j]; the *servable* table F (:func:`servable`) says whether
some raw-feasible interval [a, b] ⊇ [i, j] exists — its lengths serve the sub-interval — and
is downward closed by construction.

For a downward-closed family the greedy rule — from the lowest uncovered grid point p take the
piece [p, R(p)] with R(p) = max_g max{j : F[g, p, j]} (:func:`reach`) — is a minimum cover
(proof in ``docs/sweep_sizes.md``); :func:`brute_force_cover` enumerates subsets (the tests'
reference). The feasibility tables of real geometries are built in :mod:`exodesign.sizes`.
"""
from __future__ import annotations

from itertools import combinations

import numpy as np


def servable(T) -> np.ndarray:
    """F [G, n, n] from a raw table T [G, n, n] (upper triangle, i ≤ j): [i, j] is servable when
    some raw-feasible interval [a, b] ⊇ [i, j] exists (its LP lengths serve the sub-interval)."""
    T = np.asarray(T, dtype=bool)
    G, n, _ = T.shape
    F = np.zeros_like(T)
    for L in range(n - 1, -1, -1):
        for i in range(n - L):
            j = i + L
            f = T[:, i, j].copy()
            if i > 0:
                f |= F[:, i - 1, j]
            if j < n - 1:
                f |= F[:, i, j + 1]
            F[:, i, j] = f
    return F


def downward_closure(T) -> np.ndarray:
    """The largest downward-closed table inside T: [i, j] counts only if every sub-interval does
    (``F[g,i,j] = T[g,i,j] ∧ F[g,i+1,j] ∧ F[g,i,j−1]``; a reference for tests)."""
    T = np.asarray(T, dtype=bool)
    G, n, _ = T.shape
    F = np.zeros_like(T)
    for L in range(n):
        for i in range(n - L):
            j = i + L
            F[:, i, j] = T[:, i, j] if L == 0 else T[:, i, j] & F[:, i + 1, j] & F[:, i, j - 1]
    return F


def certificate(T, g: int, i: int, j: int) -> tuple | None:
    """The tightest raw-feasible interval (a, b) ⊇ (i, j) of geometry g (shortest, then lowest a)."""
    T = np.asarray(T, dtype=bool)
    n = T.shape[1]
    best = None
    for a in range(i, -1, -1):
        for b in range(j, n):
            if T[g, a, b] and (best is None or (b - a, a) < (best[1] - best[0], best[0])):
                best = (a, b)
                break
    return best


def is_downward_closed(F) -> bool:
    F = np.asarray(F, dtype=bool)
    return bool(np.array_equal(F, downward_closure(F)))


def reach(F) -> np.ndarray:
    """R [G, n]: the highest grid index j with F[g, p, j] (−1 if geometry g cannot serve p)."""
    F = np.asarray(F, dtype=bool)
    G, n, _ = F.shape
    idx = np.arange(n)
    return np.where(F.any(axis=2), np.where(F, idx[None, None, :], -1).max(axis=2), -1)


def greedy_cover(F, tie_break=None) -> tuple[list, list]:
    """Minimum cover of the grid points 0 … n−1 by feasible pieces of a downward-closed F [G, n, n].

    Returns (pieces, uncovered): pieces [(g, i, j)] in height order, uncovered grid points (no
    geometry serves them alone). ``tie_break(candidates, i, j) -> g`` picks among geometries
    that reach equally far (default: the first).
    """
    F = np.asarray(F, dtype=bool)
    G, n, _ = F.shape
    R = reach(F)
    pieces, uncovered = [], []
    p = 0
    while p < n:
        best = int(R[:, p].max()) if G else -1
        if best < p:
            uncovered.append(p)
            p += 1
            continue
        cands = [int(g) for g in np.flatnonzero(R[:, p] == best)]
        g = cands[0] if (tie_break is None or len(cands) == 1) else int(tie_break(cands, p, best))
        pieces.append((g, p, best))
        p = best + 1
    return pieces, uncovered


def brute_force_cover(F, max_pieces: int | None = None) -> tuple[int, list]:
    """The fewest pieces covering every coverable grid point, by exhaustive search (reference).

    Every feasible piece (g, i, j) of F (need not be monotone) is a candidate; subsets of
    k = 0, 1, 2, … pieces are tried in turn until one covers every grid point that some piece
    contains (pieces with the same coverage are merged, which changes no count). Exponential:
    small grids only. Returns (count, one optimal list of (g, i, j)).
    """
    F = np.asarray(F, dtype=bool)
    G, n, _ = F.shape
    masks: dict[int, tuple[int, int, int]] = {}
    for g in range(G):
        for i in range(n):
            for j in range(i, n):
                if F[g, i, j]:
                    masks.setdefault(sum(1 << q for q in range(i, j + 1)), (g, i, j))
    coverable = 0                  # every grid point some feasible piece contains
    for m in masks:
        coverable |= m
    items = list(masks.items())
    limit = len(items) if max_pieces is None else max_pieces
    for k in range(0, limit + 1):
        for combo in combinations(items, k):
            cov = 0
            for m, _ in combo:
                cov |= m
            if cov & coverable == coverable:
                return k, sorted((p for _, p in combo), key=lambda t: (t[1], t[2]))
    raise ValueError("no cover within max_pieces")
