"""OpenSim .mot/.sto reader and writer, and the mapping to the project's sagittal angles."""
from __future__ import annotations

import warnings
from pathlib import Path

import numpy as np
import pytest

from exodesign.errors import GaitDataError
from exodesign.gait.datasets import data_dir
from exodesign.gait.opensim_io import (HeaderCountWarning, read_opensim_table,
                                       write_opensim_table)
from exodesign.gait.sagittal import coordinate_name, sagittal_angles

pytestmark = pytest.mark.fast

FIXTURES = Path(__file__).parent / "data"
IK = data_dir() / "opensim-gait2392-walking" / "gait2392_subject01_walk1_ik.mot"
GRF = data_dir() / "opensim-gait2392-walking" / "gait2392_subject01_walk1_grf.mot"
MOCO = data_dir() / "opensim-moco-walking" / "coordinates.sto"
MOCO_GRF = data_dir() / "opensim-moco-walking" / "grf_walk.mot"
SIMM = FIXTURES / "simm_style_angles.mot"
QUAT = FIXTURES / "opensense_walking_orientations_first20.sto"


def _data_lines(path, skip):
    """Rows of a file after `skip` lines, split on whitespace (an independent parse)."""
    lines = Path(path).read_text().splitlines()[skip:]
    return [ln.split() for ln in lines if ln.strip()]


# ---------------------------------------------------------------- the four header styles
def test_ik_v1_header_and_values_match_an_independent_parse():
    t = read_opensim_table(IK)
    assert t.style == "ik-v1" and t.name == "Coordinates" and t.in_degrees is True
    assert t.header["nRows"] == "211" and t.header["version"] == "1"
    rows = _data_lines(IK, 10)                  # 10 header lines, then the labels
    assert t.labels == rows[0]
    ref = np.array(rows[1:], dtype=float)
    assert t.data.shape == ref.shape == (211, 24)
    np.testing.assert_array_equal(t.data, ref)
    assert t.data.dtype == np.float64
    assert "Angles are in degrees." in t.comments


def test_grf_header_with_trailing_tabs():
    t = read_opensim_table(GRF)
    assert t.style == "ik-v1" and t.name == "subject01_walk1_grf.mot"
    assert t.data.shape == (1501, 19) and t.labels[2] == "ground_force_vy"
    assert t.notes == []                        # nRows/nColumns agree with the data
    assert t.time[0] == 0.0 and t.time[-1] == 2.5


def test_sto_v3_component_paths_and_wrong_ncolumns_warns():
    with pytest.warns(HeaderCountWarning, match="nColumns=40"):
        t = read_opensim_table(MOCO)
    assert t.style == "sto-v3" and t.in_degrees is False
    assert t.header["DataType"] == "double"
    assert t.data.shape == (1350, 32)           # the header says 40 columns
    assert "/jointset/walker_knee_r/knee_angle_r/value" in t.labels
    np.testing.assert_allclose(np.diff(t.time), 0.001, atol=1e-12)


def test_moco_grf_reads():
    t = read_opensim_table(MOCO_GRF)
    assert t.data.shape == (4778, 19) and t.in_degrees is False
    assert t.column("ground_force_r_vy").max() > 500      # body weight range, newtons


def test_old_simm_header():
    t = read_opensim_table(SIMM)
    assert t.style == "simm" and t.name == "simm_style_angles.mot"
    assert t.header["datacolumns"] == "4" and t.header["range"] == "0.000000 1.100000"
    assert t.in_degrees is None                  # SIMM headers do not say
    ref = np.array(_data_lines(SIMM, 8), dtype=float)   # whitespace-separated columns
    np.testing.assert_array_equal(t.data, ref)
    assert t.labels == ["time", "hip_flexion_r", "knee_angle_r", "ankle_angle_r"]


