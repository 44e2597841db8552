"""Shared fixtures of the engine cross-checks: designs and real gait cycles spanning heights."""
from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from exodesign.anthropometry import HEIGHT_RATIOS
from exodesign.geometry import Attachment
from exodesign.kinematics import with_tendons_from_standing
from exodesign.presets import paper_design

from .._opensim import _no_opensim_log_file  # noqa: F401  (autouse fixture)
from .._sampling import pick_by_height

#: Absolute tolerance of every engine comparison [m, m/s].
TOL = 1e-9
#: Subjects picked per activity, spread over the height range.
N_SUBJECTS = 6


def variant_design():
    """A second design: moved attachments, fixed (absolute) cuff offsets, via points on both
    sides of a joint, another pelvic tilt, reference height and fixed tendon lengths."""
    base = paper_design()
    H = 1.75
    knee = HEIGHT_RATIOS["thigh"] * H
    shank = HEIGHT_RATIOS["shank"] * H
    m = {mu.name: mu for mu in base.muscles}
    new = {
        "gluteus_maximus": dataclasses.replace(
            m["gluteus_maximus"],
            origin=Attachment("pelvis", 0.06, -0.11, offset_scaling="fixed"),
            insertion=Attachment("thigh", 0.30, -0.075, offset_scaling="fixed")),
        "iliopsoas": dataclasses.replace(
            m["iliopsoas"],
            origin=Attachment("pelvis", 0.10, 0.09, along_scaling="fixed"),
            insertion=Attachment("thigh", 0.28, 0.085, along_scaling="fixed", offset_scaling="fixed")),
        "hamstring": dataclasses.replace(
            m["hamstring"],
            origin=Attachment("thigh", 0.05, -0.07, offset_scaling="fixed"),
            via=(Attachment("thigh", knee - 0.03, -0.065, offset_scaling="fixed"),),
            insertion=Attachment("shank", 0.07, -0.055)),
        "quadriceps": dataclasses.replace(
            m["quadriceps"],
            via=(Attachment("thigh", knee, 0.075, offset_scaling="fixed"),
                 Attachment("shank", 0.02, 0.06, offset_scaling="fixed")),
            insertion=Attachment("shank", 0.09, 0.065, offset_scaling="fixed")),
        "gastrocnemius": dataclasses.replace(
            m["gastrocnemius"],
            origin=Attachment("shank", 0.12, -0.065, along_scaling="fixed"),
            insertion=Attachment("foot", -0.055, -0.035)),
        "tibialis_anterior": dataclasses.replace(
            m["tibialis_anterior"],
            via=(Attachment("shank", shank - 0.04, 0.045, offset_scaling="fixed"),
                 Attachment("foot", 0.04, 0.035)),
            insertion=Attachment("foot", 0.13, -0.01, offset_scaling="fixed"),
            size=None),
    }
    muscles = tuple(new[mu.name] for mu in base.muscles)
    d = dataclasses.replace(base, muscles=muscles, pelvic_tilt=math.radians(7.5), reference_height=H,
                            tendon="fixed", name="variant")
    return with_tendons_from_standing(d)


DESIGNS = {"paper": paper_design, "variant": variant_design}


@pytest.fixture(scope="session", params=sorted(DESIGNS))
def design(request):
    return DESIGNS[request.param]()


def _load(activity: str):
    try:
        from exodesign.gait import load_population
    except ImportError as e:  # the gait loader is written in parallel
        pytest.skip(f"exodesign.gait.load_population not available: {e}")
    return load_population("default").gait(activity)


@dataclasses.dataclass
class GaitSubset:
    activity: str
    angles: np.ndarray      # [S, T, 3] rad
    rates: np.ndarray       # [S, T, 3] rad/s
    heights: np.ndarray     # [S] m
    subject_ids: list


_GAIT_CACHE: dict = {}


@pytest.fixture(scope="session", params=["walking", "running"])
def gait(request):
    """≥ 5 real cycles of one activity (walking, running) spanning the height range."""
    act = request.param
    if act not in _GAIT_CACHE:
        gs = _load(act)
        idx = pick_by_height(gs.height_m, N_SUBJECTS)
        ids = list(np.asarray(gs.subjects["subject_id"])[idx]) if len(gs.subjects) == len(gs.height_m) \
            else [str(i) for i in idx]
        _GAIT_CACHE[act] = GaitSubset(act, np.asarray(gs.angles, float)[idx], np.asarray(gs.rates, float)[idx],
                                      np.asarray(gs.height_m, float)[idx], ids)
    sub = _GAIT_CACHE[act]
    assert sub.angles.shape[0] >= 5, f"need >= 5 {act} cycles, got {sub.angles.shape[0]}"
    return sub


@pytest.fixture(scope="session")
def random_poses():
    """Poses over and beyond the gait range: hip −60…130°, knee −10…150°, ankle −50…40°."""
    rng = np.random.default_rng(20240611)
    lo = np.radians([-60.0, -10.0, -50.0])
    hi = np.radians([130.0, 150.0, 40.0])
    q = rng.uniform(lo, hi, (400, 3))
    qd = rng.normal(0.0, 4.0, (400, 3))
    return q, qd


#: Largest differences seen, per engine and quantity (printed by ``-s`` / kept for the docs).
OBSERVED: dict = {}


def record(engine: str, what: str, value: float) -> None:
    key = (engine, what)
    OBSERVED[key] = max(OBSERVED.get(key, 0.0), float(value))


def pytest_terminal_summary(terminalreporter):
    if OBSERVED:
        terminalreporter.write_sep("-", "engine cross-check: max abs differences")
        for (engine, what), v in sorted(OBSERVED.items()):
            terminalreporter.write_line(f"{engine:10s} {what:28s} {v:.3e}")
