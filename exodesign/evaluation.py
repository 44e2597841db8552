"""Evaluate one design on a population: kinematics per gait, tidy tables (one row per subject ×
gait × sample × muscle) and limit checks (no I/O)."""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import pandas as pd

from .actuators import get_size
from .geometry import JOINTS, MUSCLE_JOINT, MUSCLE_NAMES, Design
from .kinematics import Kinematics, evaluate
from .sizing import LIMIT_TOLERANCE, within_limits

#: Columns of ``fit_table`` and ``margin_table``.
FIT_COLUMNS = ("subject_id", "gait", "height_m", "fits", "verdict", "min_contraction_margin",
               "min_stretch_margin", "n_failures")
MARGIN_COLUMNS = ("muscle", "gait", "contraction_limit", "max_contraction", "contraction_margin",
                  "stretch_limit", "max_stretch", "stretch_margin", "worst_contraction_subject",
                  "worst_stretch_subject", "min_tendon_length_m")
_NEEDED = ("subject_id", "gait", "muscle", "rest_length_m", "tendon_length_m", "max_contraction",
           "max_stretch", "contraction_limit", "stretch_limit")


# ---- tidy tables ----------------------------------------------------------------------------------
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


# ---- fit and margins ------------------------------------------------------------------------------
def _require(summary: pd.DataFrame, columns) -> None:
    missing = [c for c in columns if c not in summary.columns]
    if missing:
        raise ValueError(f"summary lacks column(s) {', '.join(missing)} (a summary with limits is needed)")


def _decimals_over(observed: float, limit: float) -> tuple[str, str, str]:
    """``observed``, ``limit`` and ``observed − limit`` (fractions, observed > limit) as percent
    strings: one decimal, or as many as it takes for the printed values to differ."""
    lim = f"{100.0 * limit:.6g}"
    for d in range(1, 13):
        obs, over = f"{100.0 * observed:.{d}f}", f"{100.0 * (observed - limit):.{d}f}"
        if float(obs) > float(lim) and float(over) > 0.0:
            break
    return obs, lim, over


def _tendon_mm(tendon_m: float) -> str:
    """A negative tendon [m] in mm: one decimal, or as many as it takes not to print zero."""
    for d in range(1, 13):
        s = f"{1000.0 * tendon_m:.{d}f}"
        if float(s) < 0.0:
            break
    return s.replace("-", "−")


def _failures(rows: pd.DataFrame) -> list[str]:
    """The failed checks of one wearer's rows (one per muscle), worst first.

    Excesses are compared as fractions of rest length: observed − limit for contraction and
    stretch, −tendon / rest length for a negative tendon.
    """
    found = []      # (excess, order, text)
    # pandas-stubs type every itertuples field as any Scalar (None, Timestamp, …): these columns are float
    for i, r in enumerate(rows.itertuples(index=False)):
        k_lim, s_lim = float(r.contraction_limit), float(r.stretch_limit)  # type: ignore[arg-type]  # stub: field is any Scalar
        k, s, t = float(r.max_contraction), float(r.max_stretch), float(r.tendon_length_m)  # type: ignore[arg-type]  # stub: field is any Scalar
        if np.isfinite(k_lim) and k > k_lim + LIMIT_TOLERANCE:
            obs, lim, over = _decimals_over(k, k_lim)
            found.append((k - k_lim, 3 * i, f"{r.muscle} contraction {obs} % > {lim} % ({over} points over)"))
        if np.isfinite(s_lim) and s > s_lim + LIMIT_TOLERANCE:
            obs, lim, over = _decimals_over(s, s_lim)
            found.append((s - s_lim, 3 * i + 1, f"{r.muscle} stretch {obs} % > {lim} % ({over} points over)"))
        if t < -LIMIT_TOLERANCE:
            found.append((-t / float(r.rest_length_m), 3 * i + 2,  # type: ignore[arg-type]  # stub: field is any Scalar
                          f"{r.muscle} tendon {_tendon_mm(t)} mm < 0 (the muscle is longer than the path standing)"))
    return [text for _, _, text in sorted(found, key=lambda f: (-f[0], f[1]))]


def fit_table(summary: pd.DataFrame) -> pd.DataFrame:
    """Whether the design fits each wearer: one row per subject × gait (order of ``summary``).

    Parameters
    ----------
    summary : DataFrame, one row per subject × gait × muscle, as ``EvaluationResult.summary``
        returns (with ``contraction_limit`` and ``stretch_limit``).

    Returns
    -------
    DataFrame with columns ``FIT_COLUMNS``: subject_id, gait, height_m [m], fits (bool), verdict
    ("fits" or "fails: " and each failure, worst first, joined with "; "),
    min_contraction_margin and min_stretch_margin (limit − observed, fractions of rest length,
    the smallest over the muscles; < 0 over the limit), n_failures.

    A wearer fits when every muscle keeps its contraction and stretch limits and has a tendon
    ≥ 0, each up to ``LIMIT_TOLERANCE`` (as ``within_limits``). Muscles without a catalogue size
    have NaN limits: their contraction and stretch are not checked (their tendon is).
    """
    _require(summary, _NEEDED + ("height_m",))
    rows = []
    for (sid, gait), g in summary.groupby(["subject_id", "gait"], sort=False, observed=True):
        failures = _failures(g)
        rows.append({
            "subject_id": sid,
            "gait": gait,
            "height_m": float(g["height_m"].iloc[0]),
            "fits": not failures,
            "verdict": "fits" if not failures else "fails: " + "; ".join(failures),
            "min_contraction_margin": (g["contraction_limit"] - g["max_contraction"]).min(),
            "min_stretch_margin": (g["stretch_limit"] - g["max_stretch"]).min(),
            "n_failures": len(failures),
        })
    out = pd.DataFrame(rows, columns=list(FIT_COLUMNS))
    return out.astype({"fits": bool, "n_failures": int, "min_contraction_margin": float,
                       "min_stretch_margin": float})


