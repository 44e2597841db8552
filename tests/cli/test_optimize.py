"""``exodesign optimize`` end to end on the default study, plus its error paths and exit codes."""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
import yaml
from click.testing import CliRunner

from exodesign.cli import cli
from exodesign.geometry import Design

from .helpers import run_cli

ROOT = Path(__file__).parents[2]
DEFAULT = ROOT / "studies" / "default.yaml"
REFERENCE = json.loads((ROOT / "tests" / "optima" / "reference_values.json").read_text())["default_study"]

pytestmark = pytest.mark.slow   # the whole default study's run


def test_run_folder_is_complete(default_study_run):
    for name in ("study.journal", "study.resolved.yaml", "metadata.json", "trials.parquet", "report.md",
                 "pareto_walking.csv", "pareto_running.csv", "pareto_both.csv", "hypervolume.json"):
        assert (default_study_run / name).exists(), name
    trials = pd.read_parquet(default_study_run / "trials.parquet")
    assert len(trials) == 5000 and trials.number.is_unique
    assert list(Path(default_study_run, "designs").glob("both_*.yaml"))


def test_default_hypervolume_stays_above_the_reference(default_study_run):
    hv = json.loads((default_study_run / "hypervolume.json").read_text())
    for name, ref in REFERENCE["hypervolume"].items():
        assert hv[name]["hypervolume"] >= ref * (1 - REFERENCE["relative_tolerance"]), (name, hv[name], ref)


#: Design files that `exodesign evaluate` re-evaluates as a user would (one process each): the built
#: design and the first, middle and last Pareto design files by name; every file goes through the
#: evaluation the command calls (`evaluate_design` → `summary`) in the test process.
CLI_EVALUATED = 4


def _check_summary(summary, name):
    assert set(summary.gait) == {"walking", "running"}, name
    assert summary.within_limits.all(), (name, summary.loc[~summary.within_limits].head())
    assert (summary.max_contraction <= summary.contraction_limit + 1e-9).all(), name
    assert (summary.max_stretch <= summary.stretch_limit + 1e-9).all(), name
    assert (summary.tendon_length_m >= -1e-12).all(), name


def test_every_pareto_design_keeps_every_muscle_within_its_limits(default_study_run, tmp_path):
    """Re-evaluate each exported design file as read back from its YAML, not the optimizer's numbers."""
    from exodesign.evaluation import evaluate_design
    from exodesign.gait import load_population

    files = sorted({p.name.split("_", 1)[1]: p for p in Path(default_study_run, "designs").glob("*_*.yaml")}.values())
    assert files
    pop = load_population("default")
    gaitsets = {g: pop.gait(g) for g in pop.gaits}
    for f in files:                                   # every file: the evaluation `exodesign evaluate` runs
        d = Design.from_yaml(f)
        assert d.tendon == "standing"
        _check_summary(evaluate_design(d, gaitsets).summary(), f.name)
    picked = [Path(default_study_run, "designs", "recommended.yaml")] + [files[i] for i in
                                                                        sorted({0, len(files) // 2, len(files) - 1})]
    runner = CliRunner()
    for f in picked[:CLI_EVALUATED]:                  # and the command itself, on a spread of them
        out = tmp_path / f.stem
        r = runner.invoke(cli, ["evaluate", str(f), "--out", str(out), "--no-figures", "--format", "parquet"])
        assert r.exit_code == 0, r.output
        cli_summary = pd.read_parquet(out / "summary.parquet")
        _check_summary(cli_summary, f.name)
        lib = evaluate_design(Design.from_yaml(f), gaitsets).summary()
        assert len(cli_summary) == len(lib)
        assert np.array_equal(cli_summary.max_contraction.to_numpy(), lib.max_contraction.to_numpy())


def test_nothing_feasible_exits_3_with_a_least_infeasible_report(tmp_path):
    study = yaml.safe_load(DEFAULT.read_text())
    study["name"] = "impossible"
    study["requirements"] = [{"action": "knee_extension", "gait": "walking", "phase_percent": [0, 100],
                              "torque_nm_per_kg": 15.0}]
    study["optimizer"]["trials"] = 200
    path = tmp_path / "impossible.yaml"
    path.write_text(yaml.safe_dump(study))
    out = tmp_path / "run"
    r = run_cli("optimize", path, "--out", out, "--quiet", "--no-figures")   # its figures: tests/optimize_report
    assert r.returncode == 3, r.stderr
    report = (out / "report.md").read_text().lower()
    assert "least-infeasible" in report or "least infeasible" in report
    assert list((out / "designs").glob("least_infeasible_*.yaml"))


def test_existing_run_is_refused_without_resume(default_study_run):
    r = run_cli("optimize", DEFAULT, "--out", default_study_run, "--quiet")
    assert r.returncode == 2
    assert len(r.stderr.strip().splitlines()) == 1 and "--resume" in r.stderr


def test_ctrl_c_while_writing_the_results_exits_130_and_says_how_to_finish(tmp_path, monkeypatch):
    """Ctrl-C after the search, while the run folder is written: exit 130, every trial stored, and
    ``exodesign report`` then writes the results."""
    import exodesign.runs as orep

    real = orep.write_run_folder

    def interrupted(*a, **k):
        raise KeyboardInterrupt

    monkeypatch.setattr(orep, "write_run_folder", interrupted)
    out = tmp_path / "run"
    r = CliRunner().invoke(cli, ["optimize", str(DEFAULT), "--trials", "40", "--out", str(out), "--quiet"])
    assert r.exit_code == 130, (r.output, r.exception)
    assert f"exodesign report {out}" in r.stderr and "every trial is stored" in r.stderr
    assert json.loads((out / "run.json").read_text())["trials_done"] == 40
    monkeypatch.setattr(orep, "write_run_folder", real)
    monkeypatch.setattr(orep, "report_from_run_dir", lambda *a, **k: (_ for _ in ()).throw(KeyboardInterrupt()))
    r = CliRunner().invoke(cli, ["report", str(out)])
    assert r.exit_code == 130 and "run the same command again" in r.stderr
    monkeypatch.undo()
    r = CliRunner().invoke(cli, ["report", str(out)])
    assert r.exit_code in (0, 3), (r.output, r.exception)
    assert len(pd.read_parquet(out / "trials.parquet")) == 40 and (out / "report.md").exists()


def test_the_recommended_design_fits_every_wearer_of_its_range(default_study_run, tmp_path):
    """designs/recommended.yaml, re-evaluated with `exodesign evaluate --strict` on the wearers of its heights
    (its size's range; every wearer when no size of the chart serves the reference height and the
    design is sized for the population)."""
    meta = json.loads((default_study_run / "metadata.json").read_text())
    rec = meta["recommended"]
    lo, hi = rec.get("height_range_m") or (-np.inf, np.inf)
    out = tmp_path / "rec"
    r = CliRunner().invoke(cli, ["evaluate", str(default_study_run / rec["design_file"]), "--out", str(out),
                                 "--no-figures", "--format", "parquet"])
    assert r.exit_code == 0, r.output
    fit = pd.read_parquet(out / "fit.parquet")
    inside = fit[(fit.height_m >= lo - 1e-9) & (fit.height_m <= hi + 1e-9)]
    assert len(inside) and inside.fits.all(), inside.loc[~inside.fits].head()
    v = meta["verdict"]
    assert v["holdout"]["fits"] == v["holdout"]["of"]                  # every held-out wearer of its range
    assert v["fit_draws"]["min_share"] >= v["fit_draws"]["required_share"]
