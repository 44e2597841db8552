"""Figures of an optimization run: objective-pair scatters of all trials against the Pareto front.

Every function returns a matplotlib Figure and writes nothing. Objectives are shown with their
natural sign (``torque_margin`` as a margin, higher is better) in display units (volume in cm³).
The clouds of every trial (thousands of points) are rasterized in vector output (a PDF embeds them
as one image at the save's dpi; the front, the staircase, the labels and the axes stay vector).
"""
from __future__ import annotations

import matplotlib.pyplot as plt
import numpy as np

from ..optimize.pareto import OBJECTIVE_COLUMNS, STORED_SIGN, objective_matrix, pareto_mask
from .markdown import DISPLAY

def display_values(table, name: str) -> np.ndarray:
    """An objective's column of a trials table in display units (natural sign)."""
    return DISPLAY[name][0] * table[OBJECTIVE_COLUMNS[name]].to_numpy(dtype=np.float64)


def pareto_pair(table, a: str, b: str, front=None, knee_number=None, title: str = ""):
    """Scatter of objectives ``a`` vs ``b`` over all trials.

    Infeasible trials faint grey, feasible trials blue, members of ``front`` (a trials-table
    subset, e.g. the "both" Pareto set) orange rings, the 2-D non-dominated front of the
    feasible trials in (a, b) as a black staircase, the knee design (trial ``knee_number``) a star.
    """
    fig, ax = plt.subplots(figsize=(6.4, 4.8), constrained_layout=True)
    feas = table["feasible"].astype(bool).to_numpy() if len(table) else np.zeros(0, bool)
    xa, xb = display_values(table, a), display_values(table, b)
    if (~feas).any():
        ax.scatter(xa[~feas], xb[~feas], s=8, color="0.6", alpha=0.25, lw=0, label=f"infeasible ({(~feas).sum()})",
                   rasterized=True)
    if feas.any():
        ax.scatter(xa[feas], xb[feas], s=12, color="#1f77b4", alpha=0.6, lw=0, label=f"feasible ({feas.sum()})",
                   rasterized=True)
        sub = table[feas]
        F2 = objective_matrix(sub, (a, b))
        m = pareto_mask(F2)
        fa, fb = display_values(sub, a)[m], display_values(sub, b)[m]
        order = np.argsort(fa if STORED_SIGN[a] > 0 else -fa, kind="stable")
        ax.step(fa[order], fb[order], where="post", color="k", lw=1.0, label=f"2-D front ({m.sum()})")
    if front is not None and len(front):
        ax.scatter(display_values(front, a), display_values(front, b), s=40, facecolor="none",
                   edgecolor="#ff7f0e", lw=1.2, label=f"Pareto set, all objectives ({len(front)})")
    if knee_number is not None:
        k = table[table["number"] == knee_number]
        if len(k):
            ax.scatter(display_values(k, a), display_values(k, b), s=180, marker="*", color="#d62728",
                       edgecolor="k", lw=0.6, zorder=5, label=f"recommended (trial {knee_number})")
    ax.set_xlabel(DISPLAY[a][1])
    ax.set_ylabel(DISPLAY[b][1])
    ax.grid(alpha=0.3)
    if len(table):
        ax.legend(fontsize=7, framealpha=0.85)
    ax.set_title(title or f"{a} vs {b}: {len(table)} complete trials", fontsize=10)
    return fig


def objective_history(table, a: str, front=None, knee_number=None, title: str = ""):
    """One objective against the trial number (single-objective studies)."""
    fig, ax = plt.subplots(figsize=(6.4, 4.2), constrained_layout=True)
    feas = table["feasible"].astype(bool).to_numpy() if len(table) else np.zeros(0, bool)
    n, v = table["number"].to_numpy(), display_values(table, a)
    ax.scatter(n[~feas], v[~feas], s=8, color="0.6", alpha=0.25, lw=0, label="infeasible", rasterized=True)
    ax.scatter(n[feas], v[feas], s=12, color="#1f77b4", alpha=0.6, lw=0, label="feasible", rasterized=True)
    if front is not None and len(front):
        ax.scatter(front["number"], display_values(front, a), s=40, facecolor="none", edgecolor="#ff7f0e",
                   label="Pareto set")
    if knee_number is not None:
        k = table[table["number"] == knee_number]
        ax.scatter(k["number"], display_values(k, a), s=180, marker="*", color="#d62728", edgecolor="k",
                   label=f"recommended (trial {knee_number})")
    ax.set_xlabel("trial number")
    ax.set_ylabel(DISPLAY[a][1])
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7)
    ax.set_title(title or f"{a} over the run", fontsize=10)
    return fig


