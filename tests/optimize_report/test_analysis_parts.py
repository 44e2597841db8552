"""The analysis after the search in parts gives the numbers of one step after the other: the polish
(in a thread of its own) and the size chart whose unpolished rows were computed beside it, the
design files sized from the evaluation already made."""
from __future__ import annotations

import warnings
from dataclasses import replace

import numba
import numpy as np
import pytest

from exodesign.optimize.polish import polish
from exodesign.optimize.results import analyse_run
from exodesign.optimize.setup import build_problem
from exodesign.sizes import size_chart
from exodesign.study import study_from_dict

from .helpers import STUDY, fill

pytestmark = pytest.mark.fast

POLISHED = {**STUDY, "name": "tiny_polished",
            "population": {"subjects": ["wbds-walk-s0[1-6]", "fukuchi-run-g01s0[1-6]"]},
            "robustness": {"draws": 16, "attachment_mm": 1.0, "pelvic_tilt_deg": 0.0, "segment_scale_sd": 0.0,
                           "share": 0.9},
            "optimizer": {**STUDY["optimizer"], "polish": "recommended", "polish_evaluations": 40}}


@pytest.fixture(scope="module")
def analysed():
    study = study_from_dict(POLISHED)
    problem = build_problem(study, ".")
    ostudy, _ = fill(problem, 120, seed=1, name="tiny_polished")      # its polished knee point dominates
    threads = numba.get_num_threads()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        a = analyse_run(study, problem, ostudy, figures=False)
    return study, problem, a, threads


def test_polish_and_chart_are_those_of_one_step_after_the_other(analysed):
    study, problem, a, _ = analysed
    both = a.sets["both"]
    i = a.row_of[both.knee_trial]
    si = None if a.SI is None else a.SI[i]
    p = polish(problem, a.X[i], si, max_evaluations=40)
    rec = a.polished[0]
    assert rec["trial"] == both.knee_trial and rec["evaluations"] == p.evaluations
    for j, o in enumerate(problem.objective_names):
        sign = -1.0 if o == "torque_margin" else 1.0
        assert rec[f"{o}.start"] == sign * p.F0[j] and rec[f"{o}.polished"] == sign * p.F[j]
    d = problem.design(p.x[None, :], None if si is None else si[None, :], index=0,
                       name=f"{study.name}-polished_{both.knee_trial}")
    assert replace(a.polished_designs[both.knee_trial], description="") == replace(d, description="")
    # the chart of the same candidates, every row computed here in one call
    names = a.chart.candidate_names
    assert p.feasible and p.dominates and names[0] == f"polished trial {both.knee_trial}"   # a row not known before
    rows = [a.row_of[int(n.split()[-1])] for n in names]
    CX = np.array([p.x if n.startswith("polished") else a.X[r] for n, r in zip(names, rows)])
    CSI = None if a.SI is None else a.SI[rows]
    whole = size_chart(problem, CX, size_index=CSI, names=names, prefer="order")
    assert np.array_equal(a.chart.raw, whole.raw) and np.array_equal(a.chart.evaluated, whole.evaluated)
    assert a.chart.table().equals(whole.table())
    assert [s.design for s in a.chart.sizes] == [s.design for s in whole.sizes]


def test_design_files_from_the_evaluation_made_are_those_evaluated_again(analysed):
    _, problem, a, _ = analysed
    for i in range(len(a.X)):
        again = problem.design(a.X, a.SI, index=i, name="d")
        assert problem.design(a.X, a.SI, index=i, name="d", evaluation=a.ev) == again


def test_one_thread_after_the_other_where_kernels_take_one_thread(analysed, monkeypatch):
    """Where numba's threading layer cannot take kernels from two threads, the polish runs first,
    in this thread: the same analysis."""
    from exodesign.optimize import results

    study, problem, a, _ = analysed
    monkeypatch.setattr(results, "kernels_take_two_threads", lambda: False)
    ostudy, _ = fill(problem, 120, seed=1, name="tiny_polished_again")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        b = analyse_run(study, problem, ostudy, figures=False)
    assert b.polished == a.polished and b.polished_designs == a.polished_designs
    assert np.array_equal(b.chart.raw, a.chart.raw) and b.chart.table().equals(a.chart.table())
    assert b.designs == a.designs and b.answer.design == a.answer.design


def test_the_number_of_threads_is_given_back(analysed):
    *_, threads = analysed
    assert numba.get_num_threads() == threads