def _margins_of(s: pd.DataFrame, gait: str) -> list[dict]:
    rows = []
    for muscle, g in s.groupby("muscle", sort=False, observed=True):
        k_lim, s_lim = float(g["contraction_limit"].iloc[0]), float(g["stretch_limit"].iloc[0])
        ik, is_ = g["max_contraction"].to_numpy().argmax(), g["max_stretch"].to_numpy().argmax()
        k, st = float(g["max_contraction"].iloc[ik]), float(g["max_stretch"].iloc[is_])
        rows.append({
            "muscle": muscle, "gait": gait,
            "contraction_limit": k_lim, "max_contraction": k, "contraction_margin": k_lim - k,
            "stretch_limit": s_lim, "max_stretch": st, "stretch_margin": s_lim - st,
            "worst_contraction_subject": str(g["subject_id"].iloc[ik]),
            "worst_stretch_subject": str(g["subject_id"].iloc[is_]),
            "min_tendon_length_m": float(g["tendon_length_m"].min()),
        })
    return rows


def margin_table(summary: pd.DataFrame) -> pd.DataFrame:
    """The smallest limit margins over all wearers: one row per gait × muscle, and gait "all"
    (over every gait) when ``summary`` has more than one gait.

    Parameters
    ----------
    summary : DataFrame as ``EvaluationResult.summary`` returns.

    Returns
    -------
    DataFrame with columns ``MARGIN_COLUMNS``: muscle, gait, contraction_limit and stretch_limit
    (fractions of rest length; NaN for a muscle without a catalogue size), max_contraction and
    max_stretch (the largest over the wearers), contraction_margin and stretch_margin
    (limit − largest: the smallest margin, < 0 over the limit), worst_contraction_subject and
    worst_stretch_subject (the wearer of the largest; the first one on ties), min_tendon_length_m [m].
    """
    _require(summary, _NEEDED)
    gaits = list(dict.fromkeys(summary["gait"].astype(str)))
    rows = []
    for gait in gaits:
        rows += _margins_of(summary[summary["gait"].astype(str) == gait], gait)
    if len(gaits) > 1:
        rows += _margins_of(summary, "all")
    return pd.DataFrame(rows, columns=list(MARGIN_COLUMNS))


def _margin_rows(kc, ks, lt, sid, kmax, smax, gait: str) -> list[dict]:
    """:func:`_margins_of` from arrays: the wearers' max contraction ``kc``, max stretch ``ks`` and
    tendon ``lt`` [S, 6], their ids [S], the limits [6]."""
    rows = []
    for m, muscle in enumerate(MUSCLE_NAMES):
        k_lim, s_lim = float(kmax[m]), float(smax[m])
        ik, is_ = int(kc[:, m].argmax()), int(ks[:, m].argmax())
        k, st = float(kc[ik, m]), float(ks[is_, m])
        rows.append({
            "muscle": muscle, "gait": gait,
            "contraction_limit": k_lim, "max_contraction": k, "contraction_margin": k_lim - k,
            "stretch_limit": s_lim, "max_stretch": st, "stretch_margin": s_lim - st,
            "worst_contraction_subject": str(sid[ik]), "worst_stretch_subject": str(sid[is_]),
            "min_tendon_length_m": float(lt[:, m].min()),
        })
    return rows


def result_margin_table(result: EvaluationResult, limits: dict) -> pd.DataFrame:
    """``margin_table(result.summary(limits))`` computed from the kinematics' peaks directly (the
    same table, without the per-wearer summary)."""
    kmax = np.asarray(limits["max_contraction"], float)
    smax = np.asarray(limits["max_stretch"], float)
    parts = []
    for g, r in result.gaits.items():
        kin, p = r.kinematics, r.kinematics.peaks()
        parts.append((g, p.max_contraction[0], p.max_stretch[0], kin.tendon_length[0],
                      np.asarray(r.gait.subjects["subject_id"]).astype(str)))
    rows = []
    for g, kc, ks, lt, sid in parts:
        rows += _margin_rows(kc, ks, lt, sid, kmax, smax, g)
    if len(parts) > 1:
        kc, ks, lt, sid = (np.concatenate([q[i] for q in parts]) for i in range(1, 5))
        rows += _margin_rows(kc, ks, lt, sid, kmax, smax, "all")
    return pd.DataFrame(rows, columns=list(MARGIN_COLUMNS))


