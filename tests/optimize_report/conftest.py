from __future__ import annotations

import warnings

import pytest
from optuna.storages.journal import JournalFileBackend, JournalStorage

from exodesign.runs import report_run

from .helpers import fill, make_problem, make_study


#: One study, problem and run per test process: tests/report_html uses these fixtures too, and a
#: fixture defined in two folders' conftest files would otherwise be built once for each.
_ONCE: dict = {}


def _once(key, make):
    if key not in _ONCE:
        _ONCE[key] = make()
    return _ONCE[key]


@pytest.fixture(scope="session")
def tiny_study():
    return _once("study", make_study)


@pytest.fixture(scope="session")
def tiny_problem(tiny_study):
    return _once("problem", lambda: make_problem(tiny_study))


class Run:
    def __init__(self, folder, study, problem, ostudy, ev, meta):
        self.folder, self.study, self.problem, self.ostudy, self.ev, self.meta = folder, study, problem, ostudy, ev, meta

    def text(self, name="report.md"):
        return (self.folder / name).read_text()


@pytest.fixture(scope="session")
def run(tmp_path_factory, tiny_study, tiny_problem):
    return _once("run", lambda: _make_run(tmp_path_factory, tiny_study, tiny_problem))


def _make_run(tmp_path_factory, tiny_study, tiny_problem):
    folder = tmp_path_factory.mktemp("run") / "tiny"
    folder.mkdir()
    journal = folder / "journal.log"
    storage = JournalStorage(JournalFileBackend(str(journal)))
    ostudy, ev = fill(tiny_problem, 80, seed=3, storage=storage)
    with warnings.catch_warnings():
        warnings.simplefilter("error", RuntimeWarning)   # a design that does not reproduce fails here
        meta = report_run(folder, tiny_study, tiny_problem, ostudy, seed=3, storage_url=str(journal),
                                command="exodesign optimize tiny.yaml", status="complete", wall_time_s=1.5)
    return Run(folder, tiny_study, tiny_problem, ostudy, ev, meta)
