"""A design file written by ``exodesign preset``, edited, and evaluated."""
from __future__ import annotations

import numpy as np
import pandas as pd
import pytest
import yaml

from exodesign.geometry import MUSCLE_NAMES, Design
from exodesign.presets import paper_design

from .helpers import SUBJECTS, assert_one_line_error, run_cli

pytestmark = pytest.mark.fast

KEY = ["subject_id", "gait", "sample", "muscle"]


@pytest.fixture(scope="module")
def preset_yaml(tmp_path_factory):
    root = tmp_path_factory.mktemp("preset")
    path = root / "d.yaml"
    r = run_cli("preset", "paper", "--out", path, cwd=root)
    assert r.returncode == 0, r.stderr
    assert r.stdout.strip() == f"wrote {path}"
    return path


def _edit(src, dst, edit):
    data = yaml.safe_load(src.read_text())
    edit(data)
    dst.write_text(yaml.safe_dump(data, sort_keys=False))
    return dst


def _evaluate(design_file, out, cwd):
    r = run_cli("evaluate", design_file, "--subjects", SUBJECTS, "--no-figures", "--format", "parquet",
                "--out", out, cwd=cwd)
    assert r.returncode == 0, r.stderr
    return (pd.read_parquet(out / "kinematics.parquet").sort_values(KEY).reset_index(drop=True),
            pd.read_parquet(out / "summary.parquet"))


def test_preset_file_is_the_paper_design(preset_yaml):
    assert Design.from_yaml(preset_yaml) == paper_design()
    assert preset_yaml.read_text().startswith("# exodesign design file")


def test_edited_rest_length_changes_the_results_as_predicted(tmp_path, preset_yaml, default_run):
    new_l0 = 0.40                                             # hamstring: 0.44 → 0.40 m
    design_file = _edit(preset_yaml, tmp_path / "short_hamstring.yaml",
                        lambda d: d["muscles"]["hamstring"].__setitem__("rest_length_m", new_l0))
    k_new, s_new = _evaluate(design_file, tmp_path / "out", tmp_path)
    k_old = default_run.table("kinematics").sort_values(KEY).reset_index(drop=True)
    s_old = default_run.table("summary")
    assert len(k_new) == len(k_old)
    assert (k_new[["subject_id", "gait", "sample"]].to_numpy() == k_old[["subject_id", "gait", "sample"]].to_numpy()).all()

    ham = (k_new.muscle == "hamstring").to_numpy()
    # the path (geometry) does not depend on the rest length
    np.testing.assert_array_equal(k_new.path_length_m, k_old.path_length_m)
    np.testing.assert_array_equal(k_new.velocity_mps, k_old.velocity_mps)
    # the other five muscles are unchanged
    for c in ("muscle_length_m", "length_change", "contraction"):
        np.testing.assert_array_equal(k_new.loc[~ham, c], k_old.loc[~ham, c])
    # standing-pose tendon: l* = L(0) − l0, so it is 4 cm longer, l = L − l* shifts by −4 cm …
    old_l0 = paper_design().muscle("hamstring").rest_length
    t_new = s_new.set_index(["subject_id", "gait", "muscle"]).tendon_length_m
    t_old = s_old.set_index(["subject_id", "gait", "muscle"]).tendon_length_m.loc[t_new.index]
    dt = (t_new - t_old).to_numpy().reshape(-1, 6)
    np.testing.assert_allclose(dt[:, MUSCLE_NAMES.index("hamstring")], old_l0 - new_l0, rtol=0, atol=1e-15)
    np.testing.assert_array_equal(np.delete(dt, MUSCLE_NAMES.index("hamstring"), axis=1), 0.0)
    np.testing.assert_allclose(k_new.loc[ham, "muscle_length_m"].to_numpy(),
                               k_old.loc[ham, "muscle_length_m"].to_numpy() - (old_l0 - new_l0), atol=1e-15)
    # … and ε = (l − l0)/l0 = (L − L(0))/l0 scales by l0_old/l0_new
    eps_old = k_old.loc[ham, "length_change"].to_numpy()
    eps_new = k_new.loc[ham, "length_change"].to_numpy()
    np.testing.assert_allclose(eps_new, eps_old * old_l0 / new_l0, rtol=1e-10, atol=1e-15)
    assert np.abs(eps_new).max() > np.abs(eps_old).max() * 1.09     # visibly different
    np.testing.assert_array_equal(k_new.loc[ham, "contraction"], -k_new.loc[ham, "length_change"])
    # the summary carries the new rest length and the peaks follow
    ham_s = s_new[s_new.muscle == "hamstring"]
    assert (ham_s.rest_length_m == new_l0).all()
    old_ham = s_old[s_old.muscle == "hamstring"].set_index(["subject_id", "gait"]).loc[
        ham_s.set_index(["subject_id", "gait"]).index]
    np.testing.assert_allclose(ham_s.max_stretch, old_ham.max_stretch * old_l0 / new_l0, rtol=1e-10, atol=1e-15)
    # the design written into the result folder is the edited one
    used = Design.from_yaml(tmp_path / "out" / "design.yaml")
    assert used == Design.from_yaml(design_file)
    assert used.muscle("hamstring").rest_length == new_l0
    assert used != paper_design()


def test_tilt_in_degrees_is_the_same_design(tmp_path, preset_yaml, default_run):
    def to_degrees(d):
        del d["pelvic_tilt_rad"]
        d["pelvic_tilt_deg"] = 12.0
    design_file = _edit(preset_yaml, tmp_path / "deg.yaml", to_degrees)
    k, _ = _evaluate(design_file, tmp_path / "out", tmp_path)
    k_old = default_run.table("kinematics").sort_values(KEY).reset_index(drop=True)
    for c in ("path_length_m", "muscle_length_m", "length_change", "velocity_mps", "moment_arm_m"):
        np.testing.assert_allclose(k[c], k_old[c], rtol=1e-14, atol=1e-16, err_msg=c)


def test_preset_command_errors_are_one_line(tmp_path):
    assert_one_line_error(run_cli("preset", "nope", "--out", tmp_path / "x.yaml", cwd=tmp_path),
                          "nope", "paper")
    missing_parent = tmp_path / "no" / "such" / "x.yaml"
    assert_one_line_error(run_cli("preset", "paper", "--out", missing_parent, cwd=tmp_path),
                          missing_parent, "--out")
    assert list(tmp_path.iterdir()) == []
