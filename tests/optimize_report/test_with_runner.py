"""The report on a folder the real runner wrote."""
from __future__ import annotations

import json

import pytest

from exodesign.optimize import pareto as P
from exodesign.optimize import runner
from exodesign.optimize.run_folder import write_resolved_study
from exodesign.runs import report_from_run_dir, report_run

pytestmark = pytest.mark.slow   # a search and its report each


def test_runner_folder_report(tmp_path, tiny_study, tiny_problem):
    run_dir = tmp_path / "run"
    write_resolved_study(run_dir, tiny_study)           # as before a run, so a killed run can be reported
    result = runner.run_study(tiny_study, tiny_problem, run_dir, trials=30, seed=1, progress=False)
    meta = report_run(run_dir, tiny_study, tiny_problem, result.study, seed=1,
                            storage_url=result.storage_url, status="completed", make_figures=False)
    assert meta["n_trials"] == 30 and meta["n_feasible"] == result.n_feasible
    assert meta["wall_time_s"] is not None and meta["run"]["stopped_by"] == "trials"
    table = P.trials_table(result.study, tiny_problem)
    assert "generation" in table and table["generation"].max() == 2
    journal = (run_dir / "study.journal").read_bytes()
    # a report from the folder alone (metadata.json removed: run.json and study.resolved.yaml suffice)
    (run_dir / "metadata.json").unlink()
    again = report_from_run_dir(run_dir, make_figures=False)
    assert again["hypervolume"] == pytest.approx(meta["hypervolume"])
    assert again["recommended"] == meta["recommended"]
    assert (run_dir / "study.journal").read_bytes() == journal
    assert json.loads((run_dir / "metadata.json").read_text())["optuna_study_name"] == tiny_study.name


def test_a_copied_run_folder_uses_its_own_journal(tmp_path, tiny_study, tiny_problem):
    """cp -r of an embedded run folder: resume, worker and report on the copy read and write the
    copy's journal (run.json records the original's absolute path), never the original's."""
    import shutil

    from exodesign.optimize.storage import default_storage_url, load_run_study
    from exodesign.optimize.workers import resolve_worker_target

    run = tmp_path / "run"
    write_resolved_study(run, tiny_study)
    runner.run_study(tiny_study, tiny_problem, run, trials=20, seed=1, progress=False)
    copy = tmp_path / "copy"
    shutil.copytree(run, copy)
    assert str(run) in json.loads((copy / "run.json").read_text())["storage_url"]
    original = (run / "study.journal").read_bytes()
    assert resolve_worker_target(copy)[2] == default_storage_url(copy)
    result = runner.run_study(tiny_study, tiny_problem, copy, trials=30, seed=1, resume=True, progress=False)
    assert result.storage_url == default_storage_url(copy)
    assert (run / "study.journal").read_bytes() == original
    assert len(load_run_study(copy).trials) == 30 and len(load_run_study(run).trials) == 20
    meta = report_from_run_dir(copy, make_figures=False)
    assert meta["n_trials"] == 30 and meta["storage_url"] == default_storage_url(copy)
    assert (run / "study.journal").read_bytes() == original