def _zoom(v, margin: float = 0.15):
    v = np.asarray(v, dtype=np.float64)
    v = v[np.isfinite(v)]
    lo, hi = float(v.min()), float(v.max())
    span = hi - lo if hi > lo else max(abs(hi) * 0.05, 1e-9)
    return lo - margin * span, hi + margin * span


def front_zoomed(table, objectives, front, knee_number=None, title: str = ""):
    """Every objective pair, each axis ranged to the members of ``front`` (the Pareto set) with a
    15 % margin: the front readable however many trials the run has. Trials inside the view are
    drawn faded (infeasible grey, feasible blue), the front orange, the recommended design a star."""
    from itertools import combinations

    pairs = list(combinations(objectives, 2))
    n = len(pairs)
    cols = min(n, 3)
    rows = -(-n // cols)
    fig, axes = plt.subplots(rows, cols, figsize=(4.6 * cols, 3.9 * rows), constrained_layout=True, squeeze=False)
    feas = table["feasible"].astype(bool).to_numpy()
    for ax, (a, b) in zip(axes.ravel(), pairs):
        xa, xb = display_values(table, a), display_values(table, b)
        ax.scatter(xa[~feas], xb[~feas], s=8, color="0.6", alpha=0.3, lw=0, label="infeasible", rasterized=True)
        ax.scatter(xa[feas], xb[feas], s=14, color="#1f77b4", alpha=0.5, lw=0, label="feasible", rasterized=True)
        fa, fb = display_values(front, a), display_values(front, b)
        ax.scatter(fa, fb, s=46, color="#ff7f0e", edgecolor="k", lw=0.6, zorder=4,
                   label=f"Pareto set, all objectives ({len(front)})")
        if knee_number is not None:
            k = front[front["number"] == knee_number]
            if len(k):
                ax.scatter(display_values(k, a), display_values(k, b), s=180, marker="*", color="#d62728",
                           edgecolor="k", lw=0.6, zorder=5, label=f"recommended (trial {knee_number})")
        ax.set_xlim(*_zoom(fa))
        ax.set_ylim(*_zoom(fb))
        ax.set_xlabel(DISPLAY[a][1], fontsize=8)
        ax.set_ylabel(DISPLAY[b][1], fontsize=8)
        ax.grid(alpha=0.3)
    for ax in axes.ravel()[n:]:
        ax.axis("off")
    axes.ravel()[0].legend(fontsize=7, framealpha=0.85)
    fig.suptitle(title or f"The front zoomed: {len(front)} Pareto designs of {len(table)} complete trials "
                          "(axes ranged to the Pareto set)", fontsize=10)
    return fig


def convergence(histories: dict, units: dict | None = None, title: str = ""):
    """Hypervolume of the feasible front per generation (``optimize.pareto.hypervolume_history``),
    one panel per Pareto set, with the number of front designs on a second axis."""
    names = [k for k, h in histories.items() if len(h)]
    fig, axes = plt.subplots(max(len(names), 1), 1, figsize=(6.4, 2.4 * max(len(names), 1) + 0.6), sharex=True,
                             constrained_layout=True, squeeze=False)
    for ax, name in zip(axes[:, 0], names):
        h = histories[name]
        ax.plot(h["generation"], h["hypervolume"], "o-", ms=3, color="#2ca02c", label="hypervolume")
        ax.set_ylabel(f"{name} [{(units or {}).get(name, '')}]", fontsize=8)
        ax.grid(alpha=0.3)
        ax2 = ax.twinx()
        ax2.step(h["generation"], h["n_front"], where="post", color="0.5", lw=1, label="front designs")
        ax2.set_ylabel("front designs", fontsize=8)
        ax.set_ylim(bottom=0)
    axes[-1, 0].set_xlabel("generation")
    fig.suptitle(title or "Convergence: hypervolume of the feasible front after each generation (minimised form, "
                          "pareto.REFERENCE_POINT)", fontsize=9)
    return fig
