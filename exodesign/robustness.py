"""Fitting errors: attachment slip, pelvic tilt and segment proportions, drawn once per study.

A real exoskeleton is never worn exactly as designed: cuffs on soft tissue sit 1–2 cm off and move
during gait, the pelvis of a wearer is not tilted by the design's αp, and thighs and shanks are not
exactly 0.245 H and 0.246 H long. A *draw* is one such fitting error, applied to a design:

* every attachment point displaced along and across its segment by (δ_along, δ_offset) [m], uniform
  within ±``attachment_m`` — each point on its own (``per_point``), or every point of one segment
  by the same amount (``per_cuff``: the pelvis belt, the thigh cuff, the shank cuff, the foot plate);
* the pelvic tilt changed by δα [rad], uniform within ±``pelvic_tilt_rad``;
* thigh and shank lengths multiplied by (1 + ε_T), (1 + ε_S), normal with SD ``segment_scale_sd``
  (clipped at ±3 SD): the attachments stay where the design puts them from their segment's
  proximal joint, so the distal joint moves.

The D draws come from one scrambled Sobol sequence (``scipy.stats.qmc.Sobol``, seeded) and are
reused for every design of a study (common random numbers: designs are compared on the same
draws; the same seed gives the same draws). :func:`displace` turns a batch of B designs into a batch
of B·D displaced designs (design-major: row b·D + d), which the fused kernel evaluates in one call;
:func:`fit_shares` says, per design and wearer, in which share of the draws every muscle stays
inside its McKibben limits.

Shapes: B designs, D draws, S wearers, 6 muscles.
"""
from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np
from scipy.stats import norm, qmc

from .anthropometry import HEIGHT_RATIOS
from .geometry import SEGMENTS, Design, muscle_segments
from .kinematics import DesignBatch, peaks
from .sizing import LIMIT_TOLERANCE, draws_left_out

__all__ = ["FitDraws", "PointMap", "point_map", "draw_fit_errors", "displace", "draw_path_lengths", "fit_shares",
           "FitShares"]

#: Largest |ε| of a segment-length draw, in SDs (a normal draw from a Sobol point is clipped here).
SCALE_CLIP_SD = 3.0


@dataclass(frozen=True)
class PointMap:
    """Where each attachment point of a design's muscles sits in a DesignBatch.

    Attributes
    ----------
    entries : list of (muscle, point, chain, idx, segment)
        ``chain`` "prox" | "dist", ``idx`` the chain entries that hold the point (padding repeats
        a chain's end point), ``segment`` the point's segment.
    n_prox, n_dist : chain lengths of the batch
    """

    entries: tuple
    n_prox: int
    n_dist: int

    @property
    def n_points(self) -> int:
        return len(self.entries)


def point_map(design: Design) -> PointMap:
    """The :class:`PointMap` of a design's batch layout (every design of a design space shares it)."""
    bb = DesignBatch.from_designs([design])
    n_p, n_d = bb.prox_scaled.shape[2], bb.dist_scaled.shape[2]
    out = []
    for i, m in enumerate(design.muscles):
        prox_seg, _ = muscle_segments(i)
        n_prox = sum(p.segment == prox_seg for p in m.points)
        n_dist = len(m.points) - n_prox
        for k, p in enumerate(m.points):
            if k < n_prox:
                pad = n_p - n_prox
                out.append((i, k, "prox", tuple(range(0, pad + 1)) if k == 0 else (pad + k,), p.segment))
            else:
                j = k - n_prox
                out.append((i, k, "dist", tuple(range(j, n_d)) if j == n_dist - 1 else (j,), p.segment))
    return PointMap(tuple(out), n_p, n_d)


def _local_axes(segment: str) -> tuple[tuple[int, float], tuple[int, float]]:
    """((xz index, sign) of ``along``, (xz index, sign) of ``offset``) in a segment's local frame."""
    if segment == "pelvis":
        return (1, 1.0), (0, 1.0)
    if segment in ("thigh", "shank"):
        return (1, -1.0), (0, 1.0)
    return (0, 1.0), (1, 1.0)      # foot: along toward the toes (x), offset up (z)


