"""Fitting and machining tolerances of a design's attachment points (pure, vectorised, no I/O).

For every attachment coordinate — ``along`` or ``offset`` of one path point (origin, via points,
insertion) of one muscle — moved alone, every other coordinate at its nominal value: how far it
may decrease (``tolerance_minus_m``) and increase (``tolerance_plus_m``) before some wearer of
some gait reaches a McKibben limit with that muscle, and how fast the limit margins change with
the coordinate at nominal.

Margins, per wearer, of the muscle that owns the point, in fractions of its rest length l0:

* contraction  κ_max − κ_worst (κ_worst the largest contraction over the cycle);
* stretch      s_max − ε_worst (ε_worst the largest elongation over the cycle);
* tendon       l*/l0 (a negative tendon cannot be fitted).

A limit is reached where the smallest margin over wearers drops below −``LIMIT_TOLERANCE``
(the rounding allowance ``within_limits`` uses). A point belongs to one muscle, so only that
muscle's margins change with it; a muscle that breaks a limit at nominal gets tolerance 0 on
its own rows, other muscles' rows are not affected by it. Catalogue limits given as NaN are not
checked (margin +inf); the tendon is always checked.

Tendon assumptions (``tendon=``):

* ``"refit"`` — the tendon is set on the displaced geometry by the design's own rule: for a
  ``standing`` design each wearer's l* = L(0) − l0·(1 + ε0) in the standing pose of the displaced
  geometry, as a fitter does at each donning (what ``kinematics.peaks`` of the displaced Design
  gives). A displacement that changes the path by the same amount at every pose is absorbed.
* ``"keep"`` — each wearer keeps the tendon computed for the nominal geometry (the cuff slipped
  after the tendon was set).
* A ``fixed``-tendon design keeps its nominal tendon lengths
  (``kinematics.design_tendon_lengths(design)``) in both cases: the one tendon is a part cut once. (For a fixed design whose ``tendon_length`` is None,
  ``peaks`` of a displaced Design would recompute it from the displaced reference-height
  standing pose; this module does not.)

Method: the margins come from the exact closed-form peak kernel (``kinematics.peaks``). The
``DesignBatch`` arrays are linear in each attachment coordinate, so a displaced design is the
nominal batch plus t times that coordinate's unit direction in the arrays (the batch
``DesignBatch.from_designs`` builds for the displaced Design, without building Designs). All
coordinates × a grid t ∈ [−search_m, search_m] (``grid_m`` spacing) go through ``peaks`` as one
batch; on each side the first grid interval where the smallest margin goes negative is bisected
down to ``resolution_m``, every bisection step one ``peaks`` call on the midpoints of all
coordinates. The tolerance reported is the inner end of the final interval (margins still ≥ 0
there, the limit less than ``resolution_m`` beyond). A margin that dips below zero and recovers
inside one grid interval is missed (margins are smooth in the coordinate, with kinks where the
worst wearer or sample changes; ``grid_m`` is small against their curvature). Offsets are not
clipped at zero: the table is about small errors.

Derivatives: central difference of the smallest margin over wearers with steps
±``DERIVATIVE_STEP_M`` (1e-6 m) on the same kernel, in fractions of l0 per mm; where the worst
wearer changes at nominal it is the mean of the two one-sided slopes.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, replace
from typing import Any, cast

import numpy as np
import pandas as pd

from .evaluation import muscle_limits
from .geometry import MUSCLE_NAMES, Design
from .kinematics import DesignBatch, peaks, prepare_gait
from .sizing import LIMIT_TOLERANCE

#: Step of the central difference for the margin derivatives [m].
DERIVATIVE_STEP_M = 1e-6
#: Default spacing of the search grid [m].
GRID_M = 5e-4
#: Default largest displacement [m] searched on each side of a coordinate.
SEARCH_M = 0.03
#: Limit kinds, in the order of the margin arrays' last axis.
LIMIT_KINDS = ("contraction", "stretch", "negative tendon")
TENDON_ASSUMPTIONS = ("refit", "keep")
COORDINATES = ("along", "offset")
_ARRAYS = ("prox_scaled", "prox_fixed", "dist_scaled", "dist_fixed")
#: Probe step for the unit directions [m]: a power of two, so the differences are exact.
_PROBE_M = 0.0625


@dataclass(frozen=True)
class _Coordinate:
    muscle: int         # 0-based
    point: int          # index in Muscle.points
    label: str          # "origin", "via0", ..., "insertion"
    segment: str
    coordinate: str     # "along" | "offset"
    scaling: str        # "height" | "fixed"
    nominal: float      # [m] at the reference height


def _point_label(m, k: int) -> str:
    """Same labels as ``optimize.space._point_label``."""
    n = len(m.points)
    return "origin" if k == 0 else ("insertion" if k == n - 1 else f"via{k - 1}")


def _coordinates(design: Design) -> list[_Coordinate]:
    out = []
    for i, m in enumerate(design.muscles):
        for k, p in enumerate(m.points):
            for c in COORDINATES:
                out.append(_Coordinate(i, k, _point_label(m, k), p.segment, c,
                                       getattr(p, f"{c}_scaling"), float(getattr(p, c))))
    return out


def _moved(design: Design, c: _Coordinate, value: float) -> Design:
    """``design`` with coordinate ``c`` set to ``value`` [m] (that muscle's point only)."""
    m = design.muscles[c.muscle]
    pts = list(m.points)
    upd: dict[str, Any] = {c.coordinate: value}
    pts[c.point] = replace(pts[c.point], **upd)
    m2 = replace(m, origin=pts[0], via=tuple(pts[1:-1]), insertion=pts[-1])
    return replace(design, muscles=design.muscles[:c.muscle] + (m2,) + design.muscles[c.muscle + 1:])


def _directions(design: Design, coords) -> tuple[DesignBatch, dict]:
    """(nominal batch (B = 1), unit directions {array name: [C, 6, N, 2]}) of each coordinate."""
    steps = np.array([-_PROBE_M if c.nominal > 0 else _PROBE_M for c in coords])
    batch = DesignBatch.from_designs([design] + [_moved(design, c, c.nominal + s) for c, s in zip(coords, steps)])
    dirs = {}
    for name in _ARRAYS:
        a = getattr(batch, name)
        d = (a[1:] - a[:1]) / steps[:, None, None, None]
        r = np.rint(d)
        if np.abs(d - r).max(initial=0.0) > 1e-6:  # pragma: no cover - the arrays are ±coordinate
            raise AssertionError("DesignBatch arrays are not linear in the attachment coordinates")
        dirs[name] = r
    ps, pf, ds, df = (getattr(batch, f)[:1] for f in _ARRAYS)
    nominal = DesignBatch(ps, pf, ds, df,
                          pelvic_tilt=batch.pelvic_tilt[:1], reference_height=batch.reference_height[:1],
                          rest_length=batch.rest_length[:1], tendon_length=batch.tendon_length[:1],
                          standing_length_change=(None if batch.standing_length_change is None
                                                  else batch.standing_length_change[:1]))
    return nominal, dirs


def _displaced(nominal: DesignBatch, dirs: dict, rows: np.ndarray, t: np.ndarray) -> DesignBatch:
    """Batch [B = len(rows)]: coordinate ``rows[b]`` displaced by ``t[b]`` [m]."""
    B = len(rows)
    tt = np.asarray(t, float)[:, None, None, None]
    ps, pf, ds, df = [np.ascontiguousarray(getattr(nominal, f)[0][None] + tt * dirs[f][rows]) for f in _ARRAYS]
    rep = lambda a: np.ascontiguousarray(np.repeat(a, B, axis=0))  # noqa: E731
    slc = nominal.standing_length_change
    return DesignBatch(ps, pf, ds, df, pelvic_tilt=rep(nominal.pelvic_tilt), reference_height=rep(nominal.reference_height),
                       rest_length=rep(nominal.rest_length), tendon_length=rep(nominal.tendon_length),
                       standing_length_change=None if slc is None else rep(slc))


@dataclass(frozen=True)
class _Gait:
    name: str
    prep: object                 # PreparedGait
    subject_ids: list
    keep_tendon: np.ndarray | None   # [S, 6] m, nominal tendons ("keep"), or None


def _margins(batch: DesignBatch, muscle: np.ndarray, gaits, kmax, smax) -> np.ndarray:
    """Margins [B, S_all, 3] (contraction, stretch, tendon; fractions of l0) of muscle[b] of design b,
    wearers of all gaits stacked."""
    B = batch.n_designs
    b = np.arange(B)
    l0 = batch.rest_length[b, muscle][:, None]                       # [B, 1]
    out = []
    for g in gaits:
        pk = peaks(batch, g.prep)
        lmin = pk.path_length_min[b, :, muscle]                       # [B, S]
        lmax = pk.path_length_max[b, :, muscle]
        lt = pk.tendon_length[b, :, muscle] if g.keep_tendon is None else g.keep_tendon[:, muscle].T
        kc = kmax[muscle][:, None] - (l0 - (lmin - lt)) / l0
        ks = smax[muscle][:, None] - ((lmax - lt) - l0) / l0
        out.append(np.stack([kc, ks, lt / l0], axis=-1))
    m = np.concatenate(out, axis=1)
    return np.where(np.isnan(m), np.inf, m)


def _gaitsets(gaitsets) -> dict:
    if hasattr(gaitsets, "angles") and hasattr(gaitsets, "gait"):
        return {gaitsets.gait: gaitsets}
    gs = dict(gaitsets)
    if not gs:
        raise ValueError("gaitsets: need at least one GaitSet")
    return gs


def fit_tolerances(design: Design, gaitsets, *, max_contraction=None, max_stretch=None, tendon: str = "refit",
                   search_m: float = SEARCH_M, resolution_m: float = 1e-5, grid_m: float = GRID_M) -> pd.DataFrame:
    """How far each attachment coordinate may be off, alone, before a wearer reaches a limit.

    Parameters
    ----------
    design : Design
    gaitsets : dict gait name → GaitSet, or one GaitSet
    max_contraction, max_stretch : array_like [6] fractions, or None (``muscle_limits(design)``)
    tendon : {"refit", "keep"}
        Tendon of the displaced geometry (module docstring).
    search_m : float [m]
        Largest displacement searched on each side.
    resolution_m : float [m]
        Width of the final bisection interval.
    grid_m : float [m]
        Spacing of the search grid (rounded down to divide ``search_m``).

    Returns
    -------
    DataFrame, one row per (muscle, point, coordinate) in design order: muscle, point, segment,
    coordinate, scaling, nominal_m, tolerance_minus_m, tolerance_plus_m, tolerance_m (≥ 0 [m];
    inf: no limit within ``search_m``; 0: the muscle breaks a limit at nominal), limit_minus,
    limit_plus ("<muscle> <kind> (<subject>, <gait>)" reached first, or None), contraction_margin,
    stretch_margin, tendon_margin (smallest over wearers at nominal, fractions of l0),
    d_contraction_margin_per_mm, d_stretch_margin_per_mm, d_tendon_margin_per_mm (fractions of l0
    per mm). ``attrs`` holds tendon, search_m, resolution_m, grid_m, derivative_step_m.
    """
    if tendon not in TENDON_ASSUMPTIONS:
        raise ValueError(f"tendon must be one of {TENDON_ASSUMPTIONS}, got {tendon!r}")
    if not (search_m > 0 and resolution_m > 0 and grid_m > 0):
        raise ValueError("search_m, resolution_m and grid_m must be > 0 [m]")
    lim = muscle_limits(design)
    kmax = np.asarray(lim["max_contraction"] if max_contraction is None else max_contraction, float)
    smax = np.asarray(lim["max_stretch"] if max_stretch is None else max_stretch, float)
    if kmax.shape != (6,) or smax.shape != (6,):
        raise ValueError("max_contraction and max_stretch must be [6] fractions")

    coords = _coordinates(design)
    C = len(coords)
    own = np.array([c.muscle for c in coords])
    nominal, dirs = _directions(design, coords)
    gaits = []
    for name, gs in _gaitsets(gaitsets).items():
        prep = prepare_gait(gs)
        keep = peaks(nominal, prep).tendon_length[0] if tendon == "keep" else None
        gaits.append(_Gait(name, prep, list(gs.subject_ids), keep))
    wearers = [(sid, g.name) for g in gaits for sid in g.subject_ids]

    def margins(rows, t):
        return _margins(_displaced(nominal, dirs, rows, t), own[rows], gaits, kmax, smax)

    eps = LIMIT_TOLERANCE
    # ---- grid over ±search_m, all coordinates in one batch ----------------------------------
    K = max(1, math.ceil(search_m / grid_m - 1e-9))
    grid = np.linspace(-search_m, search_m, 2 * K + 1)
    dist = grid[K + 1:]                                                   # [K] > 0
    m_grid = margins(np.repeat(np.arange(C), 2 * K + 1), np.tile(grid, C))
    g = m_grid.min(axis=(1, 2)).reshape(C, 2 * K + 1)
    m0 = m_grid.reshape(C, 2 * K + 1, *m_grid.shape[1:])[:, K]            # [C, S, 3]
    broken = g[:, K] < -eps

    # ---- first failing interval on each side (0: minus, 1: plus), then bisection --------------
    sides = np.stack([g[:, K - 1::-1], g[:, K + 1:]], axis=1)             # [C, 2, K] by distance
    fail = sides < -eps
    found = fail.any(axis=2) & ~broken[:, None]                           # [C, 2]
    first = fail.argmax(axis=2)
    hi = dist[first]
    lo = np.where(first > 0, dist[np.maximum(first - 1, 0)], 0.0)
    ci, si = np.nonzero(found)
    sign = np.where(si == 0, -1.0, 1.0)
    n_steps = max(0, math.ceil(math.log2((search_m / K) / resolution_m)))
    lo_a, hi_a = lo[ci, si], hi[ci, si]
    for _ in range(n_steps if len(ci) else 0):
        mid = 0.5 * (lo_a + hi_a)
        bad = margins(ci, sign * mid).min(axis=(1, 2)) < -eps
        hi_a = np.where(bad, mid, hi_a)
        lo_a = np.where(bad, lo_a, mid)

    # ---- one batch: the failing ends (for the labels), then ±h for the derivatives -----------
    h = DERIVATIVE_STEP_M
    rows = np.concatenate([ci, np.arange(C), np.arange(C)])
    t = np.concatenate([sign * hi_a, np.full(C, h), np.full(C, -h)])
    m_end = margins(rows, t)
    n = len(ci)
    w_plus, w_minus = m_end[n:n + C].min(axis=1), m_end[n + C:].min(axis=1)   # [C, 3]
    with np.errstate(invalid="ignore"):
        deriv = (w_plus - w_minus) / (2.0 * h) * 1e-3                          # per mm

    def label(mm, muscle):           # mm [S, 3]: the limit and wearer with the smallest margin
        k, s = np.unravel_index(np.argmin(mm.T), mm.T.shape)
        sid, gname = wearers[s]
        return f"{MUSCLE_NAMES[muscle]} {LIMIT_KINDS[k]} ({sid}, {gname})"

    tol = np.full((C, 2), np.inf)
    labels = np.full((C, 2), None, dtype=object)
    tol[ci, si] = lo_a
    for j, (c, s) in enumerate(zip(ci, si)):
        labels[c, s] = label(m_end[j], own[c])
    for c in np.flatnonzero(broken):
        tol[c] = 0.0
        labels[c] = label(m0[c], own[c])
    w0 = m0.min(axis=1)
    table = pd.DataFrame({
        "muscle": [MUSCLE_NAMES[c.muscle] for c in coords],
        "point": [c.label for c in coords],
        "segment": [c.segment for c in coords],
        "coordinate": [c.coordinate for c in coords],
        "scaling": [c.scaling for c in coords],
        "nominal_m": [c.nominal for c in coords],
        "tolerance_minus_m": tol[:, 0],
        "tolerance_plus_m": tol[:, 1],
        "tolerance_m": tol.min(axis=1),
        "limit_minus": pd.Series(labels[:, 0], dtype=object),
        "limit_plus": pd.Series(labels[:, 1], dtype=object),
        "contraction_margin": w0[:, 0],
        "stretch_margin": w0[:, 1],
        "tendon_margin": w0[:, 2],
        "d_contraction_margin_per_mm": deriv[:, 0],
        "d_stretch_margin_per_mm": deriv[:, 1],
        "d_tendon_margin_per_mm": deriv[:, 2],
    })
    table.attrs.update(tendon=tendon, design_tendon=design.tendon, search_m=float(search_m),
                       resolution_m=float(resolution_m), grid_m=float(search_m / K),
                       derivative_step_m=DERIVATIVE_STEP_M)
    return table


def smallest_first(table: pd.DataFrame) -> pd.DataFrame:
    """The rows of :func:`fit_tolerances`' table, smallest tolerance first (then the smaller − and
    + tolerance; a stable order for ties). Keeps ``attrs``."""
    return table.sort_values(["tolerance_m", "tolerance_minus_m", "tolerance_plus_m"], kind="mergesort")


def tolerance_markdown(table: pd.DataFrame, digits: int = 1) -> str:
    """Markdown table of ``fit_tolerances`` in millimetres, smallest tolerance first.

    Tolerances beyond the search are shown as "> search" (``table.attrs["search_m"]``) or "∞";
    derivatives in % of rest length per mm.
    """
    search = table.attrs.get("search_m")

    def mm(v):
        if np.isinf(v):
            return f"> {search * 1e3:.{digits}f}" if search else "∞"
        return f"{v * 1e3:.{digits}f}"

    def text(v):
        return v if isinstance(v, str) else "—"

    def pct(v):
        return "—" if not np.isfinite(v) else f"{100.0 * v:.3g}"

    t = smallest_first(table)
    head = ("| muscle | point | segment | coordinate | nominal (mm) | − tolerance (mm) | + tolerance (mm) "
            "| first limit − | first limit + | d contraction margin (% l0/mm) | d stretch margin (% l0/mm) |")
    lines = [head, "|" + "---|" * 11]
    for r in t.itertuples(index=False):
        lines.append(
            f"| {r.muscle} | {r.point} | {r.segment} | {r.coordinate} | {cast(float, r.nominal_m) * 1e3:.{digits}f} "
            f"| {mm(r.tolerance_minus_m)} | {mm(r.tolerance_plus_m)} | {text(r.limit_minus)} | {text(r.limit_plus)} "
            f"| {pct(r.d_contraction_margin_per_mm)} | {pct(r.d_stretch_margin_per_mm)} |")
    return "\n".join(lines) + "\n"
