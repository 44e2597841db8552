"""`exodesign optimize` with margins, fit draws and held-out wearers, through the real CLI."""
from __future__ import annotations

import json

import pandas as pd
import pytest
import yaml

from .helpers import run_cli

pytestmark = pytest.mark.fast

STUDY = {
    "format": "exodesign-study/1",
    "name": "robust-cli",
    "population": {"subjects": ["wbds-walk-s0[1-6]", "fukuchi-run-g01s0[1-6]"]},
    "design_space": {"variables": [{"muscles": "all", "points": ["origin", "insertion"],
                                    "coordinates": ["along", "offset"], "delta_m": [-0.03, 0.03]}]},
    "objectives": ["walking_velocity", "running_velocity", "volume"],
    "robustness": {"draws": 16, "attachment_mm": 2.0},
    "holdout": {"share": 0.34},
    "optimizer": {"population_size": 20, "trials": 200, "seed": 4, "polish": "none"},
}


def _write(tmp_path, stem, **changes):
    data = {**STUDY, **changes}
    path = tmp_path / f"{stem}.yaml"
    path.write_text(yaml.safe_dump(data))
    return path


@pytest.mark.slow
def test_same_seed_gives_the_same_robust_pareto_set(tmp_path):
    study = _write(tmp_path, "robust")
    runs = []
    for k in (1, 2):
        out = tmp_path / f"run{k}"
        r = run_cli("optimize", study, "--out", out, "--quiet", "--no-figures")
        assert r.returncode in (0, 3), r.stderr
        runs.append(out)
    def timeless(df):          # wall-clock columns differ between runs, nothing else may
        return df.drop(columns=[c for c in df if "datetime" in c or c == "duration_s"])

    a, b = (pd.read_parquet(o / "trials.parquet") for o in runs)
    pd.testing.assert_frame_equal(timeless(a), timeless(b))
    assert "robust.fit" in a.columns
    pa, pb = (pd.read_csv(o / "pareto_both.csv") for o in runs)
    assert len(pa)
    pd.testing.assert_frame_equal(timeless(pa), timeless(pb))
    ma, mb = (json.loads((o / "metadata.json").read_text()) for o in runs)
    assert ma["recommended"] == mb["recommended"] and ma["verdict"] == mb["verdict"]


@pytest.mark.slow
def test_margins_that_leave_no_design_exit_3_and_say_which(tmp_path):
    study = _write(tmp_path, "too_much", name="too-much-margin",
                   margins={"contraction_points": 22.0, "stretch_points": 3.5},
                   optimizer={"population_size": 10, "trials": 30, "seed": 1, "polish": "none"})
    out = tmp_path / "run"
    r = run_cli("optimize", study, "--out", out, "--quiet", "--no-figures")
    assert r.returncode == 3, (r.returncode, r.stderr)
    text = (out / "report.md").read_text()
    assert "No feasible design" in text
    assert "without the contraction margin (22 points)" in text or "without the stretch margin (3.5 points)" in text
    meta = json.loads((out / "metadata.json").read_text())
    assert meta["margin_diagnosis"] and meta["recommended"]["feasible"] is False


def test_a_margin_beyond_the_limit_is_refused_naming_the_field(tmp_path):
    study = _write(tmp_path, "bad", margins={"stretch_points": 4.5})
    r = run_cli("validate", study)
    assert r.returncode == 2
    assert "margins.stretch_points" in r.stderr and "4.5 points exceed" in r.stderr
    assert len(r.stderr.strip().splitlines()) == 1


@pytest.mark.slow
def test_seed_override_moves_the_fit_draws_with_it_and_the_report_agrees(tmp_path):
    """`--seed 9` on a study whose fit draws and held-out split have no seed of their own: the search
    uses the draws of seed 9 (as `--seed 9` in the file would), and `exodesign report` — rebuilding the
    problem from study.resolved.yaml — finds the same trials feasible as the search did."""
    study = _write(tmp_path, "robust", optimizer={**STUDY["optimizer"], "trials": 60})
    out = tmp_path / "run"
    r = run_cli("optimize", study, "--out", out, "--quiet", "--no-figures", "--seed", "9")
    assert r.returncode in (0, 3), r.stderr
    searched = pd.read_parquet(out / "trials.parquet")
    in_file = _write(tmp_path, "seed9", optimizer={**STUDY["optimizer"], "trials": 60, "seed": 9})
    ref = tmp_path / "ref"
    r = run_cli("optimize", in_file, "--out", ref, "--quiet", "--no-figures")
    assert r.returncode in (0, 3), r.stderr
    cols = [c for c in searched if c.startswith(("robust.", "sizing.", "walking_velocity", "volume"))]
    pd.testing.assert_frame_equal(searched[cols], pd.read_parquet(ref / "trials.parquet")[cols])
    before = json.loads((out / "metadata.json").read_text())["verdict"]
    r = run_cli("report", out, "--no-figures")
    assert r.returncode in (0, 3), r.stderr
    after = json.loads((out / "metadata.json").read_text())["verdict"]      # re-evaluated on the rebuilt draws
    assert before is not None and after["fit_draws"] == before["fit_draws"]
