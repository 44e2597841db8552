"""One answer in every file of a run folder: the built design (``designs/recommended.yaml``) has
the same attachment coordinates, rest lengths, objectives, fit share and wearer counts in
report.md, metadata.json, pareto_*.csv, sizes.csv and report.html, each to the precision the file
prints; its search trial is named as the source, never as the design to build."""
from __future__ import annotations

import csv
import html as _html
import json
import re
import warnings

import numpy as np
import pytest
import yaml

from exodesign.files import jsonable
from exodesign.geometry import MUSCLE_NAMES, Design
from exodesign.optimize.pareto import OBJECTIVE_COLUMNS
from exodesign.optimize.setup import build_problem
from exodesign.report.html_page import page_blocks, rounded
from exodesign.report.markdown import DISPLAY, objective_text
from exodesign.runs import report_run
from exodesign.sizes import DEFAULT_HEIGHTS_M
from exodesign.study import study_from_dict

from .helpers import STUDY, fill

pytestmark = pytest.mark.fast

#: Polished knee point, fit draws, held-out wearers, and a walker shorter than the size chart's
#: lowest height (wbds s40: 1.47 m; the tendon range widened to 0.6 m for his tibialis anterior).
ONE = {**STUDY, "name": "tiny_one_answer",
       "population": {"subjects": ["wbds-walk-s0[1-6]", "wbds-walk-s40", "fukuchi-run-g01s0[1-6]"]},
       "design_space": {**STUDY["design_space"], "tendon_length_m": [0.0, 0.6]},
       "robustness": {"draws": 16, "attachment_mm": 1.0, "pelvic_tilt_deg": 0.0, "segment_scale_sd": 0.0,
                      "share": 0.9},
       "holdout": {"share": 0.2, "seed": 2},
       "optimizer": {**STUDY["optimizer"], "trials": 200, "polish": "recommended", "polish_evaluations": 40}}


@pytest.fixture(scope="module")
def one(tmp_path_factory):
    """A whole run folder (200 trials, polished, charted, figures and report.html: ~15 s, hence each
    test that reads it is slow): (folder, problem, metadata.json as read, the metadata returned)."""
    study = study_from_dict(ONE)
    problem = build_problem(study, ".")
    folder = tmp_path_factory.mktemp("one") / "run"
    folder.mkdir()
    ostudy, _ = fill(problem, 200, seed=3, name=ONE["name"])
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        returned = report_run(folder, study, problem, ostudy, seed=3, status="completed")
    return folder, problem, json.loads((folder / "metadata.json").read_text()), returned


def _rows(path):
    with open(path, newline="") as f:
        return list(csv.DictReader(f))


def _table_after(text: str, anchor: str) -> list[list[str]]:
    """The cells of the first Markdown table after ``anchor`` (header and separator left out)."""
    lines = text[text.index(anchor):].splitlines()
    start = next(i for i, line in enumerate(lines) if line.startswith("| "))
    out = []
    for line in lines[start + 2:]:
        if not line.startswith("|"):
            break
        out.append([c.strip() for c in line.strip().strip("|").split("|")])
    return out


def _mm(cell: str) -> float:
    return float(cell) / 1000.0


def _printed(objective: str, cell: str) -> float:
    """An objective as report.md prints it (``objective_with_unit``) back in stored units."""
    return float(cell) * (1e-6 if objective == "volume" else 1.0)


def _half_digit(objective: str) -> float:
    """Half the last printed digit of an objective (stored units), and a hair for the float's rounding."""
    digits = 1 if objective == "volume" else (4 if objective.endswith("_velocity") else 3)
    return 0.5 * 10.0 ** -digits * (1e-6 if objective == "volume" else 1.0) * (1 + 1e-9)


@pytest.mark.slow
def test_the_fixture_exercises_what_it_is_for(one):
    _, _, meta, _ = one
    b = meta["built_design"]
    assert b["polished"] and b["size"] is not None, "the fixture should build a polished design of a chart size"
    assert b["fit_draws"] is not None and b["wearers"]["held_out"] is not None


