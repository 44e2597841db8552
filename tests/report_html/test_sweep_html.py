"""sweep.html of the small sweep (tests/sweep) in headless Chromium: offline, no console errors, one
front trace per height, the size chart's ranges as in sizes_<rule>.csv, the fixed-design check,
screenshots that are not blank."""
from __future__ import annotations

import json

import pandas as pd
import pytest

from .conftest import open_page
from .test_report_html import _not_blank

pytestmark = pytest.mark.slow   # a browser


def test_sweep_page(browser, sweep):
    out = sweep[0]
    summary = json.loads((out / "sweep.json").read_text())
    assert summary["files"].count("sweep.html") == 1 and (out / "sweep.html").is_file()
    r = open_page(browser, out / "sweep.html")
    try:
        assert r.errors == [] and r.requests == []
        assert r.js("document.querySelectorAll('script[src], link[href], img[src], iframe').length") == 0
        assert r.js("typeof Plotly.newPlot") == "function"                      # plotly.js embedded

        # the per-height fronts: one trace (and one colour) per height, as many points as its Pareto set
        pareto = pd.read_csv(out / "sweep_pareto.csv")
        counts = {f"h{h:g}": n for h, n in pareto.groupby("height_cm").size().items()}
        fronts = r.js("""() => Array.from(document.querySelectorAll('.front.js-plotly-plot')).map(gd =>
            gd.data.map(t => ({meta: t.meta, n: t.x.length, color: t.marker.color,
                               stars: t.marker.symbol.filter(s => s === 'star').length})))""")
        assert len(fronts) == 3                                   # three objectives: three pairs
        for traces in fronts:
            assert {t["meta"]: t["n"] for t in traces} == counts == {"h150": counts["h150"], "h170": counts["h170"],
                                                                       "h190": counts["h190"]}
            assert len({t["color"] for t in traces}) == 3
            assert all(t["stars"] == 1 for t in traces)           # each height's recommended design

        # a click on a front point names its height's design file (which exists) and report
        r.page.locator("#front-0").scroll_into_view_if_needed()
        at = r.js("""() => { const gd = document.getElementById('front-0'), L = gd._fullLayout, b = gd.getBoundingClientRect();
            const t = gd.data[0]; return {x: b.left + L._size.l + L.xaxis.l2p(t.x[0]), y: b.top + L._size.t + L.yaxis.l2p(t.y[0]),
            file: t.customdata[0]}; }""")
        r.page.mouse.click(at["x"], at["y"])
        r.page.wait_for_function("f => document.body.dataset.frontLink === f", arg=at["file"], timeout=5000)
        assert (out / at["file"]).is_file()
        links = r.js("Array.from(document.querySelectorAll('#front-link a')).map(a => a.getAttribute('href'))")
        assert links == [at["file"], at["file"].split("/")[0] + "/report.html"]

        # the size chart: each size's height range as in sizes_<rule>.csv, and why it ends
        for rule in summary["size_charts"]:
            sizes = pd.read_csv(out / f"sizes_{rule}.csv")
            rows = r.js("""rule => Array.from(document.querySelectorAll('#sizes-' + rule + ' tbody tr')).map(tr =>
                ({size: +tr.dataset.size, range: tr.querySelector('.range').textContent,
                  ends: tr.querySelector('.ends').textContent}))""", rule)
            bars = r.js("""rule => document.getElementById('size-chart').data.filter(t => t.meta.startsWith(rule + ':')
                && !t.meta.endsWith('uncovered')).map(t => t.text[0])""", rule)
            assert [x["size"] for x in rows] == sizes["size"].tolist()
            for x, (_, z) in zip(rows, sizes.iterrows()):
                rng = f"{z['height_min_cm']:g}–{z['height_max_cm']:g}"
                assert x["range"].startswith(rng)
                assert f"size {z['size']}: {rng} cm" in bars
                if pd.isna(z["above_height_cm"]):
                    assert x["ends"].startswith("end of the grid")
                else:
                    assert x["ends"].startswith(f"{z['above_height_cm']:g} cm fails: ")
                    for c in str(z["above_fails"]).split("; ") if isinstance(z["above_fails"], str) else []:
                        assert c in x["ends"]

        # the fixed design: which limit fails at which height, as fixed_design.csv
        fixed = pd.read_csv(out / "fixed_design.csv")
        hm = r.js("() => { const t = document.getElementById('fixed-fails').data[0]; return {x: t.x, y: t.y, z: t.z}; }")
        assert hm["x"] == fixed["height_cm"].round(2).tolist()
        for q, c in enumerate(hm["y"]):
            want = [1 if c in str(f).split("; ") else 0 for f in fixed["fails"]]
            assert hm["z"][q] == want, c
        assert set(hm["y"]) == {c for f in fixed.loc[~fixed["feasible"], "fails"] for c in str(f).split("; ")}
        # torque actions and muscles in different colour families
        colors = r.js("""() => document.getElementById('fixed-curves').data.filter(t => t.showlegend !== false).map(
            t => [t.name, t.line.color])""")
        muscle = {c for n, c in colors if not n.startswith("torque ")}
        torque = {c for n, c in colors if n.startswith("torque ")}
        assert len(muscle) == 6 and torque and not muscle & torque
        verdict = r.js("document.getElementById('fixed-verdict').textContent")
        rng = summary["fixed_design"]["feasible_range_m"]
        assert f"Feasible from {100 * rng[0]:g} to {100 * rng[1]:g} cm" in verdict

        # screenshots of each view are not blank
        for sel in ("#fronts", "#sizes", "#fixed"):
            assert _not_blank(r.page.locator(sel).screenshot()) > 0, sel
        assert r.errors == []
    finally:
        r.page.context.close()
