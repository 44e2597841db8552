"""Loaders of the datasets shipped in ``exodesign/data`` (``docs/data.md`` for the details).

Every loader returns cycles in the project's convention: radians; hip flexion, knee flexion,
ankle dorsiflexion positive; τ = 0..1 inclusive on ``n_samples`` points; closed (periodic).

=================== ======= ================================ ===============================
dataset             gait    sign changes                     cycle duration
=================== ======= ================================ ===============================
fukuchi-running     running hip = −Hip_Z, knee = Knee_Z,     Alexander (1984) from treadmill
                            ankle = −Ankle_Z                 speed, h = 0.530 H
wbds-walking        walking none (Visual3D Z, flexion +)     Alexander (1984) from comfortable
                                                             speed and measured leg length
lencioni-walking    walking ankle − standing_ankle_flx       120 / cadence (per cycle)
opensim examples    walking gait2392 knee flipped            heel strikes of the GRF
=================== ======= ================================ ===============================

Loaded data are cached (``functools.lru_cache``); arrays are read-only and the DataFrames
returned are copies.
"""
from __future__ import annotations

import functools
import re
import warnings
from dataclasses import dataclass, replace
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from ..errors import GaitDataError
from .cycles import (Cycles, alexander_stride_duration, cut_cycles, duration_from_cadence,
                     heel_strikes, leg_length_from_height, normalise_cycles)
from .moments import MOMENT_NAMES
from .series import readonly
from .opensim_io import HeaderCountWarning, read_opensim_table
from .sagittal import sagittal_angles
from .validate import check_angle_ranges, check_finite, max_step, require_columns

SUBJECT_COLUMNS = ("subject_id", "dataset", "height_m", "mass_kg", "sex", "age", "adult",
                   "leg_length_m", "leg_length_source", "speed_mps", "source_subject")
ADULT_AGE = 18
# Fukuchi artefact rule: a jump larger than this between neighbouring samples (1 % of the
# cycle) of Hip_Z, Knee_Z or Ankle_Z. Clean cycles stay below 6.6° (the knee at ~2.5 m/s);
# the 13 artefact cycles jump 31–339° in Hip_Z (Euler-angle flips / tracking loss).
FUKUCHI_MAX_STEP_DEG = 10.0


def data_dir() -> Path:
    """Folder of the shipped datasets (``exodesign/data``)."""
    return Path(str(resources.files("exodesign.data")))


@dataclass(frozen=True, eq=False)
class DatasetCycles:
    """One dataset: subjects table (S rows, ``SUBJECT_COLUMNS`` first) and its cycles.

    ``cycles.subject_index`` indexes rows of ``subjects``; ``dropped`` lists what the loader
    left out (file, subject_id, reason).
    """

    name: str
    gait: str
    subjects: pd.DataFrame
    cycles: Cycles
    dropped: pd.DataFrame

    def copy(self) -> "DatasetCycles":
        """Same arrays (read-only), copied DataFrames."""
        info = None if self.cycles.info is None else self.cycles.info.copy()
        return replace(self, subjects=self.subjects.copy(), dropped=self.dropped.copy(),
                       cycles=replace(self.cycles, info=info))


def _subjects_frame(rows: list[dict]) -> pd.DataFrame:
    df = pd.DataFrame(rows)
    cols = list(SUBJECT_COLUMNS) + [c for c in df.columns if c not in SUBJECT_COLUMNS]
    df = df[cols]
    df["adult"] = df["adult"].astype(bool)
    for c in ("height_m", "mass_kg", "age", "leg_length_m", "speed_mps"):
        df[c] = df[c].astype(np.float64)
    return df.reset_index(drop=True)


def _empty_dropped() -> pd.DataFrame:
    return pd.DataFrame(columns=["file", "subject_id", "reason"])


