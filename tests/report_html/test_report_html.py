"""report.html in headless Chromium: offline, no console errors, selection everywhere, screenshots
that are not blank, an export command that runs."""
from __future__ import annotations

import io
import os
import shlex
import subprocess
import sys
from itertools import combinations
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from .conftest import open_page

pytestmark = pytest.mark.slow   # a browser


DOCS_SCREENSHOT = Path(__file__).resolve().parents[2] / "docs" / "report_html.png"

#: Pixel positions of every Pareto point of the 2-D front plots, and the distance to the nearest
#: other point (Pareto or recommended) of the same plot.
PARETO_POINTS = """() => {
  const out = [];
  document.querySelectorAll('.front.js-plotly-plot').forEach(gd => {
    const L = gd._fullLayout, r = gd.getBoundingClientRect(), pts = [];
    gd.data.forEach((t, ti) => {
      if (!t.customdata || t.name === 'selected') return;
      t.x.forEach((x, i) => pts.push({ti: ti, key: String(t.customdata[i]),
        x: r.left + L._size.l + L.xaxis.l2p(x), y: r.top + L._size.t + L.yaxis.l2p(t.y[i])}));
    });
    pts.forEach(p => {
      let d = 1e9;
      pts.forEach(q => { if (q !== p) d = Math.min(d, Math.hypot(p.x - q.x, p.y - q.y)); });
      out.push({id: gd.id, key: p.key, x: p.x, y: p.y, d: d});
    });
  });
  return out;
}"""


def _not_blank(png: bytes) -> float:
    from PIL import Image

    a = np.asarray(Image.open(io.BytesIO(png)).convert("RGB"), dtype=np.float64)
    return float(a.var())


def _state(r):
    return r.js("""() => {
      const col = document.querySelector('#columns .col'), cv = col.querySelector('canvas');
      const eps = col.querySelector('.curves-eps');
      return {trial: document.body.dataset.selectedTrial, design: document.body.dataset.selectedDesign,
              compare: document.body.dataset.compare,
              row: Array.from(document.querySelectorAll('#pareto-table tr.selected')).map(tr => tr.dataset.key),
              curveKeys: [...new Set(eps.data.filter(t => t.meta).map(t => t.meta))],
              limits: eps.data.filter(t => t.name === 'McKibben limits').map(t => [t.y[0], t.y[3]]),
              canvasTrial: cv.dataset.trial, frame: +cv.dataset.frame,
              command: col.querySelector('.export-cmd').textContent,
              columns: document.querySelectorAll('#columns .col').length};
    }""")


def test_loads_offline_without_errors(browser, run):
    r = open_page(browser, run.folder / "report.html")            # a page of its own: as loaded, nothing clicked
    try:
        _loads_offline_without_errors(r, run)
    finally:
        r.page.context.close()


def _loads_offline_without_errors(r, run):
    assert r.errors == [] and r.requests == []
    assert r.js("document.querySelectorAll('script[src], link[href], img[src], iframe').length") == 0
    assert r.js("typeof Plotly.newPlot") == "function"                      # plotly.js embedded
    assert run.meta["files"].count("report.html") == 1
    rec = run.meta["recommended"]
    assert r.js("document.body.dataset.selectedTrial") == str(rec["trial"])
    assert r.js("document.body.dataset.selectedDesign") == "recommended"
    both = sorted(int(n) for n in pd.read_csv(run.folder / "pareto_both.csv")["number"])
    keys = r.js("Array.from(document.querySelectorAll('#pareto-table tbody tr')).map(tr => tr.dataset.key)")
    assert keys[0] == "recommended" and sorted(int(k) for k in keys[1:]) == both
    # one 2-D projection per objective pair, each zoomed to the Pareto set (not to all trials)
    objs = run.problem.objective_names
    ranges = r.js("""() => Array.from(document.querySelectorAll('.front.js-plotly-plot')).map(gd => {
        const t = gd.data[2], all = gd.data[0].x.concat(gd.data[1].x, t.x);
        return {range: gd.layout.xaxis.range, pareto: [Math.min(...t.x), Math.max(...t.x)],
                all: [Math.min(...all), Math.max(...all)]}; })""")
    assert len(ranges) == len(list(combinations(objs, 2)))
    for g in ranges:
        lo, hi = g["pareto"]
        assert g["range"][0] <= lo and g["range"][1] >= hi
        assert g["range"][1] - g["range"][0] <= 1.31 * (hi - lo) + 1e-9 * max(1.0, abs(hi))
    assert any(g["all"][1] - g["all"][0] > g["range"][1] - g["range"][0] for g in ranges)