def muscle_limits(design: Design) -> dict:
    """Contraction and stretch limits [6] (fractions) of each muscle's catalogue size.

    Muscles without a size get NaN limits (no check).
    """
    kmax, smax = np.full(6, np.nan), np.full(6, np.nan)
    for i, m in enumerate(design.muscles):
        if m.size is not None:
            s = get_size(m.size)
            kmax[i], smax[i] = s.max_contraction, s.max_stretch
    return {"max_contraction": kmax, "max_stretch": smax}


@dataclass(frozen=True)
class GaitResult:
    """Kinematics of one design on one gait (B = 1)."""

    gait_name: str
    gait: object          # GaitSet
    kinematics: Kinematics


@dataclass(frozen=True)
class EvaluationResult:
    """One design evaluated on one or more gaits."""

    design: Design
    gaits: dict = field(default_factory=dict)   # name → GaitResult

    def samples(self) -> pd.DataFrame:
        """Tidy per-sample table over all gaits (see ``kinematics_table``)."""
        return pd.concat([kinematics_table(r.kinematics, r.gait, g) for g, r in self.gaits.items()],
                         ignore_index=True)

    def summary(self, limits: dict | None = None) -> pd.DataFrame:
        """Peaks per subject × gait × muscle, with the limits and ``within_limits``; ``limits``
        ``{"max_contraction": [6], "max_stretch": [6]}`` fractions, default the catalogue's
        (:func:`muscle_limits`)."""
        lim = muscle_limits(self.design) if limits is None else limits
        return pd.concat([summary_table(r.kinematics, r.gait, g, limits=lim) for g, r in self.gaits.items()],
                         ignore_index=True)

    def population_summary(self) -> pd.DataFrame:
        """Mean ± SD over subjects of each muscle's peaks, per gait."""
        return population_table(self.summary())

    def fit(self, limits: dict | None = None) -> pd.DataFrame:
        """Whether the design fits each wearer, one row per subject × gait (see ``fit_table``)."""
        return fit_table(self.summary(limits))

    def margins(self, limits: dict | None = None) -> pd.DataFrame:
        """Smallest limit margins over the wearers per gait × muscle (see ``margin_table``)."""
        return result_margin_table(self, muscle_limits(self.design) if limits is None else limits)


def evaluate_design(design: Design, gaitsets) -> EvaluationResult:
    """Kinematics of ``design`` on each gait: ``gaitsets`` a dict name → GaitSet, a Population or
    one GaitSet (named by its gait)."""
    if hasattr(gaitsets, "gaits") and hasattr(gaitsets, "gait"):          # a Population
        gaitsets = {g: gaitsets.gait(g) for g in gaitsets.gaits}
    elif hasattr(gaitsets, "angles") and hasattr(gaitsets, "gait"):       # one GaitSet
        gaitsets = {gaitsets.gait: gaitsets}
    if not isinstance(gaitsets, dict) or not gaitsets:
        raise TypeError("gaitsets must be a Population, a GaitSet or a non-empty dict name -> GaitSet")
    return EvaluationResult(design, {g: GaitResult(g, gs, evaluate(design, gs)) for g, gs in gaitsets.items()})


def reevaluate_extremes(design: Design, gaitsets: dict, chunk: int = 2000) -> tuple[np.ndarray, np.ndarray]:
    """Worst (over every subject of every gait) max contraction and max stretch [6] of a design,
    from the full per-sample kinematics (:func:`exodesign.kinematics.evaluate`), in subject chunks."""
    kmax, smax = reevaluate_extremes_of([design], gaitsets, chunk)
    return kmax[0], smax[0]


def reevaluate_extremes_of(designs, gaitsets: dict, chunk: int = 2000) -> tuple[np.ndarray, np.ndarray]:
    """:func:`reevaluate_extremes` of B designs at once: [B, 6] each (designs × subjects evaluated in
    batches of at most ``chunk`` design-subject pairs; the largest values do not depend on how)."""
    designs = list(designs)
    B = len(designs)
    kmax, smax = np.full((B, 6), -np.inf), np.full((B, 6), -np.inf)
    for gs in gaitsets.values():
        angles, rates, heights = np.asarray(gs.angles), np.asarray(gs.rates), np.asarray(gs.height_m, float)
        S = len(heights)
        per = max(1, chunk // max(1, S))               # designs per batch with every subject
        step = S if per > 1 or S <= chunk else chunk   # subjects per batch
        for b0 in range(0, B, per):
            for s in range(0, S, step):
                k = evaluate(designs[b0:b0 + per], angles[s:s + step], rates=rates[s:s + step],
                             heights=heights[s:s + step]).peaks()
                kmax[b0:b0 + per] = np.maximum(kmax[b0:b0 + per], k.max_contraction.max(axis=1))
                smax[b0:b0 + per] = np.maximum(smax[b0:b0 + per], k.max_stretch.max(axis=1))
    return kmax, smax
