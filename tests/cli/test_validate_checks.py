"""``exodesign validate`` checks what ``optimize`` checks before it searches, and a failed start leaves
nothing behind; a resumed run's report states the run's seed.

Read-only and full file systems are small tmpfs mounts (root with ``mount`` only, else skipped;
the cleanup itself is also tested directly, in-process).
"""
from __future__ import annotations

import errno
import json
import os
import shutil
import subprocess
from pathlib import Path

import pytest
import yaml

from .helpers import assert_one_line_error, run_cli

pytestmark = pytest.mark.fast

TINY = {
    "format": "exodesign-study/1",
    "name": "checks",
    "population": {"subjects": ["wbds-walk-s01", "fukuchi-run-g01s01"]},
    "design_space": {"variables": [{"muscles": "all", "points": ["origin", "insertion"],
                                    "coordinates": ["along", "offset"], "delta_m": [-0.03, 0.03]}]},
    "objectives": ["walking_velocity", "running_velocity", "volume"],
    "optimizer": {"population_size": 8, "trials": 16, "seed": 3, "polish": "none"},
}


def _study(tmp_path: Path, **fields) -> Path:
    path = tmp_path / "s.yaml"
    path.write_text(yaml.safe_dump({**TINY, **fields}))
    return path


@pytest.fixture
def tmpfs(tmp_path):
    """``make(size_kb, read_only=False, free_kb=None)`` → a fresh tmpfs mount point (unmounted after)."""
    mounted = []
    if os.geteuid() != 0 or shutil.which("mount") is None:
        pytest.skip("mounting a tmpfs needs root and mount(8)")

    def make(size_kb=64, read_only=False, free_kb=None):
        mnt = tmp_path / f"mnt{len(mounted)}"
        mnt.mkdir()
        opts = f"size={size_kb}k" + (",ro" if read_only else "")
        r = subprocess.run(["mount", "-t", "tmpfs", "-o", opts, "tmpfs", str(mnt)], capture_output=True, text=True)
        if r.returncode:
            pytest.skip(f"cannot mount a tmpfs here ({r.stderr.strip()})")
        mounted.append(mnt)
        if free_kb is not None:                  # fill it up to free_kb
            with open(mnt / "fill", "wb") as f:
                try:
                    f.write(b"\0" * ((size_kb - free_kb) * 1024))
                except OSError:
                    pass
        return mnt

    yield make
    for m in mounted:
        subprocess.run(["umount", "-l", str(m)], capture_output=True)


# ---- validate refuses what optimize refuses ------------------------------------------------------
def test_an_unreachable_postgresql_server_is_refused(tmp_path):
    path = _study(tmp_path, storage="postgresql://ana@127.0.0.1:1/exo", output="run")
    assert_one_line_error(run_cli("validate", path, cwd=tmp_path), "s.yaml", "storage", "cannot open",
                          "postgresql://ana@127.0.0.1:1/exo", "Connection refused")
    assert not (tmp_path / "run").exists()


def test_a_text_file_as_journal_is_refused_by_both(tmp_path):
    notes = tmp_path / "notes.txt"
    notes.write_text("shopping list\n")
    path = _study(tmp_path, storage=f"journal:{notes}", output="run")
    for args in (("validate", path), ("optimize", path, "--quiet", "--no-figures")):
        assert_one_line_error(run_cli(*args, cwd=tmp_path), str(notes), "line 1", "not an optuna journal file")
    assert notes.read_text() == "shopping list\n" and not (tmp_path / "run").exists()


def test_dev_null_as_journal_is_not_a_regular_file_for_both(tmp_path):
    path = _study(tmp_path, storage="journal:/dev/null", output="run")
    for args in (("validate", path), ("optimize", path, "--quiet", "--no-figures")):
        line = assert_one_line_error(run_cli(*args, cwd=tmp_path), "/dev/null", "not a regular file")
        assert "free" not in line and "space" not in line
    assert not (tmp_path / "run").exists()


def test_a_journal_whose_folder_cannot_be_made_is_refused(tmp_path):
    (tmp_path / "afile").write_text("x")
    path = _study(tmp_path, storage=f"journal:{tmp_path / 'afile' / 'j' / 'study.journal'}", output="run")
    assert_one_line_error(run_cli("validate", path, cwd=tmp_path), "storage", "afile is a file, not a folder")


def test_proc_as_output_is_refused(tmp_path):
    path = _study(tmp_path, output="/proc/exodesign-validate")
    assert_one_line_error(run_cli("validate", path, cwd=tmp_path), "/proc/exodesign-validate", "output",
                          "cannot create the folder")


@pytest.mark.parametrize("exists", [False, True])
def test_a_read_only_output_folder_is_refused(tmp_path, tmpfs, exists):
    ro = tmpfs(read_only=True)
    out = ro if exists else ro / "runs" / "x"
    path = _study(tmp_path, output=str(out))
    r = run_cli("validate", path, cwd=tmp_path)
    assert_one_line_error(r, str(out), "output", "Read-only file system")
    if not exists:        # optimize refuses it the same way
        assert_one_line_error(run_cli("optimize", path, "--quiet", cwd=tmp_path), str(out), "output",
                              "cannot create the folder", "Read-only file system")


