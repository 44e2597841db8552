"""MuJoCo ``general`` actuators follow the catalogue force law within their stated fit error, and
the exported MJCF, driven at exodesign's pressures, delivers exodesign's joint moments."""
from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

mujoco = pytest.importorskip("mujoco")

from exodesign.actuators import CATALOGUE, mckibben_force  # noqa: E402
from exodesign.assistance import AssistWindow, asked_moments  # noqa: E402
from exodesign.engines._common import FALLBACK_JOINT_RANGE, leg_geometry, muscle_size  # noqa: E402
from exodesign.engines.mujoco_model import mckibben_gain_fits, mjcf_build  # noqa: E402
from exodesign.export import export  # noqa: E402
from exodesign.export.formats import gait_angles, pressure_limits  # noqa: E402
from exodesign.gait import load_population  # noqa: E402
from exodesign.geometry import MUSCLE_NAMES  # noqa: E402
from exodesign.kinematics import evaluate  # noqa: E402
from exodesign.pneumatics import size_arrays  # noqa: E402
from exodesign.presets import paper_design  # noqa: E402
from exodesign.pressures import PAIRS, design_pressures  # noqa: E402

from .._sampling import pick_by_height  # noqa: E402
from .conftest import record  # noqa: E402

pytestmark = [pytest.mark.slow, pytest.mark.engines]

#: Assistance of the moment checks: 30 % of the plantarflexor moment 40–62 %, 20 % of the hip
#: flexor moment 50–75 %, 20 % of the knee extensor moment 0–15 % of the cycle.
WINDOWS = (AssistWindow("ankle", "plantarflexion", 0.3, 0.40, 0.62), AssistWindow("hip", "flexion", 0.2, 0.50, 0.75),
           AssistWindow("knee", "extension", 0.2, 0.0, 0.15))
P_MIN = 0.2e5
#: Wearers of the moment checks, spread over the height range.
N_WEARERS = 4


def mixed_design():
    """The paper preset with all three catalogue sizes: 40 mm gluteus maximus, 10 mm tibialis anterior."""
    d = paper_design()
    new = {"gluteus_maximus": dict(size="40mm", diameter=0.040), "tibialis_anterior": dict(size="10mm", diameter=0.010)}
    muscles = tuple(dataclasses.replace(m, **new.get(m.name, {})) for m in d.muscles)
    return dataclasses.replace(d, muscles=muscles, name="mixed")


DESIGNS = {"paper": paper_design, "mixed": mixed_design}


@pytest.fixture(scope="module", params=sorted(DESIGNS))
def sized_design(request):
    return DESIGNS[request.param]()


@pytest.fixture(scope="module")
def population():
    return load_population("default")


@pytest.fixture(scope="module")
def all_angles(population):
    """Every joint-angle sample [N, 3] of the default population (both gaits): what a design-file export fits over."""
    return gait_angles({g: population.gait(g) for g in population.gaits})


def _force(m, d, qpos, pressure):
    d.qpos[:] = qpos
    d.ctrl[:] = pressure
    if m.na:
        d.act[:] = pressure
    mujoco.mj_forward(m, d)
    return d.actuator_force.copy()


