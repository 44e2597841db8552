"""run_imu (the logic of ``exodesign imu``): files written, read back by the gait layer and
accepted by ``exodesign evaluate``."""
from __future__ import annotations

import json
import os
import subprocess
import sys

import numpy as np
import pandas as pd
import pytest

from exodesign.errors import InputError
from exodesign.gait import load_gait_files, read_angle_csv
from exodesign.imu import run_imu
from exodesign.imu.synthetic import default_cycles, make_recording, write_csv

from .conftest import OPENSENSE, quiet
from .test_bad_inputs import _mapping_text

pytestmark = pytest.mark.fast

STO = OPENSENSE / "opensense_walking_orientations.sto"
STO_MAP = OPENSENSE / "exodesign_mapping_sto.yaml"


@pytest.fixture(scope="module")
def sto_run(tmp_path_factory):
    d = tmp_path_factory.mktemp("imu")
    out = quiet(run_imu, [STO], STO_MAP, d / "gait.csv", plot=True)
    return out


def test_files_written(sto_run):
    d = sto_run.parent
    names = {p.name for p in d.iterdir()}
    assert names == {"gait.csv", "gait_R.csv", "gait_L.csv", "gait_cycles.csv", "gait.json", "gait.png"}
    assert (d / "gait.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    meta = json.loads((d / "gait.json").read_text())
    assert set(meta["per_side"]) == {"R", "L"}
    assert meta["command"]["n_steps"] == 30 and meta["files"]["gait"] == "gait.csv"


def test_gait_file_is_read_by_the_gait_layer(sto_run):
    d = sto_run.parent
    meta = json.loads((d / "gait.json").read_text())
    series = read_angle_csv(sto_run)
    assert series.time_s is not None and len(series.time_s) == 101
    assert series.time_s[-1] == pytest.approx(meta["duration_s"])
    knee = np.degrees(series.angles[:, 1])
    cyc = pd.read_csv(d / "gait_cycles.csv")
    sel = cyc[cyc.selected]
    # the mean cycle is the mean of the selected cycles of both sides
    mean_from_cycles = sel.groupby("cycle_pct")["knee_flexion_deg"].mean().to_numpy()
    np.testing.assert_allclose(knee[:-1], mean_from_cycles[:-1], atol=1e-6)
    gs = load_gait_files([sto_run], gait="walking", height_m=1.8)
    assert gs.n_subjects == 1 and gs.cycles.n_cycles == 1
    assert gs.duration_s[0] == pytest.approx(meta["duration_s"], rel=1e-6)
    assert gs.duration_source[0] == "time_column"
    np.testing.assert_allclose(np.degrees(gs.angles[0]), np.degrees(series.angles), atol=1e-6)
    for side in ("R", "L"):
        s = read_angle_csv(d / f"gait_{side}.csv")
        assert np.degrees(s.angles[:, 1]).max() == pytest.approx(meta["per_side"][side]["knee_flexion_peak_deg"])


@pytest.mark.slow  # the CLI in a fresh process
def test_exodesign_evaluate_accepts_it(sto_run, tmp_path):
    env = dict(os.environ, MPLBACKEND="Agg")
    p = subprocess.run([sys.executable, "-m", "exodesign.cli", "evaluate", "--data", str(sto_run),
                        "--gait", "walking", "--height-m", "1.8", "--out", str(tmp_path / "ev"),
                        "--no-figures", "--format", "csv"], capture_output=True, text=True, env=env,
                       timeout=300)
    assert p.returncode == 0, p.stderr
    summ = pd.read_csv(tmp_path / "ev" / "summary.csv")
    assert len(summ) == 6 and summ.duration_s.iloc[0] == pytest.approx(
        json.loads((sto_run.parent / "gait.json").read_text())["duration_s"], rel=1e-6)


def test_raw_csv_end_to_end(tmp_path):
    """Synthetic raw gyroscope + accelerometer CSV → run_imu → the input cycles back (≤ 3°)."""
    rec = make_recording(seed=5)
    path = tmp_path / "raw.csv"
    write_csv(rec, path)
    mp = tmp_path / "map.yaml"
    mp.write_text(_mapping_text(rec, units="{gyr: deg/s}", rate_hz=100))
    out = quiet(run_imu, [path], mp, tmp_path / "gait.csv", side="R", n_steps=0)
    assert not (tmp_path / "gait_R.csv").exists()     # one side: no per-side copies
    s = read_angle_csv(out)
    cyc_r, _ = default_cycles()
    # the mean cycle carries the heel-strike timing error of the synthetic foot (a few % of the
    # cycle); compare after the best circular shift of ≤ 5 %
    a = np.degrees(s.angles[:-1])
    b = np.degrees(cyc_r[:-1])
    best = min(np.sqrt(np.mean((np.roll(a, k, axis=0) - b) ** 2)) for k in range(-5, 6))
    assert best < 3.0
    meta = json.loads((tmp_path / "gait.json").read_text())
    assert meta["orientation_source"] == "fused (gyr+acc)"
    assert meta["duration_s"] == pytest.approx(rec.info["stride_s"], rel=0.03)


def test_out_must_be_new_csv(sto_run, tmp_path):
    with pytest.raises(InputError, match="--out: exists"):
        run_imu([STO], STO_MAP, sto_run)
    with pytest.raises(InputError, match="--out: the gait file must end in .csv"):
        run_imu([STO], STO_MAP, tmp_path / "gait.txt")
    with pytest.raises(InputError, match="FILES: file not found"):
        run_imu([tmp_path / "nope.sto"], STO_MAP, tmp_path / "g.csv")


def test_overwrite_and_options(sto_run, tmp_path):
    out = tmp_path / "g.csv"
    quiet(run_imu, [STO], STO_MAP, out, side="L", n_steps=5)
    meta = json.loads((tmp_path / "g.json").read_text())
    assert meta["per_side"]["L"]["n_selected"] == 5 and list(meta["per_side"]) == ["L"]
    quiet(run_imu, [STO], STO_MAP, out, side="L", n_steps=0, overwrite=True)
    meta = json.loads((tmp_path / "g.json").read_text())
    assert meta["per_side"]["L"]["n_selected"] == meta["per_side"]["L"]["n_accepted"]
    assert not any(p.name.startswith(".") for p in tmp_path.iterdir())   # no temp files left
