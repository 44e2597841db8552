"""Figures in the style of the source paper's Fig. 5–7, and stick figures of leg and exoskeleton.

Every function returns a matplotlib Figure and writes nothing; callers save it. Axes are labelled
with quantity and unit; angles are shown in degrees and length changes in percent of rest length.
"""
from __future__ import annotations

import matplotlib.pyplot as plt
import numpy as np

from ..geometry import JOINTS, MUSCLE_NAMES
from ..kinematics import design_tendon_lengths
from ..optimize.views import stick_pose

MUSCLE_COLORS = ("#1f77b4", "#d62728", "#2ca02c", "#ff7f0e", "#9467bd", "#8c564b")
JOINT_LABELS = {"hip": "hip flexion", "knee": "knee flexion", "ankle": "ankle dorsiflexion"}


def _band(ax, x, y, color, label, ls="-"):
    """Mean ± SD over the first axis of y [S, T]."""
    m = y.mean(axis=0)
    s = y.std(axis=0, ddof=1) if y.shape[0] > 1 else np.zeros_like(m)
    ax.plot(x, m, color=color, ls=ls, lw=1.6, label=label)
    ax.fill_between(x, m - s, m + s, color=color, alpha=0.18, lw=0)


def joint_and_length_change(kin, gait, gait_name: str, design_index: int = 0, limits=None):
    """Fig. 5/6 style: per joint, the joint angle [deg] and the pair's length change ε [%].

    Parameters
    ----------
    kin : Kinematics [B, S, T, 6]
    gait : GaitSet (S subjects, T samples)
    limits : (max contraction [6], max stretch [6]) fractions of rest length, or None: the McKibben
        limits drawn as lines at ε = −max contraction and ε = +max stretch (a NaN limit: none drawn)
    """
    x = 100.0 * np.asarray(gait.phase)
    eps = 100.0 * kin.length_change[design_index]           # [S, T, 6] %
    ang = np.degrees(np.asarray(gait.angles))                # [S, T, 3]
    fig, axes = plt.subplots(3, 1, figsize=(6.4, 8.4), sharex=True, constrained_layout=True)
    for j, (ax, joint) in enumerate(zip(axes, JOINTS)):
        _band(ax, x, ang[:, :, j], "0.25", f"{JOINT_LABELS[joint]} angle", ls="--")
        ax.set_ylabel(f"{JOINT_LABELS[joint]} [deg]")
        ax2 = ax.twinx()
        for m in (2 * j, 2 * j + 1):
            _band(ax2, x, eps[:, :, m], MUSCLE_COLORS[m], f"muscle {m + 1} ({MUSCLE_NAMES[m].replace('_', ' ')})")
        ax2.axhline(0.0, color="0.6", lw=0.8)
        if limits is not None:
            for m in (2 * j, 2 * j + 1):
                same = np.isclose(limits[0][2 * j], limits[0][2 * j + 1]) and np.isclose(limits[1][2 * j], limits[1][2 * j + 1])
                if same and m == 2 * j + 1:
                    break
                if not (np.isfinite(limits[0][m]) and np.isfinite(limits[1][m])):
                    continue                                    # a muscle without a catalogue size: no limit
                color = "#c62828" if same else MUSCLE_COLORS[m]
                who = "" if same else f" {m + 1}"
                ax2.axhline(-100.0 * limits[0][m], color=color, lw=1.0, ls=(0, (4, 2)),
                            label=f"max contraction{who} −{100 * limits[0][m]:.0f} %")
                ax2.axhline(100.0 * limits[1][m], color=color, lw=1.0, ls=(0, (1, 1.5)),
                            label=f"max stretch{who} +{100 * limits[1][m]:.0f} %")
        ax2.set_ylabel("length change ε [% of rest length]")
        h1, l1 = ax.get_legend_handles_labels()
        h2, l2 = ax2.get_legend_handles_labels()
        ax.legend(h1 + h2, l1 + l2, fontsize=7, loc="upper right", framealpha=0.8)
        ax.set_title(f"({'abc'[j]}) {joint} joint, {gait_name}", fontsize=10, loc="left")
        ax.grid(alpha=0.3)
    axes[-1].set_xlabel("gait cycle [%]")
    axes[-1].set_xlim(0, 100)
    over = f"(mean ± SD over {ang.shape[0]} subjects)" if ang.shape[0] != 1 else "(one subject)"
    fig.suptitle(f"Joint angles and muscle length changes, {gait_name} {over}", fontsize=10)
    return fig


