"""``report.html``: the interactive results page of a run folder, one self-contained file.

:func:`write_report_html` writes what :func:`exodesign.optimize.results.analyse_run` and
:func:`exodesign.optimize.views.run_views` computed (SI inside; this module converts to the
display units, each labelled: objectives as in ``markdown.DISPLAY``, length changes in % of rest
length, margins in percentage points, lengths in mm, heights in cm, angles in degrees). Plotly's
JavaScript is embedded (``plotly.offline.get_plotlyjs``): the page needs no network; the frame and
the shared style are :mod:`exodesign.report.html_page`'s (as ``sweep.html``'s).

The page: the front zoomed (each objective pair and a 3-D view; dominated and infeasible trials
faded, hidden by a toggle or a legend click), parallel coordinates of objectives and design
variables (brushing), hypervolume per generation, the table of the Pareto designs; a click on a
design (a point or a table row; shift-click adds up to three side by side) selects it everywhere:
its animated stick figure, length-change curves with the McKibben limits, velocity curves, fit
per wearer, margins and the ``exodesign export`` command. ``<body data-selected-trial>`` holds the
selected trial (``data-selected-design``: its key, ``data-compare``: every key shown).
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
from .figures import MUSCLE_COLORS
from .build_card import _md_code, build_card_html
from .html_page import html_page, rounded as _r, rounded_parts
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
    dims, muscle_of = [], []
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
    t = v["tolerances"].sort_values(["tolerance_m", "tolerance_minus_m", "tolerance_plus_m"], kind="mergesort")
    cap = float(t.attrs.get("search_m", 0.02))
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
    return (f"<p id='convergence-said'><b>{html.escape(said)}</b>; {_md_code(conv['sentence'])}.</p>")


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


_CSS = """
#build{border:2px solid #1a7f37;border-radius:6px;padding:.2em 1em .8em;margin:.8em 0;background:#f6fbf7}
#build.none{border-color:#c62828;background:#fdf3f3} #build h2{border:none;margin-top:.5em}
#build .lead{font-size:1.08em} #build-sizes tr.built{background:#e3f4e7;font-weight:600}
.scroll-x{overflow-x:auto;max-width:100%}
#front-layout{display:grid;grid-template-columns:minmax(0,1fr) minmax(320px,30%);gap:12px;align-items:start}
#compare{position:sticky;top:0;max-height:100vh;overflow:auto;border-left:1px solid #ddd;padding-left:10px}
#compare h3{margin:.3em 0;font-size:1em} #compare-grid{table-layout:fixed;width:100%;font-size:.8em}
#compare-grid th,#compare-grid td{overflow-wrap:anywhere;word-break:break-word}
#compare-grid col.what{width:34%} #compare-grid tbody th{text-align:left;font-weight:normal;color:#444;position:static}
tr.brushed-out{display:none}
.grid.fronts{display:grid;grid-template-columns:repeat(auto-fill,minmax(460px,1fr));gap:8px}
#pareto-table tbody tr{cursor:pointer} #pareto-table tbody tr:hover{background:#fff4e0}
#pareto-table tr.selected{background:#ffe0e0;font-weight:600} #pareto-table tr.compared{background:#efe6ff}
.controls{margin:.4em 0} .controls label{margin-right:.8em}
#columns{display:grid;gap:14px} .col{border-top:4px solid #d62728;padding-top:4px;min-width:0;overflow-wrap:anywhere}
.col h3{font-size:1em;margin:.3em 0} .col .close{float:right;cursor:pointer;border:none;background:none;font-size:1.1em}
.cmd{font-family:ui-monospace,Menlo,Consolas,monospace;font-size:.8em;background:#f3f3f3;padding:4px;display:block;
 word-break:break-all;user-select:all}
