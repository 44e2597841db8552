"""The fit verdict and the limit margins of ``exodesign evaluate``: ``fit_table``/``margin_table``
on a hand-built summary, and the command's fit.csv, margins.csv, printed verdicts and ``--strict``."""
from __future__ import annotations

import re
from dataclasses import replace

import numpy as np
import pandas as pd
import pytest

from exodesign.actuators import get_size
from exodesign.evaluation import FIT_COLUMNS, MARGIN_COLUMNS, evaluate_design, fit_table, margin_table
from exodesign.gait import load_population
from exodesign.geometry import MUSCLE_NAMES
from exodesign.kinematics import peaks
from exodesign.presets import paper_design
from exodesign.sizing import LIMIT_TOLERANCE
from exodesign.sizing import SizingLimits, size_closed_form

from .helpers import RUNNING, SUBJECTS, WALKING, run_cli

pytestmark = pytest.mark.fast

K, S = 0.25, 0.04          # the 20 mm catalogue muscle's contraction and stretch limits
NO_SIZE = "tibialis_anterior"   # a muscle without a catalogue size in the hand-built design: NaN limits
REASON = "(the muscle is longer than the path standing)"


def _rows(subject, gait, height, values, rest=0.3):
    """Six summary rows of one wearer; ``values`` muscle → (max_contraction, max_stretch,
    tendon_length_m); other muscles well within."""
    out = []
    for i, m in enumerate(MUSCLE_NAMES):
        k, s, t = values.get(m, (0.10, 0.01, 0.05))
        k_lim, s_lim = (np.nan, np.nan) if m == NO_SIZE else (K, S)
        out.append({"subject_id": subject, "gait": gait, "height_m": height, "muscle": m,
                    "muscle_number": i + 1, "rest_length_m": rest, "tendon_length_m": t,
                    "max_contraction": k, "max_stretch": s, "contraction_limit": k_lim,
                    "stretch_limit": s_lim})
    return out


@pytest.fixture(scope="module")
def summary():
    """Four walkers and two runners with known margins (fractions of rest length 0.3 m)."""
    rows = []
    # over by 0.6 points of contraction (hamstring) and 0.4 of stretch (quadriceps); a tendon of
    # −3.2 mm is 0.0032/0.3 = 1.07 points of rest length: the worst of the three
    rows += _rows("w1", "walking", 1.70, {"hamstring": (0.256, 0.01, 0.05),
                                          "quadriceps": (0.10, 0.044, 0.05),
                                          "gastrocnemius": (0.10, 0.01, -0.0032)})
    # every muscle exactly at both limits, one within the tolerance beyond them: fits
    rows += _rows("w2", "walking", 1.80, {m: (K, S, 0.0) for m in MUSCLE_NAMES if m != NO_SIZE}
                  | {"iliopsoas": (K + 0.5 * LIMIT_TOLERANCE, S + 0.5 * LIMIT_TOLERANCE, -0.5 * LIMIT_TOLERANCE)})
    # 25.03 % printed with one decimal would read "25.0 % > 25 %"
    rows += _rows("w3", "walking", 1.60, {"iliopsoas": (0.2503, 0.01, 0.05)})
    # no catalogue size (NaN limits): far beyond any limit, not checked
    rows += _rows("w4", "walking", 1.75, {NO_SIZE: (0.60, 0.30, 0.02)})
    rows += _rows("r1", "running", 1.72, {"gluteus_maximus": (0.12, 0.07, 0.03),
                                          "iliopsoas": (0.26, 0.01, 0.04)})
    rows += _rows("r2", "running", 1.68, {"gluteus_maximus": (0.30, 0.02, 0.01)})
    return pd.DataFrame(rows)


def test_fit_table_verdicts(summary):
    fit = fit_table(summary)
    assert list(fit.columns) == list(FIT_COLUMNS)
    assert list(zip(fit.subject_id, fit.gait)) == [("w1", "walking"), ("w2", "walking"), ("w3", "walking"),
                                                   ("w4", "walking"), ("r1", "running"), ("r2", "running")]
    v = dict(zip(fit.subject_id, fit.verdict))
    assert v["w1"] == ("fails: gastrocnemius tendon −3.2 mm < 0 " + REASON
                       + "; hamstring contraction 25.6 % > 25 % (0.6 points over)"
                       + "; quadriceps stretch 4.4 % > 4 % (0.4 points over)")
    assert v["w2"] == "fits"
    assert v["w3"] == "fails: iliopsoas contraction 25.03 % > 25 % (0.03 points over)"
    assert v["w4"] == "fits"
    assert v["r1"] == ("fails: gluteus_maximus stretch 7.0 % > 4 % (3.0 points over)"
                       "; iliopsoas contraction 26.0 % > 25 % (1.0 points over)")
    assert v["r2"] == "fails: gluteus_maximus contraction 30.0 % > 25 % (5.0 points over)"
    assert list(fit.fits) == [False, True, False, True, False, False]
    assert list(fit.n_failures) == [3, 0, 1, 0, 2, 1]
    assert fit.fits.dtype == bool
    np.testing.assert_array_equal(fit.height_m, [1.70, 1.80, 1.60, 1.75, 1.72, 1.68])


