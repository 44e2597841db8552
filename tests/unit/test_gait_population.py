"""Populations and GaitSets: counts, shapes, rates, selection, tidy tables, user files."""
from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from exodesign.errors import GaitDataError
from exodesign.gait import (ANGLE_NAMES, GAITS, Cycles, GaitSet, Population, load_gait_files,
                            load_population)
from exodesign.gait.csv_io import write_angle_csv
from exodesign.gait.datasets import data_dir, load_lencioni_walking, load_opensim_example

pytestmark = pytest.mark.fast

DATA = data_dir()


@pytest.fixture(scope="module")
def default():
    return load_population("default")


def test_constants():
    assert GAITS == ("walking", "running")
    assert ANGLE_NAMES == ("hip_flexion", "knee_flexion", "ankle_dorsiflexion")


def test_default_population_counts_and_shapes(default):
    assert default.gaits == ("walking", "running")
    w, r = default.gait("walking"), default.gait("running")
    assert w.n_subjects == 42 + 11 and r.n_subjects == 45
    assert (w.subjects.dataset == "wbds-walking").sum() == 42
    assert (w.subjects.dataset == "lencioni-walking").sum() == 11
    assert w.subjects.adult.all() and r.subjects.adult.all()
    # cycles: 84 WBDS + every cycle of the 11 Lencioni adults (counted from the file)
    long = pd.read_csv(DATA / "lencioni-walking" / "lencioni2019_walking_sagittal_101pts.csv")
    tab = pd.read_csv(DATA / "lencioni-walking" / "lencioni2019_subjects.csv")
    adults = set(tab.subject[tab.age >= 18])
    n_adult_cycles = long[long.subject.isin(adults)].groupby(["subject", "cycle", "foot"]).ngroups
    assert w.cycles.n_cycles == 84 + n_adult_cycles
    assert int(w.n_cycles.sum()) == w.cycles.n_cycles
    assert r.cycles.n_cycles == 217 and int(r.n_cycles.sum()) == 217
    for gs in (w, r):
        s = gs.n_subjects
        assert gs.n_samples == 101 and gs.phase.shape == (101,)
        assert gs.phase[0] == 0.0 and gs.phase[-1] == 1.0
        for arr in (gs.angles, gs.angles_sd, gs.rates):
            assert arr.shape == (s, 101, 3) and arr.dtype == np.float64
        assert gs.duration_s.shape == gs.duration_source.shape == gs.n_cycles.shape == (s,)
        assert gs.height_m.shape == gs.mass_kg.shape == (s,)
        np.testing.assert_array_equal(gs.angles[:, -1], gs.angles[:, 0])
        cols = {"subject_id", "dataset", "height_m", "mass_kg", "sex", "age", "adult",
                "leg_length_m"}
        assert cols <= set(gs.subjects.columns)
    assert set(w.duration_source) == {"alexander1984", "cadence"}
    assert default.n_subjects == 98


def test_other_populations():
    a = load_population("all")
    assert a.gait("walking").n_subjects == 42 + 27
    assert (~a.gait("walking").subjects.adult).sum() == 16
    le = load_population("lencioni")
    assert le.gaits == ("walking",) and le.gait("walking").cycles.n_cycles == 309
    assert load_population("wbds").gait("walking").n_subjects == 42
    assert load_population("fukuchi").gaits == ("running",)
    with pytest.raises(ValueError, match="unknown population"):
        load_population("everyone")
    with pytest.raises(KeyError, match="running"):
        le.gait("running")


def test_arrays_are_read_only_and_cached(default):
    gs = default.gait("walking")
    for arr in (gs.angles, gs.rates, gs.duration_s, gs.cycles.angles, gs.height_m):
        with pytest.raises(ValueError):
            arr[0] = 0
    again = load_population("default")
    assert again.gait("walking").angles is gs.angles          # cached, shared read-only
    assert again.gait("walking").subjects is not gs.subjects  # tables are fresh copies


def test_mean_sd_and_duration_per_subject(default):
    gs = default.gait("walking")
    c = gs.cycles
    for i in (0, 45, gs.n_subjects - 1):
        sel = c.subject_index == i
        np.testing.assert_allclose(gs.angles[i], c.angles[sel].mean(0), atol=1e-15)
        np.testing.assert_allclose(gs.angles_sd[i], c.angles[sel].std(0, ddof=1), atol=1e-15)
        assert gs.duration_s[i] == pytest.approx(c.duration_s[sel].mean())


def test_rates_are_the_time_derivative_of_the_mean_cycle(default):
    for g in default.gaits:
        gs = default.gait(g)
        it = gs.interpolant()
        np.testing.assert_array_equal(it.angles(gs.phase), gs.angles)
        h = 1e-6
        fd = (it.angles(gs.phase + h) - it.angles(gs.phase - h)) / (2 * h)
        fd /= gs.duration_s[:, None, None]
        scale = np.abs(gs.rates).max(axis=1, keepdims=True)
        assert np.all(np.abs(gs.rates - fd) <= 1e-6 * scale)
        # coarse, independent: np.gradient of the samples over time
        dt = gs.duration_s[:, None, None] * (gs.phase[1] - gs.phase[0])
        grad = np.gradient(np.asarray(gs.angles), axis=1) / dt
        inner = slice(2, -2)
        err = np.abs(grad[:, inner] - gs.rates[:, inner])
        assert np.median(err / scale) < 0.01


