"""A user's own gait records taken in: whole records that must close, events from GRF layouts and
from the kinematics, sides, the low-pass filter, plausibility and the intake record."""
from __future__ import annotations

import warnings

import numpy as np
import pytest

from exodesign.errors import GaitDataError
from exodesign.evaluation import evaluate_design
from exodesign.gait import load_gait_files, read_opensim_table, sagittal_angles, write_opensim_table
from exodesign.gait.cycles import heel_strikes
from exodesign.gait.intake import (CLOSE_GAP_DEG, GaitWarning, grf_vertical_column, kinematic_heel_strikes,
                                   lowpass_series, resolve_lowpass)
from exodesign.gait.population import intake_record
from exodesign.presets import paper_design
from tests._gaitfiles import (DATA, G2392_HS_R, GRF, IK, RUN_GRF, RUN_IK, cropped_ik, renamed_grf, stance_grf,
                              strides_mot)

pytestmark = pytest.mark.fast

MOCO = DATA / "opensim-moco-walking"

W = dict(gait="walking", height_m=1.803, mass_kg=72.6, model="gait2392")


def _one_line(err) -> str:
    text = str(err.value)
    assert "\n" not in text
    return text


# ---------------------------------------------------------------- whole records

def test_open_running_record_is_refused_naming_the_joint_and_the_gap():
    with pytest.raises(GaitDataError) as e:
        load_gait_files(RUN_IK, gait="running", height_m=1.8, mass_kg=70, model="rajagopal")
    msg = _one_line(e)
    assert "bmclab_run_ik.mot: hip_flexion_r" in msg
    assert "19.8° at the hip_flexion" in msg and "knee 10.4°" in msg
    assert "--grf" in msg and "--events" in msg


def test_record_cut_heel_strike_to_heel_strike_is_taken_whole(tmp_path):
    one = cropped_ik(tmp_path / "one.mot", 0.61, 1.86)       # GRF heel strikes 0.618 and 1.852 s
    gs = load_gait_files(one, **W)
    assert gs.cycles.n_cycles == 1 and gs.cycles.info.events_from[0] == "whole_record"
    gap = np.degrees(np.abs(gs.cycles.closure_gap[0]))
    assert gap.max() < CLOSE_GAP_DEG


def test_partial_cycle_without_events_is_refused(tmp_path):
    part = cropped_ik(tmp_path / "part.mot", 0.62, 1.40)      # 0.78 s: heel strike to mid-swing
    with pytest.raises(GaitDataError) as e:
        load_gait_files(part, **W)
    msg = _one_line(e)
    assert "knee_angle_r" in msg and "does not run heel strike to heel strike" in msg


# ---------------------------------------------------------------- GRF layouts and sides

@pytest.mark.parametrize("names, side, expected", [
    ({"ground_force_vy": "R_ground_force_vy", "1_ground_force_vy": "L_ground_force_vy"}, "R", "R_ground_force_vy"),
    ({"ground_force_vy": "R_ground_force_vy", "1_ground_force_vy": "L_ground_force_vy"}, "L", "L_ground_force_vy"),
    ({"ground_force_vy": "ground_force_r_vy", "1_ground_force_vy": "ground_force_l_vy"}, "L", "ground_force_l_vy"),
    ({}, "R", "ground_force_vy"),
    ({}, "L", "1_ground_force_vy"),
])
def test_grf_column_found_by_side(tmp_path, names, side, expected):
    path = renamed_grf(tmp_path / "grf.mot", names)
    t = read_opensim_table(path)
    assert grf_vertical_column(path, t.labels, side) == expected


def test_renamed_grf_columns_cut_the_same_cycles(tmp_path):
    lab = renamed_grf(tmp_path / "grf.mot", {"ground_force_vy": "R_ground_force_vy",
                                             "1_ground_force_vy": "L_ground_force_vy"})
    a = load_gait_files(IK, grf=GRF, **W)
    b = load_gait_files(IK, grf=lab, **W)
    np.testing.assert_array_equal(a.angles, b.angles)
    np.testing.assert_allclose(b.cycles.info.start_s, [G2392_HS_R[0]], atol=1e-3)
    assert b.cycles.info.events_from[0] == "grf R_ground_force_vy"


def test_grf_without_vertical_force_lists_the_columns(tmp_path):
    path = renamed_grf(tmp_path / "grf.mot", {"ground_force_vy": "Fz1", "1_ground_force_vy": "Fz2"})
    with pytest.raises(GaitDataError) as e:
        load_gait_files(IK, grf=path, **W)
    msg = _one_line(e)
    assert "grf.mot: grf_column: no vertical force column for side R" in msg
    assert "the file has: ground_force_vx, Fz1" in msg and "--grf-column" in msg
    gs = load_gait_files(IK, grf=path, grf_column="Fz1", **W)      # named: it is used
    assert gs.cycles.n_cycles == 1


