"""Muscle path lengths, lengths, length changes, velocities and moment arms (vectorised, pure).

Each muscle spans one joint. With P the last path point on the proximal segment and Q the first
on the distal segment (both relative to the joint centre, in their own segment frames), the piece
that crosses the joint has length |P − R(ψ)Q|, ψ the rotation of the distal frame relative to the
proximal one; the rest of the path is fixed on the segments. Written in the model's joint angle θ
(hip flexion, knee flexion, ankle dorsiflexion; ψ = θ + αp at the hip, −θ at the knee, θ at the
ankle)::

    L(θ) = const + sqrt(a + b·cos θ + c·sin θ)
    dL/dθ = (c·cos θ − b·sin θ) / (2·sqrt(a + b·cos θ + c·sin θ))

with a, b, c, const fixed per design, subject (body height) and muscle. Velocities are
dL/dt = dL/dθ · dθ/dt, moment arms r = −dL/dθ (OpenSim's sign). The joint angles enter only
through cos θ, sin θ and dθ/dt, which depend on the gait data alone and are computed once
(:func:`prepare_gait`).

Designs enter as arrays (:class:`DesignBatch`). The tendon a wearer gets is resolved in one place:
a ``"fixed"`` design's own tendon, else the standing rule l* = L(0) − l0·(1 + ε0)
(:func:`standing_tendons`), for batches (:func:`tendon_lengths`, :func:`peaks`) and for one
design at given heights (:func:`design_tendon_lengths`, :func:`standing_path_lengths`,
:func:`with_tendons_from_standing`). The torque kernel's force is
:func:`exodesign.actuators.tondu_lopez_force`.

Shapes: B designs, S subjects, T samples per cycle, 6 muscles, 3 joints.
"""
from __future__ import annotations

import hashlib
from contextlib import contextmanager
from contextvars import ContextVar
from dataclasses import dataclass, replace
from types import ModuleType

import numpy as np

from .actuators import KERNEL_FASTMATH, force_coefficients, tondu_lopez_force
from .anthropometry import HEIGHT_RATIOS
from .errors import InputError
from .geometry import MUSCLE_JOINT, Design, Muscle, muscle_segments
from .numba_cache import kernel_array, njit

numba: ModuleType | None
try:  # numba is a hard dependency; the fallback keeps the pure-numpy path usable while debugging
    import numba
except ImportError:  # pragma: no cover
    numba = None


#: Sign that turns each muscle's moment arm r = −dL/dθ into its action's sense [6]:
#: extensors of hip and knee and the plantar flexor act against the positive joint angle.
ACTION_SIGN = np.array([-1.0, 1.0, 1.0, -1.0, -1.0, 1.0])


# ---- designs as arrays --------------------------------------------------------------
@dataclass(frozen=True)
class DesignBatch:
    """B designs as arrays, the form the vectorised evaluator takes.

    Path points are split into the chain on the proximal segment (origin, proximal via points)
    and the chain on the distal segment (distal via points, insertion), each in its segment's
    frame **relative to the spanned joint's centre**; chains are padded by repeating their end
    point next to the joint (a zero-length piece). A point at body height H is
    ``scaled·(H/reference_height) + fixed``.

    Attributes
    ----------
    prox_scaled, prox_fixed : ndarray [B, 6, Np, 2] m
        Proximal chain, ordered away from the joint → toward it (last point is next to the joint).
    dist_scaled, dist_fixed : ndarray [B, 6, Nd, 2] m
        Distal chain, ordered from the joint outward (first point is next to the joint).
    pelvic_tilt : ndarray [B] rad
    reference_height : ndarray [B] m
    rest_length : ndarray [B, 6] m
    tendon_length : ndarray [B, 6] m, NaN where the tendon comes from the standing pose
    standing_length_change : ndarray [B, 6] or None
        ε0 of standing-set tendons (None: 0).
    """

    prox_scaled: np.ndarray
    prox_fixed: np.ndarray
    dist_scaled: np.ndarray
    dist_fixed: np.ndarray
    pelvic_tilt: np.ndarray
    reference_height: np.ndarray
    rest_length: np.ndarray
    tendon_length: np.ndarray
    standing_length_change: np.ndarray | None = None

    @property
    def n_designs(self) -> int:
        return self.pelvic_tilt.shape[0]

    @classmethod
    def from_designs(cls, designs) -> "DesignBatch":
        """Stack Design objects (tendon lengths resolved per ``Design.tendon``: NaN for standing-set
        tendons, :func:`design_tendon_lengths` at the reference height for fixed ones)."""
        designs = [designs] if isinstance(designs, Design) else list(designs)
        chains = [[_chains(m, i, d.reference_height) for i, m in enumerate(d.muscles)] for d in designs]
        n_p = max(len(p) for row in chains for p, _ in row)
        n_d = max(len(q) for row in chains for _, q in row)
        B = len(designs)
        ps, pf = np.zeros((B, 6, n_p, 2)), np.zeros((B, 6, n_p, 2))
        ds, df = np.zeros((B, 6, n_d, 2)), np.zeros((B, 6, n_d, 2))
        for b, row in enumerate(chains):
            for i, (prox, dist) in enumerate(row):
                prox = [prox[0]] * (n_p - len(prox)) + prox      # pad away from the joint
                dist = dist + [dist[-1]] * (n_d - len(dist))
                for k, (s, f) in enumerate(prox):
                    ps[b, i, k], pf[b, i, k] = s, f
                for k, (s, f) in enumerate(dist):
                    ds[b, i, k], df[b, i, k] = s, f
        tendon = np.full((B, 6), np.nan)
        batch = cls(ps, pf, ds, df,
                    pelvic_tilt=np.array([d.pelvic_tilt for d in designs], float),
                    reference_height=np.array([d.reference_height for d in designs], float),
                    rest_length=np.array([d.rest_lengths for d in designs], float),
                    tendon_length=tendon,
                    standing_length_change=np.array([d.standing_length_changes for d in designs], float))
        for b, d in enumerate(designs):
            if d.tendon == "fixed":
                tendon[b] = _fixed_tendons(d)
        return batch


