"""``run_sweep`` end to end on the tiny study: files, reuse, the fixed design, errors."""
from __future__ import annotations

import json
import shutil

import numpy as np
import pandas as pd
import pytest
import yaml

from exodesign.errors import InputError
from exodesign.geometry import Design
from exodesign.sweep import height_label, parse_heights, run_sweep

pytestmark = pytest.mark.fast

FILES = ("sweep.csv", "sweep_pareto.csv", "fixed_design.csv", "fixed_design.yaml", "sizes_standing.csv",
         "sizes_shared.csv", "sweep.md", "sweep.html", "sweep.json")
FIGURES = ("sweep_velocity", "sweep_contraction", "sweep_lengths", "sweep_runs", "sweep_pareto", "fixed_design",
           "size_charts")
RUN_FILES = ("run.json", "study.journal", "metadata.json", "report.md", "pareto_both.csv", "trials.parquet",
             "sweep_height.json", "study.resolved.yaml")


@pytest.mark.slow
def test_sweep_over_three_heights_writes_every_file(sweep):
    out, lines, _ = sweep
    for f in FILES:
        assert (out / f).is_file(), f
    for f in FIGURES:
        assert (out / "figures" / f"{f}.png").is_file() and (out / "figures" / f"{f}.pdf").is_file(), f
    for h in ("h150", "h170", "h190"):
        for f in RUN_FILES:
            assert (out / h / f).is_file(), (h, f)
    assert list((out / "designs").glob("size_standing_*.yaml"))
    table = pd.read_csv(out / "sweep.csv")
    assert table["height_cm"].tolist() == [150, 170, 190]
    assert (table["n_trials"] == 30).all() and (table["status"] == "optimized").all()
    for col in ("hypervolume", "recommended_trial", "walking_velocity_mps", "running_velocity_mps", "volume_m3",
                "rest_length_m.hamstring", "standing_length_change.hamstring", "tendon_min_m.hamstring",
                "max_contraction.hamstring", "max_stretch.hamstring", "v_max.walking.hamstring",
                "v_max.running.quadriceps"):
        assert col in table and table[col].notna().all(), col
    summary = json.loads((out / "sweep.json").read_text())
    assert summary["heights_m"] == [1.5, 1.7, 1.9]
    assert summary["timings_s"]["total_s"] > 0
    assert set(summary["size_charts"]) == {"standing", "shared"}
    text = (out / "sweep.md").read_text()
    for part in ("## Per height", "## One design across heights", "## Size chart — standing tendons", "## Figures"):
        assert part in text
    assert any("h170" in s for s in lines)


@pytest.mark.slow
def test_per_height_runs_are_at_their_height(sweep):
    out, _, _ = sweep
    for h in (150, 170, 190):
        meta = json.loads((out / f"h{h}" / "metadata.json").read_text())
        assert meta["sweep"]["height_m"] == pytest.approx(h / 100) and meta["sweep"]["mode"] == "rescale"
        report = (out / f"h{h}" / "report.md").read_text()
        assert f"{h / 100:.2f}–{h / 100:.2f}" in report         # the population table shows one height


@pytest.mark.slow
def test_a_heights_report_rebuilds_on_that_heights_population(sweep):
    """`exodesign report h150/` rebuilds from the storage on the 150 cm population: same trials,
    same Pareto set, every exported design reproduces, the population table shows 1.50 m."""
    from exodesign.runs import report_from_run_dir

    out = sweep[0] / "h150"
    files = ("pareto_both.csv", "pareto_walking.csv", "pareto_running.csv",
             *sorted(str(p.relative_to(out)) for p in (out / "designs").glob("*.yaml")))
    assert len(files) > 3
    before = {f: (out / f).read_text() for f in files}         # the designs: rest/tendon lengths sized at 150 cm
    trials = pd.read_parquet(out / "trials.parquet")
    meta = report_from_run_dir(out, make_figures=False)
    assert meta["reproduction"]["n_failing"] == 0 and meta["reproduction"]["n_designs"] > 0
    assert {f: (out / f).read_text() for f in before} == before
    assert meta["sweep"]["height_m"] == pytest.approx(1.5)
    pd.testing.assert_frame_equal(pd.read_parquet(out / "trials.parquet"), trials)
    assert "1.50–1.50" in (out / "report.md").read_text()


@pytest.mark.slow
def test_velocities_grow_with_height(sweep):
    """Same gait, longer limbs: the recommended design's peak velocities grow with body height."""
    table = pd.read_csv(sweep[0] / "sweep.csv")
    for col in ("walking_velocity_mps", "running_velocity_mps"):
        assert np.all(np.diff(table[col]) > 0), table[col].tolist()


