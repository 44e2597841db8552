"""Shipped datasets: files, licences, counts, sign sanity against physiology, durations."""
from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from exodesign.gait.cycles import alexander_stride_duration, leg_length_from_height
from exodesign.gait.datasets import (data_dir, load_fukuchi_running, load_lencioni_walking,
                                     load_opensim_example, load_wbds_walking)
from exodesign.gait.validate import max_step

pytestmark = pytest.mark.fast

DATA = data_dir()
MID = 50          # the closure rule leaves the mid-cycle sample unchanged


def peaks(cycles, j):
    """(max value [K] deg, phase % of the max [K], min value, phase % of the min)."""
    a = np.degrees(cycles.angles[:, :, j])
    return a.max(1), a.argmax(1), a.min(1), a.argmin(1)


# ---------------------------------------------------------------- shipped files
@pytest.mark.parametrize("folder, licence", [
    ("fukuchi-running", "LICENSE.txt"), ("wbds-walking", "LICENSE-CC-BY-4.0.txt"),
    ("lencioni-walking", "LICENSE-CC-BY-4.0.txt"), ("opensim-moco-walking", "LICENSE.txt"),
    ("opensim-gait2392-walking", None)])
def test_each_folder_has_attribution_and_licence(folder, licence):
    d = DATA / folder
    att = (d / "ATTRIBUTION.md").read_text()
    assert "Licence" in att and "Source" in att
    if licence:
        assert (d / licence).stat().st_size > 10000
    assert folder in (DATA / "README.md").read_text()


def test_fukuchi_files_are_all_there():
    files = sorted((DATA / "fukuchi-running" / "cycles").glob("*.txt"))
    assert len(files) == 230
    assert len({f.name[:6] for f in files}) == 46


# ---------------------------------------------------------------- Fukuchi running
def test_fukuchi_raw_counts_and_artefacts():
    raw = load_fukuchi_running(artefacts="keep")
    assert len(raw.subjects) == 46 and raw.cycles.n_cycles == 230
    ds = load_fukuchi_running()
    assert len(ds.subjects) == 45 and ds.cycles.n_cycles == 217
    assert "fukuchi-run-g01s23" not in set(ds.subjects.subject_id)
    dropped = ds.dropped[ds.dropped.file != ""]
    assert len(dropped) == 13
    # independent check of the rule on the raw files: the dropped ones jump > 10 deg
    for f in (DATA / "fukuchi-running" / "cycles").glob("*.txt"):
        d = pd.read_csv(f, sep="\t")
        step = max_step(d[["Hip_Z", "Knee_Z", "Ankle_Z"]].to_numpy()).max()
        is_dropped = f"fukuchi-running/cycles/{f.name}" in set(dropped.file)
        assert is_dropped == (step > 10.0)
        assert is_dropped or step < 7.5


def test_fukuchi_signs_are_flipped_as_documented():
    ds = load_fukuchi_running()
    i = list(ds.cycles.source).index("fukuchi-running/cycles/g02s05t03.txt")
    d = pd.read_csv(DATA / "fukuchi-running" / "cycles" / "g02s05t03.txt", sep="\t")
    got = np.degrees(ds.cycles.angles[i, MID])
    np.testing.assert_allclose(got, [-d.Hip_Z[MID], d.Knee_Z[MID], -d.Ankle_Z[MID]], atol=1e-12)


def test_fukuchi_sign_sanity_against_running_physiology():
    c = load_fukuchi_running().cycles
    kmax, kat, _, _ = peaks(c, 1)
    assert np.all(kmax > 60) and np.all((kat >= 60) & (kat <= 80))   # swing knee flexion
    assert 85 <= np.median(kmax) <= 130
    hmax, hat, hmin, hmin_at = peaks(c, 0)
    assert 30 <= np.median(hmax) <= 50                                # hip flexion, late swing
    assert np.all((hat >= 70) & (hat <= 95))
    assert np.all((hmin_at >= 30) & (hmin_at <= 55)) and np.median(hmin) < 0   # extension at toe-off
    amax, aat, amin, amin_at = peaks(c, 2)
    assert np.all((aat >= 10) & (aat <= 30)) and np.median(amax) > 15  # stance dorsiflexion
    assert np.all((amin_at >= 30) & (amin_at <= 60)) and np.median(amin) < -10  # push-off