def _long_to_cycles(src, df, keys, variables, pcols):
    """Long table (one row per cycle × variable) → (keys DataFrame [K rows], deg [K, P, V]).

    Every cycle must have exactly one row per variable (GaitDataError otherwise).
    """
    df = df[df["variable"].isin(variables)]
    dup = df.duplicated(keys + ["variable"])
    if dup.any():
        r = df[dup].iloc[0]
        raise GaitDataError(src, r["variable"], "duplicated row for "
                            + ", ".join(f"{k}={r[k]}" for k in keys))
    wide = df.set_index(keys + ["variable"])[pcols].unstack("variable")
    for v in variables:
        if v not in wide.columns.get_level_values("variable"):
            raise GaitDataError(src, v, "missing rows for this variable")
        miss = wide[(pcols[0], v)].isna()
        if miss.any():
            key = wide.index[int(np.argmax(miss.to_numpy()))]
            raise GaitDataError(src, v, "missing row for "
                                + ", ".join(f"{k}={x}" for k, x in zip(keys, key)))
    deg = np.stack([wide.xs(v, axis=1, level="variable")[pcols].to_numpy(dtype=np.float64)
                    for v in variables], axis=-1)
    return wide.index.to_frame(index=False), deg


# ------------------------------------------------------------------------ Fukuchi running

def read_fukuchi_cycle(path) -> tuple[np.ndarray, np.ndarray]:
    """One Fukuchi cycle file → (angles [101, 3] rad project convention, raw [101, 3] deg of
    Hip_Z, Knee_Z, Ankle_Z)."""
    src = str(path)
    df = pd.read_csv(path, sep="\t")
    require_columns(src, list(df.columns), ("Time", "Hip_Z", "Knee_Z", "Ankle_Z"))
    raw = df[["Hip_Z", "Knee_Z", "Ankle_Z"]].to_numpy(dtype=np.float64)
    check_finite(src, raw, ["Hip_Z", "Knee_Z", "Ankle_Z"])
    time = df["Time"].to_numpy(dtype=np.float64)
    if len(time) < 2 or time[0] != 0 or time[-1] != 100 or np.any(np.diff(time) <= 0):
        raise GaitDataError(src, "Time", "expected percent of the cycle 0..100, increasing")
    if not np.allclose(time, np.linspace(0, 100, len(time))):
        raise GaitDataError(src, "Time", "expected equally spaced percent")
    deg = np.column_stack([-raw[:, 0], raw[:, 1], -raw[:, 2]])
    return np.radians(deg), raw


