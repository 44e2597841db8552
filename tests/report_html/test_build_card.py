"""report.html in headless Chromium: the "Build this" card's numbers are the built design's (as
metadata.json and sizes.csv hold them) and it is painted before plotly.js runs; three designs
compared side by side at 1280 and 1920 px leave no box overlapping another; brushing a parallel
axis filters the table of designs; the fronts switch between zoomed and whole range."""
from __future__ import annotations

import json
import os
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from exodesign.geometry import MUSCLE_NAMES
from exodesign.optimize.pareto import OBJECTIVE_COLUMNS
from exodesign.report.markdown import objective_text
from exodesign.tolerance import smallest_first

from .conftest import open_page

pytestmark = pytest.mark.slow   # a browser

DOCS = Path(__file__).resolve().parents[2] / "docs"


def _card_numbers(r) -> dict:
    return r.js("""() => Object.fromEntries(Array.from(document.querySelectorAll('#build .num')).map(
        e => [e.dataset.field, {value: e.dataset.value === '' ? null : Number(e.dataset.value), text: e.textContent}]))""")


def test_the_card_gives_the_built_designs_numbers(report, run):
    r = report
    meta = json.loads((run.folder / "metadata.json").read_text())
    b, v = meta["built_design"], meta["verdict"]
    card = _card_numbers(r)
    href = r.js("document.getElementById('design-file').getAttribute('href')")
    assert href == b["design_file"] == "designs/recommended.yaml" and (run.folder / href).is_file()
    # the built design's objectives: exactly metadata.json's, shown as report.md shows them
    for o, val in b["objectives"].items():
        c = card[f"built.objective.{o}"]
        assert c["value"] == val and c["text"] == objective_text(o, val)
    assert card["built.height_min_m"]["value"] == b["height_range_m"][0]
    assert card["built.height_max_m"]["value"] == b["height_range_m"][1]
    assert card["built.size"]["value"] == b["size"]
    # fit: wearers, fit draws, margins, tolerances as the verdict of metadata.json
    assert card["verdict.search.fits"]["value"] == v["search"]["fits"]
    assert card["verdict.search.of"]["value"] == v["search"]["of"]
    if "holdout" in v:
        assert card["verdict.holdout.fits"]["value"] == v["holdout"]["fits"]
        assert card["verdict.holdout.of"]["value"] == v["holdout"]["of"]
    else:
        assert "verdict.holdout.fits" not in card
    if "fit_draws" in v:
        for k in ("all_within_share", "min_share", "n_draws"):
            assert card[f"verdict.fit_draws.{k}"]["value"] == v["fit_draws"][k]
        assert card["verdict.fit_draws.all_within_share"]["text"] == f"{100 * v['fit_draws']['all_within_share']:.1f} %"
    for k in ("smallest_contraction_margin", "smallest_stretch_margin", "smallest_attachment_tolerance_m"):
        assert card[f"verdict.{k}"]["value"] == v[k], k
    # every size of the chart: sizes.csv's row (objectives exact; Σ rest length of its six lengths)
    sizes = pd.read_csv(run.folder / "sizes.csv")
    assert len(sizes) == meta["size_chart"]["n_sizes"] >= 1
    for row in sizes.to_dict("records"):
        f = f"size.{int(row['size'])}"
        for o in meta["objectives"]:
            assert card[f"{f}.objective.{o}"]["value"] == pytest.approx(row[OBJECTIVE_COLUMNS[o]], rel=1e-15, abs=0)
        assert 100 * card[f"{f}.height_min_m"]["value"] == pytest.approx(row["height_min_cm"], rel=1e-15)
        assert 100 * card[f"{f}.height_max_m"]["value"] == pytest.approx(row["height_max_cm"], rel=1e-15)
        rest = sum(row[f"rest_length_m.{m}"] for m in MUSCLE_NAMES)
        assert card[f"{f}.rest_length_sum_m"]["value"] == pytest.approx(rest, rel=1e-14)
    # the built size's row is the built design's
    mine = f"size.{b['size']}"
    for o, val in b["objectives"].items():
        assert card[f"{mine}.objective.{o}"]["value"] == val
    built_rows = r.js("Array.from(document.querySelectorAll('#build-sizes tr.built')).map(tr => tr.dataset.size)")
    assert built_rows == [str(b["size"])]
    # why it was chosen, and every number's text is what the card shows
    assert r.js("document.getElementById('why').textContent").startswith("Why this design: ")
    assert all(c["text"].strip() for c in card.values())
    if os.environ.get("EXODESIGN_SCREENSHOT") == "1":                      # docs/optimize_report.md
        r.page.locator("#build").screenshot(path=str(DOCS / "report_html_card.png"))


