"""Bad inputs give one-line errors naming file and field, or warnings; never silent wrong angles."""
from __future__ import annotations

import re
import shutil

import numpy as np
import pytest

from exodesign.errors import InputError
from exodesign.imu import process_imu, read_imu_csv, read_mapping, read_xsens_txt, run_imu
from exodesign.imu.records import ImuWarning
from exodesign.imu.synthetic import make_recording, write_csv

from .conftest import OPENSENSE, quiet, xsens_files

pytestmark = pytest.mark.fast

STO = OPENSENSE / "opensense_walking_orientations.sto"
STO_MAP = OPENSENSE / "exodesign_mapping_sto.yaml"


def _mapping_text(rec, **extra):
    lines = [f"{k}: {v}" for k, v in extra.items()] + ["sensors:"]
    for name, p in rec.mapping.sensors.items():
        bits = [f"segment: {p.segment}"] + ([f"side: {p.side}"] if p.side else [])
        if p.forward is not None:
            j = int(np.argmax(np.abs(p.forward)))
            bits.append(f"forward: {'+' if p.forward[j] > 0 else '-'}{'xyz'[j]}")
        lines.append(f"  {name}: {{{', '.join(bits)}}}")
    return "\n".join(lines) + "\n"


@pytest.fixture(scope="module")
def short_rec():
    return make_recording(n_strides=12, seed=2)


@pytest.fixture
def raw_csv(tmp_path, short_rec):
    path = tmp_path / "raw.csv"
    write_csv(short_rec, path)
    mp = tmp_path / "map.yaml"
    mp.write_text(_mapping_text(short_rec, units="{gyr: deg/s}"))
    return path, mp


def _one_line(e: InputError):
    msg = str(e)
    assert "\n" not in msg
    return msg


def test_missing_sensor_in_mapping(tmp_path):
    text = STO_MAP.read_text().replace("  tibia_l_imu: {segment: shank, side: L}\n", "")
    mp = tmp_path / "map.yaml"
    mp.write_text(text)
    with pytest.raises(InputError) as e:
        quiet(process_imu, [STO], read_mapping(mp))
    msg = _one_line(e.value)
    assert str(mp) in msg and "sensors" in msg and "shank L" in msg


def test_mapped_sensor_not_in_files(tmp_path):
    mp = tmp_path / "map.yaml"
    mp.write_text(STO_MAP.read_text().replace("femur_r_imu:", "femur_x_imu:"))
    with pytest.raises(InputError, match=r"sensors\.femur_x_imu: sensor for the thigh R is in none of the files"):
        quiet(process_imu, [STO], read_mapping(mp))


def test_wrong_sampling_rate(tmp_path):
    mp = tmp_path / "map.yaml"
    mp.write_text(STO_MAP.read_text().replace("rate_hz: 100", "rate_hz: 120"))
    with pytest.raises(InputError) as e:
        quiet(process_imu, [STO], read_mapping(mp))
    msg = _one_line(e.value)
    assert str(STO) in msg and "DataRate" in msg and "120" in msg and "100" in msg


def test_rate_header_disagrees_with_time_column(tmp_path):
    bad = tmp_path / "o.sto"
    bad.write_text(STO.read_text().replace("DataRate=100.000000", "DataRate=60.000000", 1))
    with pytest.raises(InputError, match=r"o\.sto: DataRate: sampling rate 100 Hz \(time column\) but 60 Hz"):
        quiet(process_imu, [bad], read_mapping(STO_MAP))


def _drop_rows(src, dst, first, count):
    lines = src.read_text().splitlines(keepends=True)
    head = [i for i, ln in enumerate(lines) if ln.startswith("PacketCounter")][0]
    del lines[head + 1 + first: head + 1 + first + count]
    dst.write_text("".join(lines))


def test_short_gap_filled_with_warning_and_its_cycle_rejected(tmp_path):
    files = []
    for f in xsens_files():
        dst = tmp_path / f.name
        if f.name.endswith("00B4227D.txt"):          # right shank: 5 packets (50 ms) lost mid-walk
            _drop_rows(f, dst, 1400, 5)
        else:
            shutil.copy(f, dst)
        files.append(dst)
    mp = OPENSENSE / "exodesign_mapping_xsens.yaml"
    with pytest.warns(ImuWarning, match=r"00B4227D.*5 missing samples.*filled"):
        res = process_imu(files, read_mapping(mp))
    c = res.cycles["R"]
    t_gap = res.time_s[0] + 14.0                      # the dropped packets sit 14 s into the record
    hit = (c.start_s <= t_gap + 0.1) & (c.end_s >= t_gap)
    assert hit.any() and np.all(c.reason[hit] == "gap") and not c.selected[hit].any()


def test_long_gap_refused(tmp_path):
    f = [x for x in xsens_files() if x.name.endswith("00B4227D.txt")][0]
    dst = tmp_path / f.name
    _drop_rows(f, dst, 1400, 30)                      # 0.3 s
    with pytest.raises(InputError) as e:
        read_xsens_txt(dst)
    msg = _one_line(e.value)
    assert f"{dst}: PacketCounter: sensor 00B4227D: gap of 30 samples (0.3 s)" in msg


def test_nan_cells_are_gaps(tmp_path, raw_csv, short_rec):
    path, mp = raw_csv
    lines = path.read_text().splitlines()
    cells = lines[500].split(",")
    cells[3] = ""
    lines[500] = ",".join(cells)
    path.write_text("\n".join(lines) + "\n")
    with pytest.warns(ImuWarning, match="1 missing samples"):
        recs = read_imu_csv(path, gyr_units="deg/s")
    assert all(np.isfinite(r.acc).all() for r in recs.values())


