"""McKibben (fluidic muscle) force models, a small muscle catalogue, antagonistic-pair torque.

SI units throughout: lengths [m], forces [N], pressures [Pa] (gauge), angles [rad], torques [N·m].
Contraction κ = (l0 − l)/l0 is a fraction: κ > 0 shortening, κ < 0 stretch (model.md uses the
length change ε = −κ).

Models (see ``docs/model.md`` and ``docs/actuators.md``):

* Chou–Hannaford (k = 1) / Tondu–Lopez (k ≥ 1) static force
  F = (π D0² p / 4)·(a(1 − kκ)² − b), a = 3/tan²α0, b = 1/sin²α0.
* OpenSim ``McKibbenActuator``: F = p/(4πN²)·(3L² − B²). At k = 1 it is the same ideal model
  (see :func:`opensim_mckibben_parameters`); k > 1 maps onto it exactly with a shorter thread and
  a cord-length offset (:func:`opensim_tondu_lopez_parameters`).
* Antagonistic pair, source paper eq. 2: τ = k1(p1 − p2) + k2(p1² − p2²) + k3(p1 + p2)·θ, and the
  kinematic torque τ = Σ r_i F_i. For an ideal pair with constant moment arm eq. 2 is exact only
  to first order in θ (see :func:`ideal_pair_coefficients`).
"""
from __future__ import annotations

from dataclasses import dataclass
from types import ModuleType

import numpy as np
from scipy.optimize import brentq

from exodesign.errors import InputError
from exodesign.numba_cache import njit

numba: ModuleType | None
try:  # numba is a hard dependency; the fallback keeps the pure-numpy path usable while debugging
    import numba
except ImportError:  # pragma: no cover
    numba = None

__all__ = [
    "mckibben_force",
    "force_coefficients",
    "tondu_lopez_force",
    "zero_force_contraction",
    "max_force",
    "opensim_mckibben_parameters",
    "opensim_mckibben_force",
    "opensim_tondu_lopez_parameters",
    "fit_braid_angle_and_k",
    "MuscleSize",
    "CATALOGUE",
    "get_size",
    "pair_torque",
    "kinematic_torque",
    "fit_pair_torque",
    "ideal_pair_coefficients",
]

# Braid angle above which an inflated McKibben muscle lengthens instead of contracting:
# cos²α0 = 1/3 (Chou & Hannaford 1996; the ideal zero-force contraction vanishes there).
NEUTRAL_BRAID_ANGLE = float(np.arccos(1.0 / np.sqrt(3.0)))  # ≈ 0.9553 rad ≈ 54.74°


# --------------------------------------------------------------------------------------------
# validation helpers
# --------------------------------------------------------------------------------------------
def _arr(value, func: str, field: str) -> np.ndarray:
    try:
        out = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise InputError(f"actuators.{func}", field, "must be a number or an array of numbers")
    if not np.all(np.isfinite(out)):
        raise InputError(f"actuators.{func}", field, "must be finite (no NaN or inf)")
    return out


def _positive(value, func: str, field: str) -> np.ndarray:
    out = _arr(value, func, field)
    if np.any(out <= 0):
        raise InputError(f"actuators.{func}", field, f"must be > 0, got min {out.min():g}")
    return out


def _nonnegative(value, func: str, field: str) -> np.ndarray:
    out = _arr(value, func, field)
    if np.any(out < 0):
        raise InputError(f"actuators.{func}", field,
                         f"must be >= 0 (gauge pressure), got min {out.min():g}")
    return out


def _braid(value, func: str) -> np.ndarray:
    out = _arr(value, func, "braid_angle")
    if np.any((out <= 0) | (out >= NEUTRAL_BRAID_ANGLE)):
        raise InputError(f"actuators.{func}", "braid_angle",
                         "must be in (0, 0.9553) rad, i.e. (0°, 54.74°), radians expected "
                         f"(got {out.min():g}..{out.max():g})")
    return out


