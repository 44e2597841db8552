"""Valves: ISO 6358-1 flow through a valve, the conductance a profile needs, fill and exhaust times.

ISO 6358-1:2013 flow-rate characteristic of a pneumatic component, with sonic conductance C,
critical back-pressure ratio b and subsonic index m (0.5 when not measured), upstream absolute
pressure p₁ at temperature T₁, downstream p₂:

    q_m = C ρ₀ p₁ √(T₀/T₁)                                   for p₂/p₁ ≤ b   (choked)
    q_m = C ρ₀ p₁ √(T₀/T₁) [1 − ((p₂/p₁ − b)/(1 − b))²]^m     for b < p₂/p₁ ≤ 1

with the ISO 8778 reference ρ₀ = 1.185 kg/m³, T₀ = 293.15 K. Catalogue C is given in
dm³/(s·bar) (× :data:`C_UNIT` → m³/(s·Pa)).

Filling a volume V (fixed, or the muscle's at the sample) from a supply at p_s: isothermal
dp/dt = R T q_m(p_s, p)/V, adiabatic dp/dt = γ R T q_m/V (faster); exhausting to the ambient:
the chamber upstream, dp/dt = −R T q_m(p, p_atm)/V (isothermal). Pressures are absolute inside
this module's flow law (``_abs``) and gauge at its edges where named so.
"""
from __future__ import annotations

import numpy as np
from scipy.integrate import quad

from .air import GAMMA, P_ATM, R_AIR, RHO_N, T_N, T_SUPPLY

#: 1 dm³/(s·bar) in m³/(s·Pa).
C_UNIT = 1e-3 / 1e5


def flow_factor(pressure_ratio, b, m=0.5) -> np.ndarray:
    """φ(p₂/p₁) of ISO 6358-1 [-]: 1 when choked, else [1 − ((r − b)/(1 − b))²]^m; 0 at r ≥ 1."""
    r = np.asarray(pressure_ratio, dtype=np.float64)
    b = np.asarray(b, dtype=np.float64)
    x = np.clip((r - b) / (1.0 - b), 0.0, 1.0)
    return np.where(r <= b, 1.0, (1.0 - x * x) ** m)


def mass_flow(C, b, p1_abs, p2_abs, T1=T_SUPPLY, m=0.5) -> np.ndarray:
    """Mass flow [kg/s] from p1_abs to p2_abs [Pa absolute] through conductance C [m³/(s·Pa)]
    and critical ratio b [-] (ISO 6358-1; 0 where p2 ≥ p1)."""
    p1 = np.asarray(p1_abs, dtype=np.float64)
    return np.asarray(C, dtype=np.float64) * RHO_N * p1 * np.sqrt(T_N / np.asarray(T1, dtype=np.float64)) * \
        flow_factor(np.asarray(p2_abs, dtype=np.float64) / p1, b, m)


def conductance_needed(mass_flow_kg_s, b, p1_abs, p2_abs, T1=T_SUPPLY, m=0.5) -> np.ndarray:
    """The sonic conductance C [m³/(s·Pa)] that passes ``mass_flow_kg_s`` [kg/s] from p1_abs to
    p2_abs [Pa absolute] at critical ratio b (inf where p2 ≥ p1: nothing flows that way)."""
    unit = mass_flow(1.0, b, p1_abs, p2_abs, T1, m)
    with np.errstate(divide="ignore"):
        return np.where(unit > 0, np.asarray(mass_flow_kg_s, dtype=np.float64) / unit, np.inf)


def fill_time(volume, p_start, p_end, supply_pressure, C, b, *, adiabatic=False, m=0.5,
              temperature=T_SUPPLY) -> float:
    """Time [s] to fill a fixed ``volume`` [m³] from ``p_start`` to ``p_end`` [Pa gauge] from a
    supply at ``supply_pressure`` [Pa gauge] through (C [m³/(s·Pa)], b): ∫ V dp /(κ R T q_m)
    with κ = 1 (isothermal) or γ (adiabatic); inf if p_end ≥ the supply."""
    ps = float(supply_pressure) + P_ATM
    p0, p1 = float(p_start) + P_ATM, float(p_end) + P_ATM
    if p1 >= ps:
        return float("inf")
    if p1 <= p0:
        return 0.0
    k = GAMMA if adiabatic else 1.0
    rate = lambda p: k * R_AIR * temperature * float(mass_flow(C, b, ps, p, temperature, m)) / volume  # noqa: E731
    edge = min(max(b * ps, p0), p1)                 # choked below p = b·p_s: a constant rate
    t = (edge - p0) / rate(p0) if edge > p0 else 0.0
    if p1 > edge:
        t += quad(lambda p: 1.0 / rate(p), edge, p1, limit=200)[0]
    return t


def exhaust_time(volume, p_start, p_end, C, b, *, m=0.5, temperature=T_SUPPLY) -> float:
    """Time [s] to exhaust a fixed ``volume`` [m³] from ``p_start`` down to ``p_end`` [Pa gauge] to
    the ambient through (C, b), isothermal; inf if p_end ≤ 0 gauge is asked (the ambient is only
    approached)."""
    p0, p1 = float(p_start) + P_ATM, float(p_end) + P_ATM
    if p1 <= P_ATM:
        return float("inf")
    if p1 >= p0:
        return 0.0
    rate = lambda p: R_AIR * temperature * float(mass_flow(C, b, p, P_ATM, temperature, m)) / volume  # noqa: E731
    return quad(lambda p: 1.0 / rate(p), p1, p0, limit=200)[0]


def conductance_for_profile(pressure, volume, duration_s, supply_pressure, b, axis=-1, m=0.5,
                            temperature=T_SUPPLY) -> tuple[np.ndarray, np.ndarray]:
    """(fill, exhaust) sonic conductance [m³/(s·Pa)] a valve needs to follow a closed pressure
    profile [Pa gauge] of a muscle whose volume [m³] changes with it, samples equally spaced
    over ``duration_s`` [s] along ``axis``: at every step the isothermal mass flow
    Δ(p_abs V)/(R T Δt) in (from the supply at ``supply_pressure`` [Pa gauge], into the chamber
    at the step's end pressure) or out (from the chamber at the step's start pressure to the
    ambient), divided by the ISO 6358-1 flow a unit conductance passes there; the largest over
    the cycle (inf where the profile reaches the supply pressure while still filling)."""
    p = np.moveaxis(np.asarray(pressure, dtype=np.float64), axis, -1) + P_ATM
    V = np.moveaxis(np.asarray(volume, dtype=np.float64), axis, -1)
    n = p.shape[-1]
    dt = np.asarray(duration_s, dtype=np.float64)[..., None] / (n - 1)
    q = np.diff(p * V, axis=-1) / (R_AIR * temperature * dt)          # kg/s per step, + in
    ps = np.asarray(supply_pressure, dtype=np.float64)[..., None] + P_ATM
    fill_unit = mass_flow(1.0, b, ps, p[..., 1:], temperature, m)
    exhaust_unit = mass_flow(1.0, b, p[..., :-1], P_ATM, temperature, m)
    with np.errstate(divide="ignore", invalid="ignore"):
        c_fill = np.where(q > 0, np.where(fill_unit > 0, q / fill_unit, np.inf), 0.0)
        c_exh = np.where(q < 0, np.where(exhaust_unit > 0, -q / exhaust_unit, np.inf), 0.0)
    return c_fill.max(axis=-1), c_exh.max(axis=-1)
