"""Pareto sets, hypervolume and the recommended (knee-point) design of a run (pure, no I/O).

Inputs are an optuna study filled by the runner — each COMPLETE trial has the design variables
(``DesignSpaceMap.names``, floats in metres, and ``size_names``, categorical catalogue sizes) as
params, ``values`` = the objective row F in ``Problem.objective_names`` order (minimised;
``torque_margin`` stored negated) and one constraint per ``Problem.constraint_names``
(``trial.set_constraint``; ≤ 0 feasible) — and the Problem itself.

Pareto sets (feasible trials only, non-dominated under minimisation, see ``docs/optimize_report.md``):

* ``walking`` — every study objective except ``running_velocity`` (needs ``walking_velocity``);
* ``running`` — every study objective except ``walking_velocity`` (needs ``running_velocity``);
* ``both`` — every study objective.

Objective columns of the tables carry their units: ``walking_velocity_mps``,
``running_velocity_mps`` [m/s], ``volume_m3`` [m³], ``torque_margin`` [-] (as a margin, higher is
better; the optimizer minimises its negative).
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
import pandas as pd

#: Table column of each objective (units in the name).
OBJECTIVE_COLUMNS = {
    "walking_velocity": "walking_velocity_mps",
    "running_velocity": "running_velocity_mps",
    "volume": "volume_m3",
    "torque_margin": "torque_margin",
    "air_per_stride": "air_per_stride_m3",
    "valve_conductance": "valve_conductance_m3_s_pa",
    "assistance_error": "assistance_error",
}
#: Unit of each objective as stored (SI; free air in m³ at ISO 8778).
OBJECTIVE_UNITS = {"walking_velocity": "m/s", "running_velocity": "m/s", "volume": "m³", "torque_margin": "-",
                   "air_per_stride": "m³ free air", "valve_conductance": "m³/(s·Pa)", "assistance_error": "-"}
#: Stored (minimised) value = sign × the objective's natural value.
STORED_SIGN = {"walking_velocity": 1.0, "running_velocity": 1.0, "volume": 1.0, "torque_margin": -1.0,
               "air_per_stride": 1.0, "valve_conductance": 1.0, "assistance_error": 1.0}

#: Hypervolume reference point per objective, in the stored (minimised) form, for the report and
#: the runner's progress hypervolume alike: walking 2.0 m/s and running 4.0 m/s peak muscle
#: velocity (≈ 2× the largest muscle speeds the source papers report: walking peaks ≤ 0.5 m/s,
#: running ≈ 1 m/s — generous so every plausible design counts), 1e-3 m³ (1 l) of muscle volume
#: (six 40 mm muscles of 0.13 m, or six 20 mm muscles of 0.53 m), torque_margin stored as −margin
#: → 1.0 (margin −1: no capacity at all); 10 NL of free air per stride (≈ 10× what 30 % ankle
#: plantarflexion takes in walking), a valve of 50 dm³/(s·bar) (≈ 7× the largest walking need), an
#: assistance error of 1 (nothing delivered). A design contributes hypervolume only where it is
#: better than this point in every objective.
REFERENCE_POINT = {"walking_velocity": 2.0, "running_velocity": 4.0, "volume": 1.0e-3, "torque_margin": 1.0,
                   "air_per_stride": 1.0e-2, "valve_conductance": 5.0e-7, "assistance_error": 1.0}


#: Constraint families and their units (``Problem.constraint_names``: ``<family>.<...>``).
CONSTRAINT_UNITS = {"sizing": "m", "moment_arm": "m", "torque": "-", "robust": "points", "assist": "-"}

#: Relative distance to a constraint's bound under which it counts as binding (1 %).
NEAR_BOUND = 0.01


# ---- objectives ---------------------------------------------------------------------------------
def objective_with_unit(name: str, v: float) -> str:
    """An objective's value (natural sign) with its unit: volume [m³] in cm³, velocities in m/s."""
    if not np.isfinite(v):
        return "–" if np.isnan(v) else ("∞" if v > 0 else "−∞")
    if name == "volume":
        return f"{v * 1e6:.1f} cm³"
    if name.endswith("_velocity"):
        return f"{v:.4f} m/s"
    return f"{v:+.3f}"


def reference_point(objective_names) -> np.ndarray:
    """The hypervolume reference point [k] for objectives in stored (minimised) form."""
    try:
        return np.array([REFERENCE_POINT[n] for n in objective_names], dtype=np.float64)
    except KeyError as e:
        raise ValueError(f"no reference point for objective {e.args[0]!r}") from None


