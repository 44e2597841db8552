"""`optimize --deterministic`: a resume continues in the run's mode without the flag, and the
stopped-and-resumed run has exactly the trials of a run straight to the budget."""
from __future__ import annotations

import json
from pathlib import Path

import optuna
import pytest

from .helpers import run_cli

pytestmark = pytest.mark.slow   # three searches

STUDY = Path(__file__).resolve().parents[2] / "studies" / "walking_only.yaml"


def trials_of(run: Path):
    storage = optuna.storages.JournalStorage(optuna.storages.journal.JournalFileBackend(str(run / "study.journal")))
    study = optuna.load_study(study_name=storage.get_all_studies()[0].study_name, storage=storage)
    return [(t.number, tuple(sorted(t.params.items())), t.values) for t in study.get_trials()]


def test_resume_keeps_the_deterministic_mode_and_the_sequence(tmp_path):
    straight, parts = tmp_path / "straight", tmp_path / "parts"
    r = run_cli("optimize", STUDY, "--out", straight, "--trials", "60", "--deterministic", "--quiet", "--no-figures")
    assert r.returncode in (0, 3), r.stderr
    r = run_cli("optimize", STUDY, "--out", parts, "--trials", "30", "--deterministic", "--quiet", "--no-figures")
    assert r.returncode in (0, 3), r.stderr
    r = run_cli("optimize", STUDY, "--out", parts, "--trials", "60", "--resume", "--quiet", "--no-figures")   # no flag
    assert r.returncode in (0, 3), r.stderr
    info = json.loads((parts / "run.json").read_text())
    assert info["deterministic"] is True and [s["status"] for s in info["sessions"]] == ["completed", "completed"]
    a, b = trials_of(straight), trials_of(parts)
    assert len(a) == 60 and a == b
