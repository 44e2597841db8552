"""Heel strikes from the shank gyroscope: against the synthetic truth and, on the OpenSense walk,
against the heel strikes of the foot sensors."""
from __future__ import annotations

import numpy as np
import pytest

from exodesign.imu import process_imu, process_sensors, read_mapping
from exodesign.imu.events import match_events

from .conftest import OPENSENSE, quiet, xsens_files

pytestmark = pytest.mark.fast


@pytest.fixture(scope="module")
def opensense():
    mp = read_mapping(OPENSENSE / "exodesign_mapping_xsens.yaml")
    return (quiet(process_imu, xsens_files(), mp, event_segment="foot"),
            quiet(process_imu, xsens_files(), mp, event_segment="shank"))


@pytest.mark.parametrize("side,mae_ms,bias_ms", [("R", 18.5, -18.5), ("L", 14.6, -14.6)])
def test_shank_heel_strikes_against_synthetic_truth(synthetic, side, mae_ms, bias_ms):
    res = quiet(process_sensors, synthetic.sensors, synthetic.mapping, event_segment="shank", side=side)
    m = match_events(res.events[side].ic_s, synthetic.true_heel_strikes[side][2:-1])
    assert m["n_unmatched"] == 0 and m["n_reference"] >= 33
    assert m["mae_s"] * 1000 == pytest.approx(mae_ms, abs=0.1)
    assert m["bias_s"] * 1000 == pytest.approx(bias_ms, abs=0.1)
    assert m["mae_s"] * 1000 <= 20.0


@pytest.mark.parametrize("side,mae_ms", [("R", 16.4), ("L", 22.3)])
def test_shank_heel_strikes_match_the_foot_ones(opensense, side, mae_ms):
    foot, shank = opensense
    m = match_events(shank.events[side].ic_s, foot.events[side].ic_s)
    assert m["mae_s"] * 1000 == pytest.approx(mae_ms, abs=0.1)
    assert abs(m["bias_s"]) * 1000 <= 10.0          # neither late nor early on average
    assert m["n_matched"] >= 11


def test_shank_toe_off_is_not_the_dip_after_heel_strike(opensense):
    """Toe off comes after the loading dip that follows the previous heel strike."""
    _, shank = opensense
    for side in ("R", "L"):
        ev = shank.events[side]
        ok = np.isfinite(ev.to_s[1:])
        gap = (ev.to_s[1:] - ev.ic_s[:-1])[ok]
        stride = np.median(np.diff(ev.ic_s))
        assert gap.size >= 8 and np.all(gap > 0.3 * stride), np.round(gap / stride, 2)
        assert np.all(ev.to_s[1:][ok] < ev.ms_s[1:][ok])


def test_shank_late_on_the_foot_is_where_the_foot_lands_late(opensense):
    """Where the shank heel strike comes more than 40 ms after the foot one (R 1 step, L 2 of 12),
    the foot accelerometer's landing impact (its largest |a| in the 150 ms after the foot event)
    comes with the shank event (within 15 ms) and 45–80 ms after the foot event: there the foot's
    ω_z dips below zero before the landing and rises again, so the reference is early, not the
    shank late. These steps hold the L MAE above 20 ms (median |error| 10 ms per side)."""
    from exodesign.imu.pipeline import load_sensors

    foot, shank = opensense
    mp = read_mapping(OPENSENSE / "exodesign_mapping_xsens.yaml")
    sensors = quiet(load_sensors, xsens_files(), mp, ("R", "L"))
    late = {"R": 0, "L": 0}
    for side in ("R", "L"):
        ref = foot.events[side].ic_s
        err = match_events(shank.events[side].ic_s, ref)["errors_s"]
        assert np.nanmedian(np.abs(err)) * 1000 == pytest.approx({"R": 9.7, "L": 10.3}[side], abs=0.1)
        f = sensors[("foot", side)]
        acc = np.linalg.norm(f.acc, axis=1)
        for a, e in zip(ref, err):
            if not e > 0.040:
                continue
            late[side] += 1
            w = np.flatnonzero((f.time_s > a) & (f.time_s <= a + 0.150))
            t_hit = f.time_s[w[np.argmax(acc[w])]]
            assert abs(t_hit - (a + e)) < 0.015 and 0.045 < t_hit - a < 0.080
    assert late == {"R": 1, "L": 2}
