"""Tests of exodesign.actuators: McKibben force models, catalogue, antagonistic-pair torque.

Expected values come from hand calculation, from the published measurements the catalogue cites,
or from an independent re-derivation inside the test —
never from the implementation's own output.
"""
from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from exodesign import actuators as act
from exodesign.errors import InputError

pytestmark = pytest.mark.fast

ALPHAS = np.radians([15.0, 20.0, 24.9, 28.6, 35.0, 45.0])
KS = [1.0, 1.2, 1.8]


def _area(d):
    return math.pi * d**2 / 4.0


# ------------------------------------------------------------------------------ static force
def test_hand_values_at_30_degrees():
    # α0 = 30°: tan² = 1/3 → a = 9, sin² = 1/4 → b = 4. D0 = 20 mm, p = 5 bar: S·p = 50π N.
    alpha, d, p = math.pi / 6, 0.02, 5e5
    assert act.mckibben_force(0.0, p, d, alpha) == pytest.approx(250 * math.pi, rel=1e-13)
    # κ = 0.1: 9·0.81 − 4 = 3.29
    assert act.mckibben_force(0.1, p, d, alpha) == pytest.approx(164.5 * math.pi, rel=1e-13)
    # Tondu–Lopez k = 1.2: 9·0.88² − 4 = 2.9696
    assert act.mckibben_force(0.1, p, d, alpha, k=1.2) == pytest.approx(148.48 * math.pi,
                                                                       rel=1e-13)
    assert act.zero_force_contraction(alpha) == pytest.approx(1 / 3, rel=1e-14)
    assert act.zero_force_contraction(alpha, 1.25) == pytest.approx(4 / 15, rel=1e-14)


@pytest.mark.parametrize("deg, expected", [(20.0, 0.386), (28.6, 0.342), (30.0, 0.333)])
def test_ideal_max_contraction_matches_references(deg, expected):
    # Chou & Hannaford 1996 ideal maximum contraction: 38.6 % at 20°, 34.2 % at 28.6°, 33.3 % at 30° (rounded to 0.1 %).
    assert act.zero_force_contraction(math.radians(deg)) == pytest.approx(expected, abs=5e-4)


@pytest.mark.parametrize("k", KS)
def test_force_zero_at_zero_force_contraction(k):
    d, p = 0.02, 6e5
    kappa0 = act.zero_force_contraction(ALPHAS, k)
    f = act.mckibben_force(kappa0, p, d, ALPHAS, k)
    # cancellation scale: each of the two terms is ≈ S·p·b
    scale = _area(d) * p / np.sin(ALPHAS) ** 2
    assert np.all(np.abs(f) <= 1e-12 * scale)
    # and it changes sign there
    assert np.all(act.mckibben_force(kappa0 - 1e-6, p, d, ALPHAS, k) > 0)
    assert np.all(act.mckibben_force(kappa0 + 1e-6, p, d, ALPHAS, k) < 0)


@pytest.mark.parametrize("k", KS)
def test_force_linear_in_pressure(k):
    kappa = np.linspace(-0.05, 0.3, 36)[:, None]
    alpha, d = ALPHAS[None, :], 0.01
    f1 = act.mckibben_force(kappa, 2e5, d, alpha, k)
    f2 = act.mckibben_force(kappa, 5e5, d, alpha, k)
    f12 = act.mckibben_force(kappa, 7e5, d, alpha, k)
    scale = _area(d) * 7e5 / np.sin(alpha) ** 2
    assert np.all(np.abs(f12 - (f1 + f2)) <= 1e-12 * scale)
    assert np.all(np.abs(f2 - 2.5 * f1) <= 1e-12 * scale)
    assert np.all(act.mckibben_force(kappa, 0.0, d, alpha, k) == 0.0)


@pytest.mark.parametrize("k", KS)
@pytest.mark.parametrize("alpha", ALPHAS)
def test_force_decreasing_over_0_to_kappa0(alpha, k):
    kappa0 = act.zero_force_contraction(alpha, k)
    kappa = np.linspace(0.0, kappa0, 501)
    f = act.mckibben_force(kappa, 4e5, 0.02, alpha, k)
    assert np.all(np.diff(f) < 0)
    assert f[0] > 0


