"""Studies with an `assistance` block through the real CLI: the pneumatic objectives and
constraints in the search, the report section, and one-line errors for bad blocks."""
from __future__ import annotations

import numpy as np
import pandas as pd
import pytest
import yaml

from exodesign.geometry import Design

from .helpers import run_cli

pytestmark = pytest.mark.fast

STUDY = {
    "format": "exodesign-study/1",
    "name": "assist-cli",
    "population": {"subjects": ["wbds-walk-s0[1-6]", "lencioni-walk-s2[0-4]", "fukuchi-run-g01s0[1-4]"]},
    "design_space": {"variables": [{"muscles": "all", "points": ["origin", "insertion"],
                                    "coordinates": ["along", "offset"], "delta_m": [-0.03, 0.03]}]},
    "assistance": {"windows": [
        {"action": "ankle_plantar_flexion", "gait": "walking", "fraction": 0.3, "phase_percent": [40, 62]},
        {"action": "hip_flexion", "gait": "walking", "fraction": 0.2, "phase_percent": [50, 75]},
        {"action": "ankle_plantar_flexion", "gait": "running", "fraction": 0.1, "phase_percent": [5, 35]}],
        "min_reached": 0.9},
    "objectives": ["walking_velocity", "air_per_stride", "valve_conductance"],
    "optimizer": {"population_size": 24, "trials": 240, "seed": 3, "polish": "none"},
}


def _write(tmp_path, stem, data):
    path = tmp_path / f"{stem}.yaml"
    path.write_text(yaml.safe_dump(data))
    return path


@pytest.mark.slow
def test_an_assisted_run_reports_the_pneumatics_its_objectives_were_computed_from(tmp_path):
    from exodesign.optimize.setup import build_problem
    from exodesign.pneumatics import pneumatic_table, table_options
    from exodesign.study import load_study

    study_file = _write(tmp_path, "assist", STUDY)
    out = tmp_path / "run"
    r = run_cli("optimize", study_file, "--out", out, "--quiet")
    assert r.returncode == 0, r.stderr
    trials = pd.read_parquet(out / "trials.parquet")
    for c in ("air_per_stride_m3", "valve_conductance_m3_s_pa", "assist.pressure", "assist.reached"):
        assert c in trials.columns
    assert trials["feasible"].any()
    feas = trials[trials["feasible"]]
    assert (feas["assist.pressure"] <= 0).all() and (feas["assist.reached"] <= 0).all()
    text = (out / "report.md").read_text()
    assert "## Pressures, air and valves of the recommended design" in text
    assert "The running moments are a template" in text
    pn = pd.read_csv(out / "pneumatics.csv")
    assert set(pn["gait"]) == {"walking", "running"}
    for g in ("walking", "running"):
        assert (out / "figures" / f"recommended_pressures_{g}.png").stat().st_size > 10_000
    # the stored objectives of a Pareto design are its pneumatic table's worst wearer, recomputed here
    both = pd.read_csv(out / "pareto_both.csv")
    row = both.iloc[0]
    design = Design.from_yaml(out / row["design_file"])
    study, folder = load_study(study_file)
    problem = build_problem(study, folder, str(study_file))
    air, valve = [], []
    for g, gd in problem.gaits.items():
        tab = pneumatic_table(design, gd.gaitset, asked=problem.asked[g], **table_options(study.assistance))
        air.append(tab["air_nl_per_stride.isothermal"].max())
        valve.append(tab[[c for c in tab if c.startswith("valve_c_dm3_s_bar.")]].to_numpy().max())
        assert (tab[[c for c in tab if c.startswith("assistance_reached.")]] >= 0.9 - 1e-9).all().all()
    np.testing.assert_allclose(row["air_per_stride_m3"], max(air) / 1e3, rtol=1e-9)
    np.testing.assert_allclose(row["valve_conductance_m3_s_pa"], max(valve) * 1e-8, rtol=1e-9)


@pytest.mark.parametrize("change, field", [
    ({"objectives": ["walking_velocity", "air_per_stride"], "assistance": None}, "objectives"),
    ({"assistance": {"windows": []}}, "assistance"),
    ({"assistance": {"windows": [{"action": "ankle_plantar_flexion", "gait": "walking", "fraction": 3.0}]}},
     "assistance.windows.0.fraction"),
    ({"assistance": {"windows": [{"action": "ankle_plantar_flexion", "gait": "walking", "fraction": 0.3,
                                  "phase_percent": [40, 40]}]}}, "assistance.windows.0"),
    ({"gaits": {"walking": {}}, "objectives": ["walking_velocity"],
      "assistance": {"windows": [{"action": "ankle_plantar_flexion", "gait": "running", "fraction": 0.3}]}},
     "assistance.windows.0"),
    ({"assistance": {"windows": [{"action": "ankle_plantar_flexion", "gait": "walking", "fraction": 0.3}],
                     "bottle_pressure_bar": 5}}, "assistance"),
    ({"assistance": {"tables": {"walking": "missing.csv"}}}, "assistance.tables.walking"),
])
def test_a_bad_assistance_block_is_one_line_naming_the_field(tmp_path, change, field):
    data = {**STUDY, **change}
    if data.get("assistance") is None:
        data.pop("assistance", None)
    study_file = _write(tmp_path, "bad", data)
    out = tmp_path / "run"
    r = run_cli("optimize", study_file, "--out", out, "--quiet")
    assert r.returncode == 2, r.stderr
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith(f"error: {study_file}: {field}"), r.stderr
    assert not out.exists()


