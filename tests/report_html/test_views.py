"""What report.html shows, computed (exodesign.optimize.views), and the static figures beside it."""
from __future__ import annotations

import json

import numpy as np
import pandas as pd
import pytest

from exodesign.actuators import get_size
from exodesign.geometry import Design
from exodesign.kinematics import design_tendon_lengths
from exodesign.optimize import pareto as P
from exodesign.optimize.pareto import hypervolume_history
from exodesign.optimize.views import design_views, split_path, stick_pose

pytestmark = pytest.mark.fast


@pytest.fixture(scope="module")
def views(run):
    both = pd.read_csv(run.folder / "pareto_both.csv")
    n = int(both["number"].iloc[0])
    designs = {n: Design.from_yaml(run.folder / "designs" / f"both_{n}.yaml"),
               "recommended": Design.from_yaml(run.folder / "designs" / "recommended.yaml")}
    rng = tuple(run.meta["recommended"]["height_range_m"])
    return design_views(run.problem, designs, height_ranges={"recommended": rng}), designs


def _length(xy):
    return float(np.hypot(*np.diff(np.asarray(xy), axis=0).T).sum())


def test_stick_frames_agree_with_the_kinematics(views):
    """Each frame's muscle part is l0·(1 + ε) long and the tendon part l* long: the drawing and the
    length change the page colours it by come from the same model."""
    v, designs = views
    for key, d in designs.items():
        tendons = design_tendon_lengths(d, v["height_m"])
        for g, st in v["designs"][key]["stick"].items():
            assert len(st["muscle"]) == len(v["frame_phase"][g]) == st["length_change"].shape[0]
            for f in range(0, len(st["muscle"]), 7):
                for m in range(6):
                    l0 = d.muscles[m].rest_length
                    assert _length(st["muscle"][f][m]) == pytest.approx(l0 * (1 + st["length_change"][f, m]), abs=1e-9)
                    assert _length(st["tendon"][f][m]) == pytest.approx(max(tendons[m], 0.0), abs=1e-9)
                    np.testing.assert_allclose(st["muscle"][f][m][0], st["points"][f][m][0])
                    np.testing.assert_allclose(st["tendon"][f][m][-1], st["points"][f][m][-1])


def test_stick_pose_and_split_path():
    xy = np.array([[0.0, 0.0], [0.0, -0.3], [0.4, -0.3]])
    mu, te = split_path(xy, 0.1)
    np.testing.assert_allclose(mu, [[0, 0], [0, -0.3], [0.3, -0.3]])
    np.testing.assert_allclose(te, [[0.3, -0.3], [0.4, -0.3]])
    from exodesign.presets import paper_design

    d = paper_design()
    p = stick_pose(d, 1.75, [0.0, 0.0, 0.0], design_tendon_lengths(d, 1.75))
    assert p["hip"].tolist() == [0.0, 0.0] and p["knee"][1] < 0 > p["ankle"][1] > p["heel"][1]
    assert p["toe"][0] > p["ankle"][0] > p["heel"][0]                 # standing: the foot points forward


def test_curves_limits_fit_and_margins(views, run):
    v, designs = views
    rec = v["designs"]["recommended"]
    for g, c in rec["curves"].items():
        for q in ("length_change", "velocity"):
            band = c[q]
            assert band["mean"].shape == (len(v["phase"][g]), 6)
            assert (band["low"] <= band["mean"] + 1e-12).all() and (band["mean"] <= band["high"] + 1e-12).all()
    # the catalogue's limit of each muscle's size, and that less the study's margin
    catalogue = np.array([get_size(m.size).max_contraction
                          for m in Design.from_yaml(run.folder / "designs" / "recommended.yaml").muscles])
    np.testing.assert_allclose(rec["limits"]["max_contraction"], catalogue)
    np.testing.assert_allclose(rec["limits"]["sizing_contraction"], catalogue - run.study.margins.contraction_points / 100)
    # the fit of the recommended design over its size's wearers is the report's verdict
    verdict = run.meta["verdict"]["search"]
    assert rec["fit_counts"]["searched"] == [verdict["fits"], verdict["of"]]
    assert rec["fit_counts"]["outside_range"] == verdict["outside_range"]
    margins = pd.read_csv(run.folder / "margins.csv")
    np.testing.assert_allclose([m["contraction_margin"] for m in rec["margins"]], margins["contraction_margin"], atol=1e-12)
    # per wearer: a wearer fits when its smallest margin is ≥ 0 (tendons ≥ 0 as well)
    for g, f in rec["fit"].items():
        for fits, worst in zip(f["fits"], f["worst_margin"]):
            if fits:
                assert worst >= 0


