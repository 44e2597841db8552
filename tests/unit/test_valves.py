"""ISO 6358-1 flow, the conductance inverse, fill and exhaust times against solve_ivp."""
from __future__ import annotations

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from exodesign.air import GAMMA, P_ATM, R_AIR, RHO_N, T_SUPPLY
from exodesign.valves import C_UNIT, conductance_needed, exhaust_time, fill_time, flow_factor, mass_flow

pytestmark = pytest.mark.fast

BAR = 1e5


def test_choked_flow_and_the_subsonic_ellipse():
    C, b = 1.0 * C_UNIT, 0.3
    p1 = 7 * BAR
    choked = mass_flow(C, b, p1, 0.2 * p1)
    assert choked == pytest.approx(C * RHO_N * p1, rel=1e-15)           # T₁ = T₀
    assert mass_flow(C, b, p1, b * p1) == pytest.approx(choked, rel=1e-15)
    r = 0.65
    assert flow_factor(r, b) == pytest.approx(np.sqrt(1 - ((r - b) / (1 - b)) ** 2), rel=1e-15)
    assert mass_flow(C, b, p1, p1) == 0.0
    q = mass_flow(C, b, p1, 0.8 * p1)
    assert conductance_needed(q, b, p1, 0.8 * p1) == pytest.approx(C, rel=1e-12)


def _ode_time(rhs, p0, p1):
    hit = lambda t, y: y[0] - p1  # noqa: E731
    hit.terminal = True
    sol = solve_ivp(rhs, (0, 100.0), [p0], events=hit, rtol=1e-10, atol=1e-3, max_step=1e-3)
    return sol.t_events[0][0]


@pytest.mark.parametrize("adiabatic", [False, True])
def test_fill_time_of_a_fixed_volume_matches_the_flow_equation(adiabatic):
    V, C, b, ps = 0.2e-3, 0.5 * C_UNIT, 0.35, 6 * BAR
    k = GAMMA if adiabatic else 1.0

    def rhs(t, y):
        return [k * R_AIR * T_SUPPLY * float(mass_flow(C, b, ps + P_ATM, y[0])) / V]

    ours = fill_time(V, 0.0, 5.5 * BAR, ps, C, b, adiabatic=adiabatic)
    ref = _ode_time(rhs, P_ATM, 5.5 * BAR + P_ATM)
    assert ours == pytest.approx(ref, rel=1e-6)          # the quadrature against the ODE (ISO asks 1 %)
    assert fill_time(V, 0.0, 6.0 * BAR, ps, C, b) == float("inf")


def test_exhaust_time_matches_the_flow_equation():
    V, C, b = 0.2e-3, 0.5 * C_UNIT, 0.35

    def rhs(t, y):
        return [-R_AIR * T_SUPPLY * float(mass_flow(C, b, y[0], P_ATM)) / V]

    ours = exhaust_time(V, 6 * BAR, 0.3 * BAR, C, b)
    hit = lambda t, y: y[0] - (0.3 * BAR + P_ATM)  # noqa: E731
    hit.terminal = True
    sol = solve_ivp(rhs, (0, 100.0), [6 * BAR + P_ATM], events=hit, rtol=1e-10, atol=1e-3, max_step=1e-3)
    assert ours == pytest.approx(sol.t_events[0][0], rel=1e-6)


def test_the_conductance_a_profile_needs_is_the_one_that_follows_it():
    """A fixed volume filled at a constant isothermal rate below the choked limit: the profile's
    conductance is the rate over the unit flow at the end pressure; a valve of exactly that C
    fills the step in the step's time."""
    from exodesign.valves import conductance_for_profile

    V, T, b, ps = 0.2e-3, 1.0, 0.3, 6 * BAR
    p = np.array([0.2, 1.0, 1.5, 1.0, 0.2]) * BAR                    # closed, 4 steps of 0.25 s
    c_fill, c_exh = conductance_for_profile(p, np.full(5, V), T, ps, b)
    q_max = 0.8 * BAR * V / (R_AIR * T_SUPPLY * 0.25)                # the first step's rise
    assert c_fill == pytest.approx(q_max / float(mass_flow(1.0, b, ps + P_ATM, 1.0 * BAR + P_ATM)), rel=1e-12)
    q_out = 0.8 * BAR * V / (R_AIR * T_SUPPLY * 0.25)
    assert c_exh == pytest.approx(q_out / float(mass_flow(1.0, b, 1.0 * BAR + P_ATM, P_ATM)), rel=1e-12)
    # the step from 0.2 to 1.0 bar through exactly c_fill: the choked fill lasts 0.25 s at most
    assert fill_time(V, 0.2 * BAR, 1.0 * BAR, ps, float(c_fill), b) <= 0.25 * (1 + 1e-9)