def study_reference_point(study) -> np.ndarray:
    """The reference point of a study's objectives (in ``study.objectives`` order)."""
    return reference_point(study.objectives)


def set_objectives(objective_names) -> dict:
    """Objectives of each Pareto set a study has: set name → tuple of objective names.

    ``walking`` exists if the study minimises ``walking_velocity``, ``running`` if it minimises
    ``running_velocity``; ``both`` (all objectives) always exists.
    """
    names = tuple(objective_names)
    out = {}
    if "walking_velocity" in names:
        out["walking"] = tuple(n for n in names if n != "running_velocity")
    if "running_velocity" in names:
        out["running"] = tuple(n for n in names if n != "walking_velocity")
    out["both"] = names
    return out


def objective_matrix(table: pd.DataFrame, objective_names) -> np.ndarray:
    """F [N, k] in stored (minimised) form from a trials table's objective columns."""
    cols = [STORED_SIGN[n] * table[OBJECTIVE_COLUMNS[n]].to_numpy(dtype=np.float64) for n in objective_names]
    return np.stack(cols, axis=1) if cols else np.zeros((len(table), 0))


# ---- the trials table ---------------------------------------------------------------------------
def constraint_columns(table: pd.DataFrame) -> list[str]:
    """The constraint columns of a trials table (``sizing.*``, ``moment_arm.*``, ``torque.*``)."""
    return [c for c in table.columns if c.split(".", 1)[0] in CONSTRAINT_UNITS and "." in c]


def _generation(trial):
    if "generation" in trial.user_attrs:
        return trial.user_attrs["generation"]
    for k, v in trial.system_attrs.items():
        if k.endswith(":generation"):
            return v
    return None


def trials_table(optuna_study, problem) -> pd.DataFrame:
    """One row per COMPLETE trial.

    Columns: ``number``, ``generation`` (if the sampler or runner recorded one), ``feasible``,
    ``total_violation`` (Σ of positive constraint values), the objectives (natural sign, units in
    the names, see ``OBJECTIVE_COLUMNS``), every param (variables [m], sizes), every constraint
    value (``Problem.constraint_names``; ≤ 0 feasible), ``duration_s``.

    Trials whose constraints are missing are infeasible (NaN constraint values).
    """
    import optuna

    space = problem.space
    params = list(space.names) + list(space.size_names)
    objectives = list(problem.objective_names)
    constraints = list(problem.constraint_names)
    trials = optuna_study.get_trials(deepcopy=False, states=(optuna.trial.TrialState.COMPLETE,))
    rows = []
    for t in trials:
        row: dict[str, Any] = {"number": int(t.number)}
        gen = _generation(t)
        row["generation"] = None if gen is None else int(gen)
        values = list(t.values) if t.values is not None else [np.nan] * len(objectives)
        for n, v in zip(objectives, values):
            row[OBJECTIVE_COLUMNS[n]] = STORED_SIGN[n] * float(v)
        for p in params:
            row[p] = t.params.get(p, np.nan if p in space.names else None)
        con = t.constraints
        if con and all(k.isdigit() for k in con):           # old list format: by position
            con = {constraints[int(k)]: v for k, v in con.items() if int(k) < len(constraints)}
        for c in constraints:
            row[c] = float(con[c]) if c in con else np.nan
        d = t.duration
        row["duration_s"] = d.total_seconds() if d is not None else np.nan
        rows.append(row)
    columns = (["number", "generation", "feasible", "total_violation"] + [OBJECTIVE_COLUMNS[n] for n in objectives]
               + params + constraints + ["duration_s"])
    df = pd.DataFrame(rows, columns=[c for c in columns if c not in ("feasible", "total_violation")])
    G = df[constraints].to_numpy(dtype=np.float64) if constraints else np.zeros((len(df), 0))
    known = ~np.isnan(G).any(axis=1)
    df.insert(2, "feasible", known & np.all(np.where(np.isnan(G), np.inf, G) <= 0.0, axis=1))
    df.insert(3, "total_violation", np.where(known, np.clip(np.where(np.isnan(G), 0.0, G), 0.0, None).sum(axis=1),
                                             np.nan))
    if df["generation"].isna().all():
        df = df.drop(columns="generation")
    else:
        df["generation"] = df["generation"].astype("Int64")
    for s in space.size_names:
        df[s] = df[s].astype(object)
    return df.sort_values("number", kind="stable").reset_index(drop=True)