def _chains(m: Muscle, i: int, reference_height: float):
    """(proximal chain, distal chain) of (scaled, fixed) local points relative to the joint."""
    prox_seg, dist_seg = muscle_segments(i)
    # the spanned joint lies one segment length below the proximal segment's own origin; segment
    # lengths scale with height, so the shift belongs to the scaled part [m at reference height]
    joint_offset = reference_height * {"pelvis": 0.0, "thigh": HEIGHT_RATIOS["thigh"],
                                       "shank": HEIGHT_RATIOS["shank"]}[prox_seg]
    prox, dist = [], []
    for p in m.points:
        s, f = p.local_parts()
        if p.segment == prox_seg:
            s = s.copy()
            s[1] += joint_offset  # shift origin from the segment's proximal joint to the spanned joint
            prox.append((s, f))
        else:
            dist.append((s, f))
    return prox, dist


def as_batch(designs) -> DesignBatch:
    """A DesignBatch from a Design, a list of Designs or a DesignBatch."""
    if isinstance(designs, DesignBatch):
        return designs
    return DesignBatch.from_designs(designs)


@dataclass(frozen=True)
class PathCoefficients:
    """Closed-form path coefficients, L(θ) = const + sqrt(a + b cos θ + c sin θ).

    Attributes
    ----------
    a, b, c : ndarray [B, S, 6] m²
    const : ndarray [B, S, 6] m
        Length of the path pieces fixed on one segment (via points).
    """

    a: np.ndarray
    b: np.ndarray
    c: np.ndarray
    const: np.ndarray

    def _trig(self, angles):
        q = np.asarray(angles, dtype=np.float64)[..., MUSCLE_JOINT]  # [..., 6]
        if q.ndim == 1:                     # one pose for everyone → [B, S, 6]
            return np.cos(q), np.sin(q), (slice(None), slice(None))
        if q.ndim != 3:
            raise ValueError("angles must be [3] or [S, T, 3] rad")
        return np.cos(q)[None], np.sin(q)[None], (slice(None), slice(None), None)  # [1, S, T, 6]

    def length(self, angles) -> np.ndarray:
        """Path length L [B, S, 6] for one pose [3] rad, or [B, S, T, 6] for angles [S, T, 3] rad."""
        cq, sq, ix = self._trig(angles)
        u = self.a[ix] + self.b[ix] * cq + self.c[ix] * sq
        return self.const[ix] + np.sqrt(np.maximum(u, 0.0))

    def d_length(self, angles) -> np.ndarray:
        """dL/dθ of each muscle w.r.t. its joint angle [B, S, (T,) 6] m/rad."""
        cq, sq, ix = self._trig(angles)
        u = self.a[ix] + self.b[ix] * cq + self.c[ix] * sq
        return (self.c[ix] * cq - self.b[ix] * sq) / (2.0 * np.sqrt(u))

    @property
    def standing_length(self) -> np.ndarray:
        """Path length in the standing pose (θ = 0) [B, S, 6] m."""
        return self.const + np.sqrt(np.maximum(self.a + self.b, 0.0))


