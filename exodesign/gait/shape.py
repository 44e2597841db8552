"""Does a user's gait cycle look like the joint it claims to be? Signs and column order checked.

The knee's sign convention is checked on its range (:func:`exodesign.gait.validate.check_knee_sign`);
hip and ankle curves cross zero, so a flipped sign (extension or plantar flexion positive) or two
joint columns swapped pass every range check and give muscle lengths that are silently wrong. Each
joint's mean cycle is compared with the mean cycle of the shipped default population for that gait
(Pearson correlation over the cycle, heel strike to heel strike): over the 98 adults of the
default population the smallest own-joint correlation is 0.75 (ankle; hip ≥ 0.91, knee ≥ 0.90),
with the 16 Lencioni children added 0.65 (ankle).
A joint correlating below :data:`MIN_CORRELATION` is refused, with the likely cause: its negative
matches (sign inverted), or another joint's curve matches better (columns swapped). Genuinely
unusual gait (pathology, an orthosis) passes with ``shape_check=False``.
"""
from __future__ import annotations

import numpy as np

from ..errors import GaitDataError

#: Smallest correlation of a joint's mean cycle with the shipped population's mean cycle [-].
MIN_CORRELATION = 0.3
JOINT_NAMES = ("hip_flexion", "knee_flexion", "ankle_dorsiflexion")
SIGN_HINT = {"hip_flexion": "extension positive?", "knee_flexion": "extension positive? (knee_sign / model)",
             "ankle_dorsiflexion": "plantar flexion positive?"}


def _corr(a, b) -> float:
    a = a - a.mean()
    b = b - b.mean()
    den = np.sqrt((a * a).sum() * (b * b).sum())
    return float((a * b).sum() / den) if den > 0 else 0.0


def cross_correlations(cycles, reference) -> np.ndarray:
    """C [3, 3]: Pearson correlation of the mean of ``cycles`` [..., T, 3] in column j with
    ``reference`` [T, 3] in column k."""
    mean = np.asarray(cycles, dtype=np.float64).reshape(-1, *np.shape(cycles)[-2:]).mean(axis=0)
    return np.array([[_corr(mean[:, j], reference[:, k]) for k in range(3)] for j in range(3)])


def likely_cause(C, j: int, names, kinds, sign_hint: str, unlike: str) -> str:
    """Why column j (``names``) does not correlate with its own ``kinds[j]`` in C [3, 3]: swapped
    with another column, an inverted sign (``sign_hint``), or ``unlike``."""
    own = C[j, j]
    k = max((k for k in range(3) if k != j), key=lambda k: C[j, k])
    if C[j, k] >= 0.5 and C[k, j] >= 0.5:
        return (f"it looks like {kinds[k]} (correlation {C[j, k]:.2f}) and column {names[k]} like {kinds[j]} "
                f"({C[k, j]:.2f}): columns swapped?")
    if -own >= 0.5:
        return f"its sign looks inverted ({sign_hint})"
    if C[j, k] >= own + 0.4:
        return f"it looks like {kinds[k]} (correlation {C[j, k]:.2f}): columns swapped?"
    return unlike


def shape_correlations(angles, reference) -> np.ndarray:
    """C [3, 3]: correlation of the mean cycle's joint j (angles [C, T, 3] rad) with joint k of
    ``reference`` [T, 3] rad (the shipped population's mean cycle: ``population.reference_cycle``)."""
    return cross_correlations(angles, reference)


def check_joint_shapes(source: str, angles, gait: str, reference, columns=None) -> None:
    """Raise :class:`GaitDataError` naming the column when a joint of ``angles`` [C, T, 3] rad does
    not look like itself in ``reference`` [T, 3] rad, the shipped mean ``gait`` cycle."""
    C = shape_correlations(angles, reference)
    names = list(columns) if columns is not None else list(JOINT_NAMES)
    for j, joint in enumerate(JOINT_NAMES):
        own = C[j, j]
        if own >= MIN_CORRELATION:
            continue
        why = likely_cause(C, j, names, JOINT_NAMES, SIGN_HINT[joint], "it does not look like a joint angle of this gait")
        raise GaitDataError(source, names[j], f"the mean {gait} cycle correlates {own:.2f} with the shipped "
                                              f"population's {joint} (at least {MIN_CORRELATION:g} expected; "
                                              f"shipped wearers ≥ 0.65): {why}; if the gait is really this "
                                              "unusual, turn the check off (--no-shape-check, shape_check: false)")
