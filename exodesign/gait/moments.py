"""Joint moments next to the angles: reading inverse-dynamics files and checking them.

Convention (all shipped data, every reader): the **internal** joint moment about the sagittal
axis, positive in the direction of a positive angle — hip flexor, knee flexor, ankle
dorsiflexor moments positive — per kg body mass [N·m/kg] inside the cycles (the mass is the
subject's), N·m on a GaitSet (:attr:`exodesign.gait.population.GaitSet.moments`).

=================== ============================ ==============================================
project moment      OpenSim inverse dynamics      sign
=================== ============================ ==============================================
hip_flex_moment     ``hip_flexion_<r|l>_moment``  as is (all models)
knee_flex_moment    ``knee_angle_<r|l>_moment``   the knee angle's sign: gait2392/Hamner (+ in
                                                 extension) flipped, Rajagopal (+ in flexion) as
                                                 is — decided with the angles (``knee_sign``)
ankle_dorsi_moment  ``ankle_angle_<r|l>_moment``  as is (+ dorsiflexion)
=================== ============================ ==============================================

CSV: columns ``hip_flex_moment``, ``knee_flex_moment``, ``ankle_dorsi_moment`` with a unit in
the header (``hip_flex_moment_Nm``, ``…_Nm_kg``, ``[N*m]``, ``(N·m/kg)``) or given; a time or
phase column as for angles (:func:`exodesign.gait.csv_io.read_angle_csv`).

Checks (:func:`check_moments`): finite; per-kg magnitude plausible (the largest shipped peak is
3.1 N·m/kg, the running ankle; more than :data:`MAX_PER_KG` means N·m given as N·m/kg, or a
wrong mass; a cycle whose largest moment is below :data:`MIN_PEAK_PER_KG` is not a loaded gait
cycle); each joint's mean cycle correlates with the shipped population's mean moment cycle
(:data:`MIN_CORRELATION`; an inverted sign or swapped columns are named).
"""
from __future__ import annotations

import re
from dataclasses import dataclass

import numpy as np

from ..errors import GaitDataError
from .opensim_io import OpenSimTable, read_opensim_table
from .series import readonly
from .shape import cross_correlations, likely_cause
from .validate import check_finite, check_time

MOMENT_NAMES = ("hip_flex_moment", "knee_flex_moment", "ankle_dorsi_moment")
#: OpenSim inverse-dynamics coordinate of each moment (``<coordinate>_<r|l>_moment``).
ID_COORDINATES = {"hip_flex_moment": "hip_flexion", "knee_flex_moment": "knee_angle",
                  "ankle_dorsi_moment": "ankle_angle"}
#: Largest plausible |moment| per kg body mass [N·m/kg] (shipped peaks: ≤ 3.1).
MAX_PER_KG = 6.0
#: A gait cycle's largest |moment| per kg is at least this [N·m/kg] (shipped: ≥ 0.9, ankle).
MIN_PEAK_PER_KG = 0.2
#: Smallest correlation of a joint's mean moment cycle with the shipped population's [-].
MIN_CORRELATION = 0.3
SIGN_HINT = {"hip_flex_moment": "extensor moment positive?",
             "knee_flex_moment": "extensor moment positive? (the knee angle's sign convention, knee_sign / model)",
             "ankle_dorsi_moment": "plantarflexor moment positive?"}


@dataclass(frozen=True, eq=False)
class MomentSeries:
    """The three sagittal moments of one leg from one file, in the project's convention.

    per_kg : ndarray [N, 3] N·m/kg; time_s [N] s or None; phase [N] or None; columns: the
    source column of each moment; mass_kg: the mass it was divided by (NaN: given per kg).
    """

    source: str
    per_kg: np.ndarray
    time_s: np.ndarray | None
    phase: np.ndarray | None
    side: str
    columns: tuple
    mass_kg: float

    @property
    def angles(self) -> np.ndarray:
        """``per_kg`` under the name :func:`exodesign.gait.cycles.cut_cycles` cuts."""
        return self.per_kg


def _require_mass(source: str, mass_kg) -> float:
    m = float("nan") if mass_kg is None else float(mass_kg)
    if not np.isfinite(m) or not (5.0 < m < 300.0):
        raise GaitDataError(source, "mass_kg", "moments in N·m need the body mass to be given per kg "
                                               f"(mass_kg, 5-300 kg; got {mass_kg})")
    return m