def test_fukuchi_subject_table():
    ds = load_fukuchi_running()
    s = ds.subjects
    meta = pd.read_csv(DATA / "fukuchi-running" / "metadata.txt", sep="\t", index_col=0)
    first = meta.set_index("Filename").loc[[f"{sid[-6:]}t01.txt" for sid in s.subject_id]]
    np.testing.assert_allclose(s.height_m, first.Height / 100.0)      # cm → m
    np.testing.assert_allclose(s.mass_kg, first.Mass)
    assert s.height_m.between(1.60, 1.90).all()
    assert s.adult.all() and (s.leg_length_source == "winter_0.530H").all()
    np.testing.assert_allclose(s.leg_length_m, 0.530 * s.height_m)
    assert s.speed_mps.between(2.4, 2.6).all()
    c = ds.cycles
    assert set(c.duration_source) == {"alexander1984"} and set(c.side) == {"?"}
    h = s.leg_length_m.to_numpy()[c.subject_index]
    np.testing.assert_allclose(c.duration_s, 2.3 * h * (c.speed_mps ** 2 / (9.81 * h)) ** 0.3
                               / c.speed_mps)
    assert np.all((c.duration_s > 0.6) & (c.duration_s < 0.9))


# ---------------------------------------------------------------- WBDS walking
def test_wbds_counts_table_and_units():
    ds = load_wbds_walking()
    s = ds.subjects
    assert len(s) == 42 and ds.cycles.n_cycles == 84
    assert (pd.Series(ds.cycles.side).value_counts() == 42).all()
    assert s.adult.all() and (s.age_group == "Young").sum() == 24
    long = pd.read_csv(DATA / "wbds-walking" / "wbds_walkOC_sagittal_101pts.csv")
    per = long.groupby("subject")[["height_m", "mass_kg"]].first().to_numpy()
    np.testing.assert_allclose(s[["height_m", "mass_kg"]].to_numpy(), per)
    row = long[(long.subject == 7) & (long.side == "L") & (long.variable == "knee_flexion")]
    k = int(np.flatnonzero((ds.subjects.subject_id == "wbds-walk-s07").to_numpy())[0])
    i = int(np.flatnonzero((ds.cycles.subject_index == k) & (ds.cycles.side == "L"))[0])
    assert np.degrees(ds.cycles.angles[i, MID, 1]) == pytest.approx(row[f"p{MID:03d}"].item())
    c = ds.cycles
    assert set(c.duration_source) == {"alexander1984"}
    np.testing.assert_allclose(
        c.duration_s, alexander_stride_duration(c.speed_mps, s.leg_length_m.to_numpy()[c.subject_index]))


@pytest.mark.parametrize("folder, table, column", [
    ("wbds-walking", "wbds_subjects_1-51.csv", "age_group"),
    ("wbds-walking", "wbds_subjects_1-51.csv", "leg_length_m"),
    ("lencioni-walking", "lencioni2019_subjects.csv", "mean_speed_mps"),
    ("lencioni-walking", "lencioni2019_subjects.csv", "standing_ankle_flx")])
def test_subject_table_missing_a_column_names_file_and_column(tmp_path, monkeypatch, folder, table, column):
    """A damaged copy of a shipped subject table: one error naming the file and the column."""
    import shutil

    from exodesign.errors import GaitDataError
    from exodesign.gait import datasets

    shutil.copytree(DATA / folder, tmp_path / folder)
    path = tmp_path / folder / table
    pd.read_csv(path).drop(columns=[column]).to_csv(path, index=False)
    load, cached = {"wbds-walking": (load_wbds_walking, datasets._wbds),
                    "lencioni-walking": (load_lencioni_walking, datasets._lencioni)}[folder]
    monkeypatch.setattr(datasets, "data_dir", lambda: tmp_path)
    cached.cache_clear()
    try:
        with pytest.raises(GaitDataError) as err:
            load()
    finally:
        cached.cache_clear()
    assert str(path) in str(err.value) and column in str(err.value)


