"""``exodesign evaluate`` with the paper preset on a few subjects of the default population."""
from __future__ import annotations

import json
import re
import shlex

import numpy as np
import pandas as pd
import pytest

import exodesign
from exodesign.geometry import JOINTS, MUSCLE_JOINT, MUSCLE_NAMES, Design
from exodesign.presets import paper_design
from exodesign.reference import path_state

from .helpers import (KINEMATICS_COLUMNS, RUNNING, SUBJECTS, SUMMARY_COLUMNS, TABLE_FILES,
                      WALKING)

pytestmark = pytest.mark.fast

KEY = ["subject_id", "gait", "muscle"]
EXPECTED = {"walking": WALKING, "running": RUNNING}


def test_exit_code_stdout_and_files(default_run):
    r = default_run.proc
    assert r.returncode == 0
    assert r.stderr == ""
    lines = r.stdout.splitlines()
    assert lines[0].startswith("walking: 3 subjects;")
    assert lines[1].startswith("running: 2 subjects;")
    assert lines[-1] == f"wrote {default_run.out}"
    assert {p.name for p in default_run.out.iterdir()} == TABLE_FILES
    # nothing else next to the result folder (no temporary folders left)
    assert [p.name for p in default_run.out.parent.iterdir()] == [default_run.out.name]


def test_one_row_per_subject_gait_sample_muscle(default_run, population):
    k = default_run.table("kinematics")
    expected = sum(len(ids) * population.gait(g).n_samples * 6 for g, ids in EXPECTED.items())
    assert len(k) == expected
    assert not k.duplicated(["subject_id", "gait", "sample", "muscle"]).any()
    for g, ids in EXPECTED.items():
        T = population.gait(g).n_samples
        sub = k[k.gait == g]
        assert list(dict.fromkeys(sub.subject_id)) == ids           # population order kept
        counts = sub.groupby(["subject_id", "muscle_number"]).size()
        assert (counts == T).all() and len(counts) == 6 * len(ids)
        assert sorted(sub["sample"].unique()) == list(range(T))


def test_documented_columns_and_units(default_run, population):
    k = default_run.table("kinematics")
    assert list(k.columns) == KINEMATICS_COLUMNS
    for c in KINEMATICS_COLUMNS[7:] + ["phase_percent"]:
        assert pd.api.types.is_float_dtype(k[c]), c
    assert set(k.gait) == {"walking", "running"}
    # muscle names, the paper's numbers and the spanned joints agree
    pairs = k[["muscle", "muscle_number", "joint"]].drop_duplicates().astype(str)
    assert sorted(map(tuple, pairs.to_numpy())) == sorted(
        (m, str(i + 1), JOINTS[MUSCLE_JOINT[i]]) for i, m in enumerate(MUSCLE_NAMES))
    # phase in percent over one closed cycle
    phase = 100.0 * np.asarray(population.gait("walking").phase)
    np.testing.assert_array_equal(k.loc[k.gait == "walking"].groupby("sample").phase_percent.first(), phase)
    assert k.phase_percent.min() == 0.0 and k.phase_percent.max() == 100.0
    # plausible magnitudes for the units in the names: metres, degrees, m/s
    assert k.path_length_m.between(0.1, 1.0).all()
    assert k.muscle_length_m.between(0.1, 0.7).all()
    assert k.moment_arm_m.abs().max() < 0.2
    assert k.velocity_mps.abs().max() < 3.0
    assert 30 < k.joint_angle_deg.max() < 130 and -60 < k.joint_angle_deg.min() < 0
    assert k.length_change.abs().max() < 0.5


def test_contraction_is_minus_length_change_exactly(default_run):
    k = default_run.table("kinematics")
    np.testing.assert_array_equal(k.contraction.to_numpy(), -k.length_change.to_numpy())


def test_muscle_length_is_path_minus_tendon(default_run):
    k = default_run.table("kinematics")
    s = default_run.table("summary")
    m = k.merge(s[KEY + ["tendon_length_m", "rest_length_m"]], on=KEY, how="left", validate="many_to_one")
    assert m.tendon_length_m.notna().all()
    np.testing.assert_array_equal(m.muscle_length_m, m.path_length_m - m.tendon_length_m)
    np.testing.assert_array_equal(m.length_change, (m.muscle_length_m - m.rest_length_m) / m.rest_length_m)
    # rest lengths are the preset's; tendons from the standing pose: non-negative
    rest = s.groupby("muscle_number").rest_length_m.unique()
    assert [float(v[0]) for v in rest] == list(paper_design().rest_lengths)
    assert (s.tendon_length_m >= 0).all()


