"""Pneumatics of designs over a population: pressures, assistance, air and valves per wearer.

Composes the flat sub-models — :mod:`exodesign.assistance` (the moments asked),
:mod:`exodesign.pressures` (pair pressures through the catalogue force law), :mod:`exodesign.air`
(braid volume, air per stride) and :mod:`exodesign.valves` (ISO 6358-1 conductance) — on the
per-sample kinematics of :func:`exodesign.kinematics.evaluate`. Pure: no I/O; the wearers,
samples and muscles are array axes.

Two forms of the same chain:

* :func:`pneumatic_table` — one design, one row per wearer, every quantity (numpy, from the
  per-sample arrays);
* :func:`pneumatic_summary` — B designs × S wearers in one fused pass (numba, the optimizer's
  inner loop): path lengths, moment arms, pressures, volumes, air and valve flow at each sample,
  keeping per wearer only the sums and extremes. Equal to the numpy chain within rounding
  (``tests/unit/test_pneumatics.py``), except past a straight braid, where the numpy volume is
  NaN and the kernel takes the braid's limit, zero volume (a continuation: such a muscle is
  stretched far past every catalogue limit, which the sizing constraints already refuse).
"""
from __future__ import annotations

import numpy as np
import pandas as pd

from dataclasses import dataclass

from .actuators import KERNEL_FASTMATH, get_size
from .air import GAMMA, P_ATM, R_AIR, RHO_N, T_N, T_SUPPLY, air_per_stride, bottle_run_time_s, \
    compressor_power_w, consumption_nl_per_min, free_air_litres, muscle_volume
from .assistance import JOINTS, asked_moments
from .errors import DesignError
from .geometry import MUSCLE_NAMES, Design
from .kinematics import PreparedGait, as_batch, evaluate, numba
from .numba_cache import kernel_array, njit
from .pressures import assistance_reached, design_pressures, joint_work
from .valves import C_UNIT, conductance_for_profile

BAR = 1e5


def size_arrays(design: Design) -> dict:
    """Each muscle's catalogue force law and limit: diameter [m], braid_angle [rad], k [-],
    max_pressure [Pa], arrays [6]."""
    out = {k: np.empty(6) for k in ("diameter", "braid_angle", "k", "max_pressure")}
    for i, m in enumerate(design.muscles):
        if m.size is None:
            raise DesignError(design.name or "<design>", f"muscles.{m.name}.size",
                              "pressures need the muscle's force law: give its catalogue size (10mm, 20mm, 40mm)")
        s = get_size(m.size)
        out["diameter"][i], out["braid_angle"][i], out["k"][i], out["max_pressure"][i] = (
            s.diameter, s.braid_angle, s.k, s.max_pressure)
    return out


