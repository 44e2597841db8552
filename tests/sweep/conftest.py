"""A tiny real study (4 walkers, 3 runners, attachments of all muscles move ±3 cm) and its problem."""
from __future__ import annotations

import matplotlib
import pytest
import yaml

from exodesign.optimize.setup import build_problem
from exodesign.study import study_from_dict

matplotlib.use("Agg")

STUDY = {
    "format": "exodesign-study/1",
    "name": "tiny-sweep",
    "population": {"subjects": ["wbds-walk-s0[1-4]", "fukuchi-run-g01s0[1-3]"]},
    "design_space": {
        "base": "paper",
        "variables": [{"muscles": "all", "points": ["origin", "insertion"], "coordinates": ["along", "offset"],
                       "delta_m": [-0.03, 0.03]}],
    },
    "requirements": [{"action": "ankle_plantar_flexion", "gait": "walking", "phase_percent": [40, 60],
                      "torque_nm_per_kg": 0.10}],
    "objectives": ["walking_velocity", "running_velocity", "volume"],
    "optimizer": {"population_size": 10, "trials": 40, "seed": 3},
    # the covering cases below were built on the McKibben limits themselves
    "margins": {"contraction_points": 0.0, "stretch_points": 0.0, "torque_safety_factor": 1.0},
}


@pytest.fixture(scope="session")
def tiny_study():
    return study_from_dict(STUDY)


@pytest.fixture(scope="session")
def tiny_problem(tiny_study):
    return build_problem(tiny_study, ".")


@pytest.fixture(scope="session")
def study_file(tmp_path_factory):
    path = tmp_path_factory.mktemp("study") / "tiny.yaml"
    path.write_text(yaml.safe_dump(STUDY, sort_keys=False))
    return path