def test_negative_beyond_kappa0_and_clip():
    # k = 1.8 (as the 10 mm fit): the second root (1 + 1/(√3 cos α0))/k ≈ 0.91 lies below 1
    alpha, k, d, p = math.radians(25.0), 1.8, 0.02, 6e5
    kappa0 = act.zero_force_contraction(alpha, k)
    beyond = np.linspace(kappa0 + 1e-3, 0.99, 200)
    raw = act.mckibben_force(beyond, p, d, alpha, k)
    a, b = 3 / math.tan(alpha) ** 2, 1 / math.sin(alpha) ** 2
    negative = beyond < (1 + math.sqrt(b / a)) / k
    assert np.all(raw[negative] < 0)
    assert np.any(raw[~negative] > 0)  # the parabola's spurious positive branch exists
    assert np.all(act.mckibben_force(beyond, p, d, alpha, k, clip=True) == 0.0)
    below = np.linspace(-0.04, kappa0 - 1e-3, 200)
    np.testing.assert_array_equal(act.mckibben_force(below, p, d, alpha, k, clip=True),
                                  act.mckibben_force(below, p, d, alpha, k))


def test_broadcasting_matches_scalar_calls():
    kappa = np.array([[-0.03], [0.0], [0.1], [0.2]])  # [4, 1]
    p = np.array([1e5, 3e5, 6e5])  # [3]
    out = act.mckibben_force(kappa, p, 0.02, 0.43, 1.4)
    assert out.shape == (4, 3)
    for i in range(4):
        for j in range(3):
            assert out[i, j] == act.mckibben_force(float(kappa[i, 0]), float(p[j]), 0.02, 0.43, 1.4)
    assert isinstance(act.mckibben_force(0.1, 3e5, 0.02, 0.43), float)


def test_max_force():
    alpha, d, p = math.pi / 6, 0.02, 5e5
    assert act.max_force(p, d, alpha) == pytest.approx(250 * math.pi, rel=1e-13)
    # 3 % stretch, k = 1: 9·1.03² − 4 = 5.5481
    assert act.max_force(p, d, alpha, min_contraction=-0.03) == pytest.approx(
        5.5481 * 50 * math.pi, rel=1e-13)
    kappa = np.linspace(-0.03, act.zero_force_contraction(alpha, 1.2), 300)
    assert act.max_force(p, d, alpha, 1.2, -0.03) == pytest.approx(
        np.max(act.mckibben_force(kappa, p, d, alpha, 1.2)), rel=1e-14)
    with pytest.raises(InputError, match="min_contraction"):
        act.max_force(p, d, alpha, min_contraction=0.34)


@pytest.mark.parametrize("kwargs, field", [
    (dict(pressure=-1.0), "pressure"),
    (dict(braid_angle=25.0), "braid_angle"),  # degrees by mistake
    (dict(contraction=25.0), "contraction"),  # percent by mistake
    (dict(contraction=float("nan")), "contraction"),
    (dict(k=0.9), "k"),
    (dict(diameter=0.0), "diameter"),
])
def test_bad_input_raises_input_error(kwargs, field):
    args = dict(contraction=0.1, pressure=5e5, diameter=0.02, braid_angle=0.44, k=1.2)
    args.update(kwargs)
    with pytest.raises(InputError) as err:
        act.mckibben_force(**args)
    assert err.value.field == field
    assert "mckibben_force" in str(err.value)


# ------------------------------------------------------------------------------ OpenSim form
def test_opensim_parameters_hand_values():
    # l0 = 0.3 m, α0 = 30°, D0 = 20 mm: B = 0.3/cos30° = 0.2√3, N = B sin30°/(π·0.02)
    thread, turns = act.opensim_mckibben_parameters(0.3, 0.02, math.pi / 6)
    assert thread == pytest.approx(0.2 * math.sqrt(3), rel=1e-14)
    assert turns == pytest.approx(0.1 * math.sqrt(3) / (0.02 * math.pi), rel=1e-14)


@pytest.mark.parametrize("alpha", ALPHAS)
@pytest.mark.parametrize("l0, d", [(0.3, 0.02), (0.12, 0.01), (0.5, 0.04)])
def test_opensim_formula_equals_chou_hannaford(alpha, l0, d):
    thread, turns = act.opensim_mckibben_parameters(l0, d, alpha)
    # Algebraic identity of the coefficients of (1 − κ)² and of the constant term:
    # p/(4πN²)·3l0² = S·p·3/tan²α0 and p/(4πN²)·B² = S·p/sin²α0.
    assert 3 * l0**2 / (4 * math.pi * turns**2) == pytest.approx(
        _area(d) * 3 / math.tan(alpha) ** 2, rel=1e-12)
    assert thread**2 / (4 * math.pi * turns**2) == pytest.approx(
        _area(d) / math.sin(alpha) ** 2, rel=1e-12)
    # Numerically, pointwise, for every contraction of a fine grid (none within 1e-5 of κ0,
    # where both values cancel to rounding noise; κ0 itself is checked absolutely below).
    p = 6e5
    kappa0 = act.zero_force_contraction(alpha)
    kappa = np.linspace(-0.05, 0.6, 651)
    kappa = kappa[np.abs(kappa - kappa0) > 1e-5]
    f_ch = act.mckibben_force(kappa, p, d, alpha, 1.0)
    f_os = act.opensim_mckibben_force(l0 * (1 - kappa), p, thread, turns)
    np.testing.assert_allclose(f_os, f_ch, rtol=1e-9, atol=0)
    scale = _area(d) * p / math.sin(alpha) ** 2
    assert abs(act.opensim_mckibben_force(l0 * (1 - kappa0), p, thread, turns)) <= 1e-12 * scale


