"""Design objects: YAML round trips, validation, the paper preset, height scaling."""
from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest
import yaml

from exodesign.anthropometry import PAPER_MEAN_HEIGHT_M, segment_lengths
from exodesign.errors import DesignError
from exodesign.geometry import Attachment, Design
from exodesign.kinematics import design_tendon_lengths, standing_path_lengths, with_tendons_from_standing
from exodesign.presets import PAPER_REST_LENGTHS

from ..conftest import random_design

pytestmark = pytest.mark.fast


def test_paper_preset_matches_the_paper(paper):
    assert paper.reference_height == PAPER_MEAN_HEIGHT_M
    assert np.array_equal(paper.rest_lengths, PAPER_REST_LENGTHS)
    assert math.isclose(math.degrees(paper.pelvic_tilt), 12.0, rel_tol=0, abs_tol=1e-12)
    # every tendon non-negative in the standing pose, at the reference height and across the
    # heights of the shipped adults
    for h in (1.50, PAPER_MEAN_HEIGHT_M, 1.90):
        assert np.all(design_tendon_lengths(paper, h) >= 0), h


@pytest.mark.parametrize("seed", range(5))
def test_yaml_round_trip_is_exact(tmp_path, seed):
    d = with_tendons_from_standing(random_design(np.random.default_rng(seed), tendon="fixed"))
    path = tmp_path / "d.yaml"
    text = d.to_yaml(path)
    back = Design.from_yaml(path)
    assert back == d
    assert back.to_yaml() == text


def test_tilt_in_degrees_is_accepted(paper):
    data = paper.to_dict()
    data.pop("pelvic_tilt_rad")
    data["pelvic_tilt_deg"] = 12.0
    d = Design.from_dict(data)
    assert math.isclose(d.pelvic_tilt, math.radians(12.0), rel_tol=1e-15)


@pytest.mark.parametrize("edit, field", [
    (lambda d: d["muscles"].pop("hamstring"), "muscles"),
    (lambda d: d["muscles"]["quadriceps"].update(rest_length_m=-0.1), "muscles.quadriceps.rest_length_m"),
    (lambda d: d["muscles"]["iliopsoas"]["origin"].update(segment="shank"), "muscles"),
    (lambda d: d["muscles"]["iliopsoas"]["origin"].update(along_m="far"), "muscles.iliopsoas.origin.along_m"),
    (lambda d: d["muscles"]["gastrocnemius"]["insertion"].update(offset_scaling="weight"),
     "muscles.gastrocnemius.insertion.offset_scaling"),
    (lambda d: d.update(pelvic_tilt_deg=12.0), "pelvic_tilt_rad"),
    (lambda d: d.update(tendon="elastic"), "tendon"),
    (lambda d: d.update(colour="red"), "colour"),
    (lambda d: d["muscles"]["hamstring"].update(diameter_m=float("nan")), "muscles.hamstring.diameter_m"),
])
def test_malformed_design_names_the_field(tmp_path, paper, edit, field):
    data = paper.to_dict()
    edit(data)
    path = tmp_path / "bad.yaml"
    path.write_text(yaml.safe_dump(data))
    with pytest.raises(DesignError) as e:
        Design.from_yaml(path)
    msg = str(e.value)
    assert "\n" not in msg and str(path) in msg and field in msg


def test_broken_yaml_names_the_line(tmp_path):
    path = tmp_path / "broken.yaml"
    path.write_text("name: x\nmuscles: [\n")
    with pytest.raises(DesignError, match="line"):
        Design.from_yaml(path)


def test_lengths_scale_with_height_when_every_coordinate_does(rng):
    d = random_design(rng)
    d = replace(d, muscles=tuple(
        replace(m, origin=replace(m.origin, along_scaling="height", offset_scaling="height"),
                insertion=replace(m.insertion, along_scaling="height", offset_scaling="height"),
                via=tuple(replace(v, along_scaling="height", offset_scaling="height") for v in m.via))
        for m in d.muscles))
    ref = standing_path_lengths(d, d.reference_height)
    for h in (1.2, 1.5, 2.0):
        np.testing.assert_allclose(standing_path_lengths(d, h), ref * h / d.reference_height, rtol=1e-14)


def test_fixed_offsets_do_not_scale():
    a = Attachment("thigh", 0.2, 0.07, along_scaling="height", offset_scaling="fixed")
    assert a.local(2.0)[0] == 0.07 and a.local(2.0)[1] == -0.4


