"""``report.html``: the interactive results page of a run folder, one self-contained file.

:func:`write_report_html` writes what :func:`exodesign.optimize.results.analyse_run` and
:func:`exodesign.optimize.views.run_views` computed (SI inside; this module converts to the
display units, each labelled: objectives as in ``markdown.DISPLAY``, length changes in % of rest
length, margins in percentage points, lengths in mm, heights in cm, angles in degrees). Plotly's
JavaScript is embedded (``plotly.offline.get_plotlyjs``): the page needs no network; the frame and
the shared style are :mod:`exodesign.report.html_page`'s (as ``sweep.html``'s).

The page: the "Build this" card (:mod:`exodesign.report.build_card`, plain HTML ahead of every
script); the front, zoomed or over the whole range (each objective pair and a 3-D view; dominated
and infeasible trials faded, the built design, its search trial and the knee as markers) with an
aligned comparison of the selected designs beside it; parallel coordinates in axis groups whose
brushes filter the table and the fronts; the built design's tolerances and margin derivatives;
hypervolume per generation; the table of the Pareto designs. A click on a design (the nearest
design point, or a table row; shift-click adds up to three side by side) selects it everywhere:
its animated stick figure, length-change curves with the McKibben limits and the worst wearers,
velocity curves, fit per wearer, margins and the ``exodesign export`` command.
``<body data-selected-trial>`` holds the selected trial (``data-selected-design``: its key,
``data-compare``: every key shown, ``data-columns-laid``: the keys whose columns are drawn). The
style and script are ``assets/report.css`` and ``assets/report.js``; the numbers are packed
(:func:`exodesign.report.html_page.packed_json`).
"""
from __future__ import annotations

import html
import shlex
from itertools import combinations
from pathlib import Path

import numpy as np

from ..files import write_text
from ..geometry import MUSCLE_NAMES
from ..optimize import pareto as P
from ..tolerance import SEARCH_M, smallest_first
from .figures import MUSCLE_COLORS
from .build_card import build_card_html
from .html_page import asset, html_page, inline_html, rounded as _r, rounded_parts
from .markdown import DISPLAY, objective_text

#: The page's file name in a run folder.
REPORT_HTML = "report.html"
#: Colours of the up to three designs shown side by side (first: the selected one).
SLOT_COLORS = ("#d62728", "#9467bd", "#17becf")
#: Infeasible trials drawn at most in the parallel coordinates (every feasible trial is).
PARCOORDS_INFEASIBLE = 1000
#: Margin around the Pareto points of the zoomed front, as a share of their span.
ZOOM_MARGIN = 0.15


# ---- numbers for the page -------------------------------------------------------------------------
def _mm(x):
    """Positions or lengths [m] → mm, 0.1 mm."""
    return _r(1000.0 * np.asarray(x, dtype=np.float64), 1)


def _zoom(values, margin: float = ZOOM_MARGIN):
    """An axis range around ``values`` (the Pareto points) with ``margin`` of their span on each side."""
    v = np.asarray([x for x in values if x is not None and np.isfinite(x)], dtype=np.float64)
    if not len(v):
        return None
    lo, hi = float(v.min()), float(v.max())
    span = hi - lo if hi > lo else max(abs(hi) * 0.05, 1e-9)
    return [lo - margin * span, hi + margin * span]


def _objective_values(table, name: str) -> np.ndarray:
    return DISPLAY[name][0] * table[P.OBJECTIVE_COLUMNS[name]].to_numpy(dtype=np.float64)


def _key(k) -> str:
    return str(k)


# ---- the designs as the page shows them -----------------------------------------------------------
def _export_command(run_dir: Path, key) -> str:
    rd = run_dir.as_posix()
    stem = "recommended" if key == "recommended" else f"trial_{key}"
    return (f"exodesign export {shlex.quote(rd)} --design {key} --format mjcf "
            f"--out {shlex.quote(rd + '/' + stem + '.xml')}")


def _fit_html(view, wearers, gaits) -> str:
    c = view["fit_counts"]
    s = f"<p>Fits <b>{c['searched'][0]} of {c['searched'][1]}</b> searched wearers"
    if c["held_out"][1]:
        s += f" and <b>{c['held_out'][0]} of {c['held_out'][1]}</b> held-out wearers"
    if c["outside_range"]:
        parts = ([f"{c['other_sizes']} belong to other sizes"] if c.get("other_sizes") else []) + (
            [f"{c['no_size']} to no size of the chart"] if c.get("no_size") else [])
        s += f" ({c['outside_range']} outside its height range: {', '.join(parts)})"
    s += ". Smallest margin: limit − the wearer's worst value, percentage points.</p>"
    s += ("<div class='scroll'><table class='fit'><thead><tr><th>gait</th><th>wearer</th><th>height [cm]</th>"
          "<th>set</th><th>fits</th><th>smallest margin [points]</th><th>at</th></tr></thead><tbody>")
    for g in gaits:
        w, f = wearers[g], view["fit"][g]
        order = np.argsort(np.asarray(f["worst_margin"], float), kind="stable")
        for i in order:
            fits = f["fits"][i]
            cell = (f.get("outside") or ["other size"] * len(f["fits"]))[i] if fits is None else ("✓" if fits else "✗")
            cls = "" if fits is None else (" class='ok'" if fits else " class='bad'")
            s += (f"<tr><td>{g}</td><td>{html.escape(str(w['subject_id'][i]))}</td>"
                  f"<td>{100 * w['height_m'][i]:.1f}</td><td>{'held out' if w['held_out'][i] else 'searched'}</td>"
                  f"<td{cls}>{cell}</td><td>{100 * f['worst_margin'][i]:.2f}</td><td>{html.escape(f['worst'][i])}</td></tr>")
    return s + "</tbody></table></div>"


