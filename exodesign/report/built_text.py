"""The built design in words, as ``report.md`` and ``report.html`` say it (one wording for both)."""
from __future__ import annotations


def tendon_text(tendon: str) -> str:
    """A design's tendon rule in words."""
    return ("set on each wearer standing, l* = L(0) − l0·(1 + ε0)" if tendon == "standing" else
            "fixed: one tendon length per muscle for every wearer" if tendon == "fixed" else tendon)


def source_text(b) -> str:
    """The built design's geometry and the search trial it came from, in words."""
    return (f"{b['source']} (search trial {b['trial']}, polished with COBYLA)" if b["polished"] else
            f"{b['source']} as searched")


def sized_for_text(b) -> str:
    """Whose wearers the built design's rest lengths (and objectives) were sized for, in words."""
    if b["sized_for_m"] is None:
        return "the searched wearers"
    lo, hi = (100 * h for h in b["sized_for_m"])
    if b["population"] == "binned":
        return f"the searched wearers of {lo:.1f}–{hi:.1f} cm, binned by height, as `sizes.csv`"
    return f"the searched population rescaled to every grid height of {lo:.1f}–{hi:.1f} cm, as `sizes.csv`"


def outside_text(w) -> str:
    """The wearers outside a range (:func:`results.outside_range`) in words: who belongs to other sizes,
    who to no size and why; "" when none is outside."""
    if w is None or not w["outside"]:
        return ""
    parts = []
    if w["other_sizes"]:
        parts.append(f"{w['other_sizes']} belong{'s' if w['other_sizes'] == 1 else ''} to other sizes")
    if w["no_size"]:
        why = []
        lo, hi = (100 * h for h in (w["chart_heights_m"] or (float("nan"), float("nan"))))
        if w["below_chart"]:
            why.append(f"{w['below_chart']} shorter than {lo:g} cm, the size chart's lowest height")
        if w["above_chart"]:
            why.append(f"{w['above_chart']} taller than {hi:g} cm, its highest")
        if w["in_chart_no_size"]:
            why.append(f"{w['in_chart_no_size']} inside the chart's {lo:g}–{hi:g} cm but in no size's height range")
        parts.append(f"{w['no_size']} to no size — " + "; ".join(why))
    return f"{w['outside']} outside it: " + ", ".join(parts)