def test_running_is_faster_than_walking(default):
    w, r = default.gait("walking"), default.gait("running")
    assert np.median(r.duration_s) < np.median(w.duration_s)
    assert np.median(np.abs(r.rates).max(axis=1)[:, 1]) > np.median(np.abs(w.rates).max(axis=1)[:, 1])


def test_n_samples_resampling():
    p51 = load_population("lencioni", n_samples=51)
    p101 = load_population("lencioni")
    a51 = p51.gait("walking").angles
    a101 = p101.gait("walking").angles
    assert a51.shape == (27, 51, 3)
    np.testing.assert_allclose(a51, a101[:, ::2], atol=1e-12)


def test_select(default):
    w = default.gait("walking")
    ids = list(w.subjects.subject_id[[3, 10, 50]])
    sub = w.select(subject_ids=ids)
    assert sub.subject_ids == ids and sub.cycles.n_cycles == int(w.n_cycles[[3, 10, 50]].sum())
    np.testing.assert_array_equal(sub.angles, w.angles[[3, 10, 50]])
    np.testing.assert_array_equal(sub.rates, w.rates[[3, 10, 50]])
    m = w.height_m > 1.75
    assert w.select(mask=m).n_subjects == int(m.sum())
    with pytest.raises(KeyError):
        w.select(subject_ids=["nobody"])
    p = default.select(dataset="lencioni-walking")
    assert p.gaits == ("walking",) and p.gait("walking").n_subjects == 11
    tall = default.select(height_range_m=(1.80, 2.0))
    for g in tall.gaits:
        assert (tall.gait(g).height_m >= 1.80).all()
    kids = load_population("all").select(adult=False)
    assert kids.gait("walking").n_subjects == 16 and kids.gaits == ("walking",)
    one = default.select(subject_ids=["fukuchi-run-g02s01"])
    assert one.gaits == ("running",) and one.gait("running").n_cycles[0] == 5


def test_to_dataframe_row_counts(default):
    df = default.to_dataframe()
    s_w, s_r = default.gait("walking").n_subjects, default.gait("running").n_subjects
    assert len(df) == (s_w + s_r) * 101 * 3
    assert {"subject_id", "gait", "sample", "phase", "angle", "value_rad", "sd_rad",
            "value_deg"} <= set(df.columns)
    np.testing.assert_allclose(df.value_deg, np.degrees(df.value_rad))
    one = df[(df.subject_id == "wbds-walk-s01") & (df.angle == "knee_flexion")]
    np.testing.assert_array_equal(one.value_rad, default.gait("walking").angles[0, :, 1])
    cyc = default.to_dataframe(cycles=True)
    k = default.gait("walking").cycles.n_cycles + default.gait("running").cycles.n_cycles
    assert len(cyc) == k * 101 * 3
    subj = default.subjects
    assert len(subj) == s_w + s_r and subj.subject_id.is_unique


def test_population_from_gaitsets_joins_same_gait():
    le = load_lencioni_walking()
    gs = GaitSet.from_dataset(le)
    a = gs.select(mask=gs.subjects.adult.to_numpy())
    b = gs.select(mask=~gs.subjects.adult.to_numpy())
    p = Population.from_gaitsets(a, b)
    joined = p.gait("walking")
    assert joined.n_subjects == 27 and joined.cycles.n_cycles == 309
    order = [gs.subject_ids.index(s) for s in joined.subject_ids]
    np.testing.assert_array_equal(joined.angles, gs.angles[order])


def test_gaitset_from_user_cycles():
    tau = np.linspace(0, 1, 101)
    base = np.stack([0.3 * np.cos(2 * np.pi * tau), 0.6 - 0.5 * np.cos(2 * np.pi * tau),
                     0.1 * np.sin(2 * np.pi * tau)], -1)
    with pytest.raises(GaitDataError, match="not closed"):
        GaitSet.from_cycles("walking", pd.DataFrame({"subject_id": ["me"], "height_m": [1.7]}),
                            Cycles(base[None] + np.linspace(0, 1e-3, 101)[None, :, None],
                                   [1.0], ["study"], [0], ["R"], [np.nan], ["a"]))
    base[-1] = base[0]                       # cos(2π) is not exactly 1 in floating point
    cyc = Cycles(angles=np.stack([base, base * 1.1]), duration_s=[1.0, 1.2],
                 duration_source=["study", "study"], subject_index=[0, 0], side=["R", "L"],
                 speed_mps=[np.nan, np.nan], source=["a", "b"])
    subjects = pd.DataFrame({"subject_id": ["me"], "height_m": [1.7], "mass_kg": [70.0]})
    gs = GaitSet.from_cycles("walking", subjects, cyc)
    np.testing.assert_allclose(gs.angles[0], base * 1.05)
    assert gs.duration_s[0] == pytest.approx(1.1) and gs.n_cycles[0] == 2
    # hip rate from the analytic derivative: d/dt 0.3·1.05 cos(2πτ) = −0.315·2π sin(2πτ)/T
    np.testing.assert_allclose(gs.rates[0, :, 0], -0.315 * 2 * np.pi * np.sin(2 * np.pi * tau) / 1.1,
                               atol=1e-3)