@functools.lru_cache(maxsize=8)
def _fukuchi(n_samples: int, artefacts: str) -> DatasetCycles:
    folder = data_dir() / "fukuchi-running"
    meta_path = folder / "metadata.txt"
    meta = pd.read_csv(meta_path, sep="\t", index_col=0)
    require_columns(str(meta_path), list(meta.columns),
                    ("Group", "Subject", "Filename", "Speed", "Age", "Height", "Mass"))
    meta = meta.set_index("Filename")
    files = sorted((folder / "cycles").glob("*.txt"))
    if not files:
        raise GaitDataError(str(folder / "cycles"), None, "no cycle files")
    records = []                       # (sid, trial, file name, angles, metadata row, step)
    for f in files:
        m = re.fullmatch(r"(g0[12]s\d\d)t(\d\d)\.txt", f.name)
        if m is None or f.name not in meta.index:
            raise GaitDataError(str(meta_path), "Filename", f"no metadata row for {f.name}")
        a, raw = read_fukuchi_cycle(f)
        meta_row = meta.loc[f.name]
        assert isinstance(meta_row, pd.Series)   # Filename is unique in the shipped metadata: one row
        records.append((f"fukuchi-run-{m.group(1)}", int(m.group(2)), f.name, a,
                        meta_row, max_step(raw)))
    dropped, kept = [], []
    for rec in records:
        sid, _, fname, a, _, step = rec
        if artefacts == "drop" and step.max() > FUKUCHI_MAX_STEP_DEG:
            col = ("Hip_Z", "Knee_Z", "Ankle_Z")[int(np.argmax(step))]
            dropped.append({"file": f"fukuchi-running/cycles/{fname}", "subject_id": sid,
                            "reason": f"artefact: {col} jumps {step.max():.0f} deg between "
                                      f"neighbouring samples (> {FUKUCHI_MAX_STEP_DEG:g})"})
            continue
        if artefacts == "drop":
            check_angle_ranges(str(folder / "cycles" / fname), a, ("-Hip_Z", "Knee_Z", "-Ankle_Z"))
        kept.append(rec)
    kept_ids = list(dict.fromkeys(r[0] for r in kept))
    for sid in dict.fromkeys(r[0] for r in records):
        if sid not in kept_ids:
            dropped.append({"file": "", "subject_id": sid,
                            "reason": "subject left out: every cycle has an artefact"})
    rows = []
    for sid in kept_ids:
        trials = meta[meta.index.str.startswith(sid.removeprefix("fukuchi-run-") + "t")]
        for col in ("Age", "Height", "Mass", "Group", "Subject"):
            if trials[col].nunique() != 1:
                raise GaitDataError(str(meta_path), col, f"{sid}: differs between trials")
        row = trials.iloc[0]
        h = float(row["Height"]) / 100.0
        rows.append({"subject_id": sid, "dataset": "fukuchi-running", "height_m": h,
                     "mass_kg": float(row["Mass"]), "sex": "?", "age": float(row["Age"]),
                     "adult": float(row["Age"]) >= ADULT_AGE,
                     "leg_length_m": float(leg_length_from_height(h)),
                     "leg_length_source": "winter_0.530H", "speed_mps": np.nan,
                     "source_subject": f"{row['Group']} {int(row['Subject'])}",
                     "group": row["Group"]})
    subj_idx = [r[0] for r in kept]
    angles = [r[3] for r in kept]
    speeds = [float(r[4]["Speed"]) for r in kept]
    sources = [f"fukuchi-running/cycles/{r[2]}" for r in kept]
    info = [{"trial": r[1], "group": r[4]["Group"]} for r in kept]
    subjects = _subjects_frame(rows)
    pos = {sid: i for i, sid in enumerate(subjects["subject_id"])}
    sidx = np.array([pos[s] for s in subj_idx], dtype=np.int64)
    speed = np.array(speeds)
    subjects["speed_mps"] = [speed[sidx == i].mean() for i in range(len(subjects))]
    closed, gap = normalise_cycles(np.stack(angles), n_samples)
    dur = alexander_stride_duration(speed, subjects["leg_length_m"].to_numpy()[sidx])
    k = len(sidx)
    template = running_moment_template(n_samples)
    cycles = Cycles(angles=closed, duration_s=dur, duration_source=np.full(k, "alexander1984"),
                    subject_index=sidx, side=np.full(k, "?"), speed_mps=speed,
                    source=np.array(sources), closure_gap=gap, info=pd.DataFrame(info),
                    moments=np.broadcast_to(template, closed.shape).copy(),
                    moment_source=np.full(k, RUNNING_TEMPLATE_SOURCE))
    return DatasetCycles("fukuchi-running", "running", subjects, cycles,
                         pd.DataFrame(dropped) if dropped else _empty_dropped())


#: What the Fukuchi runners' moments are (there are none in that dataset).
RUNNING_TEMPLATE_SOURCE = "bmclab-running-pilot template (one runner's moments per kg, on every runner)"


@functools.lru_cache(maxsize=8)
def _running_template(n_samples: int) -> np.ndarray:
    path = data_dir() / "bmclab-running-pilot" / "bmclab_run_sagittal.csv"
    df = pd.read_csv(path)
    cols = ["hip_flex_moment_r_Nm_kg", "knee_flex_moment_r_Nm_kg", "ankle_dorsi_moment_r_Nm_kg"]
    require_columns(str(path), list(df.columns), ["pct_right_cycle"] + cols)
    pct = df["pct_right_cycle"].to_numpy(dtype=np.float64)
    vals = df[cols].to_numpy(dtype=np.float64)
    check_finite(str(path), vals, cols)
    late = pct >= 0.0                               # 0 … 96 % of the right cycle
    early = (pct < 0.0) & (pct + 100.0 > pct[late].max())    # −8 … 0 %: the end of the previous one
    phase = np.concatenate([pct[late], pct[early] + 100.0]) / 100.0
    v = np.concatenate([vals[late], vals[early]])
    order = np.argsort(phase)
    grid = np.linspace(0.0, 1.0, n_samples)
    out = np.stack([np.interp(grid, phase[order], v[order, j], period=1.0) for j in range(3)], axis=1)
    out[-1] = out[0]
    return readonly(out)


