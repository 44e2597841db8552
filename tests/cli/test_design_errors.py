"""Malformed design files: exit 2, one line on stderr naming the file and the field, no output."""
from __future__ import annotations

import math

import pytest
import yaml

from exodesign.presets import paper_design

from .helpers import assert_one_line_error, run_cli, snapshot

pytestmark = pytest.mark.fast


def _dump(edit):
    def make(path):
        d = paper_design().to_dict()
        edit(d)
        path.write_text(yaml.safe_dump(d, sort_keys=False))
    return make


def _text(text):
    def make(path):
        path.write_bytes(text) if isinstance(text, bytes) else path.write_text(text)
    return make


def _set(*keys, value):
    def edit(d):
        for k in keys[:-1]:
            d = d[k]
        d[keys[-1]] = value
    return edit


def _pop(*keys):
    def edit(d):
        for k in keys[:-1]:
            d = d[k]
        del d[keys[-1]]
    return edit


def _rename(*keys, new):
    def edit(d):
        for k in keys[:-1]:
            d = d[k]
        d[new] = d.pop(keys[-1])
    return edit


def _both(*edits):
    def edit(d):
        for e in edits:
            e(d)
    return edit


H = ("muscles", "hamstring")

# id → (make the file, tokens the one-line message must contain besides the file path)
CASES = {
    "not_yaml": (_text("name: paper\nmuscles: [unclosed\n  : : {\n"), ["not valid YAML", "line"]),
    "yaml_tab_indent": (_text("name: paper\nmuscles:\n\thamstring: 1\n"), ["not valid YAML"]),
    "top_level_list": (_text("- name: paper\n- muscles: {}\n"), ["mapping", "top level"]),
    "top_level_scalar": (_text("paper\n"), ["mapping"]),
    "empty_file": (_text(""), ["mapping"]),
    "not_utf8": (_text(b"\xff\xfe\x00\x81 binary"), ["UTF-8"]),
    "missing_muscle": (_dump(_pop(*H)), ["muscles", "missing hamstring"]),
    "unknown_muscle": (_dump(_rename(*H, new="semitendinosus")),
                       ["muscles", "unknown semitendinosus", "missing hamstring"]),
    "extra_muscle": (_dump(lambda d: d["muscles"].__setitem__("soleus", d["muscles"]["gastrocnemius"])),
                     ["muscles", "unknown soleus"]),
    "no_muscles_key": (_dump(_pop("muscles")), ["muscles", "required"]),
    "muscles_not_a_mapping": (_dump(_set("muscles", value=["hamstring"])), ["muscles", "dictionary"]),
    "negative_rest_length": (_dump(_set(*H, "rest_length_m", value=-0.44)),
                             ["muscles.hamstring.rest_length_m", "greater than 0"]),
    "zero_diameter": (_dump(_set("muscles", "quadriceps", "diameter_m", value=0.0)),
                      ["muscles.quadriceps.diameter_m"]),
    "negative_tendon": (_dump(_set(*H, "tendon_length_m", value=-0.1)), ["muscles.hamstring.tendon_length_m"]),
    "missing_rest_length": (_dump(_rename(*H, "rest_length_m", new="rest_lenght_m")),
                            ["muscles.hamstring.rest_length_m", "required"]),
    "origin_on_wrong_segment": (_dump(_set(*H, "origin", "segment", value="shank")),
                                ["muscles", "hamstring.origin", "thigh"]),
    "insertion_on_wrong_segment": (_dump(_set("muscles", "gastrocnemius", "insertion", "segment", value="shank")),
                                   ["muscles", "gastrocnemius.insertion", "foot"]),
    "via_on_wrong_segment": (_dump(lambda d: d["muscles"]["quadriceps"]["via"][0].__setitem__("segment", "foot")),
                             ["muscles", "quadriceps.via"]),
    "unknown_segment": (_dump(_set(*H, "origin", "segment", value="forearm")),
                        ["muscles.hamstring.origin.segment"]),
    "missing_coordinate": (_dump(_pop(*H, "insertion", "offset_m")), ["muscles.hamstring.insertion.offset_m"]),
    "string_for_number": (_dump(_set(*H, "rest_length_m", value="long")),
                          ["muscles.hamstring.rest_length_m", "number"]),
    "number_with_unit": (_dump(_set("muscles", "iliopsoas", "origin", "along_m", value="10 cm")),
                         ["muscles.iliopsoas.origin.along_m"]),
    "nan": (_dump(_set(*H, "rest_length_m", value=math.nan)), ["muscles.hamstring.rest_length_m", "finite"]),
    "infinite_coordinate": (_dump(_set("muscles", "tibialis_anterior", "origin", "along_m", value=math.inf)),
                            ["muscles.tibialis_anterior.origin.along_m", "finite"]),
    "unknown_top_level_key": (_dump(_set("colour", value="red")), ["colour", "not permitted"]),
    "unknown_muscle_key": (_dump(_set(*H, "stiffness", value=3.0)), ["muscles.hamstring.stiffness"]),
    "coordinate_in_cm": (_dump(_set("muscles", "gluteus_maximus", "origin", "along_m", value=20.0)),
                         ["muscles.gluteus_maximus.origin.along_m", "centimetres"]),
    "offset_in_mm": (_dump(_set("muscles", "quadriceps", "via", 0, "offset_m", value=-50.0)),
                     ["muscles.quadriceps.via.0.offset_m", "metres"]),
    "tilt_in_degrees_as_radians": (_dump(_set("pelvic_tilt_rad", value=12.0)), ["pelvic_tilt_rad", "pelvic_tilt_deg"]),
    "both_tilts": (_dump(_set("pelvic_tilt_deg", value=12.0)), ["pelvic_tilt_rad", "pelvic_tilt_deg"]),
    "neither_tilt": (_dump(_pop("pelvic_tilt_rad")), ["pelvic_tilt_rad", "pelvic_tilt_deg"]),
    "tilt_out_of_range": (_dump(_both(_pop("pelvic_tilt_rad"), _set("pelvic_tilt_deg", value=120.0))),
                          ["pelvic_tilt_deg"]),
    "bad_scaling": (_dump(_set(*H, "origin", "along_scaling", value="linear")),
                    ["muscles.hamstring.origin.along_scaling", "height", "fixed"]),
    "bad_tendon_mode": (_dump(_set("tendon", value="elastic")), ["tendon", "standing"]),
    "height_in_cm": (_dump(_set("reference_height_m", value=169.45)), ["reference_height_m"]),
    "wrong_format_version": (_dump(_set("format", value="exodesign-design/9")), ["format"]),
    "unknown_size": (_dump(_set(*H, "size", value="25mm")), ["muscles.hamstring.size", "25mm"]),
}


