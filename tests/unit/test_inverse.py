"""Joint angles from muscle lengths: round trips in every configuration, ambiguity reported."""
from __future__ import annotations

import numpy as np
import pytest

from exodesign.inverse import CONFIGURATIONS, JOINT_RANGES_DEG, all_configurations, joint_angles
from exodesign.kinematics import evaluate

from ..conftest import random_design

pytestmark = pytest.mark.fast

JOINTS = ("hip", "knee", "ankle")


def _random_angles(rng, n):
    lo = np.radians([JOINT_RANGES_DEG[j][0] for j in JOINTS])
    hi = np.radians([JOINT_RANGES_DEG[j][1] for j in JOINTS])
    return rng.uniform(lo, hi, (1, n, 3))


@pytest.mark.parametrize("which", ["paper", "random0", "random1"])
def test_round_trip_in_every_configuration(paper, which):
    rng = np.random.default_rng(7)
    design = paper if which == "paper" else random_design(np.random.default_rng(int(which[-1])))
    q = _random_angles(rng, 3000)
    H = 1.74
    lengths = evaluate(design, q, np.zeros_like(q), [H]).muscle_length[0, 0]
    results = all_configurations(design, H, lengths)
    assert set(results) == set(CONFIGURATIONS)
    for cfg, r in results.items():
        unamb = ~r.ambiguous & ~r.unreachable
        assert unamb.sum() > 0
        err = np.abs(r.angles - q[0])[unamb]
        assert err.max() <= 1e-9, (cfg, err.max())
        # ambiguous samples are NaN (not guessed) and list the true angle among the candidates
        assert np.all(np.isnan(r.angles[r.ambiguous]))
        cand = r.candidates[r.ambiguous]
        truth = np.broadcast_to(q[0][..., None], r.candidates.shape)[r.ambiguous]
        assert np.all(np.nanmin(np.abs(cand - truth), axis=-1) <= 1e-9)


def test_round_trip_on_real_cycles_with_continuity(population, paper):
    for gait in ("walking", "running"):
        gs = population.gait(gait)
        for s in range(0, gs.n_subjects, 9):
            q = np.asarray(gs.angles)[s]
            H = float(np.asarray(gs.height_m)[s])
            lengths = evaluate(paper, q[None], np.zeros_like(q)[None], [H]).muscle_length[0, 0]
            for cfg in CONFIGURATIONS:
                r = joint_angles(paper, H, lengths[:, np.array(cfg) - 1], cfg, continuity=True)
                ok = ~np.isnan(r.angles)
                assert np.abs(r.angles - q)[ok & ~r.resolved_by_continuity].max(initial=0) <= 1e-9
                # a sample that only continuity decided may still be wrong: it is flagged as such
                assert np.all(r.ambiguous[r.resolved_by_continuity])


def test_unreachable_length_gives_nan(paper):
    r = joint_angles(paper, 1.7, np.array([[10.0, 10.0, 10.0]]), (1, 3, 5))
    assert np.all(np.isnan(r.angles)) and np.all(r.unreachable)


def test_bad_configuration_is_refused(paper):
    with pytest.raises(ValueError):
        joint_angles(paper, 1.7, np.zeros((1, 3)), (1, 2, 5))


def test_height_in_centimetres_is_refused():
    from exodesign.presets import paper_design

    with pytest.raises(ValueError, match="centimetres given"):
        joint_angles(paper_design(), 175.0, np.full((1, 3), 0.3))
