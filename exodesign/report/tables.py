"""Tidy tables of muscle kinematics (one row per subject × gait × sample × muscle)."""
from __future__ import annotations

import numpy as np
import pandas as pd

from ..geometry import JOINTS, MUSCLE_JOINT, MUSCLE_NAMES
from ..kinematics import Kinematics

ANGLE_COLUMNS = ("hip_flexion", "knee_flexion", "ankle_dorsiflexion")
from ..sizing import within_limits


def kinematics_table(kin: Kinematics, gait, gait_name: str, design_index: int = 0) -> pd.DataFrame:
    """Per-sample results of one design as a tidy DataFrame.

    Parameters
    ----------
    kin : Kinematics [B, S, T, 6]
    gait : GaitSet the kinematics were computed on (S subjects, T samples)
    gait_name : "walking" | "running"

    Returns
    -------
    DataFrame with S·T·6 rows: subject_id, gait, sample, phase_percent, muscle, muscle_number,
    joint, joint_angle_deg, path_length_m, muscle_length_m, length_change, contraction,
    velocity_mps, moment_arm_m (length_change and contraction as fractions of rest length).
    """
    b = design_index
    S, T = kin.path_length.shape[1:3]
    sid = np.asarray(gait.subjects["subject_id"]).astype(str)
    angles = np.asarray(gait.angles)[..., MUSCLE_JOINT]                     # [S, T, 6]
    idx_s, idx_t, idx_m = np.meshgrid(np.arange(S), np.arange(T), np.arange(6), indexing="ij")
    eps = kin.length_change[b]
    return pd.DataFrame({
        "subject_id": sid[idx_s.ravel()],
        "gait": gait_name,
        "sample": idx_t.ravel(),
        "phase_percent": 100.0 * np.asarray(gait.phase)[idx_t.ravel()],
        "muscle": np.asarray(MUSCLE_NAMES)[idx_m.ravel()],
        "muscle_number": idx_m.ravel() + 1,
        "joint": np.asarray(JOINTS)[MUSCLE_JOINT[idx_m.ravel()]],
        "joint_angle_deg": np.degrees(angles).reshape(-1),
        "path_length_m": kin.path_length[b].reshape(-1),
        "muscle_length_m": kin.muscle_length[b].reshape(-1),
        "length_change": eps.reshape(-1),
        "contraction": (-eps).reshape(-1),
        "velocity_mps": kin.velocity[b].reshape(-1),
        "moment_arm_m": kin.moment_arm[b].reshape(-1),
    }).astype({"gait": "category", "muscle": "category", "joint": "category"})


def summary_table(kin: Kinematics, gait, gait_name: str, limits=None, design_index: int = 0) -> pd.DataFrame:
    """Peaks per subject × muscle of one design.

    Parameters
    ----------
    limits : dict or None
        ``{"max_contraction": [6], "max_stretch": [6]}`` fractions; adds ``within_limits``: the
        contraction and stretch within their limits and the tendon not negative (the wearer fits).
        A NaN limit (a muscle without a catalogue size) is not checked.

    Returns
    -------
    DataFrame with S·6 rows: subject_id, gait, height_m, muscle, muscle_number, rest_length_m,
    tendon_length_m, muscle_length_min_m, muscle_length_max_m, max_contraction, max_stretch,
    max_shortening_velocity_mps, max_lengthening_velocity_mps, max_abs_velocity_mps,
    phase_of_max_abs_velocity_percent, duration_s [, contraction_limit, stretch_limit, within_limits].
    """
    b = design_index
    S = kin.path_length.shape[1]
    p = kin.peaks()
    v = kin.velocity[b]
    l = kin.muscle_length[b]
    sid = np.asarray(gait.subjects["subject_id"]).astype(str)
    ii, mm = np.meshgrid(np.arange(S), np.arange(6), indexing="ij")
    out = pd.DataFrame({
        "subject_id": sid[ii.ravel()],
        "gait": gait_name,
        "height_m": np.asarray(gait.height_m)[ii.ravel()],
        "muscle": np.asarray(MUSCLE_NAMES)[mm.ravel()],
        "muscle_number": mm.ravel() + 1,
        "rest_length_m": kin.rest_length[b][mm.ravel()],
        "tendon_length_m": kin.tendon_length[b].reshape(-1),
        "muscle_length_min_m": l.min(axis=1).reshape(-1),
        "muscle_length_max_m": l.max(axis=1).reshape(-1),
        "max_contraction": p.max_contraction[b].reshape(-1),
        "max_stretch": p.max_stretch[b].reshape(-1),
        "max_shortening_velocity_mps": np.maximum(-v.min(axis=1), 0.0).reshape(-1),
        "max_lengthening_velocity_mps": np.maximum(v.max(axis=1), 0.0).reshape(-1),
        "max_abs_velocity_mps": p.velocity_max_abs[b].reshape(-1),
        "phase_of_max_abs_velocity_percent": (100.0 * np.asarray(gait.phase)[np.abs(v).argmax(axis=1)]).reshape(-1),
        "duration_s": np.asarray(gait.duration_s)[ii.ravel()],
    })
    if limits is not None:
        kmax = np.asarray(limits["max_contraction"], float)[mm.ravel()]
        smax = np.asarray(limits["max_stretch"], float)[mm.ravel()]
        out["contraction_limit"] = kmax
        out["stretch_limit"] = smax
        # the sizing puts muscles exactly at their limits: within LIMIT_TOLERANCE (rounding) counts as within
        out["within_limits"] = within_limits(out["max_contraction"].to_numpy(), out["max_stretch"].to_numpy(),
                                             out["tendon_length_m"].to_numpy(), kmax, smax)
    return out


def population_table(summary: pd.DataFrame) -> pd.DataFrame:
    """Mean ± SD over subjects of each muscle's peaks, per gait."""
    cols = ["max_contraction", "max_stretch", "max_shortening_velocity_mps",
            "max_lengthening_velocity_mps", "max_abs_velocity_mps"]
    g = summary.groupby(["gait", "muscle_number", "muscle"], observed=True)[cols]
    mean, sd = g.mean(), g.std(ddof=1)
    out = mean.add_suffix("_mean").join(sd.add_suffix("_sd"))
    out["n_subjects"] = g.size()
    return out.reset_index()
