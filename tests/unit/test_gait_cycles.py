"""Cycles: closure, periodic interpolant, heel strikes, cutting, durations."""
from __future__ import annotations

import numpy as np
import pytest

from exodesign.errors import GaitDataError
from exodesign.gait.cycles import (alexander_stride_duration, alexander_stride_length,
                                   close_cycle, cut_cycles, duration_from_cadence,
                                   heel_strikes, mean_and_sd, periodic_interpolant,
                                   resample_closed)
from exodesign.gait.datasets import load_lencioni_walking, load_opensim_example
from exodesign.gait.opensim_io import read_opensim_table
from exodesign.gait.series import AngleSeries

pytestmark = pytest.mark.fast

TAU = np.linspace(0.0, 1.0, 101)


@pytest.fixture(scope="module")
def lencioni():
    return load_lencioni_walking()


# ---------------------------------------------------------------- closure
def test_close_cycle_rule(rng):
    a = rng.normal(size=(4, 101, 3))
    closed, gap = close_cycle(a)
    np.testing.assert_array_equal(gap, a[:, -1] - a[:, 0])
    np.testing.assert_array_equal(closed[:, -1], closed[:, 0])           # exactly periodic
    np.testing.assert_allclose(closed[:, 0], (a[:, 0] + a[:, -1]) / 2, atol=1e-15)
    np.testing.assert_array_equal(closed[:, 50], a[:, 50])                # mid-cycle untouched
    corr = closed - a
    # the correction is linear in tau (second difference zero) and at most |gap|/2
    np.testing.assert_allclose(np.diff(corr[:, :-1], 2, axis=1), 0, atol=1e-12)
    assert np.all(np.abs(corr) <= np.abs(gap)[:, None] / 2 + 1e-12)


def test_closure_gaps_recorded_for_real_cycles(lencioni):
    c = lencioni.cycles
    assert c.closure_gap.shape == (309, 3)
    assert np.abs(c.closure_gap).max() > 0        # real cycles do not close by themselves
    np.testing.assert_array_equal(c.angles[:, -1], c.angles[:, 0])


def test_mean_and_sd():
    a = np.random.default_rng(1).normal(size=(5, 101, 3))
    a, _ = close_cycle(a)
    m, s = mean_and_sd(a)
    np.testing.assert_allclose(m, a.mean(0))
    np.testing.assert_allclose(s, a.std(0, ddof=1))
    m1, s1 = mean_and_sd(a[:1])
    np.testing.assert_array_equal(m1, a[0])
    assert not s1.any()


# ---------------------------------------------------------------- periodic interpolant
def test_interpolant_reproduces_the_samples_exactly(lencioni):
    a = lencioni.cycles.angles
    one = periodic_interpolant(a[0])
    np.testing.assert_array_equal(one.angles(TAU), a[0])
    many = periodic_interpolant(a[:7])
    np.testing.assert_array_equal(many.angles(TAU), a[:7])
    np.testing.assert_array_equal(many.angles(np.tile(TAU, (7, 1))), a[:7])


def test_interpolant_derivative_matches_finite_difference(lencioni):
    it = periodic_interpolant(lencioni.cycles.angles[:20])
    tau = np.linspace(0, 1, 997)
    h = 1e-6
    fd = (it.angles(tau + h) - it.angles(tau - h)) / (2 * h)
    d = it.dtau(tau)
    scale = np.abs(d).max(axis=1, keepdims=True)
    assert np.all(np.abs(d - fd) <= 1e-6 * scale)


def test_interpolant_derivative_of_a_known_function():
    y = np.stack([np.sin(2 * np.pi * TAU), np.cos(4 * np.pi * TAU), 0.3 * np.ones(101)], -1)
    y[-1] = y[0]
    it = periodic_interpolant(y)
    t = np.linspace(0, 1, 333)
    exact = np.stack([2 * np.pi * np.cos(2 * np.pi * t), -4 * np.pi * np.sin(4 * np.pi * t),
                      np.zeros_like(t)], -1)
    np.testing.assert_allclose(it.dtau(t), exact, atol=2e-3 * 4 * np.pi)
    np.testing.assert_allclose(it.rates(t, 2.0), exact / 2.0, atol=2e-3 * 4 * np.pi)


