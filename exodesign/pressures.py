"""Pressures of an antagonistic pair of McKibben muscles that deliver an asked joint moment.

At every sample of a joint: the asked moment τ* [N·m] (sign of an internal moment: + in the
direction of a positive angle — flexion, dorsiflexion), the moment arms r₁, r₂ [m] of the pair's
two muscles (:class:`exodesign.kinematics.Kinematics`: positive where shortening the muscle
increases the angle) and their force per unit pressure g = F/p [N/Pa] at the sample's
contraction. The catalogue force law (Tondu–Lopez, :func:`exodesign.actuators.mckibben_force`)
is linear in the gauge pressure, F = g(κ)·p with g = (π D₀²/4)(a(1 − kκ)² − b), so its inverse
for p is a division; where g ≤ 0 (contracted past the zero-force point) the muscle cannot pull
at any pressure.

The moment delivered is τ = r₁ g₁ p₁ + r₂ g₂ p₂. Rule (:func:`pair_pressures`): the muscle that
can pull in the sense of τ* (r·τ* > 0 and g > 0; the larger r·g if both can) is the agonist;
the other is held at the stated minimum pressure p_min (pre-pressure: a slack muscle buckles
and its braid wears), and the agonist takes

    p_ag = max(p_min, (τ* − r_op g_op p_min) / (r_ag g_ag))

A sample is infeasible where p_ag exceeds the size's maximum (the agonist is then at p_max and
delivers less than asked) or no muscle can pull in the asked sense (both at p_min). Where
τ* = 0 both muscles are at p_min; their residual moment is part of what is delivered.

Shapes broadcast (e.g. [B, S, T] per joint); pressures are gauge [Pa], forces [N], moments
[N·m]. No I/O, no loop over wearers or samples.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .actuators import force_coefficients


def force_per_pressure(contraction, diameter, braid_angle, k=1.0) -> np.ndarray:
    """g = F/p [N/Pa] of the Tondu–Lopez law at contraction κ [-] (> 0 shortening):
    (π D₀²/4)(a(1 − kκ)² − b), a = 3/tan²α₀, b = 1/sin²α₀; ≤ 0 where the muscle cannot pull.

    contraction [...] -, diameter [m], braid_angle [rad], k [-] (broadcast)."""
    kappa = np.asarray(contraction, dtype=np.float64)
    area, a, b = force_coefficients(1.0, np.asarray(diameter, dtype=np.float64),
                                    np.asarray(braid_angle, dtype=np.float64))
    return area * (a * (1.0 - np.asarray(k, dtype=np.float64) * kappa) ** 2 - b)


@dataclass(frozen=True)
class PairPressures:
    """Pressures of one antagonistic pair over samples (every array the broadcast shape).

    p1, p2 : gauge pressures [Pa] of the pair's first and second muscle
    delivered : moment the pair delivers at those pressures [N·m]
    feasible : bool — the asked moment is delivered within the maximum pressure
    agonist : int8 — 1 or 2, the muscle that pulls; 0 where none pulls (τ* = 0, or none can)
    """

    p1: np.ndarray
    p2: np.ndarray
    delivered: np.ndarray
    feasible: np.ndarray
    agonist: np.ndarray


def pair_pressures(asked, r1, r2, g1, g2, p_min, p_max, p_max2=None) -> PairPressures:
    """Pressures that deliver ``asked`` [N·m] with moment arms r1, r2 [m] and forces per pressure
    g1, g2 [N/Pa] (module docstring for the rule); ``p_min`` ≥ 0 and the maximum pressure
    ``p_max`` [Pa] of muscle 1 (``p_max2`` of muscle 2, default the same), broadcastable."""
    tau = np.asarray(asked, dtype=np.float64)
    r1, r2, g1, g2 = (np.asarray(v, dtype=np.float64) for v in (r1, r2, g1, g2))
    tau, r1, r2, g1, g2 = np.broadcast_arrays(tau, r1, r2, g1, g2)
    p_min = np.broadcast_to(np.asarray(p_min, dtype=np.float64), tau.shape)
    p_max1 = np.broadcast_to(np.asarray(p_max, dtype=np.float64), tau.shape)
    p_max2 = p_max1 if p_max2 is None else np.broadcast_to(np.asarray(p_max2, dtype=np.float64), tau.shape)
    s = np.sign(tau)
    lever1 = np.where(g1 > 0, r1 * g1, 0.0)         # moment per pascal [N·m/Pa] a muscle can pull with
    lever2 = np.where(g2 > 0, r2 * g2, 0.0)
    can1, can2 = s * lever1 > 0, s * lever2 > 0
    first = can1 & (~can2 | (s * lever1 >= s * lever2))
    second = can2 & ~first
    lever_ag = np.where(first, lever1, np.where(second, lever2, 1.0))
    lever_op = np.where(first, r2 * g2, r1 * g1)
    with np.errstate(divide="ignore", invalid="ignore"):
        need = (tau - lever_op * p_min) / lever_ag
    pulls = first | second
    p_max = np.where(second, p_max2, p_max1)          # the agonist's
    p_ag = np.where(pulls, np.clip(need, p_min, p_max), p_min)
    p1 = np.where(first, p_ag, p_min)
    p2 = np.where(second, p_ag, p_min)
    delivered = r1 * g1 * p1 + r2 * g2 * p2
    feasible = np.where(tau == 0, True, pulls & (need <= p_max * (1 + 1e-12)))
    agonist = np.where(first, 1, np.where(second, 2, 0)).astype(np.int8)
    return PairPressures(p1=p1, p2=p2, delivered=delivered, feasible=feasible, agonist=agonist)


def assistance_reached(asked, delivered, axis=-1) -> np.ndarray:
    """Share of the asked moment delivered [-]: Σ min(τ·sign τ*, |τ*|) / Σ |τ*| over ``axis``
    (the samples), counting only the asked sense; 1 where nothing is asked."""
    tau = np.asarray(asked, dtype=np.float64)
    got = np.asarray(delivered, dtype=np.float64) * np.sign(tau)
    num = np.minimum(np.clip(got, 0.0, None), np.abs(tau)).sum(axis=axis)
    den = np.abs(tau).sum(axis=axis)
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.where(den > 0, num / den, 1.0)


def joint_work(moment, rate, duration_s, axis=-1) -> tuple[np.ndarray, np.ndarray]:
    """(positive, negative) work per stride [J] of a moment [N·m] at joint rate dθ/dt [rad/s]
    over one closed cycle of ``duration_s`` [s] (samples equally spaced on τ = 0…1 along
    ``axis``, last == first): ∫ max(τω, 0) dt and ∫ min(τω, 0) dt (trapezoid rule)."""
    P = np.asarray(moment, dtype=np.float64) * np.asarray(rate, dtype=np.float64)
    P = np.moveaxis(P, axis, -1)
    n = P.shape[-1]
    dt = np.asarray(duration_s, dtype=np.float64)[..., None] / (n - 1)
    pos, neg = np.clip(P, 0.0, None), np.clip(P, None, 0.0)
    trap = lambda y: ((y[..., 1:] + y[..., :-1]) * 0.5 * dt).sum(axis=-1)  # noqa: E731
    return trap(pos), trap(neg)


#: The pairs of the six muscles (``exodesign.geometry.MUSCLE_NAMES``): hip, knee, ankle.
PAIRS = ((0, 1), (2, 3), (4, 5))


@dataclass(frozen=True)
class DesignPressures:
    """Pressures of the six muscles of B designs over S wearers' cycles of T samples.

    pressure : [B, S, T, 6] Pa (gauge); delivered : [B, S, T, 3] N·m (hip, knee, ankle);
    feasible : [B, S, T, 3] bool; agonist : [B, S, T, 3] int8 (muscle index 0…5, −1: none)
    """

    pressure: np.ndarray
    delivered: np.ndarray
    feasible: np.ndarray
    agonist: np.ndarray


def design_pressures(asked, contraction, moment_arm, diameter, braid_angle, k, p_min, p_max) -> DesignPressures:
    """Pressures of every pair (:func:`pair_pressures`) for asked moments ``asked`` [S, T, 3] or
    [B, S, T, 3] N·m, with each muscle's contraction [B, S, T, 6] (-, > 0 shortening) and moment
    arm [B, S, T, 6] m (:class:`exodesign.kinematics.Kinematics`), its size's diameter [m],
    braid angle [rad], k [-] and maximum pressure [Pa] ([B, 6] or [6]) and the minimum
    pressure ``p_min`` [Pa]."""
    kap = np.asarray(contraction, dtype=np.float64)
    r = np.asarray(moment_arm, dtype=np.float64)
    B, S, T, _ = kap.shape
    per = lambda v: np.broadcast_to(np.asarray(v, dtype=np.float64), (B, 6))[:, None, None, :]  # noqa: E731
    g = force_per_pressure(kap, per(diameter), per(braid_angle), per(k))
    pmax = np.broadcast_to(per(p_max), kap.shape)
    tau = np.broadcast_to(np.asarray(asked, dtype=np.float64), (B, S, T, 3))
    pressure = np.empty(kap.shape)
    delivered = np.empty((B, S, T, 3))
    feasible = np.empty((B, S, T, 3), dtype=bool)
    agonist = np.empty((B, S, T, 3), dtype=np.int8)
    for j, (a, b) in enumerate(PAIRS):          # three joints, each a whole-array operation
        res = pair_pressures(tau[..., j], r[..., a], r[..., b], g[..., a], g[..., b], p_min, pmax[..., a],
                             pmax[..., b])
        pressure[..., a], pressure[..., b] = res.p1, res.p2
        delivered[..., j] = res.delivered
        feasible[..., j] = res.feasible
        agonist[..., j] = np.where(res.agonist == 1, a, np.where(res.agonist == 2, b, -1))
    return DesignPressures(pressure=pressure, delivered=delivered, feasible=feasible, agonist=agonist)
