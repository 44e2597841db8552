"""MuJoCo cross-check: tendon lengths, ten_J moment arms and velocities vs exodesign.kinematics."""
from __future__ import annotations

import dataclasses
import math
import xml.etree.ElementTree as ET

import numpy as np
import pytest

mujoco = pytest.importorskip("mujoco")

from exodesign.engines._common import leg_geometry  # noqa: E402
from exodesign.engines.mujoco_model import (  # noqa: E402
    JOINT_AXES,
    RolloutRunner,
    build_mjcf,
    build_mujoco_model,
    mujoco_moment_arms,
    mujoco_path_kinematics,
    mujoco_path_lengths,
)
from exodesign.geometry import MUSCLE_JOINT, MUSCLE_NAMES  # noqa: E402
from exodesign.kinematics import evaluate  # noqa: E402
from exodesign.reference import pose, rotation  # noqa: E402

from ..conftest import random_design  # noqa: E402
from .conftest import TOL, record  # noqa: E402

pytestmark = [pytest.mark.slow, pytest.mark.engines]

_MODELS: dict = {}


def model_data(design, height):
    key = (design.name, float(height))
    if key not in _MODELS:
        _MODELS[key] = build_mujoco_model(design, height)
    return _MODELS[key]


@pytest.mark.parametrize("actuator", ["mckibben", "cylinder"])
def test_mjcf_text(design, actuator):
    text = build_mjcf(design, 1.7123456789, actuator=actuator)
    root = ET.fromstring(text)
    assert root.find("compiler").get("angle") == "radian"
    assert len(root.findall("./tendon/spatial")) == 6
    acts = root.findall("./actuator/" + ("general" if actuator == "mckibben" else "cylinder"))
    assert [a.get("tendon") for a in acts] == list(MUSCLE_NAMES)
    assert all(a.get("gear") == "-1" for a in acts)
    assert all(j.get("limited") == "true" and j.get("range") for j in root.iter("joint"))
    # full precision: every site position reads back as the exact float of the geometry
    geo = leg_geometry(design, 1.7123456789)
    want = {pt.name: (pt.x, 0.0, pt.z) for path in geo.paths for pt in path}
    for site in root.iter("site"):
        if site.get("pos") is not None:
            assert tuple(float(v) for v in site.get("pos").split()) == want[site.get("name")]
    tibia = next(b for b in root.iter("body") if b.get("name") == "tibia")
    assert float(tibia.get("pos").split()[2]) == -geo.thigh


def test_compiled_model_keeps_numbers(design):
    m, _ = model_data(design, 1.81)
    geo = leg_geometry(design, 1.81)
    for path in geo.paths:
        for pt in path:
            sid = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SITE, pt.name)
            assert np.abs(m.site_pos[sid] - [pt.x, 0.0, pt.z]).max() < 1e-15
    assert m.nq == 3 and m.nv == 3 and m.ntendon == 6 and m.nu == 6
    for j, name in enumerate(("hip", "knee", "ankle")):
        jid = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, name)
        assert tuple(m.jnt_axis[jid]) == JOINT_AXES[name]


def test_hinge_signs_and_tilt(design, random_poses):
    """Positive qpos is the model's θh, θk, θa: joint centres and all sites equal reference.pose."""
    m, d = model_data(design, 1.65)
    worst = 0.0
    for q in random_poses[0][:50]:
        d.qpos[:] = q
        mujoco.mj_kinematics(m, d)
        ref = pose(design, 1.65, q)
        for jname, body in (("knee", "tibia"), ("ankle", "foot")):
            x = d.xpos[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, body)]
            worst = max(worst, abs(x[0] - ref["joints"][jname][0][0]), abs(x[2] - ref["joints"][jname][0][1]),
                        abs(x[1]))
        for i, mu in enumerate(design.muscles):
            for k in range(len(mu.points)):
                tag = "origin" if k == 0 else ("insertion" if k == len(mu.points) - 1 else f"via{k - 1}")
                sid = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SITE, f"{mu.name}-{tag}")
                assert sid >= 0, f"{mu.name}-{tag}"
                x = d.site_xpos[sid]
                px, pz = ref["muscles"][i][k][0]
                worst = max(worst, abs(x[0] - px), abs(x[2] - pz), abs(x[1]))
    record("mujoco", "point positions [m]", worst)
    assert worst < TOL
    # pelvis point at R(−αp)·p
    sid = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SITE, "iliopsoas-origin")
    want = rotation(-design.pelvic_tilt) @ design.muscles[1].origin.local(1.65 / design.reference_height)
    assert abs(d.site_xpos[sid][0] - want[0]) < 1e-15 and abs(d.site_xpos[sid][2] - want[1]) < 1e-15