@dataclass(frozen=True)
class FitDraws:
    """D fitting errors (see the module docstring).

    Attributes
    ----------
    attachment : ndarray [D, n_points, 2] m — (δ_along, δ_offset) of every point of the PointMap
    pelvic_tilt : ndarray [D] rad — δα
    thigh_scale, shank_scale : ndarray [D] — ε_T, ε_S (segment length × (1 + ε))
    unit : ndarray [D, n_dim] — the Sobol points in [0, 1) they came from
    seed : int
    mode : "per_point" | "per_cuff"
    """

    attachment: np.ndarray
    pelvic_tilt: np.ndarray
    thigh_scale: np.ndarray
    shank_scale: np.ndarray
    unit: np.ndarray
    seed: int
    mode: str

    @property
    def n_draws(self) -> int:
        return self.pelvic_tilt.shape[0]


def draw_fit_errors(points: PointMap, n_draws: int, *, attachment_m: float, pelvic_tilt_rad: float = 0.0,
                    segment_scale_sd: float = 0.0, mode: str = "per_point", seed: int = 0) -> FitDraws:
    """D scrambled-Sobol fitting errors for a design layout.

    Parameters
    ----------
    points : PointMap of the design space's base design
    n_draws : D
    attachment_m : half-width of the uniform attachment error [m]
    pelvic_tilt_rad : half-width of the uniform pelvic-tilt error [rad]
    segment_scale_sd : SD of the thigh and shank length factors [-]
    mode : "per_point" (2 dimensions per point) or "per_cuff" (2 per segment)
    seed : seed of the scrambling

    Returns
    -------
    FitDraws
    """
    if mode not in ("per_point", "per_cuff"):
        raise ValueError(f"mode must be per_point or per_cuff, got {mode!r}")
    n_att = 2 * (points.n_points if mode == "per_point" else len(SEGMENTS))
    dim = n_att + 3
    unit = qmc.Sobol(d=dim, scramble=True, seed=np.random.default_rng(seed)).random(int(n_draws))
    uni = 2.0 * unit - 1.0                                            # uniform on [−1, 1)
    att = attachment_m * uni[:, :n_att].reshape(n_draws, -1, 2)
    if mode == "per_cuff":
        seg_index = np.array([SEGMENTS.index(e[4]) for e in points.entries])
        att = att[:, seg_index, :]
    z = np.clip(norm.ppf(np.clip(unit[:, n_att + 1:], 1e-12, 1 - 1e-12)), -SCALE_CLIP_SD, SCALE_CLIP_SD)
    return FitDraws(attachment=att, pelvic_tilt=pelvic_tilt_rad * uni[:, n_att],
                    thigh_scale=segment_scale_sd * z[:, 0], shank_scale=segment_scale_sd * z[:, 1],
                    unit=unit, seed=int(seed), mode=mode)