@pytest.mark.parametrize("height", [1.52, 1.75, 1.93])
def test_force_follows_the_catalogue_law_over_the_gait_span(sized_design, all_angles, height):
    """At every joint-angle sample of the population the actuator force equals mckibben_force at
    exodesign's contraction within the stated fit error (max |ΔF| / (peak g · p) ≤ max_rel_error);
    the error is attained (the samples reach the ends of the fitted span)."""
    build = mjcf_build(sized_design, height, gait_angles=all_angles, timeconst=None, max_pressure=8e5)
    m = mujoco.MjModel.from_xml_string(build.text)
    d = mujoco.MjData(m)
    assert m.na == 0                                         # dyntype none: force follows ctrl
    kap = evaluate(sized_design, all_angles[None], np.zeros_like(all_angles)[None],
                   np.array([height])).contraction[0, 0]
    geo = leg_geometry(sized_design, height)
    sizes = [muscle_size(geo, i) for i in range(6)]
    peak = np.array([f.peak for f in build.fits])
    p = 4.0e5
    worst = np.zeros(6)
    for n in range(all_angles.shape[0]):
        F = _force(m, d, all_angles[n], p)
        want = [float(mckibben_force(kap[n, i], p, geo.diameter[i], sizes[i].braid_angle, sizes[i].k))
                for i in range(6)]
        worst = np.maximum(worst, np.abs(F - want) / (peak * p))
    stated = build.max_rel_error
    for i, name in enumerate(MUSCLE_NAMES):
        lo, hi = build.fits[i].contraction_range
        assert lo == kap[:, i].min() and hi == kap[:, i].max(), name
        record("mujoco", f"force fit error {sizes[i].name} (gait span)", worst[i])
    assert np.all(worst <= stated * (1 + 1e-9) + 1e-12), (worst, stated)
    assert np.all(worst >= 0.999 * stated), (worst, stated)


def test_working_range_fit_per_size():
    """Without gait data each gain is fitted over its size's working range: the stated error is
    the size's (independent of l0, D0, l*) and bounds |g_fit − g| there, attained at the ends."""
    d = mixed_design()
    fits = mckibben_gain_fits(d, 1.80)
    geo = leg_geometry(d, 1.80)
    by_size = {}
    for i, f in enumerate(fits):
        size = muscle_size(geo, i)
        assert f.basis == "working range" and f.contraction_range == (-size.max_stretch, size.max_contraction)
        kap = np.linspace(-size.max_stretch, size.max_contraction, 4001)
        L = f.tendon_length + f.rest_length * (1 - kap)
        g = mckibben_force(kap, 1.0, geo.diameter[i], size.braid_angle, size.k)
        err = np.abs(f.fitted(L) - g).max() / np.abs(g).max()
        assert err <= f.max_rel_error * (1 + 1e-9) and err >= 0.999 * f.max_rel_error
        by_size.setdefault(size.name, []).append(f.max_rel_error)
    assert set(by_size) == set(CATALOGUE)
    for name, errs in by_size.items():
        assert max(errs) - min(errs) < 1e-12, name
        record("mujoco", f"force fit error {name} (working range)", errs[0])
    # the text states them
    text = mjcf_build(d, 1.80).text
    assert "working range" in text and f"{fits[0].max_rel_error:.4f}" in text


def test_filtered_act_and_unfiltered_ctrl_give_the_same_force(all_angles):
    """The exported default filters the pressure (force follows act); dyntype none follows ctrl."""
    d0 = paper_design()
    filt = mujoco.MjModel.from_xml_string(mjcf_build(d0, 1.70, gait_angles=all_angles).text)
    none = mujoco.MjModel.from_xml_string(mjcf_build(d0, 1.70, gait_angles=all_angles, timeconst=None).text)
    assert filt.na == 6 and none.na == 0
    assert all(filt.actuator_dyntype[a] == mujoco.mjtDyn.mjDYN_FILTER for a in range(6))
    df, dn = mujoco.MjData(filt), mujoco.MjData(none)
    q, p = np.array([0.3, 0.5, -0.1]), np.array([1.0, 2.0, 3.0, 4.0, 5.0, 6.0]) * 1e5
    df.qpos[:], df.act[:] = q, p
    dn.qpos[:], dn.ctrl[:] = q, p
    mujoco.mj_forward(filt, df)
    mujoco.mj_forward(none, dn)
    assert np.array_equal(df.actuator_force, dn.actuator_force) and np.all(dn.actuator_force > 0)
    assert np.array_equal(df.qfrc_actuator, dn.qfrc_actuator)