def running_moment_template(n_samples: int = 101) -> np.ndarray:
    """Internal moments [n, 3] N·m/kg over one running cycle (0 … 1, closed) of the one runner of
    ``bmclab-running-pilot`` (2.75 m/s, 70 kg; right leg): the samples of 0–96 % of its cycle and,
    for the rest, the 4 % before its heel strike (the end of the previous stride), interpolated
    linearly (150 Hz, ≈ 1 % of the cycle per sample)."""
    return _running_template(int(n_samples))


def load_fukuchi_running(n_samples: int = 101, artefacts: str = "drop") -> DatasetCycles:
    """Fukuchi, Duarte & Ferber running: 46 runners × 5 cycles, treadmill ≈ 2.5 m/s.

    artefacts : "drop" (default) leaves out cycles with a jump > 10° between neighbouring
        samples (13 of 230, all of subject g01s23: 45 subjects, 217 cycles remain);
        "keep" returns all 230 cycles (raw view: the envelopes are not enforced).
    Side is not stated in the dataset: side "?".
    """
    if artefacts not in ("drop", "keep"):
        raise ValueError("artefacts must be 'drop' or 'keep'")
    return _fukuchi(int(n_samples), artefacts).copy()


# ------------------------------------------------------------------------ WBDS walking

@functools.lru_cache(maxsize=8)
def _wbds(n_samples: int) -> DatasetCycles:
    folder = data_dir() / "wbds-walking"
    long_path = folder / "wbds_walkOC_sagittal_101pts.csv"
    subj_path = folder / "wbds_subjects_1-51.csv"
    df = pd.read_csv(long_path)
    tab = pd.read_csv(subj_path)
    pcols = [f"p{i:03d}" for i in range(101)]
    require_columns(str(long_path), list(df.columns), ["subject", "side", "variable"] + pcols)
    require_columns(str(subj_path), list(tab.columns),
                    ("subject", "sex", "age", "age_group", "height_m", "mass_kg", "leg_length_m",
                     "comfortable_speed_mps"))
    tab = tab.set_index("subject")
    present = sorted(df["subject"].unique())
    rows = []
    for s in present:
        if s not in tab.index:
            raise GaitDataError(str(subj_path), "subject", f"subject {s} missing")
        r = tab.loc[s]
        rows.append({"subject_id": f"wbds-walk-s{s:02d}", "dataset": "wbds-walking",
                     "height_m": r["height_m"], "mass_kg": r["mass_kg"], "sex": r["sex"],
                     "age": r["age"], "adult": r["age"] >= ADULT_AGE,
                     "leg_length_m": r["leg_length_m"], "leg_length_source": "measured",
                     "speed_mps": r["comfortable_speed_mps"], "source_subject": f"WBDS{s:02d}",
                     "age_group": r["age_group"]})
    subjects = _subjects_frame(rows)
    variables = ("hip_flexion", "knee_flexion", "ankle_dorsiflexion")
    idx, deg = _long_to_cycles(str(long_path), df, ["subject", "side"], variables, pcols)
    order = np.lexsort((idx["side"].map({"R": 0, "L": 1}).to_numpy(), idx["subject"].to_numpy()))
    idx, deg = idx.iloc[order].reset_index(drop=True), deg[order]
    check_finite(str(long_path), deg.reshape(-1, 3), list(variables))
    angles = np.radians(deg)
    check_angle_ranges(str(long_path), angles, variables)
    pos = {s: i for i, s in enumerate(present)}
    sidx = idx["subject"].map(pos).to_numpy()
    sides = idx["side"].to_numpy()
    sidx = np.asarray(sidx)
    speed = subjects["speed_mps"].to_numpy()[sidx]
    dur = alexander_stride_duration(speed, subjects["leg_length_m"].to_numpy()[sidx])
    closed, gap = normalise_cycles(angles, n_samples)
    k = len(sidx)
    mom, msrc = _wbds_moments(present, n_samples)
    cycles = Cycles(angles=closed, duration_s=dur, duration_source=np.full(k, "alexander1984"),
                    subject_index=sidx, side=np.array(sides), speed_mps=speed,
                    source=np.full(k, "wbds-walking/wbds_walkOC_sagittal_101pts.csv"),
                    closure_gap=gap, moments=mom[sidx], moment_source=msrc[sidx])
    return DatasetCycles("wbds-walking", "walking", subjects, cycles, _empty_dropped())