def displace(batch: DesignBatch, draws: FitDraws, points: PointMap) -> DesignBatch:
    """B designs × D draws → a DesignBatch of B·D displaced designs (row b·D + d).

    Attachment errors go to the fixed (height-independent) parts, segment-length errors to the
    scaled joint offset of the muscles whose proximal segment is the thigh (knee muscles) or the
    shank (ankle muscles). Rest lengths, tendons and ε0 are repeated unchanged.
    """
    B, D = batch.n_designs, draws.n_draws
    rep = lambda a: np.repeat(np.broadcast_to(a, (B,) + np.shape(a)[1:]), D, axis=0)  # noqa: E731
    arrays = {n: rep(getattr(batch, n)) for n in ("prox_scaled", "prox_fixed", "dist_scaled", "dist_fixed")}
    tile = lambda v: np.tile(v, B)  # noqa: E731  (draw d of design b sits at b·D + d)
    for p, (i, k, chain, idx, segment) in enumerate(points.entries):
        (ax_a, sg_a), (ax_o, sg_o) = _local_axes(segment)
        target = arrays[f"{chain}_fixed"]
        for ax, sg, c in ((ax_a, sg_a, 0), (ax_o, sg_o, 1)):
            target[:, i, list(idx), ax] += sg * tile(draws.attachment[:, p, c])[:, None]
    for seg, eps in (("thigh", draws.thigh_scale), ("shank", draws.shank_scale)):
        if not np.any(eps):
            continue
        muscles = [i for i in range(6) if muscle_segments(i)[0] == seg]
        shift = (rep(batch.reference_height) * HEIGHT_RATIOS[seg] * tile(eps))[:, None, None]
        for i in muscles:
            arrays["prox_scaled"][:, i, :, 1] += shift[:, 0]
    return replace(batch, **arrays, pelvic_tilt=rep(batch.pelvic_tilt) + tile(draws.pelvic_tilt),
                   reference_height=rep(batch.reference_height), rest_length=rep(batch.rest_length),
                   tendon_length=rep(batch.tendon_length),
                   standing_length_change=None if batch.standing_length_change is None else rep(batch.standing_length_change))


@dataclass(frozen=True)
class FitShares:
    """How designs fare over the draws.

    Attributes
    ----------
    within : ndarray [B, D, S] bool — every muscle of wearer s inside its limits in draw d
    share : ndarray [B, S] — share of the draws wearer s fits in
    worst_contraction, worst_stretch : ndarray [B, 6] — the largest contraction / stretch of any
        wearer in any draw (fractions of rest length)
    excess : ndarray [B, D, S] — how far the worst muscle of wearer s is beyond a limit in draw d
        (contraction or stretch beyond its limit, or a tendon below 0 over the rest length;
        fractions of rest length, the tolerance taken off): ≤ 0 exactly where ``within``
    """

    within: np.ndarray
    share: np.ndarray
    worst_contraction: np.ndarray
    worst_stretch: np.ndarray
    excess: np.ndarray

    @property
    def min_share(self) -> np.ndarray:
        """[B] the share of the draws the least-served wearer fits in."""
        return self.share.min(axis=1)

    @property
    def all_within_share(self) -> np.ndarray:
        """[B] the share of the draws in which every wearer fits."""
        return self.within.all(axis=2).mean(axis=1)

    def deficit_points(self, share: float) -> np.ndarray:
        """[B] percentage points of rest length by which the least-served wearer misses ``share``
        of the draws: the excess of its ⌈share·D⌉-th best draw (≤ 0 exactly where every wearer
        fits in ``share`` of the draws). The continuous form of ``share − min_share``."""
        D = self.excess.shape[1]
        n_fit = D - draws_left_out(share, D)
        q = np.partition(self.excess, n_fit - 1, axis=1)[:, n_fit - 1, :]       # [B, S]
        return 100.0 * q.max(axis=1)


