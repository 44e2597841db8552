"""The exoskeleton leg as a MuJoCo model (MJCF text at full precision; cross-check and speed).

Axes: the model's sagittal plane (x anterior, z superior) is MuJoCo's (x anterior, z up);
MuJoCo's y is lateral (to the left, right-handed frame). A rotation about +y by φ maps
(x, z) to (x cos φ + z sin φ, −x sin φ + z cos φ) = the model's R(−φ); so a hinge about
**−y** turns a hanging segment forward for a positive angle (the model's R(φ)):

==========  ===========  =================================================================
joint       hinge axis   qpos
==========  ===========  =================================================================
hip         0 −1 0       θh (thigh absolute angle φT; the tilt is undone by the femur frame)
knee        0 +1 0       θk (the shank turns by −θk relative to the thigh: R(−θk) = Ry(+θk))
ankle       0 −1 0       θa (the foot turns by +θa relative to the shank)
==========  ===========  =================================================================

Bodies: ``pelvis`` (no joint: welded to the world) with quat = rotation about +y by αp, so a
pelvis point p sits at R(−αp)·p; ``femur`` inside it at the hip centre with the inverse
rotation (so hip qpos = thigh angle), ``tibia`` at (0, 0, −lT) in the femur, ``foot`` at
(0, 0, −lS) in the tibia. Sites at every path point (x, 0, z) in its body; one spatial tendon
per muscle through its sites in path order; ``tendonpos``/``tendonvel`` sensors (for
``mujoco.rollout``). ``ten_J`` = +dL/dq, so moment arms in the model's sign are −ten_J.

Hinges are ``limited`` with ``range`` in radians on qpos (θh, θk, θa): the gait data's angle
span (every wearer and gait given as ``gait_angles``) ± 10°, else a fixed fallback (hip
−90…120°, knee −30…150°, ankle −90…90°; ``_common.FALLBACK_JOINT_RANGE``).

Actuators, one per tendon, ``gear="-1"``, control = gauge pressure [Pa] in [0, p_max]:

* ``actuator="mckibben"`` (default): ``<general gaintype="affine" biastype="none">``, force
  = (g0 + g1·s)·act [N] with s = actuator length = −L (L the tendon path length). The
  catalogue law's force per pressure g = (πD0²/4)(a(1 − kκ)² − b), κ = (l0 − (L − l*))/l0,
  is quadratic in L; g0 + g1·s is its least-squares line (:func:`mckibben_gain_fit`) over the
  contraction span the gait data reaches at this height, else over the size's working range
  (−max_stretch … max_contraction). The fit error max |g_fit − g| / max g over that span
  (:class:`GainFit`, ∞-norm relative to the span's largest g) is written into the file (XML
  comment and ``<custom>`` numerics ``exo_gain_fit_*``) and returned by :func:`mjcf_build`:
  ≈ 0.5–3 % over the shipped population's span for the paper preset (20 mm), 3.9 % (20 mm),
  4.0 % (40 mm), 5.9 % (10 mm) over the working ranges. ``forcerange`` [0, F_cap]: the
  actuator only pulls. ``dyntype="filter"`` (``timeconst``, the force follows ``act``) or,
  with ``timeconst=None``, ``dyntype="none"`` (the force follows ``ctrl``: a static check sets
  ``ctrl`` and calls ``mj_forward``; with the filter, set ``data.act`` instead).
* ``actuator="cylinder"``: MuJoCo's piston, force = (πD0²/4)·act, no force–length law (a 20 mm
  muscle at 3 bar: 94 N, where the catalogue law gives 777 N at rest length and 437 N at 10 %
  contraction).

``qfrc_actuator`` = moment·force with moment = gear·ten_J = −ten_J = the model's moment arm,
so qfrc_actuator is the joint moment in the model's sign (+ flexion / dorsiflexion).

Numbers are written with ``repr(float)`` (shortest round-trip) — ``MjSpec.to_xml()`` rounds to
about six digits and would cost ~1e-7 m. ``<compiler angle="radian"/>`` (MJCF's default is
degrees). MuJoCo 4.0 keeps ``data.ten_J`` sparse (compressed rows, structure in
``model.ten_J_rownnz/rowadr/colind``) even with ``<option jacobian="dense"/>``; the helpers
scatter it into a dense [6, 3] array.

mujoco is imported inside the functions; this module imports without it.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from xml.sax.saxutils import quoteattr

import numpy as np

from ..geometry import MUSCLE_JOINT, MUSCLE_NAMES, Design
from . import require
from ._common import (BODY_NAMES, FALLBACK_JOINT_RANGE, JOINT_RANGE_MARGIN, as_angles, body_inertia,
                      check_joint_range, gait_joint_range, leg_geometry, model_name, muscle_size)

JOINT_NAMES = ("hip", "knee", "ankle")
#: Hinge axes giving qpos = (θh, θk, θa).
JOINT_AXES = {"hip": (0.0, -1.0, 0.0), "knee": (0.0, 1.0, 0.0), "ankle": (0.0, -1.0, 0.0)}


def _f(x) -> str:
    """Shortest string that reads back as the same float64 (repr of a Python float)."""
    v = float(x)
    if not math.isfinite(v):
        raise ValueError(f"non-finite number in the model: {x!r}")
    return repr(v)


def _v(*xs) -> str:
    return " ".join(_f(x) for x in xs)


#: Actuator kinds of :func:`build_mjcf`.
ACTUATORS = ("mckibben", "cylinder")


@dataclass(frozen=True)
class GainFit:
    """One muscle's Tondu–Lopez force per pressure g [N/Pa] as MuJoCo's affine gain.

    g(κ) = (πD0²/4)(a(1 − kκ)² − b) is quadratic in the muscle length; MuJoCo's gain is
    g0 + g1·s, linear in the actuator length s = −L [m] (L the tendon path length, gear −1;
    muscle length L − l*, κ = (l0 − (L − l*))/l0). The line is the least-squares fit of g over
    ``contraction_range`` (uniform weight in κ).

    Attributes
    ----------
    gain : (g0 [N/Pa], g1 [N/(Pa·m)])
    contraction_range : (κ_min, κ_max) [-], the fitted span
    basis : "gait" (the span the gait data reaches at this height) or "working range"
        (−max_stretch … max_contraction of the catalogue size)
    peak : float [N/Pa], largest |g| over the fitted span (at κ_min)
    max_rel_error : float [-], max |g_fit − g| / peak over the fitted span
    rest_length, tendon_length, diameter [m], braid_angle [rad], k [-] : the law's data
    """

    gain: tuple
    contraction_range: tuple
    basis: str
    peak: float
    max_rel_error: float
    rest_length: float
    tendon_length: float
    diameter: float
    braid_angle: float
    k: float

    def contraction(self, path_length) -> np.ndarray:
        """κ [...] of tendon path lengths ``path_length`` [...] m."""
        L = np.asarray(path_length, dtype=np.float64)
        return (self.rest_length - (L - self.tendon_length)) / self.rest_length

    def fitted(self, path_length) -> np.ndarray:
        """The fitted gain g0 + g1·(−L) [...] N/Pa at tendon path lengths [...] m."""
        return self.gain[0] - self.gain[1] * np.asarray(path_length, dtype=np.float64)

    def exact(self, path_length) -> np.ndarray:
        """The Tondu–Lopez g [...] N/Pa at tendon path lengths [...] m."""
        from ..pressures import force_per_pressure

        return force_per_pressure(self.contraction(path_length), self.diameter, self.braid_angle, self.k)


def mckibben_gain_fit(rest_length, tendon_length, diameter, braid_angle, k, contraction_range,
                      basis: str = "gait") -> GainFit:
    """Least-squares line of g(κ) [N/Pa] over ``contraction_range`` (κ_min, κ_max) [-], as the
    affine gain in the actuator length (see :class:`GainFit`).

    rest_length l0, tendon_length l*, diameter D0 [m]; braid_angle α0 [rad]; k [-]. The fit is
    the continuous L2 projection (8-point Gauss–Legendre, exact for the quadratic); the
    maximum error is taken at the span's ends and the error parabola's vertex (exact).
    """
    from ..pressures import force_per_pressure

    l0, lt = float(rest_length), float(tendon_length)
    lo, hi = (float(v) for v in contraction_range)
    if not (math.isfinite(lo) and math.isfinite(hi) and lo <= hi):
        raise ValueError(f"contraction_range must be finite with min <= max, got {contraction_range!r}")

    def g(kap):
        return force_per_pressure(kap, diameter, braid_angle, k)

    if hi - lo < 1e-12:                       # a span of one point: the tangent there
        h = 1e-6
        u1 = float((g(lo + h) - g(lo - h)) / (2 * h))
        u0 = float(g(lo)) - u1 * lo
    else:
        x, w = np.polynomial.legendre.leggauss(8)
        kap = lo + 0.5 * (x + 1.0) * (hi - lo)
        sw = np.sqrt(w)
        A = np.column_stack([np.ones_like(kap), kap]) * sw[:, None]
        (u0, u1), *_ = np.linalg.lstsq(A, g(kap) * sw, rcond=None)
        u0, u1 = float(u0), float(u1)
    area = math.pi * float(diameter) ** 2 / 4.0
    a = 3.0 / math.tan(float(braid_angle)) ** 2
    kf = float(k)
    vertex = (1.0 + u1 / (2.0 * area * a * kf)) / kf          # d(g − line)/dκ = 0
    pts = np.array([lo, hi, min(max(vertex, lo), hi)])
    err = np.abs(g(pts) - (u0 + u1 * pts))
    peak = float(np.abs(g(pts)).max())
    # κ = 1 + (l* + s)/l0 with s = −L, so u0 + u1·κ = (u0 + u1(1 + l*/l0)) + (u1/l0)·s
    gain = (u0 + u1 * (1.0 + lt / l0), u1 / l0)
    return GainFit(gain=gain, contraction_range=(lo, hi), basis=basis, peak=peak,
                   max_rel_error=float(err.max() / peak) if peak > 0 else float("inf"), rest_length=l0,
                   tendon_length=lt, diameter=float(diameter), braid_angle=float(braid_angle), k=kf)


def gait_contraction_span(design: Design, height: float, gait_angles) -> np.ndarray:
    """(κ_min, κ_max) [6, 2] of each muscle over the joint angles ``gait_angles`` [..., 3] rad
    (θh, θk, θa; every wearer and gait) applied to the wearer of ``height`` [m]."""
    from ..kinematics import evaluate

    q = as_angles(gait_angles)[None]
    kap = evaluate(design, q, np.zeros_like(q), np.array([float(height)])).contraction[0, 0]   # [N, 6]
    return np.column_stack([kap.min(axis=0), kap.max(axis=0)])


def mckibben_gain_fits(design: Design, height: float, gait_angles=None) -> tuple:
    """The six :class:`GainFit` of ``design`` at ``height`` [m]: over the contraction span the
    joint angles ``gait_angles`` [..., 3] rad reach, else over each catalogue size's working
    range (−max_stretch … max_contraction). A muscle without ``size`` uses the catalogue entry
    of nearest diameter (α0, k) with its own D0."""
    geo = leg_geometry(design, height)
    span = None if gait_angles is None else gait_contraction_span(design, height, gait_angles)
    fits = []
    for i in range(6):
        size = muscle_size(geo, i)
        rng, basis = ((span[i, 0], span[i, 1]), "gait") if span is not None else \
            ((-size.max_stretch, size.max_contraction), "working range")
        fits.append(mckibben_gain_fit(geo.rest_length[i], geo.tendon_length[i], geo.diameter[i],
                                      size.braid_angle, size.k, rng, basis))
    return tuple(fits)


@dataclass(frozen=True)
class MjcfBuild:
    """What :func:`mjcf_build` wrote: the text and the numbers it rests on.

    text : str (MJCF)
    actuator : "mckibben" or "cylinder"
    fits : tuple of 6 :class:`GainFit` (mckibben) or None (cylinder)
    joint_range : ndarray [3, 2] rad (hip, knee, ankle; lower, upper) as written
    joint_range_basis : "gait" (angle span ± margin), "given" or "fallback"
    joint_range_margin : float [rad] (0 unless the basis is "gait")
    force_cap : ndarray [6] N, upper ``forcerange`` of each actuator (mckibben), else None
    """

    text: str
    actuator: str
    fits: tuple | None
    joint_range: np.ndarray
    joint_range_basis: str
    joint_range_margin: float
    force_cap: np.ndarray | None

    @property
    def max_rel_error(self) -> np.ndarray:
        """[6] -, each actuator's fit error (``GainFit.max_rel_error``); NaN for cylinders."""
        if self.fits is None:
            return np.full(6, np.nan)
        return np.array([f.max_rel_error for f in self.fits])


