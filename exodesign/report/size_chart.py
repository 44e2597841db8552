"""The size chart (:class:`exodesign.sizes.SizeChart`) as a Markdown report section."""
from __future__ import annotations

import numpy as np

from ..geometry import MUSCLE_NAMES
from .markdown import fmt_mm, md_table


SHORT = {"gluteus_maximus": "glut", "iliopsoas": "ilio", "hamstring": "ham", "quadriceps": "quad",
         "gastrocnemius": "gast", "tibialis_anterior": "tib"}


TENDON_TEXT = {"standing": "adjustable: each wearer's tendons set standing (one ε0 per muscle per size)",
               "per_subject": "adjustable: any tendon per wearer",
               "shared": "fixed: one tendon length per muscle for every wearer of the size"}


def fmt_cm(h) -> str:
    return "–" if h is None else f"{100 * float(h):g}"


def size_chart_markdown(chart, title: str = "Size chart", level: int = 2, design_files: dict | None = None) -> str:
    """A report section for a SizeChart: sizes, their height ranges, rest lengths, what binds at
    each boundary, and how it was computed. ``design_files``: size number → file name to cite."""
    h = "#" * level
    grid = chart.heights_m
    s = f"{h} {title}\n\n"
    if not len(grid):
        return s + "No grid height has subjects of every gait: nothing to chart.\n\n"
    step = np.diff(grid)
    step_txt = f"every {100 * step[0]:g} cm" if len(step) and np.allclose(step, step[0]) else "on the given grid"
    s += (f"Heights {fmt_cm(grid[0])}–{fmt_cm(grid[-1])} cm {step_txt} ({len(grid)} heights; population "
          f"{'rescaled to each height' if chart.mode == 'rescale' else 'binned by height'}, body mass "
          f"{'kept' if chart.mass == 'keep' else 'at constant BMI'}); tendons **{chart.tendon}** — "
          f"{TENDON_TEXT.get(chart.tendon, chart.tendon)}, within {fmt_mm(chart.tendon_range_m[0], 0)}–"
          f"{fmt_mm(chart.tendon_range_m[1], 0)} mm; {len(chart.candidate_names)} candidate geometries.\n\n")
    if chart.skipped_m:
        s += f"Not charted (no subject of some gait in the bin): {', '.join(fmt_cm(v) for v in chart.skipped_m)} cm.\n\n"
    if not chart.sizes:
        s += "**No candidate geometry is feasible at any grid height.**\n\n"
    else:
        s += (f"**{chart.n_sizes} size{'s' if chart.n_sizes != 1 else ''}** cover"
              f"{'s' if chart.n_sizes == 1 else ''} "
              + ("every grid height" if not chart.uncovered_m else
                 f"the grid except {', '.join(fmt_cm(v) for v in chart.uncovered_m)} cm (no candidate serves them)")
              + ".\n\n")
        rows = []
        for z in chart.sizes:
            rng = f"{fmt_cm(z.height_range_m[0])}–{fmt_cm(z.height_range_m[1])}"
            if z.sized_on_m and tuple(z.sized_on_m) != tuple(z.height_range_m):
                rng += f" (lengths sized for {fmt_cm(z.sized_on_m[0])}–{fmt_cm(z.sized_on_m[1])})"
            rows.append([z.number, rng, z.candidate_name,
                         " / ".join(fmt_mm(v, 0) for v in z.rest_length),
                         (" / ".join(f"{100 * v:+.1f}" for v in z.standing_length_change) if z.standing_length_change is not None
                          else (" / ".join(fmt_mm(v, 0) for v in z.shared_tendon) if z.shared_tendon is not None else "per wearer")),
                         " / ".join(f"{fmt_mm(a, 0)}–{fmt_mm(b, 0)}" for a, b in z.tendon_range_m),
                         ", ".join(f"{o.split('_')[0] if o.endswith('_velocity') else o} "
                                   f"{(v * 1e6 if o == 'volume' else v):.3g}{' cm³' if o == 'volume' else (' m/s' if o.endswith('_velocity') else '')}"
                                   for o, v in z.objectives.items()),
                         (f"{fmt_cm(z.upper.height_m)}: " + (short_list(list(z.upper.fails)) if z.upper.fails else "a sub-range")
                          if z.upper.height_m is not None else "end of the grid")])
        s += md_table(["size", "heights [cm]", "geometry", "rest lengths [mm] (" + "/".join(SHORT[m] for m in MUSCLE_NAMES) + ")",
                     "ε0 [%]" if chart.tendon == "standing" else ("tendon [mm]" if chart.tendon == "shared" else "tendon"),
                     "tendon range over wearers [mm]", "worst over the wearers it was sized for", "fails one step above"], rows) + "\n"
        s += "What binds at each boundary (the size's geometry re-sized for its range plus one grid step):\n\n"
        if all(z.upper.height_m is None and z.lower.height_m is None for z in chart.sizes):
            s += "- no boundary inside the grid: the size serves every grid height.\n"
        for z in chart.sizes:
            if z.upper.height_m is not None:
                s += f"- size {z.number} → {fmt_cm(z.upper.height_m)} cm: {z.upper.detail or 'only a sub-range fails'}\n"
            if z.lower.height_m is not None:
                s += (f"- size {z.number} → {fmt_cm(z.lower.height_m)} cm (one step below): "
                      + (z.lower.detail or "feasible with this geometry too") + "\n")
        s += "\n"
        if design_files:
            s += "Design files (rest lengths, ε0 or tendon, attachments): " + ", ".join(
                f"size {k} `{v}`" for k, v in design_files.items()) + ".\n\n"
    reach = _reach_table(chart)
    if reach is not None:
        s += "How far one size of each geometry reaches (longest first):\n\n" + reach + "\n"
    s += ("Method: the study's problem is evaluated on the union of the wearers of every interval of grid heights "
          "h_i…h_j (the sizing LP gives one rest length and one ε0 or shared tendon per muscle for all of them; the "
          "moment-arm and torque constraints must hold with those lengths). A geometry serves an interval with one "
          "size if some feasible interval contains it (its lengths then serve every wearer of the smaller one). The "
          "fewest sizes are a minimum cover of the grid by such intervals, found greedily — optimal, and equal to "
          "the exhaustive minimum over the feasible intervals (`docs/sweep_sizes.md`). Heights between two grid "
          "points are not checked: refine the grid to place a changeover more precisely.\n\n")
    return s


