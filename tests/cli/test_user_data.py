"""``exodesign evaluate --data``: a user's own joint-angle files instead of the shipped population."""
from __future__ import annotations

from pathlib import Path

import pandas as pd
import pytest

import exodesign

from .helpers import run_cli

DATA = Path(exodesign.__file__).parent / "data" / "opensim-gait2392-walking"
IK = DATA / "gait2392_subject01_walk1_ik.mot"
GRF = DATA / "gait2392_subject01_walk1_grf.mot"

pytestmark = pytest.mark.fast


def test_opensim_file_cut_at_heel_strikes(tmp_path):
    out = tmp_path / "out"
    r = run_cli("evaluate", "--data", IK, "--grf", GRF, "--model", "gait2392", "--gait", "walking",
                "--height-m", "1.803", "--mass-kg", "72.6", "--subject-id", "s01", "--out", out, "--no-figures")
    assert r.returncode == 0, r.stderr
    k = pd.read_parquet(out / "kinematics.parquet")
    assert set(k.subject_id) == {"s01"} and set(k.gait) == {"walking"}
    assert len(k) == 101 * 6
    # gait2392's knee is negative in flexion: after --model gait2392 the knee flexes in swing
    knee = k[(k.muscle_number == 3)].sort_values("sample").joint_angle_deg.to_numpy()
    assert knee.max() > 50.0
    assert "--model gait2392" in (out / "metadata.json").read_text()


@pytest.mark.parametrize("args, field", [
    (("--gait", "walking"), "--height-m"),
    (("--height-m", "1.8"), "--gait"),
    (("--gait", "walking", "--height-m", "1.8"), "knee_angle_r"),          # knee sign not said
    (("--gait", "walking", "--height-m", "180", "--model", "gait2392"), "height_m"),  # cm as m
    (("--gait", "walking", "--height-m", "1.8", "--knee-sign", "flexion_positive"), "--knee-sign"),  # wrong sign
    (("--gait", "walking", "--height-m", "1.8", "--model", "gait2392", "--grf", GRF, "--mass-kg", "-3"), "mass_kg"),
    (("--gait", "walking", "--height-m", "1.8", "--model", "gait2392", "--grf", GRF, "--duration-s", "1.1"),
     "duration_s"),                                                           # the file has a time column
    (("--gait", "walking", "--height-m", "1.8", "--model", "gait2392"), "3.5"),   # 3.5 s: several strides, no GRF
])
def test_bad_user_data_is_one_line_and_writes_nothing(tmp_path, args, field):
    out = tmp_path / "out"
    r = run_cli("evaluate", "--data", IK, *args, "--out", out, "--no-figures")
    assert r.returncode == 2
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and field in lines[0]
    assert not out.exists()
