"""Joint curves checked beyond their shape (``exodesign.gait.curves``): offsets, ranges and unit factors,
spikes, strides inside one cycle; and none of it refuses a shipped wearer, cycle or record."""
from __future__ import annotations

import math
import warnings

import numpy as np
import pytest

from exodesign.errors import GaitDataError
from exodesign.gait import load_gait_files, load_population
from exodesign.gait.curves import (STRIDE_REPEAT_MIN, check_offsets, check_one_stride, check_ranges, check_spikes,
                                   noise_sd, repeat_correlations, spike_bounds, stride_repeats)
from exodesign.gait.datasets import load_fukuchi_running
from exodesign.gait.intake import GaitWarning
from exodesign.gait.population import curve_reference
from tests._curvefiles import ANKLE, HIP, KNEE, cycle_csv, offset, scaled, spike
from tests._gaitfiles import GRF, IK, RUN_IK, cropped_ik, mean_cycle, strides_mot

pytestmark = pytest.mark.fast

W = dict(gait="walking", height_m=1.75)


def _one_line(err) -> str:
    text = str(err.value)
    assert "\n" not in text
    return text


def _spike_ratio(cycle, duration_s, gait):
    """Largest |Δθ| / bound of a closed cycle [T, 3] rad lasting ``duration_s``."""
    deg = np.degrees(np.asarray(cycle))
    t = np.linspace(0.0, duration_s, len(deg))
    return float((np.abs(np.diff(deg, axis=0)) / spike_bounds(np.diff(t), noise_sd(deg), curve_reference(gait))).max())


# ---------------------------------------------------------------- the shipped data pass, with room

@pytest.mark.parametrize("name", ["default", "all"])
def test_every_shipped_wearer_and_every_single_cycle_passes_with_room(name):
    pop = load_population(name)
    for g in pop.gaits:
        gs = pop.gait(g)
        ref = curve_reference(g)
        for what, A, D in (("wearer", gs.angles, gs.duration_s), ("cycle", gs.cycles.angles, gs.cycles.duration_s)):
            A = np.asarray(A)
            for k, (c, d) in enumerate(zip(A, np.asarray(D))):
                label = f"{g} {what} {k}"
                check_offsets(label, c[None], ref)
                check_ranges(label, c[None], ref)
                check_spikes(label, c, np.linspace(0.0, d, len(c)), ref)
                check_one_stride(label, c, "knee", what, "")
            deg = np.degrees(A)
            off = np.abs(deg[:, :-1].mean(axis=1) - ref.mean_deg) / ref.offset_tolerance_deg
            lr = np.log(np.ptp(deg, axis=1) / ref.range_deg)
            lo, hi = ref.range_bounds
            rng = np.where(lr > 0, lr / np.log(hi), lr / np.log(lo))
            assert off.max() < 0.85 and rng.max() < 0.8, (g, what, off.max(axis=0), rng.max(axis=0))
            assert max(_spike_ratio(c, d, g) for c, d in zip(A, np.asarray(D))) < 0.5
            assert max(max(repeat_correlations(c).values()) for c in A) < 0.0 < STRIDE_REPEAT_MIN


@pytest.mark.slow
def test_shipped_records_and_the_test_files_pass():
    """The shipped OpenSim records, cut every way the intake cuts them, and the files tests/_gaitfiles.py
    writes (every default wearer's mean cycle over four strides with 1° of noise, taken at its events
    and at its kinematic events unfiltered; one stride taken whole)."""
    import tempfile
    from pathlib import Path

    with warnings.catch_warnings():
        warnings.simplefilter("ignore", GaitWarning)
        for side in ("R", "L", "both"):
            for kw in (dict(grf=GRF), dict(grf=GRF, lowpass_hz="none"), dict(events="kinematics")):
                load_gait_files(IK, gait="walking", height_m=1.8, model="gait2392", side=side, **kw)
        load_gait_files(RUN_IK, gait="running", height_m=1.8, model="rajagopal", events=[0.0567, 0.75],
                        lowpass_hz="none")
        with tempfile.TemporaryDirectory() as tmp:
            tmp = Path(tmp)
            load_gait_files(cropped_ik(tmp / "one.mot", 0.61, 1.86), gait="walking", height_m=1.8, model="gait2392")
            pop = load_population("default")
            for g in pop.gaits:
                for s in range(pop.gait(g).n_subjects):
                    path, hs = strides_mot(tmp / "r.mot", g, n_strides=4, offset_s=0.1, noise_deg=1.0, seed=s,
                                           subject=s)
                    kw = dict(gait=g, height_m=1.75, knee_sign="flexion_positive")
                    assert load_gait_files(path, events=list(hs), **kw).cycles.n_cycles == 4
                    assert load_gait_files(path, events="kinematics", lowpass_hz="none", **kw).cycles.n_cycles >= 3
                    path, _ = strides_mot(tmp / "one.mot", g, n_strides=1, subject=s, rate_hz=100.0)
                    assert load_gait_files(path, **kw).cycles.n_cycles == 1