def test_fit_table_margins(summary):
    fit = fit_table(summary).set_index("subject_id")
    expected_k = {"w1": K - 0.256, "w2": -0.5 * LIMIT_TOLERANCE, "w3": K - 0.2503, "w4": K - 0.10,
                  "r1": K - 0.26, "r2": K - 0.30}
    expected_s = {"w1": S - 0.044, "w2": -0.5 * LIMIT_TOLERANCE, "w3": S - 0.01, "w4": S - 0.01,
                  "r1": S - 0.07, "r2": S - 0.02}
    for sid in expected_k:
        assert abs(fit.loc[sid, "min_contraction_margin"] - expected_k[sid]) < 1e-12, sid
        assert abs(fit.loc[sid, "min_stretch_margin"] - expected_s[sid]) < 1e-12, sid


def test_fit_agrees_with_within_limits_of_a_real_summary():
    """The children of the shipped population on the paper preset: negative tendons and strains
    over both limits; ``fits`` is every muscle's ``within_limits``."""
    s = evaluate_design(paper_design(), {"walking": load_population("all").gait("walking")}).summary()
    fit = fit_table(s)
    within = s.groupby(["subject_id", "gait"], sort=False).within_limits.all()
    assert list(fit.fits) == list(within)
    assert "tendon −" in " ".join(fit.verdict)           # the case has negative tendons
    failed = (~s.within_limits).groupby([s.subject_id, s.gait], sort=False).sum()
    assert (fit.n_failures.to_numpy() >= failed.to_numpy()).all()
    assert ((fit.n_failures > 0) == ~fit.fits).all()


def test_no_size_means_no_strain_check_in_within_limits_too(population):
    design = paper_design()
    design = replace(design, muscles=tuple(replace(m, size=None) if m.name == "quadriceps" else m
                                           for m in design.muscles))
    s = evaluate_design(design, population.gait("walking")).summary()
    quad = s[s.muscle == "quadriceps"]
    assert quad.contraction_limit.isna().all() and quad.stretch_limit.isna().all()
    assert quad.within_limits.all() and (quad.tendon_length_m >= 0).all()
    assert not fit_table(s).verdict.str.contains("quadriceps").any()


def test_margin_table(summary):
    mt = margin_table(summary)
    assert list(mt.columns) == list(MARGIN_COLUMNS)
    assert list(mt.gait) == ["walking"] * 6 + ["running"] * 6 + ["all"] * 6
    assert list(mt.muscle) == list(MUSCLE_NAMES) * 3
    m = mt.set_index(["gait", "muscle"])
    cases = {   # (gait, muscle): largest contraction and its wearer, largest stretch and its wearer, shortest tendon
        ("walking", "hamstring"): (0.256, "w1", S, "w2", 0.0),
        ("walking", "iliopsoas"): (0.2503, "w3", S + 0.5 * LIMIT_TOLERANCE, "w2", -0.5 * LIMIT_TOLERANCE),
        ("walking", "quadriceps"): (K, "w2", 0.044, "w1", 0.0),
        ("walking", "gastrocnemius"): (K, "w2", S, "w2", -0.0032),
        ("running", "gluteus_maximus"): (0.30, "r2", 0.07, "r1", 0.01),
        ("running", "iliopsoas"): (0.26, "r1", 0.01, "r1", 0.04),
        ("all", "gluteus_maximus"): (0.30, "r2", 0.07, "r1", 0.0),
        ("all", "iliopsoas"): (0.26, "r1", S + 0.5 * LIMIT_TOLERANCE, "w2", -0.5 * LIMIT_TOLERANCE),
        ("all", "gastrocnemius"): (K, "w2", S, "w2", -0.0032),
    }
    for key, (k, k_who, s, s_who, t) in cases.items():
        row = m.loc[key]
        assert abs(row.max_contraction - k) < 1e-12 and row.worst_contraction_subject == k_who, key
        assert abs(row.max_stretch - s) < 1e-12 and row.worst_stretch_subject == s_who, key
        assert abs(row.contraction_margin - (K - k)) < 1e-12, key
        assert abs(row.stretch_margin - (S - s)) < 1e-12, key
        assert abs(row.min_tendon_length_m - t) < 1e-12, key
    # the muscle without a size: largest strains reported, no limit, no margin
    for g in ("walking", "all"):
        ta = m.loc[(g, NO_SIZE)]
        assert np.isnan(ta.contraction_limit) and np.isnan(ta.stretch_limit)
        assert np.isnan(ta.contraction_margin) and np.isnan(ta.stretch_margin)
        assert ta.max_contraction == 0.60 and ta.worst_contraction_subject == "w4"
        assert ta.max_stretch == 0.30 and ta.worst_stretch_subject == "w4"


