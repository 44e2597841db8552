"""--help and --version, each in a fresh interpreter (``python -m exodesign.cli``, not forked)."""
from __future__ import annotations

import functools
import shutil
import sys
from importlib import metadata
from pathlib import Path

import pytest

import exodesign

from . import helpers

pytestmark = pytest.mark.fast
run_cli = functools.partial(helpers.run_cli, fresh=True)


def test_help():
    r = run_cli("--help")
    assert r.returncode == 0 and r.stderr == ""
    assert "Usage:" in r.stdout and "evaluate" in r.stdout and "preset" in r.stdout
    assert run_cli("-h").stdout == r.stdout


def test_evaluate_help():
    r = run_cli("evaluate", "--help")
    assert r.returncode == 0 and r.stderr == ""
    text = " ".join(r.stdout.split())
    for opt in ("DESIGN_FILE", "--gait", "--subjects", "--population", "--out", "--format",
                "--no-figures", "--overwrite", "walking", "running", "wbds", "fukuchi", "lencioni"):
        assert opt in text, opt


def test_preset_help():
    r = run_cli("preset", "--help")
    assert r.returncode == 0 and "--out" in r.stdout


def test_version():
    r = run_cli("--version")
    assert r.returncode == 0 and r.stderr == ""
    assert r.stdout.strip() == f"exodesign, version {exodesign.__version__}"
    assert exodesign.__version__ == metadata.version("exodesign")


def test_console_script():
    exe = Path(sys.executable).with_name("exodesign")
    exe = exe if exe.exists() else shutil.which("exodesign")
    if exe is None:
        pytest.skip("exodesign console script not installed")
    import subprocess
    r = subprocess.run([str(exe), "--version"], capture_output=True, text=True)
    assert r.returncode == 0 and exodesign.__version__ in r.stdout


def test_missing_out_is_a_usage_error(tmp_path):
    r = run_cli("evaluate", cwd=tmp_path)
    assert r.returncode == 2 and "--out" in r.stderr and "Traceback" not in r.stderr
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("args, says", [
    (("optimize", "studies/default.yaml", "--trials", "0"), "'--trials': 0 is not in the range"),
    (("optimize",), "Missing argument 'STUDY_FILE'"),
    (("frobnicate",), "No such command 'frobnicate'"),
    (("export", "runs/x", "--format", "stl", "--out", "x.stl"), "'--format': 'stl' is not one of"),
])
def test_usage_errors_are_one_line_exit_2(args, says):
    r = run_cli(*args)
    assert r.returncode == 2 and r.stdout == ""
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: exodesign") and says in lines[0], r.stderr


def test_bare_command_shows_the_help():
    r = run_cli()
    assert r.returncode == 0 and "Usage:" in r.stdout and "optimize" in r.stdout and r.stderr == ""