# ---------------------------------------------------------------- 1. offset

@pytest.mark.parametrize("joint, deg, column, cause", [
    (HIP, 30.0, "hip_flexion_deg", "pelvic tilt not removed?"),
    (KNEE, -25.0, "knee_flexion_deg", "zero not at full extension?"),
    (ANKLE, 20.0, "ankle_dorsiflexion_deg", "neutral not at a right angle between shank and foot?"),
])
def test_an_offset_joint_is_refused_naming_the_column_and_the_cause(tmp_path, joint, deg, column, cause):
    path = cycle_csv(tmp_path / "off.csv", edit=offset(joint, deg))
    with pytest.raises(GaitDataError) as e:
        load_gait_files(path, shape_check=False, **W)         # the shape check cannot see it, nor turn this off
    msg = _one_line(e)
    assert msg.startswith(f"{path}: {column}: ") and cause in msg and "in the shipped walking population" in msg
    assert e.value.field == column


def test_offset_message_gives_the_numbers():
    ref = curve_reference("walking")
    a, _ = mean_cycle("walking", 0)                           # hip mean 20.9°
    b = a.copy()
    b[:, HIP] += math.radians(30.0)
    check_offsets("f.csv", a[None], ref)
    with pytest.raises(GaitDataError) as e:
        check_offsets("f.csv", b[None], ref, columns=("hip_r", "knee_r", "ankle_r"))
    assert _one_line(e) == (f"f.csv: hip_r: hip mean 51° vs 14 ± 8° in the shipped walking population (accepted "
                            f"within ±{ref.offset_tolerance_deg[HIP]:.0f}°), 37° above: pelvic tilt not removed? "
                            "(the hip angle is the thigh relative to the pelvis)")


def test_an_offset_within_the_populations_own_spread_passes():
    """The documented limit: the gait2392 walk's hip mean is 3.6°, so +30° gives 33.6°, inside the
    population's 13.7 ± 31.5° (a shipped WBDS wearer's hip mean is 29.4°)."""
    gs = load_gait_files(IK, gait="walking", height_m=1.8, model="gait2392", grf=GRF)
    a = np.asarray(gs.cycles.angles).copy()
    a[..., HIP] += math.radians(30.0)
    check_offsets("g2392+30", a, curve_reference("walking"))
    wearers = np.degrees(np.asarray(load_population("default").gait("walking").angles))[:, :-1, HIP].mean(axis=1)
    assert wearers.max() > 29.0


# ---------------------------------------------------------------- 2. range of motion, units

@pytest.mark.parametrize("factor, named", [
    (180.0 / math.pi, "×57.3: degrees read as radians?"),
    (math.pi / 180.0, "÷57.3: radians read as degrees?"),
    (2.0, "×2: twice the angle?"),
    (3.0, "not a unit factor"),
    (0.3, "÷2: half the angle?"),                   # 0.35× the population's: below the 0.4 a stiff knee reaches
    (0.1, "not a unit factor"),
])
def test_range_ratio_names_the_unit_factor(factor, named):
    a, _ = mean_cycle("walking", 0)
    ref = curve_reference("walking")
    check_ranges("f.csv", a[None], ref)
    b = a.copy()
    b[:, KNEE] *= factor
    with pytest.raises(GaitDataError) as e:
        check_ranges("f.csv", b[None], ref)
    msg = _one_line(e)
    assert msg.startswith("f.csv: knee_flexion: knee range of motion ") and named in msg
    assert "the shipped walking population's 60°" in msg


def test_a_small_range_is_accepted_down_to_a_stiff_joint_and_halving_is_named_below_it():
    """Below the population's range the bound is 1/2.5 (a stiff joint is gait, however unusual): a halved
    column is named only when its range falls below that."""
    from exodesign.gait.curves import unit_error

    ref = curve_reference("walking")
    lo, hi = ref.range_bounds
    np.testing.assert_allclose(lo, [0.4, 0.4, 0.4])
    np.testing.assert_allclose(hi, [1.7, 1.7, np.exp(4 * ref.range_log_sd[ANKLE])])
    assert unit_error(0.35, 0.4, 1.7).startswith("÷2: half the angle?")
    a, _ = mean_cycle("walking", 0)
    b = a.copy()
    b[:, KNEE] *= 0.5
    check_ranges("f.csv", b[None], ref)                  # a knee range of 30°: a stiff-knee gait passes


