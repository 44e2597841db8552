"""--format mot: the population's mean cycles, read back exactly in the exported model's signs."""
from __future__ import annotations

import numpy as np
import pytest

from exodesign.engines.opensim_model import COORDINATE_NAMES, model_angles
from exodesign.export import export, mean_cycle
from exodesign.gait import read_opensim_table

from .conftest import TOL, make_run_folder, record

pytestmark = pytest.mark.fast


def mot_angles(path, knee="flexion"):
    """(time [T], model angles [T, 3] rad) of an exported .mot."""
    t = read_opensim_table(path)
    assert t.in_degrees is True
    assert t.labels == ["time", *COORDINATE_NAMES[knee]]
    q = np.radians(np.column_stack([t.column(c) for c in COORDINATE_NAMES[knee]]))
    return t.time, model_angles(q, knee)


def _check_against(path, gs, knee="flexion"):
    time, angles = mot_angles(path, knee)
    want = np.asarray(gs.angles, float).mean(axis=0)
    err = np.abs(angles - want).max()
    record(f"mot angles vs population mean [rad] ({knee})", err)
    assert err < TOL
    assert np.allclose(angles[0], angles[-1], atol=TOL, rtol=0)          # one closed cycle
    duration = float(np.mean(gs.duration_s))
    assert np.abs(time - np.asarray(gs.phase) * duration).max() < 1e-12
    assert time[0] == 0.0 and time[-1] == pytest.approx(duration, abs=1e-12)


def test_design_file_mot_is_the_default_population(design_file, population, tmp_path):
    paths = export(design_file, None, "mot", tmp_path / "walk.mot")
    assert paths == [tmp_path / "walk_walking.mot", tmp_path / "walk_running.mot"]
    for path, g in zip(paths, ("walking", "running")):
        _check_against(path, population.gait(g))
        text = path.read_text()
        assert "inDegrees=yes" in text and f"mean {g} cycle over {population.gait(g).n_subjects} subjects" in text
    assert sorted(p.name for p in tmp_path.iterdir()) == ["walk_running.mot", "walk_walking.mot"]


def test_one_gait_writes_exactly_out(design_file, population, tmp_path):
    paths = export(design_file, None, "mot", tmp_path / "run.mot", gait="running")
    assert paths == [tmp_path / "run.mot"]
    _check_against(paths[0], population.gait("running"))


def test_gait2392_knee_sign(design_file, population, tmp_path):
    path = export(design_file, None, "mot", tmp_path / "w.mot", gait="walking", knee="gait2392")[0]
    _check_against(path, population.gait("walking"), knee="gait2392")
    t = read_opensim_table(path)
    assert t.column("knee_angle").min() < -30       # negative in flexion
    t_flex = read_opensim_table(export(design_file, None, "mot", tmp_path / "f.mot", gait="walking")[0])
    assert np.array_equal(t.column("knee_angle"), -t_flex.column("knee_flexion"))


def test_run_mot_is_the_run_population(tmp_path):
    """A run's .mot is its study's population after the filters (here: a subject pattern and a
    study duration), rebuilt from study.resolved.yaml."""
    from exodesign.optimize.setup import select_gaits
    from exodesign.study import load_study

    run = make_run_folder(tmp_path / "run", study_changes={"population.subjects": ["wbds-*", "fukuchi-run-g01*"],
                                                           "gaits.running.duration_s": 0.7})
    paths = export(run, "recommended", "mot", tmp_path / "out" / "cycles.mot")
    assert [p.name for p in paths] == ["cycles_walking.mot", "cycles_running.mot"]
    study, _ = load_study(run / "study.resolved.yaml")
    gaits = select_gaits(study)
    for path, g in zip(paths, ("walking", "running")):
        _check_against(path, gaits[g])
    assert all(i.startswith("wbds-") for i in gaits["walking"].subject_ids)
    time, _ = mot_angles(paths[1])
    assert time[-1] == pytest.approx(0.7, abs=1e-12)


def test_mean_cycle_helper(population):
    gs = population.gait("walking")
    t, a, dur = mean_cycle(gs)
    assert a.shape == (gs.n_samples, 3) and t.shape == (gs.n_samples,)
    assert dur == pytest.approx(float(np.mean(gs.duration_s)))