def test_load_gait_files_opensim_with_grf():
    ex = load_opensim_example("gait2392")
    ik, grf = ex.tables["coordinates"].path, ex.tables["grf"].path
    gs = load_gait_files(ik, gait="walking", height_m=1.803, mass_kg=72.6, model="gait2392",
                         grf=grf, side="R", lowpass_hz="none")
    assert gs.n_subjects == 1 and gs.cycles.n_cycles == 1
    np.testing.assert_array_equal(gs.angles[0], ex.cycles.angles[0])
    filtered = load_gait_files(ik, gait="walking", height_m=1.803, mass_kg=72.6, model="gait2392", grf=grf)
    np.testing.assert_allclose(filtered.angles[0], ex.cycles.angles[0], atol=np.radians(2.0))
    assert gs.duration_s[0] == pytest.approx(ex.cycles.duration_s[0])
    assert gs.duration_source[0] == "time_column"


def test_load_gait_files_csv_round_trip(tmp_path):
    le = GaitSet.from_dataset(load_lencioni_walking())
    paths = []
    for k in range(3):
        p = tmp_path / f"cycle{k}.csv"
        write_angle_csv(p, le.cycles.angles[k], phase=np.linspace(0, 1, 101))
        paths.append(p)
    gs = load_gait_files(paths, gait="walking", height_m=1.81, duration_s=1.05,
                         subject_id="lencioni-copy")
    np.testing.assert_allclose(gs.cycles.angles, le.cycles.angles[:3], atol=1e-12)
    assert gs.duration_source[0] == "study" and gs.subject_ids == ["lencioni-copy"]
    gs2 = load_gait_files(paths[0], gait="walking", height_m=1.81, speed_mps=1.3)
    assert gs2.duration_source[0] == "alexander1984"
    assert gs2.duration_s[0] == pytest.approx(
        2.3 * 0.53 * 1.81 * (1.3 ** 2 / (9.81 * 0.53 * 1.81)) ** 0.3 / 1.3)


@pytest.mark.parametrize("kw, error, says", [
    ({"dataset": "WBDS"}, KeyError, "unknown dataset 'WBDS'"),
    ({"gaits": "walk"}, KeyError, "unknown gait 'walk'"),
    ({"height_range_m": (160, 180)}, ValueError, "centimetres given?"),
])
def test_population_select_names_a_typo(kw, error, says):
    from exodesign.gait import load_population

    with pytest.raises(error, match=says):
        load_population("default").select(**kw)


def _same_population(a, b):
    assert a.gaits == b.gaits and a.name == b.name
    for g in a.gaits:
        x, y = a.gait(g), b.gait(g)
        pd.testing.assert_frame_equal(x.subjects, y.subjects)
        for f in ("angles", "angles_sd", "rates", "duration_s", "n_cycles", "moments_per_kg", "phase", "height_m",
                  "mass_kg"):
            u, v = getattr(x, f), getattr(y, f)
            assert np.array_equal(np.asarray(u), np.asarray(v), equal_nan=np.asarray(u).dtype.kind == "f"), (g, f)
            if isinstance(u, np.ndarray):
                assert not u.flags.writeable, (g, f)


def test_the_population_cache_gives_the_processed_data_exactly(tmp_path, monkeypatch):
    """A second process reads the processed population from the cache folder: the same arrays and
    tables as reading the data files, read-only; a damaged cache file is read past and replaced."""
    from exodesign.gait import population as P

    monkeypatch.setenv(P.CACHE_ENV, "")                  # no cache: straight from the data files
    P._population.cache_clear()
    fresh = P._population("lencioni", 101)
    monkeypatch.setenv(P.CACHE_ENV, str(tmp_path))
    P._population.cache_clear()
    written = P._population("lencioni", 101)             # read from the files, stored
    (cached_file,) = tmp_path.glob("population-lencioni-101-*.pickle")
    stale = tmp_path / "population-lencioni-101-0123456789abcdef.pickle"      # an earlier build's
    stale.write_bytes(b"old")
    P._population.cache_clear()
    cached = P._population("lencioni", 101)              # from the cache
    _same_population(fresh, written)
    _same_population(fresh, cached)
    cached_file.write_bytes(b"not a pickle")
    P._population.cache_clear()
    _same_population(fresh, P._population("lencioni", 101))
    assert cached_file.read_bytes() != b"not a pickle"
    assert not stale.exists()                            # replaced builds are removed when one is written
    P._population.cache_clear()


def test_the_cache_key_changes_with_the_data(tmp_path, monkeypatch):
    from exodesign.gait import population as P

    key = P._population_key("lencioni", 101)
    assert key == P._population_key("lencioni", 101) and key != P._population_key("lencioni", 51)
    monkeypatch.setattr(P.np, "__version__", "0.0-other")
    assert P._population_key("lencioni", 101) != key
