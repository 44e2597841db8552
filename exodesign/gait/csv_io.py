"""Plain CSV files of joint angles.

Layout: a header row, then one row per sample. Columns:

- one time-like column: ``time`` or ``time_s`` [s]; or ``phase``, ``percent`` or
  ``phase_pct`` [% of the cycle, 0–100]; or ``phase_frac`` [fraction 0–1];
- ``hip_flexion``, ``knee_flexion``, ``ankle_dorsiflexion``, each with its unit in the name
  (``_deg`` or ``_rad``, e.g. ``knee_flexion_deg``) or bare with the ``units=`` argument;
  project signs (flexion, flexion, dorsiflexion positive);
- other columns are ignored.

Comma separated, or tab separated when the header row contains a tab.
"""
from __future__ import annotations

import csv
import io

import numpy as np
import pandas as pd

from ..errors import GaitDataError
from .series import ANGLE_NAMES, AngleSeries, readonly
from .validate import (check_declared_units, check_finite, check_labels, check_not_empty,
                       check_time, validate_angles)

TIME_COLUMNS = {"time": "s", "time_s": "s", "phase": "pct", "percent": "pct",
                "phase_pct": "pct", "phase_frac": "frac"}
UNITS = {"deg": True, "degrees": True, "rad": False, "radians": False}


def _angle_column(source, labels, angle, units):
    cands = [c for c in (angle, f"{angle}_deg", f"{angle}_rad") if c in labels]
    if not cands:
        raise GaitDataError(source, f"{angle}_deg", f"missing column ({angle}_deg, "
                                                    f"{angle}_rad or {angle} with units=)")
    if len(cands) > 1:
        raise GaitDataError(source, cands[1], f"duplicated column: {angle} given as "
                                              + " and ".join(cands))
    col = cands[0]
    if col == angle:
        if units is None:
            raise GaitDataError(source, col, "unit not stated: name the column "
                                             f"{angle}_deg or {angle}_rad (in Python: units='deg'|'rad')")
        return col, UNITS[units]
    deg = col.endswith("_deg")
    if units is not None and UNITS[units] != deg:
        raise GaitDataError(source, col, f"column says {'deg' if deg else 'rad'} but "
                                         f"units={units!r}")
    return col, deg