@pytest.mark.parametrize("name", ["10mm", "20mm", "40mm"])
def test_opensim_tondu_lopez_equivalence(name):
    size = act.get_size(name)
    l0, tendon, p = 0.25, 0.1, 5e5
    thread, turns, offset = act.opensim_tondu_lopez_parameters(l0, size.diameter,
                                                               size.braid_angle, size.k)
    assert offset == pytest.approx(l0 * (1 - 1 / size.k), rel=1e-14)
    kappa = np.linspace(-size.max_stretch, size.max_contraction, 281)
    kappa = kappa[np.abs(kappa - size.zero_force_contraction) > 1e-5]
    path = tendon + l0 * (1 - kappa)
    f_os = act.opensim_mckibben_force(path - (tendon + offset), p, thread, turns)
    np.testing.assert_allclose(f_os, size.force(kappa, p), rtol=1e-9, atol=0)


@pytest.mark.engines
def test_opensim_engine_agrees():
    osim = pytest.importorskip("opensim")
    size = act.get_size("20mm")
    l0, cord, p = 0.3, 0.1, 6e5
    thread, turns = act.opensim_mckibben_parameters(l0, size.diameter, size.braid_angle)
    model = osim.Model()
    body = osim.Body("b", 1.0, osim.Vec3(0), osim.Inertia(1))
    model.addBody(body)
    joint = osim.SliderJoint("s", model.getGround(), osim.Vec3(0), osim.Vec3(0), body,
                             osim.Vec3(0), osim.Vec3(0))
    model.addJoint(joint)
    mk = osim.McKibbenActuator("mk", turns, thread)
    mk.set_cord_length(cord)
    mk.addNewPathPoint("o", model.getGround(), osim.Vec3(0))
    mk.addNewPathPoint("i", body, osim.Vec3(0))
    model.addForce(mk)
    state = model.initSystem()
    for kappa in (-0.04, 0.0, 0.1, 0.2):
        joint.getCoordinate().setValue(state, cord + l0 * (1 - kappa))
        controls = model.getDefaultControls()
        controls.set(0, p)
        model.setControls(state, controls)
        model.realizeVelocity(state)
        assert mk.computeActuation(state) == pytest.approx(
            act.mckibben_force(kappa, p, size.diameter, size.braid_angle, 1.0), rel=1e-9)


# ------------------------------------------------------------------------------ catalogue
# Martens & Boblan 2017: (size, pressure, contraction, force, zero-force κ)
MEASURED = [("20mm", 600e3, 0.013, 1460.0, 0.26), ("10mm", 650e3, 0.0, 543.0, 0.208)]


@pytest.mark.parametrize("name, p, kappa1, f1, kappa0", MEASURED)
def test_catalogue_reproduces_measured_points(name, p, kappa1, f1, kappa0):
    # Tolerance 1e-9 relative on force, 1e-12 on contraction; achieved ≈ 5e-16 and 1e-16
    # (the stored constants are the exact two-point solution, printed to full precision).
    size = act.get_size(name)
    assert size.force(kappa1, p) == pytest.approx(f1, rel=1e-9)
    assert size.zero_force_contraction == pytest.approx(kappa0, abs=1e-12)
    assert abs(size.force(kappa0, p)) <= 1e-9 * f1


@pytest.mark.parametrize("name, p, kappa1, f1, kappa0", MEASURED)
def test_refit_gives_stored_constants(name, p, kappa1, f1, kappa0):
    size = act.get_size(name)
    alpha, k = act.fit_braid_angle_and_k(size.diameter, p, kappa1, f1, kappa0)
    assert alpha == pytest.approx(size.braid_angle, rel=1e-12)
    assert k == pytest.approx(size.k, rel=1e-12)


