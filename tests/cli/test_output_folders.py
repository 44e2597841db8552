"""A run never deletes or replaces a file it did not write: output folders are new, empty, or its own."""
from __future__ import annotations

import json
from pathlib import Path

import pytest
import yaml

from exodesign.optimize.run_folder import (check_run_folder, check_sweep_folder, clear_run_folder,
                                           is_run_design_file, is_run_figure_file)
from exodesign.files import atomic_directory
from exodesign.errors import InputError

from .helpers import assert_one_line_error, run_cli

pytestmark = pytest.mark.fast

STUDY = Path(__file__).resolve().parents[2] / "studies" / "walking_only.yaml"


def _user_folder(tmp_path) -> Path:
    s = tmp_path / "s"
    (s / "designs").mkdir(parents=True)
    (s / "designs" / "my_design.yaml").write_text("my own design\n")
    (s / "walking_only.yaml").write_text(STUDY.read_text())
    return s


def _snapshot(folder: Path) -> dict:
    return {str(p.relative_to(folder)): p.read_bytes() for p in folder.rglob("*") if p.is_file()}


@pytest.mark.parametrize("command", ["optimize", "sweep"])
def test_a_folder_of_the_users_files_is_refused_and_left_as_it_was(tmp_path, command):
    s = _user_folder(tmp_path)
    before = _snapshot(s)
    args = [command, s / "walking_only.yaml", "--out", s, "--trials", "10"] + (["--heights", "170"] if command == "sweep" else [])
    r = run_cli(*args)
    assert_one_line_error(r, str(s), "--out", "designs/my_design.yaml" if command == "optimize" else "designs",
                          "new or empty folder")
    assert _snapshot(s) == before


def test_output_dot_in_the_study_is_refused_naming_the_field(tmp_path):
    s = _user_folder(tmp_path)
    d = yaml.safe_load(STUDY.read_text())
    d["output"] = "."
    (s / "walking_only.yaml").write_text(yaml.safe_dump(d))
    before = _snapshot(s)
    r = run_cli("optimize", s / "walking_only.yaml", "--trials", "10")
    assert_one_line_error(r, "output", "not an exodesign run")
    assert _snapshot(s) == before


def test_run_folder_rules(tmp_path):
    run = tmp_path / "run"
    check_run_folder(run, "a")                               # new
    run.mkdir()
    check_run_folder(run, "a")                               # empty
    (run / "run.json").write_text('{"study_name": "a"}')
    with pytest.raises(InputError, match="--resume.*--overwrite"):
        check_run_folder(run, "a")
    check_run_folder(run, "a", resume=True)
    check_run_folder(run, "a", overwrite=True)
    with pytest.raises(InputError, match="not both"):
        check_run_folder(run, "a", resume=True, overwrite=True)
    with pytest.raises(InputError, match="holds a run of study 'a', not 'b'"):
        check_run_folder(run, "b", resume=True)
    other = tmp_path / "other"
    other.mkdir()
    (other / "notes.txt").write_text("x")
    with pytest.raises(InputError, match=r"not an exodesign run \(e.g. notes.txt\)"):
        check_run_folder(other, "a")
    (tmp_path / "file").write_text("x")
    with pytest.raises(InputError, match="is a file"):
        check_run_folder(tmp_path / "file", "a")


def test_sweep_folder_rules(tmp_path):
    out = tmp_path / "sw"
    check_sweep_folder(out, "a")
    out.mkdir()
    (out / "sweep.json").write_text('{"study": "a"}')
    check_sweep_folder(out, "a")
    with pytest.raises(InputError, match="sweep of study 'a', not 'b'"):
        check_sweep_folder(out, "b")
    (out / "sweep.json").unlink()
    (out / "my.txt").write_text("x")
    with pytest.raises(InputError, match=r"not an exodesign sweep \(e.g. my.txt\)"):
        check_sweep_folder(out, "a")


def test_overwrite_clears_only_the_files_a_run_writes(tmp_path):
    run = tmp_path / "run"
    (run / "designs").mkdir(parents=True)
    (run / "figures").mkdir()
    for name in ("run.json", "study.journal", "report.md", "trials.parquet", "notes.txt"):
        (run / name).write_text("x")
    for name in ("both_12.yaml", "recommended.yaml", "polished_12.yaml", "my_design.yaml"):
        (run / "designs" / name).write_text("x")
    for name in ("pareto_a__b.png", "recommended_fig7_velocities.pdf", "my_plot.png"):
        (run / "figures" / name).write_text("x")
    gone = clear_run_folder(run)
    left = sorted(str(p.relative_to(run)) for p in run.rglob("*") if p.is_file())
    assert left == ["designs/my_design.yaml", "figures/my_plot.png", "notes.txt"]
    assert "designs/both_12.yaml" in gone and "report.md" in gone
    assert is_run_design_file("least_infeasible_3.yaml") and not is_run_design_file("both.yaml")
    assert is_run_figure_file("pareto_walking_velocity.png") and not is_run_figure_file("pareto.txt")


def test_a_replaced_folder_keeps_the_users_files(tmp_path):
    out = tmp_path / "designs"
    out.mkdir()
    (out / "both_1.yaml").write_text("old")
    (out / "mine.yaml").write_text("mine")
    (out / "sub").mkdir()
    (out / "sub" / "deep.txt").write_text("deep")
    with atomic_directory(out, overwrite=True, ours=is_run_design_file) as tmp:
        (tmp / "both_2.yaml").write_text("new")
    assert sorted(p.name for p in out.iterdir()) == ["both_2.yaml", "mine.yaml", "sub"]
    assert (out / "sub" / "deep.txt").read_text() == "deep"
    # a failure inside leaves the old folder exactly as it was
    with pytest.raises(RuntimeError):
        with atomic_directory(out, overwrite=True, ours=is_run_design_file) as tmp:
            (tmp / "both_3.yaml").write_text("x")
            raise RuntimeError("boom")
    assert sorted(p.name for p in out.iterdir()) == ["both_2.yaml", "mine.yaml", "sub"]


