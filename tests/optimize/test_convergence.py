"""fronts.convergence: the verdict a run's report and last line give on its hypervolume."""
from __future__ import annotations

import numpy as np
import pytest

from exodesign.optimize.fronts import SETTLED, WINDOW, ReferenceFront, convergence

pytestmark = pytest.mark.fast

REF_POINT = np.array([2.0, 4.0, 1e-3])
FRONT = ReferenceFront(study="t", digest="x", objectives=("a", "b", "c"), reference_point=REF_POINT,
                       points=np.array([[0.26, 0.39, 3.3e-4]]), trials=10, command="test")


def _run(share: float, growth: float):
    """A final front of one point with ``share`` of FRONT's hypervolume (the first objective moved),
    after a history whose last WINDOW generations grew by ``growth``."""
    p = FRONT.points[0].copy()
    p[0] = REF_POINT[0] - share * (REF_POINT[0] - p[0])
    hv_end = 1.0
    history = [hv_end * (1 - growth)] * (WINDOW + 1) + [hv_end]
    history = history[-(WINDOW + 1):]
    return convergence(history, FRONT, final_points=p[None], reference_point=REF_POINT)


def test_at_the_reference_front_it_is_converged():
    c = _run(0.995, 0.0)
    assert c.converged and c.share == pytest.approx(0.995)
    assert c.sentence() == "99.5 % of the reference front's hypervolume (converged)"


def test_short_of_it_and_still_growing_more_trials_are_asked():
    c = _run(0.90, 0.05)
    assert not c.converged and c.growth == pytest.approx(0.05)
    assert c.sentence() == "90.0 % of the reference front's hypervolume (not converged: raise `optimizer.trials`)"


def test_short_of_it_and_settled_other_seeds_are_asked():
    c = _run(0.96, SETTLED / 2)
    assert not c.converged and c.growth < SETTLED
    s = c.sentence()
    assert s.startswith("96.0 % of the reference front's hypervolume (not converged, and it grew 0.05 % over the "
                        f"last {WINDOW} generations: a local front")
    assert "other seeds (`--seed N`)" in s