@pytest.mark.slow
def test_design_file_and_metadata_are_one_design(one):
    folder, problem, meta, _ = one
    b, rec = meta["built_design"], meta["recommended"]
    d = Design.from_yaml(folder / "designs" / "recommended.yaml")
    assert b["design_file"] == rec["design_file"] == "designs/recommended.yaml"
    assert (b["trial"], b["polished"], b["source"], b["size"]) == (rec["trial"], rec["polished"], rec["geometry"],
                                                                   rec["size"])
    assert b["height_range_m"] == rec["height_range_m"] and b["tendon"] == d.tendon
    for m in d.muscles:
        mb = b["muscles"][m.name]
        assert mb["rest_length_m"] == m.rest_length and mb["size"] == m.size
        assert mb["standing_length_change"] == (m.standing_length_change if d.tendon == "standing" else None)
        assert [(p["segment"], p["along_m"], p["offset_m"]) for p in mb["points"]] == \
            [(p.segment, p.along, p.offset) for p in m.points]
    # the built geometry's design vector gives the file's attachments
    x = np.array([b["x_m"][n] for n in problem.space.names])
    again = problem.space.to_design(x, sizes=[m.size for m in d.muscles], rest_length=d.rest_lengths)
    for m, n in zip(d.muscles, again.muscles):
        for p, q in zip(m.points, n.points):
            assert (p.along, p.offset) == pytest.approx((q.along, q.offset), abs=1e-12)
    # the verdict's fit draws are the built design's
    fd = meta["verdict"]["fit_draws"]
    assert b["fit_draws"]["min_share"] == fd["min_share"] and b["fit_draws"]["all_within_share"] == fd["all_within_share"]


@pytest.mark.slow
def test_sizes_csv_row_is_the_built_design(one):
    folder, problem, meta, _ = one
    b = meta["built_design"]
    d = Design.from_yaml(folder / "designs" / "recommended.yaml")
    row = next(r for r in _rows(folder / "sizes.csv") if int(r["size"]) == b["size"])
    assert row["candidate"] == b["source"]
    assert [float(row["height_min_cm"]) / 100, float(row["height_max_cm"]) / 100] == pytest.approx(b["height_range_m"],
                                                                                                  abs=1e-12)
    for m in d.muscles:                                  # 17 significant digits: the file's floats
        assert float(row[f"rest_length_m.{m.name}"]) == m.rest_length
        assert row[f"size.{m.name}"] == m.size
    for o in problem.objective_names:
        assert float(row[OBJECTIVE_COLUMNS[o]]) == b["objectives"][o]


@pytest.mark.slow
def test_pareto_csvs_name_the_source_trial_not_a_built_design(one):
    folder, problem, meta, _ = one
    b = meta["built_design"]
    members = {}
    for name in ("walking", "running", "both"):
        rows = _rows(folder / f"pareto_{name}.csv")
        assert rows and "recommended" not in rows[0]
        flagged = [r for r in rows if r["recommended_source"] == "True"]
        members[name] = {int(r["number"]) for r in rows}
        assert [int(r["number"]) for r in flagged] == ([b["trial"]] if b["trial"] in members[name] else [])
        for r in rows:
            assert r["built_design_file"] == ("designs/recommended.yaml" if r["recommended_source"] == "True" else "")
    assert b["trial"] in members["both"]
    # the source row holds the trial as searched: its own numbers, not the polished size's
    src = next(r for r in _rows(folder / "pareto_both.csv") if r["recommended_source"] == "True")
    polished = next(r for r in _rows(folder / "polished.csv") if int(r["trial"]) == b["trial"])
    for o in problem.objective_names:
        assert float(src[OBJECTIVE_COLUMNS[o]]) == pytest.approx(float(polished[f"{o}.start"]), rel=1e-12, abs=1e-15)


def _built_table(text: str, b: dict) -> list[list[str]]:
    lo, hi = (100 * h for h in b["height_range_m"])
    return _table_after(text, f"#### Size {b['size']} — {lo:.1f}–{hi:.1f} cm — `designs/recommended.yaml`")


