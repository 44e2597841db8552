"""Evaluate one design on a population: kinematics per gait, tables and limit checks (no I/O)."""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import pandas as pd

from .actuators import get_size
from .geometry import Design
from .kinematics import Kinematics, evaluate
from .report.tables import kinematics_table, population_table, summary_table


def muscle_limits(design: Design) -> dict:
    """Contraction and stretch limits [6] (fractions) of each muscle's catalogue size.

    Muscles without a size get NaN limits (no check).
    """
    kmax, smax = np.full(6, np.nan), np.full(6, np.nan)
    for i, m in enumerate(design.muscles):
        if m.size is not None:
            s = get_size(m.size)
            kmax[i], smax[i] = s.max_contraction, s.max_stretch
    return {"max_contraction": kmax, "max_stretch": smax}


@dataclass(frozen=True)
class GaitResult:
    """Kinematics of one design on one gait (B = 1)."""

    gait_name: str
    gait: object          # GaitSet
    kinematics: Kinematics


@dataclass(frozen=True)
class EvaluationResult:
    """One design evaluated on one or more gaits."""

    design: Design
    gaits: dict = field(default_factory=dict)   # name → GaitResult

    def samples(self) -> pd.DataFrame:
        """Tidy per-sample table over all gaits (see ``kinematics_table``)."""
        return pd.concat([kinematics_table(r.kinematics, r.gait, g) for g, r in self.gaits.items()],
                         ignore_index=True)

    def summary(self) -> pd.DataFrame:
        """Peaks per subject × gait × muscle, with the catalogue limits and ``within_limits``."""
        lim = muscle_limits(self.design)
        return pd.concat([summary_table(r.kinematics, r.gait, g, limits=lim) for g, r in self.gaits.items()],
                         ignore_index=True)

    def population_summary(self) -> pd.DataFrame:
        """Mean ± SD over subjects of each muscle's peaks, per gait."""
        return population_table(self.summary())


def evaluate_design(design: Design, gaitsets) -> EvaluationResult:
    """Kinematics of ``design`` on each gait: ``gaitsets`` a dict name → GaitSet, a Population or
    one GaitSet (named by its gait)."""
    if hasattr(gaitsets, "gaits") and hasattr(gaitsets, "gait"):          # a Population
        gaitsets = {g: gaitsets.gait(g) for g in gaitsets.gaits}
    elif hasattr(gaitsets, "angles") and hasattr(gaitsets, "gait"):       # one GaitSet
        gaitsets = {gaitsets.gait: gaitsets}
    if not isinstance(gaitsets, dict) or not gaitsets:
        raise TypeError("gaitsets must be a Population, a GaitSet or a non-empty dict name -> GaitSet")
    return EvaluationResult(design, {g: GaitResult(g, gs, evaluate(design, gs)) for g, gs in gaitsets.items()})