def _comment(text: str) -> str:
    return "<!-- " + text.replace("--", "- -") + " -->"


def mjcf_build(design: Design, height: float, *, timestep: float = 0.001, timeconst: float | None = 0.01,
               max_pressure=6e5, name: str | None = None, actuator: str = "mckibben", gait_angles=None,
               joint_range=None, range_margin: float = JOINT_RANGE_MARGIN, comments=(), custom=()) -> MjcfBuild:
    """MJCF of ``design`` worn by a subject of body height ``height`` [m], with its fit data.

    Parameters
    ----------
    design : Design
    height : float [m]
    timestep : float [s]
    timeconst : float or None [s]
        Pressure filter time constant (``dyntype="filter"``: the force follows ``act``, a
        first-order lag of ``ctrl``); None: ``dyntype="none"``, the force follows ``ctrl``
        at once (mckibben only).
    max_pressure : float or sequence of 6 floats [Pa]
        Control range upper limit (0 … max_pressure), one value or one per muscle.
    name : str, optional
    actuator : {"mckibben", "cylinder"}
        ``general`` actuators with the fitted Tondu–Lopez gain (module docstring), or MuJoCo
        ``cylinder`` pistons (force = πD0²/4 · pressure, no force–length law).
    gait_angles : array [..., 3] rad, optional
        Joint angles (θh, θk, θa) of the gait data (every wearer and gait): the joint ranges
        are their span ± ``range_margin``, the gains are fitted over the contraction span they
        reach at ``height``. Without them: :data:`FALLBACK_JOINT_RANGE` and each size's
        working range.
    joint_range : array [3, 2] rad, optional
        Explicit hinge ranges (overrides the gait span).
    range_margin : float [rad]
    comments : sequence of str
        Extra XML comments after the root tag.
    custom : sequence of (name, values)
        Extra ``<custom><numeric>`` fields.
    """
    if actuator not in ACTUATORS:
        raise ValueError(f"actuator must be one of {ACTUATORS}, got {actuator!r}")
    if actuator == "cylinder" and timeconst is None:
        raise ValueError("a cylinder actuator always filters its pressure: give timeconst > 0")
    geo = leg_geometry(design, height)
    p_max = np.broadcast_to(np.asarray(max_pressure, dtype=float), (6,))
    if joint_range is not None:
        jrange, basis, margin = check_joint_range(joint_range), "given", 0.0
    elif gait_angles is not None:
        jrange, basis, margin = gait_joint_range(gait_angles, range_margin), "gait", float(range_margin)
    else:
        jrange, basis, margin = np.array(FALLBACK_JOINT_RANGE), "fallback", 0.0
    fits = mckibben_gain_fits(design, geo.height, gait_angles) if actuator == "mckibben" else None
    tilt = geo.pelvic_tilt
    name = model_name(design, geo.height, name)
    sites: dict[str, list[str]] = {seg: [] for seg in BODY_NAMES}
    for path in geo.paths:
        for pt in path:
            sites[pt.segment].append(
                f'<site name={quoteattr(pt.name)} pos="{_v(pt.x, 0.0, pt.z)}" size="0.008"/>')

    def inertial(seg):
        mass, com, mom = body_inertia(seg, geo)
        return f'<inertial pos="{_v(com[0], 0.0, com[1])}" mass="{_f(mass)}" diaginertia="{_v(mom[0], mom[2], mom[1])}"/>'

    def joint(jn):
        lo, hi = jrange[JOINT_NAMES.index(jn)]
        return (f'<joint name="{jn}" type="hinge" pos="0 0 0" axis="{_v(*JOINT_AXES[jn])}" '
                f'limited="true" range="{_v(lo, hi)}" damping="0" armature="0"/>')

    def capsule(x0, z0, x1, z1, r=0.04):
        return (f'<geom type="capsule" fromto="{_v(x0, 0.0, z0, x1, 0.0, z1)}" size="{_f(r)}" '
                f'contype="0" conaffinity="0" rgba="0.8 0.7 0.6 0.5"/>')

    pad = "  "
    heel = -0.25 * geo.foot_length
    deg = ", ".join(f"{jn} {math.degrees(lo):.2f}…{math.degrees(hi):.2f}°"
                    for jn, (lo, hi) in zip(JOINT_NAMES, jrange))
    range_note = "hinge ranges (qpos = θh, θk, θa; written in rad, here in degrees): " + {
        "gait": f"the gait data's angle span ± {math.degrees(margin):g}° ({_f(margin)} rad) margin",
        "given": "as given", "fallback": "fixed (no gait data given)"}[basis] + ": " + deg
    notes = [*comments]
    force_cap = None
    if fits is not None:
        dyn = f'filter, timeconst {_f(timeconst)} s (force follows act)' if timeconst is not None else \
            "none (force follows ctrl)"
        errs = "; ".join(f"{MUSCLE_NAMES[i]} {f.max_rel_error:.4f} over κ {f.contraction_range[0]:.4f}…"
                         f"{f.contraction_range[1]:.4f}" for i, f in enumerate(fits))
        span = "the contraction span the gait data reaches at this height" if fits[0].basis == "gait" else \
            "the catalogue size's working range (-max_stretch…max_contraction; no gait data given)"
        force_cap = np.empty(6)
        for i, f in enumerate(fits):
            kap = min(f.contraction_range[0], -muscle_size(geo, i).max_stretch)   # longest length of interest
            L = f.tendon_length + f.rest_length * (1.0 - kap)
            force_cap[i] = p_max[i] * max(float(f.exact(L)), float(f.fitted(L)))
        notes.append(
            "actuators: MuJoCo general, gaintype affine, biastype none, gear -1: force [N] = (g0 + g1·s)·act, "
            "act = gauge pressure [Pa] (ctrl, ctrlrange 0…p_max; dyntype " + dyn + "), s = actuator length = "
            "-(tendon path length) [m]; g0 + g1·s is the least-squares line of the Tondu-Lopez force per pressure "
            "g = (pi D0^2/4)(a(1 - k κ)^2 - b), a = 3/tan^2 α0, b = 1/sin^2 α0, κ = (l0 - (L - l*))/l0, over "
            + span + "; fit error max|g_fit - g| / max g over that span: " + errs
            + "; forcerange 0…F_cap (pulls only; F_cap = p_max × g at the longest muscle length of the fitted and "
              "working ranges)")
    notes.append(range_note)
    fields: list[tuple[str, np.ndarray | list[float]]]
    fields = [("exo_joint_range_rad", jrange.reshape(-1)), ("exo_joint_range_margin_rad", [margin])]
    if fits is not None:
        fields += [("exo_gain_fit_max_rel_error", [f.max_rel_error for f in fits]),
                   ("exo_gain_fit_contraction_min", [f.contraction_range[0] for f in fits]),
                   ("exo_gain_fit_contraction_max", [f.contraction_range[1] for f in fits]),
                   ("exo_gain_fit_peak_n_per_pa", [f.peak for f in fits])]
    fields += [(n, list(np.atleast_1d(np.asarray(v, dtype=float)))) for n, v in custom]
    lines = [
        f"<mujoco model={quoteattr(name)}>",
        *(f"{pad}{_comment(c)}" for c in notes),
        f'{pad}<compiler angle="radian" autolimits="true" inertiafromgeom="false"/>',
        f'{pad}<option timestep="{_f(timestep)}" gravity="0 0 -9.80665" integrator="Euler"/>',
        f"{pad}<worldbody>",
        f'{pad * 2}<body name="pelvis" pos="0 0 0" quat="{_v(math.cos(tilt / 2), 0.0, math.sin(tilt / 2), 0.0)}">',
        f"{pad * 3}{inertial('pelvis')}",
        *(f"{pad * 3}{s}" for s in sites["pelvis"]),
        f'{pad * 3}<body name="femur" pos="0 0 0" quat="{_v(math.cos(tilt / 2), 0.0, -math.sin(tilt / 2), 0.0)}">',
        f"{pad * 4}{joint('hip')}",
        f"{pad * 4}{inertial('thigh')}",
        f"{pad * 4}{capsule(0.0, 0.0, 0.0, -geo.thigh)}",
        *(f"{pad * 4}{s}" for s in sites["thigh"]),
        f'{pad * 4}<body name="tibia" pos="{_v(0.0, 0.0, -geo.thigh)}">',
        f"{pad * 5}{joint('knee')}",
        f"{pad * 5}{inertial('shank')}",
        f"{pad * 5}{capsule(0.0, 0.0, 0.0, -geo.shank, 0.035)}",
        *(f"{pad * 5}{s}" for s in sites["shank"]),
        f'{pad * 5}<body name="foot" pos="{_v(0.0, 0.0, -geo.shank)}">',
        f"{pad * 6}{joint('ankle')}",
        f"{pad * 6}{inertial('foot')}",
        f"{pad * 6}{capsule(heel, 0.0, heel + geo.foot_length, 0.0, 0.025)}",
        *(f"{pad * 6}{s}" for s in sites["foot"]),
        f"{pad * 5}</body>",
        f"{pad * 4}</body>",
        f"{pad * 3}</body>",
        f"{pad * 2}</body>",
        f"{pad}</worldbody>",
        f"{pad}<tendon>",
    ]
    for i, path in enumerate(geo.paths):
        lines.append(f'{pad * 2}<spatial name="{MUSCLE_NAMES[i]}" width="0.005">')
        lines += [f"{pad * 3}<site site={quoteattr(pt.name)}/>" for pt in path]
        lines.append(f"{pad * 2}</spatial>")
    lines += [f"{pad}</tendon>", f"{pad}<actuator>"]
    for i in range(6):
        n = MUSCLE_NAMES[i]
        if fits is None:
            area = math.pi * geo.diameter[i] ** 2 / 4.0
            lines.append(f'{pad * 2}<cylinder name="{n}" tendon="{n}" gear="-1" '
                         f'area="{_f(area)}" timeconst="{_f(timeconst)}" ctrlrange="0 {_f(p_max[i])}"/>')
        else:
            assert force_cap is not None        # computed above whenever fits are given
            dyn = f'dyntype="filter" dynprm="{_f(timeconst)}"' if timeconst is not None else 'dyntype="none"'
            g0, g1 = fits[i].gain
            lines.append(f'{pad * 2}<general name="{n}" tendon="{n}" gear="-1" {dyn} gaintype="affine" '
                         f'gainprm="{_v(g0, g1, 0.0)}" biastype="none" ctrllimited="true" '
                         f'ctrlrange="0 {_f(p_max[i])}" forcelimited="true" forcerange="0 {_f(force_cap[i])}"/>')
    lines += [f"{pad}</actuator>", f"{pad}<sensor>"]
    lines += [f'{pad * 2}<tendonpos name="{n}_length" tendon="{n}"/>' for n in MUSCLE_NAMES]
    lines += [f'{pad * 2}<tendonvel name="{n}_velocity" tendon="{n}"/>' for n in MUSCLE_NAMES]
    lines += [f"{pad}</sensor>", f"{pad}<custom>"]
    lines += [f'{pad * 2}<numeric name={quoteattr(n)} size="{len(v)}" data="{_v(*v)}"/>' for n, v in fields]
    lines += [f"{pad}</custom>", "</mujoco>", ""]
    return MjcfBuild(text="\n".join(lines), actuator=actuator, fits=fits, joint_range=jrange,
                     joint_range_basis=basis, joint_range_margin=margin, force_cap=force_cap)