def _k(value, func: str) -> np.ndarray:
    out = _arr(value, func, "k")
    if np.any(out < 1):
        raise InputError(f"actuators.{func}", "k", f"Tondu–Lopez k must be >= 1, got {out.min():g}")
    return out


def _scalar(value, func: str, field: str) -> float:
    out = _arr(value, func, field)
    if out.ndim != 0:
        raise InputError(f"actuators.{func}", field, "must be a scalar")
    return float(out)


# --------------------------------------------------------------------------------------------
# static force
# --------------------------------------------------------------------------------------------
def _ab(braid_angle: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    # Chou & Hannaford 1996, "Measurement and modeling of McKibben pneumatic artificial muscles"
    a = 3.0 / np.tan(braid_angle) ** 2
    b = 1.0 / np.sin(braid_angle) ** 2
    return a, b


def force_coefficients(pressure, diameter, braid_angle):
    """(S·p, a, b) of the static force F = S·p·(a(1 − kκ)² − b), without input checks.

    S·p = π D0² p / 4 [N], a = 3/tan²α0, b = 1/sin²α0 [-] (Chou & Hannaford 1996); arrays
    broadcast. The arguments of :func:`tondu_lopez_force`.

    Parameters
    ----------
    pressure : array-like
        Gauge pressure p [Pa].
    diameter : array-like
        Diameter at rest D0 [m].
    braid_angle : array-like
        Braid angle at rest α0 [rad].
    """
    p, D, alpha = (np.asarray(v, dtype=np.float64) for v in (pressure, diameter, braid_angle))
    a, b = _ab(alpha)
    return np.pi * D * D * p / 4.0, a, b


#: numba's fast-math flags of every compiled kernel: only those that leave every finite result
#: bit for bit as IEEE arithmetic gives it (no reassociation, no fused multiply-add, no reciprocal
#: or function approximations), so a kernel gives the same numbers on every x86-64 or ARM CPU,
#: whatever its vector width, and equals its numpy counterpart exactly. (The kernels' cache key,
#: :func:`exodesign.numba_cache.code_key`, holds these flags: a change compiles them again.)
KERNEL_FASTMATH = frozenset({"nnan", "nsz"})


def _compiled_scalar(func):
    """numba-compile ``func`` (nopython, inlined into the kernel that calls it), if numba is there."""
    if numba is None:  # pragma: no cover
        return func
    return njit(fastmath=set(KERNEL_FASTMATH), nogil=True, inline="always")(func)


@_compiled_scalar
def tondu_lopez_force(kappa, area_p, a, b, k):
    """Static force [N] of one muscle at one contraction, for compiled kernels (scalars in and out).

    F = S·p·(a(1 − kκ)² − b), and 0 where that is negative (the muscle slack past κ0) or past
    κ = 1/k (the parabola's spurious second branch): the values of :func:`mckibben_force` with
    ``clip=True`` (up to the rounding of κ0), without its input checks.

    Parameters
    ----------
    kappa : float
        Contraction κ [-] (> 0 shortening).
    area_p, a, b : float
        S·p [N], a, b [-] from :func:`force_coefficients`.
    k : float
        Tondu–Lopez factor [-].
    """
    g = 1.0 - k * kappa
    f = area_p * (a * g * g - b)
    if f < 0.0 or g < 0.0:
        f = 0.0
    return f


def zero_force_contraction(braid_angle, k=1.0):
    """Contraction at which the ideal static force is zero.

    κ0 = (1 − 1/(√3 cos α0))/k (Chou–Hannaford for k = 1, Tondu–Lopez for k ≥ 1).

    Parameters
    ----------
    braid_angle : array-like
        Braid angle at rest α0 [rad], in (0, 54.74°).
    k : array-like, default 1.0
        Tondu–Lopez contraction factor [-], ≥ 1.

    Returns
    -------
    numpy.ndarray or float
        κ0 [-] (fraction of rest length), broadcast shape of the inputs.
    """
    alpha = _braid(braid_angle, "zero_force_contraction")
    k = _k(k, "zero_force_contraction")
    out = (1.0 - 1.0 / (np.sqrt(3.0) * np.cos(alpha))) / k
    return out[()] if out.ndim == 0 else out


def mckibben_force(contraction, pressure, diameter, braid_angle, k=1.0, clip=False):
    """Static McKibben force, Chou–Hannaford (k = 1) / Tondu–Lopez (k ≥ 1).

    F = (π D0² p / 4)·(a(1 − kκ)² − b), a = 3/tan²α0, b = 1/sin²α0. All inputs broadcast.

    The roots of the parabola are κ = (1 ∓ 1/(√3 cos α0))/k. Between them (κ0, the smaller,
    from :func:`zero_force_contraction`) the ideal model is negative: a real muscle goes slack
    and pulls with 0 N. Beyond the larger root, reachable below κ = 1 only if
    k > 1 + 1/(√3 cos α0), the model turns spuriously positive again. By default the raw model
    value is returned; ``clip=True`` returns 0 for every κ ≥ κ0.

    Parameters
    ----------
    contraction : array-like
        κ = (l0 − l)/l0 [-]; > 0 shortening, < 0 stretch; < 1. A stretch beyond
        1/cos α0 − 1 (braid strands straight) has no geometric meaning but is not rejected:
        the raw model value is returned, so infeasible designs can still be evaluated.
    pressure : array-like
        Gauge pressure p [Pa], ≥ 0.
    diameter : array-like
        Diameter at rest D0 [m], > 0.
    braid_angle : array-like
        Braid angle at rest α0 [rad], in (0, 54.74°).
    k : array-like, default 1.0
        Tondu–Lopez factor [-], ≥ 1.
    clip : bool, default False
        Return 0 instead of the raw model for κ ≥ κ0.

    Returns
    -------
    numpy.ndarray or float
        Tension F [N] (> 0 pulling), broadcast shape of the inputs.
    """
    f = "mckibben_force"
    kappa = _arr(contraction, f, "contraction")
    p = _nonnegative(pressure, f, "pressure")
    d = _positive(diameter, f, "diameter")
    alpha = _braid(braid_angle, f)
    k = _k(k, f)
    if np.any(kappa >= 1):
        raise InputError(f"actuators.{f}", "contraction",
                         "must be < 1 (a fraction of rest length, not percent)")
    a, b = _ab(alpha)
    force = (np.pi * d**2 * p / 4.0) * (a * (1.0 - k * kappa) ** 2 - b)
    if clip:
        kappa0 = (1.0 - 1.0 / (np.sqrt(3.0) * np.cos(alpha))) / k
        force = np.where(kappa < kappa0, np.maximum(force, 0.0), 0.0)
    return force[()] if force.ndim == 0 else force


def max_force(pressure, diameter, braid_angle, k=1.0, min_contraction=0.0):
    """Largest static force over contractions ≥ ``min_contraction``.

    The ideal force decreases with κ for κ < 1/k, so the maximum over [κ_min, κ0] is
    F(κ_min); κ_min = 0 (default) gives the force at rest length, κ_min = −s the force at a
    pretension (stretch) s.

    Parameters
    ----------
    pressure : array-like
        Gauge pressure p [Pa], ≥ 0.
    diameter : array-like
        Diameter at rest D0 [m].
    braid_angle : array-like
        Braid angle at rest α0 [rad].
    k : array-like, default 1.0
        Tondu–Lopez factor [-].
    min_contraction : array-like, default 0.0
        Smallest contraction κ_min [-] (negative for a stretch), must be < κ0.

    Returns
    -------
    numpy.ndarray or float
        F_max [N].
    """
    kappa0 = zero_force_contraction(braid_angle, k)
    kmin = _arr(min_contraction, "max_force", "min_contraction")
    if np.any(kmin >= kappa0):
        raise InputError("actuators.max_force", "min_contraction",
                         "must be below the zero-force contraction (no positive force above it)")
    return mckibben_force(kmin, pressure, diameter, braid_angle, k)


# --------------------------------------------------------------------------------------------
# OpenSim McKibbenActuator
# --------------------------------------------------------------------------------------------
def opensim_mckibben_parameters(rest_length, diameter, braid_angle):
    """Thread length and number of turns for OpenSim's ``McKibbenActuator``.

    One braid strand of length B wound N times: L = B cos α, D = B sin α/(πN). At rest
    (l0, D0, α0): B = l0/cos α0, N = B sin α0/(π D0) = l0 tan α0/(π D0).

    With these, OpenSim's F = p/(4πN²)·(3L² − B²) at L = l0(1 − κ) is identical to
    :func:`mckibben_force` with k = 1: 3 l0²/(4πN²) = (πD0²/4)·3/tan²α0 and
    B²/(4πN²) = (πD0²/4)/sin²α0. For k > 1 see :func:`opensim_tondu_lopez_parameters`
    (shorter thread plus a cord-length offset).

    Parameters
    ----------
    rest_length : array-like
        Muscle rest length l0 [m] (without tendon/cord).
    diameter : array-like
        Diameter at rest D0 [m].
    braid_angle : array-like
        Braid angle at rest α0 [rad].

    Returns
    -------
    thread_length : numpy.ndarray or float
        B [m] (OpenSim property ``thread_length``; set it, its default is 200).
    number_of_turns : numpy.ndarray or float
        N [-] (OpenSim property ``number_of_turns``).
    """
    f = "opensim_mckibben_parameters"
    l0 = _positive(rest_length, f, "rest_length")
    d = _positive(diameter, f, "diameter")
    alpha = _braid(braid_angle, f)
    thread = l0 / np.cos(alpha)
    turns = thread * np.sin(alpha) / (np.pi * d)
    thread, turns = np.broadcast_arrays(thread, turns)
    if thread.ndim == 0:
        return float(thread), float(turns)
    return thread.copy(), turns.copy()


def opensim_tondu_lopez_parameters(rest_length, diameter, braid_angle, k):
    """OpenSim ``McKibbenActuator`` parameters that reproduce Tondu–Lopez with k ≥ 1 exactly.

    (1 − kκ) = (l − l0(1 − 1/k))/(l0/k): a Tondu–Lopez muscle of rest length l0 is the ideal
    (k = 1) muscle of rest length l0/k in series with a rigid piece l0(1 − 1/k). So use
    :func:`opensim_mckibben_parameters` of l0/k and add the offset to OpenSim's ``cord_length``
    (cord_length = tendon length + cord_offset).

    Parameters
    ----------
    rest_length : array-like
        l0 [m].
    diameter : array-like
        D0 [m].
    braid_angle : array-like
        α0 [rad].
    k : array-like
        Tondu–Lopez factor [-], ≥ 1.

    Returns
    -------
    thread_length : numpy.ndarray or float
        B/k [m].
    number_of_turns : numpy.ndarray or float
        N/k [-].
    cord_offset : numpy.ndarray or float
        l0(1 − 1/k) [m], to add to the tendon length in ``cord_length``.
    """
    f = "opensim_tondu_lopez_parameters"
    l0 = _positive(rest_length, f, "rest_length")
    k = _k(k, f)
    thread, turns = opensim_mckibben_parameters(l0 / k, diameter, braid_angle)
    offset = np.broadcast_to(l0 * (1.0 - 1.0 / k), np.shape(thread))
    if offset.ndim == 0:
        return thread, turns, float(offset)
    return thread, turns, offset.copy()


def opensim_mckibben_force(muscle_length, pressure, thread_length, number_of_turns):
    """Force of OpenSim's ``McKibbenActuator``: F = p/(4πN²)·(3L² − B²).

    OpenSim (``McKibbenActuator::computeActuation``, opensim-core 4.x) takes
    L = path length − cord_length; pass that muscle length here. Inputs broadcast.

    Parameters
    ----------
    muscle_length : array-like
        L [m], > 0. Geometry needs L ≤ B (strands straight at L = B); like OpenSim, larger L
        is not rejected.
    pressure : array-like
        Gauge pressure p [Pa] (OpenSim's control value).
    thread_length : array-like
        Braid strand length B [m].
    number_of_turns : array-like
        N [-].

    Returns
    -------
    numpy.ndarray or float
        Tension F [N].
    """
    f = "opensim_mckibben_force"
    length = _positive(muscle_length, f, "muscle_length")
    p = _nonnegative(pressure, f, "pressure")
    b = _positive(thread_length, f, "thread_length")
    n = _positive(number_of_turns, f, "number_of_turns")
    force = p / (4.0 * np.pi * n**2) * (3.0 * length**2 - b**2)
    return force[()] if force.ndim == 0 else force


# --------------------------------------------------------------------------------------------
# identification of (α0, k) from measured points
# --------------------------------------------------------------------------------------------
def fit_braid_angle_and_k(diameter, pressure, contraction, force, zero_contraction):
    """Braid angle and Tondu–Lopez k through one loaded point and the zero-force contraction.

    Solves F(κ1; α0, k) = F1 and κ0(α0, k) = κ0,meas exactly: k = κ0,ideal(α0)/κ0,meas
    eliminates k, and the remaining equation in α0 is solved with ``scipy.optimize.brentq``
    after a scan of (0, 54.74°) that checks the root is unique.

    Parameters
    ----------
    diameter : float
        D0 [m].
    pressure : float
        Gauge pressure of the measurement p [Pa].
    contraction : float
        κ1 [-] of the loaded point.
    force : float
        F1 [N] measured at κ1, > 0.
    zero_contraction : float
        κ0,meas [-], where the measured force falls to 0 at the same pressure.

    Returns
    -------
    braid_angle : float
        α0 [rad].
    k : float
        Tondu–Lopez factor [-] (may come out < 1 for data the model cannot follow).
    """
    f = "fit_braid_angle_and_k"
    d = _scalar(_positive(diameter, f, "diameter"), f, "diameter")
    p = _scalar(_positive(pressure, f, "pressure"), f, "pressure")
    k1 = _scalar(contraction, f, "contraction")
    f1 = _scalar(_positive(force, f, "force"), f, "force")
    kz = _scalar(_positive(zero_contraction, f, "zero_contraction"), f, "zero_contraction")
    if not k1 < kz:
        raise InputError(f"actuators.{f}", "contraction", "must be below zero_contraction")
    area = np.pi * d**2 / 4.0

    def k_of(alpha):
        return (1.0 - 1.0 / (np.sqrt(3.0) * np.cos(alpha))) / kz

    def residual(alpha):
        a, b = _ab(np.asarray(alpha))
        return area * p * (a * (1.0 - k_of(alpha) * k1) ** 2 - b) - f1

    grid = np.linspace(1e-3, NEUTRAL_BRAID_ANGLE - 1e-6, 4001)
    r = residual(grid)
    roots = np.flatnonzero(np.sign(r[:-1]) * np.sign(r[1:]) < 0)
    if roots.size != 1:
        raise InputError(f"actuators.{f}", None,
                         f"expected one braid angle matching the points, found {roots.size}")
    i = int(roots[0])
    alpha = brentq(residual, grid[i], grid[i + 1], xtol=1e-15, rtol=4 * np.finfo(float).eps)
    return float(alpha), float(k_of(alpha))


# --------------------------------------------------------------------------------------------
# catalogue
# --------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class MuscleSize:
    """One fluidic-muscle size.

    Attributes
    ----------
    name : str
        Catalogue key, e.g. ``"20mm"``.
    diameter : float
        Nominal (inner) diameter D0 [m].
    braid_angle : float
        Model braid angle α0 [rad], identified from measurements (not a datasheet value).
    k : float
        Tondu–Lopez factor [-], identified with α0.
    max_contraction : float
        Largest usable contraction [-] (fraction of rest length).
    max_stretch : float
        Largest allowed pretension/stretch [-].
    max_force : float
        Nominal (datasheet) maximum force [N] at 6 bar.
    max_pressure : float
        Largest operating gauge pressure [Pa].
    efficient_contraction : float
        Contraction up to which the muscle works efficiently [-].
    source : str
        Where the numbers come from.
    """

    name: str
    diameter: float
    braid_angle: float
    k: float
    max_contraction: float
    max_stretch: float
    max_force: float
    max_pressure: float
    efficient_contraction: float = 0.15
    source: str = ""

    def force(self, contraction, pressure, clip=False):
        """Static force of this size, :func:`mckibben_force` [N]."""
        return mckibben_force(contraction, pressure, self.diameter, self.braid_angle, self.k,
                              clip=clip)

    @property
    def zero_force_contraction(self) -> float:
        """Model zero-force contraction κ0 [-] (pressure independent in the model)."""
        return float(zero_force_contraction(self.braid_angle, self.k))


_BAR = 1.0e5  # [Pa]

# Fitted once with fit_braid_angle_and_k (scipy brentq, exact two-point solution, residuals
# ≤ 1e-12 N and 1e-16 in contraction) on measurements of Martens & Boblan 2017:
#   DMSP-20-300 at 600 kPa: 1460 N at 1.3 % contraction, 0 N at 26 %.
_ALPHA_20 = 0.4353596815057975  # [rad] = 24.944°
_K_20 = 1.3971267461710248  # [-]
#   DMSP-10-250 at 650 kPa: 543 N at 0 % contraction, 0 N at 20.8 %.
#   (κ1 = 0: α0 in closed form, cos²α0 = (F/(S p) + 1)/(F/(S p) + 3), k = κ0,ideal/0.208.)
_ALPHA_10 = 0.39300892150853367  # [rad] = 22.518°
_K_10 = 1.8028861991763259  # [-]

# Festo DMSP/MAS limits (Festo fluidic muscle datasheet and FluidSIM library): stroke ≈ 25 % of
# nominal length; stretch 3 % (10 mm) / 4 % (20 mm) / 5 % (40 mm) (datasheet, as recalled;
# FluidSIM library: ≤ 5 %); efficient ≤ 15 % contraction; nominal force 630 / 1500 / 6000 N at
# 6 bar; 0–8 bar (10 mm), 0–6 bar (20/40 mm).
CATALOGUE: dict[str, MuscleSize] = {
    "10mm": MuscleSize(
        name="10mm", diameter=0.010, braid_angle=_ALPHA_10, k=_K_10,
        max_contraction=0.25, max_stretch=0.03, max_force=630.0, max_pressure=8.0 * _BAR,
        efficient_contraction=0.15,
        source="Festo DMSP-10 limits (Festo datasheet); alpha0, k fitted to Martens & Boblan 2017 "
               "DMSP-10-250 at 650 kPa (543 N at 0 %, 0 N at 20.8 %)"),
    "20mm": MuscleSize(
        name="20mm", diameter=0.020, braid_angle=_ALPHA_20, k=_K_20,
        max_contraction=0.25, max_stretch=0.04, max_force=1500.0, max_pressure=6.0 * _BAR,
        efficient_contraction=0.15,
        source="Festo DMSP-20 limits (Festo datasheet); alpha0, k fitted to Martens & Boblan 2017 "
               "DMSP-20-300 at 600 kPa (1460 N at 1.3 %, 0 N at 26 %)"),
    # No measured point for 40 mm: same braid construction assumed, so the 20 mm alpha0 and k
    # with D0 = 40 mm (force scales with D0²). Model at 6 bar, rest length: 6216 N vs nominal
    # 6000 N (+3.6 %, the same ratio as 20 mm: 1554 N vs 1500 N); the 10 mm fit would give
    # 8020 N (+34 %).
    "40mm": MuscleSize(
        name="40mm", diameter=0.040, braid_angle=_ALPHA_20, k=_K_20,
        max_contraction=0.25, max_stretch=0.05, max_force=6000.0, max_pressure=6.0 * _BAR,
        efficient_contraction=0.15,
        source="Festo DMSP-40 limits (Festo datasheet); alpha0, k assumed equal to the 20 mm fit "
               "(no measured point)"),
}


def get_size(name: str) -> MuscleSize:
    """Catalogue entry by name (``"10mm"``, ``"20mm"``, ``"40mm"``; case and spaces ignored).

    Raises
    ------
    InputError
        Unknown name; the message lists the valid ones.
    """
    key = str(name).strip().lower().replace(" ", "")
    try:
        return CATALOGUE[key]
    except KeyError:
        raise InputError("muscle catalogue", "size",
                         f"unknown muscle size {name!r}; valid: {', '.join(CATALOGUE)}") from None


# --------------------------------------------------------------------------------------------
# antagonistic pair
# --------------------------------------------------------------------------------------------
def pair_torque(p1, p2, theta, k1, k2, k3, k4=0.0):
    """Torque of an antagonistic pair, source paper eq. 2.

    τ = k1(p1 − p2) + k2(p1² − p2²) + k3(p1 + p2)·θ [+ k4(p1 − p2)·θ²]. The k4 term is not in
    the paper; it is what the ideal model adds (see :func:`ideal_pair_coefficients`). Inputs
    broadcast.

    Parameters
    ----------
    p1, p2 : array-like
        Gauge pressures of the agonist (muscle 1, positive torque) and antagonist [Pa].
    theta : array-like
        Joint angle θ [rad].
    k1 : float
        [N·m/Pa].
    k2 : float
        [N·m/Pa²].
    k3 : float
        [N·m/(Pa·rad)] (negative: a restoring stiffness).
    k4 : float, default 0.0
        [N·m/(Pa·rad²)].

    Returns
    -------
    numpy.ndarray or float
        τ [N·m].
    """
    f = "pair_torque"
    p1 = _arr(p1, f, "p1")
    p2 = _arr(p2, f, "p2")
    th = _arr(theta, f, "theta")
    k1, k2, k3, k4 = (_arr(c, f, n) for c, n in ((k1, "k1"), (k2, "k2"), (k3, "k3"), (k4, "k4")))
    dp = p1 - p2
    tau = k1 * dp + k2 * (p1**2 - p2**2) + k3 * (p1 + p2) * th + k4 * dp * th**2
    return tau[()] if tau.ndim == 0 else tau


def kinematic_torque(moment_arms, forces):
    """Joint torque from muscle tensions, τ = Σ r_i F_i.

    Parameters
    ----------
    moment_arms : array-like, [..., n]
        r_i = −∂L_i/∂q [m] (OpenSim's sign).
    forces : array-like, [..., n]
        Tensions F_i [N] (≥ 0 for a real muscle; not enforced).

    Returns
    -------
    numpy.ndarray or float, [...]
        τ [N·m], broadcast over the leading axes.
    """
    f = "kinematic_torque"
    r = _arr(moment_arms, f, "moment_arms")
    F = _arr(forces, f, "forces")
    if r.ndim == 0 or F.ndim == 0:
        raise InputError(f"actuators.{f}", None, "need arrays with a last axis of muscles [..., n]")
    if r.shape[-1] != F.shape[-1]:
        raise InputError(f"actuators.{f}", "forces",
                         f"last axis {F.shape[-1]} muscles, moment_arms has {r.shape[-1]}")
    try:
        tau = np.einsum("...i,...i->...", r, F)
    except ValueError as exc:
        raise InputError(f"actuators.{f}", None, f"shapes do not broadcast: {exc}") from None
    return tau[()] if np.ndim(tau) == 0 else tau


def fit_pair_torque(p1, p2, theta, tau, *, angle_squared=False):
    """Identify eq. 2's k1, k2, k3 by linear least squares (``numpy.linalg.lstsq``).

    Columns are scaled to unit norm before solving (p² ≈ 1e10 Pa² next to p ≈ 1e5 Pa).

    Parameters
    ----------
    p1, p2 : array-like
        Pressures [Pa].
    theta : array-like
        Joint angle [rad].
    tau : array-like
        Measured torque [N·m]. All four broadcast to one set of samples.
    angle_squared : bool, default False
        Also fit k4 of the (p1 − p2)θ² term the ideal model has (see
        :func:`ideal_pair_coefficients`).

    Returns
    -------
    tuple of float
        (k1, k2, k3), or (k1, k2, k3, k4) with ``angle_squared=True``; units as in
        :func:`pair_torque`.
    """
    f = "fit_pair_torque"
    arrays = [_arr(x, f, n) for x, n in ((p1, "p1"), (p2, "p2"), (theta, "theta"), (tau, "tau"))]
    try:
        p1, p2, th, tau = (x.ravel() for x in np.broadcast_arrays(*arrays))
    except ValueError as exc:
        raise InputError(f"actuators.{f}", None, f"shapes do not broadcast: {exc}") from None
    cols = [p1 - p2, p1**2 - p2**2, (p1 + p2) * th]
    if angle_squared:
        cols.append((p1 - p2) * th**2)
    A = np.column_stack(cols)
    scale = np.linalg.norm(A, axis=0)
    if A.shape[0] < A.shape[1] or np.any(scale == 0):
        raise InputError(f"actuators.{f}", None,
                         f"need >= {A.shape[1]} samples with p1 != p2 and theta != 0")
    coef, _, rank, _ = np.linalg.lstsq(A / scale, tau, rcond=None)
    if rank < A.shape[1]:
        raise InputError(f"actuators.{f}", None,
                         "rank-deficient samples: vary p1, p2 and theta independently")
    return tuple(float(c) for c in coef / scale)


def ideal_pair_coefficients(moment_arm, rest_length, diameter, braid_angle, k=1.0,
                            initial_contraction=0.0):
    """Exact torque coefficients of an ideal antagonistic pair with constant moment arm.

    Two equal muscles (l0, D0, α0, k), both at contraction κi when θ = 0, on a pulley or
    constant moment arm r: muscle 1 (r1 = +r) has κ1 = κi + rθ/l0, muscle 2 (r2 = −r)
    κ2 = κi − rθ/l0. With S = πD0²/4, a = 3/tan²α0, b = 1/sin²α0, u = 1 − kκi, c = kr/l0,
    F_j = S p_j (a(u ∓ cθ)² − b) and τ = r F1 − r F2 give exactly

        τ = rS(au² − b)(p1 − p2) − 2rSauc (p1 + p2)θ + rSac² (p1 − p2)θ²,

    i.e. k1 = rS(au² − b), k2 = 0, k3 = −2rSauc = −2aSkr²u/l0, k4 = rSac² = aSk²r³/l0².
    So eq. 2 holds only to first order in θ: the model is linear in each pressure (k2 = 0)
    and leaves a (p1 − p2)θ² term, |k4θ²(p1 − p2)| / |k3θ(p1 + p2)| ≤ krθ/(2l0u). With unequal
    κi the constant term is not ∝ (p1 − p2) and eq. 2's form breaks at order θ⁰.

    Parameters
    ----------
    moment_arm : float
        r [m], > 0.
    rest_length : float
        l0 [m].
    diameter : float
        D0 [m].
    braid_angle : float
        α0 [rad].
    k : float, default 1.0
        Tondu–Lopez factor [-].
    initial_contraction : float, default 0.0
        κi of both muscles at θ = 0 [-].

    Returns
    -------
    tuple of float
        (k1 [N·m/Pa], k2 [N·m/Pa²], k3 [N·m/(Pa·rad)], k4 [N·m/(Pa·rad²)]).
    """
    f = "ideal_pair_coefficients"
    r = _scalar(_positive(moment_arm, f, "moment_arm"), f, "moment_arm")
    l0 = _scalar(_positive(rest_length, f, "rest_length"), f, "rest_length")
    d = _scalar(_positive(diameter, f, "diameter"), f, "diameter")
    alpha = _scalar(_braid(braid_angle, f), f, "braid_angle")
    kk = _scalar(_k(k, f), f, "k")
    ki = _scalar(initial_contraction, f, "initial_contraction")
    a, b = (float(x) for x in _ab(np.asarray(alpha)))
    s = np.pi * d**2 / 4.0
    u = 1.0 - kk * ki
    c = kk * r / l0
    return (r * s * (a * u**2 - b), 0.0, -2.0 * r * s * a * u * c, r * s * a * c**2)
