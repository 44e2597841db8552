"""What both engine models take from a design: segment lengths, path points, bodies, actuators.

Everything here is plain numpy (no engine import). Points are in the model's 2-D segment frames
(x anterior, z along the segment, origin at the segment's proximal joint, see
``docs/model.md``); each engine maps them into its own 3-D axes.
"""
from __future__ import annotations

import re
from dataclasses import dataclass

import numpy as np

from ..anthropometry import HEIGHT_RATIOS, MASS_RATIOS, segment_lengths
from ..geometry import MUSCLE_NAMES, Design
from ..kinematics import design_tendon_lengths

#: Body (segment) names used in both engines, by the model's segment name.
BODY_NAMES = {"pelvis": "pelvis", "thigh": "femur", "shank": "tibia", "foot": "foot"}
#: Nominal body mass [kg] the (kinematically irrelevant) segment masses are scaled from.
NOMINAL_BODY_MASS = 70.0


@dataclass(frozen=True)
class PathPoint:
    """One muscle path point: segment, name and local (x, z) [m] in the segment's frame."""

    segment: str
    name: str
    x: float
    z: float


@dataclass(frozen=True)
class LegGeometry:
    """Everything an engine model needs, for one design at one body height.

    Attributes
    ----------
    height : float [m]
    thigh, shank : float [m]
        Hip–knee and knee–ankle distances.
    foot_length : float [m]
    pelvic_tilt : float [rad]
    paths : tuple of 6 tuples of PathPoint, in path order (origin, via…, insertion)
    tendon_length : ndarray [6] m
        l* this wearer gets (``kinematics.design_tendon_lengths(design, height)``).
    rest_length, diameter : ndarray [6] m
    sizes : tuple of 6 (str or None)
    """

    height: float
    thigh: float
    shank: float
    foot_length: float
    pelvic_tilt: float
    paths: tuple
    tendon_length: np.ndarray
    rest_length: np.ndarray
    diameter: np.ndarray
    sizes: tuple


def model_name(design: Design, height: float, name: str | None = None) -> str:
    """A model name both engines accept: ``exo_<design>_<height in mm>`` (or ``name``), every
    character but letters, digits, ``_``, ``.`` and ``-`` replaced by ``_`` (OpenSim aborts on a
    space or ``/`` in a component name)."""
    raw = name or f"exo_{design.name}_{round(float(height) * 1000)}mm"
    return re.sub(r"[^A-Za-z0-9_.-]", "_", raw) or "exo"


def leg_geometry(design: Design, height: float) -> LegGeometry:
    """Segment lengths, path points and tendon lengths of ``design`` for body height ``height`` [m]."""
    height = float(height)
    seg = segment_lengths(height)
    ratio = height / design.reference_height
    paths = []
    for i, m in enumerate(design.muscles):
        pts = []
        n = len(m.points)
        for k, att in enumerate(m.points):
            tag = "origin" if k == 0 else ("insertion" if k == n - 1 else f"via{k - 1}")   # via0 first, as in studies
            x, z = (float(v) for v in att.local(ratio))
            pts.append(PathPoint(att.segment, f"{MUSCLE_NAMES[i]}-{tag}", x, z))
        paths.append(tuple(pts))
    return LegGeometry(
        height=height,
        thigh=float(seg.thigh),
        shank=float(seg.shank),
        foot_length=float(seg.foot_length),
        pelvic_tilt=float(design.pelvic_tilt),
        paths=tuple(paths),
        tendon_length=np.asarray(design_tendon_lengths(design, height), float).reshape(6),
        rest_length=design.rest_lengths,
        diameter=design.diameters,
        sizes=tuple(m.size for m in design.muscles),
    )