def path_coefficients(designs, heights) -> PathCoefficients:
    """Closed-form coefficients for designs × body heights.

    Parameters
    ----------
    designs : Design, list of Design or DesignBatch (B designs)
    heights : array_like [S] m

    Returns
    -------
    PathCoefficients with arrays [B, S, 6]
    """
    batch = as_batch(designs)
    H = np.atleast_1d(np.asarray(heights, dtype=np.float64))
    h = (H[None, :] / batch.reference_height[:, None])[:, :, None, None, None]  # [B, S, 1, 1, 1]
    prox = h * batch.prox_scaled[:, None] + batch.prox_fixed[:, None]          # [B, S, 6, Np, 2]
    dist = h * batch.dist_scaled[:, None] + batch.dist_fixed[:, None]          # [B, S, 6, Nd, 2]
    const = np.zeros(prox.shape[:3])
    if prox.shape[3] > 1:
        const += np.linalg.norm(np.diff(prox, axis=3), axis=-1).sum(axis=3)
    if dist.shape[3] > 1:
        const += np.linalg.norm(np.diff(dist, axis=3), axis=-1).sum(axis=3)
    P, Q = prox[:, :, :, -1, :], dist[:, :, :, 0, :]
    px, pz, qx, qz = P[..., 0], P[..., 1], Q[..., 0], Q[..., 1]
    a = px * px + pz * pz + qx * qx + qz * qz
    b_psi = -2.0 * (px * qx + pz * qz)
    c_psi = -2.0 * (pz * qx - px * qz)
    b, c = b_psi.copy(), c_psi.copy()
    # hip: ψ = θ + αp
    ca, sa = np.cos(batch.pelvic_tilt)[:, None, None], np.sin(batch.pelvic_tilt)[:, None, None]
    hip = slice(0, 2)
    b[:, :, hip] = b_psi[:, :, hip] * ca + c_psi[:, :, hip] * sa
    c[:, :, hip] = c_psi[:, :, hip] * ca - b_psi[:, :, hip] * sa
    # knee: ψ = −θ
    c[:, :, 2:4] = -c_psi[:, :, 2:4]
    return PathCoefficients(a=a, b=b, c=c, const=const)


# ---- tendons: the standing rule and the one resolver ---------------------------------------------
def standing_tendons(batch: DesignBatch, standing_length) -> np.ndarray:
    """The standing rule l* = L(0) − l0·(1 + ε0) [B, S, 6] m for path lengths in the standing pose
    [B, S, 6] m (the only place it is written)."""
    eps0 = 0.0 if batch.standing_length_change is None else batch.standing_length_change[:, None, :]
    return standing_length - batch.rest_length[:, None, :] * (1.0 + eps0)


def _resolved_tendons(batch: DesignBatch, standing_length) -> np.ndarray:
    """l* [B, S, 6] m: the batch's fixed tendon where it has one, else the standing rule at the
    wearers' standing path lengths [B, S, 6] m."""
    standing = standing_tendons(batch, standing_length)
    fixed = np.broadcast_to(batch.tendon_length[:, None, :], standing.shape)
    return np.where(np.isnan(fixed), standing, fixed)


def tendon_lengths(batch: DesignBatch, coeffs: PathCoefficients) -> np.ndarray:
    """Tendon length l* [B, S, 6] m each wearer gets: the design's fixed value, or from standing."""
    return _resolved_tendons(batch, coeffs.standing_length)


def standing_path_lengths(design: Design, height=None) -> np.ndarray:
    """Path lengths in the standing pose L(0) [..., 6] m of ``design`` for body height(s) [...] m
    (default: the design's reference height)."""
    h = np.asarray(design.reference_height if height is None else height, dtype=np.float64)
    co = path_coefficients(DesignBatch.from_designs([replace(design, tendon="standing")]), h.reshape(-1))
    return co.standing_length[0].reshape(h.shape + (6,))


def _standing_design_tendons(design: Design, height) -> np.ndarray:
    """The standing rule for the wearers of ``height`` [...] m of one design: l* [..., 6] m."""
    h = np.asarray(height, dtype=np.float64)
    batch = DesignBatch.from_designs([replace(design, tendon="standing")])
    return standing_tendons(batch, path_coefficients(batch, h.reshape(-1)).standing_length)[0].reshape(h.shape + (6,))


def _fixed_tendons(design: Design) -> np.ndarray:
    """l* [6] m of a ``"fixed"`` design: each ``Muscle.tendon_length``, or where None the standing
    rule at the reference height."""
    ref = _standing_design_tendons(design, design.reference_height)
    return np.array([ref[i] if m.tendon_length is None else m.tendon_length for i, m in enumerate(design.muscles)])


def design_tendon_lengths(design: Design, height=None) -> np.ndarray:
    """Tendon lengths l* [..., 6] m a wearer of body height(s) [...] m gets under ``design``
    (default: the reference height): ``"standing"`` — the standing rule l* = L(0) − l0·(1 + ε0) at
    that height; ``"fixed"`` — the design's tendons whatever the height."""
    h = np.asarray(design.reference_height if height is None else height, dtype=np.float64)
    batch = DesignBatch.from_designs([design])
    return tendon_lengths(batch, path_coefficients(batch, h.reshape(-1)))[0].reshape(h.shape + (6,))


def with_tendons_from_standing(design: Design) -> Design:
    """Copy of ``design`` with every ``tendon_length`` set from the standing pose at the reference
    height (the tendons the ``"standing"`` rule gives a wearer of the reference height) [m]."""
    lt = _standing_design_tendons(design, design.reference_height)
    return replace(design, muscles=tuple(replace(m, tendon_length=float(t)) for m, t in zip(design.muscles, lt)))