@pytest.mark.parametrize("stem", ["kinematics", "summary"])
def test_parquet_and_csv_agree(default_run, stem):
    p = default_run.table(stem, "parquet")
    c = default_run.table(stem, "csv")
    assert list(p.columns) == list(c.columns)
    assert len(p) == len(c)
    for col in p.columns:
        if pd.api.types.is_float_dtype(p[col]):
            np.testing.assert_allclose(c[col].to_numpy(), p[col].to_numpy(), rtol=1e-15, atol=0, err_msg=col)
        elif pd.api.types.is_bool_dtype(p[col]) or pd.api.types.is_integer_dtype(p[col]):
            np.testing.assert_array_equal(c[col].to_numpy(), p[col].to_numpy(), err_msg=col)
        else:
            assert list(c[col].astype(str)) == list(p[col].astype(str)), col


def test_csv_is_written_with_17_digits(default_run):
    # %.17g round-trips every double: the CSV values are bit-identical to the parquet ones
    p = default_run.table("kinematics", "parquet")
    c = default_run.table("kinematics", "csv")
    for col in ("path_length_m", "velocity_mps", "length_change"):
        assert np.array_equal(c[col].to_numpy(), p[col].to_numpy()), col


def test_summary_peaks_equal_the_per_sample_extremes(default_run):
    k = default_run.table("kinematics")
    s = default_run.table("summary").set_index(KEY)
    assert list(default_run.table("summary").columns) == SUMMARY_COLUMNS
    g = k.groupby(KEY, observed=True)
    recomputed = pd.DataFrame({
        "muscle_length_min_m": g.muscle_length_m.min(),
        "muscle_length_max_m": g.muscle_length_m.max(),
        "max_contraction": g.contraction.max(),
        "max_stretch": g.length_change.max(),
        "max_shortening_velocity_mps": (-g.velocity_mps.min()).clip(lower=0.0),
        "max_lengthening_velocity_mps": g.velocity_mps.max().clip(lower=0.0),
        "max_abs_velocity_mps": k.assign(a=k.velocity_mps.abs()).groupby(KEY, observed=True).a.max(),
    })
    idx = k.assign(a=k.velocity_mps.abs()).groupby(KEY, observed=True).a.idxmax()
    recomputed["phase_of_max_abs_velocity_percent"] = k.loc[idx.to_numpy(), "phase_percent"].to_numpy()
    assert len(recomputed) == len(s) == 6 * (len(WALKING) + len(RUNNING))
    s = s.loc[recomputed.index]
    for col in recomputed.columns:
        np.testing.assert_allclose(s[col].to_numpy(), recomputed[col].to_numpy(), rtol=1e-14, atol=1e-16,
                                   err_msg=col)


def test_summary_limits_and_subject_data(default_run, population):
    from exodesign.actuators import get_size

    s = default_run.table("summary")
    size = get_size("20mm")   # every muscle of the preset
    assert (s.contraction_limit == size.max_contraction).all()
    assert (s.stretch_limit == size.max_stretch).all()
    np.testing.assert_array_equal(
        s.within_limits,
        (s.max_contraction <= s.contraction_limit) & (s.max_stretch <= s.stretch_limit) & (s.tendon_length_m >= 0))
    for g, ids in EXPECTED.items():
        gs = population.gait(g).select(subject_ids=ids)
        sub = s[s.gait == g].drop_duplicates("subject_id")
        assert list(sub.subject_id) == ids
        np.testing.assert_array_equal(sub.height_m, gs.height_m)
        np.testing.assert_array_equal(sub.duration_s, gs.duration_s)


def test_population_summary(default_run):
    s = default_run.table("summary")
    p = pd.read_csv(default_run.out / "population_summary.csv")
    assert len(p) == 12    # 2 gaits × 6 muscles
    cols = ["max_contraction", "max_stretch", "max_shortening_velocity_mps",
            "max_lengthening_velocity_mps", "max_abs_velocity_mps"]
    g = s.groupby(["gait", "muscle_number"])[cols]
    p = p.set_index(["gait", "muscle_number"]).loc[g.mean().index]
    for c in cols:
        np.testing.assert_allclose(p[f"{c}_mean"], g.mean()[c], rtol=1e-14, err_msg=c)
        np.testing.assert_allclose(p[f"{c}_sd"], g.std(ddof=1)[c], rtol=1e-12, err_msg=c)
    assert list(p.n_subjects) == [3 if gait == "walking" else 2 for gait, _ in p.index]