@pytest.mark.slow
def test_sweep_pareto_holds_each_heights_front(sweep):
    out = sweep[0]
    table = pd.read_csv(out / "sweep.csv")
    pareto = pd.read_csv(out / "sweep_pareto.csv")
    for _, r in table.iterrows():
        sub = pareto[pareto["height_cm"] == r["height_cm"]]
        assert len(sub) == r["pareto_both"]
        assert int(r["recommended_trial"]) in set(sub["number"])


@pytest.mark.slow
def test_the_fixed_design_is_the_middle_heights_recommended_one(sweep):
    out = sweep[0]
    summary = json.loads((out / "sweep.json").read_text())
    fixed = summary["fixed_design"]
    assert "170 cm" in fixed["label"]
    table = pd.read_csv(out / "sweep.csv").set_index("height_cm")
    d = Design.from_yaml(out / "fixed_design.yaml")
    from exodesign.geometry import MUSCLE_NAMES
    assert np.allclose(d.rest_lengths, [table.loc[170, f"rest_length_m.{m}"] for m in MUSCLE_NAMES])
    # sized at 170 cm with every limit reached: a taller wearer fails at once
    assert fixed["feasible_range_m"][1] == pytest.approx(1.70)
    assert fixed["fails_above"]["height_m"] == pytest.approx(1.71)
    csv = pd.read_csv(out / "fixed_design.csv")
    assert len(csv) == 41 and csv.loc[csv["height_cm"] > 170.5, "feasible"].eq(False).all()


@pytest.mark.slow
def test_a_second_run_reuses_the_height_folders(sweep, study_file, tmp_path):
    out = tmp_path / "copy"                          # the shared sweep folder stays as it is
    shutil.copytree(sweep[0], out)
    before = {h: (out / h / "study.journal").stat().st_mtime_ns for h in ("h150", "h170", "h190")}
    lines = []
    run_sweep(study_file, "150:190:20", out, trials=30, log=lines.append, figures=False, sizes=False)
    assert sum("reusing" in s for s in lines) == 3
    assert before == {h: (out / h / "study.journal").stat().st_mtime_ns for h in ("h150", "h170", "h190")}
    table = pd.read_csv(out / "sweep.csv")
    assert (table["status"] == "reused").all()


@pytest.mark.slow
def test_a_folder_of_another_mass_rule_is_refused(sweep, study_file):
    with pytest.raises(InputError, match=r"h150: --out: holds a run of another"):
        run_sweep(study_file, "150", sweep[0], trials=30, mass="bmi", figures=False, sizes=False)


@pytest.mark.slow
def test_a_larger_budget_resumes(study_file, tmp_path):
    out = tmp_path / "resume"
    run_sweep(study_file, "160", out, trials=20, figures=False, sizes=False)
    lines = []
    run_sweep(study_file, "160", out, trials=30, figures=False, sizes=False, log=lines.append)
    assert any("resuming" in s for s in lines)
    assert json.loads((out / "h160" / "metadata.json").read_text())["n_trials"] == 30


@pytest.mark.slow
def test_binned_mode_skips_heights_without_subjects(study_file, tmp_path, tiny_problem):
    out = tmp_path / "binned"
    lines = []
    run_sweep(study_file, "100,175", out, trials=20, mode="binned", figures=False, log=lines.append)
    table = pd.read_csv(out / "sweep.csv")
    assert table.loc[table["height_cm"] == 100, "status"].item() == "skipped"
    assert not (out / "h100").exists()
    r175 = table[table["height_cm"] == 175].iloc[0]
    assert r175["status"] == "optimized"
    # the bin of 175 cm with neighbour 100 cm: [137.5, 212.5) holds every tiny subject
    for g, gd in tiny_problem.gaits.items():
        assert r175[f"n_subjects.{g}"] == gd.gaitset.n_subjects
    # its report rebuilt from the folder: the same subjects (the bin), every design reproduces
    from exodesign.runs import report_from_run_dir

    files = ["pareto_both.csv", *sorted(str(p.relative_to(out / "h175")) for p in (out / "h175" / "designs").glob("*.yaml"))]
    before = {f: (out / "h175" / f).read_text() for f in files}
    meta = report_from_run_dir(out / "h175", make_figures=False)
    assert meta["reproduction"]["n_failing"] == 0 and meta["sweep"]["bin_closed"] is True
    assert {f: (out / "h175" / f).read_text() for f in files} == before


