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

from .actuators import KERNEL_FASTMATH
from .anthropometry import HEIGHT_RATIOS
from .geometry import MUSCLE_JOINT, SEGMENTS, Design, muscle_segments
from .kinematics import DesignBatch, concat_prepared, numba, peaks
from .numba_cache import kernel_array, njit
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


if numba is not None:
    @njit(parallel=True, fastmath=set(KERNEL_FASTMATH), nogil=True)
    def _lengths_kernel(ps, pf, ds, df, cos_tilt, sin_tilt, href, heights, cos, sin, joint,
                        lmax, lmin, lstand):  # pragma: no cover - compiled
        """Longest, shortest and standing path length per (design, draw, subject, muscle) [B, D, S, 6]
        of the displaced geometries, laid out draws last: ps, pf, ds, df [B, 6, N, 2, D], cos_tilt,
        sin_tilt, href [B, D]. The path-length part of :func:`exodesign.kinematics._peaks_kernel`
        (its ``_muscle_coefficients``, then the sweep over the samples), the same operations in the
        same order for every draw (the extremes taken in another order: exact). The D draws of one
        design and wearer go together, four samples a sweep: every inner loop runs over the draws
        (vector code)."""
        B, M, NP, _, D = ps.shape
        ND = ds.shape[2]
        S = heights.shape[0]
        T = cos.shape[2]
        for bs in numba.prange(B * S):
            b = bs // S
            s = bs - b * S
            h = np.empty(D)
            x0 = np.empty(D)
            z0 = np.empty(D)
            px = np.empty(D)
            pz = np.empty(D)
            cst = np.empty(D)
            distal = np.empty(D)
            aa = np.empty(D)
            bb = np.empty(D)
            cc = np.empty(D)
            hi = np.empty(D)
            lo = np.empty(D)
            for d in range(D):
                h[d] = heights[s] / href[b, d]
            for m in range(M):
                j = joint[m]
                # the coefficients (kinematics._muscle_coefficients, draw by draw)
                for d in range(D):
                    x0[d] = h[d] * ps[b, m, 0, 0, d] + pf[b, m, 0, 0, d]
                    z0[d] = h[d] * ps[b, m, 0, 1, d] + pf[b, m, 0, 1, d]
                    cst[d] = 0.0
                for k in range(1, NP):
                    for d in range(D):
                        x1 = h[d] * ps[b, m, k, 0, d] + pf[b, m, k, 0, d]
                        z1 = h[d] * ps[b, m, k, 1, d] + pf[b, m, k, 1, d]
                        cst[d] += np.sqrt((x1 - x0[d]) ** 2 + (z1 - z0[d]) ** 2)
                        x0[d] = x1
                        z0[d] = z1
                for d in range(D):
                    px[d] = x0[d]
                    pz[d] = z0[d]
                    x0[d] = h[d] * ds[b, m, 0, 0, d] + df[b, m, 0, 0, d]
                    z0[d] = h[d] * ds[b, m, 0, 1, d] + df[b, m, 0, 1, d]
                    aa[d] = x0[d]                  # (qx, qz held in aa, bb until the distal chain is done)
                    bb[d] = z0[d]
                    distal[d] = 0.0
                for k in range(1, ND):
                    for d in range(D):
                        x1 = h[d] * ds[b, m, k, 0, d] + df[b, m, k, 0, d]
                        z1 = h[d] * ds[b, m, k, 1, d] + df[b, m, k, 1, d]
                        distal[d] += np.sqrt((x1 - x0[d]) ** 2 + (z1 - z0[d]) ** 2)
                        x0[d] = x1
                        z0[d] = z1
                for d in range(D):
                    cst[d] += distal[d]
                    qx = aa[d]
                    qz = bb[d]
                    aa[d] = px[d] * px[d] + pz[d] * pz[d] + qx * qx + qz * qz
                    bp = -2.0 * (px[d] * qx + pz[d] * qz)
                    cp = -2.0 * (pz[d] * qx - px[d] * qz)
                    if j == 0:      # hip: ψ = θ + αp
                        bb[d] = bp * cos_tilt[b, d] + cp * sin_tilt[b, d]
                        cc[d] = cp * cos_tilt[b, d] - bp * sin_tilt[b, d]
                    elif j == 1:    # knee: ψ = −θ
                        bb[d] = bp
                        cc[d] = -cp
                    else:
                        bb[d] = bp
                        cc[d] = cp
                    hi[d] = -np.inf
                    lo[d] = np.inf
                # the sweep over the samples
                t = 0
                while t + 4 <= T:
                    c0, s0 = cos[s, j, t], sin[s, j, t]
                    c1, s1 = cos[s, j, t + 1], sin[s, j, t + 1]
                    c2, s2 = cos[s, j, t + 2], sin[s, j, t + 2]
                    c3, s3 = cos[s, j, t + 3], sin[s, j, t + 3]
                    for d in range(D):
                        u0 = aa[d] + bb[d] * c0 + cc[d] * s0
                        u1 = aa[d] + bb[d] * c1 + cc[d] * s1
                        u2 = aa[d] + bb[d] * c2 + cc[d] * s2
                        u3 = aa[d] + bb[d] * c3 + cc[d] * s3
                        hi[d] = max(hi[d], max(max(u0, u1), max(u2, u3)))
                        lo[d] = min(lo[d], min(min(u0, u1), min(u2, u3)))
                    t += 4
                while t < T:
                    co, si = cos[s, j, t], sin[s, j, t]
                    for d in range(D):
                        u = aa[d] + bb[d] * co + cc[d] * si
                        hi[d] = max(hi[d], u)
                        lo[d] = min(lo[d], u)
                    t += 1
                for d in range(D):
                    lmax[b, d, s, m] = cst[d] + np.sqrt(max(hi[d], 0.0))
                    lmin[b, d, s, m] = cst[d] + np.sqrt(max(lo[d], 0.0))
                    lstand[b, d, s, m] = cst[d] + np.sqrt(max(aa[d] + bb[d], 0.0))


