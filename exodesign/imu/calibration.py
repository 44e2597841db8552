"""Sensor-to-segment alignment: static calibration pose + functional flexion axis.

Segment frames follow the ISB (Wu et al. 2002, 2005): X anterior, Y superior (along the segment,
toward the proximal joint; for the foot: perpendicular to the sole), Z to the subject's right.
Both sides use Z to the right, so flexion has the same sign on both sides. Each segment frame
is fixed in its sensor by a constant rotation R_SB (columns = segment axes in sensor axes):

1. **Static pose** (standing upright, feet flat, as still as possible; ``static_s`` or the first
   still period of at least 0.5 s): Y = the upward vertical seen by the sensor: the mean
   accelerometer direction (raw signals) or ``R_GSᵀ · up`` (given orientations). This defines the
   model's zero pose: hip, knee and ankle angles are 0 when standing (``design/model.md``).
2. **Functional axis** (the walking itself): Z = the principal axis of the segment's angular
   velocity (largest eigenvector of Σ ω ωᵀ over the moving samples), made orthogonal to Y.
   Walking rotates thigh, shank and foot mainly about their flexion axes. Its sign: a ``right:``
   or ``forward:`` hint of the mapping if given, else the *swing rule*: the fastest rotation of
   thigh, shank and foot in walking is the forward swing (distal end / toes moving forward and
   up), which is positive about Z to the right. The ratio of the two peaks is kept as the
   confidence; below 1.2 a warning asks for a hint.
3. **Pelvis**: Y from the static pose; its heading from a ``forward:``/``right:`` hint, else,
   when the orientations share a global heading (given orientations, or fusion with a
   magnetometer), from the mean heading of the two thighs in the static pose.
4. X = Y × Z. Then each segment is turned about the global vertical so that all segments face
   the same heading in the static pose (the standing pose has no axial rotation between
   segments by definition). This removes heading offsets between sensors (no magnetometer, or
   a disturbed one); sagittal angles do not depend on the heading otherwise.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.ndimage import uniform_filter1d
from scipy.spatial.transform import Rotation

from ..errors import InputError
from .records import G, warn

STATIC_MIN_S = 0.5           # shortest static pose accepted
STATIC_TRIM_S = 0.3          # dropped from the end of a found static pose (motion starts slowly)
STILL_OMEGA_RAD_S = 0.15     # still: smoothed |ω| below this (≈ 9 °/s) …
STILL_ACC_DEV = 1.0          # … and | |a| − g | below this [m/s²] (when acc is known)
MOVING_OMEGA_RAD_S = 0.5     # functional axis from samples moving faster than this
SWING_CONFIDENCE_MIN = 1.2
PAIR_RATIO_MAX = 0.85
REFINE_MAX_DEG = 15.0      # a refined joint axis further than this from the first guess is not used


@dataclass(frozen=True)
class SegmentAlignment:
    """How one sensor's segment frame was found.

    r_sb : ndarray [3, 3]   segment axes (columns X, Y, Z) in sensor axes
    heading_offset_rad : float   turn about the global vertical applied in the static pose
    z_source : str          "functional", "hint", "thighs"
    z_confidence : float    swing-rule peak ratio (nan if a hint or the thighs decided)
    tilt_to_axis_deg : float angle between the functional axis and the plane ⟂ Y before it
                            was made orthogonal (large → poor static pose or odd placement)
    """

    sensor: str
    segment: str
    side: str | None
    r_sb: np.ndarray
    heading_offset_rad: float
    z_source: str
    z_confidence: float
    tilt_to_axis_deg: float
    refinement: dict | None = None

    def to_dict(self) -> dict:
        return {"sensor": self.sensor, "segment": self.segment, "side": self.side,
                "r_sb": np.round(self.r_sb, 6).tolist(),
                "heading_offset_deg": round(float(np.degrees(self.heading_offset_rad)), 3),
                "z_source": self.z_source,
                "z_confidence": None if not np.isfinite(self.z_confidence) else round(float(self.z_confidence), 3),
                "functional_axis_off_horizontal_deg": round(float(self.tilt_to_axis_deg), 3),
                "axis_refinement": self.refinement}


def find_static_window(omegas: dict, accs: dict, rate_hz: float, source: str,
                       min_s: float = STATIC_MIN_S) -> tuple[int, int]:
    """First period of at least ``min_s`` in which every sensor is still (module constants).

    omegas : name → [N, 3] rad/s; accs : name → [N, 3] m/s² or None. Returns (i0, i1), i1
    exclusive, shortened by STATIC_TRIM_S at the end (the start of motion).
    """
    n = next(iter(omegas.values())).shape[0]
    w = max(1, int(round(0.2 * rate_hz)))
    still = np.ones(n, dtype=bool)
    for name, om in omegas.items():
        still &= uniform_filter1d(np.linalg.norm(om, axis=1), w, mode="nearest") < STILL_OMEGA_RAD_S
        a = accs.get(name)
        if a is not None:
            dev = np.abs(uniform_filter1d(np.linalg.norm(a, axis=1), w, mode="nearest") - G)
            still &= dev < STILL_ACC_DEV
    need = int(round(min_s * rate_hz))
    edges = np.diff(np.concatenate([[0], still.astype(np.int8), [0]]))
    starts, ends = np.flatnonzero(edges == 1), np.flatnonzero(edges == -1)
    trim = int(round(STATIC_TRIM_S * rate_hz))
    for s, e in zip(starts, ends):
        if e - s >= need + trim:
            return int(s), int(e - trim)
    raise InputError(source, "static_s", f"no static calibration pose found (every sensor still "
                                         f"for {min_s:g} s): record the subject standing still before "
                                         "walking, or give static_s: [start, end] in the mapping")


def check_static_window(omegas: dict, window, rate_hz, source) -> None:
    """Warn if a given static window is not still."""
    i0, i1 = window
    for name, om in omegas.items():
        m = float(np.mean(np.linalg.norm(om[i0:i1], axis=1)))
        if m > STILL_OMEGA_RAD_S:
            warn(f"{source}: static_s: sensor {name} moves during the static pose (mean |ω| "
                 f"{np.degrees(m):.0f} °/s): the alignment will be poor")


def _unit(v):
    v = np.asarray(v, dtype=np.float64)
    return v / np.linalg.norm(v)


def functional_axis(omega, y=None, moving=None) -> tuple[np.ndarray, float]:
    """Principal axis of ω [N, 3], made orthogonal to y if given; returns (axis, tilt of the raw
    axis from the plane ⟂ y [deg], 0 without y)."""
    om = np.asarray(omega)
    if moving is None:
        moving = np.linalg.norm(om, axis=1) > MOVING_OMEGA_RAD_S
    om = om[moving]
    if om.shape[0] < 10:
        raise ValueError("too few moving samples")
    c = om.T @ om
    vals, vecs = np.linalg.eigh(c)
    z = vecs[:, -1]
    if y is None:
        return z, 0.0
    tilt = float(np.degrees(np.arcsin(min(1.0, abs(np.dot(z, y))))))
    z = z - np.dot(z, y) * y
    return _unit(z), tilt


def swing_sign(omega_z) -> tuple[float, float]:
    """+1 if the larger angular-velocity peak about z is positive; and the ratio of the peaks."""
    hi = float(np.percentile(omega_z, 99.5))
    lo = float(-np.percentile(omega_z, 0.5))
    if hi <= 0 and lo <= 0:
        return 1.0, 1.0
    if hi >= lo:
        return 1.0, hi / max(lo, 1e-9)
    return -1.0, lo / max(hi, 1e-9)


def foot_flat_sign(omega_z, omega_norm, rate_hz) -> tuple[float, float]:
    """+1 if the foot rotates toes-down (ω_z < 0) next to its still (foot-flat) periods.

    The heel rises at the end of foot flat and the forefoot lands at its start: both turn the
    toes down. Returns (sign, confidence = |mean| / spread of ω_z in those 0.15 s windows).
    """
    w = max(1, int(round(0.1 * rate_hz)))
    still = uniform_filter1d(np.asarray(omega_norm), w, mode="nearest") < STILL_OMEGA_RAD_S
    edges = np.diff(np.concatenate([[0], still.astype(np.int8), [0]]))
    starts, ends = np.flatnonzero(edges == 1), np.flatnonzero(edges == -1)
    k = max(1, int(round(0.15 * rate_hz)))
    vals = []
    n = len(omega_z)
    for s, e in zip(starts, ends):
        if e - s < w:
            continue
        if s - k >= 0:
            vals.append(np.mean(omega_z[s - k:s]))
        if e + k <= n:
            vals.append(np.mean(omega_z[e:e + k]))
    if not vals:
        return 1.0, 0.0
    frac_neg = float(np.mean(np.asarray(vals) < 0))
    sign = 1.0 if frac_neg >= 0.5 else -1.0
    agree = max(frac_neg, 1 - frac_neg)
    return sign, agree / max(1e-9, 1 - agree) if agree < 1 else float("inf")


def _sph(a):
    return np.array([np.cos(a[0]) * np.cos(a[1]), np.cos(a[0]) * np.sin(a[1]), np.sin(a[0])])


def _to_sph(v):
    v = _unit(v)
    return np.array([np.arcsin(np.clip(v[2], -1, 1)), np.arctan2(v[1], v[0])])


def hinge_axes(omega1, omega2, j1, j2, mask=None) -> tuple[np.ndarray, np.ndarray, float]:
    """Joint axis in the axes of two adjacent sensors (Seel, Raisch & Schauer 2014).

    For a hinge, the parts of the two angular velocities perpendicular to the axis have equal
    norms at every instant: ‖ω1 × j1‖ = ‖ω2 × j2‖. The axes are found by least squares from
    the initial guesses j1, j2 (unit). No heading, no orientation needed. Returns (j1, j2, rms
    residual [rad/s]); the signs are arbitrary.
    """
    from scipy.optimize import least_squares

    w1 = np.asarray(omega1)
    w2 = np.asarray(omega2)
    if mask is not None:
        w1, w2 = w1[mask], w2[mask]
    if len(w1) > 4000:                     # plenty: thin evenly
        step = int(np.ceil(len(w1) / 4000))
        w1, w2 = w1[::step], w2[::step]

    def res(p):
        a, b = _sph(p[:2]), _sph(p[2:])
        return np.linalg.norm(np.cross(w1, a), axis=1) - np.linalg.norm(np.cross(w2, b), axis=1)

    p0 = np.concatenate([_to_sph(j1), _to_sph(j2)])
    sol = least_squares(res, p0, method="lm", xtol=1e-12, ftol=1e-12)
    a, b = _sph(sol.x[:2]), _sph(sol.x[2:])
    return a, b, float(np.sqrt(np.mean(sol.fun ** 2)))


def segment_angle(omega_z, rate_hz, window_s: float = 2.0) -> np.ndarray:
    """Integral of ω_z [rad], high-passed (minus its 2 s moving average): the segment's pitch."""
    phi = np.cumsum(omega_z) / rate_hz
    w = max(1, int(round(window_s * rate_hz)))
    return phi - uniform_filter1d(phi, w, mode="nearest")