def design_inputs(table: pd.DataFrame, space) -> tuple[np.ndarray, np.ndarray | None]:
    """(X [N, n_var] m, size_index [N, n_size] ints or None) of the rows of a trials table."""
    X = table[list(space.names)].to_numpy(dtype=np.float64) if space.names else np.zeros((len(table), 0))
    if not space.size_choices:
        return X, None
    idx = np.zeros((len(table), len(space.size_choices)), dtype=int)
    for c, ((_, choices), name) in enumerate(zip(space.size_choices, space.size_names)):
        for r, v in enumerate(table[name].to_numpy()):
            idx[r, c] = int(v) if isinstance(v, (int, np.integer)) else list(choices).index(str(v))
    return X, idx


# ---- fronts -------------------------------------------------------------------------------------
def pareto_mask(F) -> np.ndarray:
    """Non-dominated rows of F [N, k] under minimisation (bool [N]).

    Row i is dominated if some row j is ≤ in every objective and < in one; equal rows do not
    dominate each other (all are kept). Rows with a NaN are never on the front.
    Uses ``moocore.is_nondominated`` (keep_weakly=True).
    """
    F = np.asarray(F, dtype=np.float64)
    if F.ndim != 2:
        raise ValueError("F must be [N, k]")
    out = np.zeros(F.shape[0], dtype=bool)
    ok = ~np.isnan(F).any(axis=1)
    if F.shape[0] == 0 or not ok.any():
        return out
    if F.shape[1] == 0:
        out[ok] = True
        return out
    import moocore

    out[ok] = np.asarray(moocore.is_nondominated(F[ok], keep_weakly=True), dtype=bool)
    return out


def hypervolume(F, reference_point) -> float:
    """Hypervolume dominated by F [N, k] (minimised) up to ``reference_point`` [k] (``moocore``).

    Points not strictly better than the reference point in every objective add nothing; an
    empty front has hypervolume 0. Units: the product of the objectives' units.
    """
    F = np.asarray(F, dtype=np.float64).reshape(-1, len(np.atleast_1d(reference_point)))
    ref = np.asarray(reference_point, dtype=np.float64)
    F = F[np.isfinite(F).all(axis=1)]
    F = F[(F < ref[None, :]).all(axis=1)]
    if F.shape[0] == 0:
        return 0.0
    import moocore

    return float(moocore.hypervolume(F, ref=ref))


def normalise_front(F) -> np.ndarray:
    """Each objective of a front F [n, k] min–max scaled to [0, 1] (0 best); constant ones → 0."""
    F = np.asarray(F, dtype=np.float64)
    lo, hi = F.min(axis=0), F.max(axis=0)
    span = hi - lo
    return np.where(span > 0, (F - lo) / np.where(span > 0, span, 1.0), 0.0)


def knee_point(F) -> tuple[int, str]:
    """The recommended point of a front F [n, k] (minimised): (row index, why).

    Rule: every objective is min–max normalised over the front (0 = the front's best value,
    1 = its worst; an objective constant over the front is 0 everywhere), and the point closest
    (Euclidean) to the utopia point (0, …, 0) is chosen; ties go to the first row. The choice
    does not change if an objective is scaled by a positive factor or shifted.
    """
    F = np.asarray(F, dtype=np.float64)
    if F.ndim != 2 or F.shape[0] == 0:
        raise ValueError("knee_point needs a non-empty front [n, k]")
    n, k = F.shape
    if n == 1:
        return 0, "the only design on the front"
    Z = normalise_front(F)
    d = np.sqrt((Z ** 2).sum(axis=1))
    i = int(np.argmin(d))
    order = np.sort(d)
    varying = int(((F.max(axis=0) - F.min(axis=0)) > 0).sum())
    why = (f"closest to the utopia point of the {n} front designs: each objective min–max normalised over the "
           f"front (0 best, 1 worst; {varying} of {k} objectives vary), Euclidean distance {d[i]:.3f} "
           f"(next {order[1]:.3f}, front median {np.median(d):.3f})")
    if k == 1 or varying <= 1:
        why = f"best value of the only objective that varies over the {n} front designs (distance {d[i]:.3f})"
        if varying == 0:
            why = f"all {n} front designs have the same objectives; the first is taken"
    return i, why