def test_joint_ranges(all_angles):
    """Hinge ranges: the gait span ± 10° (qpos = θh, θk, θa), a fixed fallback, or as given."""
    d0 = paper_design()
    b = mjcf_build(d0, 1.70, gait_angles=all_angles)
    want = np.column_stack([all_angles.min(axis=0), all_angles.max(axis=0)]) + np.radians([-10.0, 10.0])
    assert b.joint_range_basis == "gait" and np.abs(b.joint_range - want).max() < 1e-15
    m = mujoco.MjModel.from_xml_string(b.text)
    assert np.array_equal(m.jnt_range, b.joint_range) and m.jnt_limited.all()
    knee = b.joint_range[1]
    assert knee[0] < 0 < np.radians(60) < knee[1]                     # knee qpos = θk, + in flexion
    fb = mjcf_build(d0, 1.70)
    assert fb.joint_range_basis == "fallback" and np.array_equal(fb.joint_range, FALLBACK_JOINT_RANGE)
    given = np.radians([[-20.0, 30.0], [0.0, 70.0], [-25.0, 15.0]])
    gv = mjcf_build(d0, 1.70, joint_range=given, gait_angles=all_angles)
    assert np.array_equal(mujoco.MjModel.from_xml_string(gv.text).jnt_range, given)
    with pytest.raises(ValueError, match="lower < upper"):
        mjcf_build(d0, 1.70, joint_range=given[:, ::-1])


def _pressures(design, gs, idx):
    """(asked [S, T, 3], DesignPressures) of ``design`` for the wearers ``idx`` of GaitSet ``gs``."""
    sz = size_arrays(design)
    kin = evaluate(design, gs.angles[idx], gs.rates[idx], gs.height_m[idx])
    asked = asked_moments(np.asarray(gs.moments)[idx], gs.phase, WINDOWS)
    res = design_pressures(asked, kin.contraction, kin.moment_arm, sz["diameter"], sz["braid_angle"], sz["k"],
                           P_MIN, sz["max_pressure"])
    return asked, res, kin


def test_exported_mjcf_delivers_the_moments(sized_design, population, all_angles, tmp_path):
    """Real walking cycles of several wearers: the exported file at each wearer's height, qpos =
    the sample's angles and act = exodesign's pressures, gives qfrc_actuator = exodesign's
    delivered moment, within the bound the stated fit errors imply, Σ_i |r_i|·ε_i·g_peak,i·p_i
    per joint (pointwise); and exactly the fitted law Σ_i r_i·(g0 + g1·s_i)·p_i."""
    gs = population.gait("walking")
    assert gs.has_moments.all()
    idx = pick_by_height(gs.height_m, N_WEARERS)
    assert len(idx) >= 3
    asked, res, kin = _pressures(sized_design, gs, idx)
    assert np.abs(asked).max(axis=1).min() > 0                        # every window asks on every wearer
    src = tmp_path / f"{sized_design.name}.yaml"
    sized_design.to_yaml(src)
    p_max = pressure_limits(sized_design)
    worst_rel = np.zeros(3)
    worst_bound = 0.0
    worst_law = 0.0
    for s, H in enumerate(np.asarray(gs.height_m, float)[idx]):
        out = export(src, None, "mjcf", tmp_path / f"{sized_design.name}_{s}.xml", float(H))[0]
        m = mujoco.MjModel.from_xml_path(str(out))
        d = mujoco.MjData(m)
        assert m.na == 6                                              # the export filters the pressure
        build = mjcf_build(sized_design, float(H), gait_angles=all_angles, max_pressure=p_max)
        assert np.array_equal(m.actuator_gainprm[:, :2], np.array([f.gain for f in build.fits]))
        eps = build.max_rel_error
        peak = np.array([f.peak for f in build.fits])
        T = gs.angles.shape[1]
        tau = np.empty((T, 3))
        law = np.empty((T, 3))
        for t in range(T):
            p = res.pressure[0, s, t]
            d.qpos[:] = gs.angles[idx[s], t]
            d.act[:] = p
            mujoco.mj_forward(m, d)
            tau[t] = d.qfrc_actuator
            gfit = np.array([f.fitted(L) for f, L in zip(build.fits, d.ten_length)])
            tl = kin.moment_arm[0, s, t] * gfit * p
            law[t] = [tl[a] + tl[b] for a, b in PAIRS]
        deliv = res.delivered[0, s]
        r, p = kin.moment_arm[0, s], res.pressure[0, s]
        bound = np.column_stack([sum(np.abs(r[:, i]) * eps[i] * peak[i] * p[:, i] for i in pair) for pair in PAIRS])
        diff = np.abs(tau - deliv)
        assert np.all(diff <= bound * (1 + 1e-9) + 1e-9), (diff / bound).max(axis=0)
        worst_bound = max(worst_bound, float((diff / bound).max()))
        scale = np.abs(asked[s]).max(axis=0)                          # peak asked moment per joint
        worst_law = max(worst_law, float((np.abs(tau - law) / scale).max()))
        worst_rel = np.maximum(worst_rel, diff.max(axis=0) / scale)
    assert worst_law < 1e-12, worst_law
    tag = sized_design.name
    for j, joint in enumerate(("hip", "knee", "ankle")):
        record("mujoco", f"{tag} moment |Δτ|∞/|τ*|∞ {joint}", worst_rel[j])
    record("mujoco", f"{tag} moment |Δτ| / fit bound", worst_bound)
    record("mujoco", f"{tag} moment vs fitted law (rel.)", worst_law)