def test_margin_table_of_one_gait_has_no_all_rows(summary):
    mt = margin_table(summary[summary.gait == "running"])
    assert list(mt.gait) == ["running"] * 6


# ---- the command -------------------------------------------------------------------------------

LINE = re.compile(r"^(\S+) (walking|running): (fits|fails: .+)$")


def _sized_paper_design(population, ids_by_gait):
    """The paper geometry with rest lengths and standing length changes from the closed-form sizing
    over the given wearers (tendons set standing): the worst of them sit exactly at the limits."""
    design = paper_design()
    pk = [peaks(design, population.gait(g).select(subject_ids=ids)) for g, ids in ids_by_gait.items()]
    cat = lambda f: np.concatenate([getattr(p, f) for p in pk], axis=1)  # noqa: E731
    sizes = [get_size(m.size) for m in design.muscles]
    limits = SizingLimits.make([z.max_contraction for z in sizes], [z.max_stretch for z in sizes])
    sz = size_closed_form(cat("path_length_max"), cat("path_length_min"), limits, tendon="standing",
                          path_length_standing=cat("path_length_standing"))
    assert sz.feasible.all()
    muscles = tuple(replace(m, rest_length=float(l0), standing_length_change=float(e))
                    for m, l0, e in zip(design.muscles, sz.rest_length[0], sz.standing_length_change[0]))
    return replace(design, name="paper_sized", tendon="standing", muscles=muscles)


def _check_run(r, out, parquet=True):
    """fit.csv, margins.csv and the printed lines agree with summary.csv; returns the fit table."""
    s = pd.read_csv(out / "summary.csv")
    fit = pd.read_csv(out / "fit.csv")
    margins = pd.read_csv(out / "margins.csv")
    for stem in ("fit", "margins"):
        assert (out / f"{stem}.parquet").exists() == parquet
        assert f"`{stem}.csv`" in (out / "README.md").read_text()
        if parquet:
            pd.testing.assert_frame_equal(pd.read_parquet(out / f"{stem}.parquet"),
                                          pd.read_csv(out / f"{stem}.csv"), check_dtype=False)
    # fits is the all-muscles within_limits per wearer and gait
    within = s.groupby(["subject_id", "gait"], sort=False).within_limits.all()
    assert list(zip(fit.subject_id, fit.gait)) == list(within.index)
    assert list(fit.fits) == list(within)
    assert ((fit.verdict == "fits") == fit.fits).all()
    # margins: limit − the largest over the wearers, per gait and over both
    gaits = list(dict.fromkeys(s.gait))
    for g in gaits + (["all"] if len(gaits) > 1 else []):
        sub = s if g == "all" else s[s.gait == g]
        largest = sub.groupby("muscle", sort=False).max_contraction.max()
        limit = sub.groupby("muscle", sort=False).contraction_limit.first()
        row = margins[margins.gait == g].set_index("muscle")
        np.testing.assert_allclose(row.loc[largest.index, "contraction_margin"], limit - largest, rtol=0, atol=1e-15)
        np.testing.assert_allclose(row.loc[largest.index, "stretch_margin"],
                                   sub.groupby("muscle", sort=False).stretch_limit.first()
                                   - sub.groupby("muscle", sort=False).max_stretch.max(), rtol=0, atol=1e-15)
        np.testing.assert_allclose(row.loc[largest.index, "min_tendon_length_m"],
                                   sub.groupby("muscle", sort=False).tendon_length_m.min(), rtol=0, atol=1e-15)
    # one printed line per wearer and gait, the verdict of fit.csv
    lines = r.stdout.splitlines()
    verdicts = [m.groups() for m in map(LINE.match, lines) if m]
    assert verdicts == list(zip(fit.subject_id, fit.gait, fit.verdict))
    per_gait = ", ".join(f"{g}: {int(fit.fits[fit.gait == g].sum())} of {int((fit.gait == g).sum())}"
                         for g in gaits)
    assert f"fits {int(fit.fits.sum())} of {len(fit)} wearers ({per_gait})" in lines
    # the margins table: one line per muscle, in percentage points
    head = next(i for i, line in enumerate(lines) if line.startswith("margins over all wearers"))
    shown = margins[margins.gait == ("all" if len(gaits) > 1 else gaits[0])].set_index("muscle")
    for line in lines[head + 2: head + 8]:
        muscle, k_points = line.split()[:2]
        assert abs(float(k_points) - 100 * shown.loc[muscle, "contraction_margin"]) <= 0.05 + 1e-9, line
    assert lines[-1] == f"wrote {out}"
    return fit


