"""A design's pneumatics per wearer: the table agrees with its sub-models, wearer by wearer."""
from __future__ import annotations

import numpy as np
import pytest

from exodesign.air import air_per_stride, free_air_litres, muscle_volume
from exodesign.assistance import AssistWindow, asked_moments
from exodesign.errors import DesignError
from exodesign.gait.population import load_population
from exodesign.kinematics import evaluate
from exodesign.pneumatics import pneumatic_table, size_arrays
from exodesign.presets import paper_design
from exodesign.pressures import design_pressures

WINDOWS = [AssistWindow("ankle", "plantarflexion", 0.3, 0.40, 0.62), AssistWindow("hip", "flexion", 0.2, 0.50, 0.75)]


@pytest.fixture(scope="module")
def walking():
    return load_population("default").gait("walking")


def test_the_table_is_its_sub_models_per_wearer(walking):
    d = paper_design()
    tab = pneumatic_table(d, walking, WINDOWS)
    assert len(tab) == walking.n_subjects and list(tab["subject_id"]) == walking.subject_ids
    kin = evaluate(d, walking)
    sz = size_arrays(d)
    res = design_pressures(asked_moments(walking.moments, walking.phase, WINDOWS), kin.contraction, kin.moment_arm,
                           sz["diameter"], sz["braid_angle"], sz["k"], 0.2e5, sz["max_pressure"])
    np.testing.assert_allclose(tab["peak_pressure_bar.gastrocnemius"], res.pressure[0, :, :, 4].max(axis=1) / 1e5,
                               rtol=1e-15)
    V = muscle_volume(kin.contraction, kin.rest_length[:, None, None, :], sz["diameter"], sz["braid_angle"])
    iso, _ = air_per_stride(res.pressure, V, axis=2)
    np.testing.assert_allclose(tab["air_nl_per_stride.gastrocnemius"], free_air_litres(iso[0, :, 4]), rtol=1e-15)
    per_muscle = tab[[f"air_nl_per_stride.{m}" for m in ("gluteus_maximus", "iliopsoas", "hamstring", "quadriceps",
                                                          "gastrocnemius", "tibialis_anterior")]].sum(axis=1, skipna=False)
    np.testing.assert_allclose(tab["air_nl_per_stride.isothermal"], per_muscle, rtol=1e-12)   # NaN where NaN
    assert (tab["feasible_share.knee"] == 1.0).all() and (tab["assistance_reached.knee"] == 1.0).all()
    assert (tab["feasible_share.ankle"] > 0.5).all() and (tab["peak_pressure_bar.gastrocnemius"] <= 6.0 + 1e-9).all()
    assert (tab["work_j.ankle.positive"] > 0).all()
    ok = tab["air_nl_per_stride.isothermal"].notna()
    assert (tab.loc[ok, "air_nl_per_stride.adiabatic"] <= tab.loc[ok, "air_nl_per_stride.isothermal"]).all()


def test_a_muscle_without_a_catalogue_size_and_wearers_without_moments_are_refused(walking):
    from dataclasses import replace

    d = paper_design()
    bare = replace(d, muscles=tuple(replace(m, size=None) if i == 4 else m for i, m in enumerate(d.muscles)))
    with pytest.raises(DesignError, match="muscles.gastrocnemius.size"):
        pneumatic_table(bare, walking, WINDOWS)
    none = replace(walking, moments_per_kg=np.full(walking.angles.shape, np.nan))
    with pytest.raises(DesignError, match="have no joint moments"):
        pneumatic_table(d, none, WINDOWS)
