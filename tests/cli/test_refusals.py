"""Files the CLI replaced without asking (issue "One study, one problem", item 6).

``exodesign export --out FILE`` refuses an existing FILE unless ``--overwrite`` (and a symbolic
link always); ``exodesign report RUN_DIR`` (and ``optimize --overwrite``) refuses a run folder
whose lock another process holds — a run still searching — naming the process. One fast run (a
tiny budget, no figures) is shared by the module.
"""
from __future__ import annotations

import os
import shutil
import socket
from pathlib import Path

import pytest

from exodesign.optimize.storage import RunFolderLock

from .helpers import assert_one_line_error, run_cli, snapshot

pytestmark = pytest.mark.fast

STUDY = Path(__file__).resolve().parents[2] / "studies" / "default.yaml"


@pytest.fixture(scope="module")
def run(ten_trial_run):
    return ten_trial_run


@pytest.fixture(scope="module")
def design_id(run):
    """The stem of one design file the run wrote (least_infeasible_N when nothing was feasible)."""
    return sorted(p.stem for p in (run / "designs").glob("*.yaml"))[0]


def test_export_to_an_existing_file_is_refused(run, design_id, tmp_path):
    out = tmp_path / "thesis.xml"
    out.write_text("<my thesis model/>\n")
    r = run_cli("export", run, "--design", design_id, "--out", out)
    assert_one_line_error(r, str(out), "--out", "exists", "--overwrite")
    assert out.read_text() == "<my thesis model/>\n"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["thesis.xml"]     # no temporary file left


def test_export_with_overwrite_replaces_the_file(run, design_id, tmp_path):
    out, fresh = tmp_path / "thesis.xml", tmp_path / "fresh.xml"
    out.write_text("<my thesis model/>\n")
    r = run_cli("export", run, "--design", design_id, "--out", out, "--overwrite")
    assert r.returncode == 0, r.stderr
    assert r.stdout.strip() == f"wrote {out}"
    assert run_cli("export", run, "--design", design_id, "--out", fresh).returncode == 0
    assert out.read_bytes() == fresh.read_bytes()              # the file is the new export
    assert "<mujoco" in out.read_text()


@pytest.mark.parametrize("overwrite", [False, True])
def test_export_to_a_symlink_is_refused(run, design_id, tmp_path, overwrite):
    """--out a link to a file elsewhere: refused with or without --overwrite; the link and its
    target stay as they were."""
    outside = tmp_path / "elsewhere" / "model.yaml"
    outside.parent.mkdir()
    outside.write_text("name: the model I keep\n")
    link = tmp_path / "d.yaml"
    link.symlink_to(outside)
    r = run_cli("export", run, "--design", design_id, "--out", link, *(["--overwrite"] if overwrite else []))
    assert_one_line_error(r, str(link), "--out", "is a symbolic link", str(outside))
    assert link.is_symlink() and outside.read_text() == "name: the model I keep\n"


def test_export_mot_refuses_an_existing_gait_file(tmp_path):
    """mot for every gait writes <stem>_<gait>.mot: those are the files checked (not <stem>.mot)."""
    design = tmp_path / "paper.yaml"
    assert run_cli("preset", "paper", "--out", design).returncode == 0
    (tmp_path / "walk.mot").write_text("not written by the export\n")
    existing = tmp_path / "walk_running.mot"
    existing.write_text("my running cycle\n")
    r = run_cli("export", design, "--out", tmp_path / "walk.mot")
    assert_one_line_error(r, str(existing), "--overwrite")
    assert existing.read_text() == "my running cycle\n" and not (tmp_path / "walk_walking.mot").exists()


@pytest.mark.slow
def test_report_while_the_run_folder_is_locked_is_refused_then_works(run, tmp_path):
    """Another process holds the run folder's lock (a run still searching): refused in one line
    naming that process; once it is released, the report is written."""
    run_dir = tmp_path / "run"
    shutil.copytree(run, run_dir, symlinks=True)
    before = snapshot(run_dir)
    with RunFolderLock(run_dir):
        r = run_cli("report", run_dir)
        assert_one_line_error(r, str(run_dir), "still searching", f"process {os.getpid()}",
                              f"on host {socket.gethostname()}", f"exodesign report {run_dir}", "when the run ends")
        assert snapshot(run_dir) == before                  # report.md and everything else untouched
    r = run_cli("report", run_dir, "--no-figures")
    assert r.returncode in (0, 3), r.stderr
    assert f"wrote the report of {run_dir}" in r.stdout


def test_report_refuses_while_workers_hold_the_lock(run, tmp_path):
    """The workers of a multi-worker run hold the lock shared: refused the same way."""
    run_dir = tmp_path / "run"
    shutil.copytree(run, run_dir, symlinks=True)
    before = (run_dir / "report.md").read_bytes()
    with RunFolderLock(run_dir, shared=True):
        r = run_cli("report", run_dir)
    assert_one_line_error(r, "still searching", f"process {os.getpid()}")
    assert (run_dir / "report.md").read_bytes() == before


def test_optimize_overwrite_while_the_run_folder_is_locked_removes_nothing(run, tmp_path):
    run_dir = tmp_path / "run"
    shutil.copytree(run, run_dir, symlinks=True)
    before = snapshot(run_dir)
    with RunFolderLock(run_dir):
        r = run_cli("optimize", STUDY, "--trials", "10", "--no-figures", "--quiet", "--out", run_dir, "--overwrite")
    assert_one_line_error(r, str(run_dir), "still searching", f"process {os.getpid()}", "--overwrite")
    assert snapshot(run_dir) == before                      # the live run's journal is not removed under it