def _wbds_moments(subjects, n_samples: int) -> tuple[np.ndarray, np.ndarray]:
    """Moments [S, n, 3] N·m/kg (closed, from 51 samples) and source [S] of WBDS ``subjects``
    (numbers): the mean of both legs' cycles, given to each leg's cycle; NaN / "" where none."""
    path = data_dir() / "wbds-moments" / "wbds_walkOC_moments_51pts.csv"
    df = pd.read_csv(path)
    pcols = [f"p{i:03d}" for i in range(0, 101, 2)]
    require_columns(str(path), list(df.columns), ["subject", "side", "variable", "unit"] + pcols)
    units = set(df.loc[df["variable"].isin(MOMENT_NAMES), "unit"])
    if units != {"N*m/kg"}:
        raise GaitDataError(str(path), "unit", f"expected N*m/kg, found {sorted(units)}")
    midx, vals = _long_to_cycles(str(path), df, ["subject", "side"], MOMENT_NAMES, pcols)
    check_finite(str(path), vals.reshape(-1, 3), list(MOMENT_NAMES))
    closed, _ = normalise_cycles(vals, n_samples)
    row = {int(s_): i for i, s_ in enumerate(midx["subject"])}
    out = np.full((len(subjects), n_samples, 3), np.nan)
    src = np.full(len(subjects), "", dtype=object)
    for i, s_ in enumerate(subjects):
        j = row.get(int(s_))
        if j is not None:
            out[i] = closed[j]
            src[i] = "wbds-moments/wbds_walkOC_moments_51pts.csv (left/right mean)"
    return out, src.astype(str)


def load_wbds_walking(n_samples: int = 101) -> DatasetCycles:
    """WBDS (Fukuchi, Fukuchi & Duarte 2018): 42 adults, overground comfortable speed, one mean
    cycle per side (2 cycles per subject, side "R"/"L")."""
    return _wbds(int(n_samples)).copy()


# ------------------------------------------------------------------------ Lencioni walking

@functools.lru_cache(maxsize=8)
def _lencioni(n_samples: int) -> DatasetCycles:
    folder = data_dir() / "lencioni-walking"
    long_path = folder / "lencioni2019_walking_sagittal_101pts.csv"
    subj_path = folder / "lencioni2019_subjects.csv"
    df = pd.read_csv(long_path)
    tab = pd.read_csv(subj_path)
    pcols = [f"p{i:03d}" for i in range(101)]
    require_columns(str(long_path), list(df.columns),
                    ["subject", "cycle", "foot", "speed_mps", "stride_length_m",
                     "cadence_steps_per_min", "variable"] + pcols)
    require_columns(str(subj_path), list(tab.columns),
                    ("subject", "age", "sex", "height_cm", "mass_kg", "mean_speed_mps", "standing_ankle_flx"))
    tab = tab.set_index("subject")
    rows = []
    for s, r in tab.iterrows():
        h = r["height_cm"] / 100.0
        rows.append({"subject_id": f"lencioni-walk-s{s:02d}", "dataset": "lencioni-walking",
                     "height_m": h, "mass_kg": r["mass_kg"], "sex": r["sex"], "age": r["age"],
                     "adult": r["age"] >= ADULT_AGE, "leg_length_m": float(leg_length_from_height(h)),
                     "leg_length_source": "winter_0.530H", "speed_mps": r["mean_speed_mps"],
                     "source_subject": f"Subject{s}",
                     **{f"{c}_deg": r[c] for c in ("standing_pelvis_flx", "standing_hip_flx",
                                                   "standing_knee_flx", "standing_ankle_flx")
                        if c in tab.columns}})
    subjects = _subjects_frame(rows)
    pos = {s: i for i, s in enumerate(tab.index)}
    variables = ("HipFlx", "KneeFlx", "AnkleFlx")
    keys = ["subject", "cycle", "foot"]
    idx, deg = _long_to_cycles(str(long_path), df, keys, variables, pcols)
    unknown = sorted(set(idx["subject"]) - set(pos))
    if unknown:
        raise GaitDataError(str(subj_path), "subject", f"subject {unknown[0]} missing")
    check_finite(str(long_path), deg.reshape(-1, 3), list(variables))
    deg[:, :, 2] -= tab.loc[idx["subject"], "standing_ankle_flx"].to_numpy()[:, None]
    a = np.radians(deg)
    check_angle_ranges(str(long_path), a, variables)
    per = df[df["variable"] == variables[0]].set_index(keys).loc[
        pd.MultiIndex.from_frame(idx)]
    sidx = idx["subject"].map(pos).to_numpy()
    sides = idx["foot"].map({"RX": "R", "LX": "L"}).fillna("?").to_numpy()
    speed = per["speed_mps"].to_numpy(dtype=np.float64)
    info = pd.DataFrame({"cycle": idx["cycle"].astype(int).to_numpy(), "foot": idx["foot"].to_numpy(),
                         "stride_length_m": per["stride_length_m"].to_numpy(dtype=np.float64),
                         "cadence_steps_per_min":
                             per["cadence_steps_per_min"].to_numpy(dtype=np.float64)})
    angles = a
    closed, gap = normalise_cycles(angles, n_samples)
    k = len(sidx)
    mom, msrc = _lencioni_moments(idx, n_samples)
    cycles = Cycles(angles=closed, duration_s=duration_from_cadence(info["cadence_steps_per_min"]),
                    duration_source=np.full(k, "cadence"), subject_index=sidx,
                    side=np.array(sides), speed_mps=np.asarray(speed, dtype=np.float64),
                    source=np.full(k, "lencioni-walking/lencioni2019_walking_sagittal_101pts.csv"),
                    closure_gap=gap, info=info, moments=mom, moment_source=msrc)
    return DatasetCycles("lencioni-walking", "walking", subjects, cycles, _empty_dropped())


