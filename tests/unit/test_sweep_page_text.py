"""sweep.html's words: limits with every digit they have, and honest empty states."""
from __future__ import annotations

from types import SimpleNamespace as NS

import numpy as np
import pytest

from exodesign.geometry import MUSCLE_NAMES
from exodesign.report.sweep_html import _fronts_html, fixed_value_text, limit_pct

pytestmark = pytest.mark.fast


def test_a_limit_keeps_its_digits():
    assert limit_pct(0.015) == "1.5 %" and limit_pct(0.25) == "25 %" and limit_pct(0.0375) == "3.75 %"


def test_a_stretch_just_over_a_one_and_a_half_percent_limit_reads_over_it():
    m = MUSCLE_NAMES[0]
    check = NS(constraint_names=[f"stretch.{m}"], G=np.array([[0.0004]]), contraction_limit=np.full(6, 0.25),
               stretch_limit=np.full(6, 0.015))
    assert fixed_value_text(check, 0, f"stretch.{m}") == "1.54 % > 1.5 %"


def test_fronts_without_a_feasible_design_say_so():
    runs = [NS(status="complete", pareto=None, height_m=h, n_feasible=0, n_trials=5000) for h in (1.6, 1.7)]
    fronts = [{"data": [], "layout": {}}]
    s = _fronts_html(NS(runs=runs), fronts)
    assert "id='fronts-empty'" in s and "class='plot front'" not in s
    assert "160 cm (0 of 5000 trials feasible)" in s and "no front to plot at all" in s