def _compare(design, angles, rates, heights, tag, rollout=True):
    k = evaluate(design, angles, rates, heights)
    dl = dr = dv = dlr = dvr = 0.0
    runner = RolloutRunner(nthread=1 if tag == "walking" else 2) if rollout else None
    for s_i, h in enumerate(heights):
        m, d = model_data(design, float(h))
        L = mujoco_path_lengths(m, d, angles[s_i])
        r = mujoco_moment_arms(m, d, angles[s_i])
        L2, V = mujoco_path_kinematics(m, d, angles[s_i], rates[s_i])
        dl = max(dl, np.abs(L - k.path_length[0, s_i]).max(), np.abs(L2 - k.path_length[0, s_i]).max())
        dr = max(dr, np.abs(r - k.moment_arm[0, s_i]).max())
        dv = max(dv, np.abs(V - k.velocity[0, s_i]).max())
        if runner is not None:
            Lr, Vr = runner.run(m, angles[s_i], rates[s_i])
            dlr = max(dlr, np.abs(Lr - k.path_length[0, s_i]).max())
            dvr = max(dvr, np.abs(Vr - k.velocity[0, s_i]).max())
    record("mujoco", f"path length [m] {tag}", dl)
    record("mujoco", f"moment arm [m] {tag}", dr)
    record("mujoco", f"velocity [m/s] {tag}", dv)
    if runner is not None:
        runner.close()
        record("mujoco", f"rollout length [m] {tag}", dlr)
        record("mujoco", f"rollout velocity [m/s] {tag}", dvr)
    assert dl < TOL, f"tendon length differs by {dl:.3e} m"
    assert dr < TOL, f"moment arm (−ten_J) differs by {dr:.3e} m"
    assert dv < TOL, f"ten_J·qvel differs by {dv:.3e} m/s"
    assert dlr < TOL and dvr < TOL, f"rollout differs by {dlr:.3e} m, {dvr:.3e} m/s"


def test_gait_cycles_match_kinematics(design, gait):
    """Real cycles, ≥ 5 subjects over the height range, both activities: within 1e-9."""
    _compare(design, gait.angles, gait.rates, gait.heights, gait.activity)


def test_random_poses_match_kinematics(design, random_poses):
    q, qd = random_poses
    _compare(design, np.stack([q[:200], q[200:]]), np.stack([qd[:200], qd[200:]]), np.array([1.52, 1.95]),
             "random poses")


def test_random_designs_match_kinematics(random_poses):
    rng = np.random.default_rng(7)
    q, qd = random_poses
    for n in range(5):
        d = random_design(rng)
        d = dataclasses.replace(d, name=f"random{n}")
        _compare(d, q[None, :100], qd[None, :100], np.array([rng.uniform(1.5, 1.95)]), "random designs",
                 rollout=False)


def test_ten_J_only_on_spanned_joint(design, random_poses):
    m, d = model_data(design, 1.70)
    _, J = mujoco_path_lengths(m, d, random_poses[0][:50], jacobian=True)
    mask = np.ones((6, 3), bool)
    mask[np.arange(6), MUSCLE_JOINT] = False
    assert np.abs(J[:, mask]).max() < 1e-12


def test_rollout_over_subjects_in_one_call(design, gait):
    """One rollout call with a model per batch row (subjects of different heights)."""
    k = evaluate(design, gait.angles, gait.rates, gait.heights)
    S, T, _ = gait.angles.shape
    models = [model_data(design, float(h))[0] for h in gait.heights]
    with RolloutRunner(nthread=2) as runner:
        L, V = runner.run([mm for mm in models for _ in range(T)], gait.angles.reshape(-1, 3),
                          gait.rates.reshape(-1, 3))
    assert np.abs(L.reshape(S, T, 6) - k.path_length[0]).max() < TOL
    assert np.abs(V.reshape(S, T, 6) - k.velocity[0]).max() < TOL


@pytest.mark.parametrize("i", range(6))
def test_positive_control_pulls(design, i):
    """A positive control (pressure) on cylinder i alone shortens its tendon; gravity off."""
    m, _ = build_mujoco_model(design, 1.72, actuator="cylinder")
    d = mujoco.MjData(m)
    m.opt.gravity[:] = 0.0
    d.qpos[:] = [0.3, 0.6, 0.05]
    mujoco.mj_forward(m, d)
    L0 = d.ten_length[i]
    d.ctrl[:] = 0.0
    d.ctrl[i] = 3.0e5
    for _ in range(30):
        mujoco.mj_step(m, d)
    mujoco.mj_forward(m, d)
    assert d.act[i] > 0 and d.actuator_force[i] == pytest.approx(area_of(design, i) * d.act[i], rel=1e-12)
    # actuator_force = area·act > 0 is the tension; gear −1 turns it into a pull along −dL
    _, J = mujoco_path_lengths(m, mujoco.MjData(m), d.qpos.copy(), jacobian=True)
    assert float(d.qfrc_actuator @ J[0, i]) < 0  # generalised force along −dL/dq: shortens
    assert d.ten_length[i] < L0
    # the generalised force equals tension × moment arm: τ = area·act·r (r = −dL/dq)
    area = math.pi * design.muscles[i].diameter ** 2 / 4
    j = MUSCLE_JOINT[i]
    assert d.qfrc_actuator[j] == pytest.approx(area * d.act[i] * -J[0, i, j], rel=1e-12)


def area_of(design, i):
    return math.pi * design.muscles[i].diameter ** 2 / 4


def test_throughput_helpers_agree(design, gait):
    """Every engine's lengths, velocities and peaks equal exodesign's on the same cycles."""
    from exodesign.engines.throughput import max_peak_difference, run_all

    sl = slice(0, 3)
    runs = run_all(design, gait.angles[sl], gait.rates[sl], gait.heights[sl], keep=True,
                   engines=("exodesign", "opensim", "opensim_moment_arm", "mujoco_loop", "mujoco_rollout"))
    assert {"exodesign", "mujoco_loop", "mujoco_rollout"} <= set(runs)
    ref = runs["exodesign"]
    for name, r in runs.items():
        assert r.muscle_samples == 3 * gait.angles.shape[1] * 6
        assert r.rate > 0 and r.build_s >= 0
        assert np.abs(r.path_length - ref.path_length).max() < TOL, name
        assert np.abs(r.velocity - ref.velocity).max() < TOL, name
        assert max(max_peak_difference(r, ref).values()) < TOL, name
