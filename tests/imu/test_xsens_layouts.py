"""Xsens MT exports separated by commas or semicolons, with or without ``//`` header lines:
the same signals as the shipped tab-separated exports, or a one-line error naming the column."""
from __future__ import annotations

import numpy as np
import pytest

from exodesign.errors import InputError
from exodesign.imu import process_imu, read_imu_file, read_mapping, read_xsens_txt

from .conftest import quiet, xsens_files
from .xsens_layouts import MAPPING, rewrite_all, split, write

pytestmark = pytest.mark.fast

FOOT_R = [f for f in xsens_files() if f.name.endswith("00B421EF.txt")][0]


def _same(a, b):
    assert a.name == b.name and a.rate_hz == b.rate_hz
    np.testing.assert_array_equal(a.time_s, b.time_s)
    np.testing.assert_array_equal(a.acc, b.acc)
    np.testing.assert_allclose(a.quat, b.quat, atol=1e-12)


@pytest.mark.parametrize("sep,with_header,decimal,suffix", [
    (",", True, ".", ".txt"),
    (",", False, ".", ".txt"),
    (";", True, ".", ".txt"),
    (";", False, ",", ".txt"),          # semicolons with decimal commas
    (",", True, ".", ".csv"),           # an Xsens export saved as .csv
    ("\t", False, ".", ".txt"),
])
def test_layout_reads_like_the_tab_export(tmp_path, sep, with_header, decimal, suffix):
    h, names, rows = split(FOOT_R)
    f = write(tmp_path / (FOOT_R.stem + suffix), h, names, rows, sep, with_header, decimal)
    got = read_imu_file(f, rate_hz=None if with_header else 100.0)
    ref = read_xsens_txt(FOOT_R)
    assert set(got) == {"00B421EF"}
    _same(got["00B421EF"], ref["00B421EF"])
    assert got["00B421EF"].acc.shape == (2469, 3)


def test_comma_exports_give_the_documented_angles(tmp_path):
    files = rewrite_all(tmp_path, ",")
    res = quiet(process_imu, files, read_mapping(MAPPING))
    s = res.summary()["per_side"]
    assert s["R"]["knee_flexion_peak_deg"] == pytest.approx(57.6, abs=0.05)
    assert s["L"]["knee_flexion_peak_deg"] == pytest.approx(64.6, abs=0.05)
    assert res.kinematics.orientation_source == "given"


def test_semicolon_exports_without_header_need_the_mapping_rate(tmp_path):
    h, names, rows = split(FOOT_R)
    f = write(tmp_path / FOOT_R.name, h, names, rows, ";", with_header=False)
    with pytest.raises(InputError) as e:
        read_imu_file(f)
    assert str(e.value) == (f"{f}: Update Rate: no '// Update Rate: ...Hz' header line: give "
                            "rate_hz in the mapping")
    assert read_imu_file(f, rate_hz=100.0)["00B421EF"].rate_hz == 100.0


def test_missing_column_is_named_with_the_columns_found(tmp_path):
    h, names, rows = split(FOOT_R)
    j = names.index("Acc_Z")
    names = names[:j] + names[j + 1:]
    rows = [r[:j] + r[j + 1:] for r in rows]
    f = write(tmp_path / FOOT_R.name, h, names, rows, ",")
    with pytest.raises(InputError) as e:
        read_imu_file(f)
    msg = str(e.value)
    assert "\n" not in msg
    assert msg.startswith(f"{f}: Acc_Z: missing column (columns found: PacketCounter, SampleTimeFine,")
    assert "Acc_X, Acc_Y, Mat[1][1]" in msg


def test_no_sensor_columns_lists_what_was_found(tmp_path):
    h, names, rows = split(FOOT_R)
    keep = [j for j, c in enumerate(names) if not c.startswith(("Acc_", "Mat["))]
    f = write(tmp_path / FOOT_R.name, h, [names[j] for j in keep], [[r[j] for j in keep] for r in rows], ";")
    with pytest.raises(InputError) as e:
        read_imu_file(f)
    assert str(e.value) == (f"{f}: Acc_X: missing column: no Acc_*, Gyr_*, Quat_* or Mat[i][j] "
                            f"columns (columns found: {', '.join(names[j] for j in keep)})")


def test_ragged_row_is_named(tmp_path):
    h, names, rows = split(FOOT_R)
    rows[10] = rows[10][:-3]
    f = write(tmp_path / FOOT_R.name, h, names, rows, ",")
    with pytest.raises(InputError) as e:
        read_imu_file(f)
    assert str(e.value) == f"{f}: data row 11: 23 cells, expected 26 (comma-separated header)"


def test_incomplete_quaternion_is_named(tmp_path):
    """A quaternion export (Mat[i][j] turned into Quat_q0..q3) missing one component."""
    h, names, rows = split(FOOT_R)
    rec = read_xsens_txt(FOOT_R)["00B421EF"]
    keep = [j for j, c in enumerate(names) if not c.startswith("Mat[")]
    full = [names[j] for j in keep] + ["Quat_q0", "Quat_q1", "Quat_q2", "Quat_q3"]
    qrows = [[r[j] for j in keep] + [f"{v:.6f}" for v in rec.quat[i]] for i, r in enumerate(rows)]
    f = write(tmp_path / FOOT_R.name, h, full, qrows, ",")
    got = read_imu_file(f)["00B421EF"]
    assert (got.rotation.inv() * rec.rotation).magnitude().max() < 1e-5      # 6 decimals [rad]
    f = write(tmp_path / FOOT_R.name, h, full[:-1], [r[:-1] for r in qrows], ",")
    with pytest.raises(InputError) as e:
        read_imu_file(f)
    assert str(e.value).startswith(f"{f}: Quat_q3: missing column (columns found: PacketCounter,")