@pytest.mark.slow
def test_report_md_prints_the_design_files_numbers(one):
    folder, problem, meta, _ = one
    b = meta["built_design"]
    text = (folder / "report.md").read_text()
    d = Design.from_yaml(folder / "designs" / "recommended.yaml")
    rows = _built_table(text, b)
    muscle, seen = None, []
    for r in rows:
        muscle = r[0] or muscle
        m = d.muscle(muscle)
        names = ["origin"] + [f"via{k}" for k in range(len(m.via))] + ["insertion"]
        p = m.points[names.index(r[1])]
        assert r[2] == p.segment
        assert _mm(r[3]) == pytest.approx(p.along, abs=0.5e-4 + 1e-12)          # printed to 0.1 mm
        assert _mm(r[4]) == pytest.approx(p.offset, abs=0.5e-4 + 1e-12)
        if r[0]:
            assert r[5] == m.size and _mm(r[6]) == pytest.approx(m.rest_length, abs=0.5e-4 + 1e-12)
            assert float(r[7].rstrip(" %")) / 100 == pytest.approx(m.standing_length_change, abs=0.5e-4 + 1e-12)
        seen.append((muscle, r[1]))
    assert seen == [(m.name, n) for m in d.muscles
                    for n in ["origin"] + [f"via{k}" for k in range(len(m.via))] + ["insertion"]]
    # the search trial is named as the source, with its own section
    assert f"search trial {b['trial']}, polished with COBYLA" in text
    assert f"### Its search trial as searched (trial {b['trial']}; not the built design)" in text
    assert "### The recommended geometry as searched" not in text
    # every chart size has its table, and the chart cites the built design's file for its size
    for r in _rows(folder / "sizes.csv"):
        assert f"#### Size {r['size']} — {float(r['height_min_cm']):.1f}–{float(r['height_max_cm']):.1f} cm" in text
    assert f"size {b['size']} `designs/recommended.yaml`" in text


@pytest.mark.slow
def test_report_md_objectives_fit_and_constraints_are_the_built_designs(one):
    folder, problem, meta, _ = one
    b = meta["built_design"]
    text = (folder / "report.md").read_text()
    build = text.split("## Build this")[1].split("## What was searched")[0]
    for o in problem.objective_names:
        m = re.search(rf"`{o}` \*\*([-+0-9.]+)", build)
        assert _printed(o, m.group(1)) == pytest.approx(b["objectives"][o], abs=_half_digit(o))
    # the objectives table: the built design beside its trial as searched
    table = {r[0].strip("`"): r for r in _table_after(text, "Objectives of the built design over the wearers")}
    trials = {int(r["number"]): r for r in _rows(folder / "pareto_both.csv")}
    for o in problem.objective_names:
        assert _printed(o, table[o][1].split()[0]) == pytest.approx(b["objectives"][o], abs=_half_digit(o))
        assert _printed(o, table[o][2].split()[0]) == pytest.approx(float(trials[b["trial"]][OBJECTIVE_COLUMNS[o]]),
                                                                    abs=_half_digit(o))
    fd = b["fit_draws"]
    assert f"in **{fd['all_within_share']:.1%}** of the {fd['n_draws']} fit draws" in build
    assert f"(the least-served wearer in {fd['min_share']:.1%};" in build
    # the constraint table's built-design column is the built design's constraint values
    head = next(line for line in text.split("## Constraints: which bind")[1].splitlines() if line.startswith("| constraint"))
    cols = [c.strip() for c in head.strip("|").split("|")]
    k = cols.index("built design (`designs/recommended.yaml`)")
    assert cols[k + 1] == f"trial {b['trial']} as searched"
    rows = _table_after(text, "## Constraints: which bind")
    assert len(rows) == len(problem.constraint_names)
    for r in rows:
        value = float(r[k].replace(" **binding**", "").replace("−", "-"))
        g = b["constraints"][r[0].strip("`")]
        assert value == pytest.approx(g, rel=1e-3, abs=1e-300)