def test_values_match_the_point_by_point_reference(default_run, population):
    """Path lengths, velocities, tendons and joint angles against exodesign.reference
    (rotation matrices, point by point): checks the subject ↔ row alignment as well."""
    design = paper_design()
    k = default_run.table("kinematics")
    s = default_run.table("summary")
    for g, ids in EXPECTED.items():
        gs = population.gait(g)
        for sid in ids:
            i = gs.subject_ids.index(sid)
            h = float(gs.height_m[i])
            rows = k[(k.gait == g) & (k.subject_id == sid)]
            L = rows.pivot(index="sample", columns="muscle_number", values="path_length_m").to_numpy()
            V = rows.pivot(index="sample", columns="muscle_number", values="velocity_mps").to_numpy()
            A = rows.pivot(index="sample", columns="muscle_number", values="joint_angle_deg").to_numpy()
            np.testing.assert_allclose(A, np.degrees(gs.angles[i][:, MUSCLE_JOINT]), rtol=1e-15, atol=1e-12)
            for t in (0, 17, 40, 63, 86, gs.n_samples - 1):
                L_ref, V_ref = path_state(design, h, gs.angles[i, t], gs.rates[i, t])
                np.testing.assert_allclose(L[t], L_ref, rtol=0, atol=1e-12)
                np.testing.assert_allclose(V[t], V_ref, rtol=0, atol=1e-12)
            L0, _ = path_state(design, h, np.zeros(3))
            tendon = s[(s.gait == g) & (s.subject_id == sid)].sort_values("muscle_number").tendon_length_m
            np.testing.assert_allclose(tendon, L0 - design.rest_lengths, rtol=0, atol=1e-12)


def test_velocity_is_the_time_derivative_of_muscle_length(default_run, population):
    """velocity_mps = dl/dt in m/s: periodic central differences over the cycle duration, and
    velocity = −moment_arm · dθ/dt exactly."""
    k = default_run.table("kinematics")
    for g, ids in EXPECTED.items():
        gs = population.gait(g)
        for sid in ids:
            i = gs.subject_ids.index(sid)
            rows = k[(k.gait == g) & (k.subject_id == sid)]
            l = rows.pivot(index="sample", columns="muscle_number", values="muscle_length_m").to_numpy()
            v = rows.pivot(index="sample", columns="muscle_number", values="velocity_mps").to_numpy()
            r = rows.pivot(index="sample", columns="muscle_number", values="moment_arm_m").to_numpy()
            dt = gs.duration_s[i] / (gs.n_samples - 1)
            m = l[:-1]                                            # closed cycle: last == first
            fd = (np.roll(m, -1, axis=0) - np.roll(m, 1, axis=0)) / (2 * dt)
            assert (np.abs(fd - v[:-1]).max(axis=0) < 0.08 * np.abs(v).max(axis=0)).all(), (g, sid)
            np.testing.assert_allclose(v, -r * gs.rates[i][:, MUSCLE_JOINT], rtol=1e-12, atol=1e-15)


def test_design_yaml_is_the_paper_preset(default_run):
    assert Design.from_yaml(default_run.out / "design.yaml") == paper_design()


def test_metadata(default_run, population):
    meta = json.loads((default_run.out / "metadata.json").read_text())
    assert meta["design"] == "paper"
    assert set(meta["files"]) | {"metadata.json"} == {p.name for p in default_run.out.iterdir()}
    assert meta["muscles"] == list(MUSCLE_NAMES)
    assert meta["versions"]["exodesign"] == exodesign.__version__
    for g, ids in EXPECTED.items():
        m = meta["gaits"][g]
        assert m["n_subjects"] == len(ids)
        assert m["n_samples"] == population.gait(g).n_samples
        assert sum(m["duration_source_counts"].values()) == len(ids)
    assert meta["gaits"]["walking"]["datasets"] == ["lencioni-walking", "wbds-walking"]
    assert meta["gaits"]["running"]["datasets"] == ["fukuchi-running"]
    s = default_run.table("summary")
    for g in EXPECTED:
        assert meta["gaits"][g]["within_limits_all"] == bool(s[s.gait == g].within_limits.all())
    # the command that made the folder, re-runnable as recorded
    argv = shlex.split(meta["command"])
    assert argv[:2] == ["exodesign", "evaluate"]
    assert argv[argv.index("--subjects") + 1] == SUBJECTS
    assert argv[argv.index("--out") + 1] == str(default_run.out)
    assert "--no-figures" in argv


def test_readme_documents_every_column(default_run):
    text = (default_run.out / "README.md").read_text()
    for col in KINEMATICS_COLUMNS:
        assert col in text, col
    for f in TABLE_FILES - {"README.md"}:
        assert f"`{f}`" in text, f


def test_stdout_reports_the_worst_peaks(default_run):
    s = default_run.table("summary")
    for line in default_run.proc.stdout.splitlines()[:2]:
        g = line.split(":")[0]
        worst = s[s.gait == g].groupby("muscle_number")[["max_contraction", "max_stretch",
                                                          "max_abs_velocity_mps"]].max()
        kappa = re.search(r"contraction ([-\d. %]+);", line).group(1).split()
        assert kappa == [f"{100 * v:.1f}%" for v in worst.max_contraction]
        speed = re.search(r"\|v\| ([-\d. ]+) m/s", line).group(1).split()
        assert speed == [f"{v:.2f}" for v in worst.max_abs_velocity_mps]