def test_export_states_the_fit(population, tmp_path):
    """The exported file's comment and <custom> numerics carry the fit error and its span."""
    d0 = paper_design()
    src = tmp_path / "paper.yaml"
    d0.to_yaml(src)
    out = export(src, None, "mjcf", tmp_path / "paper.xml", 1.70)[0]
    text = out.read_text()
    m = mujoco.MjModel.from_xml_path(str(out))

    def numeric(name):
        i = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_NUMERIC, name)
        return np.asarray(m.numeric_data[m.numeric_adr[i]:m.numeric_adr[i] + m.numeric_size[i]])

    build = mjcf_build(d0, 1.70, gait_angles=gait_angles({g: population.gait(g) for g in population.gaits}))
    assert np.array_equal(numeric("exo_gain_fit_max_rel_error"), build.max_rel_error)
    assert np.array_equal(numeric("exo_gain_fit_contraction_min"), [f.contraction_range[0] for f in build.fits])
    assert np.array_equal(numeric("exo_gain_fit_contraction_max"), [f.contraction_range[1] for f in build.fits])
    assert numeric("exo_joint_range_margin_rad")[0] == math.radians(10.0)
    for i, f in enumerate(build.fits):
        assert f"{MUSCLE_NAMES[i]} {f.max_rel_error:.4f} over κ" in text
    assert "gait data: 98 cycles (walking, running)" in text


def test_run_without_study_exports_the_fallbacks(tmp_path):
    """A run folder without study.resolved.yaml has no gait data: working-range fits, fixed ranges."""
    from ..export.conftest import make_run_folder

    run = make_run_folder(tmp_path / "run", with_study=False)
    out = export(run, "7", "mjcf", tmp_path / "r.xml", 1.70)[0]
    text = out.read_text()
    assert "no gait data (the run has no study.resolved.yaml)" in text and "working range" in text
    m = mujoco.MjModel.from_xml_path(str(out))
    assert np.array_equal(m.jnt_range, FALLBACK_JOINT_RANGE)
    build = mjcf_build(paper_design(), 1.70, max_pressure=pressure_limits(paper_design()))
    assert np.array_equal(m.actuator_gainprm[:, :2], np.array([f.gain for f in build.fits]))