def test_segments_follow_winter():
    s = segment_lengths(1.80)
    assert math.isclose(float(s.thigh), 0.245 * 1.80) and math.isclose(float(s.shank), 0.246 * 1.80)
    with pytest.raises(ValueError):
        segment_lengths(-1.0)


@pytest.mark.parametrize("seed", range(3))
def test_fixed_tendons_from_standing_match_the_standing_rule_at_the_reference_height(seed):
    """With standing length changes ε0 ≠ 0: a fixed design whose tendons come from the standing
    pose (given explicitly or left None) gives a wearer of the reference height the same tendons,
    path lengths and muscle lengths as the standing design."""
    from exodesign.kinematics import DesignBatch, path_coefficients, tendon_lengths

    rng = np.random.default_rng(seed)
    d = random_design(rng, tendon="standing")
    d = replace(d, muscles=tuple(replace(m, standing_length_change=float(rng.uniform(-0.1, 0.03)))
                                 for m in d.muscles))
    assert np.all(d.standing_length_changes != 0)
    want = design_tendon_lengths(d)
    np.testing.assert_allclose(want, standing_path_lengths(d) - d.rest_lengths * (1 + d.standing_length_changes),
                               rtol=0, atol=1e-15)
    given = replace(with_tendons_from_standing(d), tendon="fixed")
    implicit = replace(d, tendon="fixed")
    for fixed in (given, implicit):
        np.testing.assert_allclose(design_tendon_lengths(fixed), want, rtol=0, atol=1e-15)
        np.testing.assert_allclose(design_tendon_lengths(fixed, 1.9), want, rtol=0, atol=1e-15)   # fixed: any height
        batch = DesignBatch.from_designs([fixed])
        for h in (d.reference_height, 1.55):                                       # the batch path too
            got = tendon_lengths(batch, path_coefficients(batch, np.array([h])))[0, 0]
            np.testing.assert_allclose(got, want, rtol=0, atol=1e-15)


def _with_muscle(d, i, **kw):
    m = list(d.muscles)
    m[i] = replace(m[i], **kw)
    return tuple(m)


@pytest.mark.parametrize("make, field", [
    (lambda d: Design(_with_muscle(d, 0, insertion=Attachment("shank", 0.05, -0.05)), d.pelvic_tilt),
     "muscles.gluteus_maximus.insertion"),
    (lambda d: Design(_with_muscle(d, 2, origin=Attachment("pelvis", 0.02, -0.04)), d.pelvic_tilt),
     "muscles.hamstring.origin"),
    (lambda d: Design(_with_muscle(d, 3, via=(Attachment("shank", 0.07, 0.05), Attachment("thigh", 0.4, 0.05))),
                      d.pelvic_tilt), "muscles.quadriceps.via"),
    (lambda d: Attachment("pelvis", 0.02, -0.08, along_scaling="Height"), "along_scaling"),
    (lambda d: Attachment("pelvis", 2.0, -8.0), "along"),
    (lambda d: Attachment("pelvis", float("nan"), -0.08), "along"),
    (lambda d: replace(d, tendon="Fixed"), "tendon"),
    (lambda d: replace(d, pelvic_tilt=12.0), "pelvic_tilt"),
    (lambda d: replace(d, reference_height=169.45), "reference_height"),
    (lambda d: Design(_with_muscle(d, 1, rest_length=0.0), d.pelvic_tilt), "muscles.iliopsoas.rest_length"),
    (lambda d: Design(_with_muscle(d, 1, rest_length=-0.3), d.pelvic_tilt), "muscles.iliopsoas.rest_length"),
])
def test_a_design_built_in_python_gets_the_checks_of_a_design_file(paper, make, field):
    """Mistakes that would give wrong lengths silently are refused on construction, naming the field."""
    with pytest.raises(DesignError) as e:
        make(paper)
    assert f": {field}:" in str(e.value), str(e.value)


@pytest.mark.parametrize("tendon", ["standing", "fixed"])
def test_tendon_and_standing_lengths_keep_the_shape_of_the_heights(paper, tendon):
    d = replace(paper, tendon=tendon)
    for h, shape in ((None, (6,)), (1.7, (6,)), ([1.6, 1.8], (2, 6)), (np.array([[1.6, 1.7, 1.8]]), (1, 3, 6))):
        assert design_tendon_lengths(d, h).shape == shape and standing_path_lengths(d, h).shape == shape
    np.testing.assert_array_equal(design_tendon_lengths(d, [1.6, 1.8])[1], design_tendon_lengths(d, 1.8))
