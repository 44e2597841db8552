"""One design's pneumatics over a population: pressures, assistance, air and valves per wearer.

Composes the flat sub-models — :mod:`exodesign.assistance` (the moments asked),
:mod:`exodesign.pressures` (pair pressures through the catalogue force law), :mod:`exodesign.air`
(braid volume, air per stride) and :mod:`exodesign.valves` (ISO 6358-1 conductance) — on the
per-sample kinematics of :func:`exodesign.kinematics.evaluate`. Pure: no I/O; the wearers,
samples and muscles are array axes.
"""
from __future__ import annotations

import numpy as np
import pandas as pd

from .actuators import get_size
from .air import air_per_stride, consumption_nl_per_min, free_air_litres, muscle_volume
from .assistance import JOINTS, asked_moments
from .errors import DesignError
from .geometry import MUSCLE_NAMES, Design
from .kinematics import evaluate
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


def pneumatic_table(design: Design, gaitset, windows, *, min_pressure: float = 0.2 * BAR,
                    supply_pressure: float = 7.0 * BAR, critical_ratio: float = 0.3) -> pd.DataFrame:
    """Per wearer (S rows) of ``gaitset``: what ``design`` needs to deliver the assistance
    ``windows`` (:class:`exodesign.assistance.AssistWindow`) with the opposing muscle of each
    pair at ``min_pressure`` [Pa gauge], fed from ``supply_pressure`` [Pa gauge] through valves of
    critical ratio ``critical_ratio`` [-].

    Columns (units in the names): ``assistance_reached.<joint>`` and ``feasible_share.<joint>``
    (share of the asked samples delivered within the size's maximum; 1 where nothing is asked),
    ``peak_pressure_bar.<muscle>``, ``air_nl_per_stride.<muscle>`` (isothermal),
    ``air_nl_per_stride.isothermal`` / ``.adiabatic`` (all six), ``consumption_nl_min``
    (isothermal, at the wearer's stride duration), ``valve_c_dm3_s_bar.<muscle>`` (the larger of
    fill and exhaust), ``work_j.<joint>.positive`` / ``.negative`` (the moment delivered).
    NaN where a muscle is stretched past the ideal braid's straight limit (no volume)."""
    if not gaitset.has_moments.all():
        missing = [s for s, h in zip(gaitset.subject_ids, gaitset.has_moments) if not h]
        raise DesignError("<gait set>", "moments", f"{len(missing)} wearer(s) have no joint moments "
                                                   f"(e.g. {missing[0]}): assistance needs them")
    sz = size_arrays(design)
    kin = evaluate(design, gaitset)
    asked = asked_moments(gaitset.moments, gaitset.phase, windows)                      # [S, T, 3]
    res = design_pressures(asked, kin.contraction, kin.moment_arm, sz["diameter"], sz["braid_angle"], sz["k"],
                           min_pressure, sz["max_pressure"])
    V = muscle_volume(kin.contraction, kin.rest_length[:, None, None, :], sz["diameter"], sz["braid_angle"])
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
        cols[f"valve_c_dm3_s_bar.{name}"] = np.maximum(c_fill[0, :, i], c_exh[0, :, i]) / C_UNIT
    cols["air_nl_per_stride.isothermal"] = free_air_litres(iso[0].sum(axis=-1))
    cols["air_nl_per_stride.adiabatic"] = free_air_litres(adi[0].sum(axis=-1))
    cols["consumption_nl_min"] = consumption_nl_per_min(iso[0].sum(axis=-1), dur)
    for j, joint in enumerate(JOINTS):
        cols[f"work_j.{joint}.positive"] = pos[0, :, j]
        cols[f"work_j.{joint}.negative"] = neg[0, :, j]
    return pd.DataFrame(cols)

