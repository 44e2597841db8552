"""From a study to its population: filters, resampling over a height distribution, durations."""
from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pytest

from exodesign.errors import InputError
from exodesign.optimize.setup import build_problem, select_gaits
from exodesign.study import study_from_dict

pytestmark = pytest.mark.fast

SPACE = {"variables": [{"delta_m": [-0.01, 0.01]}]}


def _study(**kw):
    return study_from_dict({"name": "s", "design_space": SPACE, **kw})


def test_default_population_is_the_adults():
    g = select_gaits(_study())
    assert g["walking"].n_subjects == 53 and g["running"].n_subjects == 45
    assert g["walking"].subjects["adult"].all()


def test_all_population_with_children_and_a_height_filter():
    g = select_gaits(_study(population={"name": "all", "adults_only": False, "height_range_m": [1.2, 1.6]},
                            gaits={"walking": {}}, objectives=["walking_velocity"]))
    h = g["walking"].height_m
    assert h.min() >= 1.2 and h.max() <= 1.6
    assert (~g["walking"].subjects["adult"]).any()          # children are in the shipped data


def test_resampling_is_seeded_and_follows_the_distribution():
    spec = {"resample": {"n": 2000, "height_mean_m": 1.75, "height_sd_m": 0.07, "seed": 4}}
    a = select_gaits(_study(population=spec))
    b = select_gaits(_study(population=spec))
    c = select_gaits(_study(population={"resample": {**spec["resample"], "seed": 5}}))
    for g in ("walking", "running"):
        assert a[g].n_subjects == 2000
        np.testing.assert_array_equal(a[g].height_m, b[g].height_m)
        assert not np.array_equal(a[g].height_m, c[g].height_m)
        assert abs(a[g].height_m.mean() - 1.75) < 0.01 and abs(a[g].height_m.std() - 0.07) < 0.01
        # every resampled subject keeps the joint angles of the subject it was drawn from
        src = a[g].subjects["source_subject_id"].iloc[0]
        orig = select_gaits(_study())[g]
        k = list(orig.subjects["subject_id"]).index(src)
        np.testing.assert_array_equal(a[g].angles[0], orig.angles[k])


def test_duration_override_rescales_the_rates():
    base = select_gaits(_study())["walking"]
    over = select_gaits(_study(gaits={"walking": {"duration_s": 1.5}}, objectives=["walking_velocity"]))["walking"]
    assert np.all(over.duration_s == 1.5)
    np.testing.assert_allclose(over.rates, base.rates * (base.duration_s / 1.5)[:, None, None], rtol=1e-15)


def test_a_filter_that_leaves_a_gait_empty_is_an_error():
    with pytest.raises(InputError, match="no running subject"):
        select_gaits(_study(population={"height_range_m": [1.2, 1.6]}))


def test_subject_patterns_and_an_empty_selection():
    g = select_gaits(_study(population={"subjects": ["wbds-walk-s0*", "fukuchi-run-g01s0*"]}))
    assert g["walking"].n_subjects == 9 and g["running"].n_subjects == 9
    with pytest.raises(InputError, match="population"):
        select_gaits(_study(population={"subjects": ["nobody-*"]}))


def test_problem_names_its_constraints():
    p = build_problem(_study(requirements=[{"action": "hip_flexion", "gait": "walking",
                                            "phase_percent": [55, 75], "torque_nm": 3.0}]))
    assert p.constraint_names[-1] == "torque.hip_flexion.walking"
    assert len(p.constraint_names) == 13


def test_problem_refuses_misshapen_or_non_finite_design_vectors():
    p = build_problem(_study())
    x0 = p.space.base_vector()
    n = p.space.n_variables
    for bad, says in ((x0[None, :n - 1], f"[B, {n}]"), (np.where(np.arange(n) == 0, np.nan, x0)[None], "NaN")):
        with pytest.raises(ValueError, match=re.escape(says)):
            p.evaluate(bad)
    with pytest.raises(ValueError, match=re.escape(f"x must be [{n}]")):
        p.space.to_design(x0[:5])
    assert p.evaluate(x0[None]).F.shape == (1, len(p.objective_names))


def test_own_gait_files_join_the_population(tmp_path):
    import shutil

    import exodesign
    from exodesign.study import load_study

    src = Path(exodesign.__file__).parent / "data" / "opensim-gait2392-walking"
    for f in src.glob("*.mot"):
        shutil.copy(f, tmp_path / f.name)
    (tmp_path / "s.yaml").write_text(
        "name: s\npopulation:\n  subjects: ['wbds-walk-s0*', 'fukuchi-run-g01s0*']\n  files:\n"
        "    - {paths: [gait2392_subject01_walk1_ik.mot], gait: walking, height_m: 1.803, mass_kg: 72.6,\n"
        "       subject_id: me, model: gait2392, grf: gait2392_subject01_walk1_grf.mot}\n"
        "design_space: {variables: [{delta_m: [-0.01, 0.01]}]}\n")
    study, folder = load_study(tmp_path / "s.yaml")
    g = select_gaits(study, str(tmp_path / "s.yaml"), folder)
    assert g["walking"].n_subjects == 10 and "me" in list(g["walking"].subjects["subject_id"])
    me = g["walking"].select(subject_ids=["me"])
    assert me.n_cycles[0] >= 1 and 0.9 < me.duration_s[0] < 1.4      # strides cut at the GRF heel strikes
    text = (tmp_path / "s.yaml").read_text()
    (tmp_path / "s.yaml").write_text(text.replace(", grf: gait2392_subject01_walk1_grf.mot", ""))
    study, folder = load_study(tmp_path / "s.yaml")
    with pytest.raises(InputError, match="time: the record lasts 3.*one walking cycle"):
        select_gaits(study, "s.yaml", folder)          # the whole 3.5 s record is not one stride
    (tmp_path / "s.yaml").write_text(text.replace("grf: gait2392_subject01_walk1_grf", "grf: nope_grf"))
    study, folder = load_study(tmp_path / "s.yaml")
    with pytest.raises(InputError, match="population.files.0.grf"):
        select_gaits(study, "s.yaml", folder)
    (tmp_path / "s.yaml").write_text(text.replace("gait2392_subject01_walk1_ik", "nope"))
    study, folder = load_study(tmp_path / "s.yaml")
    with pytest.raises(InputError, match="population.files.0.paths"):
        select_gaits(study, "s.yaml", folder)


@pytest.mark.parametrize("step", [0.005, 0.01, 0.002, 0.0025])
def test_grid_variables_keep_both_ends_in_optuna(step):
    """A grid step: the base value is a grid point, and optuna's distribution keeps the upper end
    (it drops it, with a warning, when (high − low) is not a multiple of step in decimal)."""
    import warnings

    from optuna.distributions import FloatDistribution

    from exodesign.optimize.space import DesignSpaceMap
    from exodesign.presets import paper_design

    study = study_from_dict({"name": "s", "design_space": {"variables": [
        {"points": ["origin", "insertion", "via"], "coordinates": ["along", "offset"], "delta_m": [-0.03, 0.05],
         "step_m": step}]}})
    space = DesignSpaceMap(study.design_space, paper_design())
    assert len(space.variables) >= 12
    for v in space.variables:
        n = (v.high - v.low) / step
        assert abs(n - round(n)) < 1e-9 and round(n) >= 1
        k = (v.base - v.low) / step
        assert abs(k - round(k)) < 1e-9                              # the base design lies on the grid
        with warnings.catch_warnings():
            warnings.simplefilter("error")                            # optuna warns when it moves `high`
            d = FloatDistribution(v.low, v.high, step=step)
        assert d.high == v.high and d.low == v.low
