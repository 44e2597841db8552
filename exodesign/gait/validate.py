"""Checks on gait data; each failure raises :class:`GaitDataError` naming the file and column.

Bounds are *generous envelopes* of the sagittal joint angles, wide enough for walking, running,
stairs and deep squats of healthy people, narrow enough to catch a unit or sign mix-up:

================== ============ ============================================================
angle              bounds [deg] basis
================== ============ ============================================================
hip_flexion        -60 .. 140   passive hip flexion ≈ 120–140°, extension ≈ 20–30°; margin
knee_flexion       -30 .. 170   full passive flexion ≈ 150–160°, hyperextension ≤ 10–15°
ankle_dorsiflexion -70 .. 60    plantar flexion ≈ 50–60°, dorsiflexion ≈ 20–40°; margin
================== ============ ============================================================

The numbers are the usual clinical range-of-motion figures (e.g. AAOS / Norkin & White
goniometry tables) widened by a margin; they are sanity bounds, not norms.
"""
from __future__ import annotations

import math
from collections import Counter

import numpy as np

from ..errors import GaitDataError
from .series import ANGLE_NAMES

ANGLE_BOUNDS_DEG = {
    "hip_flexion": (-60.0, 140.0),
    "knee_flexion": (-30.0, 170.0),
    "ankle_dorsiflexion": (-70.0, 60.0),
}
MIN_SAMPLES_PER_CYCLE = 20
# a column declared in degrees whose largest |value| over the record stays below this looks
# like radians (a gait cycle moves the knee by 40°+, the hip by 30°+, the ankle by 20°+)
RADIANS_AS_DEGREES_MAX = 3.0
# a column declared in radians with |value| above this cannot be a joint angle
DEGREES_AS_RADIANS_MAX = 2.0 * math.pi


def check_not_empty(source, n_rows: int, what: str = "data rows") -> None:
    """Raise if there is no data row."""
    if n_rows == 0:
        raise GaitDataError(source, None, f"empty file: no {what}")


def check_labels(source, labels) -> None:
    """Raise on an empty or a duplicated column name."""
    for i, label in enumerate(labels):
        if not str(label).strip():
            raise GaitDataError(source, f"column {i + 1}", "empty column name")
    dup = [name for name, n in Counter(labels).items() if n > 1]
    if dup:
        raise GaitDataError(source, dup[0], f"duplicated column ({Counter(labels)[dup[0]]} times)")


def require_columns(source, labels, required, why: str = "") -> None:
    """Raise naming the first column of ``required`` missing from ``labels``."""
    have = set(labels)
    for name in required:
        if name not in have:
            tail = f" ({why})" if why else ""
            raise GaitDataError(source, name, f"missing column{tail}")


def check_finite(source, values, labels, first_row: int = 1, row_name: str = "row") -> None:
    """Raise on NaN/inf. values : ndarray [N, C], labels : C names."""
    values = np.asarray(values, dtype=np.float64)
    bad = ~np.isfinite(values)
    if bad.any():
        r, c = np.argwhere(bad)[0]
        kind = "NaN" if np.isnan(values[r, c]) else "inf"
        raise GaitDataError(source, labels[c], f"{kind} at {row_name} {r + first_row} "
                                                f"({int(bad[:, c].sum())} non-finite values)")


def check_time(source, time, column: str = "time", first_row: int = 1) -> None:
    """Raise unless time [N] is finite and strictly increasing."""
    time = np.asarray(time, dtype=np.float64)
    if not np.all(np.isfinite(time)):
        i = int(np.argmax(~np.isfinite(time)))
        raise GaitDataError(source, column, f"non-finite time at row {i + first_row}")
    d = np.diff(time)
    if np.any(d <= 0):
        i = int(np.argmax(d <= 0)) + 1
        raise GaitDataError(source, column, f"time not increasing at row {i + first_row} "
                                            f"({time[i - 1]:g} then {time[i]:g})")


def check_n_samples(source, n: int, column=None, minimum: int = MIN_SAMPLES_PER_CYCLE,
                    what: str = "samples per cycle") -> None:
    """Raise if a cycle has fewer than ``minimum`` samples."""
    if n < minimum:
        raise GaitDataError(source, column, f"too few {what}: {n} < {minimum}")


