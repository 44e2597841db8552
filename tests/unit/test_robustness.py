"""Fit draws: displaced batches equal displaced Designs, common random numbers, an analytic share."""
from dataclasses import replace

import numpy as np
import pytest

from exodesign.anthropometry import HEIGHT_RATIOS
from exodesign.gait import load_population
from exodesign.kinematics import DesignBatch, peaks, prepare_gait
from exodesign.presets import paper_design
from exodesign.robustness import FitDraws, displace, draw_fit_errors, fit_shares, point_map

pytestmark = pytest.mark.fast

QUADRICEPS = 3


@pytest.fixture(scope="module")
def walkers():
    gs = load_population("default").gait("walking")
    return gs.select(subject_ids=gs.subject_ids[:6])


def _moved(design, draws, points, d, thigh=True, shank=True):
    """Design-level reference: every point moved with dataclasses.replace, tilt and segments too."""
    muscles = [list(m.points) for m in design.muscles]
    for p, (i, k, _chain, _idx, _seg) in enumerate(points.entries):
        a = muscles[i][k]
        muscles[i][k] = replace(a, along=a.along + draws.attachment[d, p, 0], offset=a.offset + draws.attachment[d, p, 1])
    H = design.reference_height
    for i in range(6):
        for k, a in enumerate(muscles[i]):
            # a longer thigh (shank) puts the knee (ankle) further from the thigh (shank) points of the
            # muscles that span it: the same as moving those points up by ε·ratio·H
            if thigh and i in (2, 3) and a.segment == "thigh":
                muscles[i][k] = replace(a, along=a.along - draws.thigh_scale[d] * HEIGHT_RATIOS["thigh"] * H)
            if shank and i in (4, 5) and a.segment == "shank":
                muscles[i][k] = replace(a, along=a.along - draws.shank_scale[d] * HEIGHT_RATIOS["shank"] * H)
    ms = tuple(replace(m, origin=pts[0], insertion=pts[-1], via=tuple(pts[1:-1]))
               for m, pts in zip(design.muscles, muscles))
    return replace(design, muscles=ms, pelvic_tilt=design.pelvic_tilt + draws.pelvic_tilt[d])


@pytest.mark.parametrize("mode", ["per_point", "per_cuff"])
def test_displaced_batch_equals_displaced_designs(walkers, mode):
    design = paper_design()
    pm = point_map(design)
    draws = draw_fit_errors(pm, 8, attachment_m=0.01, pelvic_tilt_rad=np.radians(3), segment_scale_sd=0.03,
                            mode=mode, seed=4)
    # at the design's reference height a Design's "height"-scaled coordinates are metres as they are,
    # as are the batch's fixed-part errors (elsewhere the errors stay absolute, the design scales)
    gait = (walkers.angles, walkers.rates, np.full(walkers.n_subjects, design.reference_height))
    got = peaks(displace(DesignBatch.from_designs([design, design]), draws, pm), *gait)
    want = peaks([_moved(design, draws, pm, d) for d in range(8)] * 2, *gait)
    for f in ("path_length_max", "path_length_min", "path_length_standing", "velocity_max_abs", "tendon_length"):
        np.testing.assert_allclose(getattr(got, f), getattr(want, f), rtol=0, atol=1e-12, err_msg=f)
    if mode == "per_cuff":       # every point of one segment moves by the same amount
        seg = np.array([e[4] for e in pm.entries])
        for s in set(seg):
            assert np.all(draws.attachment[:, seg == s, :] == draws.attachment[:, seg == s, :][:, :1, :])


def test_draws_bounded_seeded_and_shared():
    pm = point_map(paper_design())
    a = draw_fit_errors(pm, 64, attachment_m=0.01, pelvic_tilt_rad=0.05, segment_scale_sd=0.03, seed=7)
    b = draw_fit_errors(pm, 64, attachment_m=0.01, pelvic_tilt_rad=0.05, segment_scale_sd=0.03, seed=7)
    c = draw_fit_errors(pm, 64, attachment_m=0.01, pelvic_tilt_rad=0.05, segment_scale_sd=0.03, seed=8)
    np.testing.assert_array_equal(a.attachment, b.attachment)
    np.testing.assert_array_equal(a.unit, b.unit)
    assert not np.array_equal(a.attachment, c.attachment)
    assert np.abs(a.attachment).max() <= 0.01 and np.abs(a.pelvic_tilt).max() <= 0.05
    assert np.abs(a.thigh_scale).max() <= 3 * 0.03 + 1e-15
    # a balanced Sobol sample: each coordinate puts exactly one of 64 points in each 1/64 stratum
    for col in a.unit.T:
        assert sorted(np.floor(64 * col).astype(int)) == list(range(64))