def draw_path_lengths(batch: DesignBatch, draws: FitDraws, points: PointMap,
                      prepared_gaits) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Longest, shortest and standing path length of every muscle of every wearer in every draw
    (those of :func:`exodesign.kinematics.peaks` on the :func:`displace`-d designs, bit for bit).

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
    d = displace(batch, draws, points)
    prep = concat_prepared(prepared_gaits)
    S = prep.n_subjects
    if numba is None:  # pragma: no cover
        pk = peaks(d, prep)
        shaped = lambda a: np.asarray(a).reshape(B, D, S, 6)  # noqa: E731
        return shaped(pk.path_length_max), shaped(pk.path_length_min), shaped(pk.path_length_standing)
    out: tuple[np.ndarray, np.ndarray, np.ndarray] = (np.empty((B, D, S, 6)), np.empty((B, D, S, 6)),
                                                      np.empty((B, D, S, 6)))
    f = kernel_array                       # inputs read-only float64 / int64 C arrays: one signature
    last = lambda a: f(np.moveaxis(a.reshape((B, D) + a.shape[1:]), 1, -1))  # noqa: E731  (row b·D + d → [b, …, d])
    _lengths_kernel(last(d.prox_scaled), last(d.prox_fixed), last(d.dist_scaled), last(d.dist_fixed),
                    f(np.cos(d.pelvic_tilt).reshape(B, D)), f(np.sin(d.pelvic_tilt).reshape(B, D)),
                    f(d.reference_height.reshape(B, D)), f(prep.heights), f(prep.cos), f(prep.sin),
                    f(MUSCLE_JOINT, np.int64), *out)
    return out


