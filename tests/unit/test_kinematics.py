"""The vectorised evaluator against the point-by-point reference, finite differences and itself."""
from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from exodesign.presets import paper_design
from exodesign.kinematics import DesignBatch, PreparedGait, evaluate, path_coefficients, peaks, prepare_gait
from exodesign.reference import evaluate_reference

from ..conftest import random_design

pytestmark = pytest.mark.fast


def _synthetic(rng, S=3, T=40):
    angles = rng.uniform(np.radians([-30, -5, -40]), np.radians([80, 130, 35]), (S, T, 3))
    rates = rng.normal(0.0, 6.0, (S, T, 3))
    heights = rng.uniform(1.2, 2.0, S)
    return angles, rates, heights


@pytest.mark.parametrize("seed", range(6))
def test_closed_form_equals_reference_on_random_designs(seed):
    rng = np.random.default_rng(seed)
    d = random_design(rng, tendon=("standing", "fixed")[seed % 2])
    angles, rates, heights = _synthetic(rng)
    k = evaluate(d, angles, rates, heights)
    L, V = evaluate_reference(d, angles, rates, heights)
    np.testing.assert_allclose(k.path_length[0], L, rtol=0, atol=1e-12)
    np.testing.assert_allclose(k.velocity[0], V, rtol=0, atol=1e-12)


def test_peak_kernel_equals_full_arrays_and_numpy(rng):
    designs = [random_design(rng, tendon=t) for t in ("standing", "fixed", "standing", "fixed")]
    angles, rates, heights = _synthetic(rng, S=5, T=101)
    full = evaluate(designs, angles, rates, heights).peaks()
    prep = prepare_gait(angles, rates, heights)
    for engine in ("numba", "numpy"):
        p = peaks(designs, prep, engine=engine)
        for f in ("path_length_max", "path_length_min", "velocity_max_abs", "tendon_length",
                  "path_length_standing", "moment_arm_min"):
            np.testing.assert_allclose(getattr(p, f), getattr(full, f), rtol=0, atol=1e-12, err_msg=f"{engine} {f}")
        np.testing.assert_allclose(p.max_contraction, full.max_contraction, rtol=0, atol=1e-11)
        np.testing.assert_allclose(p.max_stretch, full.max_stretch, rtol=0, atol=1e-11)


@pytest.mark.parametrize("seed", range(4))
def test_peak_kernel_is_its_numpy_twin_bit_for_bit(seed, population):
    """The compiled kernel does IEEE arithmetic in numpy's order (no fast-math reassociation, fused
    multiply-add or approximations), so its results are numpy's exactly — on any CPU, whatever its
    vector width: the optimizer's trials do not depend on the machine."""
    rng = np.random.default_rng(100 + seed)
    designs = [random_design(rng, vias=bool(seed % 2), tendon=("standing", "fixed")[i % 2]) for i in range(6)]
    gaits = [population["walking"], population["running"], prepare_gait(*_synthetic(rng, S=4, T=101))]
    for gait in gaits:
        prep = gait if isinstance(gait, PreparedGait) else prepare_gait(gait)
        a, b = peaks(designs, prep, engine="numba"), peaks(designs, prep, engine="numpy")
        for f in ("path_length_max", "path_length_min", "velocity_max_abs", "tendon_length",
                  "path_length_standing", "moment_arm_min"):
            assert np.array_equal(getattr(a, f), getattr(b, f)), f