def _size_of(height, sizes):
    return next((int(r["size"]) for r in sizes
                 if float(r["height_min_cm"]) / 100 - 1e-9 <= height <= float(r["height_max_cm"]) / 100 + 1e-9), 0)


@pytest.mark.slow
def test_wearer_counts_say_who_belongs_to_no_size(one):
    folder, problem, meta, _ = one
    b = meta["built_design"]
    sizes = _rows(folder / "sizes.csv")
    grid = meta["size_chart"]["heights_m"]
    lo, hi = b["height_range_m"]
    text = (folder / "report.md").read_text().split("## What was searched")[0]
    for who, sets in (("searched", {g: gd.gaitset for g, gd in problem.gaits.items()}), ("held_out", problem.holdout)):
        h = np.concatenate([np.asarray(gs.height_m, float) for gs in sets.values()])
        out = h[(h < lo - 1e-9) | (h > hi + 1e-9)]
        own = [_size_of(x, sizes) for x in out]
        none = out[np.array(own, int) == 0] if len(out) else out
        want = {"outside": len(out), "other_sizes": sum(1 for s in own if s), "no_size": len(none),
                "below_chart": int((none < grid[0] - 1e-9).sum()), "above_chart": int((none > grid[-1] + 1e-9).sum())}
        w = b["wearers"][who]
        assert {k: w[k] for k in want} == want, who
        assert w["in_chart_no_size"] == want["no_size"] - want["below_chart"] - want["above_chart"]
        if want["below_chart"]:
            assert f"{want['below_chart']} shorter than {100 * grid[0]:g} cm, the size chart's lowest height" in text
    walkers = [problem.gaits["walking"].gaitset] + ([problem.holdout["walking"]] if "walking" in problem.holdout else [])
    assert min(np.asarray(gs.height_m).min() for gs in walkers) < grid[0]      # the 1.47 m walker: no size
    assert "outside it belong to other sizes" not in text
    searched = b["wearers"]["searched"]
    if searched["outside"]:
        assert f"in its range ({searched['outside']} outside it: " in text


def _page(folder) -> tuple[dict, str]:
    page = (folder / "report.html").read_text()
    return page_blocks(page)["exo-data"], page