def _margins_html(view) -> str:
    s = ("<table class='margins'><thead><tr><th>muscle</th><th>size</th><th>rest length [mm]</th>"
         "<th>max contraction / limit [%]</th><th>margin [points]</th><th>max stretch / limit [%]</th>"
         "<th>margin [points]</th><th>worst wearer (contraction / stretch)</th></tr></thead><tbody>")
    for m, r in enumerate(view["margins"]):
        def pts(v):
            return f"<td class='{'bad' if v < 0 else 'ok'}'>{100 * v:.2f}</td>"
        s += (f"<tr><td>{html.escape(str(r['muscle']))}</td><td>{view['sizes'][m] or '–'}</td>"
              f"<td>{1000 * view['rest_length_m'][m]:.1f}</td>"
              f"<td>{100 * r['max_contraction']:.1f} / {100 * r['contraction_limit']:.0f}</td>{pts(r['contraction_margin'])}"
              f"<td>{100 * r['max_stretch']:.1f} / {100 * r['stretch_limit']:.0f}</td>{pts(r['stretch_margin'])}"
              f"<td>{html.escape(str(r['worst_contraction_subject']))} / "
              f"{html.escape(str(r['worst_stretch_subject']))}</td></tr>")
    return s + "</tbody></table>"


def _page_design(run_dir: Path, key, view, views, trial: int, label: str, kind: str, objectives: list) -> dict:
    st = {}
    for g, s in view["stick"].items():
        # the leg's joints are the page's (``legs``: the same wearer and cycle for every design); the
        # page splits each path into muscle and tendon as views.split_path does
        st[g] = {"pelvis": _mm(s["pelvis"]),
                 "points": rounded_parts([[1000.0 * np.asarray(part, dtype=np.float64) for part in frame]
                                          for frame in s["points"]], 1),
                 "tendon_mm": _r(1000.0 * np.asarray(s["tendon_length_m"], dtype=np.float64), 1),
                 "eps": _r(100.0 * np.asarray(s["length_change"]), 2)}
    curves = {}
    for g, c in view["curves"].items():
        curves[g] = {"n": int(c["n_subjects"]),
                     "eps": {k: _r(100.0 * np.asarray(c["length_change"][k]).T, 2) for k in ("mean", "low", "high")},
                     "vel": {k: _r(np.asarray(c["velocity"][k]).T, 4) for k in ("mean", "low", "high")}}
        w = c.get("worst")
        if w is not None:            # the wearers who set the margins: their curves, each muscle's own
            curves[g]["worst"] = {"contraction": _r(100.0 * np.asarray(w["contraction"]).T, 2),
                                  "stretch": _r(100.0 * np.asarray(w["stretch"]).T, 2),
                                  "contraction_subject": list(w["contraction_subject"]),
                                  "stretch_subject": list(w["stretch_subject"])}
    lim = view["limits"]
    margins = view["margins"]
    return {
        "key": _key(key), "trial": int(trial), "label": label, "kind": kind, "objectives": objectives,
        "export": _export_command(run_dir, key), "sizes": view["sizes"],
        "limits": {"contraction": _r(100 * lim["max_contraction"], 2), "stretch": _r(100 * lim["max_stretch"], 2),
                   "sizing_contraction": _r(100 * lim["sizing_contraction"], 2),
                   "sizing_stretch": _r(100 * lim["sizing_stretch"], 2)},
        "height_range_cm": None if view["height_range_m"] is None else _r(100 * np.asarray(view["height_range_m"]), 1),
        "stick": st, "curves": curves,
        "fit_counts": view["fit_counts"],
        "min_margin": [min((r["contraction_margin"] for r in margins), default=None),
                       min((r["stretch_margin"] for r in margins), default=None)],
        "margins_pts": [[_r(100 * r["contraction_margin"], 2), _r(100 * r["stretch_margin"], 2)] for r in margins],
        "fit_html": _fit_html(view, views["wearers"], views["gaits"]), "margins_html": _margins_html(view),
    }


#: The leg's points of the stick figures, the same for every design (the wearer and cycle are the page's).
LEG_POINTS = ("hip", "knee", "ankle", "heel", "toe")