@dataclass(frozen=True)
class Kinematics:
    """Per-sample muscle kinematics over gait cycles.

    Attributes
    ----------
    path_length : ndarray [B, S, T, 6] m
        Origin-to-insertion path length L (muscle + tendon).
    muscle_length : ndarray [B, S, T, 6] m
        l = L − l*.
    velocity : ndarray [B, S, T, 6] m/s
        dl/dt (> 0 lengthening).
    moment_arm : ndarray [B, S, T, 6] m
        r = −dL/dθ w.r.t. the spanned joint's angle (hip flexion, knee flexion, ankle
        dorsiflexion): positive where shortening the muscle increases that angle.
    tendon_length : ndarray [B, S, 6] m
    rest_length : ndarray [B, 6] m
    path_length_standing : ndarray [B, S, 6] m
        L in the standing pose (θ = 0).
    """

    path_length: np.ndarray
    muscle_length: np.ndarray
    velocity: np.ndarray
    moment_arm: np.ndarray
    tendon_length: np.ndarray
    rest_length: np.ndarray
    path_length_standing: np.ndarray

    @property
    def length_change(self) -> np.ndarray:
        """ε = (l − l0)/l0 [B, S, T, 6] (fraction; > 0 elongation)."""
        l0 = self.rest_length[:, None, None, :]
        return (self.muscle_length - l0) / l0

    @property
    def contraction(self) -> np.ndarray:
        """κ = −ε [B, S, T, 6] (fraction; > 0 shortening)."""
        return -self.length_change

    def peaks(self) -> "Peaks":
        """Peaks over the cycle, from the stored samples."""
        return Peaks(
            path_length_max=self.path_length.max(axis=2),
            path_length_min=self.path_length.min(axis=2),
            velocity_max_abs=np.abs(self.velocity).max(axis=2),
            tendon_length=self.tendon_length,
            rest_length=self.rest_length,
            path_length_standing=self.path_length_standing,
            moment_arm_min=(ACTION_SIGN * self.moment_arm).min(axis=2),
        )


@dataclass(frozen=True)
class Peaks:
    """Extremes of each muscle over a gait cycle.

    Attributes
    ----------
    path_length_max, path_length_min : ndarray [B, S, 6] m
    velocity_max_abs : ndarray [B, S, 6] m/s
    tendon_length : ndarray [B, S, 6] m
    rest_length : ndarray [B, 6] m
    path_length_standing : ndarray [B, S, 6] m
    moment_arm_min : ndarray [B, S, 6] m
        Smallest moment arm in the muscle's action sense (``ACTION_SIGN``·r) over the cycle;
        negative where the muscle works against its action somewhere.
    """

    path_length_max: np.ndarray
    path_length_min: np.ndarray
    velocity_max_abs: np.ndarray
    tendon_length: np.ndarray
    rest_length: np.ndarray
    path_length_standing: np.ndarray
    moment_arm_min: np.ndarray

    @property
    def max_contraction(self) -> np.ndarray:
        """Largest contraction κ over the cycle [B, S, 6] (fraction of rest length)."""
        l0 = self.rest_length[:, None, :]
        return (l0 - (self.path_length_min - self.tendon_length)) / l0

    @property
    def max_stretch(self) -> np.ndarray:
        """Largest elongation ε over the cycle [B, S, 6] (fraction of rest length)."""
        l0 = self.rest_length[:, None, :]
        return ((self.path_length_max - self.tendon_length) - l0) / l0


#: Largest |joint angle| [rad] and |joint rate| [rad/s] taken as real: beyond them the values
#: are degrees (a sagittal joint angle never exceeds 180°; 100 rad/s ≈ 5700°/s).
MAX_ANGLE_RAD = np.pi
MAX_RATE_RAD_S = 100.0


def gait_arrays(gait, rates=None, heights=None):
    """(angles [S,T,3] rad, rates [S,T,3] rad/s, heights [S] m) float64 from a GaitSet or arrays.

    Raises :class:`~exodesign.errors.InputError` naming the argument for a missing, misshapen,
    non-finite or implausible array (degrees for radians, centimetres for metres)."""
    if rates is None and heights is None and hasattr(gait, "angles"):
        angles, rates, heights = gait.angles, gait.rates, gait.height_m
    else:
        angles = gait
    try:
        angles = np.asarray(angles, np.float64)
    except (TypeError, ValueError):
        raise InputError("angles", None, f"expected an array [S, T, 3] rad or a GaitSet, got {type(gait).__name__}") from None
    if angles.ndim != 3 or angles.shape[-1] != 3:
        raise InputError("angles", None, f"must be [S, T, 3] rad (subjects, samples, hip/knee/ankle), got shape {angles.shape}")
    if rates is None or heights is None:
        raise InputError("rates" if rates is None else "heights", None,
                         "required with an angle array (rates [S, T, 3] rad/s, heights [S] m); or pass a GaitSet")
    r, h = np.asarray(rates, np.float64), np.asarray(heights, np.float64)
    try:
        rates = np.broadcast_to(r, angles.shape)
    except ValueError:
        raise InputError("rates", None, f"must be [S, T, 3] rad/s like the angles {angles.shape}, got shape {r.shape}") from None
    if h.ndim > 1 or (h.ndim == 1 and h.shape[0] not in (1, angles.shape[0])):
        raise InputError("heights", None, f"must be [S={angles.shape[0]}] m, got shape {h.shape}")
    heights = np.broadcast_to(h, angles.shape[:1])
    for name, a in (("angles", angles), ("rates", rates), ("heights", heights)):
        if not np.all(np.isfinite(a)):
            raise InputError(name, None, "holds NaN or infinite values")
    if angles.size and np.abs(angles).max() > MAX_ANGLE_RAD:
        raise InputError("angles", None, f"|angle| up to {np.abs(angles).max():.3g}: radians expected (degrees given?)")
    if rates.size and np.abs(rates).max() > MAX_RATE_RAD_S:
        raise InputError("rates", None, f"|rate| up to {np.abs(rates).max():.3g}: rad/s expected (deg/s given?)")
    if heights.size and not (np.all(heights > 0.5) and np.all(heights < 2.5)):
        bad = heights[~((heights > 0.5) & (heights < 2.5))][0]
        raise InputError("heights", None, f"body height {bad:g}: metres expected, 0.5–2.5 (centimetres given?)")
    return angles, rates, heights