def test_a_click_selects_a_design_everywhere(report, run):
    r = report
    r.page.locator("#pareto-table tbody tr[data-key='recommended']").click()        # the page's first selection
    before = _state(r)
    assert before["curveKeys"] == ["recommended"] and before["row"] == ["recommended"]
    assert len(before["limits"]) == 6                     # every muscle: ε = −25 % and +4 % (the 20 mm muscle)
    assert all(v == [-25.0, 4.0] for v in before["limits"])
    points = [p for p in _plot_points(r, "front-0") if p["key"] != "recommended"]
    best = max(points, key=lambda p: p["d"])
    assert best["d"] > 8                                     # a point one can click alone
    r.page.mouse.click(best["x"], best["y"])
    r.page.wait_for_function("k => document.body.dataset.selectedDesign === k", arg=best["key"], timeout=5000)
    after = _state(r)
    assert after["trial"] == best["key"] and after["row"] == [best["key"]]
    assert after["curveKeys"] == [best["key"]] and after["canvasTrial"] == best["key"]
    assert f"--design {best['key']} " in after["command"] and after["columns"] == 1
    # the selection marker of every front plot sits on the chosen design
    sel = r.js("""() => Array.from(document.querySelectorAll('.front.js-plotly-plot')).map(gd => {
        const s = gd.layout.shapes, t = gd.data[2], i = t.customdata.indexOf(document.body.dataset.selectedDesign);
        return [s.length, s[0].xanchor, t.x[i], s[0].yanchor, t.y[i]]; })""")
    assert sel and all(n == 1 and a == b and c == d for n, a, b, c, d in sel)
    # shift-click on a table row adds a column side by side
    r.page.locator("#pareto-table tbody tr[data-key='recommended']").click(modifiers=["Shift"])
    both = _state(r)
    assert both["compare"] == f"{best['key']},recommended" and both["columns"] == 2
    assert both["trial"] == best["key"]


#: Plotly reads two clicks within ``doubleClickDelay`` (300 ms) as a double-click (which resets the
#: axes and selects nothing): the clicks of a test are spaced by more.
DOUBLE_CLICK_GAP_MS = 350


def _plot_points(r, plot_id):
    """The design points of one front plot, scrolled into view, in page pixels (``PARETO_POINTS``)."""
    r.page.locator(f"#{plot_id}").scroll_into_view_if_needed()
    return [p for p in r.js(PARETO_POINTS) if p["id"] == plot_id]


def test_a_click_on_every_design_point_selects_it(report, run):
    """A real mouse click on each Pareto point and on the built design's star, in every 2-D front,
    selects that design (or one drawn at the same pixel): never a faded trial, never nothing."""
    r = report
    n_plots = r.js("document.querySelectorAll('.front.js-plotly-plot').length")
    assert n_plots >= 1
    keys_seen, alone_somewhere = set(), set()
    for i in range(n_plots):
        pts = _plot_points(r, f"front-{i}")
        assert any(p["key"] == "recommended" for p in pts)              # the star is a design point
        for p in pts:
            same_pixel = {q["key"] for q in pts if abs(q["x"] - p["x"]) < 1 and abs(q["y"] - p["y"]) < 1}
            if same_pixel == {p["key"]}:
                alone_somewhere.add(p["key"])
            r.js("document.body.dataset.selectedDesign = ''")
            r.page.wait_for_timeout(DOUBLE_CLICK_GAP_MS)        # two clicks: not one double-click
            r.page.mouse.click(p["x"], p["y"])
            try:
                r.page.wait_for_function("document.body.dataset.selectedDesign !== ''", timeout=5000)
            except Exception as e:
                raise AssertionError(f"a click on {p} in front-{i} selected nothing") from e
            # the page has drawn the selection before the next click
            r.page.wait_for_function("document.body.dataset.columnsLaid === document.body.dataset.compare", timeout=10_000)
            got = r.js("document.body.dataset.selectedDesign")
            assert got in same_pixel, (f"front-{i}", p, got)
            keys_seen.add(got)
    both = {str(int(n)) for n in pd.read_csv(run.folder / "pareto_both.csv")["number"]}
    assert "recommended" in alone_somewhere and len(alone_somewhere & both) >= 2
    assert alone_somewhere <= keys_seen            # a design drawn alone in some plot is selected there