def check_declared_units(source, values, labels, in_degrees: bool) -> None:
    """Catch radians declared as degrees and degrees declared as radians.

    values : ndarray [N, C] in the declared unit (before conversion); labels : C names.
    Degrees declared but max |value| < 3 over the record → radians?; radians declared but
    max |value| > 2π → degrees?
    """
    values = np.asarray(values, dtype=np.float64)
    # a record too short to be a cycle says so first (its few values say nothing about the unit)
    if values.shape[0]:
        check_n_samples(source, values.shape[0], None, MIN_SAMPLES_PER_CYCLE, "samples")
    peak = np.nanmax(np.abs(values), axis=0) if values.size else np.zeros(len(labels))
    for label, p in zip(labels, np.atleast_1d(peak)):
        if in_degrees and p < RADIANS_AS_DEGREES_MAX:
            raise GaitDataError(source, label, f"declared in degrees but max |value| = {p:.3g} "
                                               f"< {RADIANS_AS_DEGREES_MAX:g} over the record: "
                                               "radians? (check inDegrees / the column unit)")
        if not in_degrees and p > DEGREES_AS_RADIANS_MAX:
            raise GaitDataError(source, label, f"declared in radians but max |value| = {p:.4g} "
                                               "> 2π: degrees? (check inDegrees / the column unit)")


def check_angle_ranges(source, angles, labels=ANGLE_NAMES, bounds=None) -> None:
    """Raise if an angle leaves its generous envelope (module docstring).

    angles : ndarray [..., 3] rad (hip flexion, knee flexion, ankle dorsiflexion);
    labels : the 3 source columns to name in the message.
    """
    bounds = ANGLE_BOUNDS_DEG if bounds is None else bounds
    deg = np.degrees(np.asarray(angles, dtype=np.float64))
    for j, name in enumerate(ANGLE_NAMES):
        lo, hi = bounds[name]
        a = deg[..., j]
        out = (a < lo) | (a > hi)
        if out.any():
            idx = tuple(int(i) for i in np.argwhere(out)[0])
            v = a[idx]
            hint = ""
            if name == "knee_flexion" and v < lo:
                hint = "; knee sign inverted? (knee_sign / model)"
            where = f"sample {idx[-1] + 1}" if len(idx) == 1 else \
                f"cycle {idx[0] + 1}, sample {idx[-1] + 1}"
            raise GaitDataError(source, labels[j],
                                f"{name} {v:.1f} deg at {where} outside the envelope "
                                f"[{lo:g}, {hi:g}] deg{hint}")


def check_knee_sign(source, knee_rad, label: str, knee_sign: str | None) -> None:
    """Raise if knee flexion (already in the project's sign) looks inverted over a record.

    A gait record flexes the knee by tens of degrees; if the converted angle never exceeds +5°
    but goes below −20°, the source was negative in flexion and the sign was not flipped.
    """
    k = np.degrees(np.asarray(knee_rad, dtype=np.float64))
    if k.size and np.nanmax(k) < 5.0 and np.nanmin(k) < -20.0:
        raise GaitDataError(source, label,
                            f"knee flexion spans {np.nanmin(k):.0f}..{np.nanmax(k):.0f} deg with "
                            f"knee sign {knee_sign!r}: looks negative in flexion; use --knee-sign "
                            "flexion_negative (knee_sign=; or --model gait2392)")


def max_step(angles) -> np.ndarray:
    """Largest sample-to-sample change. angles : [..., T, C] → [..., C] (same unit)."""
    return np.max(np.abs(np.diff(np.asarray(angles, dtype=np.float64), axis=-2)), axis=-2)


def validate_angles(source, angles, labels=ANGLE_NAMES, time=None, time_column: str = "time",
                    min_samples: int = MIN_SAMPLES_PER_CYCLE, knee_sign: str | None = None) -> None:
    """All checks on one record: finite, enough samples, time increasing, envelopes, knee sign.

    angles : ndarray [N, 3] rad; time : ndarray [N] s or None.
    """
    angles = np.asarray(angles, dtype=np.float64)
    check_not_empty(source, angles.shape[0])
    check_finite(source, angles, list(labels))
    if time is not None:
        check_time(source, time, time_column)
    check_n_samples(source, angles.shape[0], None, min_samples, "samples")
    check_knee_sign(source, angles[:, 1], labels[1], knee_sign)
    check_angle_ranges(source, angles, labels)
