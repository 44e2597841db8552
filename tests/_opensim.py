"""Fixtures shared by the test packages that drive OpenSim."""
from __future__ import annotations

import pytest


@pytest.fixture(scope="session", autouse=True)
def _no_opensim_log_file():
    """OpenSim writes opensim.log into the working directory when it logs; keep tests clean."""
    try:
        import opensim
    except ImportError:
        yield
        return
    opensim.Logger.removeFileSink()
    yield
