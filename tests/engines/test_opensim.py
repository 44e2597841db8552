"""OpenSim cross-check: path lengths, moment arms and lengthening speeds vs exodesign.kinematics."""
from __future__ import annotations

import numpy as np
import pytest

osim = pytest.importorskip("opensim")

from exodesign.actuators import get_size, mckibben_force  # noqa: E402
from exodesign.engines._common import leg_geometry, mckibben_parameters  # noqa: E402
from exodesign.engines.opensim_model import (  # noqa: E402
    COORDINATE_NAMES,
    build_opensim_model,
    coordinate_values,
    knee_convention,
    model_moment_arms,
    opensim_moment_arms,
    opensim_path_kinematics,
    opensim_path_lengths,
    opensim_session,
)
from exodesign.geometry import MUSCLE_JOINT, MUSCLE_NAMES  # noqa: E402
from exodesign.kinematics import evaluate  # noqa: E402
from exodesign.reference import pose, rotation  # noqa: E402

from .conftest import TOL, record  # noqa: E402

pytestmark = [pytest.mark.slow, pytest.mark.engines]

_MODELS: dict = {}


def session(design, height, knee="flexion"):
    key = (design.name, float(height), knee)
    if key not in _MODELS:
        _MODELS[key] = opensim_session(build_opensim_model(design, height, knee=knee))
    return _MODELS[key]


def test_coordinate_mapping():
    q = np.array([[0.3, 0.7, -0.2]])
    assert np.array_equal(coordinate_values(q, "flexion"), q)
    assert np.array_equal(coordinate_values(q, "gait2392"), q * [1, -1, 1])
    with pytest.raises(ValueError):
        coordinate_values(q, "rajagopal")
    r = np.arange(6.0)
    assert np.array_equal(model_moment_arms(r, "gait2392"), r * [1, 1, -1, -1, 1, 1])


@pytest.mark.parametrize("knee", ["flexion", "gait2392"])
def test_model_structure(design, knee):
    s = session(design, 1.70, knee)
    m = s.model
    assert knee_convention(m) == knee
    names = [m.getCoordinateSet().get(i).getName() for i in range(m.getNumCoordinates())]
    assert names == list(COORDINATE_NAMES[knee])
    assert [m.getForceSet().get(i).getName() for i in range(m.getForceSet().getSize())] == list(MUSCLE_NAMES)
    assert all(m.getForceSet().get(i).getConcreteClassName() == "McKibbenActuator" for i in range(6))
    for i in range(m.getBodySet().getSize()):
        b = m.getBodySet().get(i)
        assert b.getMass() > 0


@pytest.mark.parametrize("knee", ["flexion", "gait2392"])
def test_joint_centres_and_points_match_reference(design, random_poses, knee):
    """Knee/ankle centres and every path point in ground equal exodesign.reference.pose."""
    s = session(design, 1.83, knee)
    m, st = s.model, s.state
    fs = m.getForceSet()
    worst = 0.0
    for q in random_poses[0][:40]:
        for c, v in zip(s.coords, coordinate_values(q, knee)):
            c.setValue(st, float(v), False)
        m.realizePosition(st)
        ref = pose(design, 1.83, q)
        for jname, body in (("knee", "tibia"), ("ankle", "foot")):
            p = m.getBodySet().get(body).getPositionInGround(st)
            worst = max(worst, abs(p.get(0) - ref["joints"][jname][0][0]), abs(p.get(1) - ref["joints"][jname][0][1]),
                        abs(p.get(2)))
        for i in range(6):
            pps = osim.PathActuator.safeDownCast(fs.get(i)).getGeometryPath().getPathPointSet()
            assert pps.getSize() == len(design.muscles[i].points)
            for k in range(pps.getSize()):
                loc = pps.get(k).getLocationInGround(st)
                x, z = ref["muscles"][i][k][0]
                worst = max(worst, abs(loc.get(0) - x), abs(loc.get(1) - z), abs(loc.get(2)))
    record("opensim", "point positions [m]", worst)
    assert worst < TOL


def test_pelvis_tilt_sign(design):
    """A pelvis point p (untilted frame) sits at R(−αp)·p in ground."""
    s = session(design, 1.70)
    m, st = s.model, s.state
    m.realizePosition(st)
    pp = osim.PathActuator.safeDownCast(m.getForceSet().get("iliopsoas")).getGeometryPath().getPathPointSet().get(0)
    loc = pp.getLocationInGround(st)
    local = design.muscles[1].origin.local(1.70 / design.reference_height)
    want = rotation(-design.pelvic_tilt) @ local
    assert abs(loc.get(0) - want[0]) < 1e-15 and abs(loc.get(1) - want[1]) < 1e-15
    if design.pelvic_tilt > 0:
        assert loc.get(0) > local[0]  # anterior tilt moves the superior (anterior) point forward