@pytest.mark.parametrize("case", list(CASES))
def test_malformed_design_file(tmp_path, case):
    make, tokens = CASES[case]
    design = tmp_path / f"{case}.yaml"
    make(design)
    out = tmp_path / "out"
    r = run_cli("evaluate", design, "--subjects", "wbds-walk-s01", "--no-figures", "--out", out, cwd=tmp_path)
    assert_one_line_error(r, design, *tokens)
    # nothing written: no --out folder, no temporary folder next to it
    assert sorted(p.name for p in tmp_path.iterdir()) == [design.name]


def test_missing_design_file(tmp_path):
    design = tmp_path / "nowhere" / "design.yaml"
    r = run_cli("evaluate", design, "--no-figures", "--out", tmp_path / "out", cwd=tmp_path)
    assert_one_line_error(r, design, "not found")
    assert list(tmp_path.iterdir()) == []


def test_folder_as_design_file(tmp_path):
    design = tmp_path / "design.yaml"
    design.mkdir()
    r = run_cli("evaluate", design, "--no-figures", "--out", tmp_path / "out", cwd=tmp_path)
    assert_one_line_error(r, design)
    assert [p.name for p in tmp_path.iterdir()] == [design.name]


def test_malformed_design_leaves_previous_results_untouched(tmp_path, default_run):
    import shutil

    out = tmp_path / "out"
    shutil.copytree(default_run.out, out)
    before = snapshot(out)
    design = tmp_path / "bad.yaml"
    _dump(_set(*H, "rest_length_m", value=-1.0))(design)
    r = run_cli("evaluate", design, "--no-figures", "--overwrite", "--out", out, cwd=tmp_path)
    assert_one_line_error(r, design, "muscles.hamstring.rest_length_m")
    assert snapshot(out) == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["bad.yaml", "out"]


def test_at_least_twelve_cases():
    assert len(CASES) >= 12