def test_10mm_braid_angle_closed_form():
    # κ1 = 0: F/(S p) = q = (3cos² − 1)/(1 − cos²) → cos²α0 = (q + 1)/(q + 3);
    # k = (1 − 1/(√3 cos α0))/0.208.
    q = 543.0 / (_area(0.010) * 650e3)
    cos_a = math.sqrt((q + 1) / (q + 3))
    size = act.get_size("10mm")
    assert size.braid_angle == pytest.approx(math.acos(cos_a), rel=1e-12)
    assert size.k == pytest.approx((1 - 1 / (math.sqrt(3) * cos_a)) / 0.208, rel=1e-12)


def test_catalogue_limits_from_references():
    # Festo DMSP/MAS datasheet
    expected = {"10mm": (0.010, 0.03, 630.0, 8e5), "20mm": (0.020, 0.04, 1500.0, 6e5),
                "40mm": (0.040, 0.05, 6000.0, 6e5)}
    assert set(act.CATALOGUE) == set(expected)
    for name, (d, stretch, fmax, pmax) in expected.items():
        s = act.CATALOGUE[name]
        assert (s.name, s.diameter, s.max_stretch, s.max_force, s.max_pressure) == (
            name, d, stretch, fmax, pmax)
        assert s.max_contraction == 0.25 and s.efficient_contraction == 0.15
        assert s.k >= 1 and 0 < s.braid_angle < act.NEUTRAL_BRAID_ANGLE
        assert s.source


def test_40mm_scaled_from_20mm_and_nominal_force():
    s20, s40 = act.get_size("20mm"), act.get_size("40mm")
    assert (s40.braid_angle, s40.k) == (s20.braid_angle, s20.k)
    # force ∝ D0²: 4× the 20 mm force at every contraction
    kappa = np.linspace(-0.05, 0.25, 31)
    np.testing.assert_allclose(s40.force(kappa, 6e5), 4 * s20.force(kappa, 6e5), rtol=1e-13)
    # against the 6000 N datasheet value at 6 bar, rest length: within 5 % (docs: +3.6 %)
    assert abs(s40.force(0.0, 6e5) / 6000.0 - 1) < 0.05


def test_get_size_errors_and_frozen():
    assert act.get_size(" 20MM ") is act.CATALOGUE["20mm"]
    with pytest.raises(InputError) as err:
        act.get_size("25mm")
    for name in ("10mm", "20mm", "40mm", "'25mm'"):
        assert name in str(err.value)
    with pytest.raises(dataclasses.FrozenInstanceError):
        act.CATALOGUE["10mm"].k = 1.0  # type: ignore[misc]


def test_fit_rejects_ambiguous_input():
    with pytest.raises(InputError, match="contraction"):
        act.fit_braid_angle_and_k(0.02, 6e5, 0.3, 1000.0, 0.26)


# ------------------------------------------------------------------------------ pair torque
def test_pair_torque_hand_value():
    # 1·(3 − 1) + 0.5·(9 − 1) + (−2)·(3 + 1)·0.25 = 2 + 4 − 2
    assert act.pair_torque(3.0, 1.0, 0.25, 1.0, 0.5, -2.0) == pytest.approx(4.0, rel=1e-15)
    assert act.pair_torque(3.0, 1.0, 0.5, 1.0, 0.0, 0.0, k4=2.0) == pytest.approx(3.0)
    out = act.pair_torque(np.ones((2, 1)), np.zeros(3), 0.0, 1.0, 0.0, 0.0)
    assert out.shape == (2, 3)


def test_kinematic_torque():
    r = np.array([[0.03, -0.03], [0.05, -0.02]])  # [2, 2]
    f = np.array([1000.0, 500.0])  # [2], broadcast
    np.testing.assert_allclose(act.kinematic_torque(r, f), [15.0, 40.0], rtol=1e-14)
    assert act.kinematic_torque([0.04, 0.01, -0.02], [100.0, 200.0, 300.0]) == pytest.approx(0.0)
    with pytest.raises(InputError):
        act.kinematic_torque(np.zeros((4, 2)), np.zeros((4, 3)))


def test_fit_pair_torque_recovers_eq2_coefficients():
    rng = np.random.default_rng(1)
    p1, p2 = rng.uniform(0, 6e5, 400), rng.uniform(0, 6e5, 400)
    theta = rng.uniform(-0.8, 0.8, 400)
    k = (0.012, -3.0e-9, -0.004)
    tau = k[0] * (p1 - p2) + k[1] * (p1**2 - p2**2) + k[2] * (p1 + p2) * theta
    np.testing.assert_allclose(act.fit_pair_torque(p1, p2, theta, tau), k, rtol=1e-9)