@dataclass(frozen=True)
class ParetoSet:
    """One feasible Pareto set.

    Attributes
    ----------
    name : "walking" | "running" | "both"
    objectives : tuple of objective names it is non-dominated in
    trials : DataFrame — its rows of the trials table, sorted by the first objective
    F : ndarray [n, k] stored (minimised) objective values of those rows
    knee : int or None — row (position in ``trials``) of the knee point
    knee_reason : str
    """

    name: str
    objectives: tuple
    trials: pd.DataFrame
    F: np.ndarray
    knee: int | None
    knee_reason: str

    @property
    def knee_trial(self) -> int | None:
        """Trial number of the knee point."""
        return None if self.knee is None else int(self.trials["number"].iloc[self.knee])

    def __len__(self) -> int:
        return len(self.trials)


def spread_subset(F, n: int, first=()) -> np.ndarray:
    """Rows of ``F`` [N, k] (a front, stored form) spread over it: ``first`` (row indices kept
    first), each objective's best row, then farthest-point sampling in objectives scaled to [0, 1]
    over the front (the row farthest from those taken; ties to the lower row) until ``n`` rows.
    Returns the sorted row indices [min(n, N)]; all of them when N ≤ n."""
    F = np.asarray(F, dtype=np.float64)
    N = len(F)
    if N <= n:
        return np.arange(N)
    lo, hi = F.min(axis=0), F.max(axis=0)
    Z = (F - lo) / np.where(hi > lo, hi - lo, 1.0)
    taken: list[int] = []
    for r in [*first, *np.argmin(F, axis=0)]:
        if 0 <= int(r) < N and int(r) not in taken and len(taken) < n:
            taken.append(int(r))
    d = np.full(N, np.inf)
    for r in taken:
        d = np.minimum(d, np.linalg.norm(Z - Z[r], axis=1))
    while len(taken) < n:
        r = int(np.argmax(d))
        taken.append(r)
        d = np.minimum(d, np.linalg.norm(Z - Z[r], axis=1))
    return np.sort(np.asarray(taken, dtype=int))


def pareto_sets(table: pd.DataFrame, objective_names) -> dict:
    """Feasible Pareto sets of a trials table: set name → ParetoSet (see ``set_objectives``)."""
    out = {}
    feasible = table[table["feasible"].astype(bool)] if len(table) else table
    for name, objs in set_objectives(objective_names).items():
        F_all = objective_matrix(feasible, objs)
        mask = pareto_mask(F_all) & np.isfinite(F_all).all(axis=1)
        rows = feasible[mask].copy()
        F = F_all[mask]
        if len(rows):
            order = np.lexsort(tuple([rows["number"].to_numpy()] + [F[:, j] for j in range(F.shape[1] - 1, -1, -1)]))
            rows, F = rows.iloc[order].reset_index(drop=True), F[order]
            knee, why = knee_point(F)
        else:
            rows = rows.reset_index(drop=True)
            knee, why = None, "no feasible design"
        out[name] = ParetoSet(name, tuple(objs), rows, F, knee, why)
    return out


# ---- constraints --------------------------------------------------------------------------------
def violated(row, constraint_names) -> list[str]:
    """Names of the constraints a trials-table row violates (value > 0 or unknown)."""
    return [c for c in constraint_names if not (float(row[c]) <= 0.0)]


def least_infeasible(table: pd.DataFrame, n: int = 5) -> pd.DataFrame:
    """The ``n`` infeasible trials with the smallest ``total_violation`` (ties: lower trial number),
    with a ``violated`` column listing the constraints each one violates."""
    cons = constraint_columns(table)
    bad = table[~table["feasible"].astype(bool)]
    bad = bad[bad["total_violation"].notna()]
    bad = bad.sort_values(["total_violation", "number"], kind="stable").head(n).copy()
    bad["violated"] = [", ".join(violated(r, cons)) for _, r in bad.iterrows()]
    return bad.reset_index(drop=True)


