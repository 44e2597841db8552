"""The page's numbers: ``rounded`` gives the nested lists of rounding row by row down to each element
(NaN and infinities as None), and ``rounded_parts`` what ``rounded`` gives each part."""
from __future__ import annotations

import json

import numpy as np
import pytest

from exodesign.report.html_page import rounded, rounded_parts, script_json

pytestmark = pytest.mark.fast


def _one_by_one(x, nd):
    """The reference: rounded, then each row on its own down to its elements."""
    a = np.round(np.asarray(x, dtype=np.float64), nd)
    if a.ndim == 0:
        return float(a) if np.isfinite(a) else None
    return [_one_by_one(v, nd) for v in a] if a.ndim > 1 else [float(v) if np.isfinite(v) else None for v in a]


@pytest.mark.parametrize("nd", [0, 1, 2, 4, 6])
def test_rounded_is_element_by_element(nd):
    rng = np.random.default_rng(nd)
    for shape in [(), (7,), (3, 5), (2, 3, 4)]:
        a = rng.normal(0.0, 300.0, shape)
        if a.ndim:
            a.flat[::5] = np.nan
            a.flat[1::7] = np.inf
            a.flat[2::11] = -0.0
        got, want = rounded(a, nd), _one_by_one(a, nd)
        assert got == want
        assert script_json({"v": got}) == script_json({"v": want})          # the page's text: the same


def test_rounded_parts_is_rounded_of_each_part():
    rng = np.random.default_rng(1)
    parts = [[rng.normal(0.0, 1.0, (n, 2)) * 1000.0 for n in (2, 3, 5)], [], [rng.normal(0.0, 1.0, (4, 2))]]
    parts[0][1][1, 0] = np.nan
    got = rounded_parts(parts, 1)
    assert got == [[rounded(p, 1) for p in row] for row in parts]
    assert json.dumps(got, allow_nan=False)
    assert rounded_parts([], 1) == [] and rounded_parts([[], []], 1) == [[], []]
