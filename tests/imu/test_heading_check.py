"""The pelvis heading (a forward: hint, or the magnetometer) is checked against the walking:
during each leg's stance the pelvis accelerates toward the midline; 180° off, it does not."""
from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from exodesign.errors import InputError
from exodesign.imu import process_imu, process_sensors, read_mapping

from .conftest import OPENSENSE, quiet
from .xsens_layouts import EARTH_FIELD, MAPPING, mapping_with_pelvis_forward, without_orientation

pytestmark = pytest.mark.fast


@pytest.fixture(scope="module")
def raw(tmp_path_factory):
    d = tmp_path_factory.mktemp("raw")
    return d, without_orientation(d)


def test_right_hint_passes_and_is_reported(raw):
    d, files = raw
    res = quiet(process_imu, files, read_mapping(mapping_with_pelvis_forward(d / "ok.yaml", "+z")))
    h = res.heading_check
    assert h["checked"] and h["n_stances"] == 24
    assert h["agree_fraction"] == pytest.approx(22 / 24)
    assert h["median_medial_acc_ms2"] == pytest.approx(0.84, abs=0.01)
    # the walking direction from the stance accelerations: the +z hint is 2° from it (SD 9°)
    assert h["heading_error_deg"] == pytest.approx(-2.1, abs=0.1)
    assert h["heading_error_sd_deg"] == pytest.approx(8.6, abs=0.1)
    assert any("pelvis heading (hint) agrees with the walking in 92 % of 24 stances" in n
               for n in res.kinematics.notes)


def test_hint_180_degrees_off_is_one_line(raw):
    d, files = raw
    mp = mapping_with_pelvis_forward(d / "off.yaml", "-z")
    with pytest.raises(InputError) as e:
        quiet(process_imu, files, read_mapping(mp))
    assert str(e.value) == (f"{mp}: sensors.00B42279.forward: the pelvis heading from the forward: "
                            "hint is about 180° off the walking (in 92 % of 24 stances the pelvis "
                            "accelerates toward the stance leg instead of the midline): forward: +z, "
                            "or check the mapping's sides")


def test_magnetometer_180_degrees_off_at_the_pelvis(tmp_path):
    # the pelvis sensor sees the earth field turned by 180° about the vertical (a disturbed field)
    files = without_orientation(tmp_path, mag=True, fields={"00B42279": EARTH_FIELD * [-1, -1, 1]})
    with pytest.raises(InputError) as e:
        quiet(process_imu, files, read_mapping(MAPPING))
    msg = str(e.value)
    assert msg.startswith(f"{MAPPING}: sensors.00B42279: the pelvis heading from the thighs (shared "
                          "magnetic heading) is about 180° off the walking (in 92 % of 24 stances")
    assert msg.endswith("fuse with --no-mag and a forward: hint on the pelvis, and check the "
                        "mapping's sides")


def test_synthetic_hint_off_by_180(synthetic):
    sensors = {k: replace(v, quat=None) for k, v in synthetic.sensors.items()}
    pl = synthetic.mapping.sensors["pelvis"]
    ok = quiet(process_sensors, sensors, synthetic.mapping, side="R")
    assert ok.heading_check["agree_fraction"] == 1.0 and ok.heading_check["n_stances"] == 36
    flipped = replace(synthetic.mapping, sensors={**synthetic.mapping.sensors,
                                                  "pelvis": replace(pl, forward=tuple(-np.asarray(pl.forward)))})
    with pytest.raises(InputError, match=r"^synthetic mapping: sensors.pelvis.forward: the pelvis "
                                         r"heading from the forward: hint is about 180° off the "
                                         r"walking \(in 100 % of 36 stances the pelvis accelerates toward the "
                                         r"stance leg instead of the midline\): forward: -x, or check "
                                         r"the mapping.s sides$"):
        quiet(process_sensors, sensors, flipped, side="R")


def test_without_pelvis_accelerometer_not_checked():
    res = quiet(process_imu, [OPENSENSE / "opensense_walking_orientations.sto"],
                read_mapping(OPENSENSE / "exodesign_mapping_sto.yaml"))
    assert res.heading_check["checked"] is False
    assert "pelvis heading not checked: no accelerometer on the pelvis" in res.kinematics.notes


@pytest.mark.parametrize("key,axis,off_deg,fix", [("forward", "+y", 87, "+z"), ("forward", "-y", 93, "+z"),
                                                  ("right", "-z", 88, "+y")])