def _legs(views) -> dict:
    """{gait: {joint: [F, 2] mm}} of the stick figures' leg, one for every design; checked equal."""
    legs: dict = {}
    for view in views["designs"].values():
        for g, s in view["stick"].items():
            mine = {n: _mm(s[n]) for n in LEG_POINTS}
            if legs.setdefault(g, mine) != mine:
                raise ValueError(f"the stick figures' leg differs between designs ({g})")
    return legs


def _stick_bounds(designs: dict, legs: dict) -> list:
    """[xmin, xmax, zmin, zmax] mm over every frame of the leg and of every design shown."""
    xs, zs = [], []
    for leg in legs.values():
        for n in LEG_POINTS:
            a = np.asarray(leg[n], float)
            xs.append(a[:, 0])
            zs.append(a[:, 1])
    for d in designs.values():
        for s in d["stick"].values():
            for frame in s["points"]:
                for part in frame:
                    a = np.asarray(part, float)
                    xs.append(a[:, 0])
                    zs.append(a[:, 1])
    if not xs:
        return [-500.0, 500.0, -1000.0, 200.0]
    x, z = np.concatenate(xs), np.concatenate(zs)
    return [float(x.min()) - 40, float(x.max()) + 40, float(z.min()) - 40, float(z.max()) + 40]


# ---- figures (Plotly, built here, drawn by the page) -----------------------------------------------
def _marker_traces(marks, dims, three_d: bool) -> list:
    """The page's named markers (``marks``: dicts with ``name``, ``values`` {objective: display
    value}, ``key`` (the design a click selects; None: not clickable), ``symbol``, ``color``,
    ``size``), each one trace with its own legend entry."""
    kind = "scatter3d" if three_d else "scatter"
    out = []
    for m in marks:
        t = {"type": kind, "mode": "markers", "name": m["name"],
             "marker": {"size": m["size"] * (0.6 if three_d else 1.0), "symbol": m["symbol"], "color": m["color"],
                        "line": {"width": 2 if "open" in m["symbol"] else 1, "color": m.get("line", "#000")}}}
        for ax, o in zip("xyz", dims):
            t[ax] = [m["values"][o]]
        if m["key"] is None:
            t["hoverinfo"] = "skip"
        else:
            t["customdata"] = [m["key"]]
            t["hovertemplate"] = (m["name"] + "<br>" + "<br>".join(f"{DISPLAY[o][2]}: %{{{ax}}}" for ax, o in zip("xyz", dims))
                                  + "<br>(click: select, shift-click: compare)<extra></extra>")
        out.append(t)
    return out


def _front_traces(table, dims, pareto_mask, keys, marks, three_d: bool, set_label: str):
    """Traces: infeasible (coloured by their constraint violation), feasible dominated, the Pareto
    set, then the named markers (:func:`_marker_traces`) and (3-D) the selection; the 2-D plots
    mark the selection with shapes. Every trial is drawn; the faded ones take no click (the page's
    click goes to the nearest design)."""
    feas = table["feasible"].to_numpy(dtype=bool)
    vals = [_objective_values(table, d) for d in dims]
    number = table["number"].to_numpy()
    kind = "scatter3d" if three_d else "scatter"
    axes = "xyz"
    hover_xyz = "".join(f"<br>{DISPLAY[o][2]}: %{{{ax}}}" for ax, o in zip(axes, dims))
    finite = np.logical_and.reduce([np.isfinite(v) for v in vals])

    def trace(mask, name, marker, custom=None, hover=""):
        mask = mask & finite
        t = {"type": kind, "mode": "markers", "name": name, "marker": marker,
             "text": [str(int(n)) for n in number[mask]],
             "hovertemplate": "trial %{text}" + hover_xyz + hover + "<extra>" + name + "</extra>"}
        for ax, v in zip(axes, vals):
            t[ax] = _r(v[mask], 6)
        if custom is not None:
            t["customdata"] = custom
        return t

    small = 3 if three_d else 5
    dominated = feas & ~pareto_mask
    bad = ~feas & finite
    viol = np.log10(np.maximum(table["total_violation"].to_numpy(dtype=np.float64)[bad], 1e-12))
    inf_marker = {"size": small, "opacity": 0.45, "color": _r(viol, 2), "colorscale": [[0, "#d9d9d9"], [1, "#b2182b"]],
                  "showscale": False}
    out = [trace(~feas, f"infeasible ({int(bad.sum())}; redder: larger violation)", inf_marker,
                 hover="<br>log₁₀ Σ violation: %{marker.color}"),
           trace(dominated, f"dominated ({int((dominated & finite).sum())})",
                 {"size": small + 1, "color": "#1f77b4", "opacity": 0.35}),
           trace(pareto_mask, f"{set_label} ({int(pareto_mask.sum())})",
                 {"size": 7 if three_d else 10, "color": "#ff7f0e", "line": {"width": 1, "color": "#333"}},
                 custom=[k for k, f in zip(keys, finite[pareto_mask]) if f],
                 hover="<br>(click: select, shift-click: compare)")]
    out += _marker_traces(marks, dims, three_d)
    if three_d:
        sel = {"type": kind, "mode": "markers", "name": "selected", "hoverinfo": "skip",
               "marker": {"size": 12, "color": list(SLOT_COLORS[:1]), "symbol": "circle-open"}, "x": [], "y": [], "z": []}
        out.append(sel)
    return out


