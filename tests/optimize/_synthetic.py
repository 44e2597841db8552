"""A tiny problem with the Problem interface (fast; no gait data): ZDT1-like, two constraints."""
from __future__ import annotations

import os
import time
from dataclasses import dataclass

import numpy as np


class SyntheticSpace:
    def __init__(self, n_var=4, sizes=False):
        self.names = [f"m{i}.origin.along" for i in range(n_var)]
        self.bounds = np.array([[0.0, 1.0]] * n_var)
        self.size_choices = [(0, ("10mm", "20mm", "40mm")), (3, ("20mm", "40mm"))] if sizes else []
        self.size_names = [f"m{i}.size" for i, _ in self.size_choices]


@dataclass(frozen=True)
class SyntheticEvaluation:
    F: np.ndarray
    G: np.ndarray
    objective_names: tuple
    constraint_names: tuple
    rest_length: np.ndarray

    @property
    def feasible(self):
        return np.all(self.G <= 0, axis=1)

    @property
    def total_violation(self):
        return np.clip(self.G, 0, None).sum(axis=1)


class SyntheticProblem:
    """F1 = x0, F2 = g (1 − sqrt(x0/g)) (ZDT1, minimised); feasible iff x1 ≤ 0.7 and x0 ≥ 0.05.

    ``delay_s`` sleeps per evaluate call; ``nan_share`` makes designs with x2 < nan_share NaN.
    ``hang_flag``: the first process whose call number exceeds ``hang_after`` creates this file
    (exclusively), writes its pid into it and then sleeps until it is killed — a worker that is
    provably alive and mid-generation when a test kills it.
    """

    def __init__(self, n_var=4, n_obj=2, sizes=False, delay_s=0.0, nan_share=0.0, hang_flag=None, hang_after=0):
        self.space = SyntheticSpace(n_var, sizes)
        self.objective_names = ("walking_velocity", "running_velocity")[:n_obj]
        self.constraint_names = ("limit.x1", "limit.x0")
        self.delay_s = delay_s
        self.nan_share = nan_share
        self.hang_flag = hang_flag
        self.hang_after = hang_after
        self.calls = []          # (B, size_index) of each call

    def evaluate(self, X, size_index=None):
        X = np.atleast_2d(np.asarray(X, float))
        B = X.shape[0]
        self.calls.append((B, None if size_index is None else np.array(size_index)))
        if self.hang_flag is not None and len(self.calls) > self.hang_after:
            self._maybe_hang()
        if self.delay_s:
            time.sleep(self.delay_s)
        g = 1.0 + 9.0 * X[:, 1:].mean(axis=1)
        f1 = X[:, 0]
        f2 = g * (1.0 - np.sqrt(np.clip(f1 / g, 0, None)))
        if size_index is not None and len(self.space.size_choices):
            f2 = f2 + 0.01 * np.asarray(size_index).sum(axis=1)
        F = np.stack([f1, f2], axis=1)[:, : len(self.objective_names)]
        if len(self.objective_names) == 1:
            F = (f1 + f2)[:, None]
        if self.nan_share:
            F[X[:, 2] < self.nan_share] = np.nan
        G = np.stack([X[:, 1] - 0.7, 0.05 - X[:, 0]], axis=1)
        rest = np.repeat(0.2 + 0.1 * X[:, :1], 6, axis=1)
        return SyntheticEvaluation(F, G, self.objective_names, self.constraint_names, rest)

    def _maybe_hang(self):
        try:
            fd = os.open(self.hang_flag, os.O_CREAT | os.O_EXCL | os.O_WRONLY)
        except FileExistsError:
            return
        os.write(fd, f"{os.getpid()}\n".encode())
        os.fsync(fd)
        os.close(fd)
        while True:
            time.sleep(3600)


def synthetic_study(name="t", population_size=10, trials=40, seed=1, algorithm="nsga2", objectives=None,
                    time_budget_s=None, storage=None, deterministic=False, operators="exodesign"):
    from exodesign.study import study_from_dict

    d = {"name": name, "design_space": {"variables": [{"delta_m": [-0.03, 0.03]}]},
         "optimizer": {"algorithm": algorithm, "population_size": population_size, "trials": trials,
                       "seed": seed, "time_budget_s": time_budget_s, "deterministic": deterministic,
                       "operators": operators}}
    if objectives is not None:
        d["objectives"] = objectives
    if storage is not None:
        d["storage"] = storage
    return study_from_dict(d)