def test_both_sides_averaged_per_wearer():
    gs = load_gait_files(IK, grf=GRF, side="both", **W)
    assert gs.n_subjects == 1
    assert sorted(gs.cycles.side) == ["L", "R"]
    rec = intake_record(gs)
    assert [r["side"] for r in rec] == ["R", "L"]
    np.testing.assert_allclose(rec[1]["heel_strikes_s"], [1.2449, 2.4588], atol=2e-3)


def test_left_leg_only_file(tmp_path):
    left = cropped_ik(tmp_path / "left.mot", 0.5, 4.0, keep={"hip_flexion_l", "knee_angle_l", "ankle_angle_l"})
    gs = load_gait_files(left, grf=GRF, side="L", **W)
    assert gs.cycles.n_cycles == 1 and gs.cycles.side[0] == "L"
    with pytest.raises(GaitDataError) as e:
        load_gait_files(left, grf=GRF, side="R", **W)
    assert ("left.mot: hip_flexion_r: missing column (needed for hip_flexion); the file has hip_flexion_l: the "
            "other leg (--side L, side:)") in _one_line(e)


# ---------------------------------------------------------------- events from the kinematics

def test_kinematic_events_against_grf_on_shipped_records():
    """Every GRF heel strike of the shipped records that a swing precedes is found within 10 ms."""
    cases = [(IK, GRF, "gait2392", "walking"), (RUN_IK, RUN_GRF, "rajagopal", "running"),
             (MOCO / "coordinates.sto", MOCO / "grf_walk.mot", None, "walking")]
    errors = []
    for ik, grf, model, gait in cases:
        tab, g = read_opensim_table(ik), read_opensim_table(grf)
        for side in "RL":
            s = sagittal_angles(tab, side, model=model, in_degrees=False if model is None else None)
            s, _ = lowpass_series(s, 6.0 if gait == "walking" else 10.0, gait)
            hs = heel_strikes(g.time, g.column(grf_vertical_column(grf, g.labels, side)))
            kin = kinematic_heel_strikes(s.time_s, s.angles, gait)
            for h in hs:
                d = kin - h
                if np.any(np.abs(d) < 0.1):
                    errors.append(float(d[np.argmin(np.abs(d))]))
    assert len(errors) == 6
    assert max(abs(e) for e in errors) < 0.008 and abs(np.mean(errors)) < 0.003


def test_kinematic_events_cut_a_multistride_record(tmp_path):
    path, hs = strides_mot(tmp_path / "walk.mot", "walking", n_strides=4, offset_s=0.1)
    gs = load_gait_files(path, gait="walking", height_m=1.75, knee_sign="flexion_positive", events="kinematics")
    assert gs.cycles.n_cycles == 3
    np.testing.assert_allclose(gs.cycles.info.start_s, hs[1:4], atol=0.015)
    with pytest.raises(GaitDataError) as e:          # no GRF, no events: four strides are not one cycle
        load_gait_files(path, gait="walking", height_m=1.75, knee_sign="flexion_positive")
    assert "the record lasts" in _one_line(e)


# ---------------------------------------------------------------- filter

def _peak_velocity(gs) -> float:
    return float(evaluate_design(paper_design(), {gs.gait: gs}).summary().max_abs_velocity_mps.max())


def test_default_filter_keeps_peak_velocity_of_noisy_150_hz_record(tmp_path):
    kw = dict(gait="running", height_m=1.75, knee_sign="flexion_positive")
    clean, hs = strides_mot(tmp_path / "clean.mot", "running", n_strides=4, offset_s=0.1)
    noisy, _ = strides_mot(tmp_path / "noisy.mot", "running", n_strides=4, offset_s=0.1, noise_deg=1.0)
    ref = _peak_velocity(load_gait_files(clean, events=list(hs), lowpass_hz="none", **kw))
    with pytest.warns(GaitWarning, match=r"noisy.mot: .* RMS above 20 Hz \(noise\?\); filtered at 10 Hz"):
        filt = _peak_velocity(load_gait_files(noisy, events=list(hs), **kw))
    with pytest.warns(GaitWarning, match="not filtered"):
        raw = _peak_velocity(load_gait_files(noisy, events=list(hs), lowpass_hz="none", **kw))
    assert ref == pytest.approx(0.586, abs=0.01)
    assert abs(filt / ref - 1) < 0.10
    assert raw / ref - 1 > 0.20


def test_clean_records_raise_no_noise_warning(tmp_path):
    path, hs = strides_mot(tmp_path / "walk.mot", "walking", n_strides=3)
    with warnings.catch_warnings():
        warnings.simplefilter("error", GaitWarning)
        gs = load_gait_files(path, gait="walking", height_m=1.75, knee_sign="flexion_positive", events=list(hs))
    assert intake_record(gs)[0]["lowpass"]["cutoff_hz"] == 6.0


@pytest.mark.parametrize("value, gait, expected", [(None, "walking", 6.0), (None, "running", 10.0),
                                                   ("none", "walking", None), (0, "running", None),
                                                   ("8", "walking", 8.0), (12.5, "running", 12.5)])
def test_lowpass_values(value, gait, expected):
    assert resolve_lowpass(value, gait) == expected