def draw_path_lengths(batch: DesignBatch, draws: FitDraws, points: PointMap, prepared_gaits,
                      chunk: int = 8192) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Longest, shortest and standing path length of every muscle of every wearer in every draw.

    Parameters
    ----------
    batch : DesignBatch of B nominal geometries
    draws : FitDraws (D) ; points : PointMap of the batch layout
    prepared_gaits : list of PreparedGait (wearers of all gaits, S in all, in this order)

    Returns
    -------
    (path_length_max, path_length_min, path_length_standing), each ndarray [B, D, S, 6] m
    """
    B, D = batch.n_designs, draws.n_draws
    displaced = displace(batch, draws, points)
    S = sum(g.n_subjects for g in prepared_gaits)
    out = (np.empty((B, D, S, 6)), np.empty((B, D, S, 6)), np.empty((B, D, S, 6)))
    rows_per_chunk = max(1, chunk // max(1, D)) * D
    for start in range(0, B * D, rows_per_chunk):
        stop = min(B * D, start + rows_per_chunk)
        b0, b1 = start // D, stop // D
        pk = [peaks(_rows(displaced, start, stop), g) for g in prepared_gaits]
        for arr, name in zip(out, ("path_length_max", "path_length_min", "path_length_standing")):
            arr[b0:b1] = np.concatenate([getattr(p, name) for p in pk], axis=1).reshape(b1 - b0, D, S, 6)
    return out


def fit_shares(batch: DesignBatch, draws: FitDraws, points: PointMap, prepared_gaits, *, rest_length,
               max_contraction, max_stretch, tendon_mode: str, tendon_length=None,
               standing_length_change=None, tolerance: float = LIMIT_TOLERANCE, chunk: int = 8192,
               lengths=None) -> FitShares:
    """Per design, wearer and draw: does every muscle stay inside its limits?

    Parameters
    ----------
    batch : DesignBatch of B nominal geometries
    draws : FitDraws (D) ; points : PointMap of the batch layout
    prepared_gaits : list of PreparedGait (wearers of all gaits, S in all, in this order)
    rest_length : ndarray [B, 6] m
    max_contraction, max_stretch : ndarray [B, 6] fractions — the McKibben limits (no margin)
    tendon_mode : "refit" — tendons set standing on the displaced fit, l* = L0' − l0·(1 + ε0)
        (needs ``standing_length_change`` [B, 6]); "keep" — the nominal tendons ``tendon_length``
        [B, S, 6] m, whatever the fit
    tolerance : a value this close beyond a limit counts as within (rounding of optimally sized
        muscles)
    lengths : the :func:`draw_path_lengths` of these designs, when the caller has them

    Returns
    -------
    FitShares
    """
    B = batch.n_designs
    Lmax, Lmin, L0 = lengths if lengths is not None else draw_path_lengths(batch, draws, points, prepared_gaits, chunk)
    rl = np.asarray(rest_length, float)[:, None, None, :]
    if tendon_mode == "refit":
        lt = L0 - rl * (1.0 + np.asarray(standing_length_change, float)[:, None, None, :])
    elif tendon_mode == "keep":
        lt = np.asarray(tendon_length, float)[:, None, :, :]
    else:
        raise ValueError(f"tendon_mode must be refit or keep, got {tendon_mode!r}")
    kap = (rl - (Lmin - lt)) / rl
    st = (Lmax - lt - rl) / rl
    kmax = np.asarray(max_contraction, float).reshape(B, 1, 1, 6)
    smax = np.asarray(max_stretch, float).reshape(B, 1, 1, 6)
    excess = np.maximum.reduce([np.where(np.isnan(kmax), -np.inf, kap - kmax - tolerance),
                                np.where(np.isnan(smax), -np.inf, st - smax - tolerance),
                                np.broadcast_to((-lt - tolerance) / rl, kap.shape)]).max(axis=3)
    within = excess <= 0.0
    return FitShares(within=within, share=within.mean(axis=1), worst_contraction=kap.max(axis=(1, 2)),
                     worst_stretch=st.max(axis=(1, 2)), excess=excess)


def _rows(batch: DesignBatch, start: int, stop: int) -> DesignBatch:
    """Rows start:stop of a DesignBatch."""
    sl = slice(start, stop)
    return replace(batch, prox_scaled=batch.prox_scaled[sl], prox_fixed=batch.prox_fixed[sl],
                   dist_scaled=batch.dist_scaled[sl], dist_fixed=batch.dist_fixed[sl],
                   pelvic_tilt=batch.pelvic_tilt[sl], reference_height=batch.reference_height[sl],
                   rest_length=batch.rest_length[sl], tendon_length=batch.tendon_length[sl],
                   standing_length_change=None if batch.standing_length_change is None
                   else batch.standing_length_change[sl])