def test_a_table_without_a_phase_column_or_not_covering_the_cycle_is_refused(tmp_path):
    bad = tmp_path / "assist.csv"
    bad.write_text("time,hip_flex_moment,knee_flex_moment,ankle_dorsi_moment\n0,0,0,0\n1,0,0,-0.3\n")
    short = tmp_path / "short.csv"
    short.write_text("phase_percent,hip_flex_moment,knee_flex_moment,ankle_dorsi_moment\n0,0,0,0\n50,0,0,-0.3\n")
    for f, why in ((bad, "needs a phase column"), (short, "not the whole cycle")):
        data = {**STUDY, "assistance": {"tables": {"walking": f.name}}}
        study_file = _write(tmp_path, "tab", data)
        r = run_cli("optimize", study_file, "--out", tmp_path / "run", "--quiet")
        assert r.returncode == 2 and why in r.stderr and "assistance.tables.walking" in r.stderr, r.stderr
        assert len(r.stderr.strip().splitlines()) == 1


def test_evaluate_with_assistance_writes_each_wearers_pneumatics(tmp_path):
    from exodesign.assistance import window_for_action
    from exodesign.gait.population import load_population
    from exodesign.pneumatics import pneumatic_table
    from exodesign.presets import paper_design

    block = tmp_path / "assist.yaml"
    block.write_text(yaml.safe_dump({"windows": [{"action": "ankle_plantar_flexion", "gait": "walking",
                                                  "fraction": 0.3, "phase_percent": [40, 62]}],
                                     "min_pressure_bar": 0.3, "supply_pressure_bar": 6.5}))
    out = tmp_path / "ev"
    r = run_cli("evaluate", "--gait", "walking", "--subjects", "wbds-walk-s0[1-4]", "--out", out, "--no-figures",
                "--assistance", block)
    assert r.returncode == 0, r.stderr
    assert "walking pneumatics (4 wearers)" in r.stdout and "undefined for" in r.stdout
    got = pd.read_csv(out / "pneumatics.csv")
    gs = load_population("default").gait("walking").select(subject_ids=[f"wbds-walk-s0{i}" for i in range(1, 5)])
    want = pneumatic_table(paper_design(), gs, [window_for_action("ankle_plantar_flexion", 0.3, (40, 62))],
                           min_pressure=0.3e5, supply_pressure=6.5e5, bottle_volume_m3=1.1e-3, bottle_pressure=200e5)
    pd.testing.assert_frame_equal(got.drop(columns="gait"), want, check_dtype=False, rtol=1e-12)
    assert "## Pressures, air and valves" in (out / "README.md").read_text()
    # the paper design stretches muscles past a straight braid for some wearers: said, not hidden
    assert got["air_nl_per_stride.isothermal"].isna().any()
    assert got.loc[got["air_nl_per_stride.isothermal"].isna(), [c for c in got if c.startswith("valve_c")]] \
        .isna().any(axis=1).all()


@pytest.mark.parametrize("content, why", [
    ({"format": "exodesign-study/1", "name": "x", "design_space": {}}, "assistance: the study has no assistance block"),
    ({"windows": [{"action": "ankle_plantar_flexion", "gait": "running", "fraction": 0.3}]},
     "assistance: asks nothing of the evaluated gait(s) walking"),
    ({"windows": [{"action": "ankle_plantarflexion", "gait": "walking", "fraction": 0.3}]}, "windows.0.action"),
])
def test_evaluate_with_a_bad_assistance_file_is_one_line(tmp_path, content, why):
    block = tmp_path / "assist.yaml"
    block.write_text(yaml.safe_dump(content))
    out = tmp_path / "ev"
    r = run_cli("evaluate", "--gait", "walking", "--subjects", "wbds-walk-s01", "--out", out, "--no-figures",
                "--assistance", block)
    assert r.returncode == 2 and why in r.stderr and len(r.stderr.strip().splitlines()) == 1, r.stderr
    assert not out.exists()


@pytest.mark.slow
def test_a_sweep_of_an_assisted_study_carries_the_pneumatic_objectives_and_reports(tmp_path):
    data = {**STUDY, "optimizer": {"population_size": 20, "trials": 60, "seed": 3, "polish": "none"}}
    study_file = _write(tmp_path, "assist", data)
    out = tmp_path / "sweep"
    r = run_cli("sweep", study_file, "--heights", "175", "--out", out, "--quiet", "--no-figures")
    assert r.returncode == 0, r.stderr
    sweep = pd.read_csv(out / "sweep.csv")
    assert {"air_per_stride_m3", "valve_conductance_m3_s_pa"} <= set(sweep.columns)
    assert (sweep["air_per_stride_m3"] > 0).all()
    md = (out / "sweep.md").read_text()
    assert "air per stride [NL]" in md and "valve C [dm³/(s·bar)]" in md
    assert "## Pressures, air and valves of the recommended design" in (out / "h175" / "report.md").read_text()
    pn = pd.read_csv(out / "h175" / "pneumatics.csv")
    np.testing.assert_allclose(pn["height_m"], 1.75)            # every wearer rescaled to the sweep height
