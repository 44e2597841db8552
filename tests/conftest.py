"""Shared fixtures: random but valid designs, and the shipped population."""
from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from exodesign.geometry import Attachment, Design, Muscle, MUSCLE_NAMES, muscle_segments
from exodesign.kinematics import standing_path_lengths
from exodesign.presets import paper_design


def _att(rng, segment):
    """A random attachment on ``segment`` with random scalings [m]."""
    if segment == "pelvis":
        along, offset = rng.uniform(-0.05, 0.15), rng.choice([-1, 1]) * rng.uniform(0.05, 0.15)
    elif segment in ("thigh", "shank"):
        along, offset = rng.uniform(0.02, 0.38), rng.choice([-1, 1]) * rng.uniform(0.04, 0.12)
    else:
        along, offset = rng.uniform(-0.08, 0.18), rng.uniform(-0.06, 0.03)
    return Attachment(segment, float(along), float(offset),
                      str(rng.choice(["height", "fixed"])), str(rng.choice(["height", "fixed"])))


def random_design(rng, vias=True, tendon="standing") -> Design:
    """A random six-muscle design; some muscles get via points on either segment."""
    muscles = []
    for i, name in enumerate(MUSCLE_NAMES):
        prox, dist = muscle_segments(i)
        via = ()
        if vias and rng.random() < 0.5:
            via = tuple([_att(rng, prox)] * int(rng.integers(0, 2)) + [_att(rng, dist)] * int(rng.integers(0, 2)))
        muscles.append(Muscle(name, _att(rng, prox), _att(rng, dist), rest_length=float(rng.uniform(0.15, 0.4)),
                              diameter=0.02, via=via))
    d = Design(tuple(muscles), pelvic_tilt=float(np.radians(rng.uniform(0, 20))),
               reference_height=float(rng.uniform(1.6, 1.8)), tendon=tendon, name="random")
    # rest lengths a random share of the standing path, so tendons are non-negative
    L0 = standing_path_lengths(d, d.reference_height)
    return replace(d, muscles=tuple(replace(m, rest_length=float(rng.uniform(0.6, 0.95) * L))
                                    for m, L in zip(d.muscles, L0)))


@pytest.fixture
def rng():
    return np.random.default_rng(20261213)


@pytest.fixture(scope="session")
def paper():
    return paper_design()


@pytest.fixture(scope="session")
def population():
    from exodesign.gait import load_population
    return load_population("default")


#: Fixtures that build a run (tens of seconds to minutes) shared by several tests: under
#: ``pytest -n`` (``--dist loadgroup``, see pyproject.toml) the tests sharing one are sent to one
#: worker, so it is built once.
SHARED_RUNS = ("default_study_run", "robust_run", "sweep", "run", "figure_run", "default_run", "browser")


def pytest_collection_modifyitems(config, items):
    """Tests that share a run go to one worker; the long ones (``slow``) are started first, so that
    no long test is left to run alone at the end."""
    for item in items:
        for name in SHARED_RUNS:
            if name in getattr(item, "fixturenames", ()):
                defs = item._fixtureinfo.name2fixturedefs.get(name)
                where = defs[-1].baseid if defs else ""
                item.add_marker(pytest.mark.xdist_group(f"{name}@{where}"))
                break
    items.sort(key=lambda item: item.get_closest_marker("slow") is None)
