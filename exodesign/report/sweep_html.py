"""``sweep.html``: the interactive page of a sweep folder, one self-contained offline file.

:func:`write_sweep_html` formats what :func:`exodesign.sweep.run_sweep` computed (the
``SweepResult``: each height's ``both`` Pareto set, the size charts of :mod:`exodesign.sizes`,
the fixed-design check) in display units: objectives as in ``markdown.DISPLAY``, heights in cm,
length changes in % of rest length, lengths in mm. The frame (plotly.js embedded, the style) is
:mod:`exodesign.report.html_page`'s.

The page: the per-height fronts (every objective pair, one trace and one colour per height, ★
its recommended design); the size charts (which height range each size covers, and what fails
one grid step beyond it); the fixed-design check (which limit fails at which height, and the
worst contraction, stretch, tendon and torque against height). ``<body data-ready="1">`` once
every plot is drawn.
"""
from __future__ import annotations

import html
from itertools import combinations
from pathlib import Path

import numpy as np

from ..files import write_text
from ..geometry import MUSCLE_NAMES
from ..optimize import pareto as P
from .html_page import asset, html_page, inline_html, rounded
from .markdown import DISPLAY, fmt_mm, fmt_pct
from .size_chart import SHORT, fmt_cm

#: The page's file name in a sweep folder.
SWEEP_HTML = "sweep.html"
#: Colours of the muscles (as the sweep's figures) and of the sizes.
COLORS = ("#1f77b4", "#ff7f0e", "#2ca02c", "#d62728", "#9467bd", "#8c564b")
#: Colours of the torque actions: another family than the muscles'.
TORQUE_COLORS = ("#17becf", "#bcbd22", "#e377c2", "#7f7f7f", "#393b79", "#637939")


def limit_pct(v) -> str:
    """A limit (fraction) as a percentage with every digit it has (1.5 %, 25 %, 3.75 %)."""
    return f"{100.0 * float(v):.6g} %"


def fixed_value_text(check, k, c) -> str:
    """Constraint ``c`` of the fixed-design check at grid height ``k``, in words and units."""
    q = check.constraint_names.index(c)
    fam, _, name = c.partition(".")
    v = check.G[k, q]
    if fam in ("contraction", "stretch"):
        m = MUSCLE_NAMES.index(name)
        lim = (check.contraction_limit if fam == "contraction" else check.stretch_limit)[m]
        return f"{fmt_pct(v + lim, 2)} > {limit_pct(lim)}"
    if fam == "tendon_min":
        return f"shortest tendon {fmt_mm(check.tendon_bounds_m[0] - v)} mm < {fmt_mm(check.tendon_bounds_m[0], 0)} mm"
    if fam == "tendon_max":
        return f"longest tendon {fmt_mm(v + check.tendon_bounds_m[1])} mm > {fmt_mm(check.tendon_bounds_m[1], 0)} mm"
    if fam == "moment_arm":
        return f"+{1000 * v:.2f} mm short"
    return f"capacity {100 * (1 - v):.1f} % of the requirement"


def height_colors(n: int) -> list[str]:
    """``n`` colours along Viridis, lowest height first."""
    from plotly.colors import sample_colorscale

    return list(sample_colorscale("Viridis", [i / max(n - 1, 1) for i in range(n)])) if n else []


def _layout(height: int, **kw) -> dict:
    return {"height": height, "template": "plotly_white", "margin": {"l": 70, "r": 20, "t": 36, "b": 45},
            "hovermode": "closest", **kw}