def test_the_sensitivity_view_is_tolerances_csv(report, run):
    r = report
    r.page.locator("#sensitivity").scroll_into_view_if_needed()
    r.page.wait_for_function("document.getElementById('sensitivity-plot').dataset.drawn === '1'", timeout=20_000)
    bars = r.js("""() => document.getElementById('sensitivity-plot').data.map(t => ({name: t.name, y: t.y, x: t.x,
        c: t.customdata || null}))""")
    tol = smallest_first(pd.read_csv(run.folder / "tolerances.csv"))
    names = [f"{m} {p} {c}" for m, p, c in zip(tol["muscle"], tol["point"], tol["coordinate"])]
    by = {b["name"]: b for b in bars}
    minus, plus = by["− tolerance [mm]"], by["+ tolerance [mm]"]
    assert minus["y"] == names == plus["y"]                              # every coordinate, smallest tolerance first
    for got, want in ((minus["c"], tol["tolerance_minus_m"]), (plus["x"], tol["tolerance_plus_m"])):
        finite = np.isfinite(want.to_numpy(float))
        assert np.allclose(np.asarray(got, float)[finite], np.round(1000 * want.to_numpy(float)[finite], 2), atol=1e-9)
        g = np.asarray(got, float)
        if (~finite).any():                       # no limit within the search: a bar to the search's edge
            assert np.all(g[~finite] == g[~finite][0]) and np.all(g[~finite][0] >= g[finite])
    d = by["d(contraction margin)/d(coordinate) [points/mm]"]
    assert np.allclose(d["x"], np.round(100 * tol["d_contraction_margin_per_mm"].to_numpy(float), 3), atol=1e-9)
    if os.environ.get("EXODESIGN_SCREENSHOT") == "1":
        r.page.locator("#sensitivity").screenshot(path=str(DOCS / "report_html_sensitivity.png"))


def test_the_card_is_painted_before_plotly_runs(browser, run):
    """The card is plain HTML ahead of every script: the first contentful paint comes before the
    page's script starts (after plotly.js is parsed), and the card is in that paint's DOM."""
    r = open_page(browser, run.folder / "report.html")
    try:
        t = r.js("""() => ({fcp: (performance.getEntriesByName('first-contentful-paint')[0] || {}).startTime,
                           start: performance.getEntriesByName('exo-start')[0].startTime,
                           card: document.getElementById('build').getBoundingClientRect().top,
                           scripts_before: Array.from(document.querySelectorAll('script')).filter(
                             s => s.compareDocumentPosition(document.getElementById('build')) & Node.DOCUMENT_POSITION_FOLLOWING).length})""")
        assert t["fcp"] is not None and t["fcp"] < t["start"]
        assert t["scripts_before"] == 0 and t["card"] < 1000          # no script ahead of it; on the first screen
    finally:
        r.page.context.close()


#: Boxes of the comparison (beside the fronts) and of the side-by-side columns; an element of a
#: column is clipped by the scroll box it sits in.
BOXES = """() => {
  const rect = e => { const r = e.getBoundingClientRect(); return {l: r.left, r: r.right, t: r.top, b: r.bottom}; };
  const cols = Array.from(document.querySelectorAll('#columns .col'));
  const spill = [];
  cols.forEach((c, ci) => {
    const R = rect(c);
    c.querySelectorAll('*').forEach(e => {
      let box = rect(e);
      if (box.r - box.l < 1 || box.b - box.t < 1) return;
      for (let p = e.parentElement; p && p !== c; p = p.parentElement) {
        const st = getComputedStyle(p);
        if (st.overflowX !== 'visible') { const q = rect(p); box = {l: Math.max(box.l, q.l), r: Math.min(box.r, q.r), t: box.t, b: box.b}; }
      }
      if (box.r - box.l < 1) return;
      if (box.l < R.l - 1 || box.r > R.r + 1) spill.push([ci, e.tagName, e.className, box.l - R.l, box.r - R.r]);
    });
  });
  const g = document.getElementById('compare-grid'), wrap = document.getElementById('compare');
  const cells = Array.from(g.querySelectorAll('tr')).map(tr => Array.from(tr.children).map(rect));
  return {cols: cols.map(rect), spill: spill.slice(0, 10), n_spill: spill.length,
          compare: {scroll: g.scrollWidth, width: g.clientWidth, wrap: rect(wrap), table: rect(g), cells: cells,
                    keys: g.dataset.keys},
          fronts: Array.from(document.querySelectorAll('.front')).map(rect)};
}"""


def _overlap(a, b) -> bool:
    return min(a["r"], b["r"]) - max(a["l"], b["l"]) > 1 and min(a["b"], b["b"]) - max(a["t"], b["t"]) > 1


