"""Writing the IMU result: the gait file and its companions, and the figure of the cycles.

``OUT.csv`` (e.g. ``gait.csv``) is the mean cycle as a **time-based** angle CSV that
:func:`exodesign.gait.read_angle_csv` reads and ``exodesign evaluate --data OUT.csv --gait
walking --height-m H`` takes as it is: ``time`` runs from 0 to the mean cycle duration [s]
(101 rows by default, the last row = the next heel strike), so with no events the file is one
cycle of that duration. Columns::

    time, hip_flexion_deg, knee_flexion_deg, ankle_dorsiflexion_deg,
    hip_flexion_sd_deg, knee_flexion_sd_deg, ankle_dorsiflexion_sd_deg, cycle_pct

(the SD and ``cycle_pct`` columns are ignored by the reader). With ``side="both"`` the mean is
over the selected cycles of both legs (each normalised to its own stride) and
``OUT_R.csv``/``OUT_L.csv`` hold each leg's mean in the same layout. Next to it:

- ``OUT_cycles.csv``: every cycle, long form (side, cycle, start_s, end_s, duration_s,
  selected, rejected_because, cycle_pct, the three angles in degrees);
- ``OUT.json``: the numbers (cycles per side, rejections and why, cycle duration, cadence,
  knee peak, ranges, static pose, sensor-to-segment alignment, warnings);
- ``OUT.png`` with ``plot=True``: the cycles of each side with mean ± SD.
"""
from __future__ import annotations

import json
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pandas as pd

from ..files import StagedFiles
from ..gait.series import ANGLE_NAMES

SD_NAMES = tuple(f"{a}_sd_deg" for a in ANGLE_NAMES)


def mean_cycle_frame(mean, sd, duration_s) -> pd.DataFrame:
    t = mean.shape[0]
    tau = np.linspace(0.0, 1.0, t)
    df = pd.DataFrame({"time": tau * float(duration_s)})
    for j, a in enumerate(ANGLE_NAMES):
        df[f"{a}_deg"] = np.degrees(mean[:, j])
    for j, a in enumerate(SD_NAMES):
        df[a] = np.degrees(sd[:, j])
    df["cycle_pct"] = 100.0 * tau
    return df


def cycles_frame(result) -> pd.DataFrame:
    parts = []
    for s in result.sides:
        c = result.cycles[s]
        k, t = c.angles.shape[:2]
        pct = np.tile(np.linspace(0.0, 100.0, t), k)
        d = {"side": s, "cycle": np.repeat(np.arange(1, k + 1), t),
             "start_s": np.repeat(c.start_s, t), "end_s": np.repeat(c.end_s, t),
             "duration_s": np.repeat(c.duration_s, t), "selected": np.repeat(c.selected, t),
             "rejected_because": np.repeat(c.reason, t), "cycle_pct": pct}
        for j, a in enumerate(ANGLE_NAMES):
            d[f"{a}_deg"] = np.degrees(c.angles[:, :, j]).reshape(-1)
        parts.append(pd.DataFrame(d))
    return pd.concat(parts, ignore_index=True)


def plot_cycles(result, path) -> None:
    """Figure: rows hip/knee/ankle, one column per side; cycles, rejected ones dotted, mean ± SD."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    sides = result.sides
    fig, axes = plt.subplots(3, len(sides), figsize=(4.8 * len(sides), 8.0), squeeze=False,
                             sharex=True)
    labels = ("hip flexion [deg]", "knee flexion [deg]", "ankle dorsiflexion [deg]")
    for col, s in enumerate(sides):
        c = result.cycles[s]
        t = c.angles.shape[1]
        pct = np.linspace(0, 100, t)
        for j in range(3):
            ax = axes[j, col]
            for i in range(c.n_cycles):
                y = np.degrees(c.angles[i, :, j])
                if c.selected[i]:
                    ax.plot(pct, y, color="0.6", lw=0.6)
                elif c.reason[i]:
                    ax.plot(pct, y, color="tab:red", lw=0.6, ls=":")
            m, sd = np.degrees(c.mean[:, j]), np.degrees(c.sd[:, j])
            ax.fill_between(pct, m - sd, m + sd, color="tab:blue", alpha=0.25, lw=0)
            ax.plot(pct, m, color="tab:blue", lw=2)
            ax.axhline(0, color="k", lw=0.4)
            ax.set_ylabel(labels[j])
            ax.grid(alpha=0.3)
        axes[0, col].set_title(f"side {s}: {c.n_selected} cycles averaged, "
                               f"{c.n_cycles - c.n_accepted} rejected (dotted)\n"
                               f"cycle {c.mean_duration_s:.2f} s", fontsize=9)
        axes[-1, col].set_xlabel("gait cycle [%] (heel strike to heel strike)")
    fig.suptitle("IMU gait cycles: mean ± SD (blue), averaged cycles (grey)", fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def _json_default(o):
    if isinstance(o, (np.integer,)):
        return int(o)
    if isinstance(o, (np.floating,)):
        return None if not np.isfinite(o) else float(o)
    if isinstance(o, np.ndarray):
        return o.tolist()
    if isinstance(o, np.str_):
        return str(o)
    return str(o)


def _clean(obj):
    """Make a summary JSON-safe: numpy scalars, NaN → null, numpy-str keys → str."""
    if isinstance(obj, dict):
        return {str(k): _clean(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_clean(v) for v in obj]
    if isinstance(obj, (float, np.floating)):
        return None if not np.isfinite(obj) else float(obj)
    if isinstance(obj, np.integer):
        return int(obj)
    if isinstance(obj, np.str_):
        return str(obj)
    return obj


def write_result(result, out, plot: bool = False, extra: dict | None = None) -> list[Path]:
    """Write OUT.csv and its companions (module docstring), each atomically (temp + os.replace).

    All files are written to temporary names first and renamed only when all succeeded.
    Returns the paths written.
    """
    out = Path(out)
    stem, folder = out.stem, out.parent
    folder.mkdir(parents=True, exist_ok=True)
    plan: list[tuple[Path, Callable[..., object]]] = []   # (final path, writer)
    plan.append((out, lambda p: mean_cycle_frame(result.mean, result.sd, result.duration_s)
                 .to_csv(p, index=False, float_format="%.10g")))
    if len(result.sides) > 1:
        for s in result.sides:
            c = result.cycles[s]
            plan.append((folder / f"{stem}_{s}.csv",
                         lambda p, c=c: mean_cycle_frame(c.mean, c.sd, c.mean_duration_s)
                         .to_csv(p, index=False, float_format="%.10g")))
    plan.append((folder / f"{stem}_cycles.csv",
                 lambda p: cycles_frame(result).to_csv(p, index=False, float_format="%.10g")))
    summary = result.summary()
    summary["files"] = {"gait": out.name}
    if len(result.sides) > 1:
        summary["files"].update({f"gait_{s}": f"{stem}_{s}.csv" for s in result.sides})
    summary["files"]["cycles"] = f"{stem}_cycles.csv"
    if plot:
        summary["files"]["plot"] = f"{stem}.png"
    if extra:
        summary.update(extra)
    plan.append((folder / f"{stem}.json", lambda p: Path(p).write_text(
        json.dumps(_clean(summary), indent=2, default=_json_default) + "\n")))
    if plot:
        plan.append((folder / f"{stem}.png", lambda p: plot_cycles(result, p)))
    with StagedFiles() as staged:
        for final, writer in plan:
            staged.add(final, writer, keep_suffix=True)    # matplotlib picks the format from the suffix
        return staged.commit()