def pair_sign(phi_ref, phi) -> tuple[float, float]:
    """Sign s for which s·phi − phi_ref varies least (adjacent segments pitch together).

    Returns (s, ratio) with ratio = std of the chosen difference / std of the other (< 1;
    near 1 is unsure). On 84 WBDS cycles the ratio is ≤ 0.75 for thigh vs shank (knee) and
    ≤ 0.19 for foot vs shank (ankle).
    """
    d_plus = np.std(phi - phi_ref)
    d_minus = np.std(-phi - phi_ref)
    if d_plus <= d_minus:
        return 1.0, float(d_plus / max(d_minus, 1e-12))
    return -1.0, float(d_minus / max(d_plus, 1e-12))


def frame_from_axes(y, z) -> np.ndarray:
    """R_SB with columns X = Y × Z, Y, Z (Y, Z unit and orthogonal)."""
    y = _unit(y)
    z = _unit(z - np.dot(z, y) * y)
    x = np.cross(y, z)
    return np.column_stack([x, y, z])


def hint_z(y, forward=None, right=None) -> np.ndarray:
    """Z (right) from a forward/right hint, made orthogonal to y."""
    if right is not None:
        z = np.asarray(right, dtype=np.float64)
    else:
        z = np.cross(np.asarray(forward, dtype=np.float64), y)   # X × Y = Z
    z = z - np.dot(z, y) * y
    if np.linalg.norm(z) < 0.3:
        raise ValueError("hint axis is almost vertical in the static pose")
    return _unit(z)


def heading_of(vec_global, up) -> float:
    """Heading [rad] of a (near-horizontal) global vector about ``up``."""
    up = _unit(up)
    ref = np.array([1.0, 0.0, 0.0]) if abs(up[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    e1 = _unit(ref - np.dot(ref, up) * up)
    e2 = np.cross(up, e1)
    v = np.asarray(vec_global) - np.dot(vec_global, up) * up
    return float(np.arctan2(np.dot(v, e2), np.dot(v, e1)))


def about_up(angle, up) -> Rotation:
    return Rotation.from_rotvec(_unit(up) * angle)
