"""Attachment tolerances: an exact collinear case, the tendon refit, consistency with peaks."""
from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from exodesign.evaluation import muscle_limits
from exodesign.kinematics import peaks, with_tendons_from_standing
from exodesign.presets import paper_design
from exodesign.tolerance import fit_tolerances, tolerance_markdown

from ..conftest import random_design

pytestmark = pytest.mark.fast

WALK = ["wbds-walk-s01", "wbds-walk-s11", "wbds-walk-s31"]
RUN = ["fukuchi-run-g01s01", "fukuchi-run-g01s21", "fukuchi-run-g02s19"]
QUAD = 3
RES = 1e-5


@pytest.fixture(scope="module")
def few(population):
    return {"walking": population.gait("walking").select(subject_ids=WALK),
            "running": population.gait("running").select(subject_ids=RUN)}


def _moved(design, muscle, point, coordinate, delta):
    """``design`` with one coordinate of one point of one muscle moved by ``delta`` [m]."""
    m = design.muscles[muscle]
    pts = list(m.points)
    pts[point] = replace(pts[point], **{coordinate: getattr(pts[point], coordinate) + delta})
    m = replace(m, origin=pts[0], via=tuple(pts[1:-1]), insertion=pts[-1])
    return replace(design, muscles=design.muscles[:muscle] + (m,) + design.muscles[muscle + 1:])


def _worst(designs, gaits, muscle, kmax, smax, keep=None):
    """Smallest margins over wearers (contraction, stretch, tendon) [B, 3] of ``muscle``, straight
    from ``peaks`` of Design objects; ``keep``: {gait: nominal tendons [S, 6]} instead of refit."""
    out = []
    for g, gs in gaits.items():
        p = peaks(designs, gs)
        if keep is not None:
            p = replace(p, tendon_length=np.broadcast_to(keep[g], p.tendon_length.shape))
        l0 = p.rest_length[:, None, muscle]
        out.append(np.stack([kmax[muscle] - p.max_contraction[..., muscle],
                             smax[muscle] - p.max_stretch[..., muscle],
                             p.tendon_length[..., muscle] / l0], axis=-1))
    m = np.concatenate(out, axis=1)
    return np.where(np.isnan(m), np.inf, m).min(axis=1)


def _relaxed_limits(design, gaits, extra_k=0.03, extra_s=0.02):
    """Limits a little beyond the nominal worst contraction and stretch of every muscle."""
    p = [peaks(design, gs) for gs in gaits.values()]
    k = np.max([q.max_contraction[0].max(axis=0) for q in p], axis=0)
    s = np.max([q.max_stretch[0].max(axis=0) for q in p], axis=0)
    return k + extra_k, s + extra_s


def _index(design, muscle, point):
    """(muscle index, point index) of a table row's muscle name and point label."""
    i = [m.name for m in design.muscles].index(muscle)
    n = len(design.muscles[i].points)
    k = {"origin": 0, "insertion": n - 1}.get(point)
    return i, (int(point[3:]) + 1 if k is None else k)


def _row(table, muscle, point, coordinate):
    r = table[(table.muscle == muscle) & (table.point == point) & (table.coordinate == coordinate)]
    assert len(r) == 1
    return r.iloc[0]


def _heights_over_ref(gaits, design):
    return np.concatenate([gs.height_m for gs in gaits.values()]) / design.reference_height


