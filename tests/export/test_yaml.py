"""--format yaml: the design file ``exodesign evaluate`` loads, round trip exact; design ids."""
from __future__ import annotations

import dataclasses
import math

import pytest

from exodesign.export import export, resolve_design
from exodesign.geometry import Design
from exodesign.presets import paper_design

from .conftest import make_run_folder, variant_design

pytestmark = pytest.mark.fast


def _round_trip(out, design):
    loaded = Design.from_yaml(out)
    assert loaded == design
    text = out.read_text()
    assert text == design.to_yaml()
    assert loaded.to_yaml() == text
    assert Design.from_yaml(out) == Design.from_yaml(out)   # stable


def test_yaml_from_design_file(design_file, tmp_path):
    out, = export(design_file, None, "yaml", tmp_path / "exported.yaml")
    assert out == tmp_path / "exported.yaml"
    _round_trip(out, Design.from_yaml(design_file))
    assert Design.from_yaml(out) == variant_design()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["exported.yaml"]       # no temp files left


def test_yaml_round_trip_of_each_design(design, tmp_path):
    src = tmp_path / "src.yaml"
    design.to_yaml(src)
    out, = export(src, None, None, tmp_path / "out.yml")        # format from the suffix
    _round_trip(out, design)


def test_yaml_hand_written_file_is_canonicalised(tmp_path):
    """A file with pelvic_tilt_deg (and comments) exports as the canonical design file of the
    same design."""
    d = paper_design()
    data = d.to_dict()
    del data["pelvic_tilt_rad"]
    data["pelvic_tilt_deg"] = 12.0
    import yaml

    src = tmp_path / "hand.yaml"
    src.write_text("# my design\n" + yaml.safe_dump(data))
    out, = export(src, None, "yaml", tmp_path / "canonical.yaml")
    loaded = Design.from_yaml(out)
    assert loaded == Design.from_yaml(src)
    assert loaded.pelvic_tilt == math.radians(12.0)
    assert out.read_text() == loaded.to_yaml()


@pytest.mark.parametrize("design_id, stem", [
    ("7", "both_7"), (7, "both_7"), ("12", "both_12"), ("21", "walking_21"), ("3", "least_infeasible_3"),
    ("walking_7", "walking_7"), ("running_7.yaml", "running_7"), ("recommended", "recommended"),
    ("RECOMMENDED", "recommended"),
])
def test_design_ids(run_folder, design_id, stem, tmp_path):
    src = resolve_design(run_folder, design_id)
    assert src.path == run_folder / "designs" / f"{stem}.yaml"
    assert src.run_dir == run_folder
    out = export(run_folder, design_id, "yaml", tmp_path / "d.yaml")
    assert out == [tmp_path / "d.yaml"]
    _round_trip(out[0], Design.from_yaml(src.path))
    assert out[0].read_bytes() == src.path.read_bytes()       # a run's design file is already canonical


def test_recommended_is_the_design_metadata_names(tmp_path):
    """One source of truth: ``metadata.json``'s ``recommended`` record, not the knee column."""
    import json

    run = make_run_folder(tmp_path / "run", knee=12, with_study=False)
    src = resolve_design(run, "recommended")
    assert src.path.name == "recommended.yaml"
    assert Design.from_yaml(src.path) == dataclasses.replace(variant_design(), name="default-recommended")
    meta = json.loads((run / "metadata.json").read_text())
    meta["recommended"]["design_file"] = "designs/walking_21.yaml"      # e.g. the size chart chose another
    (run / "metadata.json").write_text(json.dumps(meta))
    assert resolve_design(run, "recommended").path.name == "walking_21.yaml"
    assert "recommended design" in src.label


def test_yaml_from_a_real_optimize_run_folder_layout(tmp_path):
    """Trial number and stem give the same design (copies of a trial differ in name only)."""
    run = make_run_folder(tmp_path / "run", with_study=False)
    a = Design.from_yaml(export(run, "7", "yaml", tmp_path / "a.yaml")[0])
    b = Design.from_yaml(export(run, "walking_7", "yaml", tmp_path / "b.yaml")[0])
    assert dataclasses.replace(a, name="x", description="") == dataclasses.replace(b, name="x", description="")
