"""Study and design files that used to run with a silently wrong meaning: each is one clear line, exit 2."""
from __future__ import annotations

import os
from pathlib import Path

import pytest
import yaml

from .helpers import assert_one_line_error, run_cli

pytestmark = pytest.mark.fast

STUDIES = Path(__file__).resolve().parents[2] / "studies"


def _study(tmp_path, text: str | None = None, **changes) -> Path:
    d = yaml.safe_load((STUDIES / "walking_only.yaml").read_text())
    for dotted, v in changes.items():
        t = d
        keys = dotted.split("__")
        for k in keys[:-1]:
            t = t[k]
        t[keys[-1]] = v
    path = tmp_path / "s.yaml"
    path.write_text(text if text is not None else yaml.safe_dump(d))
    return path


@pytest.mark.parametrize("field, value, tokens", [
    ("optimizer__trials", True, ("optimizer", "trials", "YAML boolean")),
    ("optimizer__population_size", False, ("population_size", "YAML boolean")),
    ("optimizer__seed", True, ("seed", "YAML boolean")),
    ("requirements", [{"action": "hip_flexion", "gait": "walking", "torque_nm_per_kg": 1e300}],
     ("requirements.0.torque_nm_per_kg", "less than or equal to 20")),
    ("requirements", [{"action": "hip_flexion", "gait": "walking", "torque_nm": 1e9}],
     ("requirements.0.torque_nm", "less than or equal to 2000")),
    ("margins", {"contraction_points": 26}, ("margins.contraction_points", "leave no contraction")),
    ("robustness", {"draws": 0}, ("robustness.draws",)),
    ("holdout", {"share": 1.0}, ("holdout.share",)),
])
def test_values_with_a_wrong_meaning_are_refused(tmp_path, field, value, tokens):
    r = run_cli("validate", _study(tmp_path, **{field: value}))
    assert_one_line_error(r, "s.yaml", *tokens)


def test_a_step_larger_than_the_range_is_refused(tmp_path):
    d = yaml.safe_load((STUDIES / "walking_only.yaml").read_text())
    d["design_space"]["variables"][0]["step_m"] = 0.2
    path = tmp_path / "s.yaml"
    path.write_text(yaml.safe_dump(d))
    r = run_cli("validate", path)
    assert_one_line_error(r, "s.yaml", "design_space", "step_m 0.2 m leaves one value")


def test_a_duplicate_key_is_refused_with_its_line(tmp_path):
    text = (STUDIES / "walking_only.yaml").read_text() + "optimizer:\n  trials: 3\n"
    r = run_cli("validate", _study(tmp_path, text=text))
    assert_one_line_error(r, "s.yaml", "duplicate key 'optimizer'", "line")


def test_cr_only_line_ends_are_read(tmp_path):
    text = (STUDIES / "walking_only.yaml").read_text().replace("\n", "\r")
    r = run_cli("validate", _study(tmp_path, text=text))
    assert r.returncode == 0, r.stderr


def _not_a_text_file(path: Path, kind: str) -> bool:
    """Make ``path`` a FIFO, a link to /dev/zero or a folder; False for any other kind."""
    if kind == "fifo":
        os.mkfifo(path)
    elif kind == "dev_zero":
        path.symlink_to("/dev/zero")
    elif kind == "folder":
        path.mkdir()
    else:
        return False
    return True


@pytest.mark.parametrize("kind", ["fifo", "dev_zero", "folder", "binary", "huge", "symlink_loop"])
def test_files_that_are_not_studies_are_refused_without_reading_them(tmp_path, kind):
    path = tmp_path / "s.yaml"
    if _not_a_text_file(path, kind):
        pass
    elif kind == "binary":
        path.write_bytes(b"format: \x00\x01\x02")
    elif kind == "huge":
        with open(path, "wb") as f:
            f.truncate(1 << 30)                    # a 1 GB sparse file
    elif kind == "symlink_loop":
        path.symlink_to(tmp_path / "s.yaml")
    r = run_cli("validate", path, timeout=60)
    assert_one_line_error(r, "s.yaml")


def test_a_design_file_with_a_duplicate_key_is_refused(tmp_path):
    r = run_cli("preset", "paper", "--out", tmp_path / "d.yaml")
    assert r.returncode == 0, r.stderr
    text = (tmp_path / "d.yaml").read_text()
    key = next(line.split(":")[0] for line in text.splitlines() if line.startswith("pelvic_tilt"))
    (tmp_path / "d.yaml").write_text(text + f"{key}: 0.1\n")
    r = run_cli("evaluate", tmp_path / "d.yaml", "--out", tmp_path / "o", "--subjects", "wbds-walk-s01",
                "--gait", "walking", "--no-figures")
    assert_one_line_error(r, "d.yaml", "duplicate key")