def test_the_stick_figure_is_animated(report, run):
    r = report
    canvas = r.page.locator("#columns canvas").first
    canvas.scroll_into_view_if_needed()
    f0 = _state(r)["frame"]
    shot0 = canvas.screenshot()
    r.page.wait_for_function(f"+document.querySelector('#columns canvas').dataset.frame !== {f0}", timeout=5000)
    r.page.wait_for_timeout(250)
    assert canvas.screenshot() != shot0                                      # the drawing moves
    r.page.locator("input[name=gait][value=running]").check()
    assert r.js("document.querySelector('#columns canvas').dataset.gait") == "running"


def test_every_view_screenshot_is_not_blank(report, run):
    r = report
    shots = {}
    for sec in ("front", "parallel", "convergence", "designs", "detail"):
        loc = r.page.locator(f"#{sec}")
        loc.scroll_into_view_if_needed()
        if sec == "front":
            r.page.locator("#front-3d").scroll_into_view_if_needed()
            r.page.wait_for_function("document.getElementById('front-3d').dataset.drawn === '1'", timeout=20_000)
        if sec == "parallel":
            r.page.wait_for_function("document.getElementById('parcoords').dataset.drawn === '1'", timeout=20_000)
        shots[sec] = loc.screenshot()
        assert _not_blank(shots[sec]) > 0, sec
    assert r.errors == [] and r.requests == []
    if os.environ.get("EXODESIGN_SCREENSHOT") == "1":                       # docs/report_html.png (README)
        _docs_screenshot(r, shots)


def _docs_screenshot(r, shots):
    """The page's top (the front) beside the selected designs' column(s), one PNG."""
    from PIL import Image

    r.page.evaluate("window.scrollTo(0, 0)")
    top = Image.open(io.BytesIO(r.page.screenshot(full_page=False)))
    detail = Image.open(io.BytesIO(shots["detail"]))
    detail = detail.crop((0, 0, detail.width, min(detail.height, int(top.height * detail.width / top.width * 1.0))))
    detail = detail.resize((top.width, int(detail.height * top.width / detail.width)))
    out = Image.new("RGB", (2 * top.width + 20, max(top.height, detail.height)), "white")
    out.paste(top, (0, 0))
    out.paste(detail, (top.width + 20, 0))
    out = out.resize((out.width // 2, out.height // 2), Image.LANCZOS)
    out.save(DOCS_SCREENSHOT, optimize=True)


def test_the_export_command_shown_runs(report, run):
    r = report
    cmd = _state(r)["command"]
    argv = shlex.split(cmd)
    assert argv[:2] == ["exodesign", "export"] and "--format" in argv
    out = Path(argv[argv.index("--out") + 1])
    env = {**os.environ, "PATH": os.path.dirname(sys.executable) + os.pathsep + os.environ.get("PATH", "")}
    try:
        done = subprocess.run(argv, capture_output=True, text=True, env=env, timeout=120)
        assert done.returncode == 0, done.stderr
        assert out.is_file() and "<mujoco" in out.read_text()
    finally:
        out.unlink(missing_ok=True)