def evaluate(designs, gait, rates=None, heights=None) -> Kinematics:
    """Full per-sample kinematics of designs over subjects' gait cycles.

    Parameters
    ----------
    designs : Design, list of Design or DesignBatch (B)
    gait : GaitSet, or angles ndarray [S, T, 3] rad (hip flexion, knee flexion, ankle
        dorsiflexion) together with ``rates`` [S, T, 3] rad/s and ``heights`` [S] m

    Returns
    -------
    Kinematics with arrays [B, S, T, 6]
    """
    batch = as_batch(designs)
    angles, rates, heights = gait_arrays(gait, rates, heights)
    co = path_coefficients(batch, heights)
    L = co.length(angles)
    dL = co.d_length(angles)
    qdot = rates[..., MUSCLE_JOINT][None]
    lt = tendon_lengths(batch, co)
    return Kinematics(
        path_length=L,
        muscle_length=L - lt[:, :, None, :],
        velocity=dL * qdot,
        moment_arm=-dL,
        tendon_length=lt,
        rest_length=batch.rest_length,
        path_length_standing=co.standing_length,
    )


@dataclass(frozen=True)
class PreparedGait:
    """What the peak kernel needs from the gait data, computed once per population.

    Attributes
    ----------
    cos, sin : ndarray [S, 3, T] of the joint angles
    rate : ndarray [S, 3, T] rad/s
    heights : ndarray [S] m
    """

    cos: np.ndarray
    sin: np.ndarray
    rate: np.ndarray
    heights: np.ndarray

    @property
    def n_subjects(self) -> int:
        return self.cos.shape[0]

    @property
    def n_samples(self) -> int:
        return self.cos.shape[2]


def prepare_gait(gait, rates=None, heights=None) -> PreparedGait:
    """Precompute cos θ, sin θ and dθ/dt, laid out [S, 3, T] for the peak kernel (inside
    :func:`shared_peaks`, a GaitSet's is computed once)."""
    memo = _SHARED_PEAKS.get() if rates is None and heights is None and not isinstance(gait, np.ndarray) else None
    if memo is not None:
        hit = memo["prepared"].get(id(gait))
        if hit is not None and hit[0] is gait:
            return hit[1]
    angles, rates, heights = gait_arrays(gait, rates, heights)
    q = np.ascontiguousarray(np.moveaxis(angles, -1, 1))
    prep = PreparedGait(cos=np.cos(q), sin=np.sin(q), rate=np.ascontiguousarray(np.moveaxis(rates, -1, 1)),
                        heights=np.ascontiguousarray(heights))
    if memo is not None:
        memo["prepared"][id(gait)] = (gait, prep)        # the GaitSet held: its id is not reused
    return prep


def concat_prepared(parts) -> PreparedGait:
    """The PreparedGait of the wearers of ``parts`` in order (equal to preparing their
    concatenated GaitSet: every array is element-wise)."""
    parts = list(parts)
    return PreparedGait(*(np.concatenate([getattr(p, f) for p in parts]) for f in ("cos", "sin", "rate", "heights")))


def _peaks_numpy(a, b, c, cos, sin, rate):
    """Reference reduction in numpy: (u_max, u_min, w2u_max, signed moment arm min) [B, S, 6]."""
    j = MUSCLE_JOINT
    cq, sq, rq = cos[:, j, :][None], sin[:, j, :][None], rate[:, j, :][None]   # [1, S, 6, T]
    u = a[..., None] + b[..., None] * cq + c[..., None] * sq
    dl = c[..., None] * cq - b[..., None] * sq                  # 2·sqrt(u)·dL/dθ
    q = dl * dl / u                                             # 4·(dL/dθ)²
    signed = np.where(-ACTION_SIGN[:, None] * dl >= 0.0, q, -q).min(-1)   # signed 4·r² in the action sense
    r = np.where(signed >= 0.0, 0.5 * np.sqrt(np.abs(signed)), -0.5 * np.sqrt(np.abs(signed)))
    return u.max(-1), u.min(-1), (q * rq * rq).max(-1), r