def test_cutoff_above_nyquist_is_refused():
    with pytest.raises(GaitDataError) as e:
        load_gait_files(IK, grf=GRF, lowpass_hz=40.0, **W)         # 60 Hz record
    assert "lowpass_hz: cut-off 40 Hz is not below half the sample rate" in _one_line(e)


# ---------------------------------------------------------------- plausibility

def test_mass_against_height_is_checked():
    with pytest.raises(GaitDataError) as e:
        load_gait_files(IK, grf=GRF, gait="walking", height_m=1.83, mass_kg=6.6, model="gait2392")
    assert "mass_kg: 6.6 kg at 1.83 m is a body-mass index of 2.0 kg/m² (plausible 13-60)" in _one_line(e)


def test_running_record_declared_walking_is_refused_by_duty_factor(tmp_path):
    path, hs = strides_mot(tmp_path / "run.mot", "running", n_strides=3, offset_s=0.1)
    grf = stance_grf(tmp_path / "grf.mot", hs, 0.35, hs[-1] + 0.1)
    kw = dict(height_m=1.75, knee_sign="flexion_positive", grf=grf, shape_check=False)
    with pytest.raises(GaitDataError) as e:
        load_gait_files(path, gait="walking", **kw)
    assert ("run.mot: gait: declared walking, but the foot is on the ground 35 % of the stride (running below "
            "50 %): it looks like running") in _one_line(e)
    assert load_gait_files(path, gait="running", **kw).cycles.n_cycles == 3


def test_running_cycles_declared_walking_warn_without_grf(tmp_path):
    path, hs = strides_mot(tmp_path / "run.mot", "running", n_strides=3)
    with pytest.warns(GaitWarning, match=r"run.mot: declared walking, but the knee flexes to \d\d° and a stride "
                                         r"lasts 0.78 s: it looks like running"):
        load_gait_files(path, gait="walking", height_m=1.75, knee_sign="flexion_positive", events=list(hs),
                        shape_check=False)


def test_mean_cycle_written_by_a_tool_is_not_filtered_again(tmp_path):
    path, _ = strides_mot(tmp_path / "mean.mot", "walking", n_strides=1, rate_hz=100.0)
    t = read_opensim_table(path)
    data = t.data.copy()
    data[-1, 1:] = data[0, 1:]                                   # the cycle ends where it began
    write_opensim_table(path, t.labels, data, in_degrees=True)
    gs = load_gait_files(path, gait="walking", height_m=1.75, knee_sign="flexion_positive")
    rec = intake_record(gs)[0]
    assert rec["events_from"] == "whole_record" and rec["lowpass"] is None
    given = load_gait_files(path, gait="walking", height_m=1.75, knee_sign="flexion_positive", lowpass_hz=6)
    assert intake_record(given)[0]["lowpass"]["cutoff_hz"] == 6.0


def test_kinematic_events_of_a_noisy_unfiltered_record(tmp_path):
    path, hs = strides_mot(tmp_path / "walk.mot", "walking", n_strides=5, offset_s=0.1, noise_deg=1.0)
    with pytest.warns(GaitWarning, match="not filtered"):
        gs = load_gait_files(path, gait="walking", height_m=1.75, knee_sign="flexion_positive", events="kinematics",
                             lowpass_hz="none", shape_check=False)
    assert gs.cycles.n_cycles == 4
    np.testing.assert_allclose(gs.cycles.info.start_s, hs[1:5], atol=0.015)
    assert intake_record(gs)[0]["lowpass"] is None


# ---------------------------------------------------------------- cycles at given events

def _hand_cut(path, column, t0, t1, n):
    """The raw column [deg] between two heel strikes, linearly resampled to n points."""
    tab = read_opensim_table(path)
    return np.interp(np.linspace(t0, t1, n), tab.time, tab.column(column))


def test_a_record_cut_at_its_heel_strikes_gives_the_hand_cut_cycle():
    """gait2392 walking, cut at its two right GRF heel strikes given as events: the knee peak and
    its phase agree with a hand cut of the raw record within 1° and 1 % of the cycle."""
    gs = load_gait_files(IK, events=list(G2392_HS_R[:2]), lowpass_hz="none", **W)
    assert gs.cycles.n_cycles == 1
    knee = np.degrees(gs.angles[0, :, 1])
    hand = -_hand_cut(IK, "knee_angle_r", *G2392_HS_R[:2], len(knee))        # gait2392: + in extension
    assert abs(knee.max() - hand.max()) < 1.0
    assert abs(int(knee.argmax()) - int(hand.argmax())) <= 1                    # 1 sample = 1 % of the cycle


def test_cycles_cut_at_events_that_do_not_close_are_said():
    """The BMClab running record cut at its right heel strike and one stride later (twice the
    right-to-left contact interval of its GRF) ends 6.4° from where it began at the knee: one warning."""
    with pytest.warns(GaitWarning, match=r"1 of 1 R cycle\(s\) do not close within 5° .*knee_flexion 6\.4°"):
        load_gait_files(RUN_IK, gait="running", height_m=1.8, mass_kg=70, model="rajagopal",
                        events=[0.0567, 0.7500], lowpass_hz="none")
