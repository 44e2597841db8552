"""What each export format holds, built in memory (files are written by :mod:`.command`).

* ``yaml``: :meth:`Design.to_yaml` of the design (the file ``exodesign evaluate`` loads).
* ``osim``: :func:`exodesign.engines.opensim_model.build_opensim_model` at the wearer's height,
  McKibbenActuator control limits [0, p_max] Pa per muscle, coordinate ranges from the gait
  data's angle span (± 10°), a provenance note in ``credits``.
* ``mjcf``: :func:`exodesign.engines.mujoco_model.mjcf_build` at the wearer's height (sites,
  spatial tendons, ``general`` actuators with ``gear="-1"`` whose affine gain is the
  least-squares line of the Tondu–Lopez force per pressure over the contraction span of the
  gait data, hinge ranges from the gait data's angle span ± 10°, ``angle="radian"``, numbers
  by ``repr``), ``ctrlrange`` [0, p_max] per muscle, a provenance comment and ``<custom>``
  numeric fields with the McKibben data and the fit error.
* ``mot``: the population's mean joint-angle cycle of one gait in the OpenSim coordinate names
  and signs of the exported ``.osim`` (degrees, ``inDegrees=yes``).
"""
from __future__ import annotations

import math

import numpy as np

from ..actuators import CATALOGUE, get_size
from ..errors import InputError
from ..geometry import MUSCLE_NAMES, Design
from ..kinematics import design_tendon_lengths, standing_path_lengths

#: Body heights an export accepts [m] (the design-file range of ``reference_height_m``).
HEIGHT_RANGE_M = (0.5, 2.5)
KNEE_CONVENTIONS = ("flexion", "gait2392")


def catalogue_size(design: Design, i: int):
    """The catalogue size of muscle ``i``: its ``size``, else the entry of nearest diameter
    (the rule of ``exodesign.engines._common.mckibben_parameters``)."""
    m = design.muscles[i]
    if m.size:
        return get_size(m.size)
    return min(CATALOGUE.values(), key=lambda s: abs(s.diameter - m.diameter))


def pressure_limits(design: Design, study=None) -> np.ndarray:
    """Largest gauge pressure [6] Pa of each muscle: its catalogue size's ``max_pressure``,
    capped by the study's ``limits.max_pressure_pa`` when exporting from a run."""
    p = np.array([catalogue_size(design, i).max_pressure for i in range(6)], float)
    cap = None if study is None else study.limits.max_pressure_pa
    return np.minimum(p, cap) if cap is not None else p


def export_height(design: Design, height, source: str) -> float:
    """The body height [m] of the exported model: ``height`` or the design's reference height.

    Raises InputError (field ``--height``) for a non-number, a height outside 0.5–2.5 m, or a
    height at which a tendon would be negative or a muscle would have no length standing.
    """
    if height is None:
        return float(design.reference_height)
    try:
        h = float(height)
    except (TypeError, ValueError):
        raise InputError(source, "--height", f"not a number: {height!r}") from None
    lo, hi = HEIGHT_RANGE_M
    if not math.isfinite(h) or not lo < h < hi:
        hint = " (metres, not centimetres)" if math.isfinite(h) and 50 < h < 250 else ""
        raise InputError(source, "--height", f"must be a body height in metres between {lo:g} and {hi:g}, "
                                             f"got {height!r}{hint}")
    lt = np.asarray(design_tendon_lengths(design, h), float).reshape(6)
    L0 = np.asarray(standing_path_lengths(design, h), float).reshape(6)
    for i, name in enumerate(MUSCLE_NAMES):
        if lt[i] < 0:
            raise InputError(source, "--height", f"at {h:g} m the {name} tendon would be {lt[i]:.4g} m (< 0): "
                                                 "this design does not fit a wearer of that height")
        if L0[i] - lt[i] <= 0:
            raise InputError(source, "--height", f"at {h:g} m the {name} muscle would have no length standing "
                                                 f"(path {L0[i]:.4g} m ≤ tendon {lt[i]:.4g} m)")
    return h


def muscle_table(design: Design, height: float, max_pressure) -> list[dict]:
    """Per muscle: size, l0, D0, α0, k, l*, thread length, turns, cord length, p_max."""
    from ..engines._common import leg_geometry, mckibben_parameters

    geo = leg_geometry(design, height)
    rows = []
    for i, name in enumerate(MUSCLE_NAMES):
        par = mckibben_parameters(geo, i)
        size = catalogue_size(design, i)
        rows.append({
            "name": name, "size": design.muscles[i].size, "catalogue_size": size.name,
            "rest_length": float(geo.rest_length[i]), "diameter": float(geo.diameter[i]),
            "braid_angle": par.braid_angle, "k": par.k, "tendon_length": float(geo.tendon_length[i]),
            "thread_length": par.thread_length, "number_of_turns": par.number_of_turns,
            "cord_length": par.cord_length, "max_pressure": float(np.asarray(max_pressure)[i]),
        })
    return rows


def _fmt(v: float) -> str:
    return repr(float(v))


def provenance(design: Design, height: float, label: str, rows: list[dict]) -> str:
    """One paragraph: which design, at which height, with which tendon lengths (l*)."""
    lt = ", ".join(f"{r['name']} {_fmt(r['tendon_length'])}" for r in rows)
    return (f"exodesign export of design {design.name!r} ({label}) for a wearer of body height "
            f"{_fmt(height)} m (reference height {_fmt(design.reference_height)} m, tendons {design.tendon!r}); "
            f"tendon lengths l* = exodesign.kinematics.design_tendon_lengths(design, height) [m]: {lt}")