def constraint_summary(table: pd.DataFrame, constraint_names=None) -> pd.DataFrame:
    """Per constraint: unit, trials violating it (count and share of all complete trials), the
    worst (largest) and best (smallest) value, and how often it is the only one violated."""
    cons = list(constraint_names) if constraint_names is not None else constraint_columns(table)
    n = len(table)
    G = table[cons].to_numpy(dtype=np.float64) if n else np.zeros((0, len(cons)))
    viol = ~(G <= 0.0)
    rows = []
    for j, c in enumerate(cons):
        rows.append({
            "constraint": c,
            "unit": CONSTRAINT_UNITS.get(c.split(".", 1)[0], "-"),
            "n_violating": int(viol[:, j].sum()),
            "share_violating": float(viol[:, j].mean()) if n else 0.0,
            "only_violation": int((viol[:, j] & (viol.sum(axis=1) == 1)).sum()),
            "max_value": float(np.nanmax(G[:, j])) if n and np.isfinite(G[:, j]).any() else np.nan,
            "min_value": float(np.nanmin(G[:, j])) if n and np.isfinite(G[:, j]).any() else np.nan,
        })
    return pd.DataFrame(rows, columns=["constraint", "unit", "n_violating", "share_violating", "only_violation",
                                       "max_value", "min_value"])


def constraint_scale(constraint_names, rest_length, min_moment_arm: float) -> np.ndarray:
    """The scale of each constraint's bound [n_con], for 'within 1 % of its bound' (G ≥ −1 %·scale).

    ``sizing.<m>``: the muscle's rest length l0 [m] (the admissible rest-length interval ends
    within 1 % of l0); ``moment_arm.<m>``: ``min_moment_arm_m`` (1 mm if that is 0) [m];
    ``torque.*``: 1 (capacity below 1.01 × the requirement).
    """
    from ..geometry import MUSCLE_NAMES

    rest_length = np.asarray(rest_length, dtype=np.float64)
    out = []
    for c in constraint_names:
        fam, _, rest = c.partition(".")
        if fam == "sizing":
            out.append(float(rest_length[MUSCLE_NAMES.index(rest)]))
        elif fam == "moment_arm":
            out.append(float(min_moment_arm) if min_moment_arm > 0 else 1e-3)
        else:
            out.append(1.0)
    return np.array(out)


def near_bound(G_row, constraint_names, rest_length, min_moment_arm: float, tol: float = NEAR_BOUND) -> list[str]:
    """Constraints of one design that are violated or within ``tol`` (1 %) of their bound.

    G_row [n_con] in each constraint's unit, rest_length [6] m, min_moment_arm [m] (the scales of
    :func:`constraint_scale`)."""
    G_row = np.asarray(G_row, dtype=np.float64)
    scale = constraint_scale(constraint_names, rest_length, min_moment_arm)
    return [c for c, g, s in zip(constraint_names, G_row, scale) if not (g < -tol * s)]


def hypervolume_history(table, objective_names, block: int | None = None):
    """Hypervolume of the feasible front after each generation (DataFrame, one row per generation).

    Columns: ``generation``, ``n_trials`` (complete trials up to it), ``n_feasible``, ``n_front``
    (non-dominated feasible trials in ``objective_names``), ``hypervolume`` (stored, minimised
    form, up to :func:`pareto.reference_point`; units the product of the objectives'). Without a
    ``generation`` column the trials are taken in blocks of ``block`` trial numbers (default: 100
    blocks over the run).
    """
    cols = ["generation", "n_trials", "n_feasible", "n_front", "hypervolume"]
    if not len(table):
        return pd.DataFrame(columns=cols)
    objs = tuple(objective_names)
    ref = reference_point(objs)
    number = table["number"].to_numpy()
    if "generation" in table and table["generation"].notna().any():
        gen = table["generation"].astype("Float64").fillna(-1).to_numpy(dtype=np.float64).astype(int)
    else:
        step = block or max(1, int(np.ceil((number.max() + 1) / 100)))
        gen = number // step
    feasible = table["feasible"].to_numpy(dtype=bool)
    F = objective_matrix(table, objs)
    front = np.zeros((0, len(objs)))
    rows, n_trials, n_feasible = [], 0, 0
    for g in np.unique(gen):
        now = gen == g
        n_trials += int(now.sum())
        new = F[now & feasible]
        new = new[np.isfinite(new).all(axis=1)]
        n_feasible += len(new)
        if len(new):
            front = np.vstack([front, new])
            front = front[pareto_mask(front)]
        rows.append({"generation": int(g), "n_trials": n_trials, "n_feasible": n_feasible, "n_front": len(front),
                     "hypervolume": hypervolume(front, ref) if len(front) else 0.0})
    return pd.DataFrame(rows, columns=cols)
