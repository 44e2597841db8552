"""Joint moments in the data model: the shipped moments, the readers and their checks."""
from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from exodesign.errors import GaitDataError
from exodesign.gait import load_gait_files
from exodesign.gait.csv_io import write_angle_csv
from exodesign.gait.cycles import close_cycle
from exodesign.gait.datasets import (data_dir, load_fukuchi_running, load_lencioni_walking, load_wbds_walking,
                                     running_moment_template)
from exodesign.gait.moments import MAX_PER_KG, check_moments, read_moment_csv, read_moment_sto
from exodesign.gait.population import reference_moments
from exodesign.gait.opensim_io import read_opensim_table
from exodesign.gait.population import GaitSet, load_population, rescale_gaitset

pytestmark = pytest.mark.fast

PCOLS = [f"p{i:03d}" for i in range(101)]


def test_every_shipped_cycle_has_moments_and_the_documented_peaks():
    """The datasets' own checks (their ATTRIBUTION.md): ankle plantarflexor peak per cycle."""
    le, wb, fu = load_lencioni_walking(), load_wbds_walking(), load_fukuchi_running()
    for ds in (le, wb, fu):
        assert ds.cycles.has_moments.all(), ds.name
    peak = le.cycles.moments[:, :, 2].min(axis=1)
    assert peak.mean() == pytest.approx(-1.22, abs=0.01) and peak.std(ddof=1) == pytest.approx(0.17, abs=0.01)
    wpeak = wb.cycles.moments[::2, :, 2].min(axis=1)                # one RL-mean cycle per subject
    assert len(wpeak) == 42 and wpeak.mean() == pytest.approx(-1.42, abs=0.01)
    assert np.array_equal(wb.cycles.moments[0::2], wb.cycles.moments[1::2])   # both legs get the mean
    assert (fu.cycles.moment_source == fu.cycles.moment_source[0]).all() and "template" in fu.cycles.moment_source[0]


def test_lencioni_moments_are_the_csv_rows_joined_on_subject_cycle_and_foot():
    df = pd.read_csv(data_dir() / "lencioni-moments" / "lencioni2019_walking_moments_101pts.csv")
    le = load_lencioni_walking()
    info = le.cycles.info
    subj = le.subjects["source_subject"].str.removeprefix("Subject").astype(int).to_numpy()[le.cycles.subject_index]
    for i in (0, 100, 308):
        rows = df[(df["subject"] == subj[i]) & (df["cycle"] == info["cycle"][i]) & (df["foot"] == info["foot"][i])]
        raw = np.stack([rows[rows["variable"] == v][PCOLS].to_numpy(float)[0]
                        for v in ("hip_flex_moment", "knee_flex_moment", "ankle_dorsi_moment")], axis=1)
        closed, _ = close_cycle(raw[None])
        np.testing.assert_allclose(le.cycles.moments[i], closed[0], rtol=0, atol=1e-12)


def test_gaitset_moments_are_per_kg_times_mass_and_follow_a_rescaled_mass():
    gs = load_population("default").gait("walking")
    assert gs.has_moments.all()
    np.testing.assert_allclose(gs.moments, gs.moments_per_kg * gs.mass_kg[:, None, None], rtol=1e-15)
    big = rescale_gaitset(gs, 2.0, mass="bmi")
    ratio = (2.0 / gs.height_m) ** 2
    np.testing.assert_allclose(big.moments, gs.moments * ratio[:, None, None], rtol=1e-12)
    one = gs.select(gs.subject_ids[:3])
    np.testing.assert_array_equal(one.moments_per_kg, gs.moments_per_kg[:3])
    both = GaitSet.concat(gs.select(gs.subject_ids[:2]), gs.select(gs.subject_ids[5:7]))
    np.testing.assert_array_equal(both.moments_per_kg[2:], gs.moments_per_kg[5:7])


def test_running_template_is_one_closed_cycle_with_the_stance_where_the_force_is():
    t = running_moment_template(101)
    assert t.shape == (101, 3) and np.array_equal(t[0], t[-1])
    i = int(np.argmin(t[:, 2]))
    assert 8 <= i <= 30 and t[i, 2] == pytest.approx(-3.13, abs=0.01)     # contact 0–35 % of the cycle
    assert (np.abs(t) <= MAX_PER_KG).all()