def test_a_doubled_hip_in_a_file_is_refused_even_without_the_shape_check(tmp_path):
    path = cycle_csv(tmp_path / "double.csv", edit=scaled(HIP, 2.0))
    with pytest.raises(GaitDataError) as e:
        load_gait_files(path, shape_check=False, **W)
    assert "hip_flexion_deg: hip range of motion" in _one_line(e) and "×2: twice the angle?" in _one_line(e)
    gs = load_gait_files(path, shape_check=False, curve_check=False, **W)     # the Python switch of checks 1-2
    assert gs.cycles.n_cycles == 1


def test_a_gradian_hip_is_inside_the_populations_range_spread(tmp_path):
    """The documented limit: × 400/360 is within the range of motion of shipped wearers' own hips."""
    a, _ = mean_cycle("walking", 0)
    ref = curve_reference("walking")
    ratio = float(np.ptp(np.degrees(a[:, HIP])) * 400 / 360 / ref.range_deg[HIP])
    cycles = np.degrees(np.asarray(load_population("default").gait("walking").cycles.angles))
    assert (np.ptp(cycles[..., HIP], axis=1) / ref.range_deg[HIP] > ratio).sum() >= 5
    gs = load_gait_files(cycle_csv(tmp_path / "gon.csv", edit=scaled(HIP, 400 / 360)), **W)
    assert gs.cycles.n_cycles == 1


# ---------------------------------------------------------------- 3. spikes

@pytest.mark.parametrize("rate_hz, n_samples", [(100.0, 3), (150.0, 1), (60.0, 3)])
def test_a_knee_spike_is_refused_on_the_raw_record(tmp_path, rate_hz, n_samples):
    path = cycle_csv(tmp_path / "spike.csv", rate_hz=rate_hz, edit=spike(KNEE, 40.0, 0.40, n_samples))
    with pytest.raises(GaitDataError) as e:
        load_gait_files(path, shape_check=False, curve_check=False, **W)
    msg = _one_line(e)
    t0 = np.searchsorted(np.arange(0, 1, 1 / rate_hz), 0.40 - 1e-9) / rate_hz
    assert msg.startswith(f"{path}: knee_flexion_deg: knee jumps +")
    assert f"between {t0 - 1 / rate_hz:.3f} and {t0:.3f} s" in msg and f"at {rate_hz:.0f} Hz" in msg
    assert msg.endswith("a marker swap or a dropped frame?")


def test_noise_is_not_a_spike(tmp_path):
    rng = np.random.default_rng(3)
    for rate in (60.0, 150.0, 1000.0):
        path = cycle_csv(tmp_path / "noisy.csv", rate_hz=rate, edit=lambda t, a: a + rng.normal(0, 1.0, a.shape))
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", GaitWarning)
            load_gait_files(path, shape_check=False, **W)


def test_spike_in_a_phase_file_is_given_in_percent_of_the_cycle():
    a, T = mean_cycle("walking", 0)
    b = np.array(a)
    b[50, ANKLE] += math.radians(30.0)
    with pytest.raises(GaitDataError) as e:
        check_spikes("p.csv", b, np.linspace(0, 1, len(b)) * T, curve_reference("walking"), cycle_s=T)
    assert "ankle jumps +" in _one_line(e) and "between 49.0 and 50.0 % of the cycle" in _one_line(e)
    assert "(or the cycle duration too short?)" in _one_line(e)


def test_the_fukuchi_runner_left_out_for_hip_artefacts_is_refused_by_the_spike_check():
    ds = load_fukuchi_running(artefacts="keep")
    i = [k for k, s in enumerate(ds.subjects.subject_id) if s.endswith("g01s23")][0]
    sel = np.flatnonzero(np.asarray(ds.cycles.subject_index) == i)
    assert len(sel) == 5
    for k in sel:
        c = ds.cycles.angles[k]
        with pytest.raises(GaitDataError, match="g01s23: hip: hip jumps"):
            check_spikes("g01s23", c, np.linspace(0, ds.cycles.duration_s[k], len(c)), curve_reference("running"),
                         columns=("hip",) * 3)


# ---------------------------------------------------------------- 4. strides inside one cycle

@pytest.mark.parametrize("gait", ["walking", "running"])
def test_a_cycle_of_n_strides_is_counted(gait):
    from scipy.interpolate import CubicSpline

    a, _ = mean_cycle(gait, 3)
    sp = CubicSpline(np.linspace(0, 1, len(a)), a, axis=0, bc_type="periodic")
    assert stride_repeats(a)[0] == 1
    for n in (2, 3, 4):
        many = sp((n * np.linspace(0, 1, 101)) % 1.0)
        k, r = stride_repeats(many)
        assert k == n and r > 0.99


