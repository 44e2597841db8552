"""``EvaluationResult.margins`` (the margins computed from the kinematics' peaks) is the table the
per-wearer summary gives (``margin_table(summary)``): every value, the worst wearers, the dtypes."""
from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from exodesign.evaluation import evaluate_design, margin_table, muscle_limits

from ..conftest import random_design

pytestmark = pytest.mark.fast


def _check(result, limits):
    want = margin_table(result.summary(limits))
    got = result.margins(limits)
    assert list(got.columns) == list(want.columns) and (got.dtypes == want.dtypes).all()
    assert got.equals(want)
    return got


def test_margins_are_those_of_the_summary(rng, population):
    gaits = {g: population.gait(g) for g in ("walking", "running")}
    for _ in range(4):
        d = random_design(rng)
        result = evaluate_design(d, gaits)
        got = _check(result, None)
        assert list(got["gait"]) == ["walking"] * 6 + ["running"] * 6 + ["all"] * 6
        lim = {"max_contraction": rng.uniform(0.1, 0.3, 6), "max_stretch": rng.uniform(0.0, 0.05, 6)}
        _check(result, lim)
        _check(evaluate_design(d, {"running": gaits["running"]}), lim)          # one gait: no "all" rows


def test_margins_of_muscles_without_a_size(rng, population):
    d = random_design(rng)
    d = replace(d, muscles=tuple(replace(m, size=None) if i % 2 else m for i, m in enumerate(d.muscles)))
    result = evaluate_design(d, {"walking": population.gait("walking")})
    got = _check(result, None)
    assert np.isnan(got["contraction_limit"].to_numpy()[1::2]).all()
    assert np.isnan(muscle_limits(d)["max_contraction"][1::2]).all()