def _axis_title(o: str) -> str:
    """A front's axis title: the objective's short label and which way is better."""
    return DISPLAY[o][2] + (" (higher is better)" if "higher is better" in DISPLAY[o][1] else " (lower is better)")


def _ranges(values_of: dict, objectives) -> dict:
    return {o: _zoom(values_of[o]) for o in objectives}


def _front_figures(table, objectives, both_rows, marks, set_label: str) -> tuple[list, dict | None]:
    """The 2-D projections of each objective pair and, with three or more objectives, a 3-D view,
    each zoomed to the designs shown (``both_rows``) and the markers, with the whole range of the
    trials as the other view (``ranges``: ``zoom`` and ``whole``, the page's toggle)."""
    numbers = set(int(n) for n in both_rows["number"])
    pareto = table["number"].isin(numbers).to_numpy()
    keys = [str(int(n)) for n in table["number"].to_numpy()[pareto]]      # customdata: the design keys
    figs = []
    shown = {o: np.concatenate([_objective_values(both_rows, o), [m["values"][o] for m in marks]]) for o in objectives}
    zoom_of = _ranges(shown, objectives) if len(both_rows) else {}
    ctx = table[table["feasible"]] if table["feasible"].any() else table     # the whole view: every feasible trial
    whole_of = {o: _zoom(np.concatenate([_objective_values(ctx, o), shown[o]]), 0.04) for o in objectives}
    for a, b in combinations(objectives, 2):
        xaxis: dict = {"title": {"text": _axis_title(a)}}
        yaxis: dict = {"title": {"text": _axis_title(b)}}
        layout = {"xaxis": xaxis, "yaxis": yaxis, "font": {"size": 13},
                  "margin": {"l": 75, "r": 10, "t": 34, "b": 50}, "height": 500, "template": "plotly_white",
                  "legend": {"font": {"size": 12}, "orientation": "h", "y": -0.17, "yanchor": "top"},
                  "hovermode": "closest", "title": {"text": f"{a} vs {b}", "font": {"size": 14}}}
        if zoom_of:
            xaxis["range"], yaxis["range"] = zoom_of[a], zoom_of[b]
        figs.append({"dims": [a, b], "data": _front_traces(table, (a, b), pareto, keys, marks, False, set_label),
                     "layout": layout,
                     "ranges": {"zoom": [zoom_of.get(a), zoom_of.get(b)], "whole": [whole_of[a], whole_of[b]]}})
    three = None
    if len(objectives) >= 3:
        dims = tuple(objectives[:3])
        scene = {ax + "axis": {"title": {"text": DISPLAY[o][2], "font": {"size": 12}},
                               **({"range": zoom_of[o]} if zoom_of else {})}
                 for ax, o in zip("xyz", dims)}
        three = {"dims": list(dims), "data": _front_traces(table, dims, pareto, keys, marks, True, set_label),
                 "ranges": {"zoom": [zoom_of.get(o) for o in dims], "whole": [whole_of[o] for o in dims]},
                 "layout": {"scene": scene, "height": 560, "margin": {"l": 10, "r": 10, "t": 34, "b": 10},
                            "template": "plotly_white", "legend": {"font": {"size": 12}}, "font": {"size": 12},
                            "title": {"text": " vs ".join(dims), "font": {"size": 14}}}}
    return figs, three