@pytest.mark.slow
def test_paper_preset_fails_and_strict_exits_3(tmp_path):
    out = tmp_path / "paper"
    r = run_cli("evaluate", "--subjects", SUBJECTS, "--no-figures", "--out", out, "--strict", cwd=tmp_path)
    assert r.returncode == 3, r.stderr
    fit = _check_run(r, out)
    assert not fit.fits.any() and len(fit) == len(WALKING) + len(RUNNING)
    assert r.stderr == f"error: {len(fit)} of {len(fit)} wearers do not fit (--strict)\n"
    assert "--strict" in (out / "metadata.json").read_text()


@pytest.mark.slow
def test_without_strict_a_failing_wearer_exits_0(tmp_path):
    out = tmp_path / "paper"
    r = run_cli("evaluate", "--subjects", "wbds-walk-s01", "--gait", "walking", "--format", "csv",
                "--no-figures", "--out", out, cwd=tmp_path)
    assert r.returncode == 0 and r.stderr == ""
    fit = pd.read_csv(out / "fit.csv")
    assert not fit.fits.any()
    assert not (out / "fit.parquet").exists() and not (out / "margins.parquet").exists()
    assert (out / "margins.csv").exists()
    assert f"wbds-walk-s01 walking: {fit.verdict[0]}" in r.stdout.splitlines()


@pytest.mark.slow
def test_a_design_sized_for_the_wearers_fits_them_at_the_limits(tmp_path, population):
    design = _sized_paper_design(population, {"walking": WALKING, "running": RUNNING})
    path = tmp_path / "sized.yaml"
    design.to_yaml(path)
    out = tmp_path / "sized"
    r = run_cli("evaluate", path, "--subjects", SUBJECTS, "--no-figures", "--out", out, "--strict", cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    assert r.stderr == ""
    fit = _check_run(r, out)
    assert fit.fits.all()
    # the sizing puts the worst wearer of every muscle at both limits: margins zero up to rounding
    m = pd.read_csv(out / "margins.csv")
    both = m[m.gait == "all"]
    assert (both.contraction_margin.abs() < 1e-12).all() and (both.stretch_margin.abs() < 1e-12).all()
    assert (both.min_tendon_length_m >= 0).all()


@pytest.mark.slow
def test_the_sized_design_on_wearers_it_was_not_sized_for(tmp_path, population):
    """Sized for three walkers, worn by every WBDS walker: some fit, some do not."""
    design = _sized_paper_design(population, {"walking": WALKING})
    path = tmp_path / "sized.yaml"
    design.to_yaml(path)
    out = tmp_path / "others"
    r = run_cli("evaluate", path, "--gait", "walking", "--subjects", "wbds-walk-*", "--no-figures",
                "--format", "csv", "--out", out, "--strict", cwd=tmp_path)
    fit = _check_run(r, out, parquet=False)
    assert fit.fits.any() and not fit.fits.all()
    assert r.returncode == 3
    n = int((~fit.fits).sum())
    assert r.stderr == f"error: {n} of {len(fit)} wearers do not fit (--strict)\n"
    failing = fit[~fit.fits]
    assert (failing.verdict.str.startswith("fails: ")).all()
    assert (failing.n_failures == failing.verdict.str.count("; ") + 1).all()
    # a failure on a limit shows as a negative margin of the same wearer
    s = pd.read_csv(out / "summary.csv")
    for row in failing.itertuples():
        w = s[(s.subject_id == row.subject_id) & (s.gait == row.gait)]
        over = ((w.max_contraction > w.contraction_limit + LIMIT_TOLERANCE)
                | (w.max_stretch > w.stretch_limit + LIMIT_TOLERANCE)
                | (w.tendon_length_m < -LIMIT_TOLERANCE)).sum()
        assert over >= 1 and row.n_failures >= over