def moments_from_table(table: OpenSimTable, side: str = "R", *, knee_sign: str, mass_kg) -> MomentSeries:
    """OpenSim inverse dynamics (``*_moment`` columns, N·m) → :class:`MomentSeries` [N·m/kg].

    ``knee_sign``: the knee angle's convention in the model, as decided for its angles
    ("flexion_positive": Rajagopal; "flexion_negative": gait2392, Hamner)."""
    src = table.path
    suffix = {"R": "_r", "L": "_l"}.get(side.upper())
    if suffix is None:
        raise GaitDataError(src, None, f"side must be 'R' or 'L', not {side!r}")
    if knee_sign not in ("flexion_positive", "flexion_negative"):
        raise GaitDataError(src, "knee_angle" + suffix + "_moment",
                            "the knee moment's sign follows the knee angle's, which is not known: give knee_sign "
                            "(flexion_positive | flexion_negative) or the model (gait2392, rajagopal, …)")
    mass = _require_mass(src, mass_kg)
    cols, data = [], []
    for name in MOMENT_NAMES:
        label = f"{ID_COORDINATES[name]}{suffix}_moment"
        if label not in table:
            have = [c for c in table.labels if c.endswith("_moment")]
            raise GaitDataError(src, label, "missing column (an OpenSim inverse-dynamics file has "
                                            f"<coordinate>_{suffix[1]}_moment columns; this one has "
                                            f"{', '.join(have[:8]) or 'none'})")
        v = np.asarray(table.column(label), dtype=np.float64)
        if name == "knee_flex_moment" and knee_sign == "flexion_negative":
            v = -v
        cols.append(label)
        data.append(v)
    per_kg = np.stack(data, axis=1) / mass
    check_time(src, table.time)
    check_finite(src, per_kg, cols)
    return MomentSeries(src, readonly(per_kg), readonly(np.asarray(table.time, dtype=np.float64)), None,
                        side.upper(), tuple(cols), mass)


def read_moment_sto(path, side: str = "R", *, knee_sign: str, mass_kg) -> MomentSeries:
    """Read an OpenSim inverse-dynamics ``.sto`` (see :func:`moments_from_table`)."""
    return moments_from_table(read_opensim_table(path), side, knee_sign=knee_sign, mass_kg=mass_kg)


_UNIT = re.compile(r"[\s_\[\(]*(n\s*[*·.]?\s*m(?:\s*/\s*kg|_?kg)?|nm(?:_?kg|/kg)?)[\]\)]*$", re.IGNORECASE)


def _unit_of(label: str) -> tuple[str, str | None]:
    """(base name, "N*m" | "N*m/kg" | None) of a CSV header."""
    low = label.strip()
    m = _UNIT.search(low)
    if not m:
        return low.lower(), None
    unit = m.group(1).lower().replace(" ", "")
    base = low[:m.start()].rstrip(" _[(").lower()
    return base, ("N*m/kg" if "kg" in unit else "N*m")