def test_the_worst_wearers_curves_reach_the_margins_worst_values(views):
    """The curves drawn for the wearers who contract and stretch each muscle most peak at the
    worst values its margins are computed from (the same wearers, the same evaluation)."""
    v, _ = views
    for key, d in v["designs"].items():
        kc = np.array([m["max_contraction"] for m in d["margins"]])
        ks = np.array([m["max_stretch"] for m in d["margins"]])
        worst_c = np.zeros(6)
        worst_s = np.full(6, -np.inf)
        for g, c in d["curves"].items():
            w = c["worst"]
            assert w["contraction"].shape == (len(v["phase"][g]), 6) and len(w["stretch_subject"]) == 6
            worst_c = np.maximum(worst_c, -w["contraction"].min(axis=0))
            worst_s = np.maximum(worst_s, w["stretch"].max(axis=0))
        np.testing.assert_allclose(worst_c, kc, rtol=0, atol=1e-12, err_msg=str(key))
        np.testing.assert_allclose(worst_s, ks, rtol=0, atol=1e-12, err_msg=str(key))


def test_hypervolume_history_ends_at_the_reported_hypervolume(run):
    t = pd.read_parquet(run.folder / "trials.parquet")
    hv = json.loads((run.folder / "hypervolume.json").read_text())
    for name, rec in hv.items():
        h = hypervolume_history(t, rec["objectives"])
        assert list(h["generation"]) == sorted(t["generation"].unique())
        assert h["n_trials"].iloc[-1] == len(t) and h["n_feasible"].iloc[-1] == int(t["feasible"].sum())
        assert (np.diff(h["hypervolume"]) >= -1e-15).all()              # a front only grows
        assert h["hypervolume"].iloc[-1] == pytest.approx(rec["hypervolume"], rel=1e-12)
        assert h["n_front"].iloc[-1] == rec["n_points"]
    # without generations: blocks of trial numbers
    h = hypervolume_history(t.drop(columns="generation"), hv["both"]["objectives"], block=20)
    assert len(h) == 4 and h["hypervolume"].iloc[-1] == pytest.approx(hv["both"]["hypervolume"], rel=1e-12)


def test_static_figures_and_report_md(run):
    figs = {p.name for p in (run.folder / "figures").iterdir()}
    for stem in ("pareto_front", "convergence"):
        assert f"{stem}.png" in figs and f"figures/{stem}.png" in run.meta["files"], stem
    text = run.text()
    assert "report.html" in text and "report.html" in run.meta["files"]
    sets = {n: sorted(pd.read_csv(run.folder / f"pareto_{n}.csv")["number"]) for n in ("walking", "running", "both")}
    identical = sets["walking"] == sets["running"] == sets["both"]
    assert identical                                   # the tiny run's three sets are the same designs
    section = text.split("## Pareto sets")[1].split("### Hypervolume")[0]
    assert "### `walking`, `running`, `both`: identical" in section
    assert section.count("\n| trial |") == 1 and "### `running`:" not in section     # one table, said once


def test_identical_sets_said_once_only_when_identical(run):
    from dataclasses import replace

    from exodesign.report.optimize_report import identical_sets

    t = pd.read_parquet(run.folder / "trials.parquet")
    sets = P.pareto_sets(t, run.problem.objective_names)
    assert identical_sets(sets)
    fewer = {**sets, "walking": replace(sets["walking"], trials=sets["walking"].trials.iloc[1:])}
    assert not identical_sets(fewer)
    assert not identical_sets({"both": sets["both"]})


def test_length_change_figure_draws_the_limits(run):
    import matplotlib

    matplotlib.use("Agg")
    from exodesign.evaluation import evaluate_design
    from exodesign.report.figures import joint_and_length_change

    d = Design.from_yaml(run.folder / "designs" / "recommended.yaml")
    gs = next(iter(run.problem.gaits.values())).gaitset
    r = evaluate_design(d, gs).gaits[gs.gait]
    fig = joint_and_length_change(r.kinematics, r.gait, gs.gait, limits=(np.full(6, 0.25), np.full(6, 0.04)))
    ys = {round(float(line.get_ydata()[0]), 6) for ax in fig.axes for line in ax.get_lines()
          if len(set(np.atleast_1d(line.get_ydata()))) == 1}
    assert {-25.0, 4.0} <= ys
    import matplotlib.pyplot as plt

    plt.close(fig)
