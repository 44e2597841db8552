"""What a writer killed mid-write leaves is cleared by the next one (its process is gone)."""
from __future__ import annotations

import os
import subprocess
import sys

import pytest

from exodesign.files import remove_stale, temp_path

pytestmark = pytest.mark.fast


def dead_pid() -> int:
    p = subprocess.Popen([sys.executable, "-c", "pass"])
    p.wait()
    return p.pid


def test_temporaries_of_a_dead_writer_go_and_a_live_ones_stay(tmp_path):
    out = tmp_path / "figures"
    out.mkdir()
    (out / "a.png").write_bytes(b"new")
    dead = dead_pid()
    (tmp_path / f".figures.partial-{dead}").mkdir()
    (tmp_path / f".figures.partial-{dead}" / "half.png").write_bytes(b"ha")
    (tmp_path / f".figures.old-{dead}").mkdir()
    (tmp_path / f".figures.partial-{os.getppid()}").mkdir()          # a live process's write in progress
    (tmp_path / f".other.partial-{dead}").mkdir()                   # another file's: not ours to touch
    done = remove_stale(out)
    assert sorted(done) == sorted([f".figures.partial-{dead}", f".figures.old-{dead}"])
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted(
        ["figures", f".figures.partial-{os.getppid()}", f".other.partial-{dead}"])
    assert (out / "a.png").read_bytes() == b"new"


def test_a_kill_between_the_two_renames_puts_the_old_folder_back(tmp_path):
    out = tmp_path / "designs"
    dead = dead_pid()
    old = tmp_path / f".designs.old-{dead}"
    old.mkdir()
    (old / "both_1.yaml").write_text("kept\n")
    (tmp_path / f".designs.partial-{dead}").mkdir()
    remove_stale(out)
    assert (out / "both_1.yaml").read_text() == "kept\n"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["designs"]


def test_a_file_temporary(tmp_path):
    f = tmp_path / "run.json"
    f.write_text("{}\n")
    t = temp_path(f)
    assert t.name == f".run.json.tmp-{os.getpid()}"
    stale = tmp_path / f".run.json.tmp-{dead_pid()}"
    stale.write_text("{")
    assert remove_stale(f) == [stale.name]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["run.json"]