# ---- the per-height fronts ---------------------------------------------------------------------------
def _fronts(result) -> list[dict]:
    """One figure per objective pair: one trace per height (its ``both`` Pareto set; ★ its
    recommended design), coloured by height."""
    pareto = result.pareto
    objectives = list(result.problem.objective_names)
    runs = [r for r in result.runs if r.pareto is not None and len(r.pareto)]
    colors = height_colors(len(runs))
    pairs = list(combinations(objectives, 2)) or [(objectives[0], objectives[0])]
    figs = []
    for a, b in pairs:
        data = []
        for r, col in zip(runs, colors):
            sub = pareto[np.isclose(pareto["height_cm"].to_numpy(float), 100 * r.height_m)]
            number = sub["number"].to_numpy(int)
            rec = r.row.get("recommended_trial") if r.row.get("recommended_feasible") else None
            star = np.array([rec is not None and int(n) == int(rec) for n in number])
            data.append({
                "type": "scatter", "mode": "markers", "name": f"{fmt_cm(r.height_m)} cm ({len(sub)})", "meta": r.label,
                "x": rounded(DISPLAY[a][0] * sub[P.OBJECTIVE_COLUMNS[a]].to_numpy(float), 6),
                "y": rounded(DISPLAY[b][0] * sub[P.OBJECTIVE_COLUMNS[b]].to_numpy(float), 6),
                "text": [f"{r.label} trial {int(n)}" + (" ★ recommended" if s else "") for n, s in zip(number, star)],
                "customdata": [f"{r.label}/designs/both_{int(n)}.yaml" for n in number],
                "hovertemplate": ("%{text}<br>" + DISPLAY[a][2] + ": %{x}<br>" + DISPLAY[b][2]
                                  + ": %{y}<br>(click: its design file)<extra></extra>"),
                "marker": {"color": col, "size": [18 if s else 9 for s in star],
                           "symbol": ["star" if s else "circle" for s in star], "line": {"width": 1, "color": "#333"}}})
        figs.append({"dims": [a, b], "data": data,
                     "layout": _layout(440, title={"text": f"{a} vs {b}", "font": {"size": 13}},
                                       xaxis={"title": {"text": DISPLAY[a][1]}}, yaxis={"title": {"text": DISPLAY[b][1]}},
                                       legend={"title": {"text": "height (designs)"}, "font": {"size": 10}})})
    return figs


def _runs_table(result) -> str:
    out = Path(result.out)
    s = ("<table id='heights-table'><thead><tr><th>height [cm]</th><th>run</th><th>feasible / trials</th>"
         "<th>Pareto (both)</th><th>hypervolume (both)</th><th>recommended trial</th><th>run folder</th>"
         "</tr></thead><tbody>")
    for r in result.runs:
        rec = r.row.get("recommended_trial") if r.row.get("recommended_feasible") else None
        hv = r.hypervolume.get("both")
        link = "–"
        if r.status != "skipped":
            page = "report.html" if (out / r.label / "report.html").exists() else "report.md"
            link = f"<a href='{html.escape(r.label)}/{page}'>{html.escape(r.label)}/{page}</a>"
        s += (f"<tr data-height='{fmt_cm(r.height_m)}'><td>{fmt_cm(r.height_m)}</td><td>{html.escape(r.status)}"
              + (f" ({html.escape(r.note)})" if r.note else "") + f"</td><td>{r.n_feasible} / {r.n_trials}</td>"
              f"<td>{r.pareto_sizes.get('both', 0) if r.status != 'skipped' else '–'}</td>"
              f"<td>{'–' if hv is None else f'{hv:.5g}'}</td><td>{'none' if rec is None else int(rec)}</td>"
              f"<td>{link}</td></tr>")
    return s + "</tbody></table>"


# ---- the size charts -----------------------------------------------------------------------------------
def _ends(b, word: str) -> str:
    """Why a size's range ends at boundary ``b`` (one grid step ``word``)."""
    if b.height_m is None:
        return f"end of the grid ({word})"
    what = ", ".join(b.fails) if b.fails else "only a sub-range fails"
    return f"{fmt_cm(b.height_m)} cm fails: {what}"