def pneumatic_table(design: Design, gaitset, windows=None, *, asked=None, min_pressure: float = 0.2 * BAR,
                    supply_pressure: float = 7.0 * BAR, critical_ratio: float = 0.3, bottle_volume_m3=None,
                    bottle_pressure=None, compressor_efficiency: float = 0.5, compressor_power=None,
                    valve_conductance=None, with_profiles: bool = False):
    """Per wearer (S rows) of ``gaitset``: what ``design`` needs to deliver the assistance
    ``windows`` (:class:`exodesign.assistance.AssistWindow`), or the moments ``asked`` [S, T, 3]
    N·m, with the opposing muscle of each pair at ``min_pressure`` [Pa gauge], fed from
    ``supply_pressure`` [Pa gauge] through valves of critical ratio ``critical_ratio`` [-].

    Columns (units in the names): ``assistance_reached.<joint>`` and ``feasible_share.<joint>``
    (share of the asked samples delivered within the size's maximum; 1 where nothing is asked),
    ``peak_pressure_bar.<muscle>``, ``air_nl_per_stride.<muscle>`` (isothermal),
    ``air_nl_per_stride.isothermal`` / ``.adiabatic`` (all six), ``consumption_nl_min``
    (isothermal, at the wearer's stride duration), ``valve_c_dm3_s_bar.<muscle>`` (the larger of
    fill and exhaust), ``work_j.<joint>.positive`` / ``.negative`` (the moment delivered); with a
    bottle (water volume [m³], fill [Pa gauge]) ``bottle_run_time_min`` (isothermal);
    ``compressor_power_w`` (adiabatic, / ``compressor_efficiency``) for the mean consumption, and
    with a ``compressor_power`` [W] ``compressor_share`` (its power over that: ≥ 1 keeps up); with
    a ``valve_conductance`` [m³/(s·Pa)] ``valve_time_ratio`` (the largest C needed over it: the
    time a step of the profile takes through that valve over the time the profile allows; ≤ 1
    keeps up).
    NaN where a muscle is stretched past the ideal braid's straight limit (no volume).

    With ``with_profiles``: (table, profiles) — profiles a dict of per-sample arrays: ``pressure``
    [S, T, 6] Pa, ``asked`` and ``delivered`` [S, T, 3] N·m, ``phase`` [T]."""
    if (windows is None) == (asked is None):
        raise ValueError("give windows or asked")
    if windows is not None and not gaitset.has_moments.all():
        missing = [s for s, h in zip(gaitset.subject_ids, gaitset.has_moments) if not h]
        raise DesignError("<gait set>", "moments", f"{len(missing)} wearer(s) have no joint moments "
                                                   f"(e.g. {missing[0]}): assistance needs them")
    sz = size_arrays(design)
    kin = evaluate(design, gaitset)
    if asked is None:
        asked = asked_moments(gaitset.moments, gaitset.phase, windows)                  # [S, T, 3]
    asked = np.asarray(asked, dtype=np.float64)
    res = design_pressures(asked, kin.contraction, kin.moment_arm, sz["diameter"], sz["braid_angle"], sz["k"],
                           min_pressure, sz["max_pressure"])
    V = muscle_volume(kin.contraction, kin.rest_length[:, None, None, :], sz["diameter"], sz["braid_angle"])
    vol_ok = np.isfinite(V).all(axis=2)                                                 # [1, S, 6]
    iso, adi = air_per_stride(res.pressure, V, axis=2)                                  # [1, S, 6] kg
    dur = np.asarray(gaitset.duration_s, dtype=np.float64)
    c_fill, c_exh = conductance_for_profile(res.pressure, V, dur[None, :, None], supply_pressure, critical_ratio,
                                            axis=2)
    pos, neg = joint_work(res.delivered, np.asarray(gaitset.rates)[None], dur[None, :, None], axis=2)
    cols: dict[str, np.ndarray] = {"subject_id": np.asarray(gaitset.subject_ids, dtype=object),
                                   "height_m": np.asarray(gaitset.height_m), "mass_kg": np.asarray(gaitset.mass_kg)}
    ask = asked != 0
    for j, joint in enumerate(JOINTS):
        cols[f"assistance_reached.{joint}"] = assistance_reached(asked[:, :, j], res.delivered[0, :, :, j])
        n_ask = ask[:, :, j].sum(axis=1)
        ok = (res.feasible[0, :, :, j] & ask[:, :, j]).sum(axis=1)
        cols[f"feasible_share.{joint}"] = np.where(n_ask > 0, ok / np.maximum(n_ask, 1), 1.0)
    for i, name in enumerate(MUSCLE_NAMES):
        cols[f"peak_pressure_bar.{name}"] = res.pressure[0, :, :, i].max(axis=1) / BAR
        cols[f"air_nl_per_stride.{name}"] = free_air_litres(iso[0, :, i])
        cols[f"valve_c_dm3_s_bar.{name}"] = np.where(vol_ok[0, :, i], np.maximum(c_fill[0, :, i], c_exh[0, :, i]),
                                                     np.nan) / C_UNIT
    cols["air_nl_per_stride.isothermal"] = free_air_litres(iso[0].sum(axis=-1))
    cols["air_nl_per_stride.adiabatic"] = free_air_litres(adi[0].sum(axis=-1))
    cols["consumption_nl_min"] = consumption_nl_per_min(iso[0].sum(axis=-1), dur)
    if bottle_volume_m3 is not None:
        cols["bottle_run_time_min"] = bottle_run_time_s(bottle_volume_m3, bottle_pressure, supply_pressure,
                                                        cols["consumption_nl_min"]) / 60.0
    cols["compressor_power_w"] = compressor_power_w(iso[0].sum(axis=-1) / dur, supply_pressure,
                                                    efficiency=compressor_efficiency)
    if compressor_power is not None:
        cols["compressor_share"] = float(compressor_power) / cols["compressor_power_w"]
    if valve_conductance is not None:
        need = np.stack([cols[f"valve_c_dm3_s_bar.{m}"] for m in MUSCLE_NAMES], axis=-1).max(axis=-1) * C_UNIT
        cols["valve_time_ratio"] = need / float(valve_conductance)
    for j, joint in enumerate(JOINTS):
        cols[f"work_j.{joint}.positive"] = pos[0, :, j]
        cols[f"work_j.{joint}.negative"] = neg[0, :, j]
    table = pd.DataFrame(cols)
    if with_profiles:
        return table, {"pressure": res.pressure[0], "asked": asked, "delivered": res.delivered[0],
                       "phase": np.asarray(gaitset.phase)}
    return table