def read_angle_csv(path, *, units: str | None = None, side: str = "?",
                   validate: bool = True) -> AngleSeries:
    """Read a CSV of the three sagittal angles (module docstring for the layout).

    Returns
    -------
    AngleSeries
        ``angles`` [N, 3] rad; ``time_s`` [N] s or ``phase`` [N] (0..1).
    """
    src = str(path)
    if units is not None and units not in UNITS:
        raise GaitDataError(src, None, f"units must be 'deg' or 'rad', not {units!r}")
    from .opensim_io import read_record_text

    text = read_record_text(path)
    if not text.strip():
        raise GaitDataError(src, None, "empty file")
    first = text.splitlines()[0]
    sep = "\t" if "\t" in first else ","
    labels = [c.strip() for c in next(csv.reader(io.StringIO(first), delimiter=sep))]
    check_labels(src, labels)

    tcols = [c for c in labels if c in TIME_COLUMNS]
    if not tcols:
        raise GaitDataError(src, "time", "missing column (time [s], or phase/percent 0-100, "
                                         "or phase_frac 0-1)")
    if len(tcols) > 1:
        raise GaitDataError(src, tcols[1], f"more than one time column: {', '.join(tcols)}")
    tcol = tcols[0]
    acols = [_angle_column(src, labels, a, units) for a in ANGLE_NAMES]

    rows = []
    reader = csv.reader(io.StringIO(text), delimiter=sep)
    ln = 1
    try:
        for ln, row in enumerate(reader, start=1):
            if ln == 1 or not any(c.strip() for c in row):
                continue
            if len(row) != len(labels):
                field = labels[len(row)] if len(row) < len(labels) else None
                raise GaitDataError(src, field, f"line {ln}: {len(row)} cells, expected "
                                                f"{len(labels)} (one per column name)")
            rows.append(row)
    except csv.Error as e:          # a cell longer than the csv module's limit, a NUL byte, …
        raise GaitDataError(src, None, f"line {reader.line_num}: not a CSV row ({e})") from None
    check_not_empty(src, len(rows))
    df = pd.DataFrame(rows, columns=labels, dtype=str)
    used = [tcol] + [c for c, _ in acols]
    values = np.empty((len(df), len(used)), dtype=np.float64)
    for j, col in enumerate(used):
        cells = df[col].str.strip()
        num = pd.to_numeric(cells, errors="coerce")
        bad = num.isna() & ~cells.str.lower().isin(["nan", "inf", "-inf", "+inf"])
        if bad.any():
            i = int(np.argmax(bad.to_numpy()))
            cell = df[col].iloc[i]
            what = "empty cell" if not str(cell).strip() else f"non-numeric cell {cell!r}"
            raise GaitDataError(src, col, f"{what} at data row {i + 1}")
        values[:, j] = cells.map(float).to_numpy(dtype=np.float64)

    t = values[:, 0]
    raw = values[:, 1:]
    labels3 = tuple(c for c, _ in acols)
    check_finite(src, values, used, row_name="data row")
    for j, (col, deg) in enumerate(acols):
        check_declared_units(src, raw[:, [j]], [col], deg)
    angles = np.column_stack([np.radians(raw[:, j]) if deg else raw[:, j]
                              for j, (_, deg) in enumerate(acols)])
    kind = TIME_COLUMNS[tcol]
    time_s = phase = None
    if kind == "s":
        time_s = t
    else:
        check_time(src, t, tcol, first_row=1)
        if kind == "pct":
            if t[-1] <= 1.0:
                raise GaitDataError(src, tcol, f"{tcol} ends at {t[-1]:g}: a fraction 0-1? "
                                               "expected percent 0-100 (or name it phase_frac)")
            lo, hi = 0.0, 100.0
        else:
            lo, hi = 0.0, 1.0
        tol = 1e-6 * hi
        if abs(t[0] - lo) > tol or abs(t[-1] - hi) > tol:
            raise GaitDataError(src, tcol, f"{tcol} must run from {lo:g} to {hi:g} (one whole "
                                           f"cycle, last sample = next heel strike), not "
                                           f"{t[0]:g}..{t[-1]:g}")
        phase = t / 100.0 if kind == "pct" else t
    if validate:
        validate_angles(src, angles, labels3, time=time_s if time_s is not None else None,
                        time_column=tcol, knee_sign="flexion_positive")
    all_deg = all(deg for _, deg in acols)
    return AngleSeries(source=src, angles=readonly(angles, np.float64),
                       time_s=None if time_s is None else readonly(time_s, np.float64),
                       phase=None if phase is None else readonly(phase, np.float64),
                       side=side, columns=labels3, in_degrees=all_deg,
                       knee_sign="flexion_positive", knee_sign_source="column name knee_flexion")


def write_angle_csv(path, series_or_angles, *, time_s=None, phase=None, degrees: bool = True):
    """Write angles [N, 3] rad as a CSV this module reads back (``_deg``/``_rad`` columns)."""
    if isinstance(series_or_angles, AngleSeries):
        angles = series_or_angles.angles
        time_s = series_or_angles.time_s if time_s is None else time_s
        phase = series_or_angles.phase if phase is None else phase
    else:
        angles = np.asarray(series_or_angles, dtype=np.float64)
    if (time_s is None) == (phase is None):
        raise ValueError("give exactly one of time_s [s] and phase (0..1)")
    suffix = "_deg" if degrees else "_rad"
    values = np.degrees(angles) if degrees else angles
    df = pd.DataFrame({("time" if time_s is not None else "percent"):
                       (np.asarray(time_s) if time_s is not None else 100.0 * np.asarray(phase))})
    for j, name in enumerate(ANGLE_NAMES):
        df[name + suffix] = values[:, j]
    df.to_csv(path, index=False, float_format="%.17g")
    return path
