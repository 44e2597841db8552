"""Inverted hip/ankle signs and swapped joint columns in a real lab export are refused, naming the column."""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from exodesign.errors import GaitDataError
from exodesign.gait import load_gait_files, load_population
from exodesign.gait.population import reference_cycle
from exodesign.gait.shape import MIN_CORRELATION, shape_correlations

pytestmark = pytest.mark.fast

DATA = Path(__file__).resolve().parents[2] / "exodesign" / "data" / "opensim-gait2392-walking"
IK, GRF = DATA / "gait2392_subject01_walk1_ik.mot", DATA / "gait2392_subject01_walk1_grf.mot"


def _edited(tmp_path, edit) -> Path:
    """The shipped gait2392 IK file with its header kept and its columns edited by ``edit(labels, rows)``."""
    lines = IK.read_text().splitlines()
    end = next(i for i, ln in enumerate(lines) if ln.strip().lower() == "endheader")
    labels = lines[end + 1].split("\t")
    rows = [ln.split("\t") for ln in lines[end + 2:] if ln.strip()]
    labels, rows = edit(labels, rows)
    out = tmp_path / "edited_ik.mot"
    out.write_text("\n".join(lines[:end + 1] + ["\t".join(labels)] + ["\t".join(r) for r in rows]) + "\n")
    return out


def _negate(name):
    def edit(labels, rows):
        j = labels.index(name)
        for r in rows:
            r[j] = repr(-float(r[j]))
        return labels, rows
    return edit


def _swap(a, b):
    def edit(labels, rows):
        i, j = labels.index(a), labels.index(b)
        labels = list(labels)
        labels[i], labels[j] = labels[j], labels[i]
        return labels, rows
    return edit


def _load(path, **kw):
    return load_gait_files(path, gait="walking", height_m=1.80, grf=str(GRF), model="gait2392", **kw)


def test_the_real_file_passes():
    gs = _load(IK)
    C = shape_correlations(gs.cycles.angles, reference_cycle("walking", gs.cycles.angles.shape[-2]))
    assert np.all(np.diag(C) > 0.7), C


@pytest.mark.parametrize("edit, column, cause", [
    (_negate("hip_flexion_r"), "hip_flexion_r", "sign looks inverted (extension positive?)"),
    (_negate("ankle_angle_r"), "ankle_angle_r", "sign looks inverted (plantar flexion positive?)"),
    (_swap("hip_flexion_r", "ankle_angle_r"), "hip_flexion_r", "columns swapped?"),
])
def test_inverted_or_swapped_joints_are_refused(tmp_path, edit, column, cause):
    path = _edited(tmp_path, edit)
    with pytest.raises(GaitDataError) as e:
        _load(path)
    msg = str(e.value)
    assert str(path) in msg and "correlates" in msg and "--no-shape-check" in msg
    if column is not None:
        assert e.value.field == column and cause in msg
    # the documented way through for genuinely unusual gait
    gs = _load(path, shape_check=False)
    assert gs.n_subjects == 1


def test_every_shipped_wearer_passes_with_room():
    pop = load_population("all")
    for g in pop.gaits:
        A = np.asarray(pop.gait(g).angles)
        own = np.array([np.diag(shape_correlations(A[s][None], reference_cycle(g, A.shape[-2]))) for s in range(len(A))])
        assert own.min() >= 0.6 > MIN_CORRELATION            # 0.65: a child's ankle