def fit_shares(batch: DesignBatch, draws: FitDraws, points: PointMap, prepared_gaits, *, rest_length,
               max_contraction, max_stretch, tendon_mode: str, tendon_length=None,
               standing_length_change=None, tolerance: float = LIMIT_TOLERANCE, lengths=None,
               engine: str = "numba") -> FitShares:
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
    engine : "numba" (one pass over the draws) or "numpy" (the same numbers, bit for bit)

    Returns
    -------
    FitShares
    """
    B = batch.n_designs
    Lmax, Lmin, L0 = lengths if lengths is not None else draw_path_lengths(batch, draws, points, prepared_gaits)
    rl = np.asarray(rest_length, float).reshape(B, 6)
    if tendon_mode == "refit":
        shift = rl * (1.0 + np.asarray(standing_length_change, float).reshape(B, 6))     # l0·(1 + ε0) [B, 6] m
        tendon = np.zeros((B, 1, 6))
    elif tendon_mode == "keep":
        shift = np.zeros((B, 6))
        tendon = np.broadcast_to(np.asarray(tendon_length, float), (B,) + np.shape(Lmax)[2:])
    else:
        raise ValueError(f"tendon_mode must be refit or keep, got {tendon_mode!r}")
    kmax = np.asarray(max_contraction, float).reshape(B, 6)
    smax = np.asarray(max_stretch, float).reshape(B, 6)
    if engine == "numba" and numba is not None:
        D, S = np.shape(Lmax)[1:3]
        excess, kap_max, st_max = np.empty((B, D, S)), np.empty((B, 6)), np.empty((B, 6))
        f = kernel_array
        _fit_kernel(f(Lmax), f(Lmin), f(L0), f(rl), f(shift), f(tendon), tendon_mode == "refit", f(kmax), f(smax),
                    f(np.isnan(kmax), np.bool_), f(np.isnan(smax), np.bool_), float(tolerance), excess, kap_max, st_max)
    elif engine in ("numpy", "numba"):
        excess, kap_max, st_max = _fit_numpy(Lmax, Lmin, L0, rl, shift, tendon, tendon_mode == "refit", kmax, smax,
                                             tolerance)
    else:
        raise ValueError(f"engine must be 'numba' or 'numpy', got {engine!r}")
    within = excess <= 0.0
    return FitShares(within=within, share=within.mean(axis=1), worst_contraction=kap_max, worst_stretch=st_max,
                     excess=excess)


def _fit_numpy(Lmax, Lmin, L0, rl, shift, tendon, refit: bool, kmax, smax, tolerance):
    """:func:`fit_shares`' reduction in numpy: (excess [B, D, S], worst contraction [B, 6], worst
    stretch [B, 6])."""
    r = rl[:, None, None, :]
    lt = L0 - shift[:, None, None, :] if refit else tendon[:, None, :, :]
    kap = (r - (Lmin - lt)) / r
    st = (Lmax - lt - r) / r
    k4, s4 = kmax[:, None, None, :], smax[:, None, None, :]
    excess = np.maximum.reduce([np.where(np.isnan(k4), -np.inf, kap - k4 - tolerance),
                                np.where(np.isnan(s4), -np.inf, st - s4 - tolerance),
                                np.broadcast_to((-lt - tolerance) / r, kap.shape)]).max(axis=3)
    return excess, kap.max(axis=(1, 2)), st.max(axis=(1, 2))


if numba is not None:
    @njit(parallel=True, fastmath=set(KERNEL_FASTMATH), nogil=True)
    def _fit_kernel(Lmax, Lmin, L0, rl, shift, tendon, refit, kmax, smax, k_off, s_off, tol,
                    excess, kap_max, st_max):  # pragma: no cover - compiled
        """:func:`_fit_numpy` in one pass per design: the same operations in the same order (the
        maxima in another, which is exact)."""
        B, D, S, M = Lmax.shape
        for b in numba.prange(B):
            for m in range(M):
                kap_max[b, m] = -np.inf
                st_max[b, m] = -np.inf
            for d in range(D):
                for s in range(S):
                    worst = -np.inf
                    for m in range(M):
                        r = rl[b, m]
                        lt = L0[b, d, s, m] - shift[b, m] if refit else tendon[b, s, m]
                        kap = (r - (Lmin[b, d, s, m] - lt)) / r
                        st = (Lmax[b, d, s, m] - lt - r) / r
                        e = -np.inf if k_off[b, m] else kap - kmax[b, m] - tol
                        e = max(e, -np.inf if s_off[b, m] else st - smax[b, m] - tol)
                        e = max(e, (-lt - tol) / r)
                        worst = max(worst, e)
                        kap_max[b, m] = max(kap_max[b, m], kap)
                        st_max[b, m] = max(st_max[b, m], st)
                    excess[b, d, s] = worst