# ---- the fused chain over B designs ---------------------------------------------------------------
@dataclass(frozen=True)
class PneumaticSummary:
    """Per design and wearer: what the pneumatic chain needs of each muscle over one stride.

    air_isothermal, air_adiabatic : [B, S, 6] kg of air drawn per stride (the two bounds)
    conductance_fill, conductance_exhaust : [B, S, 6] m³/(s·Pa), the ISO 6358-1 C a valve needs
    peak_pressure : [B, S, 6] Pa gauge
    reached : [B, S, 3] share of the asked moment delivered per joint (1 where nothing is asked)
    need_ratio : [B, S, 3] largest pressure needed / the agonist's maximum over the asked samples a
        muscle can deliver (−inf where none)
    cannot : [B, S, 3] number of asked samples no muscle of the pair can pull in the asked sense
    n_asked : [S, 3] number of samples with a moment asked
    """

    air_isothermal: np.ndarray
    air_adiabatic: np.ndarray
    conductance_fill: np.ndarray
    conductance_exhaust: np.ndarray
    peak_pressure: np.ndarray
    reached: np.ndarray
    need_ratio: np.ndarray
    cannot: np.ndarray
    n_asked: np.ndarray

    @property
    def conductance(self) -> np.ndarray:
        """[B, S, 6] m³/(s·Pa): the larger of fill and exhaust."""
        return np.maximum(self.conductance_fill, self.conductance_exhaust)

    @property
    def pressure_violation(self) -> np.ndarray:
        """[B, S]: largest need_ratio − 1 over the joints plus the share of the asked samples that no
        muscle can deliver (≤ 0: every asked sample within the maximum pressure)."""
        share = (self.cannot / np.maximum(self.n_asked, 1)[None]).sum(axis=-1)
        worst = np.where(np.isfinite(self.need_ratio), self.need_ratio, -np.inf).max(axis=-1)
        return np.where(np.isfinite(worst), worst - 1.0, -1.0) + share


