"""--format osim: the written file, loaded in OpenSim 4.6, reproduces exodesign's path lengths and
McKibben forces; the exported .mot replays on it."""
from __future__ import annotations

import numpy as np
import pytest

osim = pytest.importorskip("opensim")

from exodesign.actuators import mckibben_force, opensim_tondu_lopez_parameters  # noqa: E402
from exodesign.engines.opensim_model import (COORDINATE_NAMES, coordinate_values, model_angles,  # noqa: E402
                                             opensim_path_lengths, opensim_session)
from exodesign.export import export, pressure_limits  # noqa: E402
from exodesign.export.formats import catalogue_size  # noqa: E402
from exodesign.gait import read_opensim_table  # noqa: E402
from exodesign.geometry import MUSCLE_NAMES  # noqa: E402
from exodesign.kinematics import design_tendon_lengths, evaluate  # noqa: E402

from .conftest import TOL, record  # noqa: E402

pytestmark = [pytest.mark.slow, pytest.mark.engines]


def _export_file(design, tmp_path, height, **kw):
    src = tmp_path / f"{design.name}.yaml"
    if not src.exists():
        design.to_yaml(src)
    out = tmp_path / f"{design.name}_{round(height * 1e4)}_{kw.get('knee', 'flexion')}.osim"
    assert export(src, None, "osim", out, height, **kw) == [out]
    return out


def _load(path):
    model = osim.Model(str(path))
    state = model.initSystem()
    return model, state


def test_structure_and_actuator_parameters(design, tmp_path):
    H = 1.71
    model, state = _load(_export_file(design, tmp_path, H))
    assert [model.getCoordinateSet().get(i).getName() for i in range(3)] == list(COORDINATE_NAMES["flexion"])
    assert [model.getJointSet().get(i).getConcreteClassName() for i in range(4)] == \
        ["WeldJoint", "PinJoint", "PinJoint", "PinJoint"]
    fs = model.getForceSet()
    assert fs.getSize() == 6
    tendon = design_tendon_lengths(design, H)
    p_max = pressure_limits(design)
    for i, name in enumerate(MUSCLE_NAMES):
        act = osim.McKibbenActuator.safeDownCast(fs.get(name))
        assert act is not None
        mu, size = design.muscles[i], catalogue_size(design, i)
        thread, turns, offset = opensim_tondu_lopez_parameters(mu.rest_length, mu.diameter, size.braid_angle, size.k)
        assert act.get_thread_length() == pytest.approx(thread, rel=1e-15)
        assert act.get_number_of_turns() == pytest.approx(turns, rel=1e-15)
        assert act.get_cord_length() - offset == pytest.approx(tendon[i], abs=1e-15)   # cord = l* + l0(1 − 1/k)
        assert act.getMinControl() == 0.0
        assert act.getMaxControl() == p_max[i] == size.max_pressure
        path = act.getGeometryPath().getPathPointSet()
        assert path.getSize() == len(mu.points)
    assert "design_tendon_lengths(design, height)" in model.get_credits()


def test_export_caps_pressure_with_the_study(run_folder, tmp_path):
    out = tmp_path / "rec.osim"
    export(run_folder, "12", "osim", out)
    model, _ = _load(out)
    limits = [model.getForceSet().get(n) for n in MUSCLE_NAMES]
    assert [osim.McKibbenActuator.safeDownCast(a).getMaxControl() for a in limits] == [5.0e5] * 6   # study: 5 bar


def test_gait_cycles_path_lengths(design, cycles, tmp_path):
    """One exported model per subject height; the subject's real mean cycle drives it."""
    worst = 0.0
    for s in range(len(cycles.heights)):
        H = float(cycles.heights[s])
        model, state = _load(_export_file(design, tmp_path, H))
        sess = opensim_session(model, state)
        L = opensim_path_lengths(sess, coordinate_values(cycles.angles[s]))
        want = evaluate(design, cycles.angles[s][None], cycles.rates[s][None], np.array([H])).path_length[0, 0]
        worst = max(worst, float(np.abs(L - want).max()))
    record(f"osim path length, {cycles.gait} cycles [m]", worst)
    assert worst < TOL


