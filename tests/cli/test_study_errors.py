"""Malformed study files: one line naming the file and the field, exit 2, nothing written."""
from __future__ import annotations

import copy
from pathlib import Path

import pytest
import yaml
from click.testing import CliRunner

from exodesign.cli import cli

from .helpers import run_cli

pytestmark = pytest.mark.fast

BASE = yaml.safe_load((Path(__file__).parents[2] / "studies" / "default.yaml").read_text())


def _edit(fn):
    d = copy.deepcopy(BASE)
    fn(d)
    return yaml.safe_dump(d)


def _set(path, value):
    def fn(d):
        *head, last = path.split(".")
        node = d
        for k in head:
            node = node[int(k)] if isinstance(node, list) else node[k]
        if isinstance(node, list):
            node[int(last)] = value
        else:
            node[last] = value
    return fn


def _del(path):
    def fn(d):
        *head, last = path.split(".")
        node = d
        for k in head:
            node = node[int(k)] if isinstance(node, list) else node[k]
        del node[last]
    return fn


CASES = [
    # id, file text, text the one-line message must contain (besides the file name)
    ("not_yaml", "name: x\ndesign_space: [\n", "line"),
    ("top_level_list", "- 1\n- 2\n", "mapping"),
    ("empty_file", "", "mapping"),
    ("missing_name", _edit(_del("name")), "name"),
    ("bad_name", _edit(_set("name", "has spaces/slash")), "name"),
    ("unknown_key", _edit(_set("colour", "red")), "colour"),
    ("wrong_format", _edit(_set("format", "exodesign-study/9")), "format"),
    ("population_name", _edit(_set("population.name", "martians")), "population.name"),
    ("height_range_order", _edit(_set("population.height_range_m", [1.9, 1.5])), "population.height_range_m"),
    ("height_range_cm", _edit(_set("population.height_range_m", [150, 190])), "population.height_range_m"),
    ("resample_negative", _edit(_set("population.resample", {"n": -5, "height_mean_m": 1.7, "height_sd_m": 0.1})),
     "population.resample.n"),
    ("unknown_gait", _edit(_set("gaits", {"crawling": {}})), "gaits"),
    ("no_gait", _edit(_set("gaits", {})), "gaits"),
    ("duration_zero", _edit(_set("gaits.walking", {"duration_s": 0})), "gaits.walking.duration_s"),
    ("no_design_space", _edit(_del("design_space")), "design_space"),
    ("no_variables", _edit(_set("design_space.variables", [])), "design_space.variables"),
    ("unknown_muscle", _edit(_set("design_space.variables.0.muscles", ["biceps"])), "design_space.variables.0.muscles"),
    ("unknown_point", _edit(_set("design_space.variables.0.points", ["elbow"])), "design_space.variables.0.points"),
    ("unknown_coordinate", _edit(_set("design_space.variables.0.coordinates", ["depth"])),
     "design_space.variables.0.coordinates"),
    ("delta_reversed", _edit(_set("design_space.variables.0.delta_m", [0.04, -0.04])), "design_space.variables.0.delta_m"),
    ("delta_string", _edit(_set("design_space.variables.0.delta_m", "4 cm")), "design_space.variables.0.delta_m"),
    ("step_negative", _edit(_set("design_space.variables.0.step_m", -0.01)), "design_space.variables.0.step_m"),
    ("symmetry", _edit(_set("design_space.symmetry", "mirror")), "design_space.symmetry"),
    ("tendon_mode", _edit(_set("design_space.tendon", "elastic")), "design_space.tendon"),
    ("rest_bounds", _edit(_set("design_space.rest_length_m", [0.6, 0.05])), "design_space.rest_length_m"),
    ("unknown_size", _edit(_set("design_space.sizes", {"all": ["25mm"]})), "design_space.sizes"),
    ("size_for_unknown_muscle", _edit(_set("design_space.sizes", {"biceps": ["20mm"]})), "design_space.sizes"),
    ("base_missing", _edit(_set("design_space.base", "no_such_design.yaml")), "design_space.base"),
    ("contraction_percent", _edit(_set("limits", {"max_contraction": 25})), "limits.max_contraction"),
    ("pressure_bar", _edit(_set("limits", {"max_pressure_pa": 6e9})), "limits.max_pressure_pa"),
    ("requirement_action", _edit(_set("requirements.0.action", "jumping")), "requirements.0.action"),
    ("requirement_both_torques", _edit(_set("requirements.0.torque_nm", 5.0)), "requirements.0"),
    ("requirement_window", _edit(_set("requirements.0.phase_percent", [80, 20])), "requirements.0"),
    ("requirement_window_fraction", _edit(_set("requirements.0.phase_percent", [0.4, 0.6])),
     "requirements.0.phase_percent"),
    ("requirement_gait_absent", _edit(lambda d: (d["gaits"].pop("walking"), d.update(objectives=["running_velocity"]))),
     "requirements.0"),
    ("unknown_objective", _edit(_set("objectives", ["comfort"])), "objectives.0"),
    ("no_objective", _edit(_set("objectives", [])), "objectives"),
    ("repeated_objective", _edit(_set("objectives", ["volume", "volume"])), "objectives"),
    ("velocity_without_gait", _edit(lambda d: d["gaits"].pop("running")), "running_velocity"),
    ("margin_without_requirement", _edit(lambda d: (d.update(requirements=[], objectives=["torque_margin"]))),
     "torque_margin"),
    ("algorithm", _edit(_set("optimizer.algorithm", "cmaes")), "optimizer.algorithm"),
    ("population_tiny", _edit(_set("optimizer.population_size", 1)), "optimizer.population_size"),
    ("trials_zero", _edit(_set("optimizer.trials", 0)), "optimizer.trials"),
    ("no_budget", _edit(lambda d: d["optimizer"].update(trials=None)), "optimizer"),
    ("seed_text", _edit(_set("optimizer.seed", "lucky")), "optimizer.seed"),
]