if numba is not None:
    from .kinematics import _muscle_coefficients

    _FM = set(KERNEL_FASTMATH) - {"nnan"}      # this kernel meets NaN and inf

    @njit(fastmath=_FM, nogil=True, inline="always")
    def _phi(r, b, inv_1mb):  # pragma: no cover - compiled
        """ISO 6358-1 flow factor, m = 0.5 (inv_1mb = 1/(1 − b))."""
        if r <= b:
            return 1.0
        x = (r - b) * inv_1mb
        if x >= 1.0:
            return 0.0
        return np.sqrt(1.0 - x * x)

    @njit(fastmath=_FM, nogil=True, inline="always")
    def _sample(aa, bb, cc, const, co, si, l0, inv_l0, lt, area, fa, fb, fk, cos_a0, vol_k):  # pragma: no cover
        """(moment arm r [m], force per pressure g [N/Pa], volume V [m³]) of one muscle at one sample;
        inv_l0 = 1/l0, vol_k = π D₀² l₀/(4 sin²α₀ cos α₀)."""
        root = np.sqrt(max(aa + bb * co + cc * si, 1e-300))
        r = -(cc * co - bb * si) * (0.5 / root)
        kappa = (l0 - (const + root - lt)) * inv_l0
        q = 1.0 - fk * kappa
        g = area * (fa * q * q - fb)
        c = min((1.0 - kappa) * cos_a0, 1.0)
        return r, g, vol_k * (1.0 - c * c) * c

    @njit(fastmath=_FM, nogil=True, inline="always")
    def _step(p, v, p0, v0, ps_abs, inv_ps, b_crit, inv_1mb, flow_unit, c_fill, c_exh):  # pragma: no cover
        """A muscle's step from gauge p0 [Pa], volume v0 [m³] to p, v: (Δ(p_abs V) and the adiabatic
        V dp + γ p_abs dV at the mid-point [Pa·m³], and the running largest Δ(p_abs V) over the
        ISO 6358-1 flow of a unit conductance, for fills and for exhausts — ÷ (R T Δt) gives the
        C [m³/(s·Pa)] the step needs). The division is done only where the largest can grow."""
        pa = p + P_ATM
        pa0 = p0 + P_ATM
        d = pa * v - pa0 * v0
        dm = 0.5 * (v + v0) * (p - p0) + GAMMA * 0.5 * (pa + pa0) * (v - v0)
        if d > 0.0:
            unit = flow_unit * ps_abs * _phi(pa * inv_ps, b_crit, inv_1mb)
            if d > c_fill * unit:
                c_fill = d / unit if unit > 0.0 else np.inf
        elif d < 0.0:
            unit = flow_unit * pa0 * _phi(P_ATM / pa0, b_crit, inv_1mb)
            if -d > c_exh * unit:
                c_exh = -d / unit if unit > 0.0 else np.inf
        return d, dm, c_fill, c_exh

    @njit(parallel=True, fastmath=_FM, nogil=True)
    def _pneumatic_kernel(ps, pf, ds, df, tilt, href, heights, cos, sin, asked, duration, rest, tendon,
                          area, fa, fb, fk, pmax, cos_a0, vol_k, p_min, p_supply, b_crit, temperature,
                          air_iso, air_adi, c_fill, c_exh, p_peak, reached, need_ratio, cannot):  # pragma: no cover
        """Per (design, wearer, joint): the pair's pressures at every sample (``pressures`` rule),
        the delivered share, and both muscles' air and valve flow over the closed cycle."""
        B = ps.shape[0]
        S = heights.shape[0]
        T = cos.shape[2]
        rt = R_AIR * temperature
        flow_unit = RHO_N * np.sqrt(T_N / temperature)
        ps_abs = p_supply + P_ATM
        inv_ps = 1.0 / ps_abs
        inv_1mb = 1.0 / (1.0 - b_crit)
        for task in numba.prange(B * S * 3):
            bs = task // 3
            j = task - bs * 3
            bi = bs // S
            s = bs - bi * S
            h = heights[s] / href[bi]
            ct = np.cos(tilt[bi])
            st = np.sin(tilt[bi])
            a = 2 * j
            e = a + 1
            a1, b1, c1, k1 = _muscle_coefficients(ps, pf, ds, df, bi, a, h, ct, st, j)
            a2, b2, c2, k2 = _muscle_coefficients(ps, pf, ds, df, bi, e, h, ct, st, j)
            l01, l02 = rest[bi, a], rest[bi, e]
            il1, il2 = 1.0 / l01, 1.0 / l02
            vk1, vk2 = vol_k[bi, a] * l01, vol_k[bi, e] * l02
            lt1, lt2 = tendon[bi, s, a], tendon[bi, s, e]
            top1, top2 = pmax[bi, a], pmax[bi, e]
            itop1, itop2 = 1.0 / top1, 1.0 / top2
            dt_rt = rt * duration[s] / (T - 1)
            iso1 = iso2 = adi1 = adi2 = cf1 = cf2 = ce1 = ce2 = 0.0
            pk1 = pk2 = 0.0
            num = den = 0.0
            need_max = -np.inf
            nc = 0
            q1 = v1p = q2 = v2p = 0.0
            for t in range(T):
                co = cos[s, j, t]
                si = sin[s, j, t]
                r1, g1, v1 = _sample(a1, b1, c1, k1, co, si, l01, il1, lt1, area[bi, a], fa[bi, a], fb[bi, a],
                                     fk[bi, a], cos_a0[bi, a], vk1)
                r2, g2, v2 = _sample(a2, b2, c2, k2, co, si, l02, il2, lt2, area[bi, e], fa[bi, e], fb[bi, e],
                                     fk[bi, e], cos_a0[bi, e], vk2)
                tau = asked[s, j, t]
                sg = 1.0 if tau > 0.0 else (-1.0 if tau < 0.0 else 0.0)
                lev1 = r1 * g1 if g1 > 0.0 else 0.0
                lev2 = r2 * g2 if g2 > 0.0 else 0.0
                can1 = sg * lev1 > 0.0
                can2 = sg * lev2 > 0.0
                first = can1 and ((not can2) or sg * lev1 >= sg * lev2)
                second = can2 and not first
                p1 = p_min
                p2 = p_min
                if first:
                    need = (tau - r2 * g2 * p_min) / lev1
                    p1 = min(max(need, p_min), top1)
                    need_max = max(need_max, need * itop1)
                elif second:
                    need = (tau - r1 * g1 * p_min) / lev2
                    p2 = min(max(need, p_min), top2)
                    need_max = max(need_max, need * itop2)
                elif sg != 0.0:
                    nc += 1
                if sg != 0.0:
                    got = sg * (r1 * g1 * p1 + r2 * g2 * p2)
                    num += min(max(got, 0.0), abs(tau))
                    den += abs(tau)
                pk1 = max(pk1, p1)
                pk2 = max(pk2, p2)
                if t > 0:
                    d, dm, cf1, ce1 = _step(p1, v1, q1, v1p, ps_abs, inv_ps, b_crit, inv_1mb, flow_unit, cf1, ce1)
                    iso1 += max(d, 0.0)
                    adi1 += max(dm, 0.0)
                    d, dm, cf2, ce2 = _step(p2, v2, q2, v2p, ps_abs, inv_ps, b_crit, inv_1mb, flow_unit, cf2, ce2)
                    iso2 += max(d, 0.0)
                    adi2 += max(dm, 0.0)
                q1, v1p, q2, v2p = p1, v1, p2, v2
            air_iso[bi, s, a] = iso1 / rt
            air_iso[bi, s, e] = iso2 / rt
            air_adi[bi, s, a] = adi1 / (GAMMA * rt)
            air_adi[bi, s, e] = adi2 / (GAMMA * rt)
            c_fill[bi, s, a] = cf1 / dt_rt
            c_fill[bi, s, e] = cf2 / dt_rt
            c_exh[bi, s, a] = ce1 / dt_rt
            c_exh[bi, s, e] = ce2 / dt_rt
            p_peak[bi, s, a] = pk1
            p_peak[bi, s, e] = pk2
            reached[bi, s, j] = num / den if den > 0.0 else 1.0
            need_ratio[bi, s, j] = need_max
            cannot[bi, s, j] = nc