def build_mjcf(design: Design, height: float, **kwargs) -> str:
    """MJCF XML text of ``design`` worn by a subject of body height ``height`` [m]
    (:func:`mjcf_build`'s text; same keywords). Load with ``mujoco.MjModel.from_xml_string``."""
    return mjcf_build(design, height, **kwargs).text


def build_mujoco_model(design: Design, height: float, **kwargs):
    """(MjModel, MjData) compiled from :func:`build_mjcf` for a wearer of ``height`` [m]."""
    mujoco = require("mujoco")
    model = mujoco.MjModel.from_xml_string(build_mjcf(design, height, **kwargs))
    return model, mujoco.MjData(model)


def _indices(model):
    """(qpos address [3], dof address [3], tendon ids [6]) by name."""
    mujoco = require("mujoco")
    jids = [mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, j) for j in JOINT_NAMES]
    tids = [mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_TENDON, n) for n in MUSCLE_NAMES]
    if min(jids) < 0 or min(tids) < 0:
        raise ValueError("model lacks the hip/knee/ankle joints or the six muscle tendons")
    return (np.array([model.jnt_qposadr[j] for j in jids]), np.array([model.jnt_dofadr[j] for j in jids]),
            np.array(tids))


def _tendon_jacobian_map(model):
    """(rows, cols) scattering ``data.ten_J`` into a dense [ntendon, nv] array.

    MuJoCo 4.0 stores ``ten_J`` in compressed-row form whatever ``<option jacobian>`` says:
    structure in ``model.ten_J_rownnz/ten_J_rowadr/ten_J_colind`` (the structural non-zeros
    are all dofs of the bodies the tendon touches and their parents), values in
    ``data.ten_J``. Older versions store it dense (ntendon·nv values) — both handled.
    """
    if not hasattr(model, "ten_J_colind"):
        rows, cols = np.divmod(np.arange(model.ntendon * model.nv), model.nv)
        return rows, cols
    nnz = np.asarray(model.ten_J_rownnz)
    adr = np.asarray(model.ten_J_rowadr)
    colind = np.asarray(model.ten_J_colind)
    rows = np.concatenate([np.full(nnz[i], i) for i in range(model.ntendon)])
    idx = np.concatenate([adr[i] + np.arange(nnz[i]) for i in range(model.ntendon)])
    return rows, colind[idx], idx


