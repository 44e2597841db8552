"""The default study, seed 1: every trial, the Pareto sets and the recommended design are those
of the stored reference (``data/default_seed1_reference.json.gz``, built by
``data/make_default_reference.py``). Read through plain ``optuna.load_study``."""
from __future__ import annotations

import gzip
import json
from pathlib import Path

import pytest
import yaml

from .data.make_default_reference import REFERENCE, digest, run_summary, trial_rows

pytestmark = pytest.mark.slow   # every trial of the whole default study

STUDY = Path(__file__).parents[2] / "studies" / "default.yaml"


@pytest.fixture(scope="module")
def reference():
    with gzip.open(REFERENCE, "rt") as fh:
        return json.load(fh)


@pytest.fixture(scope="module")
def fresh(default_study_run):
    return trial_rows(default_study_run)


def test_every_trial_as_the_reference(reference, fresh):
    assert fresh["param_names"] == reference["param_names"]
    assert fresh["constraint_names"] == reference["constraint_names"]
    rows = fresh["rows"]
    budget = yaml.safe_load(STUDY.read_text())["optimizer"]["trials"]
    assert len(rows) == len(reference["digests"]) == budget
    first = rows[:len(reference["first_rows"])]
    assert first == reference["first_rows"]          # exact floats, shown in full on a failure
    assert rows[-len(reference["last_rows"]):] == reference["last_rows"]
    got = [[r["number"], r["state"], digest(r)] for r in rows]
    differ = [g[0] for g, w in zip(got, reference["digests"]) if g != w]
    assert not differ, f"{len(differ)} trials differ from the reference, first {differ[:5]}"


def test_pareto_sets_and_recommended_design_as_the_reference(reference, default_study_run):
    now = run_summary(default_study_run)
    assert now["pareto_sets"] == reference["pareto_sets"]
    assert now["knee"] == reference["knee"]
    assert now["recommended_trial"] == reference["recommended_trial"]
    assert now["recommended_design"] == reference["recommended_design"]