canvas.stick{width:100%;max-width:420px;height:auto;border:1px solid #eee;display:block;box-sizing:border-box}
.eps-now{font-size:.8em} .scroll{max-height:260px;overflow:auto} .legend-bar{height:8px;width:200px;
 background:linear-gradient(90deg,#2ca02c,#e6c700 75%,#d62728);display:inline-block;vertical-align:middle}
"""

_JS = r"""
(async function () {
  'use strict';
  performance.mark('exo-start');
  const [D, FIG] = await Promise.all([exoUnpack('exo-data'), exoUnpack('exo-figures')]);
  window.EXO = {D: D, FIG: FIG};
  performance.mark('exo-parsed');
  const CFG = {displaylogo: false, responsive: true};
  const body = document.body;
  let selected = [], gait = D.gaits[0], frame = 0, playing = true, shift = false, last = 0;
  window.addEventListener('keydown', e => { if (e.key === 'Shift') shift = true; });
  window.addEventListener('keyup', e => { if (e.key === 'Shift') shift = false; });

  // ---- overview plots: fronts, 3-D, parallel coordinates (WebGL ones drawn when scrolled into view), hypervolume
  function drawn(gd) { gd.dataset.drawn = '1'; }
  function whenVisible(el, fn) {
    el.innerHTML = '<p class="note">drawing when shown…</p>';
    const io = new IntersectionObserver((es, o) => {
      if (es.some(e => e.isIntersecting)) { o.disconnect(); el.innerHTML = ''; fn(); }
    }, {rootMargin: '150px'});
    io.observe(el);
  }
  const PICK_PX = 14;           // a click within this many pixels of a design selects it, whatever lies on top
  const fronts = [];
  let whole = false;
  function nearestDesign(f, ev) {   // the design marker nearest the click (2-D), or the point clicked (3-D)
    const p = ev.points && ev.points[0];
    const own = p && p.customdata != null ? String(p.customdata) : null;
    if (f.three || !ev.event) return own;
    const L = f.gd._fullLayout, r = f.gd.getBoundingClientRect();
    const mx = ev.event.clientX - r.left - L._size.l, my = ev.event.clientY - r.top - L._size.t;
    let best = null, bd = PICK_PX;
    f.gd.data.forEach(t => {
      if (!t.customdata || t.visible === false || t.name === 'selected') return;
      t.x.forEach((x, i) => {
        const d = Math.hypot(L.xaxis.l2p(x) - mx, L.yaxis.l2p(t.y[i]) - my);
        if (d <= bd) { bd = d; best = String(t.customdata[i]); }
      });
    });
    return best !== null ? best : own;
  }
  function applyRange(f) {
    if (!f.ready) return;
    const R = f.ranges[whole ? 'whole' : 'zoom'];
    if (!R || R.some(r => !r)) return;
    if (f.three) Plotly.relayout(f.gd, {'scene.xaxis.range': R[0], 'scene.yaxis.range': R[1], 'scene.zaxis.range': R[2]});
    else Plotly.relayout(f.gd, {'xaxis.range': R[0], 'yaxis.range': R[1]});
  }
  function front(gd, fig) {
    const f = {gd: gd, dims: fig.dims, three: gd.id === 'front-3d', ranges: fig.ranges, ready: false};
    fronts.push(f);
    Plotly.newPlot(gd, fig.data, fig.layout, CFG).then(() => {   // restyled only once drawn
      f.ready = true;
      if (!others.checked) Plotly.restyle(gd, {visible: false}, [0, 1]);
      if (whole) applyRange(f);
      mark(f); brushFront(f); drawn(gd);
    });
    gd.on('plotly_click', ev => {
      const key = nearestDesign(f, ev), p = ev.points && ev.points[0];
      if (key !== null) select(key, shift || (ev.event && ev.event.shiftKey));
      const said = document.getElementById('no-views');
      said.textContent = key !== null && !(key in D.designs)
        ? 'trial ' + key + ': its views are not embedded (see above); its file: designs/both_' + key + '.yaml'
        : key === null && p ? 'trial ' + p.text + ' is not a design of the Pareto set (dominated or infeasible)' : '';
    });
  }
  FIG.fronts.forEach((f, i) => front(document.getElementById('front-' + i), f));
  const g3 = document.getElementById('front-3d');
  if (FIG.three) whenVisible(g3, () => front(g3, FIG.three)); else g3.remove();
  performance.mark('exo-fronts');
  const zoomBtn = document.getElementById('zoom-toggle');
  body.dataset.frontView = 'zoom';
  zoomBtn.addEventListener('click', () => {
    whole = !whole;
    body.dataset.frontView = whole ? 'whole' : 'zoom';
    zoomBtn.textContent = whole ? 'zoom to the Pareto set' : 'show the whole range';
    document.getElementById('zoom-said').textContent = whole ? 'the whole range of the feasible trials'
      : 'zoomed to the Pareto set and the markers';
    fronts.forEach(applyRange);
  });

  // ---- parallel coordinates: axis groups, brushes that filter the table and the fronts
  const PC = FIG.parcoords, pc = document.getElementById('parcoords'), brush = {};
  let pcDims = PC.groups[0][1], pass = null;
  function inRange(v, cr) { const rs = Array.isArray(cr[0]) ? cr : [cr]; return rs.some(r => v >= r[0] && v <= r[1]); }
  function pcPlot() {
    const base = PC.data[0];
    const dims = pcDims.map(i => Object.assign({}, base.dimensions[i], brush[i] ? {constraintrange: brush[i]} : {}));
    return Plotly.react(pc, [Object.assign({}, base, {dimensions: dims})], PC.layout, CFG).then(() => drawn(pc));
  }
  function readBrushes() {
    const dims = pc.data && pc.data[0].dimensions;
    if (!dims) return;
    pcDims.forEach((i, j) => {
      const cr = dims[j].constraintrange;
      if (cr && cr.length) brush[i] = cr; else delete brush[i];
    });
    applyBrush();
  }
  function applyBrush() {
    const keys = Object.keys(brush);
    pass = keys.length ? new Set() : null;
    if (pass) PC.trials.forEach((n, line) => {
      if (keys.every(i => inRange(PC.data[0].dimensions[i].values[line], brush[i]))) pass.add(String(n));
    });
    let shown = 0;
    rows.forEach(tr => {
      const out = pass !== null && !pass.has(tr.dataset.trial);
      tr.classList.toggle('brushed-out', out); if (!out) shown++;
    });
    body.dataset.brushed = pass === null ? '' : String(shown);
    document.getElementById('brush-said').textContent = pass === null ? '' :
      shown + ' of ' + rows.length + ' designs of the table and ' + pass.size + ' of ' + PC.trials.length +
      ' drawn trials inside the brushes';
    fronts.forEach(brushFront);
  }
  function brushFront(f) {          // 2-D fronts: the Pareto points outside the brushes faded
    if (!f.ready || f.three || (pass === null && !f.brushed)) return;
    // every point selected when the brushes are cleared (selectedpoints null breaks plotly's later autorange)
    const t = f.gd.data[2], idx = t.text.map((n, i) => pass === null || pass.has(n) ? i : -1).filter(i => i >= 0);
    f.brushed = pass !== null;
    Plotly.restyle(f.gd, {selectedpoints: [idx], 'unselected.marker.opacity': 0.12}, [2]);
  }
  function pcShow() {
    pcPlot().then(() => { if (!pc.dataset.listening) { pc.on('plotly_restyle', readBrushes); pc.dataset.listening = '1'; } });
  }
  whenVisible(pc, pcShow);
  document.getElementById('pc-group').addEventListener('change', e => {
    pcDims = PC.groups[+e.target.value][1];
    if (pc.dataset.drawn) pcShow();
  });
  document.getElementById('pc-clear').addEventListener('click', () => {
    Object.keys(brush).forEach(k => delete brush[k]);
    applyBrush(); if (pc.dataset.drawn) pcShow();
  });
  const sv = document.getElementById('sensitivity-plot');
  if (sv && FIG.sensitivity) whenVisible(sv, () => Plotly.newPlot(sv, FIG.sensitivity.data, FIG.sensitivity.layout, CFG).then(() => drawn(sv)));
  const hv = document.getElementById('hypervolume');
  Plotly.newPlot(hv, FIG.hypervolume.data, FIG.hypervolume.layout, CFG).then(() => drawn(hv));
  performance.mark('exo-overview');
  const others = document.getElementById('show-others');
  others.addEventListener('change', () => fronts.forEach(f => { if (f.ready) Plotly.restyle(f.gd, {visible: others.checked}, [0, 1]); }));
  const rows = Array.from(document.querySelectorAll('#pareto-table tbody tr'));
  rows.forEach(tr => tr.addEventListener('click', e => select(tr.dataset.key, e.shiftKey)));
  document.querySelectorAll('input[name=gait]').forEach(r => r.addEventListener('change', e => {
    gait = e.target.value; frame = 0; draw();
  }));
  const play = document.getElementById('play');
  play.addEventListener('click', () => { playing = !playing; play.textContent = playing ? 'pause' : 'play'; });

  // ---- selection
  function mark(f) {          // the selected designs' points: circles (2-D, cheap to redraw) or the last trace (3-D)
    if (!f || !f.ready) return;
    const at = selected.map(k => f.dims.map(o => D.designs[k].front[D.objectives.indexOf(o)]));
    if (f.three) {
      Plotly.restyle(f.gd, {x: [at.map(p => p[0])], y: [at.map(p => p[1])], z: [at.map(p => p[2])],
        'marker.color': [selected.map((k, i) => D.slot_colors[i])]}, [f.gd.data.length - 1]);
    } else {
      Plotly.relayout(f.gd, {shapes: at.map((p, i) => ({type: 'circle', xref: 'x', yref: 'y', xsizemode: 'pixel',
        ysizemode: 'pixel', xanchor: p[0], yanchor: p[1], x0: -13, x1: 13, y0: -13, y1: 13, name: selected[i],
        line: {color: D.slot_colors[i], width: 3}}))});
    }
  }
  function select(key, add) {
    if (!(key in D.designs)) return;
    if (!add) selected = [key];
    else if (selected.includes(key)) { if (selected.length > 1) selected = selected.filter(k => k !== key); }
    else { selected.push(key); if (selected.length > 3) selected.splice(1, 1); }
    const v = D.designs[selected[0]];
    body.dataset.selectedTrial = v.trial;
    body.dataset.selectedDesign = v.key;
    body.dataset.compare = selected.join(',');
    rows.forEach(tr => {
      const i = selected.indexOf(tr.dataset.key);
      tr.classList.toggle('selected', i === 0);
      tr.classList.toggle('compared', i > 0);
    });
    fronts.forEach(mark);
    renderCompare();
    renderColumns();
  }

  // ---- the selected designs in one aligned table, beside the fronts
  function esc(t) { return String(t).replace(/&/g, '&amp;').replace(/</g, '&lt;'); }
  function renderCompare() {
    const ds = selected.map(k => D.designs[k]);
    const fit = c => c[0] + ' / ' + c[1];
    const pts = x => x === null || x === undefined ? '–' : x.toFixed(2);
    const lines = [['file in designs/', ds.map(v => '<code>' + esc(v.file.replace(/^designs\//, '')) + '</code>')],
      ['heights [cm]', ds.map(v => v.height_range_cm ? v.height_range_cm[0] + '–' + v.height_range_cm[1] : 'all')]];
    D.objective_labels.forEach((l, j) => lines.push([l, ds.map(v => v.objective_text[j])]));
    lines.push(['Σ rest length [mm]', ds.map(v => v.rest_sum_mm.toFixed(0))]);
    lines.push(['searched wearers fitted', ds.map(v => fit(v.fit_counts.searched))]);
    lines.push(['held-out wearers fitted', ds.map(v => v.fit_counts.held_out[1] ? fit(v.fit_counts.held_out) : '–')]);
    lines.push(['smallest contraction margin [points]', ds.map(v => pts(v.min_margin[0] === null ? null : 100 * v.min_margin[0]))]);
    lines.push(['smallest stretch margin [points]', ds.map(v => pts(v.min_margin[1] === null ? null : 100 * v.min_margin[1]))]);
    D.muscles.forEach((m, i) => lines.push([m.replace('_', ' ') + ' margin, contraction / stretch [points]',
      ds.map(v => v.margins_pts[i] ? pts(v.margins_pts[i][0]) + ' / ' + pts(v.margins_pts[i][1]) : '–')]));
    const head = '<tr><th></th>' + ds.map((v, i) => '<th style="border-top:4px solid ' + D.slot_colors[i] + '">' +
      esc(v.short) + '</th>').join('') + '</tr>';
    document.getElementById('compare-table').innerHTML = '<table id="compare-grid" data-keys="' + selected.join(',') +
      '"><colgroup><col class="what">' + ds.map(() => '<col>').join('') + '</colgroup><thead>' + head + '</thead><tbody>' +
      lines.map(([k, vals]) => '<tr><th>' + esc(k) + '</th>' + vals.map(x => '<td>' + x + '</td>').join('') + '</tr>').join('') +
      '</tbody></table>';
  }

  // ---- the selected designs, side by side
  function curveFigure(v, q) {
    const data = [], layout = {height: 560, template: 'plotly_white', showlegend: false, hovermode: 'closest',
      margin: {l: 55, r: 10, t: 28, b: 40}, grid: {rows: 3, columns: 2, pattern: 'independent'}, annotations: []};
    D.muscles.forEach((m, i) => {
      const ax = i === 0 ? '' : String(i + 1), col = D.muscle_colors[i];
      D.gaits.forEach((g, gi) => {
        const c = v.curves[g][q], x = D.phase[g], dash = gi === 0 ? 'solid' : 'dash';
        data.push({x: x.concat(x.slice().reverse()), y: c.high[i].concat(c.low[i].slice().reverse()), fill: 'toself',
          fillcolor: col + (gi === 0 ? '30' : '18'), line: {width: 0}, hoverinfo: 'skip', xaxis: 'x' + ax, yaxis: 'y' + ax,
          name: g + ' 10–90 %'});
        data.push({x: x, y: c.mean[i], line: {color: col, dash: dash, width: 2}, xaxis: 'x' + ax, yaxis: 'y' + ax,
          name: g + ' mean (' + v.curves[g].n + ' wearers)', meta: v.key});
        const w = v.curves[g].worst;
        if (q === 'eps' && w) [['contraction', 'most contracted'], ['stretch', 'most stretched']].forEach(([k, what]) => {
          data.push({x: x, y: w[k][i], line: {color: '#222', dash: gi === 0 ? 'dot' : 'dashdot', width: 1.2},
            xaxis: 'x' + ax, yaxis: 'y' + ax, name: g + ', ' + what + ' wearer: ' + w[k + '_subject'][i],
            hovertemplate: '%{y} % at %{x} %<extra>' + g + ', ' + what + ': ' + w[k + '_subject'][i] + '</extra>', worst: k});
        });
      });
      if (q === 'eps') {        // ε = −max contraction and +max stretch; dotted: less the study's margins
        [['McKibben limits', 'contraction', 'stretch', 'solid'],
         ['limits less the margins', 'sizing_contraction', 'sizing_stretch', 'dot']].forEach(([name, k, s, dash]) => {
          const lo = -v.limits[k][i], hi = v.limits[s][i];
          data.push({x: [0, 100, null, 0, 100], y: [lo, lo, null, hi, hi], mode: 'lines', name: name,
            line: {color: '#c62828', dash: dash, width: 1.2}, xaxis: 'x' + ax, yaxis: 'y' + ax,
            hovertemplate: name + ' %{y} %<extra></extra>'});
        });
      }
      layout['xaxis' + ax] = {range: [0, 100], title: {text: i >= 4 ? 'gait cycle [%]' : ''}};
      layout['yaxis' + ax] = {title: {text: q === 'eps' ? 'ε [%]' : 'dl/dt [m/s]', font: {size: 10}}};
      layout.annotations.push({text: (i + 1) + ' ' + m.replace('_', ' '), xref: 'x' + ax + ' domain', yref: 'y' + ax + ' domain',
        x: 0, y: 1.14, showarrow: false, xanchor: 'left', font: {size: 13, color: col}});
    });
    return {data: data, layout: layout};
  }

  function column(key) {
    const v = D.designs[key], el = document.createElement('div');
    el.className = 'col'; el.dataset.key = key;
    const rng = v.height_range_cm ? ', wearers ' + v.height_range_cm[0] + '–' + v.height_range_cm[1] + ' cm' : '';
    el.innerHTML = '<button class="close" title="remove">×</button>' +
      '<h3>' + v.label + rng + '</h3><p>Export it (MuJoCo MJCF; <code>--format osim</code> with the engines extra):</p>' +
      '<code class="cmd export-cmd">' + v.export.replace(/&/g, '&amp;').replace(/</g, '&lt;') + '</code>' +
      '<h4>Leg and exoskeleton, mean cycle at ' + D.height_cm + ' cm</h4>' +
      '<canvas class="stick" width="420" height="460"></canvas><div class="eps-now"></div>' +
      '<p class="note">muscle (thick) coloured by |ε| / its limit: <span class="legend-bar"></span> 0 → 100 %+; ' +
      'tendon thin; dots: attachment and via points.</p>' +
      '<p class="note">muscles: ' + D.muscles.map((m, i) => (i + 1) + ' ' + m.replace('_', ' ')).join(', ') + '</p>' +
      '<h4>Length change ε with the McKibben limits (solid red; dotted: less the study margins); mean, 10–90 % band ' +
      'and, black, the wearers who contract and stretch each muscle most (its margin)</h4>' +
      '<div class="plot curves-eps"></div><h4>Velocity of length change (walking solid, running dashed; ' +
      'mean and 10–90 % band)</h4><div class="plot curves-vel"></div>' +
      '<h4>Margins per muscle</h4><div class="scroll-x">' + v.margins_html + '</div><h4>Fit per wearer</h4>' + v.fit_html;
    el.querySelector('.close').addEventListener('click', () => select(key, true));
    return el;
  }
  function renderColumns() {      // one column per selected design; a column already shown is kept
    const cols = document.getElementById('columns'), have = {};
    cols.querySelectorAll('.col').forEach(el => { have[el.dataset.key] = el; });
    Object.keys(have).filter(k => !selected.includes(k)).forEach(k => {
      have[k].querySelectorAll('.js-plotly-plot').forEach(gd => Plotly.purge(gd)); have[k].remove();
    });
    cols.style.gridTemplateColumns = 'repeat(' + Math.max(selected.length, 1) + ', minmax(0, 1fr))';
    const laid = [];
    selected.forEach((key, slot) => {
      let el = have[key];
      const fresh = !el;
      if (fresh) el = column(key);
      cols.appendChild(el);                    // in selection order
      el.style.borderTopColor = D.slot_colors[slot];
      el.querySelector('.close').style.display = selected.length > 1 ? '' : 'none';
      if (fresh) {
        const v = D.designs[key], ce = curveFigure(v, 'eps'), cv = curveFigure(v, 'vel');
        laid.push(Plotly.newPlot(el.querySelector('.curves-eps'), ce.data, ce.layout, CFG));
        laid.push(Plotly.newPlot(el.querySelector('.curves-vel'), cv.data, cv.layout, CFG));
      } else {
        laid.push(Plotly.Plots.resize(el.querySelector('.curves-eps')));
        laid.push(Plotly.Plots.resize(el.querySelector('.curves-vel')));
      }
    });
    const shown = selected.join(',');
    body.dataset.columnsLaid = '';
    Promise.all(laid).then(() => { if (selected.join(',') === shown) body.dataset.columnsLaid = shown; });
    draw();
  }

  // ---- the stick figures: one clock for every column
  // a path [n][2] split into the muscle (from the origin) and the tendon (its last t mm), as
  // exodesign.optimize.views.split_path
  function splitPath(xy, t) {
    const cum = [0];
    for (let i = 1; i < xy.length; i++) cum.push(cum[i - 1] + Math.hypot(xy[i][0] - xy[i - 1][0], xy[i][1] - xy[i - 1][1]));
    const cut = Math.max(cum[cum.length - 1] - Math.max(t, 0), 0);
    let k = 0;
    while (k + 1 < cum.length && cum[k + 1] <= cut) k++;
    k = Math.min(k, xy.length - 2);
    const f = cum[k + 1] > cum[k] ? (cut - cum[k]) / (cum[k + 1] - cum[k]) : 0;
    const p = [xy[k][0] + f * (xy[k + 1][0] - xy[k][0]), xy[k][1] + f * (xy[k + 1][1] - xy[k][1])];
    return [xy.slice(0, k + 1).concat([p]), [p].concat(xy.slice(k + 1))];
  }
  function color(eps, kmax, smax) {
    const r = Math.min(eps < 0 ? -eps / kmax : eps / smax, 1);
    const a = [44, 160, 44], b = [230, 199, 0], c = [214, 39, 40];
    const [p, q, t] = r < 0.75 ? [a, b, r / 0.75] : [b, c, (r - 0.75) / 0.25];
    return 'rgb(' + p.map((u, i) => Math.round(u + (q[i] - u) * t)).join(',') + ')';
  }
  function draw() {
    const B = D.stick_bounds, F = D.frame_phase[gait].length;
    document.querySelectorAll('#columns .col').forEach(el => {
      const v = D.designs[el.dataset.key], s = v.stick[gait], cv = el.querySelector('canvas');
      const ctx = cv.getContext('2d'), W = cv.width, H = cv.height;
      const k = Math.min(W / (B[1] - B[0]), H / (B[3] - B[2]));
      const X = p => (p[0] - B[0]) * k, Z = p => H - (p[1] - B[2]) * k;
      const line = (pts, w, c) => { ctx.beginPath(); ctx.lineWidth = w; ctx.strokeStyle = c;
        pts.forEach((p, i) => i ? ctx.lineTo(X(p), Z(p)) : ctx.moveTo(X(p), Z(p))); ctx.stroke(); };
      const dot = (p, r, fill, stroke) => { ctx.beginPath(); ctx.arc(X(p), Z(p), r, 0, 7); ctx.fillStyle = fill;
        ctx.fill(); if (stroke) { ctx.strokeStyle = stroke; ctx.lineWidth = 1; ctx.stroke(); } };
      const L = D.legs[gait];
      ctx.clearRect(0, 0, W, H); ctx.lineCap = 'round';
      line([s.pelvis[frame][0], L.hip[frame], s.pelvis[frame][1]], 3, '#777');
      line([L.hip[frame], L.knee[frame], L.ankle[frame]], 6, '#333');
      line([L.ankle[frame], L.heel[frame], L.toe[frame], L.ankle[frame]], 3, '#333');
      const eps = s.eps[frame];
      for (let m = 0; m < 6; m++) {
        const [mu, te] = splitPath(s.points[frame][m], s.tendon_mm[m]);
        line(mu, 6, color(eps[m], v.limits.contraction[m], v.limits.stretch[m]));
        line(te, 1.2, '#222');
        s.points[frame][m].forEach(p => dot(p, 2.5, D.muscle_colors[m]));
      }
      [L.hip, L.knee, L.ankle].forEach(j => dot(j[frame], 4.5, '#fff', '#333'));
      ctx.font = 'bold 13px sans-serif';
      for (let m = 0; m < 6; m++) {            // each muscle's number beside the middle of its path
        const pts = s.points[frame][m], mid = pts[Math.floor((pts.length - 1) / 2)], nxt = pts[Math.floor((pts.length - 1) / 2) + 1] || mid;
        const px = (mid[0] + nxt[0]) / 2, pz = (mid[1] + nxt[1]) / 2;
        ctx.fillStyle = D.muscle_colors[m]; ctx.fillText(String(m + 1), X([px, pz]) + 7, Z([px, pz]) + 4);
      }
      const x0 = 10, y0 = H - 14, bar = 100 * k;    // a 100 mm scale bar
      ctx.strokeStyle = '#333'; ctx.lineWidth = 2; ctx.beginPath(); ctx.moveTo(x0, y0); ctx.lineTo(x0 + bar, y0);
      ctx.moveTo(x0, y0 - 4); ctx.lineTo(x0, y0 + 4); ctx.moveTo(x0 + bar, y0 - 4); ctx.lineTo(x0 + bar, y0 + 4); ctx.stroke();
      ctx.fillStyle = '#333'; ctx.font = '12px sans-serif'; ctx.fillText('100 mm', x0 + bar + 6, y0 + 4);
      ctx.font = '13px sans-serif';
      const a = D.angles_deg[gait][frame];
      ctx.fillText(gait + ' ' + D.frame_phase[gait][frame].toFixed(0) + ' % — hip ' + a[0].toFixed(0) + '°, knee ' +
        a[1].toFixed(0) + '°, ankle ' + a[2].toFixed(0) + '°', 8, 18);
      cv.dataset.trial = v.trial; cv.dataset.frame = frame; cv.dataset.gait = gait;
      el.querySelector('.eps-now').textContent = 'ε now [%]: ' + D.muscles.map((m, i) => (i + 1) + ' ' + eps[i].toFixed(1) +
        ' (' + (-v.limits.contraction[i]) + '…' + v.limits.stretch[i] + ')').join(', ');
    });
    document.getElementById('phase-readout').textContent = gait + ' ' + D.frame_phase[gait][frame].toFixed(0) + ' % of the cycle';
  }
  function tick(t) {
    if (playing && t - last > 40 && selected.length) {
      last = t; frame = (frame + 1) % D.frame_phase[gait].length; draw();
    }
    requestAnimationFrame(tick);
  }
  if (D.initial !== null) select(D.initial, false);
  requestAnimationFrame(tick);
  performance.mark('exo-ready');
  body.dataset.ready = '1';
})();
"""