@pytest.mark.slow
def test_heights_in_metres_and_the_base_design(study_file, tmp_path):
    out = run_sweep(study_file, [1.6, 1.8], tmp_path / "m", trials=20, design="base", figures=False, sizes=False)
    summary = json.loads((out / "sweep.json").read_text())
    assert summary["heights_m"] == [1.6, 1.8]
    assert "base design" in summary["fixed_design"]["label"]
    assert (out / "h160").is_dir() and (out / "h180").is_dir()


@pytest.mark.parametrize("text, cm", [("150:200:5", list(range(150, 201, 5))), ("150:160:3", [150, 153, 156, 159]),
                                      ("170", [170]), ("150, 165.5,180", [150, 165.5, 180]), ("180,150", [150, 180])])
def test_parse_heights(text, cm):
    assert np.allclose(parse_heights(text), np.array(cm) / 100)


@pytest.mark.parametrize("text, msg", [("", "empty"), ("150:200", "start:stop:step"), ("150:200:0", "step must be > 0"),
                                       ("200:150:5", "below start"), ("abc", "not numbers"), ("150,150", "repeats"),
                                       ("30:60:10", "outside"), ("150:200:0.1", "at most"),
                                       ("1.70:1.80:0.05", "metres given?"), ("170,,180", "empty item")])
def test_bad_heights_name_the_file_and_the_option(text, msg, study_file, tmp_path):
    with pytest.raises(InputError) as e:
        run_sweep(study_file, text, tmp_path / "bad", figures=False, sizes=False)
    assert msg in str(e.value) and "--heights" in str(e.value) and str(study_file) in str(e.value)
    assert "\n" not in str(e.value)
    assert not (tmp_path / "bad").exists()


@pytest.mark.parametrize("kw, field", [({"mode": "bins"}, "--mode"), ({"mass": "heavy"}, "--mass"),
                                       ({"trials": 0}, "--trials"), ({"design": "nope.yaml"}, "--design"),
                                       ({"jobs": 0}, "--jobs")])
def test_bad_options_are_input_errors(kw, field, study_file, tmp_path):
    with pytest.raises(InputError, match=field):
        run_sweep(study_file, "170", tmp_path / "bad", figures=False, sizes=False, **kw)


def test_a_bad_study_file_is_an_input_error(tmp_path):
    bad = tmp_path / "bad.yaml"
    bad.write_text(yaml.safe_dump({"format": "exodesign-study/1", "name": "x"}))
    with pytest.raises(InputError, match="bad.yaml: design_space"):
        run_sweep(bad, "170", tmp_path / "out")


def test_height_labels():
    assert height_label(1.5) == "h150" and height_label(1.525) == "h152.5" and height_label(1.999) == "h199.9"


@pytest.mark.slow
def test_two_jobs_give_the_same_runs_as_one(study_file, tmp_path):
    one = run_sweep(study_file, "155,185", tmp_path / "one", trials=20, figures=False, sizes=False)
    two = run_sweep(study_file, "155,185", tmp_path / "two", trials=20, figures=False, sizes=False, jobs=2)
    a, b = pd.read_csv(one / "sweep.csv"), pd.read_csv(two / "sweep.csv")
    cols = [c for c in a.columns if c.startswith(("rest_length_m.", "hypervolume", "recommended_trial"))]
    pd.testing.assert_frame_equal(a[cols], b[cols])


@pytest.mark.slow
def test_a_design_file_as_the_fixed_design(sweep, study_file, tmp_path):
    path = sweep[0] / "fixed_design.yaml"
    out = run_sweep(study_file, "165,175", tmp_path / "f", trials=20, design=path, figures=False, sizes=False)
    fixed = json.loads((out / "sweep.json").read_text())["fixed_design"]
    assert str(path) in fixed["label"]
    assert np.allclose(Design.from_yaml(out / "fixed_design.yaml").rest_lengths, Design.from_yaml(path).rest_lengths)


def test_a_malformed_design_file_fails_before_any_optimisation(study_file, tmp_path):
    bad = tmp_path / "bad_design.yaml"
    bad.write_text("format: exodesign-design/1\nmuscles: 3\n")
    with pytest.raises(InputError, match="bad_design.yaml"):
        run_sweep(study_file, "170", tmp_path / "out", design=bad)
    assert not (tmp_path / "out").exists()


def test_worker_errors_come_back_as_input_errors():
    from exodesign.errors import ExodesignError
    from exodesign.sweep import _raise_worker_error

    with pytest.raises(InputError, match=r"^a\.yaml: --out: busy$"):
        _raise_worker_error({"source": "a.yaml", "field": "--out", "problem": "busy"})
    with pytest.raises(ExodesignError, match="storage"):
        _raise_worker_error({"message": "storage x: changed"})
