"""The exported .osim, each McKibbenActuator driven at exodesign's pressures, delivers exodesign's
joint moments (OpenSim's own forces and moment arms) to 1e-6 relative."""
from __future__ import annotations

import numpy as np
import pytest

osim = pytest.importorskip("opensim")

from exodesign.engines._common import gait_joint_range  # noqa: E402
from exodesign.engines.opensim_model import (COORDINATE_NAMES, COORDINATE_SIGNS, coordinate_values,  # noqa: E402
                                             osim_path)
from exodesign.export import export  # noqa: E402
from exodesign.export.formats import gait_angles  # noqa: E402
from exodesign.gait import load_population  # noqa: E402
from exodesign.geometry import MUSCLE_NAMES  # noqa: E402
from exodesign.presets import paper_design  # noqa: E402

from .._sampling import pick_by_height  # noqa: E402
from .conftest import record  # noqa: E402
from .test_mujoco_forces import N_WEARERS, _pressures, mixed_design  # noqa: E402

pytestmark = [pytest.mark.slow, pytest.mark.engines]

#: Every 5th sample of a 101-sample cycle: 21 per cycle.
STEP = 5
REL_TOL = 1e-6


@pytest.fixture(scope="module")
def population():
    return load_population("default")


@pytest.mark.parametrize("knee", ["flexion", "gait2392"])
@pytest.mark.parametrize("make", [paper_design, mixed_design], ids=["paper", "mixed"])
def test_exported_osim_delivers_the_moments(make, knee, population, tmp_path):
    """Per sample: coordinates set (knee_flexion = +θk, or knee_angle = −θk), controls = the six
    pressures, realizeDynamics; τ_q = Σ_i computeMomentArm(q)·getActuation, back to the model's
    sign (× the coordinate sign) = exodesign's delivered moment. Norm: max over the cycle of
    |Δτ| / max over the cycle of |τ| per wearer and joint, and per sample where |τ| ≥ 1e-3 of it."""
    design = make()
    gs = population.gait("walking")
    idx = pick_by_height(gs.height_m, N_WEARERS)
    assert len(idx) >= 3
    asked, res, _ = _pressures(design, gs, idx)
    src = tmp_path / f"{design.name}.yaml"
    design.to_yaml(src)
    span = gait_joint_range(gait_angles({g: population.gait(g) for g in population.gaits}))
    worst = worst_sample = 0.0
    n = 0
    sign = COORDINATE_SIGNS[knee]
    for s, H in enumerate(np.asarray(gs.height_m, float)[idx]):
        out = export(src, None, "osim", tmp_path / f"{design.name}_{knee}_{s}.osim", float(H), knee=knee)[0]
        model = osim.Model(str(out))
        state = model.initSystem()
        cs = model.getCoordinateSet()
        coords = [cs.get(c) for c in COORDINATE_NAMES[knee]]
        for j, c in enumerate(coords):                                 # ranges: gait span ± 10°, coordinate sign
            lo, hi = sorted(sign[j] * span[j])
            assert (c.getRangeMin(), c.getRangeMax()) == pytest.approx((lo, hi), abs=1e-15)
        fs = model.getForceSet()
        acts = [osim.McKibbenActuator.safeDownCast(fs.get(m)) for m in MUSCLE_NAMES]
        paths = [osim_path(fs.get(m)) for m in MUSCLE_NAMES]
        ts = range(0, gs.angles.shape[1], STEP)
        tau = np.empty((len(ts), 3))
        for k, t in enumerate(ts):
            for c, v in zip(coords, coordinate_values(gs.angles[idx[s], t], knee)):
                c.setValue(state, float(v), False)
            model.realizeVelocity(state)                               # controls need Velocity
            ctrl = model.updControls(state)
            for i in range(6):
                ctrl.set(i, float(res.pressure[0, s, t, i]))
            model.setControls(state, ctrl)
            model.realizeDynamics(state)
            F = [a.getActuation(state) for a in acts]
            assert [a.getControl(state) for a in acts] == list(res.pressure[0, s, t])   # control = pressure [Pa]
            tau_q = [sum(paths[i].computeMomentArm(state, coords[j]) * F[i] for i in range(6)) for j in range(3)]
            tau[k] = np.asarray(tau_q) * sign                          # coordinate → model angle sign
        want = res.delivered[0, s, list(ts)]
        scale = np.abs(want).max(axis=0)
        diff = np.abs(tau - want)
        worst = max(worst, float((diff.max(axis=0) / scale).max()))
        big = np.abs(want) >= 1e-3 * scale
        worst_sample = max(worst_sample, float((diff[big] / np.abs(want[big])).max()))
        n += len(ts)
    record("opensim", f"{design.name} moment rel. (cycle ∞-norm)", worst)
    record("opensim", f"{design.name} moment rel. (per sample)", worst_sample)
    assert n >= 3 * 20
    assert worst < REL_TOL and worst_sample < REL_TOL, (worst, worst_sample)
