"""``--gait``, ``--subjects`` (ids and shell patterns) and ``--population``."""
from __future__ import annotations

import fnmatch

import pandas as pd
import pytest

from .helpers import assert_one_line_error, run_cli

pytestmark = pytest.mark.fast


def _ids(pop, gait, *patterns):
    return [i for i in pop.gait(gait).subject_ids if any(fnmatch.fnmatchcase(i, p) for p in patterns)]


def test_gait_walking_gives_only_walking_rows(tmp_path, population):
    out = tmp_path / "out"
    # the running pattern matches subjects of the population, but not of walking
    r = run_cli("evaluate", "--gait", "walking", "--subjects", "wbds-walk-s0*,fukuchi-run-g01s01",
                "--no-figures", "--format", "parquet", "--out", out, cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    assert "running" not in r.stdout
    k = pd.read_parquet(out / "kinematics.parquet")
    s = pd.read_parquet(out / "summary.parquet")
    assert set(k.gait) == set(s.gait) == {"walking"}
    expected = _ids(population, "walking", "wbds-walk-s0*")
    assert expected == [f"wbds-walk-s0{i}" for i in range(1, 10)]
    assert list(dict.fromkeys(k.subject_id)) == expected
    assert len(k) == len(expected) * population.gait("walking").n_samples * 6
    assert not (out / "kinematics.csv").exists()          # --format parquet
    assert not (out / "fig5_walking.png").exists()         # --no-figures


def test_patterns_select_exactly_the_matching_subjects(tmp_path, population):
    pats = ["fukuchi-run-g0?s0[12]", "*-walk-s1[0-1]"]
    out = tmp_path / "out"
    r = run_cli("evaluate", "--subjects", ", ".join(pats), "--no-figures", "--format", "csv",
                "--out", out, cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    k = pd.read_csv(out / "kinematics.csv")
    for g in ("walking", "running"):
        expected = _ids(population, g, *pats)
        assert expected, g
        assert list(dict.fromkeys(k.loc[k.gait == g, "subject_id"])) == expected
    assert set(_ids(population, "running", *pats)) == {"fukuchi-run-g01s01", "fukuchi-run-g01s02",
                                                        "fukuchi-run-g02s01", "fukuchi-run-g02s02"}
    assert not (out / "kinematics.parquet").exists()       # --format csv


@pytest.mark.parametrize("args, tokens", [
    (["--subjects", "nobody-*"], ["--subjects", "nobody-*"]),
    (["--subjects", "wbds-walk-s01,wbds-walk-s1"], ["--subjects", "wbds-walk-s1"]),   # one typo
    (["--subjects", "WBDS-WALK-S01"], ["--subjects"]),                                 # case-sensitive
    (["--subjects", " , "], ["--subjects"]),
    (["--gait", "walking", "--subjects", "fukuchi-*"], ["--subjects", "walking"]),
    (["--gait", "running", "--population", "wbds"], ["--gait", "wbds", "running"]),
])
def test_a_selection_that_matches_nothing_is_refused(tmp_path, args, tokens):
    out = tmp_path / "out"
    r = run_cli("evaluate", *args, "--no-figures", "--out", out, cwd=tmp_path)
    assert_one_line_error(r, *tokens)
    assert list(tmp_path.iterdir()) == []                   # --out not created, nothing left


def test_unknown_population_is_a_usage_error(tmp_path):
    r = run_cli("evaluate", "--population", "bogus", "--no-figures", "--out", tmp_path / "out", cwd=tmp_path)
    assert r.returncode == 2
    assert "Traceback" not in r.stderr and "--population" in r.stderr and "bogus" in r.stderr
    assert list(tmp_path.iterdir()) == []


def test_walking_only_population_with_the_default_gait(tmp_path, population):
    """--gait both (the default) means every gait the population has."""
    out = tmp_path / "out"
    r = run_cli("evaluate", "--population", "wbds", "--subjects", "wbds-walk-s4?", "--no-figures",
                "--out", out, cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    k = pd.read_parquet(out / "kinematics.parquet")
    assert set(k.gait) == {"walking"}
    assert list(dict.fromkeys(k.subject_id)) == _ids(population, "walking", "wbds-walk-s4?")


def test_cli_population_names_are_the_shipped_ones():
    from exodesign.cli import POPULATION_NAMES
    from exodesign.gait.population import POPULATIONS
    assert tuple(POPULATION_NAMES) == tuple(POPULATIONS)