def _parcoords(table, problem, both_rows) -> tuple[dict, str]:
    """Parallel coordinates of objectives (display units) and design variables (mm), the Pareto set
    on top; every feasible trial, and at most ``PARCOORDS_INFEASIBLE`` infeasible ones (evenly
    spaced by trial number: WebGL in software draws 5,000 lines in about 10 s). Returns the figure
    and a sentence saying what is drawn."""
    space = problem.space
    feas = table["feasible"].to_numpy(dtype=bool)
    pareto = table["number"].isin(set(int(n) for n in both_rows["number"])).to_numpy()
    cat = np.where(pareto, 2, np.where(feas, 1, 0))
    bad = np.flatnonzero(cat == 0)
    keep = np.ones(len(table), dtype=bool)
    if len(bad) > PARCOORDS_INFEASIBLE:
        keep[bad] = False
        keep[bad[np.unique(np.linspace(0, len(bad) - 1, PARCOORDS_INFEASIBLE).round().astype(int))]] = True
    n_bad = int((keep & (cat == 0)).sum())
    said = (f"{int((cat > 0).sum())} feasible and {n_bad} of {len(bad)} infeasible trials"
            + (" (evenly spaced by trial number)" if n_bad < len(bad) else ""))
    order = np.flatnonzero(keep)[np.argsort(cat[keep], kind="stable")]
    t = table.iloc[order]
    dims: list[dict] = []
    muscle_of: list[str | None] = []
    for o in problem.objective_names:
        v = _objective_values(t, o)
        dims.append({"label": DISPLAY[o][2], "values": _r(v, 5)})
        muscle_of.append(None)
    for var in space.variables:
        dims.append({"label": f"{var.name} [mm]", "values": _mm(t[var.name].to_numpy(dtype=np.float64))})
        muscle_of.append(MUSCLE_NAMES[var.muscle])
    for n, (i, choices) in zip(space.size_names, space.size_choices):
        idx = [list(choices).index(str(v)) if str(v) in choices else -1 for v in t[n]]
        dims.append({"label": n, "values": idx, "tickvals": list(range(len(choices))), "ticktext": list(choices)})
        muscle_of.append("size")
    n_obj = len(problem.objective_names)
    objs = list(range(n_obj))
    groups = [["objectives and catalogue sizes", objs + [j for j, m in enumerate(muscle_of) if m == "size"]]]
    groups += [[f"objectives and {m}'s attachments", objs + [j for j, k in enumerate(muscle_of) if k == m]]
               for m in MUSCLE_NAMES if m in muscle_of]
    groups.append([f"everything ({len(dims)} axes)", list(range(len(dims)))])
    data = [{"type": "parcoords", "dimensions": dims, "labelangle": -25, "labelside": "top",
             "labelfont": {"size": 12}, "tickfont": {"size": 11}, "rangefont": {"size": 10},
             "line": {"color": [int(c) for c in cat[order]], "cmin": 0, "cmax": 2, "showscale": False,
                      "colorscale": [[0, "#c9c9c9"], [0.5, "#6fa8dc"], [1, "#ff7f0e"]]}}]
    return {"data": data, "groups": groups, "trials": [int(n) for n in t["number"]],
            "layout": {"height": 480, "margin": {"l": 70, "r": 70, "t": 130, "b": 30}, "template": "plotly_white",
                       "font": {"size": 12}}}, said


def _sensitivity_figure(analysis) -> dict | None:
    """The built design's attachment tolerances (− and + [mm], ``tolerances.csv``) and the
    derivative of each muscle's smallest contraction and stretch margin with each coordinate
    [points/mm]: which coordinates matter, smallest tolerance first. None without a built design."""
    v = analysis.verdict
    if v is None or v.get("tolerances") is None or not len(v["tolerances"]):
        return None
    t = smallest_first(v["tolerances"])
    cap = float(t.attrs.get("search_m", SEARCH_M))
    names = [f"{r.muscle} {r.point} {r.coordinate}" for r in t.itertuples()]

    def capped(x):
        x = np.asarray(x, dtype=np.float64)
        return _r(1000 * np.where(np.isfinite(x), x, cap), 2), [("" if np.isfinite(u) else f" (no limit within {1000 * cap:g} mm)")
                                                              for u in x]
    minus, mtext = capped(t["tolerance_minus_m"])
    plus, ptext = capped(t["tolerance_plus_m"])
    data = [{"type": "bar", "orientation": "h", "y": names, "x": [-u for u in minus], "name": "− tolerance [mm]",
             "marker": {"color": "#6baed6"}, "text": mtext, "hovertemplate": "%{y}: −%{customdata} mm%{text}<extra></extra>",
             "customdata": minus, "textposition": "none"},
            {"type": "bar", "orientation": "h", "y": names, "x": plus, "name": "+ tolerance [mm]",
             "marker": {"color": "#2171b5"}, "text": ptext, "hovertemplate": "%{y}: +%{x} mm%{text}<extra></extra>",
             "textposition": "none"}]
    for col, name, color in (("d_contraction_margin_per_mm", "d(contraction margin)/d(coordinate)", "#d95f02"),
                             ("d_stretch_margin_per_mm", "d(stretch margin)/d(coordinate)", "#7570b3")):
        data.append({"type": "bar", "orientation": "h", "y": names, "x": _r(100 * t[col].to_numpy(dtype=np.float64), 3),
                     "name": name + " [points/mm]", "marker": {"color": color}, "xaxis": "x2", "yaxis": "y2",
                     "hovertemplate": "%{y}: %{x} points/mm<extra>" + name + "</extra>"})
    h = 140 + 22 * len(names)
    return {"data": data, "layout": {
        "height": h, "template": "plotly_white", "barmode": "overlay", "font": {"size": 12},
        "margin": {"l": 230, "r": 20, "t": 40, "b": 50}, "legend": {"orientation": "h", "y": 1.0, "yanchor": "bottom"},
        "xaxis": {"domain": [0, 0.47], "title": {"text": "tolerance: − / + [mm] (bars at the edge: no limit within the search)"},
                  "range": [-1000 * cap * 1.05, 1000 * cap * 1.05]},
        "yaxis": {"autorange": "reversed", "automargin": True},
        "xaxis2": {"domain": [0.53, 1], "title": {"text": "margin change per mm [points/mm]"}, "zeroline": True},
        "yaxis2": {"autorange": "reversed", "anchor": "x2", "showticklabels": False, "matches": "y"}}}