def test_collinear_origin_shift_with_kept_tendon_is_exact(few):
    """Quadriceps origin and its patella via point are both on the thigh with equal offsets, so
    moving the origin ``along`` by δ (scaled by H/H_ref) moves it on the line through the via
    point: every path length changes by −δ·h_s, h_s = H_s/H_ref, at every sample (+δ: origin
    further down, toward the via point, path shorter). With the nominal tendon kept the
    contraction is κ_s + δ·h_s/l0 and the stretch ε_s − δ·h_s/l0."""
    d = paper_design()
    o, v = d.muscles[QUAD].origin, d.muscles[QUAD].via[0]
    assert (o.segment, v.segment, o.offset, o.along_scaling) == ("thigh", "thigh", v.offset, "height")
    kmax, smax = _relaxed_limits(d, few)
    t = fit_tolerances(d, few, max_contraction=kmax, max_stretch=smax, tendon="keep", resolution_m=RES)
    r = _row(t, "quadriceps", "origin", "along")
    h = _heights_over_ref(few, d)
    l0 = d.muscles[QUAD].rest_length
    kap = np.concatenate([peaks(d, gs).max_contraction[0, :, QUAD] for gs in few.values()])
    eps = np.concatenate([peaks(d, gs).max_stretch[0, :, QUAD] for gs in few.values()])
    plus = ((kmax[QUAD] - kap) * l0 / h).min()     # contraction limit, origin moved down
    minus = ((smax[QUAD] - eps) * l0 / h).min()    # stretch limit, origin moved up
    assert 1e-3 < min(plus, minus) and max(plus, minus) < 0.03
    assert plus - RES - 1e-12 <= r.tolerance_plus_m <= plus + 1e-12
    assert minus - RES - 1e-12 <= r.tolerance_minus_m <= minus + 1e-12
    assert r.tolerance_m == min(r.tolerance_minus_m, r.tolerance_plus_m)
    assert r.limit_plus.startswith("quadriceps contraction (")
    assert r.limit_minus.startswith("quadriceps stretch (")
    # margins fall by h_s/l0 per metre for the worst wearer of each limit
    s_k, s_e = np.argmax(kap), np.argmax(eps)
    assert r.d_contraction_margin_per_mm == pytest.approx(-h[s_k] / l0 * 1e-3, rel=1e-6)
    assert r.d_stretch_margin_per_mm == pytest.approx(h[s_e] / l0 * 1e-3, rel=1e-6)
    assert r.d_tendon_margin_per_mm == 0.0


def test_collinear_origin_shift_is_absorbed_by_a_refitted_tendon(few):
    """Refit on a standing design: the tendon takes up the whole shift, muscle lengths stay; only
    the tendon margin moves (l*_s − δ·h_s ≥ 0)."""
    d = paper_design()
    kmax, smax = _relaxed_limits(d, few)
    t = fit_tolerances(d, few, max_contraction=kmax, max_stretch=smax, tendon="refit", resolution_m=RES)
    r = _row(t, "quadriceps", "origin", "along")
    assert r.tolerance_minus_m == np.inf and r.limit_minus is None
    assert r.d_contraction_margin_per_mm == pytest.approx(0.0, abs=1e-9)
    assert r.d_stretch_margin_per_mm == pytest.approx(0.0, abs=1e-9)
    h = _heights_over_ref(few, d)
    lt = np.concatenate([peaks(d, gs).tendon_length[0, :, QUAD] for gs in few.values()])
    plus = (lt / h).min()
    assert plus < 0.03 and r.limit_plus.startswith("quadriceps negative tendon (")
    assert plus - RES - 1e-12 <= r.tolerance_plus_m <= plus + 1e-12
    # a longer tendon (standing pre-contraction ε0 = −0.1): nothing reached within ±30 mm
    m = replace(d.muscles[QUAD], standing_length_change=-0.1)
    d2 = replace(d, muscles=d.muscles[:QUAD] + (m,) + d.muscles[QUAD + 1:])
    k2, s2 = _relaxed_limits(d2, few)
    r2 = _row(fit_tolerances(d2, few, max_contraction=k2, max_stretch=s2), "quadriceps", "origin", "along")
    assert r2.tolerance_minus_m == np.inf and r2.tolerance_plus_m == np.inf
    assert r2.limit_minus is None and r2.limit_plus is None


def _design(kind):
    """The paper preset, or a random design (vias on either segment, fixed and height scalings;
    a fixed-tendon one with its tendons written out, so that ``peaks`` of a displaced Design
    keeps them as ``fit_tolerances`` does)."""
    if kind == "paper":
        return paper_design()
    seed = int(kind[-1])
    d = random_design(np.random.default_rng(seed), tendon=("standing", "fixed")[seed % 2])
    return with_tendons_from_standing(d) if d.tendon == "fixed" else d


@pytest.mark.parametrize("kind, tendon", [("paper", "refit"), ("paper", "keep"), ("random2", "refit"),
                                          ("random4", "keep"), ("random1", "refit")])
