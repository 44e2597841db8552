"""Synthetic ground truth: known joint-angle cycles through the leg chain, back out again."""
from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from exodesign.imu import process_sensors
from exodesign.imu.synthetic import default_cycles, without
from exodesign.imu.records import G

from .conftest import quiet

pytestmark = pytest.mark.fast

ORIENTATION_RMSE_DEG = 0.1    # orientations given: exact up to the calibration
RAW_RMSE_DEG = 3.0            # raw gyroscope + accelerometer through imufusion (docs/imu.md)


def _rmse(res, rec, side):
    m = rec.time_s >= rec.walking_from_s
    e = np.degrees(res.angles[side][m] - rec.true_angles[side][m])
    return np.sqrt(np.mean(e ** 2, axis=0))


def test_generator_is_consistent(synthetic):
    """Independent of the pipeline: the gyroscope integrates to the orientation, the
    accelerometer reads g standing, the true angles are the input cycles after the ramp."""
    rec = synthetic
    s = rec.sensors[("shank", "R")]
    rot = Rotation.from_quat(s.quat, scalar_first=True)
    dt = 1 / rec.rate_hz
    # integrate the (noisy, biased) gyroscope over 1 s of walking: stays within a degree
    i0 = int(10 * rec.rate_hz)
    r = rot[i0]
    for k in range(i0, i0 + int(rec.rate_hz)):
        w = 0.5 * (s.gyr[k] + s.gyr[k + 1])
        r = r * Rotation.from_rotvec(w * dt)
    assert np.degrees((rot[i0 + int(rec.rate_hz)].inv() * r).magnitude()) < 1.5
    assert np.linalg.norm(s.acc[:200].mean(axis=0)) == pytest.approx(G, abs=0.1)
    cyc_r, _ = default_cycles()
    assert np.degrees(np.max(rec.true_angles["R"][rec.time_s > rec.walking_from_s], axis=0)) \
        == pytest.approx(np.degrees(cyc_r.max(axis=0)), abs=0.5)


@pytest.fixture(scope="module")
def from_orientations(synthetic):
    return quiet(process_sensors, without(synthetic.sensors, "acc", "gyr"), synthetic.mapping)


@pytest.fixture(scope="module")
def from_raw(synthetic):
    return quiet(process_sensors, without(synthetic.sensors, "quat"), synthetic.mapping)


@pytest.mark.parametrize("side", ["R", "L"])
def test_orientations_recover_angles(synthetic, from_orientations, side):
    rmse = _rmse(from_orientations, synthetic, side)
    assert np.all(rmse < ORIENTATION_RMSE_DEG), rmse


@pytest.mark.parametrize("side", ["R", "L"])
def test_raw_signals_recover_angles(synthetic, from_raw, side):
    assert from_raw.kinematics.orientation_source == "fused (gyr+acc)"
    rmse = _rmse(from_raw, synthetic, side)
    assert np.all(rmse < RAW_RMSE_DEG), rmse


def test_sensor_to_segment_alignment_found(synthetic, from_orientations):
    """The segment axes found in each sensor match the known (random) mounting."""
    for key, al in from_orientations.kinematics.alignment.items():
        true_sb = synthetic.r_bs[key].T          # segment axes in sensor axes
        err = np.degrees(np.arccos(np.clip(np.sum(al.r_sb * true_sb, axis=0), -1, 1)))
        assert np.all(err < 0.1), (key, err)


def test_mean_cycle_and_duration(synthetic, from_orientations):
    cyc_r, cyc_l = default_cycles()
    res = from_orientations
    for side, cyc in (("R", cyc_r), ("L", cyc_l)):
        c = res.cycles[side]
        assert c.n_selected == 30                  # default: 30 steps averaged
        # heel strikes found from the foot gyroscope are late or early by a few percent of the
        # cycle at most: the mean cycle matches the input up to that phase shift
        d = np.degrees(c.mean - cyc)
        assert np.sqrt(np.mean(d ** 2)) < 3.0
        true_d = np.diff(synthetic.true_heel_strikes[side])
        assert c.mean_duration_s == pytest.approx(np.mean(true_d), rel=0.02)
    assert res.cadence_steps_per_min == pytest.approx(120 / synthetic.info["stride_s"], rel=0.03)
