"""Air: braid volume, air mass and its per-stride bounds in closed form, supplies."""
from __future__ import annotations

import numpy as np
import pytest

from exodesign.actuators import get_size
from exodesign.air import (GAMMA, P_ATM, R_AIR, T_SUPPLY, air_mass, air_per_stride, bottle_run_time_s,
                           compressor_power_w, consumption_nl_per_min, free_air_litres, muscle_volume)

pytestmark = pytest.mark.fast

BAR = 1e5


def test_rest_volume_is_the_cylinder_and_the_largest_is_at_the_neutral_braid_angle():
    s = get_size("20mm")
    l0 = 0.30
    assert muscle_volume(0.0, l0, s.diameter, s.braid_angle) == pytest.approx(np.pi * s.diameter ** 2 * l0 / 4,
                                                                             rel=1e-15)
    kappa = np.linspace(0.0, 0.5, 200001)
    V = muscle_volume(kappa, l0, s.diameter, s.braid_angle)
    k_star = 1 - 1 / (np.sqrt(3) * np.cos(s.braid_angle))          # cos α = 1/√3
    assert kappa[np.argmax(V)] == pytest.approx(k_star, abs=1e-5)
    assert np.all(np.diff(V[kappa < k_star]) > 0)                  # inflating (contracting) adds volume


def test_air_mass_of_an_isometric_muscle_is_pV_over_RT_and_a_stride_takes_the_rise():
    V = 1.2e-4
    p = np.array([0.2, 1.0, 4.0, 6.0, 3.0, 0.2]) * BAR               # closed: last == first
    np.testing.assert_allclose(air_mass(p, V), (p + P_ATM) * V / (R_AIR * T_SUPPLY), rtol=1e-15)
    iso, adi = air_per_stride(p, np.full_like(p, V))
    assert iso == pytest.approx((6.0 - 0.2) * BAR * V / (R_AIR * T_SUPPLY), rel=1e-12)
    assert adi == pytest.approx(iso / GAMMA, rel=1e-12)              # the adiabatic fill: V dp /(γ R T)


def test_a_volume_change_at_constant_pressure_takes_the_same_air_in_both_bounds():
    p = np.full(5, 3.0 * BAR)
    V = np.array([1.0, 1.3, 1.1, 1.2, 1.0]) * 1e-4
    iso, adi = air_per_stride(p, V)
    rise = (0.3 + 0.1) * 1e-4
    assert iso == pytest.approx((3.0 * BAR + P_ATM) * rise / (R_AIR * T_SUPPLY), rel=1e-12)
    assert adi == pytest.approx(iso, rel=1e-12)


def test_free_air_consumption_and_a_bottle():
    m = 1.185e-3                                                   # kg: one normal litre
    assert free_air_litres(m) == pytest.approx(1.0, rel=1e-12)
    assert consumption_nl_per_min(m, 1.2) == pytest.approx(50.0, rel=1e-12)
    # 1 L at 200 bar used down to 6 bar: 194 NL; at 19.4 NL/min, 10 minutes
    assert bottle_run_time_s(1e-3, 200 * BAR, 6 * BAR, 19.4) == pytest.approx(600.0, rel=1e-12)


def test_compression_power_isothermal_below_adiabatic():
    iso = compressor_power_w(1e-3, 6 * BAR, adiabatic=False)
    adi = compressor_power_w(1e-3, 6 * BAR, adiabatic=True)
    ratio = (6 * BAR + P_ATM) / P_ATM
    assert iso == pytest.approx(1e-3 * R_AIR * T_SUPPLY * np.log(ratio), rel=1e-12)
    assert adi > iso
    assert compressor_power_w(1e-3, 6 * BAR, efficiency=0.5) == pytest.approx(2 * adi, rel=1e-12)


def test_a_stretch_past_a_straight_braid_has_no_volume():
    s = get_size("20mm")
    k_straight = 1 - 1 / np.cos(s.braid_angle)                      # ≈ −10 %: cos α = 1
    V = muscle_volume(np.array([0.0, k_straight + 1e-6, k_straight - 1e-3]), 0.3, s.diameter, s.braid_angle)
    assert np.isfinite(V[:2]).all() and np.isnan(V[2])