def _reach_table(chart, limit: int = 12) -> str | None:
    """Per candidate: the longest height range one size of it serves, and how many grid heights it
    can serve (longest first)."""
    from ..cover import reach

    if not chart.candidate_names or not len(chart.heights_m):
        return None
    R = reach(chart.feasible)
    n = len(chart.heights_m)
    span = np.where(R >= 0, R - np.arange(n)[None, :] + 1, 0)           # [G, n] heights from each start
    best_start = span.argmax(axis=1)
    best = span.max(axis=1)
    alone = chart.feasible.diagonal(axis1=1, axis2=2).sum(axis=1)
    order = np.lexsort((np.arange(len(best)), -alone, -best))[:limit]
    rows = []
    for g in order:
        i = int(best_start[g])
        rows.append([chart.candidate_names[g],
                     "–" if best[g] == 0 else f"{fmt_cm(chart.heights_m[i])}–{fmt_cm(chart.heights_m[R[g, i]])}",
                     "–" if R[g, 0] < 0 else f"{fmt_cm(chart.heights_m[0])}–{fmt_cm(chart.heights_m[R[g, 0]])}", int(alone[g])])
    more = f"\n({len(R) - limit} more candidates not shown.)\n" if len(R) > limit else ""
    return md_table(["geometry", "longest range of one size [cm]", "one size from the lowest height [cm]",
                   "grid heights it can serve"], rows) + more


def short_list(names, n: int = 3) -> str:
    """The first ``n`` names in backticks, "+k more" for the rest."""
    if not names:
        return "–"
    return ", ".join(f"`{c}`" for c in names[:n]) + (f" +{len(names) - n} more" if len(names) > n else "")
