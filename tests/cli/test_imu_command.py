"""``exodesign imu``: IMU recordings → a gait file that ``exodesign evaluate --data`` reads."""
from __future__ import annotations

from pathlib import Path

import pandas as pd
import pytest

import exodesign

from .helpers import run_cli

OPENSENSE = Path(exodesign.__file__).parent / "data" / "imu" / "opensense-imu-walking"

pytestmark = pytest.mark.fast


def test_xsens_recording_to_gait_file_to_evaluate(tmp_path):
    out = tmp_path / "gait.csv"
    r = run_cli("imu", *sorted(OPENSENSE.glob("MT_*.txt")), "--mapping", OPENSENSE / "exodesign_mapping_xsens.yaml",
                "--out", out, "--plot")
    assert r.returncode == 0, r.stderr
    assert out.exists() and out.with_suffix(".png").exists()
    ev = tmp_path / "ev"
    r = run_cli("evaluate", "--data", out, "--gait", "walking", "--height-m", "1.75", "--out", ev, "--no-figures")
    assert r.returncode == 0, r.stderr
    k = pd.read_parquet(ev / "kinematics.parquet")
    knee = k[k.muscle_number == 3].joint_angle_deg
    assert 55.0 <= knee.max() <= 75.0


def test_missing_mapping_file_is_one_line_and_writes_nothing(tmp_path):
    out = tmp_path / "gait.csv"
    r = run_cli("imu", *sorted(OPENSENSE.glob("MT_*.txt")), "--mapping", tmp_path / "nope.yaml", "--out", out)
    assert r.returncode == 2
    assert len(r.stderr.strip().splitlines()) == 1 and "nope.yaml" in r.stderr
    assert list(tmp_path.iterdir()) == []


def test_each_warning_is_said_once_on_stderr(tmp_path):
    """The OpenSense walk has fewer accepted cycles than asked for: one ``warning:`` line per side on
    stderr, not repeated as a Python warning, and none on stdout."""
    import os
    import subprocess
    import sys

    env = {k: v for k, v in os.environ.items() if k != "PYTHONWARNINGS"}
    env["MPLBACKEND"] = "Agg"
    r = subprocess.run([sys.executable, "-m", "exodesign.cli", "imu", *map(str, sorted(OPENSENSE.glob("MT_*.txt"))),
                        "--mapping", str(OPENSENSE / "exodesign_mapping_xsens.yaml"), "--out", str(tmp_path / "g.csv")],
                       env=env, capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stderr
    lines = r.stderr.strip().splitlines()
    assert lines and all(line.startswith("warning: ") for line in lines), lines
    assert any("fewer than the 30 asked for" in line for line in lines)
    assert len(set(lines)) == len(lines)
    assert not any(line.startswith("warning:") for line in r.stdout.splitlines()) and "ImuWarning" not in r.stderr