def _convergence_html(analysis) -> str:
    """The run's convergence verdict and first feasible generation, as ``report.md`` says them."""
    conv = analysis.convergence
    if not conv:
        return ""
    first = conv["first_feasible_generation"]
    said = (f"No feasible design in {conv['generations']} generations" if first is None else
            f"First feasible design in generation {first} of {conv['generations']}")
    return (f"<p id='convergence-said'><b>{html.escape(said)}</b>; {inline_html(conv['sentence'])}.</p>")


def _hypervolume_figure(views, hv) -> dict:
    hist = views.get("hypervolume_history") or {}
    names = [n for n in hist if len(hist[n])]
    data, layout = [], {"height": 150 + 170 * max(len(names), 1), "template": "plotly_white", "showlegend": True,
                        "margin": {"l": 80, "r": 60, "t": 20, "b": 50},
                        "grid": {"rows": max(len(names), 1), "columns": 1, "pattern": "independent"}}
    for i, name in enumerate(names):
        h = hist[name]
        ax = "" if i == 0 else str(i + 1)
        data.append({"type": "scatter", "mode": "lines+markers", "name": f"{name}: hypervolume",
                     "x": [int(g) for g in h["generation"]], "y": [float(f"{v:.6g}") for v in h["hypervolume"]],
                     "xaxis": "x" + ax, "yaxis": "y" + ax, "customdata": [int(n) for n in h["n_front"]],
                     "text": [int(n) for n in h["n_trials"]],
                     "hovertemplate": "generation %{x}: %{y:.4g} (%{customdata} on the front, %{text} trials)"})
        units = hv.get(name, {}).get("units", "")
        layout["yaxis" + ax] = {"title": {"text": f"{name} [{units}]", "font": {"size": 11}}, "rangemode": "tozero"}
        layout["xaxis" + ax] = {"title": {"text": "generation" if i == len(names) - 1 else ""}}
    return {"data": data, "layout": layout}


# ---- the page --------------------------------------------------------------------------------------
def _pareto_table_html(analysis, page_designs: dict, order: list) -> str:
    problem = analysis.problem
    head = (["design"] + [DISPLAY[o][2] for o in problem.objective_names] + list(problem.space.size_names)
            + ["Σ rest length [mm]", "smallest contraction margin [points]", "smallest stretch margin [points]",
               "searched wearers fitted", "held-out wearers fitted"])
    s = "<table id='pareto-table'><thead><tr>" + "".join(f"<th>{html.escape(h)}</th>" for h in head) + "</tr></thead><tbody>"
    for key in order:
        d = page_designs[key]
        cells = [html.escape(d["label"])]
        cells += [objective_text(o, d["objective_values"][o]) for o in problem.objective_names]
        cells += [html.escape(str(x)) for x in d["sizes_searched"]]
        cells += [f"{d['rest_sum_mm']:.0f}"]
        cells += ["–" if m is None else f"{100 * m:.2f}" for m in d["min_margin"]]
        c = d["fit_counts"]
        cells += [f"{c['searched'][0]} / {c['searched'][1]}",
                  f"{c['held_out'][0]} / {c['held_out'][1]}" if c["held_out"][1] else "–"]
        s += f"<tr data-key='{html.escape(key)}' data-trial='{d['trial']}'>" + "".join(f"<td>{c}</td>" for c in cells) + "</tr>"
    return s + "</tbody></table>"


def _summary_html(analysis) -> str:
    a = analysis
    c = a.counts
    s = (f"<p>{c.get('complete', 0)} complete trials, <b>{c.get('feasible', 0)} feasible</b>; objectives "
         + ", ".join(f"<code>{o}</code>" for o in a.problem.objective_names) + ".")
    sets = {n: tuple(sorted(int(x) for x in ps.trials["number"])) for n, ps in a.sets.items()}
    if len(sets) > 1 and len(set(sets.values())) == 1:
        s += (f" The {', '.join(sets)} Pareto sets are identical ({len(next(iter(sets.values())))} designs); "
              "the table shows them once.")
    else:
        s += " Pareto sets: " + ", ".join(f"{n} {len(v)}" for n, v in sets.items()) + " designs (the table shows <code>both</code>)."
    rec = a.recommended
    built = a.verdict["built"] if a.verdict is not None else None
    if rec is not None:
        if rec["feasible"] and built is not None:
            s += (f" Recommended: <b><code>{built['design_file']}</code></b>, the geometry of search trial "
                  f"{built['trial']}: <a href='#build'>Build this</a>, below.")
        elif rec["feasible"]:
            s += f" Recommended: the geometry of <b>trial {rec['trial']}</b>."
        else:
            s += f" <b>No feasible design</b>: the least-infeasible trials are shown (trial {rec['trial']} first)."
    return s + "</p>"