def test_opensim_inverse_dynamics_signs_and_mass():
    path = data_dir() / "opensim-gait2392-moments" / "gait2392_subject01_walk1_inverse_dynamics.sto"
    raw = read_opensim_table(path)
    ms = read_moment_sto(path, "R", knee_sign="flexion_negative", mass_kg=72.6)
    np.testing.assert_allclose(ms.per_kg[:, 0], raw.column("hip_flexion_r_moment") / 72.6, rtol=1e-15)
    np.testing.assert_allclose(ms.per_kg[:, 1], -raw.column("knee_angle_r_moment") / 72.6, rtol=1e-15)
    np.testing.assert_allclose(ms.per_kg[:, 2], raw.column("ankle_angle_r_moment") / 72.6, rtol=1e-15)
    assert ms.per_kg[:, 2].min() == pytest.approx(-1.77, abs=0.01)          # the README's plantarflexor peak
    bm = read_moment_sto(data_dir() / "bmclab-running-pilot" / "bmclab_run_inverse_dynamics.sto", "R",
                         knee_sign="flexion_positive", mass_kg=70.0)
    sag = pd.read_csv(data_dir() / "bmclab-running-pilot" / "bmclab_run_sagittal.csv")
    np.testing.assert_allclose(bm.per_kg[:, 1], sag["knee_flex_moment_r_Nm_kg"], atol=5e-6)   # its 5-decimal CSV
    with pytest.raises(GaitDataError, match="knee moment's sign follows the knee angle's"):
        read_moment_sto(path, "R", knee_sign=None, mass_kg=72.6)
    with pytest.raises(GaitDataError, match="mass_kg"):
        read_moment_sto(path, "R", knee_sign="flexion_negative", mass_kg=None)


def _shipped_cycle():
    le = load_lencioni_walking()
    return le, 0, le.cycles.moments[0]


@pytest.mark.parametrize("change, message", [
    (lambda m: m * 70.0, "N·m given as N·m/kg"),
    (lambda m: m * np.array([1, 1, -1]), "ankle_dorsi_moment: .*sign looks inverted \\(plantarflexor moment positive"),
    (lambda m: m[:, [2, 1, 0]], "columns swapped"),
    (lambda m: m * 0.01, "not a loaded stride"),
    (lambda m: np.where(np.arange(101)[:, None] == 40, np.nan, m), "NaN at row 41"),
])
def test_check_moments_names_the_column_and_the_cause(change, message):
    m = load_population("default").gait("walking").moments_per_kg[:5]
    check_moments("f.csv", m, "walking", reference_moments("walking", m.shape[-2]))   # the shipped ones pass
    bad = np.stack([change(x) for x in m])
    with pytest.raises(GaitDataError, match=message):
        check_moments("f.csv", bad, "walking", reference_moments("walking", m.shape[-2]))


def test_user_phase_files_with_a_moment_csv_round_trip(tmp_path):
    le = load_lencioni_walking()
    i = 0
    mass = float(le.subjects["mass_kg"][le.cycles.subject_index[i]])
    phase = np.linspace(0, 1, 101)
    write_angle_csv(tmp_path / "angles.csv", le.cycles.angles[i], phase=phase)
    m = le.cycles.moments[i] * mass
    pd.DataFrame({"phase": phase, "hip_flex_moment_Nm": m[:, 0], "knee_flex_moment_Nm": m[:, 1],
                  "ankle_dorsi_moment_Nm": m[:, 2]}).to_csv(tmp_path / "moments.csv", index=False)
    gs = load_gait_files(tmp_path / "angles.csv", gait="walking", height_m=1.7, mass_kg=mass, duration_s=1.1,
                         moments=tmp_path / "moments.csv")
    np.testing.assert_allclose(gs.moments_per_kg[0], le.cycles.moments[i], rtol=0, atol=1e-12)
    np.testing.assert_allclose(gs.moments[0], m, rtol=1e-12, atol=1e-12)
    # without a unit in the header the unit must be given; N·m needs the mass
    pd.DataFrame({"phase": phase, "hip_flex_moment": m[:, 0], "knee_flex_moment": m[:, 1],
                  "ankle_dorsi_moment": m[:, 2]}).to_csv(tmp_path / "bare.csv", index=False)
    with pytest.raises(GaitDataError, match="bare.csv: hip_flex_moment: no unit"):
        read_moment_csv(tmp_path / "bare.csv")
    with pytest.raises(GaitDataError, match="mass_kg"):
        read_moment_csv(tmp_path / "bare.csv", units="N*m")
    ms = read_moment_csv(tmp_path / "bare.csv", units="N*m", mass_kg=mass)
    np.testing.assert_allclose(ms.per_kg, le.cycles.moments[i], rtol=1e-12)
    pd.DataFrame({"phase": phase, "hip_flex_moment_Nm": m[:, 0],
                  "knee_flex_moment_Nm": m[:, 1]}).to_csv(tmp_path / "two.csv", index=False)
    with pytest.raises(GaitDataError, match="two.csv: ankle_dorsi_moment: missing column"):
        read_moment_csv(tmp_path / "two.csv")


def test_a_moment_record_that_covers_no_cut_cycle_is_refused():
    d = data_dir()
    with pytest.raises(GaitDataError, match="covers none of the cycles cut from the angles"):
        load_gait_files(d / "opensim-gait2392-walking" / "gait2392_subject01_walk1_ik.mot", gait="walking",
                        height_m=1.803, mass_kg=72.6, model="gait2392",
                        grf=d / "opensim-gait2392-walking" / "gait2392_subject01_walk1_grf.mot",
                        moments=d / "opensim-gait2392-moments" / "gait2392_subject01_walk1_inverse_dynamics.sto")