def test_simm_without_time_column_takes_time_from_range(tmp_path):
    p = tmp_path / "no_time.mot"
    p.write_text("name no_time.mot\ndatacolumns 2\ndatarows 5\nrange 0.5 1.5\nendheader\n"
                 "hip_flexion_r knee_angle_r\n" + "".join(f"{i} {-i}\n" for i in range(5)))
    t = read_opensim_table(p)
    assert t.labels[0] == "time"
    np.testing.assert_allclose(t.time, [0.5, 0.75, 1.0, 1.25, 1.5])
    assert t.notes and "range" in t.notes[0]


def test_quaternion_sto():
    t = read_opensim_table(QUAT)
    assert t.style == "quaternion" and t.data_type == "Quaternion"
    assert t.labels == ["time"] and t.data.shape == (20, 1)
    assert t.quaternion_labels[:2] == ["torso_imu", "pelvis_imu"]
    assert t.quaternions.shape == (20, 8, 4)
    # first cell of the file, parsed by hand
    line = QUAT.read_text().splitlines()[6].split("\t")
    np.testing.assert_array_equal(t.quaternions[0, 0], [float(v) for v in line[1].split(",")])
    # orientation quaternions are unit length
    np.testing.assert_allclose(np.linalg.norm(t.quaternions, axis=2), 1.0, atol=1e-6)


def test_header_counts_wrong_the_data_rows_win(tmp_path):
    p = tmp_path / "wrong_counts.mot"
    p.write_text("x\nversion=1\nnRows=99\nnColumns=7\ninDegrees=yes\nendheader\n"
                 "time\ta\n0\t1\n1\t2\n")
    with pytest.warns(HeaderCountWarning) as rec:
        t = read_opensim_table(p)
    assert t.data.shape == (2, 2)
    assert len(rec) == 2 and len(t.notes) == 2


def test_whitespace_separated_sto(tmp_path):
    p = tmp_path / "spaces.sto"
    p.write_text("Coordinates\ninDegrees=no\nendheader\ntime  a   b\n0.0  1.5  -2\n0.1 2.5 -3\n")
    t = read_opensim_table(p)
    np.testing.assert_array_equal(t.data, [[0.0, 1.5, -2.0], [0.1, 2.5, -3.0]])


# ---------------------------------------------------------------- writer
def test_round_trip_write_read(tmp_path, rng):
    labels = ["time", "hip_flexion_r", "knee_angle_r", "ankle_angle_r"]
    data = np.column_stack([np.linspace(0, 1.2, 50), rng.normal(0, 1, (50, 3)) * 0.7])
    for deg in (True, False):
        p = write_opensim_table(tmp_path / f"rt_{deg}.mot", labels, data, in_degrees=deg)
        back = read_opensim_table(p)
        assert back.labels == labels and back.in_degrees is deg
        assert back.header["version"] == "1" and back.notes == []
        np.testing.assert_allclose(back.data, data, rtol=0, atol=1e-12)


def test_round_trip_of_a_shipped_file(tmp_path):
    t = read_opensim_table(IK)
    p = write_opensim_table(tmp_path / "ik_copy.mot", t.labels, t.data, in_degrees=True)
    back = read_opensim_table(p)
    np.testing.assert_allclose(back.data, t.data, rtol=0, atol=1e-12)
    a = sagittal_angles(t, "R", model="gait2392")
    b = sagittal_angles(back, "R", model="gait2392")
    np.testing.assert_allclose(a.angles, b.angles, rtol=0, atol=1e-12)


@pytest.mark.parametrize("labels, data, field", [
    (["time", "a"], [[0.0, np.nan]], "a"),
    (["time", "time"], [[0.0, 1.0]], "time"),
    (["time", "a b"], [[0.0, 1.0]], "a b"),
    (["time", "a"], [[0.0, 1.0, 2.0]], None),
])
def test_writer_refuses_bad_input_and_writes_nothing(tmp_path, labels, data, field):
    p = tmp_path / "out.mot"
    with pytest.raises(GaitDataError) as e:
        write_opensim_table(p, labels, np.array(data), in_degrees=True)
    assert "out.mot" in str(e.value)
    if field:
        assert field in str(e.value)
    assert list(tmp_path.iterdir()) == []