@pytest.mark.slow
def test_report_html_states_the_built_designs_numbers(one):
    folder, problem, meta, _ = one
    b = meta["built_design"]
    data, page = _page(folder)
    d = Design.from_yaml(folder / "designs" / "recommended.yaml")
    v = data["designs"]["recommended"]
    assert v["trial"] == b["trial"] and v["label"].startswith("recommended: built design")
    for k, o in enumerate(problem.objective_names):
        assert v["objective_values"][o] == b["objectives"][o]
        assert v["objectives"][k] == rounded(DISPLAY[o][0] * b["objectives"][o], 6)
    # the Pareto table's first row is the built design: its objectives, sizes, Σ rest length
    row = re.search(r"<tr data-key='recommended'[^>]*>(.*?)</tr>", page, re.S).group(1)
    cells = [_html.unescape(c) for c in re.findall(r"<td>(.*?)</td>", row)]
    n = len(problem.objective_names)
    assert cells[1:1 + n] == [objective_text(o, b["objectives"][o]) for o in problem.objective_names]
    sizes = [d.muscles[i].size for i, _ in problem.space.size_choices]
    assert cells[1 + n:1 + n + len(sizes)] == sizes
    assert cells[1 + n + len(sizes)] == f"{1000 * d.rest_lengths.sum():.0f}"
    # rest lengths per muscle in its margins table, to 0.1 mm
    margins = re.findall(r"<tr><td>(\w+)</td><td>[^<]*</td><td>([0-9.]+)</td>", v["margins_html"])
    assert [m for m, _ in margins] == list(MUSCLE_NAMES)
    for (name, mm), mu in zip(margins, d.muscles):
        assert mm == f"{1000 * mu.rest_length:.1f}"
    # the summary names the file and the built objectives
    summary = page.split("<header>")[1].split("</header>")[0]
    assert "designs/recommended.yaml" in summary and "href='#build'" in summary
    card = page.split("<section id='build'")[1].split("</section>")[0]
    assert "href='designs/recommended.yaml'" in card
    for o in problem.objective_names:
        assert f">{objective_text(o, b['objectives'][o])}</span></b>" in card
    # the fronts draw the built design's star (and the selection's circle) at its own objectives, and
    # ring its search trial where the search put it, each named as such
    trial = next(r for r in _rows(folder / "pareto_both.csv") if int(r["number"]) == b["trial"])
    at = {o: rounded(DISPLAY[o][0] * float(trial[OBJECTIVE_COLUMNS[o]]), 6) for o in problem.objective_names}
    own = {o: rounded(DISPLAY[o][0] * b["objectives"][o], 6) for o in problem.objective_names}
    assert v["front"] == [own[o] for o in problem.objective_names]
    fig = page_blocks(page)["exo-figures"]
    for f in fig["fronts"]:
        star = next(t for t in f["data"] if t.get("customdata") == ["recommended"])
        assert star["name"] == "built design (recommended.yaml)"
        assert [star["x"][0], star["y"][0]] == [own[o] for o in f["dims"]]
        ring = next(t for t in f["data"] if t["name"] == f"its search trial {b['trial']}")
        assert "customdata" not in ring and ring["hoverinfo"] == "skip"        # a click on it reaches the trial below
        assert [ring["x"][0], ring["y"][0]] == [at[o] for o in f["dims"]]
    # fit counts: the built design's wearers, outside its range told apart
    c = v["fit_counts"]
    s, ho = b["wearers"]["searched"], b["wearers"]["held_out"]
    assert c["searched"] == [s["fits"], s["of"]] and c["held_out"] == [ho["fits"], ho["of"]]
    assert c["other_sizes"] == s["other_sizes"] + ho["other_sizes"] and c["no_size"] == s["no_size"] + ho["no_size"]
    if c["no_size"]:
        assert f"{c['no_size']} to no size of the chart" in v["fit_html"]


@pytest.mark.slow
def test_metadata_on_disk_is_the_record_returned(one):
    folder, _, meta, returned = one
    assert meta["built_design"] == jsonable(returned["built_design"])
    assert meta["verdict"]["search"] == jsonable(returned["verdict"]["search"])
    assert yaml.safe_load((folder / "designs" / "recommended.yaml").read_text())["name"].endswith("-recommended")


def test_outside_range_tells_other_sizes_from_no_size():
    from types import SimpleNamespace as NS

    from exodesign.optimize.results import outside_range
    from exodesign.report.built_text import outside_text as _outside_text

    chart = NS(heights_m=DEFAULT_HEIGHTS_M,
               sizes=[NS(height_range_m=(1.50, 1.60)), NS(height_range_m=(1.625, 1.75)), NS(height_range_m=(1.80, 1.95))])
    # outside 162.5–175 cm: 147 and 149 below the chart, 155 and 190 in sizes 1 and 3, 176 between two sizes,
    # 199 inside the chart in no size, 201 above it
    wearers = {"walking": NS(height_m=[1.47, 1.49, 1.55, 1.70, 1.76, 1.90]), "running": NS(height_m=[1.99, 2.01, 1.625])}
    w = outside_range(chart, (1.625, 1.75), wearers)
    assert w == {"outside": 7, "other_sizes": 2, "no_size": 5, "below_chart": 2, "above_chart": 1, "in_chart_no_size": 2,
                 "chart_heights_m": [1.5, 2.0]}
    assert _outside_text(w) == ("7 outside it: 2 belong to other sizes, 5 to no size — 2 shorter than 150 cm, the "
                                "size chart's lowest height; 1 taller than 200 cm, its highest; 2 inside the chart's "
                                "150–200 cm but in no size's height range")
    assert outside_range(chart, None, wearers)["outside"] == 0 and _outside_text(outside_range(chart, None, wearers)) == ""