def test_at_least_thirty_cases():
    assert len(CASES) >= 30 and len({c[0] for c in CASES}) == len(CASES)


@pytest.mark.parametrize("case, text, field", CASES, ids=[c[0] for c in CASES])
def test_malformed_study(tmp_path, case, text, field):
    path = tmp_path / f"{case}.yaml"
    path.write_text(text)
    out = tmp_path / "run"
    r = CliRunner().invoke(cli, ["optimize", str(path), "--out", str(out), "--quiet"])
    assert r.exit_code == 2, r.output
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1, lines
    assert str(path) in lines[0] and field in lines[0], lines[0]
    assert not out.exists()
    assert sorted(p.name for p in tmp_path.iterdir()) == [path.name]
    # validate says the same
    v = CliRunner().invoke(cli, ["validate", str(path)])
    assert v.exit_code == 2 and field in v.stderr


@pytest.mark.slow
def test_malformed_study_in_a_real_process(tmp_path):
    path = tmp_path / "bad.yaml"
    path.write_text(_edit(_set("optimizer.population_size", 1)))
    r = run_cli("optimize", path, "--out", tmp_path / "run")
    assert r.returncode == 2 and len(r.stderr.strip().splitlines()) == 1
    assert "optimizer.population_size" in r.stderr and not (tmp_path / "run").exists()


def test_missing_study_file(tmp_path):
    r = CliRunner().invoke(cli, ["optimize", str(tmp_path / "nope.yaml"), "--out", str(tmp_path / "run")])
    assert r.exit_code == 2 and "nope.yaml" in r.stderr and "not found" in r.stderr
    assert not (tmp_path / "run").exists()


@pytest.mark.parametrize("workers", [[], ["--workers", "2"]])
def test_a_storage_that_cannot_be_opened_leaves_no_run_folder(tmp_path, workers):
    """One line naming the storage, exit 2, and the run folder this command created is gone."""
    path = tmp_path / "ok.yaml"
    path.write_text(yaml.safe_dump(BASE))
    url = f"sqlite:///{tmp_path / 'no' / 'such' / 'dir' / 'x.db'}"
    r = CliRunner().invoke(cli, ["optimize", str(path), "--out", str(tmp_path / "run"), "--storage", url,
                                 "--quiet", *workers])
    assert r.exit_code == 2, r.output
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and "storage sqlite:///" in lines[0] and "cannot open" in lines[0], lines
    assert not (tmp_path / "run").exists()
    # a folder that existed before is left as it was
    (tmp_path / "mine").mkdir()
    (tmp_path / "mine" / "notes.txt").write_text("keep")
    r = CliRunner().invoke(cli, ["optimize", str(path), "--out", str(tmp_path / "mine"), "--storage", url,
                                 "--quiet", *workers])
    assert r.exit_code == 2 and (tmp_path / "mine" / "notes.txt").read_text() == "keep"
