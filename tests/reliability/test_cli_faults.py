"""The real ``exodesign optimize`` against a disk that fills while the report is written and a run
folder that turns read-only mid-run: one line, exit 2, every stored trial kept, no half-written
file, and the command the message names finishes the job."""
from __future__ import annotations

import json
import os
import resource
import shlex
import signal
import stat
import subprocess
import sys
from pathlib import Path

import pandas as pd
import pytest

from ._helpers import key, stored_trials, wait_for
from .test_cli_kills import ROOT, cli, finish, small_study

pytestmark = pytest.mark.slow


def run_cli(*args, limit_bytes=None, timeout=600):
    """``python -m exodesign.cli ARGS``; ``limit_bytes``: RLIMIT_FSIZE, so a file cannot grow past it
    (writes fail with EFBIG as on a full disk)."""
    def limit():
        signal.signal(signal.SIGXFSZ, signal.SIG_IGN)
        resource.setrlimit(resource.RLIMIT_FSIZE, (limit_bytes, limit_bytes))

    env = dict(os.environ, MPLBACKEND="Agg", PYTHONWARNINGS="ignore")
    return subprocess.run([sys.executable, "-m", "exodesign.cli", *map(str, args)], cwd=ROOT, env=env, text=True,
                          capture_output=True, timeout=timeout, preexec_fn=limit if limit_bytes else None)


def one_line(r, code=2) -> str:
    assert r.returncode == code, (r.returncode, r.stderr[-3000:])
    assert "Traceback" not in r.stderr, r.stderr[-3000:]
    lines = [ln for ln in r.stderr.splitlines() if ln.startswith("error: ")]
    assert len(lines) == 1, r.stderr[-3000:]
    return lines[0]


def intact(run: Path) -> None:
    """Every result file parses; no temporary file is left."""
    assert not [p.name for p in run.rglob("*") if ".partial-" in p.name or ".old-" in p.name or ".tmp" in p.name]
    for p in run.glob("*.json"):
        json.loads(p.read_text())
    for p in run.glob("*.csv"):
        pd.read_csv(p)
    if (run / "trials.parquet").exists():
        pd.read_parquet(run / "trials.parquet")
    for p in run.rglob("*.png"):
        assert p.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and p.read_bytes()[-8:-4] == b"IEND", p


def test_the_disk_fills_while_the_report_is_written(tmp_path):
    study = small_study(tmp_path, "full", trials=800)
    run = tmp_path / "run"
    # the finished search the resume below reports on (the figures: written by `report` at the end)
    r = run_cli("optimize", study, "--out", run, "--quiet", "--no-figures")
    assert r.returncode == 0, r.stderr[-3000:]
    before = [key(t) for t in stored_trials(run, None, name="full")]
    # the search is done (the resume stores nothing), the journal is not appended to; each file the
    # report writes may hold 20 kB: the first larger one fails as on a full disk
    r = run_cli("optimize", study, "--out", run, "--quiet", "--resume", limit_bytes=20_000)
    line = one_line(r)
    print(line)
    assert "cannot write the results (EFBIG: File too large" in line, line
    assert "all 800 trials are stored" in line and f"`exodesign report {shlex.quote(str(run))}`" in line, line
    assert [key(t) for t in stored_trials(run, None, name="full")] == before
    intact(run)
    # the command it names finishes the job
    cmd = line.split("`")[-2].split()
    assert cmd[:2] == ["exodesign", "report"]
    r = run_cli(*cmd[1:])
    assert r.returncode == 0, r.stderr[-3000:]
    intact(run)
    assert (run / "report.md").stat().st_size > 0 and (run / "designs" / "recommended.yaml").is_file()


def make_read_only(folder: Path):
    """Make ``folder`` read-only for the running CLI; returns the undo. Root ignores permission bits,
    so as root the folder becomes a read-only bind mount of itself (writes fail with EROFS, as on a
    file system remounted read-only); otherwise the folder and its files lose their write bits."""
    if os.geteuid() == 0:
        for cmd in (["mount", "--bind", str(folder), str(folder)],
                    ["mount", "-o", "remount,bind,ro", str(folder)]):
            r = subprocess.run(cmd, capture_output=True, text=True)
            if r.returncode != 0:
                subprocess.run(["umount", str(folder)], capture_output=True)
                pytest.fail(f"cannot make a read-only bind mount as root ({r.stderr.strip()})")
        return lambda: subprocess.run(["umount", str(folder)], capture_output=True)
    entries = [folder, *folder.rglob("*")]
    modes = {p: p.stat().st_mode for p in entries if not p.is_symlink()}
    for p, m in modes.items():
        os.chmod(p, m & ~(stat.S_IWUSR | stat.S_IWGRP | stat.S_IWOTH))
    return lambda: [os.chmod(p, m) for p, m in modes.items()]


def test_the_run_folder_turns_read_only_mid_run(tmp_path):
    """Single process; the run folder turns read-only while trials are being stored: one line
    naming the folder and the --resume command, every stored trial kept; made writable again,
    that command completes the budget."""
    study = small_study(tmp_path, "ro", trials=20_000)
    run = tmp_path / "run"
    args = ["optimize", str(study), "--out", str(run), "--quiet"]
    p = cli(*args)
    journal = run / "study.journal"
    undo = None
    try:
        wait_for(lambda: journal.exists() and journal.read_bytes().count(b'{"op_code":4,') >= 400, 120,
                 "400 stored trials", p)
        undo = make_read_only(run)
        code, out, err = finish(p, timeout=300)
    finally:
        if p.poll() is None:
            os.killpg(p.pid, signal.SIGKILL)
        if undo is not None:
            undo()
    line = one_line(subprocess.CompletedProcess(p.args, code, out, err))
    print(line)
    assert str(run) in line and ("Read-only file system" in line or "Permission denied" in line), line
    assert "--resume" in line, line
    kept = {t.number: key(t) for t in stored_trials(run, None, name="ro")}
    assert 400 <= len(kept) < 20_000
    # writable again: the command the message names (with a smaller budget, to keep the test short)
    cmd = line.split("`")[-2].split()
    assert cmd[:2] == ["exodesign", "optimize"] and cmd[-1] == "--resume", cmd
    r = subprocess.run([sys.executable, "-m", "exodesign.cli", *cmd[1:], "--trials", str(len(kept) + 400), "--quiet"],
                       cwd=ROOT, capture_output=True, text=True, timeout=600,
                       env=dict(os.environ, MPLBACKEND="Agg", PYTHONWARNINGS="ignore"))
    assert r.returncode == 0, r.stderr[-3000:]
    trials = stored_trials(run, None, name="ro")
    assert len(trials) == len(kept) + 400
    assert all(key(trials[n]) == k for n, k in kept.items())
    assert json.loads((run / "run.json").read_text())["status"] == "completed"