def body_inertia(segment: str, geo: LegGeometry, body_mass: float = NOMINAL_BODY_MASS):
    """(mass [kg], centre of mass (x, z) [m] in the segment frame, principal moments [3] kg·m²).

    Kinematically irrelevant, but valid: Winter's mass fractions of ``body_mass`` and a solid
    rod of radius 5 cm along the segment (pelvis: 1 kg sphere-like placeholder).
    """
    if segment == "pelvis":
        return 1.0, (0.0, 0.0), np.full(3, 0.01)
    length = {"thigh": geo.thigh, "shank": geo.shank, "foot": geo.foot_length}[segment]
    mass = MASS_RATIOS[segment] * body_mass
    r = 0.05
    axial = 0.5 * mass * r * r
    transverse = mass * (3 * r * r + length * length) / 12.0
    if segment == "foot":  # foot runs forward along x
        com = (0.5 * length - 0.25 * HEIGHT_RATIOS["foot_length"] * geo.height, 0.0)
        moments = np.array([axial, transverse, transverse])     # about (x, z-up, lateral)
    else:
        com = (0.0, -0.5 * length)
        moments = np.array([transverse, axial, transverse])
    return mass, com, moments


@dataclass(frozen=True)
class McKibbenParameters:
    """OpenSim ``McKibbenActuator`` parameters of one muscle at one wearer's tendon length."""

    thread_length: float
    number_of_turns: float
    cord_length: float
    braid_angle: float
    k: float


def muscle_size(geo: LegGeometry, i: int):
    """Catalogue size (:class:`exodesign.actuators.MuscleSize`) of muscle ``i``: its ``size``,
    else the entry with the nearest diameter (α0, k, limits; the force uses the muscle's own D0)."""
    from ..actuators import CATALOGUE, get_size

    if geo.sizes[i]:
        return get_size(geo.sizes[i])
    return min(CATALOGUE.values(), key=lambda s: abs(s.diameter - geo.diameter[i]))


def mckibben_parameters(geo: LegGeometry, i: int) -> McKibbenParameters:
    """Thread length, turns and cord length (tendon + Tondu–Lopez offset) of muscle ``i``.

    The catalogue size of the muscle (``Muscle.size``) gives α0 and k; without a size the
    catalogue entry with the nearest diameter is used.
    """
    from ..actuators import opensim_tondu_lopez_parameters

    size = muscle_size(geo, i)
    thread, turns, offset = opensim_tondu_lopez_parameters(
        geo.rest_length[i], geo.diameter[i], size.braid_angle, size.k)
    return McKibbenParameters(float(thread), float(turns), float(geo.tendon_length[i] + offset),
                              float(size.braid_angle), float(size.k))


#: Joint ranges [3, 2] rad (hip θh, knee θk, ankle θa; lower, upper) of a model built without
#: gait data: hip −90…120°, knee −30…150°, ankle −90…90°.
FALLBACK_JOINT_RANGE = np.radians([[-90.0, 120.0], [-30.0, 150.0], [-90.0, 90.0]])
#: Margin [rad] added on each side of the gait data's angle span for the joint ranges (10°).
JOINT_RANGE_MARGIN = float(np.radians(10.0))


def gait_joint_range(angles, margin: float = JOINT_RANGE_MARGIN) -> np.ndarray:
    """Joint ranges [3, 2] rad (lower, upper per joint): the min/max of the joint angles
    ``angles`` [..., 3] rad (θh, θk, θa; every wearer and gait) widened by ``margin`` [rad]."""
    q = as_angles(angles)
    if q.shape[0] == 0 or not np.all(np.isfinite(q)):
        raise ValueError("gait angles must be a non-empty, finite [..., 3] array")
    return np.column_stack([q.min(axis=0) - margin, q.max(axis=0) + margin])


def check_joint_range(joint_range) -> np.ndarray:
    """``joint_range`` as a finite [3, 2] float array with lower < upper per joint [rad]."""
    r = np.asarray(joint_range, dtype=np.float64)
    if r.shape != (3, 2) or not np.all(np.isfinite(r)) or np.any(r[:, 0] >= r[:, 1]):
        raise ValueError(f"joint_range must be [3, 2] rad with lower < upper per joint, got {r.tolist()}")
    return r


def as_angles(values) -> np.ndarray:
    """[N, 3] float64 array from [3] or [..., 3] input (flattened over leading axes)."""
    a = np.asarray(values, dtype=np.float64)
    if a.shape[-1:] != (3,):
        raise ValueError(f"expected [..., 3] joint values, got shape {a.shape}")
    return a.reshape(-1, 3)