def test_saturated_gyroscope_is_an_error(tmp_path):
    rec = make_recording(n_strides=12, seed=2)        # own copy: modified below
    s = rec.sensors[("shank", "R")]
    clip = np.radians(250.0)                          # a ±250 °/s sensor on a swinging shank
    s.gyr[:] = np.clip(s.gyr, -clip, clip)
    path = tmp_path / "sat.csv"
    write_csv(rec, path)
    mp = tmp_path / "map.yaml"
    mp.write_text(_mapping_text(rec, units="{gyr: deg/s}"))
    with pytest.raises(InputError) as e:
        quiet(process_imu, [path], read_mapping(mp))
    msg = _one_line(e.value)
    assert "shank_R_gyr_x" in msg and "saturated" in msg and str(path) in msg


def test_saturated_accelerometer_warns(tmp_path):
    rec = make_recording(n_strides=12, seed=2)        # own copy: modified below
    s = rec.sensors[("foot", "L")]
    s.acc[:] = np.clip(s.acc, -2.5 * 9.81, 2.5 * 9.81)
    path = tmp_path / "sat.csv"
    write_csv(rec, path)
    mp = tmp_path / "map.yaml"
    mp.write_text(_mapping_text(rec, units="{gyr: deg/s}", acc_range_g=2.5))
    with pytest.warns(ImuWarning, match=r"foot_L_acc_x: sensor foot_L: \d+ saturated samples"):
        res = process_imu([path], read_mapping(mp), n_steps=0)
    assert res.cycles["L"].n_selected > 0


def test_gyroscope_unit_must_be_stated(raw_csv, tmp_path):
    path, _ = raw_csv
    with pytest.raises(InputError, match=r"pelvis_gyr_x: unit of the angular velocity not stated"):
        read_imu_csv(path)
    with pytest.raises(InputError, match=r"declared in rad/s peaks at \d+: deg/s\?"):
        read_imu_csv(path, gyr_units="rad/s")


def test_wrong_orientation_up(tmp_path):
    mp = tmp_path / "map.yaml"
    mp.write_text(STO_MAP.read_text().replace("orientation_up: +z", "orientation_up: +y"))
    with pytest.raises(InputError, match=r"orientation_up: the flexion axes are not horizontal about orientation_up \+y"):
        quiet(process_imu, [STO], read_mapping(mp))
    # with an accelerometer (Xsens files) gravity itself shows it
    mx = tmp_path / "mx.yaml"
    mx.write_text((OPENSENSE / "exodesign_mapping_xsens.yaml").read_text().replace("+z", "-x"))
    with pytest.raises(InputError, match=r"gravity is \d+° away from orientation_up -x"):
        quiet(process_imu, xsens_files(), read_mapping(mx))


def test_no_static_pose(tmp_path):
    rec = make_recording(n_strides=10, static_s=0.2, seed=3)
    path = tmp_path / "walk.csv"
    write_csv(rec, path)
    mp = tmp_path / "map.yaml"
    mp.write_text(_mapping_text(rec, units="{gyr: deg/s}"))
    with pytest.raises(InputError, match=r"static_s: no static calibration pose found"):
        quiet(process_imu, [path], read_mapping(mp))


def test_pelvis_heading_needed_without_magnetometer(tmp_path, raw_csv):
    path, mp = raw_csv
    text = re.sub(r", forward: [+-][xyz]", "", mp.read_text())
    mp.write_text(text)
    with pytest.raises(InputError, match=r"sensors\.pelvis\.forward: without a magnetometer"):
        quiet(process_imu, [path], read_mapping(mp))


@pytest.mark.parametrize("text,field", [
    ("sensors:\n  a: {segment: knee, side: R}\n", "sensors.a.segment"),
    ("sensors:\n  a: {segment: thigh}\n", "sensors.a.side"),
    ("sensors:\n  a: {segment: thigh, side: X}\n", "sensors.a.side"),
    ("sensors:\n  a: {segment: pelvis, forward: +w}\n", "sensors.a.forward"),
    ("sensors:\n  a: {segment: thigh, side: R}\n  b: {segment: femur, side: right}\n", "sensors.b"),
    ("rate_hz: fast\nsensors:\n  a: {segment: pelvis}\n", "rate_hz"),
    ("sensor:\n  a: {segment: pelvis}\n", "sensor"),
    ("units: {gyr: rpm}\nsensors:\n  a: {segment: pelvis}\n", "units.gyr"),
])
def test_mapping_errors(tmp_path, text, field):
    mp = tmp_path / "m.yaml"
    mp.write_text(text)
    with pytest.raises(InputError) as e:
        read_mapping(mp)
    assert e.value.field == field and str(mp) in str(e.value)


def test_sensor_ids_keep_leading_zeros(tmp_path):
    mp = tmp_path / "m.yaml"
    mp.write_text("sensors:\n  00123400: {segment: pelvis}\n")
    assert "00123400" in read_mapping(mp).sensors


def test_failed_run_writes_nothing(tmp_path):
    out = tmp_path / "gait.csv"
    mp = tmp_path / "map.yaml"
    mp.write_text(STO_MAP.read_text().replace("rate_hz: 100", "rate_hz: 120"))
    with pytest.raises(InputError):
        quiet(run_imu, [STO], mp, out)
    assert list(tmp_path.iterdir()) == [mp]