def mujoco_path_lengths(model, data, qpos, *, jacobian: bool = False):
    """Tendon (path) lengths [N, 6] m at joint angles qpos [N, 3] = (θh, θk, θa) rad.

    Per sample: set ``data.qpos``, ``mj_kinematics`` (site positions), ``mj_comPos`` (only with
    ``jacobian=True``: the tendon Jacobian needs it), ``mj_tendon``; read ``data.ten_length`` (and ``data.ten_J``). The
    raw arrays are copied in the loop and reordered/scattered once after it.

    Returns
    -------
    L : ndarray [N, 6] m
    J : ndarray [N, 6, 3] m/rad, only with ``jacobian=True``: dL/dq (+ sign, MuJoCo's ten_J)
        of each tendon w.r.t. (hip, knee, ankle).
    """
    mujoco = require("mujoco")
    q = as_angles(qpos)
    N = q.shape[0]
    qadr, dadr, tids = _indices(model)
    raw_L = np.empty((N, model.ntendon))
    raw_J = np.empty((N, np.asarray(data.ten_J).size)) if jacobian else None
    kin, com, ten = mujoco.mj_kinematics, mujoco.mj_comPos, mujoco.mj_tendon
    qpos_view, len_view, jac_view = data.qpos, data.ten_length, data.ten_J
    contiguous = np.array_equal(qadr, np.arange(3)) and model.nq == 3
    for n in range(N):
        if contiguous:
            qpos_view[:] = q[n]
        else:
            qpos_view[qadr] = q[n]
        kin(model, data)
        if jacobian:
            com(model, data)
        ten(model, data)
        raw_L[n] = len_view
        if raw_J is not None:               # jacobian
            raw_J[n] = jac_view
    L = raw_L[:, tids]
    if not jacobian:
        return L
    assert raw_J is not None
    jmap = _tendon_jacobian_map(model)
    dense = np.zeros((N, model.ntendon, model.nv))
    if len(jmap) == 2:
        dense[:, jmap[0], jmap[1]] = raw_J[:, : model.ntendon * model.nv]
    else:
        dense[:, jmap[0], jmap[1]] = raw_J[:, jmap[2]]
    return L, dense[:, tids][:, :, dadr]


