"""``orientation`` given|fused|auto and ``use_mag`` (``--orientation``, ``--no-mag``) on Xsens
exports rebuilt from the shipped ones: comma-separated, gyroscope instead of orientation columns,
optionally a magnetometer."""
from __future__ import annotations

import pytest
from click.testing import CliRunner

from exodesign.cli import cli
from exodesign.errors import InputError
from exodesign.imu import process_imu, read_mapping

from .conftest import quiet, xsens_files
from .xsens_layouts import MAPPING, mapping_with_pelvis_forward, without_orientation

pytestmark = pytest.mark.fast


@pytest.fixture(scope="module")
def raw(tmp_path_factory):
    """Acc + Gyr exports (no orientation), and a mapping with the pelvis forward hint."""
    d = tmp_path_factory.mktemp("raw")
    return without_orientation(d), read_mapping(mapping_with_pelvis_forward(d / "map.yaml"))


@pytest.fixture(scope="module")
def raw_mag(tmp_path_factory):
    d = tmp_path_factory.mktemp("raw_mag")
    return without_orientation(d, mag=True)


def _pelvis(files):
    return [f for f in files if str(f).endswith("00B42279.txt")][0]


def _peaks(res):
    s = res.summary()["per_side"]
    return round(s["R"]["knee_flexion_peak_deg"], 1), round(s["L"]["knee_flexion_peak_deg"], 1)


def test_fused_without_orientation_columns(raw):
    files, mp = raw
    res = quiet(process_imu, files, mp, orientation="fused")
    assert res.kinematics.orientation_source == "fused (gyr+acc)"
    # the file's own orientations give 57.6° / 64.6° (docs/imu.md)
    assert _peaks(res) == (61.2, 66.0)
    assert res.summary()["per_side"]["R"]["n_selected"] == 7
    auto = quiet(process_imu, files, mp)                     # auto: no orientation → fused
    assert _peaks(auto) == _peaks(res)


def test_given_without_orientation_columns_is_one_line(raw):
    files, mp = raw
    with pytest.raises(InputError) as e:
        process_imu(files, mp, orientation="given")
    assert str(e.value) == (f"{_pelvis(files)}: Quat_q0..q3 / Mat[i][j]: sensor 00B42279 has no "
                            "orientation columns: --orientation given needs them (use "
                            "--orientation fused to fuse Acc and Gyr)")


def test_fused_needs_a_gyroscope():
    with pytest.raises(InputError) as e:
        process_imu(xsens_files(), read_mapping(MAPPING), orientation="fused")
    assert str(e.value) == (f"{_pelvis(xsens_files())}: Gyr_X..Z: sensor 00B42279 has no gyroscope data: "
                            "--orientation fused needs accelerometer and gyroscope")


def test_magnetometer_used_or_left_out(raw_mag, raw):
    res = quiet(process_imu, raw_mag, read_mapping(MAPPING))
    assert res.kinematics.orientation_source == "fused (gyr+acc+mag)"
    assert res.kinematics.alignment[("pelvis", None)].z_source == "thighs"
    assert _peaks(res) == (59.8, 63.5)
    # without the magnetometer the pelvis heading needs a hint …
    with pytest.raises(InputError, match=r"exodesign_mapping_xsens.yaml: sensors.00B42279.forward: "
                                         r"without a magnetometer"):
        quiet(process_imu, raw_mag, read_mapping(MAPPING), use_mag=False)
    # … and with one the magnetometer columns are ignored: the same as without them
    res = quiet(process_imu, raw_mag, raw[1], orientation="fused", use_mag=False)
    assert res.kinematics.orientation_source == "fused (gyr+acc)"
    assert _peaks(res) == (61.2, 66.0)


def test_no_mag_with_given_orientations_is_refused():
    with pytest.raises(InputError) as e:
        process_imu(xsens_files(), read_mapping(MAPPING), orientation="given", use_mag=False)
    assert str(e.value) == "--no-mag: applies to fused orientations only (--orientation fused)"
    with pytest.raises(InputError) as e:                      # auto would take the given ones
        process_imu(xsens_files(), read_mapping(MAPPING), use_mag=False)
    assert str(e.value) == ("--no-mag: applies to fused orientations only; the files hold "
                            "orientations, used as given (add --orientation fused)")


def test_cli_options(raw, tmp_path):
    files, mp = raw
    runner = CliRunner()
    args = ["imu", *map(str, files), "--mapping", mp.source, "--out", str(tmp_path / "g.csv")]
    r = runner.invoke(cli, args + ["--orientation", "given"])
    assert r.exit_code != 0
    lines = [ln for ln in r.output.splitlines() if ln.strip()]
    assert lines == [f"error: {_pelvis(files)}: Quat_q0..q3 / Mat[i][j]: sensor 00B42279 has no orientation "
                     "columns: --orientation given needs them (use --orientation fused to fuse Acc "
                     "and Gyr)"]
    assert not (tmp_path / "g.csv").exists()
    r = runner.invoke(cli, args + ["--orientation", "fused", "--no-mag", "--n-steps", "0"])
    assert r.exit_code == 0, r.output
    assert "wrote" in r.output and (tmp_path / "g.csv").exists()
    import json
    meta = json.loads((tmp_path / "g.json").read_text())
    assert meta["orientation_source"] == "fused (gyr+acc)"
    assert meta["command"]["orientation"] == "fused" and meta["command"]["no_mag"] is True
    assert meta["pelvis_heading_check"]["checked"] is True