def test_interpolant_wraps_and_batched_rows_match(lencioni):
    a = lencioni.cycles.angles[:5]
    it = periodic_interpolant(a)
    t = np.array([0.0, 0.13, 0.5, 0.97])
    np.testing.assert_allclose(it.angles(t + 1.0), it.angles(t), atol=1e-13)
    np.testing.assert_allclose(it.angles(t - 1.0), it.angles(t), atol=1e-13)
    np.testing.assert_allclose(it.dtau(t + 3.0), it.dtau(t), atol=1e-10)
    rows = np.random.default_rng(3).uniform(-0.5, 1.5, size=(5, 40))
    got = it.angles(rows)
    dgot = it.dtau(rows)
    for s in range(5):
        single = periodic_interpolant(a[s])
        np.testing.assert_allclose(got[s], single.angles(rows[s]), atol=1e-13)
        np.testing.assert_allclose(dgot[s], single.dtau(rows[s]), atol=1e-10)
    rates = it.rates(rows, np.arange(1.0, 6.0))
    np.testing.assert_allclose(rates[2], dgot[2] / 3.0)


def test_interpolant_refuses_open_cycles():
    y = np.zeros((101, 3))
    y[-1] = 0.1
    with pytest.raises(ValueError, match="not closed"):
        periodic_interpolant(y)


def test_resample_keeps_shape_and_values(lencioni):
    a = lencioni.cycles.angles[:3]
    r = resample_closed(a, 51)
    assert r.shape == (3, 51, 3)
    np.testing.assert_allclose(r, a[:, ::2], atol=1e-12)     # the 51 points are knots


# ---------------------------------------------------------------- heel strikes
def test_heel_strikes_synthetic_with_noise():
    fs = 1000.0
    t = np.arange(0, 3.0, 1 / fs)
    f = np.zeros_like(t)
    stance = [(0.20, 0.85), (1.30, 1.95), (2.40, 2.99)]
    for a, b in stance:
        m = (t >= a) & (t <= b)
        f[m] = 700 * np.sin(np.pi * (t[m] - a) / (b - a)) + 1.0
    noise = (t > 1.0) & (t < 1.02)          # a 20 ms blip above threshold during swing
    f[noise] = 35.0
    hs = heel_strikes(t, f, threshold_n=20.0)
    # exact crossing of 700 sin(pi (t-a)/(b-a)) + 1 = 20
    exact = [a + (b - a) / np.pi * np.arcsin(19 / 700) for a, b in stance]
    np.testing.assert_allclose(hs, exact, atol=2e-4)


def test_gait2392_heel_strikes_and_cut_cycles():
    ex = load_opensim_example("gait2392")
    grf = read_opensim_table(ex.tables["grf"].path)
    for side, col in (("R", "ground_force_vy"), ("L", "1_ground_force_vy")):
        f = grf.column(col)
        ev = ex.events[side]
        for e in ev:                           # each event is an upward 20 N crossing
            i = np.searchsorted(grf.time, e)
            assert f[i - 1] < 20.0 <= f[i]
    c = ex.cycles
    assert list(c.side) == ["R", "L"]
    assert np.all((c.duration_s > 1.0) & (c.duration_s < 1.3))
    np.testing.assert_allclose(c.duration_s, [np.diff(ex.events["R"])[0],
                                              np.diff(ex.events["L"])[0]])
    assert set(c.duration_source) == {"time_column"}


def test_gait2392_cycle_matches_a_hand_resampled_check():
    ex = load_opensim_example("gait2392")
    ik = read_opensim_table(ex.tables["coordinates"].path)
    cols = {"R": ("hip_flexion_r", "knee_angle_r", "ankle_angle_r"),
            "L": ("hip_flexion_l", "knee_angle_l", "ankle_angle_l")}
    for k, side in enumerate(("R", "L")):
        t0, t1 = ex.events[side][:2]
        tt = t0 + TAU * (t1 - t0)
        hand = np.stack([np.interp(tt, ik.time, ik.column(c)) for c in cols[side]], -1)
        hand[:, 1] *= -1                                          # gait2392 knee: flip
        gap = hand[-1] - hand[0]
        hand = hand - gap * (TAU - 0.5)[:, None]                  # closure rule, by hand
        got = np.degrees(ex.cycles.angles[k])
        np.testing.assert_allclose(got, hand, atol=0.5)            # linear vs cubic, 60 Hz
        np.testing.assert_allclose(np.degrees(ex.cycles.closure_gap[k]), gap, atol=0.1)


