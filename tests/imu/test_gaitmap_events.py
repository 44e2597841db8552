"""Initial contacts from the gaitmap foot-IMU sample against its reference stride events."""
from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from exodesign.imu import read_imu_csv
from exodesign.imu.events import match_events, sensor_events

from .conftest import GAITMAP

pytestmark = pytest.mark.fast

RATE = 204.8   # Hz, the dataset's documented rate (no time column)


@pytest.fixture(scope="module")
def gaitmap():
    sensors = read_imu_csv(GAITMAP / "imu_sample.csv", rate_hz=RATE, gyr_units="deg/s")
    ref = pd.read_csv(GAITMAP / "stride_events_sample.csv")
    return sensors, ref


def test_reader_layout(gaitmap):
    sensors, _ = gaitmap
    assert set(sensors) == {"left_sensor", "right_sensor"}
    s = sensors["left_sensor"]
    assert s.gyr.shape == (7928, 3) and s.acc.shape == (7928, 3)
    assert s.time_s[1] - s.time_s[0] == pytest.approx(1 / RATE)
    # at rest (first 0.5 s) the accelerometer reads about g
    assert np.linalg.norm(s.acc[:100].mean(axis=0)) == pytest.approx(9.81, abs=0.3)


@pytest.mark.parametrize("sensor,foot", [("left_sensor", "left"), ("right_sensor", "right")])
def test_initial_contact_error(gaitmap, sensor, foot):
    sensors, ref = gaitmap
    ev, info = sensor_events(sensors[sensor].gyr, RATE, "foot")
    r = ref[ref.foot == foot]
    m = match_events(ev.ic_s, r.ic.to_numpy() / RATE)
    assert m["n_unmatched"] == 0                     # every reference IC found within 250 ms
    assert m["mae_s"] * 1000 <= 20.0, m["mae_s"]
    # toe off too (documented: ~20 ms late on average)
    t = match_events(ev.to_s, r.tc.to_numpy() / RATE)
    assert t["n_unmatched"] == 0 and t["mae_s"] * 1000 <= 40.0


def test_initial_contacts_pooled_as_documented(gaitmap):
    """docs/imu.md: MAE 5.0 ms over 57 contacts (limit 20 ms), largest error 14 ms."""
    sensors, ref = gaitmap
    errors = []
    for sensor, foot in (("left_sensor", "left"), ("right_sensor", "right")):
        ev, _ = sensor_events(sensors[sensor].gyr, RATE, "foot")
        errors.append(match_events(ev.ic_s, ref[ref.foot == foot].ic.to_numpy() / RATE)["errors_s"])
    e = np.concatenate(errors) * 1000
    assert e.size == 57 and np.all(np.isfinite(e))
    assert np.mean(np.abs(e)) == pytest.approx(5.0, abs=0.05)
    assert np.mean(np.abs(e)) <= 20.0 and np.max(np.abs(e)) < 15.0


def test_match_events_pairs_nearest():
    m = match_events([1.0, 2.02, 3.5], [1.01, 2.0, 3.0], max_dt_s=0.25)
    np.testing.assert_allclose(m["errors_s"][:2], [-0.01, 0.02])
    assert np.isnan(m["errors_s"][2]) and m["n_unmatched"] == 1
    assert m["mae_s"] == pytest.approx(0.015)