def test_shared_peaks_are_the_same_arrays_and_run_each_wearer_once(rng, population, monkeypatch):
    """Inside ``shared_peaks`` overlapping wearer sets (as the size chart's height intervals) give
    exactly the arrays of a fresh evaluation; the kernel sees each wearer once per geometry."""
    import exodesign.kinematics as K
    from exodesign.gait.population import take_subjects

    designs = [random_design(rng, tendon=t) for t in ("standing", "fixed", "standing")]
    walking = population["walking"]
    n = walking.n_subjects
    parts = [take_subjects(walking, np.arange(a, b)) for a, b in ((0, n // 2), (n // 3, n), (0, n))]
    fresh = [peaks(designs, p) for p in parts]
    seen = []
    kernel = K._kernel_peaks
    monkeypatch.setattr(K, "_kernel_peaks", lambda batch, prep: seen.append(prep.n_subjects) or kernel(batch, prep))
    with K.shared_peaks():
        again = [peaks(designs, p) for p in parts]
    for a, b in zip(fresh, again):
        for f in ("path_length_max", "path_length_min", "velocity_max_abs", "tendon_length",
                  "path_length_standing", "moment_arm_min"):
            assert np.array_equal(getattr(a, f), getattr(b, f)), f
    assert seen == [n // 2, n - n // 2]           # the third set: all remembered
    assert K._SHARED_PEAKS.get() is None          # forgotten after the block


def test_prepared_parts_concatenate_to_the_prepared_whole(population):
    """What the size chart does with its height groups: preparing each group and concatenating
    gives the arrays of preparing the concatenated wearers, bit for bit."""
    from exodesign.gait.population import concat_gaitsets, rescale_gaitset
    from exodesign.kinematics import concat_prepared

    parts = [rescale_gaitset(population["running"], h, "keep") for h in (1.55, 1.70, 1.85)]
    whole, joined = prepare_gait(concat_gaitsets(parts)), concat_prepared(prepare_gait(p) for p in parts)
    for f in ("cos", "sin", "rate", "heights"):
        assert np.array_equal(getattr(whole, f), getattr(joined, f)), f


def test_batch_rows_are_independent(rng):
    """A design's result does not depend on which other designs share its batch."""
    designs = [random_design(rng) for _ in range(5)]
    angles, rates, heights = _synthetic(rng)
    together = peaks(designs, angles, rates, heights)
    for b, d in enumerate(designs):
        alone = peaks(d, angles, rates, heights)
        assert np.array_equal(alone.path_length_max[0], together.path_length_max[b])
        assert np.array_equal(alone.velocity_max_abs[0], together.velocity_max_abs[b])


def test_moment_arm_is_minus_dL_dtheta(rng):
    d = random_design(rng)
    angles, _, heights = _synthetic(rng)
    h = 1e-6
    k = evaluate(d, angles, np.zeros_like(angles), heights)
    for j, muscles in ((0, (0, 1)), (1, (2, 3)), (2, (4, 5))):
        dq = np.zeros(3)
        dq[j] = h
        Lp = evaluate(d, angles + dq, np.zeros_like(angles), heights).path_length
        Lm = evaluate(d, angles - dq, np.zeros_like(angles), heights).path_length
        fd = -(Lp - Lm) / (2 * h)
        for m in muscles:
            np.testing.assert_allclose(k.moment_arm[..., m], fd[..., m], rtol=0, atol=1e-8)


def test_standing_pose_has_zero_length_change(paper):
    heights = np.array([1.5, 1.6945, 1.9])
    zeros = np.zeros((3, 1, 3))
    k = evaluate(paper, zeros, zeros, heights)
    np.testing.assert_allclose(k.length_change, 0.0, atol=1e-15)
    # fixed tendons: zero at the reference height only
    fixed = replace(paper, tendon="fixed")
    kf = evaluate(fixed, zeros, zeros, heights)
    np.testing.assert_allclose(kf.length_change[0, 1], 0.0, atol=1e-15)
    assert np.all(kf.length_change[0, 0] < 0) and np.all(kf.length_change[0, 2] > 0)


def test_pelvic_tilt_shifts_the_hip_angle(paper):
    """Tilting the pelvis by α is the same as flexing the hip by α (hip muscles only)."""
    q = np.zeros((1, 1, 3))
    q[..., 0] = np.radians(20.0)
    tilted = replace(paper, pelvic_tilt=paper.pelvic_tilt + np.radians(20.0))
    a = path_coefficients(tilted, [1.7]).length(np.zeros(3))
    b = path_coefficients(paper, [1.7]).length(q[0, 0])
    np.testing.assert_allclose(a[..., :2], b[..., :2], atol=1e-15)
    np.testing.assert_allclose(a[..., 2:], b[..., 2:], atol=1e-15)


def test_design_batch_pads_chains_without_changing_lengths(rng):
    with_via = random_design(rng)
    plain = replace(with_via, muscles=tuple(replace(m, via=()) for m in with_via.muscles))
    angles, rates, heights = _synthetic(rng)
    mixed = peaks([with_via, plain], angles, rates, heights)
    assert DesignBatch.from_designs([with_via, plain]).prox_scaled.shape[2] >= 1
    np.testing.assert_array_equal(mixed.path_length_max[1], peaks(plain, angles, rates, heights).path_length_max[0])


# ---- real gait cycles -------------------------------------------------------------------------
def _five(gs):
    """Five subjects spanning the height range."""
    order = np.argsort(np.asarray(gs.height_m))
    pick = order[np.linspace(0, len(order) - 1, 5).astype(int)]
    return gs.select(subject_ids=[str(s) for s in np.asarray(gs.subjects["subject_id"])[pick]])


@pytest.mark.parametrize("gait", ["walking", "running"])
def test_fast_equals_reference_on_real_cycles(population, paper, gait):
    gs = _five(population.gait(gait))
    k = evaluate(paper, gs)
    L, V = evaluate_reference(paper, gs.angles, gs.rates, gs.height_m)
    np.testing.assert_allclose(k.path_length[0], L, rtol=0, atol=1e-12)
    np.testing.assert_allclose(k.velocity[0], V, rtol=0, atol=1e-12)


@pytest.mark.parametrize("gait", ["walking", "running"])
def test_velocity_equals_central_difference_of_the_cycle(population, paper, gait):
    """dl/dt from the analytic derivative equals a central difference of L(θ(τ)) in time."""
    gs = _five(population.gait(gait))
    k = evaluate(paper, gs)
    interp = gs.interpolant()
    tau = np.asarray(gs.phase)
    h = 1e-6  # truncation ~h² (4e-10 of the peak here), round-off ~eps/h
    co = path_coefficients(paper, gs.height_m)
    T = np.asarray(gs.duration_s)[:, None, None]
    Lp = co.length(interp.angles(tau + h))[0]
    Lm = co.length(interp.angles(tau - h))[0]
    fd = (Lp - Lm) / (2 * h * T)
    v = k.velocity[0]
    scale = np.abs(v).max(axis=1, keepdims=True)
    assert np.all(np.abs(v - fd) <= 1e-6 * scale)
    big = np.abs(v) >= 0.01 * scale
    assert np.all(np.abs(v - fd)[big] <= 1e-6 * np.abs(v)[big])


@pytest.mark.parametrize("what, call, says", [
    ("degrees", lambda d, A, R, H: evaluate(d, np.degrees(A), np.degrees(R), H), "degrees given?"),
    ("centimetres", lambda d, A, R, H: evaluate(d, A, R, 100 * H), "centimetres given?"),
    ("negative height", lambda d, A, R, H: evaluate(d, A, R, -H), "heights"),
    ("no heights", lambda d, A, R, H: evaluate(d, A, R), "heights: required"),
    ("no rates", lambda d, A, R, H: peaks(d, A, None, H), "rates: required"),
    ("NaN angle", lambda d, A, R, H: peaks(d, np.where(np.arange(A.shape[1])[None, :, None] == 3, np.nan, A), R, H),
     "angles: holds NaN"),
    ("samples first", lambda d, A, R, H: evaluate(d, np.moveaxis(A, 0, 1), np.moveaxis(R, 0, 1), H), "heights: must be"),
    ("short rates", lambda d, A, R, H: evaluate(d, A, R[:, :10], H), "rates: must be [S, T, 3]"),
    ("not an array", lambda d, A, R, H: evaluate(d, object(), R, H), "angles: expected an array"),
])
def test_gait_arrays_refuse_what_would_give_wrong_numbers(what, call, says):
    """Raw arrays get the checks the file readers make: no NaN, radians, metres, every argument."""
    from exodesign.errors import InputError

    rng = np.random.default_rng(0)
    A = rng.uniform(-0.5, 0.8, (4, 21, 3))
    R = rng.uniform(-5, 5, (4, 21, 3))
    H = np.array([1.6, 1.7, 1.8, 1.9])
    with pytest.raises(InputError) as e:
        call(paper_design(), A, R, H)
    assert says in str(e.value), (what, str(e.value))
