"""The result folder of ``exodesign evaluate``."""
from __future__ import annotations

from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np

from ..actuators import get_size
from ..evaluation import fit_table, margin_table, muscle_limits
from ..gait.population import intake_record
from ..geometry import MUSCLE_NAMES
from . import figures
from .pneumatics_report import pneumatics_markdown, template_gaits
from ..files import atomic_directory, write_json, write_table
from .output import package_versions
from ..sizing import LIMIT_TOLERANCE

COLUMN_DOC = """\
| column | meaning | unit |
|---|---|---|
| subject_id, gait, sample | subject, gait (walking/running), sample index in the cycle | – |
| phase_percent | time in the gait cycle | % |
| muscle, muscle_number, joint | muscle name, the paper's number 1–6, the joint it spans | – |
| joint_angle_deg | angle of that joint (hip flexion, knee flexion, ankle dorsiflexion) | deg |
| path_length_m | origin-to-insertion path length L (muscle + tendon) | m |
| muscle_length_m | muscle length l = L − tendon length | m |
| length_change | ε = (l − l0)/l0, > 0 elongation | fraction |
| contraction | κ = −ε, > 0 shortening | fraction |
| velocity_mps | dl/dt, > 0 lengthening | m/s |
| moment_arm_m | r = −dL/dθ about the spanned joint's angle | m |
"""


FIT_DOC = """\
| column | meaning | unit |
|---|---|---|
| subject_id, gait, height_m | wearer, gait, body height | –, –, m |
| fits | every muscle within its contraction and stretch limits and its tendon ≥ 0 | bool |
| verdict | `fits`, or `fails: ` and each failure, worst first, joined with `; ` | – |
| min_contraction_margin, min_stretch_margin | limit − observed, the smallest over the six muscles; < 0 over the limit | fraction of rest length |
| n_failures | failed checks (muscle × contraction, stretch, tendon) | – |
"""

PNEUMATIC_DOC = """(units in the names): `gait`, `subject_id`, `height_m`, `mass_kg`;
`assistance_reached.<joint>` (share of the asked moment delivered, in the asked sense) and
`feasible_share.<joint>` (share of the asked samples within the size's maximum pressure), 1 where
nothing is asked; `peak_pressure_bar.<muscle>` (gauge); `air_nl_per_stride.<muscle>` (isothermal)
and `air_nl_per_stride.isothermal` / `.adiabatic` (all six; ISO 8778 free air); `consumption_nl_min`
(at the wearer's stride duration); `valve_c_dm3_s_bar.<muscle>` (ISO 6358-1 sonic conductance the
profile needs, the larger of fill and exhaust); `bottle_run_time_min`; `compressor_power_w`
(adiabatic, with the stated efficiency); `work_j.<joint>.positive` / `.negative` (of the moment
delivered, per stride). NaN where a muscle is stretched past the ideal braid's straight limit.
"""

MARGIN_DOC = """\
| column | meaning | unit |
|---|---|---|
| muscle, gait | muscle; gait, or `all` over every gait | – |
| contraction_limit, stretch_limit | catalogue limits (empty for a muscle without a size) | fraction of rest length |
| max_contraction, max_stretch | the largest over the wearers | fraction of rest length |
| contraction_margin, stretch_margin | limit − largest: the smallest margin; < 0 over the limit | fraction of rest length |
| worst_contraction_subject, worst_stretch_subject | the wearer of the largest | – |
| min_tendon_length_m | the shortest tendon over the wearers | m |
"""


def _points(margin: float) -> str:
    """A margin (fraction) in signed percentage points: one decimal, more when a margin beyond
    the tolerance would print as zero; margins within the tolerance print as +0.0."""
    if not np.isfinite(margin):
        return "–"
    if abs(margin) <= LIMIT_TOLERANCE:
        return "+0.0"
    for d in range(1, 13):
        s = f"{100.0 * margin:+.{d}f}"
        if float(s) != 0.0:
            return s
    return s


def _percent(value: float) -> str:
    return "–" if not np.isfinite(value) else f"{100.0 * value:.6g} %"


def _margin_rows(margins):
    """Rows of gait "all" when there are several gaits, else those of the one gait."""
    return margins[margins.gait == "all"] if (margins.gait == "all").any() else margins


