"""Assistance profiles: windows, the assisted sense only, tables per kg."""
from __future__ import annotations

import numpy as np
import pytest

from exodesign.assistance import AssistWindow, asked_moments, table_moments, window_mask

pytestmark = pytest.mark.fast


def test_window_mask_includes_its_ends_and_wraps_through_heel_strike():
    ph = np.linspace(0, 1, 101)
    m = window_mask(ph, 0.4, 0.62)
    assert m.sum() == 23 and m[40] and m[62] and not m[39] and not m[63]
    w = window_mask(ph, 0.9, 0.1)
    assert w.sum() == 22 and w[0] and w[100] and w[95] and not w[50]


def test_only_the_windows_sense_is_asked_and_windows_of_a_joint_add_up():
    ph = np.linspace(0, 1, 5)
    M = np.zeros((2, 5, 3))
    M[:, :, 2] = [[-10, 5, -20, -30, -10], [-1, -2, 3, -4, -1]]
    asked = asked_moments(M, ph, [AssistWindow("ankle", "plantarflexion", 0.3, 0.0, 0.75)])
    np.testing.assert_allclose(asked[0, :, 2], [-3, 0, -6, -9, 0])
    np.testing.assert_allclose(asked[1, :, 2], [-0.3, -0.6, 0, -1.2, 0])
    assert (asked[:, :, :2] == 0).all()
    both = asked_moments(M, ph, [AssistWindow("ankle", "plantarflexion", 0.3, 0.0, 0.75),
                                 AssistWindow("ankle", "dorsiflexion", 0.5, 0.0, 0.5)])
    np.testing.assert_allclose(both[0, :, 2], [-3, 2.5, -6, -9, 0])


def test_a_table_per_kg_scales_with_each_mass():
    t = np.array([[0.1, 0.0, -1.0], [0.2, 0.1, -0.5]])
    out = table_moments(t, [50.0, 100.0])
    np.testing.assert_allclose(out[1], 100.0 * t)
    np.testing.assert_allclose(out[0], 50.0 * t)


@pytest.mark.parametrize("kw, message", [
    ({"joint": "elbow", "action": "flexion", "fraction": 0.3}, "joint must be one of"),
    ({"joint": "ankle", "action": "flexion", "fraction": 0.3}, "ankle actions are"),
    ({"joint": "hip", "action": "flexion", "fraction": 0.0}, "fraction must be in"),
    ({"joint": "hip", "action": "flexion", "fraction": 0.3, "start": 0.5, "end": 0.5}, "two different phases"),
])
def test_a_bad_window_is_refused(kw, message):
    with pytest.raises(ValueError, match=message):
        AssistWindow(**kw)


def test_study_action_names_map_to_windows_and_tables_interpolate_onto_the_cycle():
    from exodesign.assistance import table_on_phase, window_for_action

    w = window_for_action("ankle_plantar_flexion", 0.3, (40, 62))
    assert (w.joint, w.action, w.fraction, w.start, w.end) == ("ankle", "plantarflexion", 0.3, 0.4, 0.62)
    assert window_for_action("knee_extension", 0.5).sign == -1.0
    tp = np.array([0.0, 0.5, 1.0])
    tab = np.array([[0.0, 0.0, 0.0], [1.0, -2.0, 0.5], [0.0, 0.0, 0.0]])
    got = table_on_phase(tp, tab, np.linspace(0, 1, 5))
    np.testing.assert_allclose(got[:, 0], [0.0, 0.5, 1.0, 0.5, 0.0], rtol=0, atol=1e-15)
    np.testing.assert_allclose(got[2], [1.0, -2.0, 0.5], rtol=0, atol=1e-15)
    with pytest.raises(ValueError, match="covers 0–50 %"):
        table_on_phase(tp[:2], tab[:2], np.linspace(0, 1, 5))
    with pytest.raises(ValueError, match="must increase"):
        table_on_phase(np.array([0.0, 0.6, 0.5, 1.0]), np.zeros((4, 3)), np.linspace(0, 1, 5))
