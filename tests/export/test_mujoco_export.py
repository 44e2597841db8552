"""--format mjcf: the written file, loaded in MuJoCo, reproduces exodesign's path lengths; a
positive pressure shortens the tendon."""
from __future__ import annotations

import numpy as np
import pytest

mujoco = pytest.importorskip("mujoco")

from exodesign.engines._common import leg_geometry  # noqa: E402
from exodesign.engines.mujoco_model import mujoco_path_lengths  # noqa: E402
from exodesign.export import export, pressure_limits, resolve_design  # noqa: E402
from exodesign.export.formats import export_mjcf, gait_angles  # noqa: E402
from exodesign.export.source import source_gaitsets  # noqa: E402
from exodesign.geometry import MUSCLE_NAMES  # noqa: E402
from exodesign.kinematics import design_tendon_lengths, evaluate  # noqa: E402

from .conftest import TOL, record  # noqa: E402

pytestmark = [pytest.mark.slow, pytest.mark.engines]


def _export_file(design, tmp_path, height=None):
    src = tmp_path / f"{design.name}.yaml"
    if not src.exists():
        design.to_yaml(src)
    out = tmp_path / f"{design.name}_{'ref' if height is None else round(height * 1e4)}.xml"
    assert export(src, None, "mjcf", out, height) == [out]
    return out


def _load(path):
    m = mujoco.MjModel.from_xml_path(str(path))
    return m, mujoco.MjData(m)


def _numeric(m, name):
    i = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_NUMERIC, name)
    assert i >= 0, name
    adr, n = m.numeric_adr[i], m.numeric_size[i]
    return np.asarray(m.numeric_data[adr:adr + n])


def test_structure(design, tmp_path):
    H = 1.64
    path = _export_file(design, tmp_path, H)
    text = path.read_text()
    assert '<compiler angle="radian"' in text and text.count('gear="-1"') == 6
    m, d = _load(path)
    assert m.nu == 6 and m.ntendon == 6 and m.njnt == 3
    p_max = pressure_limits(design)
    # a design file exports over the shipped default population's cycles (both gaits)
    angles = gait_angles(source_gaitsets(resolve_design(tmp_path / f"{design.name}.yaml"))[0])
    build = export_mjcf(design, H, max_pressure=p_max, gait_angles=angles)
    for i, name in enumerate(MUSCLE_NAMES):
        a = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_ACTUATOR, name)
        assert m.actuator_trntype[a] == mujoco.mjtTrn.mjTRN_TENDON
        assert m.actuator_gear[a, 0] == -1.0
        assert m.actuator_gaintype[a] == mujoco.mjtGain.mjGAIN_AFFINE
        assert m.actuator_biastype[a] == mujoco.mjtBias.mjBIAS_NONE
        assert m.actuator_dyntype[a] == mujoco.mjtDyn.mjDYN_FILTER and m.actuator_dynprm[a, 0] == 0.01
        assert list(m.actuator_gainprm[a, :3]) == [*build.fits[i].gain, 0.0]   # the fitted line, bit-exact
        assert build.fits[i].basis == "gait"
        assert list(m.actuator_ctrlrange[a]) == [0.0, p_max[i]]
        assert m.actuator_ctrllimited[a]
        assert m.actuator_forcelimited[a] and list(m.actuator_forcerange[a]) == [0.0, build.force_cap[i]]
    assert _numeric(m, "exo_height_m")[0] == H
    assert np.array_equal(_numeric(m, "exo_tendon_length_m"), design_tendon_lengths(design, H))
    assert np.array_equal(_numeric(m, "exo_rest_length_m"), design.rest_lengths)
    assert np.array_equal(_numeric(m, "exo_max_pressure_pa"), p_max)
    assert np.array_equal(_numeric(m, "exo_gain_fit_max_rel_error"), build.max_rel_error)
    # hinge ranges: the gait data's span ± 10°
    want = np.column_stack([angles.min(axis=0), angles.max(axis=0)]) + np.radians(10.0) * np.array([-1.0, 1.0])
    assert np.abs(build.joint_range - want).max() < 1e-15
    for j, name in enumerate(("hip", "knee", "ankle")):
        jid = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, name)
        assert m.jnt_limited[jid] and list(m.jnt_range[jid]) == list(build.joint_range[j])
    assert np.array_equal(_numeric(m, "exo_joint_range_rad"), build.joint_range.reshape(-1))
    assert "fit error" in text and "10°" in text


def test_numbers_at_full_precision(design, tmp_path):
    """Every site reads back bit-exactly (no rounding in the written file)."""
    H = 1.7123456789
    m, d = _load(_export_file(design, tmp_path, H))
    for path in leg_geometry(design, H).paths:
        for pt in path:
            s = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SITE, pt.name)
            assert list(m.site_pos[s]) == [pt.x, 0.0, pt.z]


def test_gait_cycles_ten_length(design, cycles, tmp_path):
    worst = 0.0
    for s in range(len(cycles.heights)):
        H = float(cycles.heights[s])
        m, d = _load(_export_file(design, tmp_path, H))
        L = mujoco_path_lengths(m, d, cycles.angles[s])
        want = evaluate(design, cycles.angles[s][None], cycles.rates[s][None], np.array([H])).path_length[0, 0]
        worst = max(worst, float(np.abs(L - want).max()))
    record(f"mjcf ten_length, {cycles.gait} cycles [m]", worst)
    assert worst < TOL


def test_default_height_is_the_reference_height(design, tmp_path):
    m, d = _load(_export_file(design, tmp_path))
    assert _numeric(m, "exo_height_m")[0] == design.reference_height
    q = np.array([[0.3, 0.6, -0.1]])
    want = evaluate(design, q[None], np.zeros((1, 1, 3)), np.array([design.reference_height])).path_length[0, 0]
    assert np.abs(mujoco_path_lengths(m, d, q) - want).max() < TOL


@pytest.mark.parametrize("muscle", range(6))
def test_positive_pressure_shortens_the_tendon(design, tmp_path, muscle):
    """Gravity off, no other actuator: a pressure on one muscle pulls (qfrc_actuator · ten_J < 0)
    and its tendon gets shorter."""
    m, d = _load(_export_file(design, tmp_path, 1.75))
    m.opt.gravity[:] = 0.0
    d.qpos[:] = [0.2, 0.4, 0.05]
    mujoco.mj_forward(m, d)
    L0 = float(d.ten_length[muscle])
    d.ctrl[:] = 0.0
    d.ctrl[muscle] = 3.0e5
    for _ in range(100):
        mujoco.mj_step(m, d)
    mujoco.mj_forward(m, d)
    assert d.actuator_force[muscle] > 0                        # tension = fitted gain · act
    J = np.zeros((m.ntendon, m.nv))            # MuJoCo 4 keeps ten_J sparse (compressed rows)
    mujoco.mju_sparse2dense(J, d.ten_J, m.ten_J_rownnz, m.ten_J_rowadr, m.ten_J_colind)
    assert float(d.qfrc_actuator @ J[muscle]) < 0
    assert d.ten_length[muscle] < L0 - 1e-6
