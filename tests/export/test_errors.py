"""Bad input: one-line InputError naming the file and the field, nothing written."""
from __future__ import annotations


import pytest

from exodesign.errors import InputError
from exodesign.export import export

from .conftest import make_run_folder

pytestmark = pytest.mark.fast


def _listing(folder):
    return sorted(str(p.relative_to(folder)) for p in folder.rglob("*"))


def _fails(tmp_path, args, kwargs, field, *words):
    out_dir = tmp_path / "out"
    out_dir.mkdir(exist_ok=True)
    before = _listing(tmp_path)
    with pytest.raises(InputError) as e:
        export(*args, **kwargs)
    msg = str(e.value)
    assert "\n" not in msg, msg
    assert field in msg, msg
    for w in words:
        assert w in msg, msg
    assert _listing(tmp_path) == before, "something was written"
    return msg


@pytest.fixture
def out(tmp_path):
    return tmp_path / "out" / "x"


def test_missing_run_folder(tmp_path, out):
    msg = _fails(tmp_path, (tmp_path / "nope", "7", "yaml", out.with_suffix(".yaml")), {}, "RUN_DIR", "nope")
    assert "no such run folder" in msg


def test_folder_that_is_no_run(tmp_path, out):
    (tmp_path / "empty").mkdir()
    _fails(tmp_path, (tmp_path / "empty", "7", "yaml", out.with_suffix(".yaml")), {}, "RUN_DIR", "designs/")


@pytest.mark.parametrize("design_id, words", [
    ("999", ("trial 999", "7, 12")), ("nope", ("'nope'",)), ("../designs/both_7", ("unknown design",)),
    (None, ("required",)), ("", ("required",)),
])
def test_unknown_design_id(run_folder, tmp_path, out, design_id, words):
    _fails(tmp_path, (run_folder, design_id, "yaml", out.with_suffix(".yaml")), {}, "--design", str(run_folder), *words)


def test_design_id_with_a_design_file(design_file, tmp_path, out):
    _fails(tmp_path, (design_file, "7", "yaml", out.with_suffix(".yaml")), {}, "--design", str(design_file))


def test_recommended_without_a_feasible_design(tmp_path, out):
    run = make_run_folder(tmp_path / "run", knee=None, with_study=False)
    _fails(tmp_path, (run, "recommended", "yaml", out.with_suffix(".yaml")), {}, "recommended", "metadata.json",
           "no feasible design")


def test_recommended_without_metadata(tmp_path, out):
    run = make_run_folder(tmp_path / "run", with_study=False)
    (run / "metadata.json").unlink()
    _fails(tmp_path, (run, "recommended", "yaml", out.with_suffix(".yaml")), {}, "recommended", "metadata.json",
           "exodesign report")


def test_recommended_design_file_missing(tmp_path, out):
    run = make_run_folder(tmp_path / "run", with_study=False)
    (run / "designs" / "recommended.yaml").unlink()
    _fails(tmp_path, (run, "recommended", "yaml", out.with_suffix(".yaml")), {}, "--design", "recommended.yaml",
           "exodesign report")


def test_damaged_metadata(tmp_path, out):
    run = make_run_folder(tmp_path / "run", with_study=False)
    (run / "metadata.json").write_text('{"recommended": ')
    _fails(tmp_path, (run, "recommended", "yaml", out.with_suffix(".yaml")), {}, "metadata.json", "not valid JSON")


@pytest.mark.parametrize("height, words", [
    (175, ("between 0.5 and 2.5", "centimetres")), (-1.0, ("between",)), (0.3, ("between",)),
    (float("nan"), ("between",)), (float("inf"), ("between",)), ("tall", ("not a number",)),
])
@pytest.mark.parametrize("fmt", ["osim", "mjcf"])
def test_bad_height(design_file, tmp_path, out, height, words, fmt):
    _fails(tmp_path, (design_file, None, fmt, out.with_suffix("." + fmt), height), {}, "--height",
           str(design_file), *words)


