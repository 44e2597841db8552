"""Known optimum (a): the sizing LP solved by cvxpy equals the closed form on random geometries."""
from __future__ import annotations

import numpy as np
import pytest

from exodesign.kinematics import peaks
from exodesign.sizing import SizingLimits, size_closed_form, size_cvxpy

from ..conftest import random_design

pytestmark = pytest.mark.fast


@pytest.fixture(scope="module")
def extremes(population):
    """Path-length extremes of 12 random geometries over 8 walkers and 8 runners [B, 16, 6]."""
    rng = np.random.default_rng(11)
    designs = [random_design(rng) for _ in range(12)]
    out = []
    for g in ("walking", "running"):
        gs = population.gait(g)
        gs = gs.select(subject_ids=list(gs.subjects["subject_id"][::6][:8]))
        out.append(peaks(designs, gs))
    cat = lambda f: np.concatenate([getattr(p, f) for p in out], axis=1)  # noqa: E731
    return cat("path_length_max"), cat("path_length_min"), cat("path_length_standing")


LIMITS = {
    "catalogue_20mm": dict(max_contraction=0.25, max_stretch=0.04),
    "packaging": dict(max_contraction=0.20, max_stretch=0.03, rest_length_min=0.08, rest_length_max=0.45,
                      tendon_min=0.01, tendon_max=0.35),
    "tight_tendons": dict(max_contraction=0.25, max_stretch=0.05, tendon_min=0.02, tendon_max=0.08),
}


@pytest.mark.parametrize("tendon", ["per_subject", "shared", "standing"])
@pytest.mark.parametrize("limits", list(LIMITS))
def test_lp_equals_closed_form(extremes, tendon, limits):
    Lmax, Lmin, L0 = extremes
    lim = SizingLimits.make(**LIMITS[limits])
    closed = size_closed_form(Lmax, Lmin, lim, tendon=tendon, path_length_standing=L0)
    lp = size_cvxpy(Lmax, Lmin, lim, tendon=tendon, path_length_standing=L0)
    lp_ok = np.isfinite(lp.rest_length)                 # [B, 6]: each muscle is its own LP
    # the same muscles are feasible, and where they are the optimal rest lengths agree
    np.testing.assert_array_equal(closed.feasible, lp_ok)
    assert lp_ok.sum() >= 5, "the case must have feasible geometries to compare"
    np.testing.assert_allclose(lp.rest_length[lp_ok], closed.rest_length[lp_ok], rtol=0, atol=1e-9)


def test_one_subject_optimum_is_stroke_over_range(extremes):
    """For one subject without packaging bounds: l0 = (Lmax − Lmin)/(κ + s)."""
    Lmax, Lmin, _ = extremes
    Lmax, Lmin = Lmax[:, :1], Lmin[:, :1]
    lim = SizingLimits.make(0.25, 0.04, tendon_min=-np.inf)   # no packaging bound at all
    expected = (Lmax[:, 0] - Lmin[:, 0]) / 0.29
    np.testing.assert_allclose(size_closed_form(Lmax, Lmin, lim).rest_length, expected, rtol=1e-15)
    np.testing.assert_allclose(size_cvxpy(Lmax, Lmin, lim).rest_length, expected, rtol=0, atol=1e-9)


@pytest.mark.parametrize("tendon", ["per_subject", "shared", "standing"])
def test_sized_lengths_meet_every_limit(extremes, tendon):
    Lmax, Lmin, L0 = extremes
    lim = SizingLimits.make(**LIMITS["packaging"])
    sz = size_closed_form(Lmax, Lmin, lim, tendon=tendon, path_length_standing=L0)
    ok = np.broadcast_to(sz.feasible[:, None, :], Lmax.shape)     # [B, S, 6]
    assert ok.any()
    l0 = np.broadcast_to(sz.rest_length[:, None, :], Lmax.shape)
    lt = sz.tendon_length
    stretch = (Lmax - lt - l0) / l0
    contraction = (l0 - (Lmin - lt)) / l0
    assert np.all(stretch[ok] <= 0.03 + 1e-12) and np.all(contraction[ok] <= 0.20 + 1e-12)
    assert np.all(lt[ok] >= 0.01 - 1e-12) and np.all(lt[ok] <= 0.35 + 1e-12)
    assert np.all((l0[ok] >= 0.08 - 1e-12) & (l0[ok] <= 0.45 + 1e-12))
    if tendon == "standing":
        eps0 = sz.standing_length_change[:, None, :]
        np.testing.assert_allclose(lt[ok], (L0 - l0 * (1 + eps0))[ok], atol=1e-15)