# ---- yaml -----------------------------------------------------------------------------------------
def design_yaml_text(design: Design) -> str:
    """The design file text (``Design.to_yaml``): loads back to an equal Design."""
    return design.to_yaml()


# ---- osim -----------------------------------------------------------------------------------------
def gait_angles(gaitsets) -> np.ndarray:
    """Every joint-angle sample [N, 3] rad (θh, θk, θa) of the gait sets (a mapping gait →
    GaitSet, or a sequence of GaitSets): all wearers' cycles of every gait."""
    sets = list(gaitsets.values()) if hasattr(gaitsets, "values") else list(gaitsets)
    return np.concatenate([np.asarray(gs.angles, float).reshape(-1, 3) for gs in sets])


def build_export_osim(design: Design, height: float, *, knee: str = "flexion", max_pressure=None,
                      credits: str = "", joint_range=None):
    """The OpenSim model of the export (not initialised).

    ``build_opensim_model(design, height, knee=knee, joint_range=joint_range)`` (ranges [3, 2]
    rad in the model's angles, default the fixed ones) with each McKibbenActuator's control
    range set to [0, max_pressure[i]] Pa and ``credits`` as the model's credits.
    """
    from ..engines import require
    from ..engines.opensim_model import build_opensim_model

    osim = require("opensim")
    model = build_opensim_model(design, height, knee=knee, joint_range=joint_range)
    if max_pressure is not None:
        p_max = np.broadcast_to(np.asarray(max_pressure, float), (6,))
        fs = model.getForceSet()
        for i, name in enumerate(MUSCLE_NAMES):
            act = osim.McKibbenActuator.safeDownCast(fs.get(name))
            act.setMinControl(0.0)
            act.setMaxControl(float(p_max[i]))
    if credits:
        model.set_credits(credits)
    return model


# ---- mjcf -----------------------------------------------------------------------------------------
def export_mjcf(design: Design, height: float, *, max_pressure=6e5, note: str = "", rows: list[dict] | None = None,
                gait_angles=None, actuator: str = "mckibben", timeconst: float | None = 0.01):
    """The MJCF of the export with its fit data (:class:`exodesign.engines.mujoco_model.MjcfBuild`).

    :func:`mjcf_build` with per-muscle ``ctrlrange`` [0, p_max], the gains fitted and the hinge
    ranges set over ``gait_angles`` [..., 3] rad (see :func:`gait_angles`; None: each size's
    working range and fixed ranges), ``note`` as an XML comment, and ``<custom>`` numeric fields
    (6 values each, muscle order ``MUSCLE_NAMES``): ``exo_height_m`` (1 value),
    ``exo_rest_length_m``, ``exo_tendon_length_m``, ``exo_diameter_m``, ``exo_braid_angle_rad``,
    ``exo_k``, ``exo_max_pressure_pa``, besides the build's own ``exo_joint_range_rad`` (hip,
    knee, ankle lower/upper), ``exo_joint_range_margin_rad`` and ``exo_gain_fit_*``
    (``max_rel_error``, ``contraction_min``/``max``, ``peak_n_per_pa``)."""
    from ..engines.mujoco_model import mjcf_build

    rows = rows if rows is not None else muscle_table(design, height, np.broadcast_to(max_pressure, (6,)))
    fields = [("exo_height_m", [height])] + [
        (f"exo_{key}", [r[col] for r in rows])
        for key, col in (("rest_length_m", "rest_length"), ("tendon_length_m", "tendon_length"),
                         ("diameter_m", "diameter"), ("braid_angle_rad", "braid_angle"), ("k", "k"),
                         ("max_pressure_pa", "max_pressure"))]
    return mjcf_build(design, height, max_pressure=max_pressure, gait_angles=gait_angles, actuator=actuator,
                      timeconst=timeconst, comments=[note] if note else [], custom=fields)


def export_mjcf_text(design: Design, height: float, **kwargs) -> str:
    """The MJCF text of the export (:func:`export_mjcf`'s text; same keywords)."""
    return export_mjcf(design, height, **kwargs).text


# ---- mot ------------------------------------------------------------------------------------------
def mean_cycle(gaitset) -> tuple[np.ndarray, np.ndarray, float]:
    """(time [T] s, mean angles [T, 3] rad (θh, θk, θa), mean cycle duration [s]) of a GaitSet.

    The mean is over subjects of each subject's mean cycle (``gaitset.angles`` [S, T, 3]) on
    the shared phase grid; time = phase × the mean of ``gaitset.duration_s``.
    """
    angles = np.asarray(gaitset.angles, float).mean(axis=0)
    duration = float(np.mean(np.asarray(gaitset.duration_s, float)))
    return np.asarray(gaitset.phase, float) * duration, angles, duration


def mot_table(gaitset, knee: str = "flexion") -> tuple[list[str], np.ndarray, float]:
    """(labels, data [T, 4], duration): ``time`` and the three coordinates in degrees, OpenSim
    names and signs of the exported model (``coordinate_values(angles, knee)``)."""
    from ..engines.opensim_model import COORDINATE_NAMES, coordinate_values

    t, angles, duration = mean_cycle(gaitset)
    q = coordinate_values(angles, knee)
    return ["time", *COORDINATE_NAMES[knee]], np.column_stack([t, np.degrees(q)]), duration


__all__ = ["HEIGHT_RANGE_M", "KNEE_CONVENTIONS", "catalogue_size", "pressure_limits", "export_height",
           "muscle_table", "provenance", "design_yaml_text", "gait_angles", "build_export_osim", "export_mjcf",
           "export_mjcf_text",
           "mean_cycle", "mot_table"]