def _size_chart_figure(charts) -> dict:
    """One row per tendon rule; one bar per size over its height range (changeovers midway between
    grid heights); grey: grid heights no candidate serves."""
    data, rows = [], []
    for rule, ch in charts.items():
        if not len(ch.heights_m):
            continue
        label = f"{rule} tendons: {ch.n_sizes} size{'s' if ch.n_sizes != 1 else ''}"
        rows.append(label)
        grid = 100 * np.asarray(ch.heights_m, float)
        half = float(np.diff(grid).min() / 2) if len(grid) > 1 else 1.0
        for z in ch.sizes:
            a, b = 100 * z.height_range_m[0] - half, 100 * z.height_range_m[1] + half
            rng = f"{fmt_cm(z.height_range_m[0])}–{fmt_cm(z.height_range_m[1])} cm"
            data.append({"type": "bar", "orientation": "h", "y": [label], "x": [round(b - a, 6)], "base": [round(a, 6)],
                         "name": f"{rule} size {z.number}", "meta": f"{rule}:{z.number}", "showlegend": False,
                         "marker": {"color": COLORS[(z.number - 1) % len(COLORS)], "opacity": 0.75,
                                    "line": {"color": "#000", "width": 1}},
                         "text": [f"size {z.number}: {rng}"], "textposition": "inside", "insidetextanchor": "middle",
                         "hovertext": [f"{rule} size {z.number}: {rng} ({html.escape(z.candidate_name)})<br>above: "
                                       + html.escape(_ends(z.upper, "above"))[:300]],
                         "hoverinfo": "text"})
        if ch.uncovered_m:
            data.append({"type": "bar", "orientation": "h", "y": [label] * len(ch.uncovered_m),
                         "x": [2 * half] * len(ch.uncovered_m), "base": [100 * u - half for u in ch.uncovered_m],
                         "name": f"{rule}: not served", "meta": f"{rule}:uncovered", "showlegend": False,
                         "marker": {"color": "#d9d9d9", "pattern": {"shape": "/"}, "line": {"color": "#888", "width": 1}},
                         "hovertext": [f"{fmt_cm(u)} cm: no candidate serves it" for u in ch.uncovered_m],
                         "hoverinfo": "text"})
    return {"data": data, "layout": _layout(110 + 70 * max(len(rows), 1), barmode="overlay",
                                            xaxis={"title": {"text": "body height [cm] (changeovers drawn midway "
                                                                     "between grid heights)"}},
                                            yaxis={"automargin": True, "categoryorder": "array", "categoryarray": rows},
                                            margin={"l": 20, "r": 20, "t": 20, "b": 45})}


def _size_table(rule, ch, design_files: dict) -> str:
    order = "/".join(SHORT[m] for m in MUSCLE_NAMES)
    tendon = ("ε0 [%]" if ch.tendon == "standing" else ("tendon [mm]" if ch.tendon == "shared" else "tendon"))
    s = (f"<table class='sizes' id='sizes-{html.escape(rule)}'><thead><tr><th>size</th><th>heights [cm]</th>"
         f"<th>geometry</th><th>rest lengths [mm] ({order})</th><th>{tendon}</th><th>ends above</th>"
         f"<th>ends below</th><th>design file</th></tr></thead><tbody>")
    for z in ch.sizes:
        rng = f"{fmt_cm(z.height_range_m[0])}–{fmt_cm(z.height_range_m[1])}"
        if z.sized_on_m and tuple(z.sized_on_m) != tuple(z.height_range_m):
            rng += f" (lengths sized for {fmt_cm(z.sized_on_m[0])}–{fmt_cm(z.sized_on_m[1])})"
        if z.standing_length_change is not None:
            t = " / ".join(f"{100 * v:+.1f}" for v in z.standing_length_change)
        elif z.shared_tendon is not None:
            t = " / ".join(fmt_mm(v, 0) for v in z.shared_tendon)
        else:
            t = "per wearer"

        def ends(b, word):
            cell = html.escape(_ends(b, word))
            if b.detail:
                cell = f"<details><summary>{cell}</summary>{html.escape(b.detail)}</details>"
            return f"<td class='{'bad' if b.height_m is not None else 'ok'} ends'>{cell}</td>"

        f = design_files.get(z.number)
        s += (f"<tr data-size='{z.number}' data-min-cm='{fmt_cm(z.height_range_m[0])}' data-max-cm='{fmt_cm(z.height_range_m[1])}'>"
              f"<td>{z.number}</td><td class='range'>{rng}</td><td>{html.escape(z.candidate_name)}</td>"
              f"<td>{' / '.join(fmt_mm(v, 0) for v in z.rest_length)}</td><td>{t}</td>"
              f"{ends(z.upper, 'above')}{ends(z.lower, 'below')}<td>{'–' if f is None else f'<code>{html.escape(f)}</code>'}</td></tr>")
    return s + "</tbody></table>"


