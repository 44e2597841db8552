"""The OpenSense walking recording (shipped copy): Xsens matrices and the quaternion .sto."""
from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from exodesign.imu import read_opensim_quaternions, read_xsens_txt
from exodesign.imu.mapping import read_mapping

from .conftest import OPENSENSE, xsens_files

pytestmark = pytest.mark.fast

# the two inputs hold the same orientations (the .sto was written from the Xsens files, six
# decimals): their joint angles must agree to this
AGREEMENT_DEG = 0.01


@pytest.mark.parametrize("which", ["xsens", "sto"])
@pytest.mark.parametrize("side", ["R", "L"])
def test_knee_peak_in_swing(opensense_results, which, side):
    c = opensense_results[which].cycles[side]
    knee = np.degrees(c.mean[:, 1])
    peak = knee.max()
    assert 55.0 <= peak <= 75.0, peak
    # the peak is in swing: after toe off (about 60 % of the cycle), before the next heel strike
    at = 100 * np.argmax(knee) / (len(knee) - 1)
    assert 60.0 <= at <= 90.0, at
    assert c.n_selected >= 6


@pytest.mark.parametrize("which", ["xsens", "sto"])
@pytest.mark.parametrize("side", ["R", "L"])
def test_hip_and_ankle_physiological(opensense_results, which, side):
    m = np.degrees(opensense_results[which].cycles[side].mean)
    hip, ankle = m[:, 0], m[:, 2]
    # walking: hip about -20..+35 deg, range 25-55; ankle about -30..+20, range 15-40
    assert -25 < hip.min() < 5 and 15 < hip.max() < 40, (hip.min(), hip.max())
    assert 25 <= np.ptp(hip) <= 55
    assert -35 < ankle.min() < 0 and 0 < ankle.max() < 25, (ankle.min(), ankle.max())
    assert 15 <= np.ptp(ankle) <= 40
    # knee near extension at heel strike
    assert -10 < np.degrees(opensense_results[which].cycles[side].mean[0, 1]) < 15


def test_two_inputs_agree(opensense_results):
    xs, st = opensense_results["xsens"], opensense_results["sto"]
    for side in ("R", "L"):
        a, b = xs.cycles[side], st.cycles[side]
        assert a.n_cycles == b.n_cycles and np.array_equal(a.selected, b.selected)
        assert np.max(np.abs(np.degrees(a.mean - b.mean))) < AGREEMENT_DEG
        np.testing.assert_allclose(a.duration_s, b.duration_s, atol=1e-6)
    # time series over the whole common record too
    n = min(len(xs.time_s), len(st.time_s))
    for side in ("R", "L"):
        d = np.degrees(xs.angles[side][:n] - st.angles[side][:n])
        assert np.max(np.abs(d)) < AGREEMENT_DEG


def test_xsens_matrix_reader_matches_sto_quaternions():
    """Mat[i][j] (element i, j of sensor→global) read as rotations equals the .sto quaternions."""
    sto = read_opensim_quaternions(OPENSENSE / "opensense_walking_orientations.sto")
    mapping = read_mapping(OPENSENSE / "myIMUMappings.xml")
    for f in xsens_files():
        (name, rec), = read_xsens_txt(f).items()
        label = {v: k for k, v in mapping.aliases.items()}[name]
        q = sto[label].quat
        n = len(q)
        rel = Rotation.from_quat(rec.quat[:n], scalar_first=True).inv() * \
            Rotation.from_quat(q, scalar_first=True)
        assert np.degrees(rel.magnitude()).max() < 1e-3
        assert rec.rate_hz == 100.0 and rec.acc is not None and rec.gyr is None


def test_cadence_and_durations_consistent(opensense_results):
    r = opensense_results["sto"]
    s = r.summary()
    for side in ("R", "L"):
        c = r.cycles[side]
        # durations are differences of consecutive heel strikes
        ic = r.events[side].ic_s
        assert np.all(np.isin(np.round(c.start_s, 9), np.round(ic, 9)))
        assert s["per_side"][side]["cadence_steps_per_min"] == pytest.approx(120 / c.mean_duration_s)
    assert 70 < r.cadence_steps_per_min < 130