def _marks(a, tab, objectives, built, knee, set_name: str) -> list:
    """The fronts' named markers: the built design at its own objectives (a click selects it), the
    search trial it came from and the knee of the Pareto set (rings around their Pareto points);
    without a built design the recommended or least-infeasible trial."""
    rec = a.recommended

    def at(trial):
        r = tab.loc[int(trial)]
        return {o: _r(DISPLAY[o][0] * r[P.OBJECTIVE_COLUMNS[o]], 6) for o in objectives}

    marks = []
    if built is not None:
        marks.append({"name": "built design (recommended.yaml)",
                      "values": {o: _r(DISPLAY[o][0] * built["objectives"][o], 6) for o in objectives},
                      "key": "recommended", "symbol": "star", "color": "#ffd700", "size": 18})
        marks.append({"name": f"its search trial {built['trial']}", "values": at(built["trial"]),
                      "key": None, "symbol": "square-open", "color": "#000", "line": "#000", "size": 16})
    elif rec is not None:
        feasible = bool(rec["feasible"])
        marks.append({"name": f"recommended: trial {rec['trial']}" if feasible else f"least infeasible: trial {rec['trial']}",
                      "values": at(rec["trial"]), "key": "recommended" if feasible else str(int(rec["trial"])),
                      "symbol": "star", "color": "#ffd700", "size": 18})
    if set_name == "both" and knee is not None and int(knee) in tab.index:
        marks.append({"name": f"knee: trial {int(knee)}", "values": at(knee), "key": None,
                      "symbol": "diamond-open", "color": "#2ca02c", "line": "#2ca02c", "size": 17})
    return marks


def page_data(run_dir, analysis, views) -> tuple[dict, dict, str]:
    """(data, figures, Pareto-table HTML) of the page: every number in display units."""
    a = analysis
    run_dir = Path(run_dir)
    problem = a.problem
    objectives = list(problem.objective_names)
    table = a.table
    set_name = views.get("set", "both")
    rows = a.sets["both"].trials if set_name == "both" else a.least
    rec = a.recommended
    built = a.verdict["built"] if a.verdict is not None else None
    knee = a.sets["both"].knee_trial
    tab = table.set_index("number")
    legs = _legs(views)
    designs, order = {}, []
    for key, view in views["designs"].items():
        if key == "recommended":
            trial = int(a.answer.trial) if a.answer is not None else int(rec["trial"])
            rng = view["height_range_m"]
            label = (f"recommended: built design (geometry of {a.answer.candidate_name if a.answer is not None else trial}"
                     + (f", {100 * rng[0]:.0f}–{100 * rng[1]:.0f} cm" if rng else "") + ")")
            kind = "recommended"
        else:
            trial = int(key)
            label = f"trial {trial}" + (" ★ knee" if trial == knee else "")
            kind = "pareto" if set_name == "both" else "least_infeasible"
        r = tab.loc[trial]
        values = ({o: float(v) for o, v in built["objectives"].items()} if key == "recommended" and built is not None
                  else {o: float(r[P.OBJECTIVE_COLUMNS[o]]) for o in objectives})
        objs = [_r(DISPLAY[o][0] * values[o], 6) for o in objectives]
        d = _page_design(run_dir, key, view, views, trial, label, kind, objs)
        d["objective_values"] = values
        d["objective_text"] = [objective_text(o, values[o]) for o in objectives]
        d["short"] = "built design" if key == "recommended" else f"trial {trial}"
        d["file"] = ("designs/recommended.yaml" if key == "recommended" else
                     f"designs/{'both' if set_name == 'both' else 'least_infeasible'}_{trial}.yaml")
        d["front"] = (objs if key == "recommended" and built is not None     # where the plots draw it
                      else [_r(DISPLAY[o][0] * r[P.OBJECTIVE_COLUMNS[o]], 6) for o in objectives])
        d["sizes_searched"] = ([view["sizes"][i] for i, _ in problem.space.size_choices] if key == "recommended"
                               else [r[n] for n in problem.space.size_names])
        d["rest_sum_mm"] = float(1000 * np.sum(view["rest_length_m"]))
        designs[_key(key)] = d
        order.append(_key(key))
    if "recommended" in order:                      # the recommended design first
        order.remove("recommended")
        order.insert(0, "recommended")
    label = "Pareto set, all objectives" if set_name == "both" else "least infeasible (NOT feasible)"
    fronts, three = _front_figures(table, objectives, rows, _marks(a, tab, objectives, built, knee, set_name), label)
    parcoords, drawn = _parcoords(table, problem, rows)
    figures = {"fronts": fronts, "three": three, "parcoords": parcoords, "parcoords_drawn": drawn,
               "hypervolume": _hypervolume_figure(views, a.hypervolume), "sensitivity": _sensitivity_figure(a)}
    data = {
        "study": a.study.name, "run_dir": run_dir.as_posix(), "objectives": objectives,
        "objective_labels": [DISPLAY[o][2] for o in objectives],
        "muscles": list(MUSCLE_NAMES), "muscle_colors": list(MUSCLE_COLORS), "slot_colors": list(SLOT_COLORS),
        "gaits": list(views["gaits"]), "height_cm": round(100 * views["height_m"], 1),
        "frame_phase": {g: _r(100 * np.asarray(v), 1) for g, v in views["frame_phase"].items()},
        "phase": {g: _r(100 * np.asarray(v), 1) for g, v in views["phase"].items()},
        "angles_deg": {g: _r(np.degrees(np.asarray(v)), 1) for g, v in views["angles"].items()},
        "designs": designs, "order": order, "initial": order[0] if order else None,
        "legs": legs, "stick_bounds": _stick_bounds(designs, legs),
    }
    return data, figures, _pareto_table_html(a, designs, order) if order else "<p>No design to show.</p>"