if numba is not None:
    @njit(fastmath=set(KERNEL_FASTMATH), nogil=True, inline="always")
    def _muscle_coefficients(ps, pf, ds, df, bi, m, h, ct, st, j):  # pragma: no cover - compiled
        """(a, b, c, const) of muscle m of design bi at height ratio h (see module docs)."""
        NP = ps.shape[2]
        ND = ds.shape[2]
        const = 0.0                 # the proximal chain's pieces, then the distal chain's (as numpy sums)
        x0 = h * ps[bi, m, 0, 0] + pf[bi, m, 0, 0]
        z0 = h * ps[bi, m, 0, 1] + pf[bi, m, 0, 1]
        for k in range(1, NP):
            x1 = h * ps[bi, m, k, 0] + pf[bi, m, k, 0]
            z1 = h * ps[bi, m, k, 1] + pf[bi, m, k, 1]
            const += np.sqrt((x1 - x0) ** 2 + (z1 - z0) ** 2)
            x0 = x1
            z0 = z1
        px = x0
        pz = z0
        qx = h * ds[bi, m, 0, 0] + df[bi, m, 0, 0]
        qz = h * ds[bi, m, 0, 1] + df[bi, m, 0, 1]
        x0 = qx
        z0 = qz
        distal = 0.0
        for k in range(1, ND):
            x1 = h * ds[bi, m, k, 0] + df[bi, m, k, 0]
            z1 = h * ds[bi, m, k, 1] + df[bi, m, k, 1]
            distal += np.sqrt((x1 - x0) ** 2 + (z1 - z0) ** 2)
            x0 = x1
            z0 = z1
        const += distal
        aa = px * px + pz * pz + qx * qx + qz * qz
        bp = -2.0 * (px * qx + pz * qz)
        cp = -2.0 * (pz * qx - px * qz)
        if j == 0:      # hip: ψ = θ + αp
            return aa, bp * ct + cp * st, cp * ct - bp * st, const
        if j == 1:      # knee: ψ = −θ
            return aa, bp, -cp, const
        return aa, bp, cp, const

    @njit(parallel=True, fastmath=set(KERNEL_FASTMATH), nogil=True)
    def _peaks_kernel(ps, pf, ds, df, cos_tilt, sin_tilt, href, heights, cos, sin, rate, joint, sign,
                      lmax, lmin, lstand, vmax, rmin):  # pragma: no cover - compiled
        """Fused coefficients + cycle reduction per (design, subject, muscle); see module docs.
        The same operations in the same order as ``path_coefficients`` + ``_peaks_numpy``."""
        B, M = ps.shape[0], ps.shape[1]
        S = heights.shape[0]
        T = cos.shape[2]
        for bs in numba.prange(B * S):
            bi = bs // S
            s = bs - bi * S
            h = heights[s] / href[bi]
            ct = cos_tilt[bi]
            st = sin_tilt[bi]
            for m in range(M):
                j = joint[m]
                aa, bb, cc, const = _muscle_coefficients(ps, pf, ds, df, bi, m, h, ct, st, j)
                hi = -np.inf
                lo = np.inf
                wv = 0.0
                rm = np.inf
                sg = -sign[m]
                for t in range(T):
                    co = cos[s, j, t]
                    si = sin[s, j, t]
                    u = aa + bb * co + cc * si
                    dl = cc * co - bb * si            # 2·sqrt(u)·dL/dθ
                    q = dl * dl / u                   # 4·(dL/dθ)²
                    rt = rate[s, j, t]
                    hi = max(hi, u)
                    lo = min(lo, u)
                    wv = max(wv, q * rt * rt)
                    rm = min(rm, q if sg * dl >= 0.0 else -q)   # signed 4·r², r in the action sense
                lmax[bi, s, m] = const + np.sqrt(max(hi, 0.0))
                lmin[bi, s, m] = const + np.sqrt(max(lo, 0.0))
                lstand[bi, s, m] = const + np.sqrt(max(aa + bb, 0.0))
                vmax[bi, s, m] = 0.5 * np.sqrt(wv)
                rmin[bi, s, m] = 0.5 * np.sqrt(rm) if rm >= 0.0 else -0.5 * np.sqrt(-rm)

    # tondu_lopez_force is inlined from actuators.py: the cache key (numba_cache.code_key) holds
    # that file's text too, so an edit there compiles this kernel again.
    @njit(parallel=True, fastmath=set(KERNEL_FASTMATH), nogil=True)
    def _capacity_kernel(ps, pf, ds, df, tilt, href, heights, cos, sin, window, m, sign,
                         rest, tendon, area_p, fa, fb, fk, clip, out):  # pragma: no cover - compiled
        """min over the window of (sign·r)₊·F(κ) per (design, subject) for muscle m (r unclipped
        when ``clip`` is False)."""
        B = ps.shape[0]
        S = heights.shape[0]
        T = cos.shape[2]
        for bs in numba.prange(B * S):
            bi = bs // S
            s = bs - bi * S
            h = heights[s] / href[bi]
            j = 0 if m < 2 else (1 if m < 4 else 2)
            aa, bb, cc, const = _muscle_coefficients(ps, pf, ds, df, bi, m, h, np.cos(tilt[bi]),
                                                     np.sin(tilt[bi]), j)
            l0 = rest[bi]
            lt = tendon[bi, s]
            worst = np.inf
            for t in range(T):
                if not window[t]:
                    continue
                co = cos[s, j, t]
                si = sin[s, j, t]
                root = np.sqrt(max(aa + bb * co + cc * si, 1e-300))
                r = -sign * (cc * co - bb * si) / (2.0 * root)      # moment arm in the action's sense
                kappa = (l0 - (const + root - lt)) / l0
                f = tondu_lopez_force(kappa, area_p[bi], fa[bi], fb[bi], fk[bi])
                tau = (max(r, 0.0) if clip else r) * f
                worst = min(worst, tau)
            out[bi, s] = worst