def pneumatic_summary(designs, gait: PreparedGait, asked, duration_s, rest_length, tendon_length, *,
                      diameter, braid_angle, k, max_pressure, min_pressure: float = 0.2 * BAR,
                      supply_pressure: float = 7.0 * BAR, critical_ratio: float = 0.3,
                      temperature: float = T_SUPPLY) -> PneumaticSummary:
    """The pneumatic chain of B designs over S wearers in one fused pass (module docstring).

    Parameters
    ----------
    designs : DesignBatch (B) — its geometry (rest and tendon lengths are the next arguments)
    gait : PreparedGait (S wearers, T samples over one closed cycle)
    asked : [S, T, 3] N·m, the moments asked (:func:`exodesign.assistance.asked_moments`)
    duration_s : [S] s, stride durations
    rest_length : [B, 6] m; tendon_length : [B, S, 6] m
    diameter, braid_angle, k, max_pressure : [B, 6] or [6] (m, rad, -, Pa gauge)
    min_pressure, supply_pressure : Pa gauge; critical_ratio : ISO 6358-1 b [-]; temperature [K]
    """
    if numba is None:  # pragma: no cover
        raise RuntimeError("pneumatic_summary needs numba")
    batch = as_batch(designs)
    B, S, T = batch.n_designs, gait.n_subjects, gait.n_samples
    per = lambda v: np.ascontiguousarray(np.broadcast_to(np.asarray(v, np.float64), (B, 6)))  # noqa: E731
    D, alpha, kk, pmax = per(diameter), per(braid_angle), per(k), per(max_pressure)
    tau = np.ascontiguousarray(np.moveaxis(np.asarray(asked, np.float64), -1, 1))       # [S, 3, T]
    if tau.shape != (S, 3, T):
        raise ValueError(f"asked must be [S={S}, T={T}, 3] N·m, got {np.shape(asked)}")
    if np.isnan(tau).any():
        raise ValueError("asked moments hold NaN (wearers without moments where assistance is asked)")
    out = {n: np.empty((B, S, 6)) for n in ("air_iso", "air_adi", "c_fill", "c_exh", "p_peak")}
    out3 = {n: np.empty((B, S, 3)) for n in ("reached", "need_ratio", "cannot")}
    f = kernel_array                       # inputs read-only float64 C arrays: one signature
    _pneumatic_kernel(f(batch.prox_scaled), f(batch.prox_fixed), f(batch.dist_scaled), f(batch.dist_fixed),
                      f(batch.pelvic_tilt), f(batch.reference_height), f(gait.heights), f(gait.cos), f(gait.sin),
                      f(tau), f(np.broadcast_to(np.asarray(duration_s, np.float64), (S,))), f(per(rest_length)),
                      f(np.broadcast_to(tendon_length, (B, S, 6))), f(np.pi * D * D / 4.0),
                      f(3.0 / np.tan(alpha) ** 2), f(1.0 / np.sin(alpha) ** 2), f(kk), f(pmax), f(np.cos(alpha)),
                      f(np.pi * D * D / (4.0 * np.sin(alpha) ** 2 * np.cos(alpha))), float(min_pressure),
                      float(supply_pressure), float(critical_ratio), float(temperature), out["air_iso"],
                      out["air_adi"], out["c_fill"], out["c_exh"], out["p_peak"], out3["reached"],
                      out3["need_ratio"], out3["cannot"])
    return PneumaticSummary(air_isothermal=out["air_iso"], air_adiabatic=out["air_adi"],
                            conductance_fill=out["c_fill"], conductance_exhaust=out["c_exh"],
                            peak_pressure=out["p_peak"], reached=out3["reached"], need_ratio=out3["need_ratio"],
                            cannot=out3["cannot"].astype(np.int64), n_asked=(tau != 0).sum(axis=2))


