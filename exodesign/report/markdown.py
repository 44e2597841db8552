"""Number formatting, Markdown tables and figure saving shared by the Markdown reports."""
from __future__ import annotations

from pathlib import Path

import numpy as np


__all__ = ["DISPLAY", "objective_text", "objective_header", "fmt_num", "fmt_mm", "fmt_pct", "md_table",
           "save_fig"]

#: Display factor, axis label and table header of each objective.
DISPLAY = {
    "walking_velocity": (1.0, "peak muscle velocity, walking [m/s] (lower is better)", "walking v_max [m/s]"),
    "running_velocity": (1.0, "peak muscle velocity, running [m/s] (lower is better)", "running v_max [m/s]"),
    "volume": (1.0e6, "total muscle volume [cm³] (lower is better)", "volume [cm³]"),
    "torque_margin": (1.0, "torque margin, capacity/required − 1 [-] (higher is better)", "torque margin [-]"),
    "air_per_stride": (1.0e3, "free air per stride, worst wearer [NL] (lower is better)", "air per stride [NL]"),
    "valve_conductance": (1.0e8, "valve conductance needed, C [dm³/(s·bar)] (lower is better)",
                          "valve C [dm³/(s·bar)]"),
    "assistance_error": (1.0, "assistance error, 1 − share delivered [-] (lower is better)", "assistance error [-]"),
}


def objective_text(name: str, v: float) -> str:
    """An objective's value (natural sign, stored units) as a table cell in display units."""
    if v is None or not np.isfinite(v):
        return "–"
    if name == "volume":
        return f"{v * DISPLAY[name][0]:.1f}"
    if name in ("air_per_stride", "valve_conductance"):
        return f"{v * DISPLAY[name][0]:.3f}"
    if name.endswith("_velocity") or name == "assistance_error":
        return f"{v:.4f}"
    return f"{v:+.3f}"


def fmt_num(v, digits: int = 4) -> str:
    """``v`` to ``digits`` significant digits; –, ∞, −∞ for NaN and infinities; str() of a non-number."""
    try:
        v = float(v)
    except (TypeError, ValueError):
        return str(v)
    if not np.isfinite(v):
        return "–" if np.isnan(v) else ("∞" if v > 0 else "−∞")
    return f"{v:.{digits}g}"


def fmt_mm(v, digits: int = 1) -> str:
    """A length [m] in millimetres (no unit), – for None/NaN."""
    return "–" if v is None or not np.isfinite(v) else f"{1000.0 * v:.{digits}f}"


def fmt_pct(v, digits: int = 1) -> str:
    """A fraction as a percentage with its unit, – for None/NaN."""
    return "–" if v is None or not np.isfinite(v) else f"{100.0 * v:.{digits}f} %"


def md_table(header, rows) -> str:
    """A Markdown table: ``header`` [n] strings, ``rows`` of n cells each."""
    out = "| " + " | ".join(header) + " |\n|" + "|".join("---" for _ in header) + "|\n"
    for r in rows:
        out += "| " + " | ".join(str(c) for c in r) + " |\n"
    return out


def objective_header(name: str) -> str:
    """An objective's column header with its unit."""
    return DISPLAY[name][2]


def save_fig(fig, folder: Path, stem: str) -> list[str]:
    """Save ``fig`` as ``folder/stem.png`` (150 dpi) and ``.pdf`` (its rasterized artists at 150 dpi),
    close it; returns ``figures/…`` names. The PDF keeps the layout the PNG was drawn with (the
    layout engine runs once)."""
    import matplotlib.pyplot as plt

    fig.savefig(Path(folder) / f"{stem}.png", dpi=150)
    fig.set_layout_engine("none")
    fig.savefig(Path(folder) / f"{stem}.pdf", dpi=150)
    plt.close(fig)
    return [f"figures/{stem}.png", f"figures/{stem}.pdf"]