def test_wbds_sign_sanity():
    c = load_wbds_walking().cycles
    kmax, kat, _, _ = peaks(c, 1)
    assert np.all((kmax > 45) & (kmax < 85)) and np.all((kat >= 65) & (kat <= 80))
    _, _, hmin, hmin_at = peaks(c, 0)
    assert np.all((hmin_at >= 45) & (hmin_at <= 62))          # peak extension before toe-off
    _, _, amin, amin_at = peaks(c, 2)
    assert np.median(amin_at) == pytest.approx(64, abs=6)     # push-off plantar flexion


# ---------------------------------------------------------------- Lencioni walking
def test_lencioni_counts_and_ankle_offset():
    ds = load_lencioni_walking()
    s = ds.subjects
    assert len(s) == 27 and ds.cycles.n_cycles == 309
    assert s.adult.sum() == 11 and (~s.adult).sum() == 16
    assert (s.age[s.adult] >= 18).all() and (s.age[~s.adult] < 18).all()
    long = pd.read_csv(DATA / "lencioni-walking" / "lencioni2019_walking_sagittal_101pts.csv")
    tab = pd.read_csv(DATA / "lencioni-walking" / "lencioni2019_subjects.csv").set_index("subject")
    info = ds.cycles.info
    for i in (0, 100, 308):
        sid = int(ds.subjects.subject_id[ds.cycles.subject_index[i]].split("-s")[-1])
        rows = long[(long.subject == sid) & (long.cycle == info.cycle[i]) & (long.foot == info.foot[i])]
        rows = rows.set_index("variable")[f"p{MID:03d}"]
        got = np.degrees(ds.cycles.angles[i, MID])
        np.testing.assert_allclose(got, [rows.HipFlx, rows.KneeFlx,
                                         rows.AnkleFlx - tab.standing_ankle_flx[sid]], atol=1e-12)


def test_lencioni_durations_from_cadence():
    c = load_lencioni_walking().cycles
    assert set(c.duration_source) == {"cadence"}
    np.testing.assert_allclose(c.duration_s, 120.0 / c.info.cadence_steps_per_min)
    # independent: stride length / speed gives the same stride time within 7 %
    t2 = c.info.stride_length_m.to_numpy() / c.speed_mps
    assert np.all(np.abs(t2 / c.duration_s - 1) < 0.07)


def test_lencioni_sign_sanity():
    c = load_lencioni_walking().cycles
    kmax, kat, _, _ = peaks(c, 1)
    assert np.median(kmax) > 55 and np.all((kat >= 60) & (kat <= 82))
    _, _, amin, amin_at = peaks(c, 2)
    assert np.median(amin_at) == pytest.approx(63, abs=6) and np.median(amin) < -10
    amax, _, _, _ = peaks(c, 2)
    assert 0 < np.median(amax) < 20         # after subtracting the standing offset


def test_alexander_estimate_against_lencioni_measured_stride_times():
    """Documented in docs/data.md: Alexander (h = 0.530 H) underestimates Lencioni's measured
    stride time by about 10 % on average, by at most about a third."""
    ds = load_lencioni_walking()
    c = ds.cycles
    h = leg_length_from_height(ds.subjects.height_m.to_numpy()[c.subject_index])
    est = alexander_stride_duration(c.speed_mps, h)
    rel = est / c.duration_s - 1
    assert -0.15 < rel.mean() < -0.05
    assert np.abs(rel).max() < 0.35
    assert np.corrcoef(est, c.duration_s)[0, 1] > 0.8          # it tracks speed


# ---------------------------------------------------------------- OpenSim examples
def test_opensim_examples():
    g = load_opensim_example("gait2392")
    assert g.cycles.n_cycles == 2 and g.subjects.height_m[0] == pytest.approx(1.803)
    assert g.series["R"].knee_sign == "flexion_negative"
    m = load_opensim_example("moco")
    assert m.cycles.n_cycles == 0                     # less than one cycle of coordinates
    assert len(m.events["R"]) == 2 and m.series["R"].time_s[0] == pytest.approx(0.45)
    with pytest.raises(ValueError, match="unknown example"):
        load_opensim_example("hamner")
