"""``evaluate --data`` on joint curves the shape check cannot see: a hip offset, a knee spike, a doubled or
radians-labelled column, two strides in one record — each refused in one line naming the file, the column
and the likely cause (or cut into its strides), with and without ``--no-shape-check``; the clean files give
the results they gave before these checks (the numbers pinned here were measured on the code without them)."""
from __future__ import annotations

import json

import numpy as np
import pandas as pd
import pytest

from exodesign.gait import read_opensim_table, write_opensim_table
from tests._curvefiles import HIP, KNEE, cycle_csv, offset, scaled, spike
from tests._gaitfiles import GRF, IK, mean_cycle

from .helpers import assert_one_line_error, run_cli

pytestmark = pytest.mark.fast
CSV_ARGS = ("--gait", "walking", "--height-m", "1.75", "--no-figures", "--format", "csv")
MOT_ARGS = ("--gait", "walking", "--height-m", "1.803", "--mass-kg", "72.6", "--model", "gait2392", "--no-figures",
            "--format", "csv")
#: (iliopsoas max contraction, hamstring max |velocity| m/s) of the clean files before the checks existed.
CLEAN_CSV = (0.140186, 0.357085)          # wbds-walk-s01's mean cycle, one stride at 100 Hz
CLEAN_MOT = (0.068542, 0.308136)          # the shipped gait2392 walk cut at its GRF heel strikes
NO_SHAPE = [(), ("--no-shape-check",)]


def _results(out):
    s = pd.read_csv(out / "summary.csv").set_index("muscle")
    return float(s.loc["iliopsoas", "max_contraction"]), float(s.loc["hamstring", "max_abs_velocity_mps"]), s


def _edited_ik(path, column, edit):
    """The shipped gait2392 IK with ``column`` changed by ``edit(time, values) -> values`` (degrees)."""
    t = read_opensim_table(IK)
    data = t.data.copy()
    j = t.labels.index(column)
    data[:, j] = edit(t.time, data[:, j].copy())
    return write_opensim_table(path, t.labels, data, in_degrees=True, name="ik")


# ---------------------------------------------------------------- clean files: accepted, results unchanged

@pytest.mark.parametrize("flags", NO_SHAPE)
def test_the_clean_csv_is_accepted_with_unchanged_results(tmp_path, flags):
    out = tmp_path / "out"
    r = run_cli("evaluate", "--data", cycle_csv(tmp_path / "walk.csv"), *CSV_ARGS, *flags, "--out", out)
    assert r.returncode == 0, r.stderr
    ilio, ham, _ = _results(out)
    assert (ilio, ham) == pytest.approx(CLEAN_CSV, abs=2e-6)


def test_the_clean_shipped_mot_is_accepted_with_unchanged_results(tmp_path):
    out = tmp_path / "out"
    r = run_cli("evaluate", "--data", IK, "--grf", GRF, *MOT_ARGS, "--out", out)
    assert r.returncode == 0, r.stderr
    assert _results(out)[:2] == pytest.approx(CLEAN_MOT, abs=2e-6)


# ---------------------------------------------------------------- refused, the cause named

@pytest.mark.parametrize("flags", NO_SHAPE)
def test_a_hip_with_the_pelvic_tilt_left_in_is_refused(tmp_path, flags):
    """+30° on a hip whose mean is 20.9° (before: iliopsoas contraction 14.0 % → 29.0 % and a new "fails")."""
    path = cycle_csv(tmp_path / "hip30.csv", edit=offset(HIP, 30.0))
    r = run_cli("evaluate", "--data", path, *CSV_ARGS, *flags, "--out", tmp_path / "out")
    assert_one_line_error(r, f"{path}: hip_flexion_deg: hip mean 51° vs 14 ± 8° in the shipped walking population",
                          "pelvic tilt not removed?")
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize("flags", NO_SHAPE)
def test_a_40_degree_knee_spike_over_3_samples_is_refused(tmp_path, flags):
    """A marker swap (before: hamstring peak velocity 0.36 → 2.17 m/s)."""
    path = cycle_csv(tmp_path / "spike.csv", edit=spike(KNEE, 40.0, 0.40, 3))
    r = run_cli("evaluate", "--data", path, *CSV_ARGS, *flags, "--out", tmp_path / "out")
    assert_one_line_error(r, f"{path}: knee_flexion_deg: knee jumps +", "between 0.390 and 0.400 s",
                          "a marker swap or a dropped frame?")


