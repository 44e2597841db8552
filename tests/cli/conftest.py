"""Fixtures of the end-to-end CLI tests: one default run shared by the tests that read it.

``population`` (the shipped default population) comes from ``tests/conftest.py``.
"""
from __future__ import annotations

from pathlib import Path

import pandas as pd
import pytest

from .helpers import SUBJECTS, run_cli


class Run:
    """A finished ``exodesign evaluate`` run: process result and output folder."""

    def __init__(self, proc, out):
        self.proc, self.out = proc, out

    def table(self, stem, fmt="parquet"):
        path = self.out / f"{stem}.{fmt}"
        return pd.read_parquet(path) if fmt == "parquet" else pd.read_csv(path)


@pytest.fixture(scope="session")
def default_run(tmp_path_factory):
    """Paper preset, default population, a few subjects of each gait, no figures."""
    root = tmp_path_factory.mktemp("default_run")
    out = root / "results" / "paper"
    proc = run_cli("evaluate", "--subjects", SUBJECTS, "--no-figures", "--out", out, cwd=root)
    assert proc.returncode == 0, proc.stderr
    return Run(proc, out)



@pytest.fixture(scope="session")
def default_study_run(tmp_path_factory):
    """One run of the default study (studies/default.yaml), shared by the optimize/export tests.

    With OpenBLAS's Haswell kernels on x86-64: the trials are the same on every CPU, but the
    polished recommended design goes through COBYLA's BLAS calls, whose rounding depends on the
    kernel (``docs/optimize_runner.md``, "Across machines")."""
    import platform

    from .helpers import run_cli

    out = tmp_path_factory.mktemp("optimize") / "default"
    study = Path(__file__).parents[2] / "studies" / "default.yaml"
    blas = {"OPENBLAS_CORETYPE": "Haswell"} if platform.machine().lower() in ("x86_64", "amd64") else {}
    r = run_cli("optimize", study, "--out", out, "--quiet", timeout=1200, env=blas)
    assert r.returncode == 0, r.stderr
    return out


@pytest.fixture(scope="session")
def ten_trial_run(tmp_path_factory):
    """A finished run of the default study with 10 trials (no figures): a few seconds. Tests copy it
    before they change it."""
    out = tmp_path_factory.mktemp("ten_trials") / "run"
    study = Path(__file__).resolve().parents[2] / "studies" / "default.yaml"
    r = run_cli("optimize", study, "--trials", "10", "--no-figures", "--quiet", "--out", out)
    assert r.returncode in (0, 3), r.stderr            # 3: nothing feasible in 10 trials — still a run folder
    assert (out / "run.json").is_file() and (out / "study.journal").is_file() and (out / "report.md").is_file()
    return out
