"""The "Build this" card of ``report.html``: the built design (``designs/recommended.yaml``) and every
size of the chart, as plain HTML painted before any plot script runs.

Every number comes from the run's analysis (:func:`exodesign.optimize.results.analyse_run`): the
built design's record (``verdict["built"]``, which ``metadata.json`` holds as ``built_design``), the
size chart (``sizes.csv``), the verdict (``metadata.json`` ``verdict``) and the tolerances
(``tolerances.csv``). Each shown number is a ``<span data-field=… data-value=…>``: ``data-value`` is
the stored value (SI, natural sign; Python's shortest round-trip repr, which JavaScript parses to
the same double), the text its display (objectives as ``markdown.DISPLAY``, lengths in mm, heights
in cm, margins in percentage points, shares in %).
"""
from __future__ import annotations

import html
import shlex
from pathlib import Path

import numpy as np

from ..geometry import MUSCLE_NAMES
from ..tolerance import smallest_first
from .html_page import inline_html
from .markdown import DISPLAY, objective_text
from .built_text import outside_text, sized_for_text, source_text

#: Tolerances listed on the card (the smallest first; the page's sensitivity view has them all).
CARD_TOLERANCES = 3


def _num(field: str, value, text: str) -> str:
    """A number of the card: its stored value and its display text."""
    v = "" if value is None else repr(float(value))
    return f"<span class='num' data-field='{html.escape(field)}' data-value='{v}'>{html.escape(text)}</span>"


def _size_rows(a, objectives) -> tuple[list[str], list[str]]:
    """Header and rows of the card's table: one row per size of the chart (the built one marked), or
    the built design alone without a chart."""
    b = a.verdict["built"]
    head = (["size", "heights [cm]", "lengths sized for [cm]"] + [DISPLAY[o][2] for o in objectives]
            + ["Σ rest length [mm]", "file"])
    rows = []
    sizes = list(a.chart.sizes) if a.chart is not None else []
    if not sizes or b["size"] is None:
        vals = [_num(f"built.objective.{o}", b["objectives"][o], objective_text(o, b["objectives"][o]))
                for o in objectives]
        rest = sum(b["muscles"][m]["rest_length_m"] for m in MUSCLE_NAMES)
        rows.append("<tr class='built'><td>–</td><td>every height</td><td>searched wearers</td>"
                    + "".join(f"<td>{v}</td>" for v in vals)
                    + f"<td>{_num('built.rest_length_sum_m', rest, f'{1000 * rest:.0f}')}</td>"
                    "<td><a href='designs/recommended.yaml' download><code>designs/recommended.yaml</code></a></td></tr>")
    for z in sizes:
        mine = z.number == b["size"]
        f = f"size.{z.number}"
        lo, hi = z.height_range_m
        cells = [_num(f"{f}.number", z.number, str(z.number)),
                 _num(f"{f}.height_min_m", lo, f"{100 * lo:.1f}") + "–" + _num(f"{f}.height_max_m", hi, f"{100 * hi:.1f}"),
                 _num(f"{f}.sized_for_min_m", z.sized_on_m[0], f"{100 * z.sized_on_m[0]:.1f}") + "–"
                 + _num(f"{f}.sized_for_max_m", z.sized_on_m[1], f"{100 * z.sized_on_m[1]:.1f}")]
        cells += [_num(f"{f}.objective.{o}", z.objectives[o], objective_text(o, z.objectives[o])) for o in objectives]
        rest = float(np.sum(z.rest_length))
        cells.append(_num(f"{f}.rest_length_sum_m", rest, f"{1000 * rest:.0f}"))
        cells.append("<a href='designs/recommended.yaml' download><code>designs/recommended.yaml</code></a>" if mine
                     else f"none in this run (<code>sizes.csv</code>; geometry of {html.escape(z.candidate_name)})")
        rows.append(f"<tr class='{'built' if mine else 'other'}' data-size='{z.number}'>"
                    + "".join(f"<td>{c}</td>" for c in cells) + "</tr>")
    return head, rows