def _ideal_pair(size, r, l0, kappa_i):
    """Pressures, angles (full factorial, θ symmetric) and the kinematic torque of the pair."""
    p = np.linspace(0.0, 6e5, 7)
    p1, p2, theta = np.meshgrid(p, p, np.linspace(-0.5, 0.5, 11), indexing="ij")
    kappa = np.stack([kappa_i + r * theta / l0, kappa_i - r * theta / l0], axis=-1)
    forces = size.force(kappa, np.stack([p1, p2], axis=-1))
    arms = np.broadcast_to([r, -r], forces.shape)
    return p1, p2, theta, act.kinematic_torque(arms, forces)


def _analytic(size, r, l0, kappa_i):
    # Independent re-derivation (see ideal_pair_coefficients' docstring)
    s = _area(size.diameter)
    a, b = 3 / math.tan(size.braid_angle) ** 2, 1 / math.sin(size.braid_angle) ** 2
    u, c = 1 - size.k * kappa_i, size.k * r / l0
    return r * s * (a * u**2 - b), -2 * r * s * a * u * c, r * s * a * c**2


@pytest.mark.parametrize("name, r, l0, kappa_i", [("20mm", 0.03, 0.30, 0.08),
                                                   ("10mm", 0.02, 0.25, 0.05),
                                                   ("40mm", 0.05, 0.40, 0.0)])
def test_ideal_pair_is_eq2_plus_theta_squared_term(name, r, l0, kappa_i):
    size = act.get_size(name)
    p1, p2, theta, tau = _ideal_pair(size, r, l0, kappa_i)
    k1, k3, k4 = _analytic(size, r, l0, kappa_i)
    tau_scale = np.max(np.abs(tau))
    # exact torque = eq. 2 (k2 = 0) + k4 (p1 − p2) θ²
    assert np.max(np.abs(act.pair_torque(p1, p2, theta, k1, 0.0, k3, k4) - tau)) <= 1e-12 * tau_scale
    # the fit with the θ² column recovers the analytic coefficients
    f1, f2, f3, f4 = act.fit_pair_torque(p1, p2, theta, tau, angle_squared=True)
    assert f1 == pytest.approx(k1, rel=1e-9)
    assert f3 == pytest.approx(k3, rel=1e-9)
    assert f4 == pytest.approx(k4, rel=1e-9)
    assert abs(f2) * 6e5 <= 1e-9 * abs(k1)  # k2 = 0: the ideal model is linear in p
    np.testing.assert_allclose(act.ideal_pair_coefficients(r, l0, size.diameter, size.braid_angle,
                                                           size.k, kappa_i),
                               (f1, 0.0, f3, f4), rtol=1e-9, atol=1e-9 * abs(k1) / 6e5)
    # eq. 2 alone (3 terms) on this symmetric full-factorial grid: the θ² term projects onto
    # the (p1 − p2) column, so k1 → k1 + k4·mean(θ²), k2 → 0, k3 unchanged, and the residual
    # is exactly k4 (p1 − p2)(θ² − mean θ²).
    g1, g2, g3 = act.fit_pair_torque(p1, p2, theta, tau)
    mean_t2 = np.mean(np.linspace(-0.5, 0.5, 11) ** 2)
    assert g1 == pytest.approx(k1 + k4 * mean_t2, rel=1e-9)
    assert g3 == pytest.approx(k3, rel=1e-9)
    assert abs(g2) * 6e5 <= 1e-9 * abs(k1)
    resid = tau - act.pair_torque(p1, p2, theta, g1, g2, g3)
    expected = k4 * (p1 - p2) * (theta**2 - mean_t2)
    assert np.max(np.abs(resid - expected)) <= 1e-9 * tau_scale
    assert np.max(np.abs(resid)) > 1e-4 * tau_scale  # eq. 2 is not exact for this pair


def test_fit_pair_torque_rank_deficient():
    with pytest.raises(InputError, match="samples"):
        act.fit_pair_torque([1e5, 2e5], [0.0, 0.0], [0.1, 0.2], [1.0, 2.0])
    with pytest.raises(InputError, match="rank"):
        # p2 = 0 and θ constant: (p1 + p2)θ is collinear with p1 − p2
        act.fit_pair_torque(np.linspace(1e5, 5e5, 9), np.zeros(9), np.full(9, 0.2),
                            np.ones(9))
