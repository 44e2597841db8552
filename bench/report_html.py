"""Size and time to interactive of a run folder's ``report.html`` in headless Chromium (run by hand).

    python bench/report_html.py RUN_DIR [--rebuild] [--repeat 3] [--chromium /usr/bin/chromium]

``--rebuild`` first rewrites the run folder with ``exodesign report RUN_DIR`` (the page included).
Each repeat opens the page in a fresh offline browser context (every request but the page's own
aborted) and reads:

* ``first_paint_s`` — navigation start → the first contentful paint (the header and the "Build
  this" card, plain HTML ahead of every script);
* ``interactive_s`` — navigation start → the page's ``exo-ready`` mark: plotly.js parsed, the 2-D
  fronts, hypervolume, table and the selected design's column drawn, clicks wired;
* ``click_s`` — a click on a Pareto-table row → the new design's column drawn;
* ``all_views_s`` — scrolling to the 3-D front and the parallel coordinates (WebGL, drawn when
  shown) → both drawn.

Target for the default study's 5,000-trial run: ≤ 8 MB, first paint ≤ 1 s and interactive in ≤ 3 s
on 2 cores.
"""
from __future__ import annotations

import argparse
import json
import os
import shutil
import statistics
import subprocess
import sys
import time
from pathlib import Path

ARGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
        "--disable-background-networking", "--disable-component-update", "--disable-sync"]


def measure(page_path: Path, chromium: str, repeat: int) -> dict:
    from playwright.sync_api import sync_playwright

    uri = page_path.resolve().as_uri()
    runs = []
    with sync_playwright() as p:
        browser = p.chromium.launch(executable_path=chromium, args=ARGS)
        for _ in range(repeat):
            ctx = browser.new_context(offline=True, viewport={"width": 1400, "height": 1000})
            page = ctx.new_page()
            errors: list[str] = []
            page.on("console", lambda m: errors.append(m.text) if m.type == "error" else None)
            page.on("pageerror", lambda e: errors.append(str(e)))
            page.route("**/*", lambda r: r.continue_() if r.request.url == uri else r.abort())
            t0 = time.perf_counter()
            page.goto(uri)
            page.wait_for_function("document.body.dataset.ready === '1'", timeout=120_000)
            wall = time.perf_counter() - t0
            marks = page.evaluate("Object.fromEntries(performance.getEntriesByType('mark').map(m => [m.name, m.startTime]))")
            fcp = page.evaluate("(performance.getEntriesByName('first-contentful-paint')[0] || {startTime: NaN}).startTime")
            rows = page.locator("#pareto-table tbody tr")
            click = None
            if rows.count() > 1:
                key = rows.nth(1).get_attribute("data-key")
                t1 = time.perf_counter()
                rows.nth(1).click()
                page.wait_for_function("k => document.querySelector('#columns .col').dataset.key === k", arg=key)
                click = time.perf_counter() - t1
            t2 = time.perf_counter()
            for el in ("front-3d", "parcoords"):
                if page.locator(f"#{el}").count():
                    page.locator(f"#{el}").scroll_into_view_if_needed()
                    page.wait_for_function(f"document.getElementById('{el}').dataset.drawn === '1'", timeout=120_000)
            all_views = time.perf_counter() - t2
            runs.append({"first_paint_s": fcp / 1000.0,
                         "interactive_s": marks.get("exo-ready", float("nan")) / 1000.0, "wall_to_ready_s": wall,
                         "script_start_s": marks.get("exo-start", float("nan")) / 1000.0, "click_s": click,
                         "webgl_views_s": all_views, "console_errors": errors})
            ctx.close()
        browser.close()
    return {"runs": runs,
            "first_paint_s_median": statistics.median(r["first_paint_s"] for r in runs),
            "interactive_s_median": statistics.median(r["interactive_s"] for r in runs),
            "interactive_s_max": max(r["interactive_s"] for r in runs)}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("run_dir", type=Path)
    ap.add_argument("--rebuild", action="store_true", help="exodesign report RUN_DIR first")
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--chromium", default="/usr/bin/chromium")
    a = ap.parse_args(argv)
    if a.rebuild:
        t = time.perf_counter()
        exe = shutil.which("exodesign") or str(Path(sys.executable).with_name("exodesign"))
        subprocess.run([exe, "report", str(a.run_dir)], check=True)
        print(f"exodesign report: {time.perf_counter() - t:.1f} s", file=sys.stderr)
    page = a.run_dir / "report.html"
    size = page.stat().st_size
    out = {"page": str(page), "size_bytes": size, "size_mb": round(size / 1e6, 3), "cpus": os.cpu_count(),
           "trials": json.loads((a.run_dir / "metadata.json").read_text()).get("n_trials"),
           **measure(page, a.chromium, a.repeat)}
    print(json.dumps(out, indent=2))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