def _lencioni_moments(idx: pd.DataFrame, n_samples: int) -> tuple[np.ndarray, np.ndarray]:
    """Moments [K, n, 3] N·m/kg (closed) and their source [K] of the Lencioni cycles ``idx``
    (subject, cycle, foot), joined on those keys; NaN / "" for a cycle without."""
    path = data_dir() / "lencioni-moments" / "lencioni2019_walking_moments_101pts.csv"
    df = pd.read_csv(path)
    pcols = [f"p{i:03d}" for i in range(101)]
    keys = ["subject", "cycle", "foot"]
    require_columns(str(path), list(df.columns), keys + ["variable", "unit"] + pcols)
    units = set(df.loc[df["variable"].isin(MOMENT_NAMES), "unit"])
    if units != {"N*m/kg"}:
        raise GaitDataError(str(path), "unit", f"expected N*m/kg, found {sorted(units)}")
    midx, vals = _long_to_cycles(str(path), df, keys, MOMENT_NAMES, pcols)
    check_finite(str(path), vals.reshape(-1, 3), list(MOMENT_NAMES))
    closed, _ = normalise_cycles(vals, n_samples)
    row = {tuple(r): i for i, r in enumerate(midx[keys].itertuples(index=False, name=None))}
    out = np.full((len(idx), n_samples, 3), np.nan)
    src = np.full(len(idx), "", dtype=object)
    for i, key in enumerate(idx[keys].itertuples(index=False, name=None)):
        j = row.get(tuple(key))
        if j is not None:
            out[i] = closed[j]
            src[i] = "lencioni-moments/lencioni2019_walking_moments_101pts.csv"
    return out, src.astype(str)


def load_lencioni_walking(n_samples: int = 101) -> DatasetCycles:
    """Lencioni et al. 2019: 27 subjects (11 adults, 16 children), 309 cycles at slow,
    comfortable and fast speed; ankle referenced to standing (AnkleFlx − standing_ankle_flx),
    hip and knee as given (they keep their standing offsets)."""
    return _lencioni(int(n_samples)).copy()


# ------------------------------------------------------------------------ OpenSim examples

@dataclass(frozen=True, eq=False)
class OpenSimExample:
    """An OpenSim example trial: tables, per-side angle series, heel strikes, cut cycles."""

    name: str
    subjects: pd.DataFrame
    tables: dict
    series: dict                # side → AngleSeries
    events: dict                # side → ndarray [E] s heel strikes
    cycles: Cycles
    grf_columns: dict           # side → vertical GRF column


