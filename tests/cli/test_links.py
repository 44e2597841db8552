"""Symbolic links in a run or sweep folder: never followed to write or remove (issue "One study,
one problem", item 2).

A link where a run (or sweep) keeps its own file or folder is refused in one line naming it, and
the folder it points to is left byte for byte as it was; the atomic writers refuse to write to a
link. One fast run (a tiny budget, no figures) is shared by the module and copied per test.
"""
from __future__ import annotations

import json
import os
import shutil
from pathlib import Path

import pytest

from exodesign.errors import InputError
from exodesign.files import StagedFiles, write_json, write_text
from exodesign.optimize.run_folder import check_sweep_folder, clear_run_folder

from .helpers import assert_one_line_error, run_cli, snapshot

pytestmark = pytest.mark.fast

STUDY = Path(__file__).resolve().parents[2] / "studies" / "default.yaml"


@pytest.fixture(scope="module")
def run(ten_trial_run):
    return ten_trial_run


def _copy(run: Path, tmp_path: Path) -> Path:
    dst = tmp_path / "run"
    shutil.copytree(run, dst, symlinks=True)
    return dst


def _target(tmp_path: Path) -> Path:
    """A folder outside the run holding files named like a run's designs and a file of the user's."""
    t = tmp_path / "elsewhere"
    t.mkdir()
    (t / "both_0.yaml").write_text("# the user's own design, not a run's\nname: mine\n")
    (t / "recommended.yaml").write_text("# the design I built\nname: built\n")
    (t / "notes.txt").write_text("measurements of the prototype\n")
    return t


def _optimize_overwrite(run_dir: Path, *extra):
    return run_cli("optimize", STUDY, "--trials", "10", "--no-figures", "--quiet", "--out", run_dir, *extra)


def test_designs_link_is_refused_and_its_target_untouched(run, tmp_path):
    """The reported case: ``designs/`` a link; ``--overwrite`` used to unlink both_0.yaml and
    recommended.yaml in the folder it pointed to."""
    run_dir = _copy(run, tmp_path)
    target = _target(tmp_path)
    shutil.rmtree(run_dir / "designs")
    (run_dir / "designs").symlink_to(target, target_is_directory=True)
    before, before_run = snapshot(target), snapshot(run_dir)
    r = _optimize_overwrite(run_dir, "--overwrite")
    assert_one_line_error(r, f"{run_dir / 'designs'}: is a symbolic link", str(target), "--out")
    assert snapshot(target) == before                  # both_0.yaml, recommended.yaml, notes.txt: byte-identical
    assert (run_dir / "designs").is_symlink() and snapshot(run_dir) == before_run


@pytest.mark.parametrize("name", ["figures", "study.journal", "metadata.json"])
def test_link_at_a_run_file_is_refused(run, tmp_path, name):
    run_dir = _copy(run, tmp_path)
    target = _target(tmp_path)
    link = run_dir / name
    if name == "figures":
        (target / "pareto_both_x.png").write_bytes(b"\x89PNG not a run's figure")
        link.symlink_to(target, target_is_directory=True)
        watched = target
    else:
        outside = target / name
        shutil.move(str(link), outside)             # the real file now lives outside; the run folder links to it
        link.symlink_to(outside)
        watched = target
    before = snapshot(watched)
    r = _optimize_overwrite(run_dir, "--overwrite")
    assert_one_line_error(r, f"{link}: is a symbolic link", "never writes or removes through a link")
    assert snapshot(watched) == before
    assert link.is_symlink()


def test_link_is_refused_on_resume_too(run, tmp_path):
    run_dir = _copy(run, tmp_path)
    outside = tmp_path / "report.md"
    shutil.move(str(run_dir / "report.md"), outside)
    (run_dir / "report.md").symlink_to(outside)
    text = outside.read_bytes()
    r = _optimize_overwrite(run_dir, "--resume", "--trials", "20")
    assert_one_line_error(r, f"{run_dir / 'report.md'}: is a symbolic link")
    assert outside.read_bytes() == text