def _kernel_peaks(batch: DesignBatch, prep: PreparedGait) -> tuple[np.ndarray, ...]:
    """The peak kernel's (L max, L min, L standing, |v| max, r min) [B, S, 6] of a batch's geometry."""
    shape = (batch.n_designs, prep.n_subjects, 6)
    out = tuple(np.empty(shape) for _ in range(5))
    f = kernel_array                       # inputs read-only float64 / int64 C arrays: one signature
    _peaks_kernel(f(batch.prox_scaled), f(batch.prox_fixed), f(batch.dist_scaled), f(batch.dist_fixed),
                  f(np.cos(batch.pelvic_tilt)), f(np.sin(batch.pelvic_tilt)), f(batch.reference_height),
                  f(prep.heights), f(prep.cos), f(prep.sin), f(prep.rate), f(MUSCLE_JOINT, np.int64),
                  f(ACTION_SIGN), *out)
    return out


_SHARED_PEAKS: ContextVar[dict | None] = ContextVar("exodesign_shared_peaks", default=None)


@contextmanager
def shared_peaks():
    """Inside this block :func:`peaks` evaluates each batch geometry on each wearer once: asked
    again for the same geometry on wearers it has seen (the size chart's overlapping height
    intervals, which share their wearers and designs), it takes their results from memory and
    runs the kernel only on the new wearers. The results are the same arrays bit for bit (each
    design-wearer pair is computed on its own). A GaitSet's :func:`prepare_gait` is computed once too.
    The memory is dropped when the block ends."""
    token = _SHARED_PEAKS.set({"peaks": {}, "prepared": {}})
    try:
        yield
    finally:
        _SHARED_PEAKS.reset(token)


def _geometry_key(batch: DesignBatch) -> bytes:
    """A digest of everything of a batch the peak kernel reads (its geometry)."""
    h = hashlib.blake2b(digest_size=20)
    for a in (batch.prox_scaled, batch.prox_fixed, batch.dist_scaled, batch.dist_fixed, batch.pelvic_tilt,
              batch.reference_height):
        a = np.ascontiguousarray(a, dtype=np.float64)
        h.update(str(a.shape).encode())
        h.update(a.tobytes())
    return h.digest()


def _remembered_peaks(memo: dict, batch: DesignBatch, prep: PreparedGait) -> tuple[np.ndarray, ...]:
    """:func:`_kernel_peaks` through ``memo["peaks"]`` {geometry: ({wearer: column}, 5 arrays [B, n, 6])};
    a wearer is known by the exact bytes of its cos, sin and rate rows and its height."""
    S = prep.n_subjects
    rows = np.concatenate([prep.cos.reshape(S, -1), prep.sin.reshape(S, -1), prep.rate.reshape(S, -1),
                           np.asarray(prep.heights, np.float64).reshape(S, 1)], axis=1)
    keys = [r.tobytes() for r in rows]
    gkey = _geometry_key(batch)
    index, data = memo["peaks"].get(gkey, ({}, None))
    todo: dict = {}
    for s, k in enumerate(keys):
        if k not in index:
            todo.setdefault(k, s)
    if todo:
        at = list(todo.values())
        out = _kernel_peaks(batch, PreparedGait(cos=prep.cos[at], sin=prep.sin[at], rate=prep.rate[at],
                                                heights=prep.heights[at]))
        n0 = 0 if data is None else data[0].shape[1]
        index.update({k: n0 + i for i, k in enumerate(todo)})
        data = out if data is None else tuple(np.concatenate([d, o], axis=1) for d, o in zip(data, out))
        for d in data:
            d.flags.writeable = False          # handed out as views below: never changed in place
        memo["peaks"][gkey] = (index, data)
    cols = np.fromiter((index[k] for k in keys), dtype=np.intp, count=S)
    if S and cols[-1] - cols[0] == S - 1 and np.all(np.diff(cols) == 1):
        return tuple(d[:, cols[0]:cols[0] + S] for d in data)     # wearers seen in this order: a view
    return tuple(d[:, cols] for d in data)


