"""Pair pressures: the inverse of the force law, an analytic antagonistic pair, work and assistance."""
from __future__ import annotations

import numpy as np
import pytest

from exodesign.actuators import get_size, mckibben_force, zero_force_contraction
from exodesign.pressures import assistance_reached, force_per_pressure, joint_work, pair_pressures

pytestmark = pytest.mark.fast

BAR = 1e5


def test_force_per_pressure_is_the_force_law_per_pascal():
    size = get_size("20mm")
    kappa = np.linspace(-0.04, 0.3, 50)
    for p in (0.5 * BAR, 3 * BAR, 6 * BAR):
        np.testing.assert_allclose(force_per_pressure(kappa, size.diameter, size.braid_angle, size.k) * p,
                                   mckibben_force(kappa, p, size.diameter, size.braid_angle, size.k), rtol=1e-12,
                                   atol=1e-9)
    k0 = zero_force_contraction(size.braid_angle, size.k)
    assert force_per_pressure(k0, size.diameter, size.braid_angle, size.k) == pytest.approx(0.0, abs=1e-12)


def test_an_ideal_pair_with_constant_moment_arms_gets_the_analytic_pressures():
    """Hip pair, Chou–Hannaford muscles (k = 1), moment arms ±4 cm: κᵢ(θ) = κ₀ + rᵢθ/l₀, so
    g and the pressures are closed-form; flexor moments asked in one half of the cycle,
    extensor moments in the other."""
    D, alpha, l0, r, kappa0, p_min, p_max = 0.02, np.radians(22.0), 0.30, 0.04, 0.08, 0.2 * BAR, 6 * BAR
    tau_ = np.linspace(0, 1, 201)
    theta = np.radians(20.0) * np.sin(2 * np.pi * tau_)
    asked = 25.0 * np.sin(2 * np.pi * tau_ + 0.3)
    a, b = 3 / np.tan(alpha) ** 2, 1 / np.sin(alpha) ** 2
    g = lambda kap: np.pi * D * D / 4 * (a * (1 - kap) ** 2 - b)  # noqa: E731
    k1, k2 = kappa0 + r * theta / l0, kappa0 - r * theta / l0      # flexor shortens as θ grows
    g1, g2 = g(k1), g(k2)
    res = pair_pressures(asked, r, -r, g1, g2, p_min, p_max)
    flex, ext = asked > 0, asked < 0
    np.testing.assert_allclose(res.p1[flex], (asked[flex] + r * g2[flex] * p_min) / (r * g1[flex]), rtol=1e-12)
    np.testing.assert_allclose(res.p2[flex], p_min)
    np.testing.assert_allclose(res.p2[ext], (-asked[ext] + r * g1[ext] * p_min) / (r * g2[ext]), rtol=1e-12)
    np.testing.assert_allclose(res.p1[ext], p_min)
    assert res.feasible.all() and (res.p1 <= p_max).all() and (res.p2 <= p_max).all()
    np.testing.assert_allclose(res.delivered, asked, rtol=1e-12, atol=1e-12)
    assert set(np.unique(res.agonist[asked != 0])) == {1, 2}
    # four times the moment: the peaks need more than 6 bar — infeasible there, clipped to p_max
    big = pair_pressures(4 * asked, r, -r, g1, g2, p_min, p_max)
    need1 = (4 * asked + r * g2 * p_min) / (r * g1)
    over = flex & (need1 > p_max)
    assert over.any() and not big.feasible[over].any() and np.all(big.p1[over] == p_max)
    assert np.all(np.abs(big.delivered[over]) < np.abs(4 * asked[over]))


def test_small_asks_keep_both_at_the_minimum_and_a_muscle_past_zero_force_cannot_pull():
    g = force_per_pressure(np.array([0.1, 0.1]), 0.02, np.radians(22.0), 1.0)
    res = pair_pressures(np.array([0.0, 1e-9]), 0.04, -0.04, g, g, 0.3 * BAR, 6 * BAR)
    np.testing.assert_allclose(res.p1, 0.3 * BAR)
    np.testing.assert_allclose(res.p2, 0.3 * BAR)
    assert res.feasible.all()
    slack = force_per_pressure(0.5, 0.02, np.radians(22.0), 1.0)        # past the zero-force contraction
    assert slack < 0
    res = pair_pressures(10.0, 0.04, -0.04, slack, g[0], 0.3 * BAR, 6 * BAR)
    assert not res.feasible and res.agonist == 0 and res.p1 == 0.3 * BAR