def build_card_html(run_dir, analysis) -> str:
    """The card's HTML (``<section id='build'>``); a card saying that nothing is feasible when no
    design is recommended."""
    a = analysis
    v = a.verdict
    if v is None or v.get("built") is None:
        rec = a.recommended
        why = "" if rec is None else f" The least-infeasible trial is trial {int(rec['trial'])}."
        diag = "".join(f"<li>{inline_html(d)}</li>" for d in (a.diagnosis or []))
        return (f"<section id='build' class='card none'><h2>Nothing to build</h2><p>No trial of this run meets every "
                f"constraint.{html.escape(why)}</p>" + (f"<ul>{diag}</ul>" if diag else "") + "</section>")
    b, ans = v["built"], v["answer"]
    objectives = list(a.problem.objective_names)
    rng = b["height_range_m"]
    who = ("every height of the population" if rng is None else
           "wearers " + _num("built.height_min_m", rng[0], f"{100 * rng[0]:.1f}") + "–"
           + _num("built.height_max_m", rng[1], f"{100 * rng[1]:.1f}") + " cm"
           + (f" (size {_num('built.size', b['size'], str(b['size']))} of {len(a.chart.sizes)})"
              if b["size"] is not None and a.chart is not None else ""))
    s = ("<section id='build' class='card'><h2>Build this</h2>"
         f"<p class='lead'>Build <a id='design-file' href='{html.escape(b['design_file'])}' download>"
         f"<code>{html.escape(b['design_file'])}</code></a> for {who}: the geometry of "
         f"{inline_html(source_text(b))}. <span id='why'>Why this design: {html.escape(ans.reason)}.</span></p>")
    s += ("<p>Its objectives over the wearers its rest lengths were sized for (" + inline_html(sized_for_text(b)) + "): "
          + ", ".join(f"{html.escape(DISPLAY[o][2])} <b>{_num(f'built.objective.{o}', val, objective_text(o, val))}</b>"
                      for o, val in b["objectives"].items()) + ".</p>")
    head, rows = _size_rows(a, objectives)
    s += ("<div class='scroll-x'><table id='build-sizes'><thead><tr>" + "".join(f"<th>{html.escape(h)}</th>" for h in head)
          + "</tr></thead><tbody>" + "".join(rows) + "</tbody></table></div>")
    # fit: wearers, fit draws, margins
    se, ho, fd = v["search"], v["holdout"], v["fit_draws"]
    fit = [f"fits {_num('verdict.search.fits', se['fits'], str(se['fits']))} of "
           f"{_num('verdict.search.of', se['of'], str(se['of']))} searched wearers in its range"]
    out = outside_text(b["wearers"]["searched"])
    if out:
        fit[-1] += f" ({inline_html(out)})"
    if ho is not None:
        fit.append(f"{_num('verdict.holdout.fits', ho['fits'], str(ho['fits']))} of "
                   f"{_num('verdict.holdout.of', ho['of'], str(ho['of']))} held-out wearers, whom the search never saw")
    if fd is not None:
        aw, ms = f"{100 * fd['all_within_share']:.1f} %", f"{100 * fd['min_share']:.1f} %"
        fit.append(f"every McKibben limit kept for every wearer in "
                   f"<b>{_num('verdict.fit_draws.all_within_share', fd['all_within_share'], aw)}</b>"
                   f" of {_num('verdict.fit_draws.n_draws', fd['n_draws'], str(fd['n_draws']))} fit draws at "
                   f"±{fd['attachment_mm']:g} mm (the least-served wearer in "
                   f"{_num('verdict.fit_draws.min_share', fd['min_share'], ms)}; required "
                   f"{100 * fd['required_share']:.0f} %)")
    s += "<p id='build-fit'>It " + "; ".join(fit) + ".</p>"
    m, mg = v["margins"], a.study.margins
    kc, ks = int(np.argmin(m["contraction_margin"].to_numpy())), int(np.argmin(m["stretch_margin"].to_numpy()))
    cm, sm = float(m["contraction_margin"].iloc[kc]), float(m["stretch_margin"].iloc[ks])
    s += ("<p id='build-margins'>Smallest margins over every wearer of its range (limit − worst value): contraction "
          f"<b>{_num('verdict.smallest_contraction_margin', cm, f'{100 * cm:.2f}')}</b> points "
          f"({html.escape(str(m['muscle'].iloc[kc]))}; the study asks {mg.contraction_points:g}), stretch "
          f"<b>{_num('verdict.smallest_stretch_margin', sm, f'{100 * sm:.2f}')}</b> points "
          f"({html.escape(str(m['muscle'].iloc[ks]))}; the study asks {mg.stretch_points:g}).</p>")
    tol = v["tolerances"]
    if len(tol):
        t = smallest_first(tol).head(CARD_TOLERANCES)
        items = []
        for i, (_, r) in enumerate(t.iterrows()):
            val = float(r["tolerance_m"])
            txt = "≥ search range" if not np.isfinite(val) else f"±{1000 * val:.1f} mm"
            field = "verdict.smallest_attachment_tolerance_m" if i == 0 else f"tolerance.{i}"
            items.append(f"{html.escape(str(r['muscle']))} {html.escape(str(r['point']))} "
                         f"{html.escape(str(r['coordinate']))}: {_num(field, val if np.isfinite(val) else None, txt)}")
        s += ("<p id='build-tolerances'>Tightest attachment tolerances (how far one coordinate may be off alone before "
              "some wearer reaches a limit; all of them: <a href='#sensitivity'>sensitivity</a>, "
              "<code>tolerances.csv</code>): " + "; ".join(items) + ".</p>")
    rd = Path(run_dir).as_posix()
    cmds = [f"exodesign export {shlex.quote(rd)} --design recommended --format {fmt} "
            f"--out {shlex.quote(rd + '/designs/recommended.' + ext)}" for fmt, ext in (("mjcf", "xml"), ("osim", "osim"))]
    s += ("<p>Download: <a href='designs/recommended.yaml' download>design file (YAML)</a>, "
          "<a href='report.md'>report.md</a>, <a href='sizes.csv' download>sizes.csv</a>, "
          "<a href='tolerances.csv' download>tolerances.csv</a>. Its models for MuJoCo and OpenSim "
          "(the osim needs the engines extra), next to the design file:</p>"
          + "".join(f"<code class='cmd'>{html.escape(c)}</code>" for c in cmds))
    return s + "</section>"