def _sizes_html(result, design_files) -> str:
    if not result.charts:
        return "<p>No size chart (no feasible design at any height, or the sweep ran without size charts).</p>"
    s = ""
    for rule, ch in result.charts.items():
        n = ch.n_sizes
        s += (f"<h3>{html.escape(rule)} tendons: {n} size{'s' if n != 1 else ''}</h3><p class='note'>"
              f"{len(ch.candidate_names)} candidate geometries over {len(ch.heights_m)} grid heights"
              + (f"; not served: {', '.join(fmt_cm(u) for u in ch.uncovered_m)} cm" if ch.uncovered_m else "")
              + ". A range ends where the size's geometry, re-sized for its range plus one grid step, fails: "
                "the constraints named (details: click).</p>")
        s += _size_table(rule, ch, design_files.get(rule) or {}) if ch.sizes else "<p><b>No candidate is feasible.</b></p>"
    return s


# ---- the fixed design ------------------------------------------------------------------------------
def _spans(h, bad) -> list[tuple[float, float]]:
    """Contiguous runs of ``bad`` grid heights as [from, to] cm, widened to midway to the neighbours."""
    half = float(np.diff(h).min() / 2) if len(h) > 1 else 0.5
    out, k = [], 0
    while k < len(h):
        if bad[k]:
            a = k
            while k + 1 < len(h) and bad[k + 1]:
                k += 1
            out.append((float(h[a] - half), float(h[k] + half)))
        k += 1
    return out