@pytest.mark.parametrize("width", [1280, 1920])
def test_three_designs_side_by_side_never_overlap(browser, run, width):
    r = open_page(browser, run.folder / "report.html")
    try:
        r.page.set_viewport_size({"width": width, "height": 1000})
        keys = r.js("Array.from(document.querySelectorAll('#pareto-table tbody tr')).map(tr => tr.dataset.key)")
        assert len(keys) >= 3
        r.page.locator(f"#pareto-table tbody tr[data-key='{keys[0]}']").click()
        for k in keys[1:3]:
            r.page.locator(f"#pareto-table tbody tr[data-key='{k}']").click(modifiers=["Shift"])
        r.page.wait_for_function("document.querySelectorAll('#columns .col').length === 3")
        r.page.wait_for_function("k => document.body.dataset.columnsLaid === k", arg=",".join(keys[:3]))
        box = r.js(BOXES)
        cols = box["cols"]
        assert len(cols) == 3
        assert not any(_overlap(a, b) for i, a in enumerate(cols) for b in cols[i + 1:])
        assert box["n_spill"] == 0, box["spill"]
        c = box["compare"]
        assert c["keys"] == ",".join(keys[:3])
        assert c["scroll"] <= c["width"] + 1                                     # the table fits its panel
        assert c["table"]["r"] <= c["wrap"]["r"] + 1 and c["wrap"]["r"] <= width
        for row in c["cells"]:                                                   # cells side by side, none on another
            assert all(row[i]["r"] <= row[i + 1]["l"] + 1 for i in range(len(row) - 1))
            assert len(row) == 1 + len(keys[:3])              # the label and one cell per design
        assert not any(_overlap(c["wrap"], f) for f in box["fronts"])           # beside the fronts, not on them
        if width == 1280 and os.environ.get("EXODESIGN_SCREENSHOT") == "1":
            r.page.locator("#compare").screenshot(path=str(DOCS / "report_html_compare.png"))
    finally:
        r.page.context.close()


def test_brushing_an_axis_filters_the_table_and_the_fronts(browser, run):
    r = open_page(browser, run.folder / "report.html")
    try:
        r.page.locator("#parallel").scroll_into_view_if_needed()
        r.page.wait_for_function("document.getElementById('parcoords').dataset.drawn === '1'", timeout=20_000)
        before = r.js("Array.from(document.querySelectorAll('#pareto-table tbody tr')).filter(tr => tr.offsetParent).length")
        # brush the first objective's axis to the lower half of the Pareto set's values (as a drag does:
        # plotly sets the dimension's constraintrange and emits plotly_restyle)
        trials = [int(x) for x in pd.read_csv(run.folder / "pareto_both.csv")["number"]]
        vals = r.js("""ts => { const P = window.EXO.FIG.parcoords;
            return ts.map(t => P.data[0].dimensions[0].values[P.trials.indexOf(t)]); }""", trials)
        lo, hi = min(vals), float(np.median(vals))
        r.js("([lo, hi]) => Plotly.restyle('parcoords', {'dimensions[0].constraintrange': [[lo, hi]]}, [0])", [lo, hi])
        r.page.wait_for_function("document.body.dataset.brushed !== undefined && document.body.dataset.brushed !== ''")
        inside = {str(t) for t, x in zip(trials, vals) if lo <= x <= hi}
        shown = r.js("Array.from(document.querySelectorAll('#pareto-table tbody tr')).filter(tr => tr.offsetParent).map(tr => tr.dataset.trial)")
        assert 0 < len(shown) < before and set(shown) <= inside
        sel = r.js("() => document.getElementById('front-0').data[2].selectedpoints")
        assert sel is not None and 0 < len(sel) < len(trials)
        r.page.locator("#pc-clear").click()
        after = r.js("Array.from(document.querySelectorAll('#pareto-table tbody tr')).filter(tr => tr.offsetParent).length")
        assert after == before
        n = r.js("() => document.getElementById('front-0').data[2].x.length")
        assert r.js("() => document.getElementById('front-0').data[2].selectedpoints.length") == n
        r.page.locator("#pareto-table tbody tr").nth(1).click()              # selecting still works after a brush
        assert r.errors == []
    finally:
        r.page.context.close()


def test_the_fronts_switch_between_zoomed_and_whole_range(report, run):
    r = report
    rng = lambda: r.js("() => document.getElementById('front-0').layout.xaxis.range.slice()")   # noqa: E731
    zoom = rng()
    r.page.locator("#zoom-toggle").click()
    r.page.wait_for_function("document.body.dataset.frontView === 'whole'")
    whole = rng()
    assert whole[1] - whole[0] > zoom[1] - zoom[0]
    r.page.locator("#zoom-toggle").click()
    r.page.wait_for_function("document.body.dataset.frontView === 'zoom'")
    assert rng() == pytest.approx(zoom)