def peaks(designs, gait, rates=None, heights=None, *, engine: str = "numba") -> Peaks:
    """Peaks of every muscle over the cycle for designs × subjects, without per-sample arrays.

    The optimizer's inner loop: one fused pass over the samples computes the path length and
    velocity at every sample and keeps only their extremes.

    Parameters
    ----------
    designs : Design, list of Design or DesignBatch (B)
    gait : GaitSet, PreparedGait, or angles [S, T, 3] rad with ``rates`` [S, T, 3] rad/s and
        ``heights`` [S] m
    engine : {"numba", "numpy"}

    Returns
    -------
    Peaks with arrays [B, S, 6]
    """
    batch = as_batch(designs)
    prep = gait if isinstance(gait, PreparedGait) else prepare_gait(gait, rates, heights)
    if engine == "numba" and numba is not None:
        memo = _SHARED_PEAKS.get()
        lmax, lmin, lstand, vmax, rmin = (_kernel_peaks(batch, prep) if memo is None
                                          else _remembered_peaks(memo, batch, prep))
    elif engine in ("numpy", "numba"):
        co = path_coefficients(batch, prep.heights)
        umax, umin, w2u, rmin = _peaks_numpy(co.a, co.b, co.c, prep.cos, prep.sin, prep.rate)
        lmax = co.const + np.sqrt(np.maximum(umax, 0.0))
        lmin = co.const + np.sqrt(np.maximum(umin, 0.0))
        lstand = co.standing_length
        vmax = 0.5 * np.sqrt(w2u)
    else:
        raise ValueError(f"engine must be 'numba' or 'numpy', got {engine!r}")
    tendon = _resolved_tendons(batch, lstand)
    return Peaks(path_length_max=lmax, path_length_min=lmin, velocity_max_abs=vmax,
                 tendon_length=tendon, rest_length=batch.rest_length, path_length_standing=lstand,
                 moment_arm_min=rmin)


def torque_capacity(designs, gait, muscle: int, rest_length, tendon_length, window, *,
                    pressure, diameter, braid_angle, k, clip_moment_arm: bool = True) -> np.ndarray:
    """Smallest torque a muscle can give in its action's sense over a phase window.

    At every sample of the window: τ = max(0, sign·r)·F(κ, p), with the moment arm r, the
    contraction κ from the given rest and tendon lengths, and the Tondu–Lopez force F at
    ``pressure`` (:func:`exodesign.actuators.tondu_lopez_force`, 0 when slack); the minimum over
    the window.

    Parameters
    ----------
    designs : DesignBatch (B)
    gait : PreparedGait (S subjects, T samples)
    muscle : int, 0-based
    rest_length : ndarray [B] m
    tendon_length : ndarray [B, S] m
    window : ndarray [T] bool
    pressure, diameter, braid_angle, k : ndarray [B] (Pa, m, rad, -) or scalars

    Returns
    -------
    ndarray [B, S] N·m
    """
    batch = as_batch(designs)
    prep = gait
    B = batch.n_designs
    vec = lambda v: np.ascontiguousarray(np.broadcast_to(np.asarray(v, np.float64), (B,)))  # noqa: E731
    p, D, alpha, kk = vec(pressure), vec(diameter), vec(braid_angle), vec(k)
    area_p, fa, fb = force_coefficients(p, D, alpha)
    out = np.empty((B, prep.n_subjects))
    f = kernel_array                       # inputs read-only C arrays, scalars int64/float64/bool: one signature
    _capacity_kernel(f(batch.prox_scaled), f(batch.prox_fixed), f(batch.dist_scaled), f(batch.dist_fixed),
                     f(batch.pelvic_tilt), f(batch.reference_height), f(prep.heights), f(prep.cos), f(prep.sin),
                     f(window, np.bool_), int(muscle), float(ACTION_SIGN[muscle]), f(vec(rest_length)),
                     f(tendon_length), f(area_p), f(fa), f(fb), f(kk), bool(clip_moment_arm), out)
    return out


def min_moment_arm(designs, gait, muscle: int, window=None) -> np.ndarray:
    """Smallest moment arm in the muscle's action sense, sign·r, over a window [B, S] m
    (negative where the muscle acts against its action somewhere in the window).

    The torque-capacity kernel with a unit force (k = 0, braid angle 45°, π D² p/4 = 1, so that
    F = π D² p/4 · (3/tan²α − 1/sin²α) = 1 at every contraction).
    """
    batch = as_batch(designs)
    B = batch.n_designs
    window = np.ones(gait.n_samples, dtype=bool) if window is None else window
    return torque_capacity(batch, gait, muscle, np.ones(B), np.zeros((B, gait.n_subjects)), window,
                           pressure=4.0 / np.pi, diameter=1.0, braid_angle=np.pi / 4.0, k=0.0,
                           clip_moment_arm=False)
