"""A tiny real study (4 walkers, 3 runners, attachments of all muscles move ±3 cm) and its problem."""
from __future__ import annotations

import time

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


#: One study file and one sweep per test process: tests/report_html uses these fixtures too, and a
#: fixture defined in two folders' conftest files would otherwise be built once for each.
_ONCE: dict = {}


def _once(key, make):
    if key not in _ONCE:
        _ONCE[key] = make()
    return _ONCE[key]


def _study_file(tmp_path_factory):
    path = tmp_path_factory.mktemp("study") / "tiny.yaml"
    path.write_text(yaml.safe_dump(STUDY, sort_keys=False))
    return path


@pytest.fixture(scope="session")
def study_file(tmp_path_factory):
    return _once("study_file", lambda: _study_file(tmp_path_factory))


def _sweep(study_file, tmp_path_factory):
    from exodesign.sweep import run_sweep

    out = tmp_path_factory.mktemp("sweep") / "tiny"
    lines: list[str] = []
    t0 = time.perf_counter()
    path = run_sweep(study_file, "150:190:20", out, trials=30, log=lines.append)
    return path, lines, time.perf_counter() - t0


@pytest.fixture(scope="session")
def sweep(study_file, tmp_path_factory):
    """The tiny study swept over 150, 170 and 190 cm (30 trials each): (folder, log lines, wall time).
    Tests leave the folder as it is (a test that writes into a sweep copies it first)."""
    return _once("sweep", lambda: _sweep(study_file, tmp_path_factory))