def _fixed_figures(check) -> dict:
    """``fails``: a map of the failing constraints (rows) against height (red: fails there);
    ``curves``: the worst contraction and stretch against their limits, the tendon range against
    its bounds, the torque capacity against the requirement; infeasible heights shaded."""
    h = 100 * np.asarray(check.heights_m, float)
    n = len(h)
    failing = [set(check.failing(k)) for k in range(n)]
    names = [c for c in check.constraint_names if any(c in f for f in failing)]
    names.sort(key=lambda c: (next(k for k in range(n) if c in failing[k]), check.constraint_names.index(c)))
    z = [[1 if c in failing[k] else 0 for k in range(n)] for c in names]
    text = [[fixed_value_text(check, k, c) if c in failing[k] else "met" for k in range(n)] for c in names]
    fails = {"data": [{"type": "heatmap", "x": rounded(h, 2), "y": names, "z": z, "text": text, "zmin": 0, "zmax": 1,
                       "colorscale": [[0, "#e8f5e9"], [0.5, "#e8f5e9"], [0.5, "#d62728"], [1, "#d62728"]],
                       "showscale": False, "xgap": 1, "ygap": 1,
                       "hovertemplate": "%{y} at %{x} cm: %{text}<extra></extra>"}],
             "layout": _layout(120 + 22 * max(len(names), 1), margin={"l": 20, "r": 20, "t": 20, "b": 45},
                               xaxis={"title": {"text": "body height [cm]"}},
                               yaxis={"automargin": True, "autorange": "reversed"})}
    data: list[dict] = []
    ok = np.asarray(check.feasible, bool)
    spans = _spans(h, ~ok)
    shapes = []
    panels = (("", "worst max contraction [%]"), ("2", "worst max stretch [%]"), ("3", "tendon over wearers [mm]"),
              ("4", "torque capacity / required"))
    for ax, _ in panels:
        shapes += [{"type": "rect", "xref": "x" + ax, "yref": f"y{ax} domain", "x0": a, "x1": b, "y0": 0, "y1": 1,
                    "fillcolor": "#d62728", "opacity": 0.08, "line": {"width": 0}, "layer": "below"} for a, b in spans]
    for m, mn in enumerate(MUSCLE_NAMES):
        col = COLORS[m]
        for ax, y, lim in (("", check.max_contraction[:, m], check.contraction_limit[m]),
                           ("2", check.max_stretch[:, m], check.stretch_limit[m])):
            data.append({"type": "scatter", "mode": "lines", "x": rounded(h, 2), "y": rounded(100 * y, 3), "name": mn,
                         "legendgroup": mn, "showlegend": ax == "", "line": {"color": col, "width": 1.5},
                         "xaxis": "x" + ax, "yaxis": "y" + ax, "hovertemplate": mn + " %{x} cm: %{y} %<extra></extra>"})
            data.append({"type": "scatter", "mode": "lines", "x": [float(h[0]), float(h[-1])], "y": [100 * lim] * 2,
                         "name": f"{mn} limit", "legendgroup": mn, "showlegend": False,
                         "line": {"color": col, "width": 1, "dash": "dot"}, "xaxis": "x" + ax, "yaxis": "y" + ax,
                         "hovertemplate": mn + " limit %{y} %<extra></extra>"})
        lo, hi = 1000 * check.tendon_min[:, m], 1000 * check.tendon_max[:, m]
        data.append({"type": "scatter", "mode": "lines", "x": rounded(np.concatenate([h, h[::-1]]), 2),
                     "y": rounded(np.concatenate([hi, lo[::-1]]), 1), "fill": "toself", "fillcolor": col + "40",
                     "line": {"width": 0.5, "color": col}, "name": f"{mn} tendon", "legendgroup": mn, "showlegend": False,
                     "xaxis": "x3", "yaxis": "y3", "hoverinfo": "skip"})
    for v in check.tendon_bounds_m:
        data.append({"type": "scatter", "mode": "lines", "x": [float(h[0]), float(h[-1])], "y": [1000 * float(v)] * 2,
                     "name": "tendon bound", "showlegend": False, "line": {"color": "#000", "width": 1, "dash": "dot"},
                     "xaxis": "x3", "yaxis": "y3", "hovertemplate": "tendon bound %{y} mm<extra></extra>"})
    torque = [c for c in check.constraint_names if c.startswith("torque.")]
    for q, c in enumerate(torque):
        data.append({"type": "scatter", "mode": "lines", "x": rounded(h, 2), "y": rounded(check.torque_ratio[:, q], 4),
                     "name": "torque " + c.removeprefix("torque."),
                     "line": {"width": 2, "dash": "dash", "color": TORQUE_COLORS[q % len(TORQUE_COLORS)]},
                     "xaxis": "x4", "yaxis": "y4",
                     "hovertemplate": c + " %{x} cm: %{y}<extra></extra>"})
    if torque:
        data.append({"type": "scatter", "mode": "lines", "x": [float(h[0]), float(h[-1])], "y": [1.0, 1.0],
                     "name": "required", "showlegend": False, "line": {"color": "#000", "width": 1, "dash": "dot"},
                     "xaxis": "x4", "yaxis": "y4", "hoverinfo": "skip"})
    layout = _layout(640, grid={"rows": 2, "columns": 2, "pattern": "independent"}, shapes=shapes,
                     legend={"font": {"size": 10}})
    for ax, title in panels:
        layout["xaxis" + ax] = {"title": {"text": "body height [cm]"}}
        layout["yaxis" + ax] = {"title": {"text": title, "font": {"size": 11}}}
    return {"fails": fails, "curves": {"data": data, "layout": layout}}