def test_zero_errors_reproduce_the_nominal_design(walkers):
    design = paper_design()
    pm = point_map(design)
    draws = draw_fit_errors(pm, 4, attachment_m=0.0, seed=0)
    nominal = peaks(design, walkers)
    got = peaks(displace(DesignBatch.from_designs([design]), draws, pm), walkers)
    for f in ("path_length_max", "path_length_min", "path_length_standing"):
        np.testing.assert_array_equal(getattr(got, f), np.repeat(getattr(nominal, f), 4, axis=0))


def test_share_of_a_uniform_collinear_shift_is_analytic(walkers):
    """Quadriceps origin and via point share their offset on the thigh: moving the origin ``along``
    by δ (down) shortens every path of every wearer by exactly δ. With the tendons kept, the worst
    contraction becomes κ0 + δ/l0 and the worst stretch s0 − δ/l0, so the wearers fit for δ in
    [(s0 − s)·l0, (κ − κ0)·l0]: with δ uniform on ±T the share is that interval's length within ±T
    over 2T. A scrambled Sobol coordinate of n = 2^m points has one point per 1/n stratum, so an
    interval's share is exact to 2/n."""
    design = paper_design()
    pm = point_map(design)
    p_origin = next(p for p, e in enumerate(pm.entries) if e[0] == QUADRICEPS and e[1] == 0)
    assert design.muscles[QUADRICEPS].points[0].offset == design.muscles[QUADRICEPS].points[1].offset
    T, n = 0.02, 256
    full = draw_fit_errors(pm, n, attachment_m=T, seed=11)
    att = np.zeros_like(full.attachment)
    att[:, p_origin, 0] = full.attachment[:, p_origin, 0]
    draws = FitDraws(attachment=att, pelvic_tilt=np.zeros(n), thigh_scale=np.zeros(n), shank_scale=np.zeros(n),
                     unit=full.unit, seed=full.seed, mode=full.mode)
    nominal = peaks(design, walkers)
    l0 = design.rest_lengths[QUADRICEPS]
    k0 = nominal.max_contraction[0, :, QUADRICEPS].max()
    s0 = nominal.max_stretch[0, :, QUADRICEPS].max()
    # limits a little beyond the nominal worst, so both edges fall inside ±T
    klim, slim = k0 + 0.012 / l0, s0 + 0.007 / l0
    kmax = np.full((1, 6), 10.0)
    smax = np.full((1, 6), 10.0)
    kmax[0, QUADRICEPS], smax[0, QUADRICEPS] = klim, slim
    kmax_all, smax_all = kmax.copy(), smax.copy()
    fit = fit_shares(DesignBatch.from_designs([design]), draws, pm, [prepare_gait(walkers)],
                     rest_length=design.rest_lengths[None], max_contraction=kmax_all, max_stretch=smax_all,
                     tendon_mode="keep", tendon_length=nominal.tendon_length)
    lo, hi = max(-T, (s0 - slim) * l0), min(T, (klim - k0) * l0)
    exact = max(0.0, hi - lo) / (2 * T)
    assert abs(exact - 0.475) < 1e-9           # (0.012 + 0.007) / 0.04
    share = fit.all_within_share[0]
    assert abs(share - exact) <= 2.0 / n
    # the drawn δ themselves give the same share exactly
    delta = draws.attachment[:, p_origin, 0]
    assert share == np.mean((delta >= lo - 1e-12) & (delta <= hi + 1e-12))
    # refit (tendons set standing on the displaced fit) absorbs a uniform shift completely
    refit = fit_shares(DesignBatch.from_designs([design]), draws, pm, [prepare_gait(walkers)],
                       rest_length=design.rest_lengths[None], max_contraction=kmax_all, max_stretch=smax_all,
                       tendon_mode="refit", standing_length_change=design.standing_length_changes[None])
    assert refit.all_within_share[0] == 1.0