def test_assistance_reached_counts_the_asked_sense_only():
    asked = np.array([1.0, -2.0, 0.0, 3.0])
    delivered = np.array([1.5, -1.0, 5.0, -1.0])
    assert assistance_reached(asked, delivered) == pytest.approx((1.0 + 1.0 + 0.0) / 6.0)
    assert assistance_reached(np.zeros(3), np.ones(3)) == 1.0


def test_joint_work_of_a_constant_moment_over_a_closed_cycle():
    """τ = c, θ = A sin 2πτ: net work 0, positive work c·2A, negative −c·2A."""
    c, A, T = 12.0, 0.4, 1.1
    tau_ = np.linspace(0, 1, 20001)
    rate = A * 2 * np.pi * np.cos(2 * np.pi * tau_) / T
    pos, neg = joint_work(np.full_like(tau_, c), rate, T)
    assert pos == pytest.approx(2 * A * c, rel=1e-6) and neg == pytest.approx(-2 * A * c, rel=1e-6)
    # per row: the same rates over twice the duration is twice the excursion's work
    batch = joint_work(np.full((3, tau_.size), c), np.broadcast_to(rate, (3, tau_.size)), np.array([T, T, 2 * T]))
    np.testing.assert_allclose(batch[0], [2 * A * c, 2 * A * c, 4 * A * c], rtol=1e-6)


def test_design_pressures_on_the_default_population_deliver_what_is_asked_through_the_force_law():
    """The paper design, the shipped walking population, 30 % of the ankle plantarflexor moment
    from 40 to 62 % of the cycle and 20 % of the hip flexor moment from 50 to 75 %: where feasible
    Σ r·F(κ, p) through the catalogue force law equals the asked moment; pressures ≥ p_min and
    ≤ the size's maximum."""
    from exodesign.actuators import get_size
    from exodesign.assistance import AssistWindow, asked_moments
    from exodesign.gait.population import load_population
    from exodesign.kinematics import evaluate
    from exodesign.presets import paper_design
    from exodesign.pressures import PAIRS, design_pressures

    gs = load_population("default").gait("walking")
    design = paper_design()
    kin = evaluate(design, gs)
    asked = asked_moments(gs.moments, gs.phase, [AssistWindow("ankle", "plantarflexion", 0.3, 0.40, 0.62),
                                                AssistWindow("hip", "flexion", 0.2, 0.50, 0.75)])
    assert (asked[:, :, 2] <= 0).all() and (asked[:, :, 0] >= 0).all() and asked[:, :, 1].max() == 0
    size = get_size("20mm")
    res = design_pressures(asked, kin.contraction, kin.moment_arm, size.diameter, size.braid_angle, size.k,
                           0.2 * BAR, size.max_pressure)
    assert res.pressure.shape == kin.contraction.shape
    assert (res.pressure >= 0.2 * BAR - 1e-9).all() and (res.pressure <= size.max_pressure + 1e-6).all()
    F = mckibben_force(kin.contraction, res.pressure, size.diameter, size.braid_angle, size.k)
    through_law = np.stack([(kin.moment_arm[..., [a, b]] * F[..., [a, b]]).sum(axis=-1) for a, b in PAIRS], axis=-1)
    np.testing.assert_allclose(res.delivered, through_law, rtol=1e-12, atol=1e-9)
    ask = np.broadcast_to(asked != 0, res.feasible.shape)
    ok = res.feasible & ask
    assert ok[..., 2].sum() > 0.5 * ask[..., 2].sum()                 # most of the ankle ask is delivered
    np.testing.assert_allclose(res.delivered[ok], np.broadcast_to(asked, ok.shape)[ok], rtol=1e-9)
    # the agonist of the plantarflexion window is the gastrocnemius; where it cannot deliver, it is
    # at the size's maximum and delivers less than asked
    assert (res.agonist[..., 2][ask[..., 2]] == 4).all()
    short = ask[..., 2] & ~res.feasible[..., 2]
    assert np.all(res.pressure[..., 4][short] == size.max_pressure)
    assert np.all(np.abs(res.delivered[..., 2][short]) < np.abs(np.broadcast_to(asked[..., 2], short.shape)[short]))
