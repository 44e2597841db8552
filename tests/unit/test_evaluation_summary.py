"""The evaluation summary's ``within_limits``: both McKibben limits kept and the wearer fits."""
from __future__ import annotations

import pytest

from exodesign.evaluation import evaluate_design
from exodesign.gait import load_population
from exodesign.presets import paper_design
from exodesign.sizing import LIMIT_TOLERANCE

pytestmark = pytest.mark.fast


def test_a_negative_tendon_is_not_within_limits():
    """The paper preset on the shipped children: some get a negative tendon (the muscle longer than
    the whole path standing) — those rows are not within limits, whatever the strains say."""
    s = evaluate_design(paper_design(), {"walking": load_population("all").gait("walking")}).summary()
    negative = s.tendon_length_m < 0
    assert negative.any() and not s.within_limits[negative].any()
    ok = ((s.max_contraction <= s.contraction_limit + LIMIT_TOLERANCE)
          & (s.max_stretch <= s.stretch_limit + LIMIT_TOLERANCE))
    assert (s.within_limits == (ok & ~negative)).all()


def test_evaluate_design_takes_a_population_a_gaitset_or_a_dict():
    pop = load_population("default")
    d = paper_design()
    whole = evaluate_design(d, pop)
    assert list(whole.gaits) == ["walking", "running"]
    one = evaluate_design(d, pop.gait("running"))
    assert list(one.gaits) == ["running"]
    assert (one.gaits["running"].kinematics.velocity == whole.gaits["running"].kinematics.velocity).all()
    same = evaluate_design(d, {"running": pop.gait("running")})
    assert (same.gaits["running"].kinematics.path_length == one.gaits["running"].kinematics.path_length).all()