def margins_lines(margins) -> list[str]:
    """The margins table as text lines, in percentage points of rest length and mm."""
    rows = _margin_rows(margins)
    gaits = [g for g in dict.fromkeys(margins.gait) if g != "all"]
    head = (f"margins over all wearers ({', '.join(gaits)}): limit − largest, percentage points of rest "
            "length; < 0 over the limit")
    w = max([len("worst wearer")] + [len(str(v)) for v in rows.worst_contraction_subject]
            + [len(str(v)) for v in rows.worst_stretch_subject])
    cols = f"  {'muscle':<18} {'contraction':>11} {'limit':>6}  {'worst wearer':<{w}}  " \
           f"{'stretch':>7} {'limit':>6}  {'worst wearer':<{w}}  {'shortest tendon':>15}"
    lines = [head, cols]
    for r in rows.itertuples(index=False):
        lines.append(f"  {r.muscle:<18} {_points(r.contraction_margin):>11} {_percent(r.contraction_limit):>6}  "
                     f"{r.worst_contraction_subject:<{w}}  {_points(r.stretch_margin):>7} "
                     f"{_percent(r.stretch_limit):>6}  {r.worst_stretch_subject:<{w}}  "
                     f"{1000.0 * r.min_tendon_length_m:>12.1f} mm")
    return lines


def fit_lines(fit) -> list[str]:
    """One line per wearer and gait (``<subject_id> <gait>: <verdict>``)."""
    return [f"{r.subject_id} {r.gait}: {r.verdict}" for r in fit.itertuples(index=False)]


def fit_count_line(fit) -> str:
    """``fits N of M wearers (walking: a of b, running: c of d)``."""
    per_gait = ", ".join(f"{g}: {int(fit.fits[fit.gait == g].sum())} of {int((fit.gait == g).sum())}"
                         for g in dict.fromkeys(fit.gait))
    return f"fits {int(fit.fits.sum())} of {len(fit)} wearers ({per_gait})"


def margins_markdown(margins) -> str:
    """The margins table (one gait or `all`) as Markdown, in percentage points of rest length and mm."""
    out = ["| muscle | contraction margin (points) | limit | worst wearer | stretch margin (points) | limit "
           "| worst wearer | shortest tendon (mm) |", "|---|---:|---:|---|---:|---:|---|---:|"]
    for r in _margin_rows(margins).itertuples(index=False):
        out.append(f"| {r.muscle} | {_points(r.contraction_margin)} | {_percent(r.contraction_limit)} | "
                   f"{r.worst_contraction_subject} | {_points(r.stretch_margin)} | {_percent(r.stretch_limit)} | "
                   f"{r.worst_stretch_subject} | {1000.0 * r.min_tendon_length_m:.1f} |")
    return "\n".join(out) + "\n"


def _save(fig, folder: Path, stem: str) -> list[str]:
    fig.savefig(folder / f"{stem}.png", dpi=200)
    fig.savefig(folder / f"{stem}.pdf")
    plt.close(fig)
    return [f"{stem}.png", f"{stem}.pdf"]


