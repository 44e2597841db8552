"""The Xsens time base (PacketCounter / rate, SampleTimeFine checked) and the standing-angle
offset of the mapping, on exports rebuilt from the shipped ones."""
from __future__ import annotations

import numpy as np
import pytest

from exodesign.errors import InputError
from exodesign.imu import process_imu, read_imu_file, read_mapping

from .conftest import OPENSENSE, quiet
from .xsens_layouts import split, write

pytestmark = pytest.mark.fast

STO = OPENSENSE / "opensense_walking_orientations.sto"
STO_MAP = OPENSENSE / "exodesign_mapping_sto.yaml"
FOOT_R = sorted(OPENSENSE.glob("MT_*00B421EF.txt"))[0]


def _with_ticks(tmp_path, ticks_per_sample, with_header=True):
    h, names, rows = split(FOOT_R)
    j = names.index("SampleTimeFine")
    for r in rows:
        r[j] = str((int(r[0]) * ticks_per_sample + 4294960000) % 4294967296)   # wraps at 2³²
    return write(tmp_path / FOOT_R.name, h, names, rows, ",", with_header)


def test_time_is_packet_counter_over_the_rate(tmp_path):
    rec = read_imu_file(_with_ticks(tmp_path, 100))["00B421EF"]          # 100 Hz ticks agree
    assert rec.time_s[0] == pytest.approx(472 / 100.0)                   # first counter 00472
    assert rec.time_s[-1] == pytest.approx((472 + 2468) / 100.0)
    f = _with_ticks(tmp_path, 100, with_header=False)
    with pytest.raises(InputError) as e:                                 # 120 Hz stated, 100 Hz ticks
        read_imu_file(f, rate_hz=120.0)
    assert str(e.value) == (f"{f}: SampleTimeFine: sampling rate 100 Hz (SampleTimeFine ticks; 120 Hz "
                            "from the rate_hz) but 120 Hz expected: wrong rate_hz or file")


def test_sample_time_fine_disagreeing_with_the_header(tmp_path):
    f = _with_ticks(tmp_path, 200)                                       # ticks of a 50 Hz record
    with pytest.raises(InputError) as e:
        read_imu_file(f)
    assert str(e.value) == (f"{f}: SampleTimeFine: sampling rate 50 Hz (SampleTimeFine ticks; 100 Hz "
                            "from the header 'Update Rate') but 100 Hz expected: wrong rate_hz or file")


def test_without_header_and_ticks_the_mapping_rate_sets_the_time(tmp_path):
    h, names, rows = split(FOOT_R)
    f = write(tmp_path / FOOT_R.name, h, names, rows, ";", with_header=False)
    rec = read_imu_file(f, rate_hz=50.0)["00B421EF"]
    assert rec.time_s[1] - rec.time_s[0] == pytest.approx(1 / 50.0) and rec.rate_hz == 50.0


def test_standing_angles_offset(tmp_path):
    base = quiet(process_imu, [STO], read_mapping(STO_MAP), side="R")
    mp = tmp_path / "map.yaml"
    mp.write_text(STO_MAP.read_text() + "\nstanding_angles_deg: {knee: 5, ankle: -2}\n")
    res = quiet(process_imu, [STO], read_mapping(mp), side="R")
    np.testing.assert_allclose(np.degrees(res.mean - base.mean), np.tile([0.0, 5.0, -2.0], (101, 1)),
                               atol=1e-9)
    assert res.summary()["standing_angles_deg"] == pytest.approx({"hip": 0.0, "knee": 5.0, "ankle": -2.0})


@pytest.mark.parametrize("text,msg", [
    ("standing_angles_deg: {knee: 60}", "standing_angles_deg.knee: 60 out of range (-45 < value < 45)"),
    ("standing_angles_deg: {elbow: 3}", "standing_angles_deg.elbow: unknown joint (hip, knee, ankle)"),
    ("standing_angles_deg: 5", "standing_angles_deg: expected {hip: deg, knee: deg, ankle: deg}"),
])
def test_standing_angles_errors(tmp_path, text, msg):
    mp = tmp_path / "map.yaml"
    mp.write_text(STO_MAP.read_text() + "\n" + text + "\n")
    with pytest.raises(InputError) as e:
        read_mapping(mp)
    assert str(e.value) == f"{mp}: {msg}"