def mujoco_moment_arms(model, data, qpos) -> np.ndarray:
    """Moment arms [N, 6] m in the model's sign, −ten_J about each muscle's spanned joint."""
    _, J = mujoco_path_lengths(model, data, qpos, jacobian=True)
    return -J[:, np.arange(6), MUSCLE_JOINT]


def mujoco_path_kinematics(model, data, qpos, qvel):
    """(lengths [N, 6] m, velocities [N, 6] m/s) by a plain loop, velocity = ten_J · qvel."""
    L, J = mujoco_path_lengths(model, data, qpos, jacobian=True)
    v = np.einsum("nij,nj->ni", J, as_angles(qvel))
    return L, v


class RolloutRunner:
    """Batched evaluation through ``mujoco.rollout``: one step from N initial states.

    Each initial state holds (qpos, qvel) of one sample; the ``tendonpos``/``tendonvel``
    sensors are computed in the step's forward pass, so ``sensordata[:, 0]`` is the lengths and
    velocities *at the initial state* (the integration that follows is discarded). A sequence of
    models (one per batch row, same sizes) lets one call cover subjects of different heights.
    Holds a ``mujoco.rollout.Rollout`` thread pool (``nthread`` > 1); use as a context manager
    or call :meth:`close`.
    """

    def __init__(self, nthread: int = 2):
        self._mujoco = require("mujoco")
        from mujoco import rollout
        self.nthread = max(1, int(nthread))
        self._pool = rollout.Rollout(nthread=self.nthread if self.nthread > 1 else 0)
        self._data = None
        self._layout = None
        self._first = None

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    def close(self):
        if self._pool is not None:
            self._pool.close()
            self._pool = None

    def __del__(self):  # pragma: no cover - best effort
        try:
            self.close()
        except Exception:
            pass

    def _state_layout(self, model):
        mj = self._mujoco
        spec = mj.mjtState.mjSTATE_FULLPHYSICS
        d = mj.MjData(model)
        d.qpos[:] = np.arange(1, model.nq + 1) * 1000.0
        d.qvel[:] = -np.arange(1, model.nv + 1) * 1000.0
        st = np.empty(mj.mj_stateSize(model, spec))
        mj.mj_getState(model, d, st, spec)
        qpos_i = [int(np.flatnonzero(st == (k + 1) * 1000.0)[0]) for k in range(model.nq)]
        qvel_i = [int(np.flatnonzero(st == -(k + 1) * 1000.0)[0]) for k in range(model.nv)]
        mj.mj_getState(model, mj.MjData(model), st, spec)  # defaults for every other field
        return st.copy(), np.array(qpos_i), np.array(qvel_i)

    def run(self, models, qpos, qvel):
        """Lengths and velocities [N, 6] for N samples; ``models`` is one MjModel or a list of N."""
        mj = self._mujoco
        if self._pool is None:
            raise RuntimeError("RolloutRunner is closed")
        q, u = as_angles(qpos), as_angles(qvel)
        first = models if not isinstance(models, (list, tuple)) else models[0]
        if self._layout is None:
            self._layout = self._state_layout(first)
            self._data = [mj.MjData(first) for _ in range(self.nthread)]
            sid = [mj.mj_name2id(first, mj.mjtObj.mjOBJ_SENSOR, f"{n}_{k}")
                   for k in ("length", "velocity") for n in MUSCLE_NAMES]
            self._sens = np.array([first.sensor_adr[s] for s in sid])
            self._idx = _indices(first)
        base, qpos_i, qvel_i = self._layout
        qadr, dadr, _ = self._idx
        state0 = np.tile(base, (q.shape[0], 1))
        state0[:, qpos_i[qadr]] = q
        state0[:, qvel_i[dadr]] = u
        data = self._data if self.nthread > 1 else self._data[0]
        _, sens = self._pool.rollout(models, data, state0, nstep=1)
        s = sens[:, 0, self._sens]
        return s[:, :6], s[:, 6:]


def mujoco_rollout_kinematics(models, qpos, qvel, nthread: int = 2):
    """One-off batched (lengths [N, 6], velocities [N, 6]); see :class:`RolloutRunner`."""
    with RolloutRunner(nthread=nthread) as runner:
        return runner.run(models, qpos, qvel)


__all__ = [
    "JOINT_AXES", "ACTUATORS", "GainFit", "MjcfBuild", "mckibben_gain_fit", "mckibben_gain_fits",
    "gait_contraction_span", "mjcf_build", "build_mjcf", "build_mujoco_model", "mujoco_path_lengths",
    "mujoco_moment_arms", "mujoco_path_kinematics", "RolloutRunner", "mujoco_rollout_kinematics",
]