def write_evaluation(result, out, *, formats=("parquet", "csv"), make_figures: bool = True,
                     overwrite: bool = False, command: str = "", pneumatics=None) -> Path:
    """Write tables, figures, the design used and metadata to ``out`` (atomically); with
    ``pneumatics`` = (table, profiles, assistance block) also the pneumatics table and figures."""
    out = Path(out)
    with atomic_directory(out, overwrite=overwrite) as tmp:
        files = []
        files += write_table(result.samples(), tmp, "kinematics", formats)
        summary = result.summary()
        files += write_table(summary, tmp, "summary", formats)
        files += write_table(result.population_summary(), tmp, "population_summary", ("csv",))
        fit, margins = fit_table(summary), margin_table(summary)
        files += write_table(fit, tmp, "fit", formats)
        files += write_table(margins, tmp, "margins", formats)
        if pneumatics is not None:
            files += write_table(pneumatics[0], tmp, "pneumatics", formats)
        result.design.to_yaml(tmp / "design.yaml")
        files.append("design.yaml")
        if make_figures:
            names = {"walking": "fig5_walking", "running": "fig6_running"}
            lim = muscle_limits(result.design)            # the McKibben limits drawn (NaN: a muscle without a size)
            for g, r in result.gaits.items():
                files += _save(figures.joint_and_length_change(r.kinematics, r.gait, g,
                                                               limits=(lim["max_contraction"], lim["max_stretch"])),
                               tmp, names.get(g, f"fig_{g}"))
                h = float(np.mean(r.gait.height_m))
                mean_cycle = np.asarray(r.gait.angles).mean(axis=0)
                files += _save(figures.stick_figure(result.design, h, mean_cycle, phase_grid=r.gait.phase,
                                                    title=f"{result.design.name}, {g}: mean cycle at {100 * h:.1f} cm"),
                               tmp, f"stick_{g}")
            files += _save(figures.velocities({g: (r.kinematics, r.gait) for g, r in result.gaits.items()}),
                           tmp, "fig7_velocities")
            if pneumatics is not None:
                from .pneumatics_report import pressure_figure

                pmax = np.array([get_size(m.size).max_pressure / 1e5 for m in result.design.muscles])
                for g, prof in pneumatics[1].items():
                    files += _save(pressure_figure(prof, g, f"{result.design.name}, {g}: moments and pressures over "
                                                            f"{prof['pressure'].shape[0]} wearers", pmax), tmp,
                                   f"pressures_{g}")
        files.append("README.md")   # written last, below; metadata lists every file but itself
        meta = {
            "command": command,
            "design": result.design.name,
            "assistance": None if pneumatics is None else pneumatics[2].model_dump(mode="json"),
            "gaits": {
                g: {
                    "n_subjects": int(r.gait.n_subjects),
                    "n_samples": int(r.gait.n_samples),
                    "datasets": sorted(set(map(str, r.gait.subjects["dataset"]))),
                    "duration_source_counts": {str(k): int(v) for k, v in
                                               zip(*np.unique(np.asarray(r.gait.duration_source).astype(str), return_counts=True))},
                    "within_limits_all": bool(summary.loc[summary.gait == g, "within_limits"].all())
                    if "within_limits" in summary else None,
                    "wearers_fit": int(fit.fits[fit.gait == g].sum()),
                    **({"user_files": intake_record(r.gait)} if intake_record(r.gait) else {}),
                }
                for g, r in result.gaits.items()
            },
            "muscles": list(MUSCLE_NAMES),
            "files": files,
            "versions": package_versions(),
        }
        write_json(tmp / "metadata.json", meta)
        (tmp / "README.md").write_text(
            f"# exodesign evaluate — {result.design.name}\n\n"
            f"Command: `{command}`\n\n"
            "Files: " + ", ".join(f"`{f}`" for f in files + ["metadata.json"]) + "\n\n"
            "## kinematics table (one row per subject × gait × sample × muscle)\n\n" + COLUMN_DOC +
            "\n`summary` has one row per subject × gait × muscle: peaks over the cycle "
            "(max contraction and stretch as fractions of rest length, velocities in m/s) and, where the "
            "muscle has a catalogue size, its limits and `within_limits` (contraction and stretch within "
            "their limits and the tendon not negative: a negative tendon means the design does not fit "
            "that wearer).\n"
            "\n## fit table (one row per subject × gait)\n\n" + FIT_DOC +
            "\nA contraction or stretch within 1e-9 of its limit counts as within (as `within_limits`); "
            "muscles without a catalogue size have no contraction and stretch check.\n"
            "\n## margins table (one row per gait × muscle, and gait `all` when there are several gaits)\n\n"
            + MARGIN_DOC +
            f"\n## Fit\n\n{fit_count_line(fit)}.\n\n" + margins_markdown(margins)
            + ("" if pneumatics is None else "\n" + pneumatics_markdown(
                pneumatics[0], pneumatics[1], pneumatics[2],
                template_gaits({g: r.gait for g, r in result.gaits.items()}, pneumatics[1]),
                figure_files=[f for f in files if f.startswith("pressures_") and f.endswith(".png")])
               + "\nThe `pneumatics` table has one row per wearer × gait; columns " + PNEUMATIC_DOC)
        )
    return out