def _compare(design, angles, rates, heights, knee, tag):
    k = evaluate(design, angles, rates, heights)
    dl = dr = dv = 0.0
    for s_i, h in enumerate(heights):
        sess = session(design, float(h), knee)
        q = coordinate_values(angles[s_i], knee)
        L, V = opensim_path_kinematics(sess, q, coordinate_values(rates[s_i], knee))
        L2 = opensim_path_lengths(sess, q)
        r = model_moment_arms(opensim_moment_arms(sess, q), knee)
        dl = max(dl, np.abs(L - k.path_length[0, s_i]).max(), np.abs(L2 - k.path_length[0, s_i]).max())
        dr = max(dr, np.abs(r - k.moment_arm[0, s_i]).max())
        dv = max(dv, np.abs(V - k.velocity[0, s_i]).max())
    record("opensim", f"path length [m] {tag}", dl)
    record("opensim", f"moment arm [m] {tag}", dr)
    record("opensim", f"velocity [m/s] {tag}", dv)
    assert dl < TOL, f"path length differs by {dl:.3e} m"
    assert dr < TOL, f"moment arm differs by {dr:.3e} m"
    assert dv < TOL, f"lengthening speed differs by {dv:.3e} m/s"


def test_gait_cycles_match_kinematics(design, gait):
    """Real cycles, ≥ 5 subjects over the height range, both activities: within 1e-9."""
    _compare(design, gait.angles, gait.rates, gait.heights, "flexion", gait.activity)


def test_gait2392_knee_sign_matches(design, gait):
    """knee_angle = −θk with its moment arms flipped back gives the same numbers."""
    sl = slice(0, 2)
    _compare(design, gait.angles[sl], gait.rates[sl], gait.heights[sl], "gait2392", gait.activity)


def test_random_poses_match_kinematics(design, random_poses):
    q, qd = random_poses
    heights = np.array([1.52, 1.95])
    angles = np.stack([q[:200], q[200:]])
    rates = np.stack([qd[:200], qd[200:]])
    _compare(design, angles, rates, heights, "flexion", "random poses")


def test_moment_arms_only_about_spanned_joint(design, random_poses):
    s = session(design, 1.70)
    r = opensim_moment_arms(s, random_poses[0][:30], all_coordinates=True)
    mask = np.ones((6, 3), bool)
    mask[np.arange(6), MUSCLE_JOINT] = False
    assert np.abs(r[:, mask]).max() < 1e-12


def test_moment_arm_is_minus_dL_dq(design):
    """OpenSim's sign: r = −dL/dq (central difference of getLength)."""
    s = session(design, 1.70)
    q0 = np.array([0.4, 0.8, 0.1])
    r = opensim_moment_arms(s, q0)[0]
    h = 1e-6
    for i in range(6):
        j = MUSCLE_JOINT[i]
        e = np.zeros(3)
        e[j] = h
        dL = (opensim_path_lengths(s, q0 + e)[0, i] - opensim_path_lengths(s, q0 - e)[0, i]) / (2 * h)
        assert r[i] == pytest.approx(-dL, abs=1e-8)


def test_mckibben_force_matches_exodesign(design):
    """McKibbenActuator at pressure p: tension equals exodesign's Tondu–Lopez force of the
    catalogue size at the wearer's contraction (cord_length = l* + offset)."""
    H = 1.74
    s = session(design, H)
    m, st = s.model, s.state
    geo = leg_geometry(design, H)
    for c, v in zip(s.coords, (0.2, 0.5, 0.05)):
        c.setValue(st, v, False)
    m.realizeVelocity(st)
    p = 4.0e5
    ctrl = m.updControls(st)
    for i in range(6):
        ctrl.set(i, p)
    m.setControls(st, ctrl)
    m.realizeDynamics(st)
    fs = m.getForceSet()
    for i, mu in enumerate(design.muscles):
        act = osim.McKibbenActuator.safeDownCast(fs.get(i))
        L = act.getGeometryPath().getLength(st)
        par = mckibben_parameters(geo, i)
        size = get_size(mu.size) if mu.size else None
        alpha, kk = (size.braid_angle, size.k) if size else (par.braid_angle, par.k)
        kappa = (mu.rest_length - (L - geo.tendon_length[i])) / mu.rest_length
        want = mckibben_force(kappa, p, mu.diameter, alpha, kk)
        assert act.getActuation(st) == pytest.approx(float(want), rel=1e-9, abs=1e-9)


def test_osim_file_roundtrip(design, tmp_path):
    m = build_opensim_model(design, 1.66)
    path = tmp_path / "exo.osim"
    m.printToXML(str(path))
    m2 = osim.Model(str(path))
    q = np.array([[0.3, 1.1, -0.2], [-0.2, 0.1, 0.3]])
    L1 = opensim_path_lengths(opensim_session(m), q)
    L2 = opensim_path_lengths(opensim_session(m2), q)
    assert np.abs(L1 - L2).max() < TOL
    assert m2.getForceSet().get(0).getConcreteClassName() == "McKibbenActuator"


def test_path_actuator_option(design):
    m = build_opensim_model(design, 1.70, actuator="path")
    s = opensim_session(m)
    assert m.getForceSet().get(0).getConcreteClassName() == "PathActuator"
    q = np.array([[0.5, 0.9, 0.2]])
    k = evaluate(design, q[None], np.zeros((1, 1, 3)), np.array([1.70]))
    assert np.abs(opensim_path_lengths(s, q) - k.path_length[0, 0]).max() < TOL
