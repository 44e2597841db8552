"""The joint decomposition and the calibration helpers on hand-made rotations."""
from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from exodesign.imu.angles import joint_euler, sagittal_angle
from exodesign.imu import calibration as cal

pytestmark = pytest.mark.fast


def test_zxy_sequence_returns_the_angles_it_was_built_from():
    rng = np.random.default_rng(3)
    a = np.column_stack([rng.uniform(-1.2, 1.2, 50), rng.uniform(-0.4, 0.4, 50), rng.uniform(-0.5, 0.5, 50)])
    prox = Rotation.random(50, random_state=4)
    z = np.array([0.0, 0.0, 1.0])
    x = np.array([1.0, 0.0, 0.0])
    y = np.array([0.0, 1.0, 0.0])
    # flexion about Z, then about the rotated X', then about the twice-rotated Y''
    rel = Rotation.from_rotvec(np.outer(a[:, 0], z)) * Rotation.from_rotvec(np.outer(a[:, 1], x)) \
        * Rotation.from_rotvec(np.outer(a[:, 2], y))
    np.testing.assert_allclose(joint_euler(prox, prox * rel), a, atol=1e-12)


def test_project_signs():
    """Thigh swung forward = hip flexion +; shank folded back = knee flexion +; toes up = +."""
    ident = Rotation.identity(1)
    th = Rotation.from_rotvec([[0, 0, 0.3]])          # distal end of the thigh moves anterior
    assert sagittal_angle("hip", ident, th)[0] == pytest.approx(0.3)
    # shank: its distal end behind the knee → rotation about +Z (right) by a negative angle
    sh = th * Rotation.from_rotvec([[0, 0, -0.8]])
    assert sagittal_angle("knee", th, sh)[0] == pytest.approx(0.8)
    # foot: X (toes) rotated towards Y (up)
    ft = sh * Rotation.from_rotvec([[0, 0, 0.2]])
    toes = (sh.inv() * ft).apply([1, 0, 0])[0]
    assert toes[1] > 0                                  # toes up in the shank frame
    assert sagittal_angle("ankle", sh, ft)[0] == pytest.approx(0.2)


def test_hinge_axes_found_in_both_sensors():
    rng = np.random.default_rng(1)
    n = 3000
    t = np.arange(n) / 100
    j = np.array([0.0, 0.0, 1.0])
    # segment 1 rotates irregularly, segment 2 adds a hinge rotation about j
    w1_b = np.column_stack([0.6 * np.sin(1.3 * t), 0.4 * np.cos(0.7 * t + 1), 1.5 * np.sin(2 * t)])
    w2_b = w1_b + np.outer(3.0 * np.sin(5.5 * t), j)   # segment frames coincide (hinge, no offset)
    s1, s2 = Rotation.random(random_state=5), Rotation.random(random_state=6)   # sensor mounting
    w1, w2 = s1.inv().apply(w1_b), s2.inv().apply(w2_b)
    j1_true, j2_true = s1.inv().apply(j), s2.inv().apply(j)
    g1 = j1_true + rng.normal(0, 0.2, 3)
    g2 = j2_true + rng.normal(0, 0.2, 3)
    a, b, rms = cal.hinge_axes(w1, w2, g1 / np.linalg.norm(g1), g2 / np.linalg.norm(g2))
    assert abs(np.dot(a, j1_true)) > np.cos(np.radians(0.1))
    assert abs(np.dot(b, j2_true)) > np.cos(np.radians(0.1))
    assert rms < 1e-6


def test_pair_sign_on_real_cycles():
    """Foot pitch follows the shank (ankle rule) on the shipped WBDS cycles."""
    from exodesign.gait import load_wbds_walking

    c = load_wbds_walking().cycles.angles[:10]
    for a in c:
        shank = a[:, 0] - a[:, 1]
        foot = shank + a[:, 2]
        assert cal.pair_sign(shank, foot)[0] == 1.0
        assert cal.pair_sign(shank, -foot)[0] == -1.0
        thigh = a[:, 0]
        assert cal.pair_sign(shank, thigh)[0] == 1.0