def test_hint_naming_a_sideways_axis_is_refused(raw, key, axis, off_deg, fix):
    """A hint 90° off (the medial acceleration then vanishes along Z: the stance vote alone only
    doubts it) is refused from the walking direction, which names the right axis."""
    d, files = raw
    mp = d / f"{key}{axis}.yaml"
    mp.write_text(MAPPING.read_text().replace('"00B42279": {segment: pelvis}',
                                              f'"00B42279": {{segment: pelvis, {key}: "{axis}"}}'))
    with pytest.raises(InputError) as e:
        quiet(process_imu, files, read_mapping(mp))
    assert str(e.value) == (f"{mp}: sensors.00B42279.{key}: the pelvis heading from the {key}: hint is "
                            f"{off_deg}° ± 22° (99 %) off the walking direction of 24 stances (more than 60°): "
                            f"{key}: {fix}, or check the mapping's sides")


def test_right_hint_of_the_other_axis_passes_with_its_heading_error(raw):
    d, files = raw
    mp = d / "right+y.yaml"
    mp.write_text(MAPPING.read_text().replace('"00B42279": {segment: pelvis}',
                                              '"00B42279": {segment: pelvis, right: "+y"}'))
    h = quiet(process_imu, files, read_mapping(mp)).heading_check
    assert h["heading_error_deg"] == pytest.approx(-3.3, abs=0.1) and h["heading_error_sd_deg"] < 9.0


def _true_heading_error_deg(rec, res) -> float:
    """Heading [deg] of the pelvis X the calibration found from the true one (static pose)."""
    from scipy.spatial.transform import Rotation
    i0, i1 = res.kinematics.static
    kp = ("pelvis", None)
    r_ws = Rotation.from_quat(rec.sensors[kp].quat[i0:i1], scalar_first=True).mean()
    x_est = r_ws.apply(res.kinematics.alignment[kp].r_sb[:, 0])[:2]
    x_true = r_ws.apply(rec.r_bs[kp].T[:, 0])[:2]
    return float(np.degrees(np.arctan2(x_true[0] * x_est[1] - x_true[1] * x_est[0], x_true @ x_est)))


def _turned_hint(rec, res, deg):
    """The synthetic mapping with the pelvis hint turned by ``deg`` about the standing vertical."""
    from scipy.spatial.transform import Rotation
    i0, i1 = res.kinematics.static
    y = rec.sensors[("pelvis", None)].acc[i0:i1].mean(axis=0)
    pl = rec.mapping.sensors["pelvis"]
    fwd = Rotation.from_rotvec(np.radians(deg) * y / np.linalg.norm(y)).apply(pl.forward)
    return replace(rec.mapping, sensors={**rec.mapping.sensors, "pelvis": replace(pl, forward=tuple(fwd))})


@pytest.mark.parametrize("seed", [0, 4])
def test_heading_error_is_measured_and_refused_above_60_degrees(seed):
    """Synthetic raw walks (known mounting): the estimated heading error is the true one within
    2.5° (the coarse axis hints are 26° and 50° off and pass); turned further so that the error
    passes 60° they are refused naming the synthetic hint's own axis."""
    from exodesign.imu.synthetic import make_recording

    rec = make_recording(seed=seed)
    sensors = {k: replace(v, quat=None) for k, v in rec.sensors.items()}
    ok = quiet(process_sensors, sensors, rec.mapping, side="R")
    h = ok.heading_check
    true = _true_heading_error_deg(rec, ok)
    assert abs(true) == pytest.approx({0: 25.2, 4: 48.9}[seed], abs=0.1)
    assert abs(h["heading_error_deg"]) == pytest.approx(abs(true), abs=2.5)
    assert h["heading_error_sd_deg"] < 1.0
    turn = float(np.sign(true)) * 40.0                    # 40° further off: 65° and 89°
    with pytest.raises(InputError, match=r"^synthetic mapping: sensors.pelvis.forward: the pelvis heading "
                                         r"from the forward: hint is (6[4-7]|8[7-9]|9[01])° ± 2° \(99 %\) off "
                                         r"the walking direction of 3[56] stances \(more than 60°\): "
                                         rf"forward: \{rec.info['pelvis_forward_hint']}, or check"):
        quiet(process_sensors, sensors, _turned_hint(rec, ok, turn), side="R")


def test_one_side_has_the_stance_vote_only(raw):
    """--side R loads the right leg's sensors only: no left heel strikes, so no heading error."""
    d, files = raw
    res = quiet(process_imu, files, read_mapping(mapping_with_pelvis_forward(d / "r.yaml", "+z")), side="R")
    h = res.heading_check
    assert h["checked"] and h["n_stances"] == 12 and h["heading_error_deg"] is None
    assert ("pelvis heading error from the walking direction not estimated: it needs at least 2 stances "
            "of each foot") in res.kinematics.notes