def design_pneumatics(design: Design, gaitsets: dict, asked: dict, **kw) -> tuple[pd.DataFrame, dict]:
    """:func:`pneumatic_table` of ``design`` on every gait of ``asked`` (gait → [S, T, 3] N·m for
    ``gaitsets[gait]``; keywords as :func:`pneumatic_table`): (one table, rows wearer × gait with a
    ``gait`` column; gait → profiles)."""
    tables, profiles = [], {}
    for g, tau in asked.items():
        tab, prof = pneumatic_table(design, gaitsets[g], asked=tau, with_profiles=True, **kw)
        tab.insert(0, "gait", g)
        tables.append(tab)
        profiles[g] = prof
    return pd.concat(tables, ignore_index=True), profiles


def table_options(spec) -> dict:
    """:func:`pneumatic_table` keywords [SI] of a study's ``assistance`` block."""
    return dict(min_pressure=spec.min_pressure_bar * BAR, supply_pressure=spec.supply_pressure_bar * BAR,
                critical_ratio=spec.valve_critical_ratio, bottle_volume_m3=spec.bottle_volume_l * 1e-3,
                bottle_pressure=spec.bottle_pressure_bar * BAR, compressor_efficiency=spec.compressor_efficiency,
                compressor_power=spec.compressor_power_w,
                valve_conductance=None if spec.valve_conductance is None else spec.valve_conductance * C_UNIT)
