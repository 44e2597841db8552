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


#: Fixtures that build a run (seconds to minutes) shared by several tests, first match first: under
#: ``pytest -n`` (``--dist loadgroup``, see pyproject.toml) the tests sharing one are sent to one
#: worker, so it is built once. A fixture imported into another folder's conftest (tests/report_html
#: takes tests/optimize_report's ``run`` and tests/sweep's ``sweep``) is the same fixture: the group
#: is named by the fixture's function, not by where it is visible.
SHARED_RUNS = ("default_study_run", "robust_run", "sweep", "ten_trial_run", "run", "figure_run", "default_run",
               "tiny_run", "started", "browser")


def _group(item) -> str | None:
    """The xdist group of ``item``: the first shared run it uses, named by its fixture function."""
    for name in SHARED_RUNS:
        if name in getattr(item, "fixturenames", ()):
            defs = item._fixtureinfo.name2fixturedefs.get(name)
            func = getattr(defs[-1], "func", None) if defs else None
            return f"{name}@{func.__module__}.{func.__qualname__}" if func is not None else name
    return None


def pytest_collection_modifyitems(config, items):
    """Tests that share a run go to one worker; the modules with long tests (``slow``) are started
    first, so that no long test is left to run alone at the end, and inside a module its long tests
    first. A module's tests stay together, so a module-scoped fixture is built once."""
    slow_modules = set()
    for item in items:
        group = _group(item)
        if group is not None:
            item.add_marker(pytest.mark.xdist_group(group))
        if item.get_closest_marker("slow") is not None:
            slow_modules.add(item.module.__name__ if item.module is not None else "")
    order = {}
    for item in items:
        order.setdefault(item.module.__name__ if item.module is not None else "", len(order))

    def key(item):
        module = item.module.__name__ if item.module is not None else ""
        return module not in slow_modules, order[module], item.get_closest_marker("slow") is None

    items.sort(key=key)