def velocities(results: dict, design_index: int = 0):
    """Fig. 7 style: velocity dl/dt [m/s] of each muscle; walking solid, running dashed.

    Parameters
    ----------
    results : dict gait name → (Kinematics, GaitSet)
    """
    styles = {"walking": "-", "running": "--"}
    fig, axes = plt.subplots(3, 2, figsize=(8.0, 8.0), sharex=True, constrained_layout=True)
    for m, ax in enumerate(axes.ravel()):
        for g, (kin, gait) in results.items():
            _band(ax, 100.0 * np.asarray(gait.phase), kin.velocity[design_index][:, :, m],
                  MUSCLE_COLORS[m], f"{g} (n={kin.velocity.shape[1]})", ls=styles.get(g, ":"))
        ax.axhline(0.0, color="0.6", lw=0.8)
        ax.set_title(f"({'abcdef'[m]}) muscle {m + 1:02d} — {MUSCLE_NAMES[m].replace('_', ' ')}",
                     fontsize=9, loc="left")
        ax.set_ylabel("velocity [m/s]")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7)
    for ax in axes[-1]:
        ax.set_xlabel("gait cycle [%]")
        ax.set_xlim(0, 100)
    fig.suptitle("Velocity of muscle length change (> 0 lengthening), mean ± SD over subjects", fontsize=10)
    return fig


def stick_figure(design, height: float, angles, phases=(0.0, 0.15, 0.3, 0.45, 0.6, 0.75, 0.9),
                 phase_grid=None, title: str = ""):
    """Leg, exoskeleton attachments and muscle paths at several phases of one cycle.

    Parameters
    ----------
    design : Design
    height : float [m]
    angles : ndarray [T, 3] rad, one cycle (hip flexion, knee flexion, ankle dorsiflexion)
    phases : fractions of the cycle to draw
    phase_grid : ndarray [T] fractions 0..1 (default: uniform)
    """
    angles = np.asarray(angles, float)
    T = angles.shape[0]
    grid = np.linspace(0.0, 1.0, T) if phase_grid is None else np.asarray(phase_grid)
    tendons = design_tendon_lengths(design, height)
    spacing = 0.55 * height * 0.6
    fig, ax = plt.subplots(figsize=(1.6 * len(phases) + 1.5, 4.6), constrained_layout=True)
    for k, ph in enumerate(phases):
        q = np.array([np.interp(ph, grid, angles[:, j]) for j in range(3)])
        p = stick_pose(design, height, q, tendons)
        dx = k * spacing
        A, K, N, heel, toe, pelvis = p["hip"], p["knee"], p["ankle"], p["heel"], p["toe"], p["pelvis"]
        xs = [A, K, N]
        ax.plot([v[0] + dx for v in xs], [v[1] for v in xs], "-", color="0.2", lw=3, solid_capstyle="round")
        ax.plot([N[0] + dx, heel[0] + dx, toe[0] + dx, N[0] + dx], [N[1], heel[1], toe[1], N[1]], "-", color="0.2", lw=2)
        ax.plot([pelvis[0][0] + dx, A[0] + dx, pelvis[1][0] + dx], [pelvis[0][1], A[1], pelvis[1][1]], "-", color="0.45", lw=2)
        for m, (xy, muscle, tendon) in enumerate(zip(p["points"], p["muscle"], p["tendon"])):
            ax.plot(muscle[:, 0] + dx, muscle[:, 1], "-", color=MUSCLE_COLORS[m], lw=3.2, alpha=0.85,
                    solid_capstyle="butt", label=f"{m + 1} {MUSCLE_NAMES[m].replace('_', ' ')}" if k == 0 else None)
            ax.plot(tendon[:, 0] + dx, tendon[:, 1], "-", color=MUSCLE_COLORS[m], lw=0.9)
            ax.plot(xy[:, 0] + dx, xy[:, 1], "o", color=MUSCLE_COLORS[m], ms=2.5)
        for v in xs:
            ax.plot(v[0] + dx, v[1], "o", color="white", mec="0.2", ms=4)
        ax.text(dx, -0.60 * height, f"{100 * ph:.0f} %", ha="center", fontsize=8)
    ax.set_aspect("equal")
    ax.set_xlabel("x, anterior [m] (poses offset for display)")
    ax.set_ylabel("z, superior [m] (hip centre = 0)")
    ax.set_ylim(-0.64 * height, 0.12 * height)
    ax.legend(fontsize=7, loc="center left", bbox_to_anchor=(1.01, 0.5), title="muscle (thick) + tendon (thin)",
              title_fontsize=7)
    ax.set_title(title or f"{design.name}: leg, exoskeleton and muscles at {height * 100:.1f} cm", fontsize=10)
    ax.grid(alpha=0.25)
    return fig