def test_gait2392_knee_export(design, cycles, tmp_path):
    H = float(cycles.heights[0])
    model, state = _load(_export_file(design, tmp_path, H, knee="gait2392"))
    assert model.getCoordinateSet().get(1).getName() == "knee_angle"
    L = opensim_path_lengths(opensim_session(model, state), coordinate_values(cycles.angles[0], "gait2392"))
    want = evaluate(design, cycles.angles[0][None], cycles.rates[0][None], np.array([H])).path_length[0, 0]
    record("osim path length, gait2392 knee [m]", np.abs(L - want).max())
    assert np.abs(L - want).max() < TOL


@pytest.mark.parametrize("pressure", [3.0e5, 6.0e5])
def test_mckibben_force_matches_exodesign(design, cycles, tmp_path, pressure):
    """McKibbenActuator force at a pressure equals mckibben_force at exodesign's contraction
    κ = (l0 − (L − l*))/l0 for the same muscle, at samples of a real cycle."""
    H = float(cycles.heights[-1])
    model, state = _load(_export_file(design, tmp_path, H))
    coords = [model.getCoordinateSet().get(n) for n in COORDINATE_NAMES["flexion"]]
    fs = model.getForceSet()
    acts = [osim.McKibbenActuator.safeDownCast(fs.get(n)) for n in MUSCLE_NAMES]
    k = evaluate(design, cycles.angles[-1][None], cycles.rates[-1][None], np.array([H]))
    worst = 0.0
    for t in range(0, cycles.angles.shape[1], 10):
        for c, v in zip(coords, coordinate_values(cycles.angles[-1, t])):
            c.setValue(state, float(v), False)
        model.realizeVelocity(state)          # controls need the state realised to velocity
        ctrl = model.updControls(state)
        for i in range(6):
            ctrl.set(i, pressure)
        model.setControls(state, ctrl)
        model.realizeDynamics(state)
        for i, mu in enumerate(design.muscles):
            size = catalogue_size(design, i)
            kappa = (mu.rest_length - k.muscle_length[0, 0, t, i]) / mu.rest_length
            want = float(mckibben_force(kappa, pressure, mu.diameter, size.braid_angle, size.k))
            got = acts[i].getActuation(state)
            rel = abs(got - want) / max(abs(want), 1.0)
            worst = max(worst, rel)
            assert got == pytest.approx(want, rel=1e-9, abs=1e-9)
    record("osim McKibben force, relative", worst)


def test_mot_replays_on_the_exported_model(design, tmp_path):
    """Rows of the exported .mot, set as the exported model's coordinates, give exodesign's path
    lengths of the same angles; OpenSim's own reader takes the file with the model's names."""
    src = tmp_path / "d.yaml"
    design.to_yaml(src)
    H = 1.83
    for knee in ("flexion", "gait2392"):
        mots = export(src, None, "mot", tmp_path / f"cycle_{knee}.mot", knee=knee)
        model_path = export(src, None, "osim", tmp_path / f"model_{knee}.osim", H, knee=knee)[0]
        model, state = _load(model_path)
        names = [model.getCoordinateSet().get(i).getName() for i in range(3)]
        sess = opensim_session(model, state)
        for mot in mots:
            table = osim.TimeSeriesTable(str(mot))
            assert list(table.getColumnLabels()) == names
            assert table.getTableMetaDataAsString("inDegrees") == "yes"
            t = read_opensim_table(mot)
            q = np.radians(np.column_stack([t.column(n) for n in names]))          # coordinate values
            L = opensim_path_lengths(sess, q)
            angles = model_angles(q, knee)
            want = evaluate(design, angles[None], np.zeros_like(angles)[None], np.array([H])).path_length[0, 0]
            record("osim path length, .mot replay [m]", np.abs(L - want).max())
            assert np.abs(L - want).max() < TOL


def test_no_log_file_in_the_working_directory(design_file, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    export(design_file, None, "osim", tmp_path / "m.osim")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["m.osim"]
