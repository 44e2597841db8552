"""The result folder of ``exodesign evaluate``."""
from __future__ import annotations

from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np

from ..geometry import MUSCLE_NAMES
from . import figures
from .output import atomic_directory, package_versions, write_json, write_table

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


def _save(fig, folder: Path, stem: str) -> list[str]:
    fig.savefig(folder / f"{stem}.png", dpi=200)
    fig.savefig(folder / f"{stem}.pdf")
    plt.close(fig)
    return [f"{stem}.png", f"{stem}.pdf"]


def write_evaluation(result, out, *, formats=("parquet", "csv"), make_figures: bool = True,
                     overwrite: bool = False, command: str = "") -> Path:
    """Write tables, figures, the design used and metadata to ``out`` (atomically)."""
    out = Path(out)
    with atomic_directory(out, overwrite=overwrite) as tmp:
        files = []
        files += write_table(result.samples(), tmp, "kinematics", formats)
        summary = result.summary()
        files += write_table(summary, tmp, "summary", formats)
        files += write_table(result.population_summary(), tmp, "population_summary", ("csv",))
        result.design.to_yaml(tmp / "design.yaml")
        files.append("design.yaml")
        if make_figures:
            names = {"walking": "fig5_walking", "running": "fig6_running"}
            for g, r in result.gaits.items():
                files += _save(figures.joint_and_length_change(r.kinematics, r.gait, g), tmp, names.get(g, f"fig_{g}"))
                h = float(np.mean(r.gait.height_m))
                mean_cycle = np.asarray(r.gait.angles).mean(axis=0)
                files += _save(figures.stick_figure(result.design, h, mean_cycle, phase_grid=r.gait.phase,
                                                    title=f"{result.design.name}, {g}: mean cycle at {100 * h:.1f} cm"),
                               tmp, f"stick_{g}")
            files += _save(figures.velocities({g: (r.kinematics, r.gait) for g, r in result.gaits.items()}),
                           tmp, "fig7_velocities")
        files.append("README.md")   # written last, below; metadata lists every file but itself
        meta = {
            "command": command,
            "design": result.design.name,
            "gaits": {
                g: {
                    "n_subjects": int(r.gait.n_subjects),
                    "n_samples": int(r.gait.n_samples),
                    "datasets": sorted(set(map(str, r.gait.subjects["dataset"]))),
                    "duration_source_counts": {str(k): int(v) for k, v in
                                               zip(*np.unique(np.asarray(r.gait.duration_source).astype(str), return_counts=True))},
                    "within_limits_all": bool(summary.loc[summary.gait == g, "within_limits"].all())
                    if "within_limits" in summary else None,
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
        )
    return out