def test_report_refuses_a_designs_link(run, tmp_path):
    run_dir = _copy(run, tmp_path)
    target = _target(tmp_path)
    shutil.rmtree(run_dir / "designs")
    (run_dir / "designs").symlink_to(target, target_is_directory=True)
    before = snapshot(target)
    r = run_cli("report", run_dir)
    assert_one_line_error(r, f"{run_dir / 'designs'}: is a symbolic link", "remove the link")
    assert snapshot(target) == before


def test_sweep_height_folder_link_is_refused(run, tmp_path):
    """A sweep's height run folder ``h170`` that is a link to a run elsewhere."""
    sweep = tmp_path / "sweep"
    sweep.mkdir()
    (sweep / "sweep.json").write_text(json.dumps({"study": "default"}))
    elsewhere = tmp_path / "elsewhere_run"
    shutil.copytree(run, elsewhere, symlinks=True)
    (sweep / "h170").symlink_to(elsewhere, target_is_directory=True)
    before = snapshot(elsewhere)
    r = run_cli("sweep", STUDY, "--heights", "170", "--trials", "10", "--no-figures", "--quiet", "--out", sweep)
    assert_one_line_error(r, f"{sweep / 'h170'}: is a symbolic link", "a sweep keeps its own folder")
    assert snapshot(elsewhere) == before


def test_link_inside_a_sweep_height_folder_is_refused(run, tmp_path):
    sweep = tmp_path / "sweep"
    sweep.mkdir()
    (sweep / "sweep.json").write_text(json.dumps({"study": "default"}))
    height = sweep / "h170"
    shutil.copytree(run, height, symlinks=True)
    target = _target(tmp_path)
    shutil.rmtree(height / "designs")
    (height / "designs").symlink_to(target, target_is_directory=True)
    with pytest.raises(InputError, match="h170/designs: is a symbolic link"):
        check_sweep_folder(sweep, "default")


def test_clear_run_folder_removes_entries_never_through_links(run, tmp_path):
    """Directly: a link refuses before anything goes; optuna's lock link goes as a link."""
    run_dir = _copy(run, tmp_path)
    target = _target(tmp_path)
    (run_dir / "figures").symlink_to(target, target_is_directory=True)
    before_run, before = snapshot(run_dir), snapshot(target)
    with pytest.raises(InputError, match="figures: is a symbolic link"):
        clear_run_folder(run_dir)
    assert snapshot(run_dir) == before_run and snapshot(target) == before
    (run_dir / "figures").unlink()
    lock_target = tmp_path / "lock_target"
    lock_target.write_text("not a journal\n")
    os.symlink(lock_target, run_dir / "study.journal.lock")   # what a killed optuna writer leaves
    (run_dir / "mine.txt").write_text("keep\n")
    gone = clear_run_folder(run_dir)
    assert "study.journal.lock" in gone and not os.path.lexists(run_dir / "study.journal.lock")
    assert lock_target.read_text() == "not a journal\n"
    assert sorted(p.name for p in run_dir.iterdir()) == ["mine.txt"]


def test_atomic_writers_refuse_a_link(tmp_path):
    """``write_text``/``write_json`` (``atomic_write``) and ``StagedFiles`` neither write into a
    link's target nor replace the link."""
    target = tmp_path / "target.json"
    target.write_text('{"mine": 1}\n')
    link = tmp_path / "metadata.json"
    link.symlink_to(target)
    for write in (lambda: write_text(link, "x"), lambda: write_json(link, {"a": 1})):
        with pytest.raises(InputError, match="metadata.json: is a symbolic link"):
            write()
    with StagedFiles() as staged, pytest.raises(InputError, match="is a symbolic link"):
        staged.add(link, lambda p: Path(p).write_text("x"))
    dangling = tmp_path / "report.md"
    dangling.symlink_to(tmp_path / "nowhere.md")
    with pytest.raises(InputError, match="report.md: is a symbolic link"):
        write_text(dangling, "x")
    assert not (tmp_path / "nowhere.md").exists()
    assert link.is_symlink() and target.read_text() == '{"mine": 1}\n'
    assert sorted(p.name for p in tmp_path.iterdir()) == ["metadata.json", "report.md", "target.json"]