def test_margin_is_zero_at_the_reported_tolerance(few, kind, tendon):
    d = _design(kind)
    kmax, smax = _relaxed_limits(d, few, 0.01, 0.005)
    t = fit_tolerances(d, few, max_contraction=kmax, max_stretch=smax, tendon=tendon, resolution_m=RES)
    keep = ({g: peaks(d, gs).tendon_length[0] for g, gs in few.items()}
            if tendon == "keep" and d.tendon == "standing" else None)
    checked = 0
    for side, sign in (("plus", 1.0), ("minus", -1.0)):
        for r in t[np.isfinite(t[f"tolerance_{side}_m"]) & (t[f"tolerance_{side}_m"] > 0)].itertuples():
            tol = getattr(r, f"tolerance_{side}_m")
            i, k = _index(d, r.muscle, r.point)
            designs = [_moved(d, i, k, r.coordinate, sign * x) for x in
                       (tol, 0.9 * tol, tol - 1e-6, tol + 1e-6, tol + 1.01 * RES)]
            g = _worst(designs, few, i, kmax, smax, keep).min(axis=1)       # [5]
            slope = abs(g[3] - g[2]) / 2e-6
            where = (r.muscle, r.point, r.coordinate, side)
            assert -1e-9 <= g[0] <= slope * RES * 1.01 + 1e-9, where    # at the limit, inside it
            assert g[1] > 0.0, where
            assert g[4] < 1e-9, where                                   # just beyond: outside
            checked += 1
    assert checked >= 5


def test_paper_preset_table(few):
    d = paper_design()
    t = fit_tolerances(d, few)
    n = sum(len(m.points) for m in d.muscles)
    assert len(t) == 2 * n
    assert set(zip(t.muscle, t.point, t.coordinate)).__len__() == 2 * n
    assert list(t.coordinate[:2]) == ["along", "offset"]
    assert list(t.point[t.muscle == "hamstring"]) == ["origin", "origin", "via0", "via0", "insertion", "insertion"]
    for c in ("tolerance_minus_m", "tolerance_plus_m", "tolerance_m"):
        assert (t[c] >= 0).all()
    assert (t.tolerance_m == t[["tolerance_minus_m", "tolerance_plus_m"]].min(axis=1)).all()
    # a muscle beyond a limit at nominal: 0 on its own rows, named
    lim = muscle_limits(d)
    broken = t.contraction_margin.lt(0) | t.stretch_margin.lt(0) | t.tendon_margin.lt(0)
    assert broken.any() and (~broken).any()
    assert (t.tolerance_m[broken] == 0).all() and (t.tolerance_m[~broken] > 0).all()
    assert all(s.startswith(m) for s, m in zip(t.limit_plus[broken], t.muscle[broken]))
    # derivatives: a direct central difference on Design objects
    h = 1e-5
    for r in t.itertuples():
        i, k = _index(d, r.muscle, r.point)
        w = _worst([_moved(d, i, k, r.coordinate, x) for x in (h, -h)], few, i,
                   lim["max_contraction"], lim["max_stretch"])
        fd = (w[0] - w[1]) / (2 * h) * 1e-3
        np.testing.assert_allclose([r.d_contraction_margin_per_mm, r.d_stretch_margin_per_mm,
                                    r.d_tendon_margin_per_mm], fd, rtol=1e-4, atol=1e-8)
    md = tolerance_markdown(t)
    lines = md.strip().splitlines()
    assert len(lines) == len(t) + 2 and "(mm)" in lines[0]
    mm = lambda v: np.inf if ">" in v else float(v)  # noqa: E731
    shown = [min(mm(x.split("|")[6]), mm(x.split("|")[7])) for x in lines[2:]]
    assert shown == sorted(shown) and shown[0] == 0.0 and shown[-1] > 0.0


def test_one_gaitset_fixed_tendon_and_errors(few):
    d = paper_design("fixed")
    walk = few["walking"]
    a = fit_tolerances(d, walk, tendon="refit")
    b = fit_tolerances(d, {"walking": walk}, tendon="keep")
    cols = ["tolerance_minus_m", "tolerance_plus_m", "d_contraction_margin_per_mm", "d_stretch_margin_per_mm"]
    np.testing.assert_array_equal(a[cols].to_numpy(), b[cols].to_numpy())
    assert list(a.limit_plus.fillna("")) == list(b.limit_plus.fillna(""))
    with pytest.raises(ValueError, match="tendon"):
        fit_tolerances(d, walk, tendon="slip")
    with pytest.raises(ValueError, match=r"\[6\]"):
        fit_tolerances(d, walk, max_contraction=[0.25])
