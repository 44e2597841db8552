"""``evaluate --data`` and studies on a user's own records: events, GRF layouts, sides, the filter,
warnings on one line, the intake in the metadata, and runs whose resolved study names every file
by its absolute path."""
from __future__ import annotations

import json
import shutil

import numpy as np
import pytest
import yaml

from exodesign.gait import read_opensim_table

from tests._gaitfiles import GRF, IK, RUN_IK, renamed_grf
from .helpers import assert_one_line_error, run_cli

pytestmark = pytest.mark.fast
STUDIES = __import__("pathlib").Path(__file__).resolve().parents[2] / "studies"
WALK = ("--gait", "walking", "--height-m", "1.803", "--mass-kg", "72.6", "--model", "gait2392", "--no-figures")


def _simm(path, t0=0.5, t1=4.0, rows_said=999):
    """The gait2392 IK in a SIMM header whose row count is wrong."""
    t = read_opensim_table(IK)
    keep = [t.labels.index(c) for c in ("time", "hip_flexion_r", "knee_angle_r", "ankle_angle_r")]
    sel = (t.time >= t0) & (t.time <= t1)
    lines = [f"name {path.name}", "datacolumns 4", f"datarows {rows_said}", f"range {t0} {t1}", "inDegrees=yes",
             "endheader", " ".join(t.labels[i] for i in keep)]
    lines += [" ".join(f"{v:.6f}" for v in row) for row in t.data[sel][:, keep]]
    path.write_text("\n".join(lines) + "\n")
    return path


def test_kinematic_events_both_sides_and_the_intake_in_the_metadata(tmp_path):
    out = tmp_path / "out"
    r = run_cli("evaluate", "--data", IK, *WALK, "--events", "kinematics", "--side", "both", "--out", out)
    assert r.returncode == 0, r.stderr
    meta = json.loads((out / "metadata.json").read_text())
    files = meta["gaits"]["walking"]["user_files"]
    assert [(f["side"], f["cycles"]) for f in files] == [("R", 1), ("L", 2)]
    np.testing.assert_allclose(files[0]["heel_strikes_s"], [1.848, 3.068], atol=0.01)
    assert files[0]["events_from"] == "kinematics"
    assert files[0]["knee_sign"] == "flexion_negative" and files[0]["knee_sign_source"] == "model preset 'gait2392'"
    assert files[0]["lowpass"] == {"type": "butterworth zero-lag (sosfiltfilt)", "order": 4, "cutoff_hz": 6.0}
    assert files[0]["sample_rate_hz"] == pytest.approx(60.0, abs=1e-3) and not files[0]["resampled_uniform"]
    assert "--side both --events kinematics" in meta["command"]


def test_grf_layout_with_prefixes_and_the_filter_switched_off(tmp_path):
    grf = renamed_grf(tmp_path / "grf.mot", {"ground_force_vy": "R_ground_force_vy",
                                             "1_ground_force_vy": "L_ground_force_vy"})
    out = tmp_path / "out"
    r = run_cli("evaluate", "--data", IK, "--grf", grf, "--side", "L", "--lowpass", "none", *WALK, "--out", out)
    assert r.returncode == 0, r.stderr
    f = json.loads((out / "metadata.json").read_text())["gaits"]["walking"]["user_files"][0]
    assert f["events_from"] == "grf L_ground_force_vy" and f["side"] == "L" and f["lowpass"] is None
    np.testing.assert_allclose(f["heel_strikes_s"], [1.2449, 2.4588], atol=2e-3)


def test_header_count_warning_is_one_line_without_python_source(tmp_path):
    simm = _simm(tmp_path / "simm.mot")
    out = tmp_path / "out"
    r = run_cli("evaluate", "--data", simm, "--grf", GRF, *WALK, "--out", out)
    assert r.returncode == 0, r.stderr
    warn = [line for line in r.stderr.splitlines() if line.strip()]
    assert warn == [f"warning: {simm}: header datarows=999 but the data have 211; using the data"]