def test_a_per_kg_requirement_names_the_wearer_without_a_mass(tmp_path):
    csv = tmp_path / "me.csv"
    rows = ["phase,hip_flexion_deg,knee_flexion_deg,ankle_dorsiflexion_deg"]
    import numpy as np

    from exodesign.gait.population import reference_cycle

    ref = np.degrees(reference_cycle("walking", 101))          # a plausible walking cycle
    for ph, (h, k, a) in zip(np.linspace(0, 100, 101), ref):
        rows.append(f"{ph:.6g},{h:.6g},{k:.6g},{a:.6g}")
    csv.write_text("\n".join(rows) + "\n")
    d = yaml.safe_load((STUDIES / "walking_only.yaml").read_text())
    d["population"] = {"name": "none", "files": [{"paths": [str(csv)], "gait": "walking", "height_m": 1.75,
                                                  "duration_s": 1.1}]}
    d["requirements"] = [{"action": "ankle_plantar_flexion", "gait": "walking", "phase_percent": [40, 60],
                          "torque_nm_per_kg": 0.1}]
    d.pop("holdout", None)
    path = tmp_path / "s.yaml"
    path.write_text(yaml.safe_dump(d))
    r = run_cli("validate", path)
    assert_one_line_error(r, "s.yaml", "population.files.0.mass_kg", "no body mass", "give mass_kg")


@pytest.mark.parametrize("kind", ["fifo", "dev_zero", "folder", "binary", "long_cell", "latin1"])
def test_gait_files_that_cannot_be_records_are_refused(tmp_path, kind):
    path = tmp_path / "me.csv"
    head = "time,hip_flexion_deg,knee_flexion_deg,ankle_dorsiflexion_deg\n"
    if _not_a_text_file(path, kind):
        pass
    elif kind == "binary":
        path.write_bytes(head.encode() + b"0,1,2\x00,3\n")
    elif kind == "long_cell":
        path.write_text(head + "0," + "9" * 200_000 + ",1,2\n")
    elif kind == "latin1":
        path.write_bytes(head.encode() + "0,1,2,3 \u00b0\n".encode("latin-1"))
    r = run_cli("evaluate", "--data", path, "--gait", "walking", "--height-m", "1.7", "--out", tmp_path / "o",
                timeout=60)
    assert_one_line_error(r, "me.csv")
    assert not (tmp_path / "o").exists()


def test_validate_checks_the_output_folder_and_the_storage(tmp_path):
    s = tmp_path / "s"
    s.mkdir()
    (s / "mine.txt").write_text("mine")
    d = yaml.safe_load((STUDIES / "walking_only.yaml").read_text())
    d["output"] = "."
    path = s / "s.yaml"
    path.write_text(yaml.safe_dump(d))
    assert_one_line_error(run_cli("validate", path), "output", "not an exodesign run")
    d["output"] = "runs/x"
    d["storage"] = "not a url at all"
    path.write_text(yaml.safe_dump(d))
    assert_one_line_error(run_cli("validate", path), "storage", "not a storage URL")
    # validate opens the storage as optimize does: a server that does not answer is refused, password masked
    d["storage"] = "postgresql://ana:hunter2@127.0.0.1:1/exo"
    path.write_text(yaml.safe_dump(d))
    r = run_cli("validate", path)
    assert_one_line_error(r, "s.yaml", "storage", "cannot open", "ana:***@127.0.0.1:1/exo")
    assert "hunter2" not in r.stdout + r.stderr, r.stderr


def test_deeply_nested_yaml_is_one_line(tmp_path):
    path = tmp_path / "s.yaml"
    path.write_text("name: x\nformat: exodesign-study/1\ndesign_space: " + "[" * 100_000 + "]" * 100_000 + "\n")
    assert_one_line_error(run_cli("validate", path, timeout=120), "s.yaml", "nested too deeply")


@pytest.mark.parametrize("command", ["optimize", "sweep"])
def test_an_output_folder_that_cannot_be_made_is_one_line(tmp_path, command):
    out = "/proc/exodesign-cannot-be-here"
    args = [command, STUDIES / "walking_only.yaml", "--trials", "10", "--out", out]
    r = run_cli(*(args + (["--heights", "170"] if command == "sweep" else [])))
    assert_one_line_error(r, out, "--out", "cannot create the folder")


@pytest.mark.parametrize("n_rows", [1, 2])
def test_a_record_of_one_or_two_samples_is_too_short_not_radians(tmp_path, n_rows):
    path = tmp_path / "me.csv"
    path.write_text("time,hip_flexion_deg,knee_flexion_deg,ankle_dorsiflexion_deg\n"
                    + "".join(f"{0.01 * k},10,5,2\n" for k in range(n_rows)))
    r = run_cli("evaluate", "--data", path, "--gait", "walking", "--height-m", "1.7", "--out", tmp_path / "o")
    assert_one_line_error(r, "me.csv", f"too few samples: {n_rows} < 20")