def _fixed_html(result) -> str:
    check, info = result.fixed, result.fixed_info
    if check is None:
        return "<p>No fixed-design check.</p>"
    label = inline_html(info.get("label", check.design_name))
    s = (f"<p>Design: {label} (<code>fixed_design.yaml</code>; "
         f"tendons <b>{html.escape(str(info.get('tendon', '')))}</b>). Its rest lengths are NOT re-sized: at each "
         f"height ({fmt_cm(check.heights_m[0])}–{fmt_cm(check.heights_m[-1])} cm, {len(check.heights_m)} heights) the "
         "wearers' worst contraction and stretch are checked against the limits, the tendons against "
         f"{fmt_mm(check.tendon_bounds_m[0], 0)}–{fmt_mm(check.tendon_bounds_m[1], 0)} mm, the moment arms and the "
         "torque requirements.</p>")
    rng = info.get("feasible_range_m")
    if rng is None:
        s += (f"<p id='fixed-verdict'><b>Feasible at no height.</b> Least violated at "
              f"{fmt_cm(info.get('least_violated_m'))} cm: " + ", ".join(
                  f"<code>{html.escape(c)}</code>" for c in info.get("least_violated_fails", [])) + ".</p>")
    else:
        s += (f"<p id='fixed-verdict'><b>Feasible from {fmt_cm(rng[0])} to {fmt_cm(rng[1])} cm</b> ({info['n_feasible']} "
              f"of {info['n_heights']} heights feasible in all).</p><ul>")
        for side, word in (("fails_below", "below"), ("fails_above", "above")):
            f = info.get(side)
            if f is None:
                s += f"<li>{word}: feasible to the end of the range.</li>"
                continue
            k = int(np.argmin(np.abs(check.heights_m - f["height_m"])))
            more = len(f["fails"]) - 4
            s += (f"<li>{word}: first fails at <b>{fmt_cm(f['height_m'])} cm</b> — "
                  + ", ".join(f"<code>{html.escape(c)}</code> ({html.escape(fixed_value_text(check, k, c))})"
                              for c in f["fails"][:4])
                  + (f" and {more} more (worst first)" if more > 0 else "") + "</li>")
        s += "</ul>"
    return s


def _fronts_html(result, fronts) -> str:
    """The fronts' plots, or what the sweep found instead when a height (or every height) has none."""
    none = [r for r in result.runs if r.status != "skipped" and not (r.pareto is not None and len(r.pareto))]
    s = ""
    if none:
        s = ("<p class='note' id='fronts-missing'>No feasible design at " + ", ".join(f"{fmt_cm(r.height_m)} cm"
             f" ({r.n_feasible} of {r.n_trials} trials feasible)" for r in none) + ": "
             + ("no front to plot at all." if len(none) == len([r for r in result.runs if r.status != "skipped"])
                else "those heights are not drawn.") + "</p>")
    if not any(len(t["x"]) for f in fronts for t in f["data"]):
        return s + "<p id='fronts-empty'><b>Nothing to plot</b>: no height of this sweep has a feasible design.</p>"
    return s + ("<div class='grid'>" + "".join(f"<div class='plot front' id='front-{i}'></div>" for i in range(len(fronts)))
                + "</div>")


