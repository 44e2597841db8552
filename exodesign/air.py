"""Air: the internal volume of a McKibben muscle, the air a pressure profile takes, and supplies.

Volume — the ideal braided cylinder (Chou & Hannaford 1996): a braid of thread length b wound
N times keeps b and N as it deforms, so with L = b cos α and D = b sin α /(Nπ),
V = π D² L / 4 = b³ sin²α cos α /(4π N²). At rest (contraction κ = 0) L = l₀, D = D₀, α = α₀;
at contraction κ, cos α = (1 − κ) cos α₀ and

    V(κ) = V₀ · sin²α cos α / (sin²α₀ cos α₀),   V₀ = π D₀² l₀ / 4.

The end fittings and the wall thickness are ignored (the model's volume is the braid's); the
catalogue's Tondu–Lopez factor k corrects the force, not the volume.

Air taken per stride — from the gauge pressure p(τ) [Pa] and volume V(τ) [m³] of a closed cycle:
every increase of the air mass in the muscle is drawn from the supply, every decrease is
exhausted. Two bounds: isothermal (slow fills, the air at the supply temperature T), dm =
d(p_abs V)/(R T); adiabatic (fast fills, no heat exchange during a fill, the supply at T),
dm = (V dp + γ p_abs dV)/(γ R T). Free air [NL] at ISO 8778 standard reference atmosphere
(ANR: 20 °C, 100 kPa, 65 % RH): ρ_n = 1.185 kg/m³.

Supplies — a bottle of water volume V_b at p_b (gauge) holds V_b (p_b − p_s)/p_n of free air
above the regulated supply pressure p_s (isothermal expansion); a compressor delivering a mass
flow ṁ at p_s needs the (isothermal or adiabatic) compression power ṁ w / η.

Units: SI inside (Pa gauge unless named ``_abs``, m³, kg, s, K); NL and NL/min only at the
output edge, labelled.
"""
from __future__ import annotations

import numpy as np

R_AIR = 287.05          # J/(kg·K), dry air
GAMMA = 1.4             # cp/cv of air
P_ATM = 101_325.0       # Pa, ambient (absolute) for gauge → absolute
P_N = 100_000.0         # Pa, ISO 8778 reference pressure
T_N = 293.15            # K, ISO 8778 reference temperature
RHO_N = 1.185           # kg/m³, ISO 8778 (ANR) air density
T_SUPPLY = 293.15       # K, supply air temperature (default)


def muscle_volume(contraction, rest_length, diameter, braid_angle) -> np.ndarray:
    """Internal volume [m³] of the ideal braided cylinder at contraction κ [-] (module docstring);
    rest_length l₀ [m], diameter D₀ [m], braid angle α₀ [rad] at rest (broadcast). NaN outside
    the braid's geometry: stretched past a straight braid (cos α > 1), far beyond any
    catalogue stretch limit."""
    kappa = np.asarray(contraction, dtype=np.float64)
    a0 = np.asarray(braid_angle, dtype=np.float64)
    c = (1.0 - kappa) * np.cos(a0)
    v0 = np.pi * np.asarray(diameter, dtype=np.float64) ** 2 * np.asarray(rest_length, dtype=np.float64) / 4.0
    v = v0 * (1.0 - c * c) * c / (np.sin(a0) ** 2 * np.cos(a0))
    return np.where((c > 0.0) & (c <= 1.0), v, np.nan)


def air_mass(pressure, volume, temperature=T_SUPPLY) -> np.ndarray:
    """Air mass [kg] in a volume [m³] at gauge pressure [Pa]: (p + p_atm) V /(R T)."""
    return (np.asarray(pressure, dtype=np.float64) + P_ATM) * np.asarray(volume, dtype=np.float64) / (
        R_AIR * np.asarray(temperature, dtype=np.float64))


def air_per_stride(pressure, volume, axis=-1, temperature=T_SUPPLY) -> tuple[np.ndarray, np.ndarray]:
    """(isothermal, adiabatic) air mass [kg] drawn from the supply over one closed cycle of
    gauge pressures [Pa] and volumes [m³] sampled along ``axis`` (last sample == first): the sum
    of the mass increases between samples (module docstring)."""
    p = np.moveaxis(np.asarray(pressure, dtype=np.float64), axis, -1) + P_ATM
    V = np.moveaxis(np.asarray(volume, dtype=np.float64), axis, -1)
    T = np.asarray(temperature, dtype=np.float64)
    d_pV = np.diff(p * V, axis=-1)
    iso = np.clip(d_pV, 0.0, None).sum(axis=-1) / (R_AIR * T)
    # adiabatic: V dp + γ p dV, evaluated at the mid-point of each step
    pm, Vm = 0.5 * (p[..., 1:] + p[..., :-1]), 0.5 * (V[..., 1:] + V[..., :-1])
    dm = (Vm * np.diff(p, axis=-1) + GAMMA * pm * np.diff(V, axis=-1)) / (GAMMA * R_AIR * T)
    adi = np.clip(dm, 0.0, None).sum(axis=-1)
    return iso, adi


def free_air_litres(mass_kg) -> np.ndarray:
    """Free-air volume [NL] (ISO 8778 normal litres) of an air mass [kg]."""
    return np.asarray(mass_kg, dtype=np.float64) / RHO_N * 1e3


def consumption_nl_per_min(mass_per_stride_kg, stride_duration_s) -> np.ndarray:
    """Mean air consumption [NL/min] at one stride per ``stride_duration_s`` [s]."""
    return free_air_litres(mass_per_stride_kg) * 60.0 / np.asarray(stride_duration_s, dtype=np.float64)


def bottle_run_time_s(bottle_volume_m3, bottle_pressure, supply_pressure, consumption_nl_min) -> np.ndarray:
    """Run time [s] of a bottle of water volume [m³] filled to ``bottle_pressure`` [Pa gauge],
    used down to the regulated ``supply_pressure`` [Pa gauge], at a consumption [NL/min]
    (isothermal expansion; free air at ISO 8778 p_n)."""
    free_nl = np.asarray(bottle_volume_m3, dtype=np.float64) * (
        np.asarray(bottle_pressure, dtype=np.float64) - np.asarray(supply_pressure, dtype=np.float64)) / P_N * 1e3
    return 60.0 * np.clip(free_nl, 0.0, None) / np.asarray(consumption_nl_min, dtype=np.float64)


def compressor_power_w(mass_flow_kg_s, supply_pressure, efficiency=1.0, adiabatic=True,
                       temperature=T_SUPPLY) -> np.ndarray:
    """Shaft power [W] to deliver ``mass_flow_kg_s`` [kg/s] at ``supply_pressure`` [Pa gauge]
    from the ambient: adiabatic w = c_p T ((p_abs/p_atm)^((γ−1)/γ) − 1) or isothermal
    w = R T ln(p_abs/p_atm) [J/kg], divided by ``efficiency``."""
    ratio = (np.asarray(supply_pressure, dtype=np.float64) + P_ATM) / P_ATM
    T = np.asarray(temperature, dtype=np.float64)
    if adiabatic:
        w = GAMMA / (GAMMA - 1.0) * R_AIR * T * (ratio ** ((GAMMA - 1.0) / GAMMA) - 1.0)
    else:
        w = R_AIR * T * np.log(ratio)
    return np.asarray(mass_flow_kg_s, dtype=np.float64) * w / np.asarray(efficiency, dtype=np.float64)
