"""Fixtures of the export tests: designs, a small run folder, real gait cycles over the height range."""
from __future__ import annotations

import csv
import dataclasses
import math
from pathlib import Path

import numpy as np
import pytest
import yaml

from exodesign.geometry import Attachment, Design
from exodesign.kinematics import with_tendons_from_standing
from exodesign.presets import paper_design

from .._opensim import _no_opensim_log_file  # noqa: F401  (autouse fixture)
from .._sampling import pick_by_height

#: Absolute tolerance of the engine comparisons [m] and of the .mot angles [rad].
TOL = 1e-9
#: Subjects per gait, spread over the height range.
N_SUBJECTS = 6
STUDY = Path(__file__).resolve().parents[2] / "studies" / "default.yaml"


def variant_design(tendon: str = "standing") -> Design:
    """Moved attachments with fixed (absolute) scalings, via points on both sides of the knee and
    the ankle, a 10 mm muscle (8 bar), a muscle without catalogue size (nearest: 40 mm), standing
    length changes ε0 ≠ 0, another tilt and reference height."""
    base = paper_design()
    m = {mu.name: mu for mu in base.muscles}
    new = {
        "gluteus_maximus": dataclasses.replace(
            m["gluteus_maximus"], origin=Attachment("pelvis", 0.06, -0.11, offset_scaling="fixed"),
            standing_length_change=0.02),
        "iliopsoas": dataclasses.replace(m["iliopsoas"], standing_length_change=-0.03),
        "hamstring": dataclasses.replace(
            m["hamstring"], via=(Attachment("thigh", 0.40, -0.065, offset_scaling="fixed"),
                                 Attachment("shank", 0.03, -0.03))),
        "quadriceps": dataclasses.replace(
            m["quadriceps"], via=(Attachment("thigh", 0.43, 0.075, offset_scaling="fixed"),
                                  Attachment("shank", 0.02, 0.06, offset_scaling="fixed")),
            standing_length_change=0.01),
        "gastrocnemius": dataclasses.replace(m["gastrocnemius"], size=None, diameter=0.036),
        "tibialis_anterior": dataclasses.replace(
            m["tibialis_anterior"], size="10mm", diameter=0.010,
            via=(Attachment("shank", 0.38, 0.045, offset_scaling="fixed"), Attachment("foot", 0.04, 0.035))),
    }
    d = dataclasses.replace(base, muscles=tuple(new[mu.name] for mu in base.muscles),
                            pelvic_tilt=math.radians(7.5), reference_height=1.75, name="variant",
                            description="test variant")
    if tendon == "fixed":
        d = with_tendons_from_standing(dataclasses.replace(d, tendon="fixed", name="variant-fixed"))
    return d


DESIGNS = {"paper": paper_design, "variant": variant_design, "variant-fixed": lambda: variant_design("fixed")}


@pytest.fixture(scope="session", params=sorted(DESIGNS))
def design(request) -> Design:
    return DESIGNS[request.param]()


@pytest.fixture(scope="session")
def design_file(tmp_path_factory) -> Path:
    """The variant design as a design YAML (RUN_DIR given as a file)."""
    path = tmp_path_factory.mktemp("design_file") / "variant.yaml"
    variant_design().to_yaml(path)
    return path


def make_run_folder(root: Path, *, knee: int | None = 7, study_changes=None, with_study: bool = True) -> Path:
    """A run folder as ``exodesign optimize`` leaves it (the files export reads): designs/ (with
    recommended.yaml = trial ``knee``), pareto_both.csv (number, knee, design_file), metadata.json
    (its ``recommended`` record; nothing feasible when ``knee`` is None), study.resolved.yaml (the
    default study, adults, with ``study_changes`` applied to its dict)."""
    import json

    from exodesign.optimize.run_folder import resolved_study_dict
    from exodesign.study import load_study, study_from_dict

    run = root
    (run / "designs").mkdir(parents=True)
    paper, variant = paper_design(), variant_design()
    files = {"both_7": paper, "walking_7": paper, "running_7": paper, "both_12": variant,
             "walking_21": variant_design("fixed"), "least_infeasible_3": variant}
    for stem, d in files.items():
        dataclasses.replace(d, name=f"default-{stem}").to_yaml(run / "designs" / f"{stem}.yaml")
    with open(run / "pareto_both.csv", "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["number", "knee", "design_file", "feasible"])
        for n in (12, 7):
            w.writerow([n, n == knee, f"designs/both_{n}.yaml", True])
    if knee is not None:
        dataclasses.replace(files[f"both_{knee}"], name="default-recommended").to_yaml(
            run / "designs" / "recommended.yaml")
        rec = {"set": "both", "trial": knee, "design_file": "designs/recommended.yaml", "feasible": True}
    else:
        rec = {"set": "least_infeasible", "trial": 3, "design_file": "designs/least_infeasible_3.yaml",
               "feasible": False}
    (run / "metadata.json").write_text(json.dumps({"format": "exodesign-optimize-run/1", "recommended": rec}))
    if with_study:
        study, folder = load_study(STUDY)
        d = resolved_study_dict(study, folder)
        for key, value in (study_changes or {}).items():
            parts = key.split(".")
            node = d
            for p in parts[:-1]:
                node = node[p]
            node[parts[-1]] = value
        study_from_dict(d)        # still valid
        (run / "study.resolved.yaml").write_text(yaml.safe_dump(d, sort_keys=False))
    return run


@pytest.fixture(scope="session")
def run_folder(tmp_path_factory) -> Path:
    """Run folder with trials 7 (paper; knee point), 12 (variant), 21, 3; study limits
    max_pressure_pa = 5e5 (caps the 6 bar / 8 bar catalogue pressures)."""
    return make_run_folder(tmp_path_factory.mktemp("run") / "run",
                           study_changes={"limits.max_pressure_pa": 5.0e5})


@dataclasses.dataclass
class Cycles:
    gait: str
    angles: np.ndarray      # [S, T, 3] rad
    rates: np.ndarray       # [S, T, 3] rad/s
    heights: np.ndarray     # [S] m
    subject_ids: list


@pytest.fixture(scope="session", params=["walking", "running"])
def cycles(request, population) -> Cycles:
    """≥ 5 subjects' real mean cycles of one gait, spread over the height range."""
    gs = population.gait(request.param)
    idx = pick_by_height(gs.height_m, N_SUBJECTS)
    assert len(idx) >= 5
    return Cycles(request.param, np.asarray(gs.angles, float)[idx], np.asarray(gs.rates, float)[idx],
                  np.asarray(gs.height_m, float)[idx], [gs.subject_ids[i] for i in idx])


#: Largest differences seen (printed at the end of the run, kept for docs/export.md).
OBSERVED: dict = {}


def record(what: str, value: float) -> None:
    OBSERVED[what] = max(OBSERVED.get(what, 0.0), float(value))


def pytest_terminal_summary(terminalreporter):
    if OBSERVED:
        terminalreporter.write_sep("-", "export: max differences against exodesign")
        for what, v in sorted(OBSERVED.items()):
            terminalreporter.write_line(f"{what:48s} {v:.3e}")
