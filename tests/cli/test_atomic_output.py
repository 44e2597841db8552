"""The result folder is written whole or not at all; existing results are never lost."""
from __future__ import annotations

import errno
import shutil
from pathlib import Path

import pandas as pd
import pytest
from click.testing import CliRunner

import exodesign.report.evaluation_report as er
from exodesign.cli import cli

from .helpers import TABLE_FILES, assert_one_line_error, leftovers, run_cli, snapshot

pytestmark = pytest.mark.fast

ARGS = ["evaluate", "--subjects", "wbds-walk-s01,fukuchi-run-g01s01", "--no-figures"]


def _previous_results(folder: Path) -> dict:
    """A folder with someone's earlier results (files and a subfolder); its snapshot."""
    (folder / "notes").mkdir(parents=True)
    (folder / "kinematics.csv").write_text("old,results\n1,2\n")
    (folder / "notes" / "keep.txt").write_text("do not lose me\n")
    return snapshot(folder)


def test_existing_non_empty_out_is_refused(tmp_path):
    out = tmp_path / "out"
    before = _previous_results(out)
    r = run_cli(*ARGS, "--out", out, cwd=tmp_path)
    assert_one_line_error(r, out, "--out", "--overwrite")
    assert snapshot(out) == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out"]


def test_existing_empty_out_is_used(tmp_path):
    out = tmp_path / "out"
    out.mkdir()
    r = run_cli(*ARGS, "--out", out, cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    assert {p.name for p in out.iterdir()} == TABLE_FILES
    assert leftovers(tmp_path) == []


def test_overwrite_replaces_the_folder_fully(tmp_path):
    out = tmp_path / "out"
    _previous_results(out)
    r = run_cli(*ARGS, "--overwrite", "--out", out, cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    assert {p.name for p in out.iterdir()} == TABLE_FILES          # old files and subfolder gone
    assert len(pd.read_csv(out / "kinematics.csv")) == 2 * 101 * 6  # the new table
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out"]    # no .partial-/.old- folders



def test_overwrite_through_a_symlink_keeps_the_target(tmp_path):
    """--out a symlink to earlier results: the link is replaced, what it pointed to is kept."""
    target = tmp_path / "elsewhere"
    before = _previous_results(target)
    out = tmp_path / "out"
    out.symlink_to(target, target_is_directory=True)
    r = run_cli(*ARGS, "--overwrite", "--out", out, cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    assert snapshot(target) == before
    assert not out.is_symlink() and {p.name for p in out.iterdir()} == TABLE_FILES
    assert sorted(p.name for p in tmp_path.iterdir()) == ["elsewhere", "out"]

def test_out_that_is_a_file_is_refused(tmp_path):
    out = tmp_path / "out"
    out.write_text("a file\n")
    r = run_cli(*ARGS, "--overwrite", "--out", out, cwd=tmp_path)
    assert r.returncode == 2 and "Traceback" not in r.stderr
    assert out.read_text() == "a file\n"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out"]


@pytest.mark.parametrize("out_arg", [".", "..", "sub/.."])
def test_out_that_is_the_working_folder_is_refused(tmp_path, out_arg):
    here = tmp_path / "here"
    (here / "sub").mkdir(parents=True)
    (here / "mine.txt").write_text("x\n")
    before = snapshot(tmp_path)
    r = run_cli(*ARGS, "--overwrite", "--out", out_arg, cwd=here)
    assert_one_line_error(r, "--out")
    assert snapshot(tmp_path) == before


def test_new_nested_out_folder_is_created(tmp_path):
    out = tmp_path / "a" / "b" / "out"
    r = run_cli(*ARGS, "--format", "csv", "--out", out, cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    assert (out / "kinematics.csv").exists() and leftovers(out.parent) == []


# ---- failures in the middle of a write (in-process, monkeypatched) -------------------------------
def _fail_after(monkeypatch, name, n_ok, exc):
    """Make ``evaluation_report.<name>`` raise ``exc`` on call n_ok + 1, once the earlier calls
    (and other writers) have put files into the temporary folder; returns what it saw."""
    real = getattr(er, name)
    seen = {"calls": 0, "files_before_failure": None}

    def wrapper(*a, **k):
        if seen["calls"] == n_ok:
            folder = Path(a[1]) if name == "write_table" else Path(a[0]).parent   # (df, folder, …) | (path, obj)
            seen["files_before_failure"] = sorted(p.name for p in folder.iterdir())
            raise exc
        seen["calls"] += 1
        return real(*a, **k)

    monkeypatch.setattr(er, name, wrapper)
    return seen


FAILURES = {
    "second_table": ("write_table", 1, OSError(errno.ENOSPC, "No space left on device")),
    "third_table": ("write_table", 2, RuntimeError("boom")),
    "metadata": ("write_json", 0, RuntimeError("boom")),
    "ctrl_c_at_metadata": ("write_json", 0, KeyboardInterrupt()),
}


@pytest.mark.parametrize("previous", ["none", "kept", "overwrite"])
@pytest.mark.parametrize("failure", list(FAILURES))
def test_failure_mid_write_keeps_the_previous_folder(tmp_path, monkeypatch, failure, previous):
    name, n_ok, exc = FAILURES[failure]
    out = tmp_path / "out"
    before = _previous_results(out) if previous != "none" else None
    if previous == "kept":      # an empty folder, so the run is allowed without --overwrite
        shutil.rmtree(out)
        out.mkdir()
        before = snapshot(out)
    seen = _fail_after(monkeypatch, name, n_ok, exc)
    args = ARGS + ["--out", str(out)] + (["--overwrite"] if previous == "overwrite" else [])
    result = CliRunner().invoke(cli, args)
    assert result.exit_code == 1, result.output
    assert seen["files_before_failure"], "the writer failed before anything was written"
    if before is None:
        assert not out.exists()
    else:
        assert snapshot(out) == before
    assert leftovers(tmp_path) == []
    assert sorted(p.name for p in tmp_path.iterdir()) == ([] if before is None else ["out"])


def test_failure_when_swapping_in_the_new_folder_restores_the_old(tmp_path, monkeypatch):
    """The last step renames the finished temporary folder to --out; if that fails (after the
    previous folder was moved aside), the previous folder is put back."""
    out = tmp_path / "out"
    before = _previous_results(out)
    real_rename = Path.rename

    def rename(self, target):
        if ".partial-" in self.name:
            raise OSError(errno.EXDEV, "Invalid cross-device link")
        return real_rename(self, target)

    monkeypatch.setattr(Path, "rename", rename)
    result = CliRunner().invoke(cli, ARGS + ["--overwrite", "--out", str(out)])
    assert result.exit_code == 2, result.output
    assert "--out" in result.stderr and len(result.stderr.splitlines()) == 1
    assert snapshot(out) == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out"]


def test_in_process_run_records_its_own_command(tmp_path):
    """metadata.json records the evaluate command as parsed, not the host process's argv."""
    import json
    import shlex

    out = tmp_path / "out"
    result = CliRunner().invoke(cli, ARGS + ["--format", "csv", "--out", str(out)])
    assert result.exit_code == 0, result.output
    cmd = json.loads((out / "metadata.json").read_text())["command"]
    assert shlex.split(cmd) == ["exodesign", "evaluate", "--gait", "both",
                                "--subjects", "wbds-walk-s01,fukuchi-run-g01s01", "--population", "default",
                                "--out", str(out), "--format", "csv", "--no-figures"]
    assert leftovers(tmp_path) == []