def test_cut_cycles_skips_events_outside_and_needs_samples():
    t = np.linspace(0, 2, 201)
    ang = np.stack([0.3 * np.sin(2 * np.pi * t)] * 3, -1)
    s = AngleSeries("synthetic.mot", ang, t, None, "R", ("a", "b", "c"), False)
    cut = cut_cycles(s, [-0.5, 0.25, 1.25, 2.5])
    assert cut.angles.shape == (1, 101, 3)
    assert cut.duration_s[0] == pytest.approx(1.0)
    np.testing.assert_allclose(cut.angles[0, :, 0], 0.3 * np.sin(2 * np.pi * (0.25 + TAU)),
                               atol=1e-4)
    with pytest.raises(GaitDataError, match="samples < 20"):
        cut_cycles(s, [0.1, 0.15])


# ---------------------------------------------------------------- durations
def test_alexander_relation_at_froude_one():
    g, h = 9.81, 0.9
    v = np.sqrt(g * h)                       # v²/(g h) = 1  →  λ = 2.3 h
    assert alexander_stride_length(v, h) == pytest.approx(2.3 * h)
    assert alexander_stride_duration(v, h) == pytest.approx(2.3 * h / v)
    assert duration_from_cadence(120.0) == pytest.approx(1.0)


def test_bmclab_running_heel_strikes_and_the_contact_that_is_not_in_its_grf():
    """BMClab running GRF (300 Hz, 0–0.817 s): one right contact (0.0541 s) and one left (0.4014 s),
    each at its 20 N crossing to a sample. The next right contact (≈ 0.73 s from the knee) is not in
    the file: its right vertical force is exactly 0 from 0.327 s to the end (presumably off the
    plate), so nothing is missed. The same right stance put at 0.75 s is found at its crossing
    (0.7708 s), although the end of the record cuts it 46 ms later (less than ``min_stance_s``)."""
    from tests._gaitfiles import RUN_GRF
    g = read_opensim_table(RUN_GRF)
    t = g.time
    for col, expected in (("R_ground_force_vy", 0.0541), ("L_ground_force_vy", 0.4014)):
        f = g.column(col)
        hs = heel_strikes(t, f)
        assert hs.shape == (1,)
        i = int(np.flatnonzero(f >= 20.0)[0])
        assert t[i - 1] < hs[0] <= t[i] and hs[0] == pytest.approx(expected, abs=1e-4)
    f = g.column("R_ground_force_vy")
    assert np.all(f[t >= 0.327] == 0.0)
    # the right stance moved to start at 0.75 s: only its first 67 ms fit in the record
    i0 = int(np.flatnonzero(f > 0)[0]) - 1                  # last zero sample before the contact
    j0 = int(np.searchsorted(t, 0.75))
    moved = f.copy()
    n = len(t) - j0
    moved[j0:] = f[i0:i0 + n]
    hs = heel_strikes(t, moved)
    k = j0 + int(np.flatnonzero(moved[j0:] >= 20.0)[0])
    assert hs.shape == (2,) and t[k - 1] < hs[1] <= t[k] and hs[1] == pytest.approx(0.7708, abs=1e-4)
    assert hs[1] - hs[0] == pytest.approx(t[j0] - t[i0], abs=1e-6)   # same crossing, shifted


def test_shipped_grf_records_give_no_false_contacts():
    """Every 20 N heel strike of the shipped GRF files, by side (the gait2392 left one at 2.459 s
    is cut by the end of the record 41 ms later and kept)."""
    from tests._gaitfiles import GRF, RUN_GRF
    from exodesign.gait.datasets import data_dir
    moco = data_dir() / "opensim-moco-walking" / "grf_walk.mot"
    cases = {(GRF, "ground_force_vy"): [0.6182, 1.8522], (GRF, "1_ground_force_vy"): [1.2452, 2.4588],
             (moco, "ground_force_r_vy"): [0.2668, 1.4112], (moco, "ground_force_l_vy"): [0.8355],
             (RUN_GRF, "R_ground_force_vy"): [0.0541], (RUN_GRF, "L_ground_force_vy"): [0.4014]}
    for (path, col), expected in cases.items():
        g = read_opensim_table(path)
        np.testing.assert_allclose(heel_strikes(g.time, g.column(col)), expected, atol=1e-4, err_msg=col)