# ---------------------------------------------------------------- sagittal mapping
def test_component_path_labels_resolve():
    assert coordinate_name("/jointset/walker_knee_r/knee_angle_r/value") == \
        ("knee_angle_r", "walker_knee_r")
    assert coordinate_name("knee_angle_r") == ("knee_angle_r", None)
    assert coordinate_name("/jointset/hip_r/hip_flexion_r/speed")[0].endswith("/speed")


def test_gait2392_knee_needs_a_sign_and_is_flipped():
    t = read_opensim_table(IK)
    with pytest.raises(GaitDataError, match="ambiguous knee sign") as e:
        sagittal_angles(t, "R")
    assert "knee_angle_r" in str(e.value) and "gait2392_subject01_walk1_ik.mot" in str(e.value)
    s = sagittal_angles(t, "R", model="gait2392")
    s2 = sagittal_angles(t, "R", knee_sign="flexion_negative")
    np.testing.assert_array_equal(s.angles, s2.angles)
    np.testing.assert_allclose(s.angles[:, 1], -np.radians(t.column("knee_angle_r")))
    np.testing.assert_allclose(s.angles[:, 0], np.radians(t.column("hip_flexion_r")))
    np.testing.assert_allclose(s.angles[:, 2], np.radians(t.column("ankle_angle_r")))
    assert np.degrees(s.angles[:, 1]).max() > 60          # swing knee flexion, now positive
    assert s.knee_sign_source == "model preset 'gait2392'"


def test_wrong_knee_sign_is_caught():
    with pytest.raises(GaitDataError, match="looks negative in flexion") as e:
        sagittal_angles(IK, "R", knee_sign="flexion_positive")
    assert "knee_angle_r" in str(e.value)


def test_contradicting_sign_and_model():
    with pytest.raises(GaitDataError, match="contradicts"):
        sagittal_angles(IK, "R", knee_sign="flexion_positive", model="gait2392")


def test_moco_rajagopal_radians_and_walker_knee():
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", HeaderCountWarning)
        t = read_opensim_table(MOCO)
    s = sagittal_angles(t, "L")                 # walker_knee: no argument needed
    assert s.knee_sign == "flexion_positive" and "walker_knee_l" in s.knee_sign_source
    assert s.columns[1] == "/jointset/walker_knee_l/knee_angle_l/value"
    np.testing.assert_array_equal(s.angles[:, 1], t.column(s.columns[1]))   # radians as is
    assert sagittal_angles(t, "R", model="rajagopal").knee_sign == "flexion_positive"


def test_simm_fixture_needs_units_and_sign():
    with pytest.raises(GaitDataError, match="inDegrees"):
        sagittal_angles(SIMM, "R", model="gait2392")
    s = sagittal_angles(SIMM, "R", model="gait2392", in_degrees=True)
    raw = read_opensim_table(SIMM)
    np.testing.assert_allclose(np.degrees(s.angles[:, 1]), -raw.column("knee_angle_r"))


def test_moco_knee_beta_columns_are_degrees_despite_the_header():
    """Noticed in the data: the patellofemoral `knee_angle_r_beta` columns hold degrees in a
    file declared inDegrees=no; the unit check flags them if they are ever used."""
    from exodesign.gait.validate import check_declared_units
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", HeaderCountWarning)
        t = read_opensim_table(MOCO)
    lab = "/jointset/patellofemoral_r/knee_angle_r_beta/value"
    with pytest.raises(GaitDataError, match="degrees\\?") as e:
        check_declared_units(t.path, t.column(lab)[:, None], [lab], in_degrees=False)
    assert lab in str(e.value)
    # and the beta column is the knee angle in degrees
    np.testing.assert_allclose(t.column(lab),
                               np.degrees(t.column("/jointset/walker_knee_r/knee_angle_r/value")),
                               rtol=0.05, atol=0.5)