def test_a_knee_spike_in_a_lab_export_is_refused_naming_its_column(tmp_path):
    def swap(t, v):
        i = int(np.searchsorted(t, 2.0))
        v[i:i + 3] -= 40.0                      # gait2392: knee_angle_r negative in flexion
        return v
    path = _edited_ik(tmp_path / "ik.mot", "knee_angle_r", swap)
    r = run_cli("evaluate", "--data", path, "--grf", GRF, *MOT_ARGS, "--no-shape-check", "--out", tmp_path / "out")
    assert_one_line_error(r, f"{path}: knee_angle_r: knee jumps +", "at 60 Hz", "a marker swap or a dropped frame?")


@pytest.mark.parametrize("flags", NO_SHAPE)
def test_radians_in_columns_labelled_degrees_are_refused(tmp_path, flags):
    path = cycle_csv(tmp_path / "rad.csv", edit=lambda t, a: np.radians(a))
    r = run_cli("evaluate", "--data", path, *CSV_ARGS, *flags, "--out", tmp_path / "out")
    assert_one_line_error(r, f"{path}: hip_flexion_deg: declared in degrees", "radians?")


def test_a_doubled_hip_is_refused_naming_the_factor(tmp_path):
    path = cycle_csv(tmp_path / "double.csv", edit=scaled(HIP, 2.0))
    r = run_cli("evaluate", "--data", path, *CSV_ARGS, "--no-shape-check", "--out", tmp_path / "out")
    assert_one_line_error(r, f"{path}: hip_flexion_deg: hip range of motion", "× the shipped walking population's",
                          "consistent with ×2: twice the angle?")


# ---------------------------------------------------------------- two strides: cut, not one cycle

@pytest.mark.parametrize("flags", NO_SHAPE)
def test_two_strides_in_one_time_based_csv_are_cut_into_two_cycles(tmp_path, flags):
    """Before: refused with advice to pass --no-shape-check, which then took them as one 1.98 s cycle."""
    _, T = mean_cycle("walking", 0)
    out = tmp_path / "out"
    r = run_cli("evaluate", "--data", cycle_csv(tmp_path / "two.csv", n_strides=2), *CSV_ARGS, *flags, "--out", out)
    assert r.returncode == 0, r.stderr
    f = json.loads((out / "metadata.json").read_text())["gaits"]["walking"]["user_files"][0]
    assert f["cycles"] == 2 and f["events_from"] == "whole_record+kinematics"
    hs = np.asarray(f["heel_strikes_s"])
    assert hs[0] == 0.0 and hs[-1] == pytest.approx(2 * T, abs=1e-4)
    np.testing.assert_allclose(np.diff(hs), T, atol=0.012)             # 0.998 and 0.982 s
    ilio, ham, s = _results(out)
    assert s.duration_s.iloc[0] == pytest.approx(T, abs=1e-6)          # the wearer's mean stride
    assert (ilio, ham) == pytest.approx(CLEAN_CSV, rel=0.01)


# ---------------------------------------------------------------- the documented limit

def test_a_gradian_hip_cannot_be_told_from_a_wider_hip(tmp_path):
    """× 400/360 lies inside the shipped wearers' own hip ranges (docs/data.md): accepted, and the iliopsoas
    velocity is 15 % higher — what the checks cannot catch."""
    out = tmp_path / "out"
    r = run_cli("evaluate", "--data", cycle_csv(tmp_path / "gon.csv", edit=scaled(HIP, 400 / 360)), *CSV_ARGS,
                "--out", out)
    assert r.returncode == 0, r.stderr
    s = _results(out)[2]
    assert s.loc["iliopsoas", "max_abs_velocity_mps"] == pytest.approx(0.306239, abs=2e-6)    # clean: 0.267120