OPENSIM_EXAMPLES: dict[str, dict[str, Any]] = {
    "gait2392": {"folder": "opensim-gait2392-walking",
                 "coordinates": "gait2392_subject01_walk1_ik.mot",
                 "grf": "gait2392_subject01_walk1_grf.mot",
                 "grf_columns": {"R": "ground_force_vy", "L": "1_ground_force_vy"},
                 "model": "gait2392",
                 "subject": {"subject_id": "gait2392-subject01", "height_m": 1.803,
                             "mass_kg": 72.6}},
    "moco": {"folder": "opensim-moco-walking", "coordinates": "coordinates.sto",
             "grf": "grf_walk.mot",
             "grf_columns": {"R": "ground_force_r_vy", "L": "ground_force_l_vy"},
             "model": "rajagopal",
             "subject": {"subject_id": "moco-rajagopal-walk", "height_m": np.nan,
                         "mass_kg": np.nan}},
}


@functools.lru_cache(maxsize=8)
def _opensim_example(name: str, n_samples: int, threshold_n: float) -> OpenSimExample:
    spec = OPENSIM_EXAMPLES[name]
    folder = data_dir() / spec["folder"]
    with warnings.catch_warnings():
        # the Moco file's nColumns=40 is known to be wrong (32 columns); notes keep it
        warnings.simplefilter("ignore", HeaderCountWarning)
        coords = read_opensim_table(folder / spec["coordinates"])
        grf = read_opensim_table(folder / spec["grf"])
    series, events, parts = {}, {}, []
    for side in ("R", "L"):
        s = sagittal_angles(coords, side, model=spec["model"])
        col = spec["grf_columns"][side]
        ev = heel_strikes(grf.time, grf.column(col), threshold_n=threshold_n,
                          source=grf.path, column=col)
        series[side], events[side] = s, ev
        cut = cut_cycles(s, ev, n_samples)
        parts.append((side, cut))
    k = sum(c.angles.shape[0] for _, c in parts)
    angles = np.concatenate([c.angles for _, c in parts]) if k else np.zeros((0, n_samples, 3))
    info = pd.DataFrame({"start_s": np.concatenate([c.start_s for _, c in parts]),
                         "end_s": np.concatenate([c.end_s for _, c in parts]),
                         "n_raw_samples": np.concatenate([c.n_raw_samples for _, c in parts])})
    cycles = Cycles(angles=angles, duration_s=np.concatenate([c.duration_s for _, c in parts]),
                    duration_source=np.full(k, "time_column"), subject_index=np.zeros(k, int),
                    side=np.concatenate([np.full(c.angles.shape[0], sd) for sd, c in parts]),
                    speed_mps=np.full(k, np.nan),
                    source=np.full(k, f"{spec['folder']}/{spec['coordinates']}"),
                    closure_gap=np.concatenate([c.closure_gap for _, c in parts]), info=info)
    subj = dict(spec["subject"])
    subj.update({"dataset": spec["folder"], "sex": "?", "age": np.nan, "adult": True,
                 "leg_length_m": float(leg_length_from_height(subj["height_m"])),
                 "leg_length_source": "winter_0.530H", "speed_mps": np.nan,
                 "source_subject": spec["coordinates"]})
    return OpenSimExample(name, _subjects_frame([subj]), {"coordinates": coords, "grf": grf},
                          series, events, cycles, dict(spec["grf_columns"]))


def load_opensim_example(name: str = "gait2392", n_samples: int = 101,
                         threshold_n: float = 20.0) -> OpenSimExample:
    """OpenSim example trials as reader cases.

    "gait2392": IK .mot (degrees, knee negative in flexion → flipped) + GRF .mot; right cycles
    cut at ``ground_force_vy`` heel strikes, left at ``1_ground_force_vy`` (one each).
    "moco": Rajagopal coordinates (STO v3, radians, knee positive) + GRF; the coordinates
    cover less than a cycle, so no cycle is cut (``cycles`` has K = 0).
    Adult assumed (age not given); Moco height and mass unknown (NaN).
    """
    if name not in OPENSIM_EXAMPLES:
        raise ValueError(f"unknown example {name!r} (known: {', '.join(OPENSIM_EXAMPLES)})")
    ex = _opensim_example(name, int(n_samples), float(threshold_n))
    return replace(ex, subjects=ex.subjects.copy())