@pytest.mark.parametrize("args, tokens", [
    (("--data", RUN_IK, "--gait", "running", "--height-m", "1.8", "--model", "rajagopal"),
     ("bmclab_run_ik.mot: hip_flexion_r", "19.8° at the hip_flexion", "--events kinematics")),
    (("--data", IK, "--grf", GRF, "--gait", "walking", "--height-m", "1.83", "--mass-kg", "6.6", "--model", "gait2392"),
     ("mass_kg: 6.6 kg at 1.83 m is a body-mass index of 2.0 kg/m²",)),
    (("--data", IK, "--events", "0.6,abc", *WALK), ("--events", "neither heel-strike times")),
    (("--data", IK, "--events", "1.8,0.6", *WALK), ("--events", "two increasing heel-strike times")),
    (("--data", IK, "--grf-column", "Fz", *WALK), ("--grf-column", "give --grf")),
    (("--data", IK, "--grf", GRF, "--grf-column", "Fz", *WALK), ("grf.mot: Fz: missing column", "ground_force_vy")),
    (("--data", IK, "--grf", GRF, "--lowpass", "fast", *WALK), ("lowpass_hz", "'fast' is neither a frequency")),
])
def test_bad_intake_is_one_line(tmp_path, args, tokens):
    r = run_cli("evaluate", *args, "--out", tmp_path / "out")
    assert_one_line_error(r, *tokens)
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize("field, value, tokens", [
    ("mass_kg", 6.6, ("population.files.0.mass_kg", "6.6 kg at 1.83 m is a body-mass index of 2.0")),
    ("events_s", [0.6], ("population.files.0.events_s", "1 heel-strike time(s): give at least two")),
    ("events_s", "kinematic", ("population.files.0.events_s", "'kinematic': give heel-strike times [s]")),
    ("lowpass_hz", -3, ("population.files.0.lowpass_hz", "cut-off -3 Hz")),
    ("side", "left", ("population.files.0.side",)),
])
def test_study_file_fields_are_checked(tmp_path, field, value, tokens):
    d = yaml.safe_load((STUDIES / "walking_only.yaml").read_text())
    f = {"paths": [str(IK)], "grf": str(GRF), "gait": "walking", "height_m": 1.83, "model": "gait2392"}
    d["population"] = {"name": "none", "files": [{**f, field: value}]}
    path = tmp_path / "s.yaml"
    path.write_text(yaml.safe_dump(d))
    assert_one_line_error(run_cli("validate", path), "s.yaml", *tokens)


def _user_study(tmp_path):
    """A study on the user's own files only (relative paths beside the study file), a small budget."""
    folder = tmp_path / "study"
    (folder / "data").mkdir(parents=True)
    shutil.copy(IK, folder / "data" / "walk_ik.mot")
    _simm(folder / "data" / "simm.mot")
    renamed_grf(folder / "data" / "walk_grf.mot", {"ground_force_vy": "R_ground_force_vy",
                                                   "1_ground_force_vy": "L_ground_force_vy"})
    d = yaml.safe_load((STUDIES / "walking_only.yaml").read_text())
    d["population"] = {"name": "none", "files": [
        {"paths": ["data/walk_ik.mot"], "grf": "data/walk_grf.mot", "gait": "walking", "height_m": 1.803,
         "mass_kg": 72.6, "model": "gait2392", "subject_id": "s01", "side": "both"},
        {"paths": ["data/simm.mot"], "gait": "walking", "height_m": 1.70, "mass_kg": 65.0, "model": "gait2392",
         "subject_id": "s02", "events_s": "kinematics", "lowpass_hz": 8}]}
    d.pop("holdout", None)
    d.pop("output", None)
    d["optimizer"].update(trials=20, population_size=10)
    path = folder / "s.yaml"
    path.write_text(yaml.safe_dump(d))
    return path


@pytest.mark.slow
def test_run_on_user_files_names_them_absolute_and_a_copied_run_folder_exports_and_works(tmp_path):
    study = _user_study(tmp_path)
    run = tmp_path / "run"
    r = run_cli("optimize", study, "--out", run, "--quiet", cwd=tmp_path)
    assert r.returncode in (0, 3), r.stderr[-3000:]
    simm = study.parent / "data" / "simm.mot"
    said = [line for line in r.stderr.splitlines() if "datarows" in line or "Warning" in line]
    assert said == [f"warning: {simm}: header datarows=999 but the data have 211; using the data"]
    resolved = yaml.safe_load((run / "study.resolved.yaml").read_text())
    files = resolved["population"]["files"]
    assert files[0]["paths"] == [str(study.parent / "data" / "walk_ik.mot")] and files[1]["paths"] == [str(simm)]
    assert files[0]["grf"] == str(study.parent / "data" / "walk_grf.mot")
    assert files[0]["side"] == "both" and files[1]["events_s"] == "kinematics" and files[1]["lowpass_hz"] == 8
    copy = tmp_path / "elsewhere" / "copied_run"
    shutil.copytree(run, copy)
    shutil.rmtree(run)
    elsewhere = tmp_path / "elsewhere"
    stem = sorted(p.stem for p in (copy / "designs").glob("*.yaml"))[0]
    r = run_cli("export", copy, "--design", stem, "--format", "mot", "--out", elsewhere / "cycles.mot",
                "--gait", "walking", cwd=elsewhere)
    assert r.returncode == 0, r.stderr[-3000:]
    assert (elsewhere / "cycles.mot").exists()
    r = run_cli("worker", copy, "--trials", "30", "--quiet", cwd=elsewhere)
    assert r.returncode == 0, r.stderr[-3000:]