def test_a_full_output_disk_is_refused(tmp_path, tmpfs):
    full = tmpfs(free_kb=0)
    path = _study(tmp_path, output=str(full / "runs" / "x"))
    assert_one_line_error(run_cli("validate", path, cwd=tmp_path), "output", "cannot write into the folder", "ENOSPC")
    assert sorted(p.name for p in full.iterdir()) == ["fill"]


def test_validate_of_a_good_study_leaves_nothing_behind(tmp_path):
    path = _study(tmp_path, output="deep/er/run", storage=f"journal:{tmp_path / 'store' / 'x.journal'}")
    r = run_cli("validate", path, cwd=tmp_path)
    assert r.returncode == 0 and "valid study 'checks'" in r.stdout, r.stderr
    assert sorted(p.name for p in tmp_path.iterdir()) == ["s.yaml"]


# ---- a failed start leaves nothing behind --------------------------------------------------------
@pytest.mark.parametrize("free_kb", [0, 8])
def test_a_full_disk_at_start_leaves_no_run_folder(tmp_path, tmpfs, free_kb):
    """0 kB free: the resolved study cannot be written; 8 kB: it is, and the study's creation, but not
    the run record — either way nothing was searched and the folder made for the run goes again."""
    full = tmpfs(free_kb=free_kb)
    path = _study(tmp_path)
    r = run_cli("optimize", path, "--out", full / "runs" / "x", "--quiet", "--no-figures", cwd=tmp_path)
    assert_one_line_error(r, str(full / "runs" / "x"), "ENOSPC")
    assert sorted(p.name for p in full.iterdir()) == ["fill"]


def test_the_cleanup_of_a_failed_start_directly(tmp_path, monkeypatch):
    """Without a tmpfs: writing the resolved study fails with ENOSPC (monkeypatched, in-process)."""
    from click.testing import CliRunner

    from exodesign.cli import cli
    from exodesign.optimize.run_folder import RunFolder

    def full(self, study, study_path=None):
        raise OSError(errno.ENOSPC, "No space left on device", str(self.path / "study.resolved.yaml"))

    monkeypatch.setattr(RunFolder, "write_resolved_study", full)
    out = tmp_path / "runs" / "deep" / "x"
    r = CliRunner().invoke(cli, ["optimize", str(_study(tmp_path)), "--out", str(out), "--quiet", "--no-figures"])
    assert r.exit_code == 2 and "ENOSPC" in r.output and "nothing was stored" in r.output, r.output
    assert sorted(p.name for p in tmp_path.iterdir()) == ["s.yaml"]          # runs/deep/x and its parents went


def test_remove_unused_run_dir_keeps_a_run_that_stored_trials(tmp_path):
    from exodesign.cli import _remove_unused_run_dir

    run = tmp_path / "runs" / "x"
    run.mkdir(parents=True)
    (run / "study.journal").write_bytes(b'{"op_code":0,"worker_id":"w","study_name":"s","directions":[1]}\n')
    assert _remove_unused_run_dir(run, tmp_path / "runs") and not (tmp_path / "runs").exists()
    run.mkdir(parents=True)
    (run / "study.journal").write_bytes(b'{"op_code":0}\n{"op_code":4,"worker_id":"w"}\n')
    assert not _remove_unused_run_dir(run, tmp_path / "runs") and run.is_dir()


# ---- the seed a resumed run's report states ------------------------------------------------------
@pytest.mark.slow
def test_resume_with_another_seed_reports_the_runs_seed(tmp_path):
    path = _study(tmp_path)
    run = tmp_path / "run"
    r = run_cli("optimize", path, "--out", run, "--quiet", "--no-figures", cwd=tmp_path)
    assert r.returncode in (0, 3), r.stderr
    r = run_cli("optimize", path, "--out", run, "--resume", "--seed", "99", "--trials", "24", "--quiet",
                "--no-figures", cwd=tmp_path)
    assert r.returncode in (0, 3), r.stderr
    for _ in range(2):              # the optimize's report, then `exodesign report`'s
        report = (run / "report.md").read_text()
        assert "Seed 3 (the run's; the last session was resumed with seed 99)" in report
        assert "Seed 99" not in report and ", seed 3." in report
        meta = json.loads((run / "metadata.json").read_text())
        assert meta["seed"] == 3 and meta["session_seed"] == 99
        assert yaml.safe_load((run / "study.resolved.yaml").read_text().split("\n", 1)[1])["optimizer"]["seed"] == 3
        r = run_cli("report", run, "--no-figures", cwd=tmp_path)
        assert r.returncode in (0, 3), r.stderr


@pytest.mark.slow
def test_a_plain_resume_says_one_seed(tmp_path):
    path = _study(tmp_path)
    run = tmp_path / "run"
    assert run_cli("optimize", path, "--out", run, "--quiet", "--no-figures", cwd=tmp_path).returncode in (0, 3)
    r = run_cli("optimize", path, "--out", run, "--resume", "--trials", "24", "--quiet", "--no-figures", cwd=tmp_path)
    assert r.returncode in (0, 3), r.stderr
    report = (run / "report.md").read_text()
    assert "Seed 3;" in report and "resumed with seed" not in report
    assert "session_seed" not in json.loads((run / "metadata.json").read_text())
