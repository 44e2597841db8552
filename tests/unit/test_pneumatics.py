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
from exodesign.pressures import assistance_reached, design_pressures

pytestmark = pytest.mark.fast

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


def _perturbed(n: int, seed: int = 0):
    """n designs: the paper preset with attachments moved by up to ±1.5 cm and rest lengths scaled."""
    from dataclasses import replace

    from exodesign.kinematics import DesignBatch

    base = DesignBatch.from_designs([paper_design()])
    rng = np.random.default_rng(seed)
    rep = lambda a: np.repeat(a, n, axis=0)  # noqa: E731
    return replace(base, prox_scaled=rep(base.prox_scaled) + rng.uniform(-0.015, 0.015, (n,) + base.prox_scaled.shape[1:]),
                   prox_fixed=rep(base.prox_fixed), dist_fixed=rep(base.dist_fixed),
                   dist_scaled=rep(base.dist_scaled) + rng.uniform(-0.015, 0.015, (n,) + base.dist_scaled.shape[1:]),
                   pelvic_tilt=rep(base.pelvic_tilt), reference_height=rep(base.reference_height),
                   rest_length=rep(base.rest_length) * rng.uniform(0.9, 1.1, (n, 6)),
                   tendon_length=rep(base.tendon_length))


def test_the_fused_summary_is_the_numpy_chain_design_by_design_wearer_by_wearer(walking):
    """Every output of the fused kernel equals the numpy sub-models on 12 perturbed designs × 53
    wearers (where the numpy volume exists), with a hip window that wraps through heel strike."""
    from exodesign.kinematics import prepare_gait
    from exodesign.pneumatics import pneumatic_summary
    from exodesign.valves import conductance_for_profile

    windows = WINDOWS + [AssistWindow("knee", "extension", 0.4, 0.9, 0.15)]
    batch = _perturbed(12)
    kin = evaluate(batch, walking)
    s = size_arrays(paper_design())
    asked = asked_moments(walking.moments, walking.phase, windows)
    res = design_pressures(asked, kin.contraction, kin.moment_arm, s["diameter"], s["braid_angle"], s["k"], 0.3e5,
                           s["max_pressure"])
    V = muscle_volume(kin.contraction, kin.rest_length[:, None, None, :], s["diameter"], s["braid_angle"])
    iso, adi = air_per_stride(res.pressure, V, axis=2)
    dur = np.asarray(walking.duration_s)
    cf, ce = conductance_for_profile(res.pressure, V, dur[None, :, None], 6.5e5, 0.25, axis=2)
    got = pneumatic_summary(batch, prepare_gait(walking), asked, dur, kin.rest_length, kin.tendon_length,
                            diameter=s["diameter"], braid_angle=s["braid_angle"], k=s["k"],
                            max_pressure=s["max_pressure"], min_pressure=0.3e5, supply_pressure=6.5e5,
                            critical_ratio=0.25)
    ok = np.isfinite(iso)
    assert ok.mean() > 0.6                        # most muscles of most designs are inside the braid's geometry
    for name, want, have in (("isothermal", iso, got.air_isothermal), ("adiabatic", adi, got.air_adiabatic),
                             ("fill", cf, got.conductance_fill), ("exhaust", ce, got.conductance_exhaust)):
        np.testing.assert_allclose(have[ok], want[ok], rtol=1e-9, atol=0, err_msg=name)
    np.testing.assert_allclose(got.peak_pressure, res.pressure.max(axis=2), rtol=1e-9)
    np.testing.assert_allclose(got.reached, assistance_reached(asked[None], res.delivered, axis=2), rtol=1e-9)
    ask = asked != 0
    infeasible = (~res.feasible & ask[None]).sum(axis=2)
    assert infeasible.sum() > 0                   # the comparison covers samples beyond the maximum pressure
    np.testing.assert_array_equal(got.pressure_violation > 1e-9, infeasible.sum(axis=-1) > 0)
    np.testing.assert_array_equal(got.n_asked, ask.sum(axis=1))
    # a straight braid: the kernel's volume goes to zero, it stays finite
    assert np.isfinite(got.air_isothermal).all() and np.isfinite(got.conductance).all()


def test_a_given_compressor_and_valve_are_compared_with_what_each_wearer_needs(walking):
    from exodesign.valves import C_UNIT

    gs = walking.select(subject_ids=walking.subject_ids[:5])
    tab = pneumatic_table(paper_design(), gs, WINDOWS, compressor_power=400.0, valve_conductance=4.0 * C_UNIT)
    np.testing.assert_allclose(tab["compressor_share"], 400.0 / tab["compressor_power_w"], rtol=1e-15)
    need = tab[[c for c in tab if c.startswith("valve_c_dm3_s_bar.")]].max(axis=1, skipna=False)
    np.testing.assert_allclose(tab["valve_time_ratio"], need / 4.0, rtol=1e-12)
    assert "compressor_share" not in pneumatic_table(paper_design(), gs, WINDOWS)