def test_two_strides_in_one_time_based_csv_are_cut_into_two(tmp_path):
    _, T = mean_cycle("walking", 0)                           # 0.990 s
    one = load_gait_files(cycle_csv(tmp_path / "one.csv"), **W)
    for kw in ({}, {"shape_check": False}):
        two = load_gait_files(cycle_csv(tmp_path / "two.csv", n_strides=2), **W, **kw)
        assert two.cycles.n_cycles == 2 and set(two.cycles.info.events_from) == {"whole_record+kinematics"}
        np.testing.assert_allclose(two.cycles.duration_s, T, atol=0.012)     # the kinematic heel strike: +8 ms
        assert two.cycles.duration_s.sum() == pytest.approx(2 * T, abs=1e-9)
        k2, k1 = np.degrees(two.angles[0, :, KNEE]), np.degrees(one.angles[0, :, KNEE])
        assert abs(k2.max() - k1.max()) < 1.0 and abs(int(k2.argmax()) - int(k1.argmax())) <= 1


def test_two_running_strides_too_long_for_one_are_cut_and_an_open_long_record_is_refused_as_before(tmp_path):
    path = cycle_csv(tmp_path / "run2.csv", n_strides=2, gait="running", subject=13)       # 2 × 0.78 s > 1.5 s
    gs = load_gait_files(path, gait="running", height_m=1.75)
    assert gs.cycles.n_cycles == 2
    open_record, _ = strides_mot(tmp_path / "walk.mot", "walking", n_strides=4, offset_s=0.1)
    with pytest.raises(GaitDataError, match="the record lasts"):
        load_gait_files(open_record, knee_sign="flexion_positive", **W)


def test_events_that_skip_a_heel_strike_are_refused(tmp_path):
    path, hs = strides_mot(tmp_path / "walk.mot", "walking", n_strides=4, offset_s=0.1)
    with pytest.raises(GaitDataError) as e:
        load_gait_files(path, knee_sign="flexion_positive", events=[hs[0], hs[2], hs[3]], shape_check=False, **W)
    msg = _one_line(e)
    assert f"knee_angle_r: the R cycle {hs[0]:.3f}-{hs[2]:.3f} s repeats 2 times" in msg
    assert "heel strikes missed between the events?" in msg


def test_a_phase_file_of_two_strides_is_refused(tmp_path):
    from scipy.interpolate import CubicSpline

    from exodesign.gait import write_angle_csv

    a, _ = mean_cycle("walking", 0)
    sp = CubicSpline(np.linspace(0, 1, len(a)), a, axis=0, bc_type="periodic")
    ph = np.linspace(0, 1, 201)
    path = write_angle_csv(tmp_path / "two_phase.csv", sp((2 * ph) % 1.0), phase=ph)
    with pytest.raises(GaitDataError) as e:
        load_gait_files(path, duration_s=1.98, shape_check=False, **W)
    assert "knee_flexion_deg: the cycle (0-100 %) repeats 2 times" in _one_line(e)


def test_two_strides_whose_middle_heel_strike_is_not_found_are_refused(tmp_path):
    def flat_knee_in_the_middle(t, a):         # no swing peak before mid-record: no kinematic heel strike there
        sel = (t > 0.55) & (t < 1.0)
        a[sel, KNEE] = np.interp(t[sel], [0.55, 1.0], [a[sel, KNEE][0], a[sel, KNEE][-1]])
        return a
    path = cycle_csv(tmp_path / "two.csv", n_strides=2, edit=flat_knee_in_the_middle)
    with pytest.raises(GaitDataError) as e:
        load_gait_files(path, shape_check=False, curve_check=False, **W)
    msg = _one_line(e)
    assert "knee_flexion_deg: the record (1.98 s) repeats 2 times" in msg and "--events" in msg


def test_two_strides_that_do_not_start_at_a_heel_strike_are_refused(tmp_path):
    path = cycle_csv(tmp_path / "mid.csv", n_strides=2, start_phase=0.3)         # closes, but from mid-stance
    with pytest.raises(GaitDataError) as e:
        load_gait_files(path, shape_check=False, curve_check=False, **W)
    msg = _one_line(e)
    assert "knee_flexion_deg: the record (1.98 s) repeats 2 times" in msg
    assert "do its ends fall on heel strikes?" in msg and "the nearest at 0.70 s" in msg
