"""Local polishing of Pareto designs with scipy (derivative-free, constrained).

The genetic search ends with designs that are good but not locally optimal. For a Pareto design
x0 and each objective k in turn, ``scipy.optimize.minimize(method="COBYLA")`` solves the
ε-constraint problem

    minimise F_k(x)  subject to  F_j(x) ≤ F_j(x0) (j ≠ k),  G(x) ≤ 0,  low ≤ x ≤ high,

starting at x0, so a polished design dominates or equals its start. COBYLA needs no gradients
(the objectives are maxima over subjects and samples, not smooth) and honours inequality
constraints; bounds are passed as constraints too. Each evaluation is one ``Problem.evaluate``
call on a single design, with numba's parallel kernels on one thread (:func:`one_thread`): a
single design's kernels are too small to share between threads, whose start and wait then cost
more than the work (the numbers are the same on any number of threads).
"""
from __future__ import annotations

from contextlib import contextmanager
from dataclasses import dataclass

import numpy as np
from scipy.optimize import minimize


@contextmanager
def one_thread():
    """Inside this block numba's parallel kernels run on one thread (of the calling thread); the
    number of threads before is restored after."""
    try:
        import numba
        before = numba.get_num_threads()
    except (ImportError, ValueError, RuntimeError):   # no numba, or no threading layer: nothing to change
        yield
        return
    numba.set_num_threads(1)
    try:
        yield
    finally:
        numba.set_num_threads(before)


@dataclass(frozen=True)
class Polished:
    """A polished design.

    Attributes
    ----------
    x0, x : ndarray [n_var] m — start and result
    F0, F : ndarray [n_obj] — objectives of both
    feasible : bool
    evaluations : int
    dominates : bool — x is at least as good in every objective and better in one
    evaluation : the problem's Evaluation of x (B = 1)
    """

    x0: np.ndarray
    x: np.ndarray
    F0: np.ndarray
    F: np.ndarray
    feasible: bool
    evaluations: int
    dominates: bool
    evaluation: object = None


def polish(problem, x0, size_index=None, *, objective: int | None = None, max_evaluations: int = 400,
           rhobeg: float = 0.004) -> Polished:
    """Polish one design (see module docstring).

    Parameters
    ----------
    problem : Problem
    x0 : ndarray [n_var] m, a feasible design
    size_index : ndarray [n_size] or None
    objective : int or None — the objective to improve (None: each in turn, keeping the best
        dominating result)
    max_evaluations : int — per objective
    rhobeg : float [m] — COBYLA's initial step
    """
    with one_thread():
        return _polish(problem, x0, size_index, objective, max_evaluations, rhobeg)


def _polish(problem, x0, size_index, objective, max_evaluations, rhobeg) -> Polished:
    x0 = np.asarray(x0, dtype=np.float64)
    si = None if size_index is None else np.atleast_2d(size_index)
    lo, hi = problem.space.bounds[:, 0], problem.space.bounds[:, 1]
    cache = {}
    count = [0]

    def evaluation(x):
        """(F [n_obj], G [n_con], the Evaluation, the design vector evaluated) of x."""
        key = tuple(np.round(x, 15))
        if key not in cache:
            count[0] += 1
            xc = np.clip(x, lo, hi)
            e = problem.evaluate(xc[None, :], si)
            cache[key] = (e.F[0].copy(), e.G[0].copy(), e, xc)
        return cache[key]

    def ev(x):
        return evaluation(x)[:2]

    def result(x, F, feasible, dominates):
        _, _, e, xc = evaluation(x)
        return Polished(x0, x, F0, F, feasible, count[0], dominates, e if np.array_equal(xc, x) else None)

    F0, G0 = ev(x0)
    if np.any(G0 > 0):
        return result(x0, F0, False, False)
    best_x, best_F = x0, F0
    order = range(len(F0)) if objective is None else [objective]
    for k in order:
        others = [j for j in range(len(F0)) if j != k]
        scale = np.where(np.abs(F0) > 0, np.abs(F0), 1.0)
        cons = [
            {"type": "ineq", "fun": lambda x: -ev(x)[1]},                                  # G ≤ 0
            {"type": "ineq", "fun": lambda x: (best_F[others] - ev(x)[0][others]) / scale[others]},
            {"type": "ineq", "fun": lambda x: np.concatenate([x - lo, hi - x])},
        ]
        res = minimize(lambda x: ev(x)[0][k] / scale[k], best_x, method="COBYLA", constraints=cons,
                       options={"maxiter": max_evaluations, "rhobeg": rhobeg, "tol": 1e-7})
        x = np.clip(res.x, lo, hi)
        F, G = ev(x)
        if np.all(G <= 0) and np.all(F <= best_F + 1e-15) and np.any(F < best_F - 1e-15):
            best_x, best_F = x, F
    dominates = bool(np.all(best_F <= F0) and np.any(best_F < F0))
    return result(best_x, best_F, True, dominates)