def _embedded_html(views, shown: int) -> str:
    """The sentence saying which Pareto designs' views the page embeds, when not all."""
    n = int(views.get("n_set", shown))
    if views.get("set", "both") != "both" or n <= shown:
        return ""
    return (f"<p class='note' id='embedded'>The page embeds the curves, stick figures and fit of {shown} of the {n} "
            "Pareto designs, spread over the front (its knee and the recommended design's trial among them); "
            "every design's file is in <code>designs/</code> (<code>both_&lt;trial&gt;.yaml</code>).</p>")


def render_report_html(run_dir, analysis, views) -> str:
    """The page's HTML (Plotly's JavaScript embedded)."""
    data, figures, table_html = page_data(run_dir, analysis, views)
    a = analysis
    n_front = len(figures["fronts"])
    fronts = "".join(f"<div class='plot front' id='front-{i}'></div>" for i in range(n_front))
    groups = "".join(f"<option value='{i}'>{html.escape(g[0])}</option>" for i, g in enumerate(figures["parcoords"]["groups"]))
    sens = figures["sensitivity"] is not None
    body = f"""
<header><h1>exodesign optimize — {html.escape(a.study.name)}</h1>{_summary_html(a)}</header>
{build_card_html(run_dir, a)}
<p class='note'>Click a design (a Pareto point, the built design's star or a table row) to select it; shift-click
adds it side by side (up to three). Objectives in display units; length change ε in % of rest length (&gt; 0
stretch), margins in percentage points, lengths in mm, heights in cm, angles in degrees.</p>
<section id='front'><h2>The front</h2>{_embedded_html(views, len(data["designs"]) - ("recommended" in data["designs"]))}
<div class='controls'><label><input type='checkbox' id='show-others' checked> show dominated and infeasible trials
(faded; they take no click; the legend hides each group)</label>
<button id='zoom-toggle' type='button'>show the whole range</button>
<span id='zoom-said' class='note'>zoomed to the Pareto set and the markers</span></div>
<p id='no-views' class='note' role='status'></p>
<div id='front-layout'><div class='grid fronts'>{fronts}</div>
<aside id='compare'><h3>Selected designs</h3><div id='compare-table'></div>
<p class='note'><a href='#detail'>their curves, stick figures and fit per wearer ↓</a></p></aside></div>
<div class='plot' id='front-3d'></div></section>
<section id='parallel'><h2>Parallel coordinates</h2><p class='note'>Objectives and design variables of
{html.escape(figures["parcoords_drawn"])} (orange: the Pareto set, blue: feasible, grey: infeasible). Drag along
an axis to brush: the table of Pareto designs and the fronts keep only the designs inside every brush (the
built design by its search trial).</p>
<div class='controls'><label>axes: <select id='pc-group'>{groups}</select></label>
<button id='pc-clear' type='button'>clear the brushes</button> <span id='brush-said' class='note' role='status'></span></div>
<div class='plot' id='parcoords'></div></section>
{"<section id='sensitivity'><h2>Sensitivity of the built design</h2><p class='note'>Left: how far each attachment coordinate of <code>designs/recommended.yaml</code> may be off on its own, each way, before some wearer of its range reaches a McKibben limit (<code>tolerances.csv</code>; smallest first). Right: how fast each muscle's smallest contraction and stretch margin changes with the coordinate (exact central differences, percentage points per mm): the coordinates that matter most.</p><div class='plot' id='sensitivity-plot'></div></section>" if sens else ""}
<section id='convergence'><h2>Hypervolume per generation</h2>{_convergence_html(a)}<p class='note'>Of the feasible
front after each generation, in the minimised form, up to the reference point of <code>exodesign.optimize.pareto</code>.</p>
<div class='plot' id='hypervolume'></div></section>
<section id='designs'><h2>Pareto designs</h2>{table_html}</section>
<section id='detail'><h2>Selected designs</h2>
<div class='controls'>gait: {''.join(f"<label><input type='radio' name='gait' value='{g}'{' checked' if i == 0 else ''}> {g}</label>" for i, g in enumerate(data['gaits']))}
<button id='play'>pause</button> <span id='phase-readout'></span></div>
<div id='columns'></div></section>
"""
    return html_page(f"exodesign — {a.study.name}", body, css=_CSS, data={"exo-data": data, "exo-figures": figures},
                     script=_JS, body_attrs='data-selected-trial="" data-ready="0"', packed=True)


def write_report_html(run_dir, analysis, views) -> str:
    """Write ``report.html`` into ``run_dir`` atomically; returns its file name."""
    return write_text(Path(run_dir) / REPORT_HTML, render_report_html(run_dir, analysis, views))


_CSS = asset("report.css")

_JS = asset("report.js")
