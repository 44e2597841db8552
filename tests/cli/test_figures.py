"""The one run with figures: PNG and PDF of Fig. 5–7 style plots and the stick figures."""
from __future__ import annotations

import json

import matplotlib.image as mpimg
import numpy as np
import pytest

from .helpers import FIGURE_STEMS, TABLE_FILES, leftovers, run_cli

pytestmark = pytest.mark.fast


@pytest.fixture(scope="module")
def figure_run(tmp_path_factory):
    root = tmp_path_factory.mktemp("figures")
    out = root / "out"
    r = run_cli("evaluate", "--subjects", "wbds-walk-s01,lencioni-walk-s23,fukuchi-run-g01s01",
                "--out", out, cwd=root)
    assert r.returncode == 0, r.stderr
    assert r.stderr == ""
    return out


def test_every_figure_is_written_as_png_and_pdf(figure_run):
    names = {p.name for p in figure_run.iterdir()}
    expected = {f"{s}.{ext}" for s in FIGURE_STEMS for ext in ("png", "pdf")}
    assert names == TABLE_FILES | expected
    assert leftovers(figure_run.parent) == []
    meta = json.loads((figure_run / "metadata.json").read_text())
    assert expected <= set(meta["files"])
    readme = (figure_run / "README.md").read_text()
    assert all(f"`{n}`" in readme for n in expected)


@pytest.mark.parametrize("stem", FIGURE_STEMS)
def test_png_opens_with_a_sensible_size(figure_run, stem):
    img = mpimg.imread(figure_run / f"{stem}.png")
    assert img.ndim == 3 and img.shape[2] in (3, 4)
    h, w = img.shape[:2]
    assert 400 <= h <= 4000 and 400 <= w <= 4000, img.shape
    rgb = img[..., :3]
    assert rgb.std() > 0.02                        # not blank
    assert (rgb < 0.5).mean() > 0.001              # something dark drawn (lines, text)
    # the muscles' colours are there (not only grey): some pixels far from grey
    assert (np.ptp(rgb, axis=2) > 0.3).mean() > 1e-4


@pytest.mark.parametrize("stem", FIGURE_STEMS)
def test_pdf_is_a_pdf(figure_run, stem):
    data = (figure_run / f"{stem}.pdf").read_bytes()
    assert data.startswith(b"%PDF-") and b"%%EOF" in data[-64:]
    assert len(data) > 5_000


def test_length_change_figures_draw_the_mckibben_limits(population, tmp_path, monkeypatch):
    """`exodesign evaluate`'s Fig. 5/6: a line at ε = −max contraction and one at +max stretch of
    the design's muscles (the paper preset: 25 % and 4 %), as the run report's figures."""
    import matplotlib.pyplot as plt

    from exodesign.evaluation import evaluate_design, muscle_limits
    from exodesign.presets import paper_design
    from exodesign.report import evaluation_report

    design = paper_design()
    gaitsets = {g: population.gait(g).select(mask=np.arange(population.gait(g).n_subjects) < 2)
                for g in population.gaits}
    lines = {}

    def save(fig, folder, stem):                  # the figures' constant lines, not the files
        lines[stem] = {round(float(ln.get_ydata()[0]), 6) for ax in fig.axes for ln in ax.get_lines()
                       if len(set(np.atleast_1d(ln.get_ydata()))) == 1}
        plt.close(fig)
        return []

    monkeypatch.setattr(evaluation_report, "_save", save)
    evaluation_report.write_evaluation(evaluate_design(design, gaitsets), tmp_path / "out", formats=("csv",))
    lim = muscle_limits(design)
    want = {round(-100 * v, 6) for v in lim["max_contraction"]} | {round(100 * v, 6) for v in lim["max_stretch"]}
    assert want == {-25.0, 4.0}
    for stem in ("fig5_walking", "fig6_running"):
        assert want <= lines[stem], (stem, lines[stem])