def _coverage_notes(result) -> str:
    """Why a size can cover a height whose own search found nothing feasible, and why the one
    fixed design fits a narrower range than the sizes."""
    notes = []
    empty = {round(100 * r.height_m, 2) for r in result.runs if r.status != "skipped" and not r.n_feasible}
    for rule, ch in (result.charts or {}).items():
        for z in ch.sizes:
            inside = [h for h in empty if 100 * z.height_range_m[0] - 1e-6 <= h <= 100 * z.height_range_m[1] + 1e-6]
            if inside:
                notes.append(f"{html.escape(rule)} size {z.number} covers {', '.join(f'{h:g}' for h in inside)} cm, where "
                             f"that height's own search found no feasible trial: the size chart re-sizes the rest "
                             f"lengths of geometries found at other heights ({html.escape(z.candidate_name)}) for the "
                             "size's whole range, which the search of one height, with its own budget, did not reach.")
    fixed, info = result.fixed, result.fixed_info or {}
    rng = info.get("feasible_range_m")
    if fixed is not None and result.charts:
        spans = [z.height_range_m for ch in result.charts.values() for z in ch.sizes]
        if spans:
            lo, hi = min(a for a, _ in spans), max(b for _, b in spans)
            said = "at no height" if rng is None else f"from {fmt_cm(rng[0])} to {fmt_cm(rng[1])} cm"
            notes.append(f"The sizes together cover {fmt_cm(lo)}–{fmt_cm(hi)} cm with rest lengths re-sized for each "
                         f"size's range; the one fixed design below keeps its own rest lengths at every height and "
                         f"is feasible {said}: the two answer different questions and need not agree.")
    return "".join(f"<p class='note coverage'>{n}</p>" for n in notes)


# ---- the page --------------------------------------------------------------------------------------------
def render_sweep_html(result, design_files: dict | None = None) -> str:
    """The page's HTML. ``design_files``: tendon rule → size number → file name in the sweep folder."""
    design_files = design_files or {}
    study = result.study
    fronts = _fronts(result)
    figures: dict = {"fronts": fronts, "sizes": _size_chart_figure(result.charts) if result.charts else None}
    if result.fixed is not None:
        figures.update(_fixed_figures(result.fixed))
    n_trials = max((r.n_trials for r in result.runs), default=0)
    notes = "".join(f"<p class='note'><b>NOTE:</b> {html.escape(n)}</p>" for n in result.notes)
    mode = ("population rescaled to each height (body mass " + ("kept" if result.mass == "keep" else "at constant BMI")
            + ")" if result.mode == "rescale" else "population binned by height")
    body = f"""
<header><h1>exodesign sweep — {html.escape(study.name)}</h1>
<p>Heights {', '.join(fmt_cm(h) for h in result.heights_m)} cm; {mode}; per height
<code>{html.escape(study.optimizer.algorithm)}</code>, up to {n_trials} trials (run folders <code>h&lt;cm&gt;/</code>).
Objectives in display units, heights in cm, length changes in % of rest length, lengths in mm.</p>
<p class='note'>Command: <code>{html.escape(result.command)}</code></p>{notes}</header>
<section id='heights'><h2>Per height</h2>{_runs_table(result)}</section>
<section id='fronts'><h2>The front of each height</h2><p class='note'>Each height's <code>both</code> Pareto set
(<code>sweep_pareto.csv</code>), one colour per height; ★ the height's recommended design. A legend click hides a
height, a double click shows it alone.</p>
<p id='front-link' class='note' role='status'></p>
{_fronts_html(result, fronts)}</section>
<section id='sizes'><h2>Size chart</h2><p class='note'>Which height range each size covers (grey hatched: no
candidate serves it), and why it ends there.</p>
{"<div class='plot' id='size-chart'></div>" if figures["sizes"] else ""}{_sizes_html(result, design_files)}{_coverage_notes(result)}</section>
<section id='fixed'><h2>One design across heights (rest lengths fixed)</h2>{_fixed_html(result)}
{"<h3>Which limit fails at which height</h3><div class='plot' id='fixed-fails'></div><h3>Against height (shaded: infeasible; dotted: limits)</h3><div class='plot' id='fixed-curves'></div>" if result.fixed is not None else ""}
</section>
"""
    return html_page(f"exodesign sweep — {study.name}", body, css=_CSS, data={"sweep-figures": figures}, script=_JS,
                     body_attrs='data-ready="0"')


def write_sweep_html(result, design_files: dict | None = None) -> str:
    """Write ``sweep.html`` into the sweep folder atomically; returns its file name."""
    return write_text(Path(result.out) / SWEEP_HTML, render_sweep_html(result, design_files))


_CSS = asset("sweep.css")

_JS = asset("sweep.js")