def test_height_too_small_for_the_design(design_file, tmp_path, out):
    """Standing-set tendons of a 0.6 m wearer would be negative: the design does not fit."""
    _fails(tmp_path, (design_file, None, "mjcf", out.with_suffix(".mjcf"), 0.6), {}, "--height", "does not fit",
           "tendon")


@pytest.mark.parametrize("fmt", ["yaml", "mot"])
def test_height_does_not_apply(design_file, tmp_path, out, fmt):
    _fails(tmp_path, (design_file, None, fmt, out.with_suffix("." + fmt), 1.7), {}, "--height", "osim and mjcf only")


@pytest.mark.parametrize("fmt", ["stl", "urdf", "OSIMX"])
def test_unknown_format(design_file, tmp_path, out, fmt):
    _fails(tmp_path, (design_file, None, fmt, out.with_suffix(".osim")), {}, "--format", "unknown format",
           "yaml, osim, mjcf, mot")


def test_format_not_inferable(design_file, tmp_path, out):
    _fails(tmp_path, (design_file, None, None, out.with_suffix(".txt")), {}, "--format", "'.txt'")


def test_format_and_suffix_disagree(design_file, tmp_path, out):
    _fails(tmp_path, (design_file, None, "osim", out.with_suffix(".mot")), {}, "--format", "'.mot'")


def test_out_is_a_folder(design_file, tmp_path):
    (tmp_path / "out").mkdir()
    _fails(tmp_path, (design_file, None, "yaml", tmp_path / "out"), {}, "--out", "folder")


def test_out_below_a_file(design_file, tmp_path):
    (tmp_path / "plain").write_text("x")
    msg = _fails(tmp_path, (design_file, None, "yaml", tmp_path / "plain" / "d.yaml"), {}, "--out")
    assert "is a file" in msg


@pytest.mark.parametrize("fmt, kwargs, field", [
    ("osim", {"gait": "walking"}, "--gait"), ("mot", {"gait": "swimming"}, "--gait"),
    ("mjcf", {"knee": "gait2392"}, "--knee"), ("yaml", {"knee": "flexion"}, "--knee"),
    ("osim", {"knee": "hamner"}, "--knee"),
])
def test_options_that_do_not_apply(design_file, tmp_path, out, fmt, kwargs, field):
    _fails(tmp_path, (design_file, None, fmt, out.with_suffix("." + fmt)), kwargs, field)


def test_gait_missing_from_the_run_population(tmp_path, out):
    run = make_run_folder(tmp_path / "run", study_changes={"gaits": {"walking": {"duration_s": None}},
                                                           "objectives": ["walking_velocity", "volume"],
                                                           "requirements": []})
    _fails(tmp_path, (run, "7", "mot", out.with_suffix(".mot")), {"gait": "running"}, "--gait", "no running")


def test_mot_needs_the_run_study(tmp_path, out):
    run = make_run_folder(tmp_path / "run", with_study=False)
    _fails(tmp_path, (run, "7", "mot", out.with_suffix(".mot")), {}, "study.resolved.yaml", "file not found")


def test_invalid_design_file(tmp_path, out):
    bad = tmp_path / "bad.yaml"
    bad.write_text("format: exodesign-design/1\nmuscles: [1, 2\n")
    _fails(tmp_path, (bad, None, "yaml", out.with_suffix(".yaml")), {}, "line", str(bad))


def test_osim_without_opensim(design_file, tmp_path, out, monkeypatch):
    import exodesign.engines as engines

    monkeypatch.setattr(engines, "available", lambda module: module != "opensim")
    _fails(tmp_path, (design_file, None, "osim", out.with_suffix(".osim")), {}, "--format", "opensim",
           "pip install")


def test_mjcf_is_written_without_mujoco(design_file, tmp_path, monkeypatch):
    """build_mjcf is plain text: without mujoco the file is written (just not compiled first)."""
    import exodesign.engines as engines

    monkeypatch.setattr(engines, "available", lambda module: False)
    path = export(design_file, None, "mjcf", tmp_path / "m.mjcf")[0]
    assert path.read_text().startswith("<mujoco model=")