@pytest.mark.slow
def test_resume_report_and_overwrite_keep_a_users_files_in_a_run_folder(tmp_path):
    run = tmp_path / "run"
    r = run_cli("optimize", STUDY, "--out", run, "--trials", "20", "--quiet")
    assert r.returncode == 0, r.stderr
    (run / "designs" / "my_design.yaml").write_text("mine\n")
    (run / "figures" / "my_plot.png").write_bytes(b"\x89PNG mine")
    (run / "notes.txt").write_text("notes\n")
    r = run_cli("optimize", STUDY, "--out", run, "--trials", "20", "--quiet")
    assert_one_line_error(r, "already holds a run", "--overwrite")
    (run / "report.md").unlink()                  # `report` rebuilds it from the storage alone
    for args in (["report", run], ["optimize", STUDY, "--out", run, "--trials", "40", "--resume", "--quiet"],
                 ["optimize", STUDY, "--out", run, "--trials", "20", "--overwrite", "--quiet"]):
        r = run_cli(*args)
        assert r.returncode == 0, (args, r.stderr)
        assert "Pareto sets" in (run / "report.md").read_text()
        assert (run / "designs" / "my_design.yaml").read_text() == "mine\n"
        assert (run / "figures" / "my_plot.png").read_bytes() == b"\x89PNG mine"
        assert (run / "notes.txt").read_text() == "notes\n"
    assert len(list((run / "designs").glob("both_*.yaml"))) >= 1
    other = Path(__file__).resolve().parents[2] / "studies" / "running_only.yaml"
    r = run_cli("optimize", other, "--out", run, "--trials", "10", "--overwrite")
    assert_one_line_error(r, "holds a run of study 'walking_only', not 'running_only'")


def test_a_failed_start_leaves_no_folder_behind(tmp_path):
    """The storage cannot be opened: one line, exit 2, and neither runs/<name> nor runs/ remain."""
    r = run_cli("optimize", STUDY, "--trials", "10", "--storage", "postgresql://nobody@127.0.0.1:1/none", cwd=tmp_path)
    assert_one_line_error(r, "postgresql://nobody@127.0.0.1:1/none")
    assert sorted(p.name for p in tmp_path.iterdir()) == []
    # a parent that existed before stays, with what it held
    (tmp_path / "runs").mkdir()
    (tmp_path / "runs" / "keep.txt").write_text("mine\n")
    r = run_cli("optimize", STUDY, "--trials", "10", "--storage", "postgresql://nobody@127.0.0.1:1/none", cwd=tmp_path)
    assert r.returncode == 2
    assert sorted(p.name for p in (tmp_path / "runs").iterdir()) == ["keep.txt"]


@pytest.mark.slow
def test_resume_of_a_run_stopped_before_it_stored_anything_starts_it(tmp_path):
    """Killed between writing study.resolved.yaml and the first trial: --resume starts the run."""
    from exodesign.optimize.run_folder import started_but_empty
    from exodesign.optimize.run_folder import write_resolved_study
    from exodesign.study import load_study

    study, _ = load_study(STUDY)
    run = tmp_path / "run"
    run.mkdir()
    write_resolved_study(run, study, STUDY)
    assert started_but_empty(run, study.name) and not started_but_empty(run, "other")
    r = run_cli("optimize", STUDY, "--out", run, "--trials", "20", "--quiet", "--resume", "--no-figures")
    assert r.returncode in (0, 3), r.stderr
    assert "stopped before it stored anything; starting it" in r.stderr
    assert (run / "run.json").is_file() and not started_but_empty(run, study.name)


@pytest.mark.slow
def test_no_figures_skips_figures_and_the_page_and_report_writes_them_later(tmp_path):
    run = tmp_path / "run"
    r = run_cli("optimize", STUDY, "--out", run, "--trials", "20", "--quiet", "--no-figures")
    assert r.returncode in (0, 3), r.stderr
    meta = json.loads((run / "metadata.json").read_text())
    assert not (run / "figures").exists() and not (run / "report.html").exists()
    assert not [f for f in meta["files"] if f.startswith("figures/") or f == "report.html"]
    assert meta["command"].endswith("--no-figures")
    report = (run / "report.md").read_text()
    assert "figures/" not in report and "report.html" not in report
    r = run_cli("report", run)
    assert r.returncode in (0, 3), r.stderr
    assert (run / "report.html").is_file() and list((run / "figures").glob("*.png"))
    # `report --no-figures`: tables and report.md again; the figures and page it did not rewrite are gone
    # (they would show an earlier report's trials), a user's own file in figures/ stays
    (run / "figures" / "my_notes.txt").write_text("mine")
    r = run_cli("report", run, "--no-figures")
    assert r.returncode in (0, 3), r.stderr
    assert not (run / "report.html").exists() and [p.name for p in (run / "figures").iterdir()] == ["my_notes.txt"]
    meta = json.loads((run / "metadata.json").read_text())
    assert meta["report_command"].endswith("--no-figures")
    assert not [f for f in meta["files"] if f.startswith("figures/") or f == "report.html"]
    report = (run / "report.md").read_text()
    assert "figures/" not in report and "report.html" not in report and "Not written (`--no-figures`" in report