def read_moment_csv(path, *, units: str | None = None, mass_kg=None, side: str = "?") -> MomentSeries:
    """A CSV of the three moments (module docstring) → :class:`MomentSeries` [N·m/kg].

    ``units``: "N*m" or "N*m/kg" when the header does not say; N·m needs ``mass_kg``."""
    import pandas as pd

    from ..files import read_user_text

    src = str(path)
    text = read_user_text(path, "moment file", 512 * 1024 * 1024)
    from io import StringIO

    try:
        df = pd.read_csv(StringIO(text), sep=None, engine="python")
    except (ValueError, pd.errors.ParserError) as e:
        raise GaitDataError(src, None, f"not a CSV table ({str(e).splitlines()[0]})") from None
    found: dict[str, tuple[str, str | None]] = {}
    for col in df.columns:
        base, unit = _unit_of(str(col))
        if base in MOMENT_NAMES:
            if base in found:
                raise GaitDataError(src, str(col), f"duplicated column (also {found[base][0]})")
            found[base] = (str(col), unit)
    for name in MOMENT_NAMES:
        if name not in found:
            raise GaitDataError(src, name, f"missing column (the file has {', '.join(map(str, df.columns[:10]))})")
    declared = {u for _, u in found.values() if u is not None}
    if len(declared) > 1:
        raise GaitDataError(src, found[MOMENT_NAMES[0]][0], "the moment columns declare different units")
    unit = declared.pop() if declared else None
    if units is not None:
        u = units.replace("·", "*").replace(" ", "")
        if u not in ("N*m", "N*m/kg"):
            raise GaitDataError(src, "units", f"unknown moment unit {units!r} (N*m or N*m/kg)")
        if unit is not None and unit != u:
            raise GaitDataError(src, found[MOMENT_NAMES[0]][0], f"the header says {unit}, the units given {u}")
        unit = u
    if unit is None:
        raise GaitDataError(src, found[MOMENT_NAMES[0]][0], "no unit: name the columns …_Nm or …_Nm_kg, or give "
                                                           "the units (N*m or N*m/kg)")
    cols = tuple(found[n][0] for n in MOMENT_NAMES)
    values = df[list(cols)].apply(pd.to_numeric, errors="coerce").to_numpy(dtype=np.float64)
    check_finite(src, values, list(cols), first_row=2)
    mass = float("nan")
    if unit == "N*m":
        mass = _require_mass(src, mass_kg)
        values = values / mass
    low = {str(c).strip().lower(): str(c) for c in df.columns}
    time = phase = None
    tcol = next((low[c] for c in ("time", "time_s", "t") if c in low), None)
    pcol = next((low[c] for c in ("phase", "phase_percent", "percent", "pct", "gait_cycle_pct", "cycle_pct") if c in low),
                None)
    if tcol is not None:
        time = df[tcol].to_numpy(dtype=np.float64)
        check_time(src, time, tcol, first_row=2)
    elif pcol is not None:
        phase = df[pcol].to_numpy(dtype=np.float64)
        if np.nanmax(phase) > 1.5:
            phase = phase / 100.0
    else:
        raise GaitDataError(src, None, "no time or phase column (time, time_s, phase, phase_percent, percent)")
    return MomentSeries(src, readonly(values), None if time is None else readonly(time),
                        None if phase is None else readonly(phase), side, cols, mass)


# ---------------------------------------------------------------- checks
def moment_correlations(per_kg, reference) -> np.ndarray:
    """C [3, 3]: correlation of the mean cycle's moment j (per_kg [K, T, 3]) with moment k of
    ``reference`` [T, 3] N·m/kg (the shipped mean: ``population.reference_moments``)."""
    return cross_correlations(per_kg, reference)


def check_moments(source: str, per_kg, gait: str, reference=None, columns=None, shape_check: bool = True) -> None:
    """Raise :class:`GaitDataError` (naming the column) unless cycles of moments per kg
    [K, T, 3] N·m/kg are finite, of a plausible size and, with ``shape_check``, shaped like
    ``reference`` [T, 3] N·m/kg, the shipped population's mean moments of ``gait`` (signs, column
    order; needed with ``shape_check``)."""
    m = np.asarray(per_kg, dtype=np.float64)
    names = list(columns) if columns is not None else list(MOMENT_NAMES)
    check_finite(source, m.reshape(-1, 3), names)
    peak = np.abs(m).max(axis=(0, 1))
    j = int(np.argmax(peak))
    if peak[j] > MAX_PER_KG:
        raise GaitDataError(source, names[j], f"|moment| up to {peak[j]:.1f} N·m/kg (at most {MAX_PER_KG:g} expected): "
                                              "N·m given as N·m/kg, or the wrong body mass?")
    cyc_peak = np.abs(m).max(axis=(1, 2))
    if cyc_peak.min() < MIN_PEAK_PER_KG:
        i = int(np.argmin(cyc_peak))
        raise GaitDataError(source, None, f"cycle {i + 1}: the largest moment is {cyc_peak[i]:.3f} N·m/kg (a gait "
                                          f"cycle reaches at least {MIN_PEAK_PER_KG:g}): not a loaded stride, or "
                                          "not N·m?")
    if not shape_check:
        return
    if reference is None:
        raise ValueError("check_moments: shape_check needs the reference moments (population.reference_moments)")
    C = moment_correlations(m, reference)
    for j, name in enumerate(MOMENT_NAMES):
        own = C[j, j]
        if own >= MIN_CORRELATION:
            continue
        why = likely_cause(C, j, names, MOMENT_NAMES, SIGN_HINT[name], "it does not look like this joint's moment "
                                                                       "in this gait")
        raise GaitDataError(source, names[j], f"the mean {gait} cycle correlates {own:.2f} with the shipped "
                                              f"population's {name} (at least {MIN_CORRELATION:g} expected): {why}; "
                                              "if the gait is really this unusual, turn the check off "
                                              "(--no-shape-check, shape_check: false)")
