"""Engine throughput: lengths, velocities and cycle peaks of one design with each engine.

For a design and a gait population (angles [S, T, 3] rad, rates [S, T, 3] rad/s, heights [S] m)
each function builds one engine model per subject (segment lengths and attachment points
depend on body height), evaluates path lengths L and velocities dL/dt at every sample, and
reduces them to the cycle peaks (max L, min L, max |dL/dt| per subject and muscle). Model
building is timed separately and excluded from the rate:

    rate = S · T · 6 muscle-samples / evaluation time  [muscle-samples/s]

Velocities: OpenSim ``GeometryPath.getLengtheningSpeed`` after ``realizeVelocity`` (or
``velocity="moment_arm"``: −computeMomentArm × coordinate speed); MuJoCo ``ten_J · qvel``
(loop) or the ``tendonvel`` sensor (= ten_J·qvel) through ``mujoco.rollout``.
:func:`run_all` times every engine plus exodesign's own evaluator for comparison.
"""
from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from ..geometry import MUSCLE_JOINT, Design
from ..kinematics import gait_arrays


@dataclass
class EngineRun:
    """Result and timing of one engine over a population.

    Attributes
    ----------
    engine : str
    n_subjects, n_samples : int
        S subjects (cycles), T samples per cycle.
    build_s : float [s]
        Model building and initialisation, all subjects (excluded from the rate).
    eval_s : float [s]
        Evaluation of lengths, velocities and peaks, all subjects.
    path_length, velocity : ndarray [S, T, 6] (m, m/s), or None if not kept
    path_length_max, path_length_min, velocity_max_abs : ndarray [S, 6]
    notes : str
    """

    engine: str
    n_subjects: int
    n_samples: int
    build_s: float
    eval_s: float
    path_length_max: np.ndarray
    path_length_min: np.ndarray
    velocity_max_abs: np.ndarray
    path_length: np.ndarray | None = None
    velocity: np.ndarray | None = None
    notes: str = ""

    @property
    def muscle_samples(self) -> int:
        return self.n_subjects * self.n_samples * 6

    @property
    def rate(self) -> float:
        """Muscle-samples per second of evaluation (build time excluded)."""
        return self.muscle_samples / self.eval_s if self.eval_s > 0 else float("inf")

    @property
    def seconds_per_muscle_sample(self) -> float:
        return self.eval_s / self.muscle_samples

    def summary(self) -> dict:
        return {"engine": self.engine, "subjects": self.n_subjects, "samples_per_cycle": self.n_samples,
                "muscle_samples": self.muscle_samples, "build_s": self.build_s, "eval_s": self.eval_s,
                "muscle_samples_per_s": self.rate, "us_per_muscle_sample": 1e6 * self.seconds_per_muscle_sample,
                "notes": self.notes}


def _peaks(L, V):
    return L.max(axis=1), L.min(axis=1), np.abs(V).max(axis=1)


def _finish(engine, angles, build_s, eval_s, L, V, keep, notes):
    lmax, lmin, vmax = _peaks(L, V)
    S, T, _ = angles.shape
    return EngineRun(engine, S, T, build_s, eval_s, lmax, lmin, vmax,
                     L if keep else None, V if keep else None, notes)


def opensim_throughput(design: Design, gait, rates=None, heights=None, *, knee: str = "flexion",
                       velocity: str = "speed", keep: bool = False) -> EngineRun:
    """Lengths, velocities and peaks with OpenSim, one model per subject.

    ``velocity="speed"``: ``getLengtheningSpeed`` after ``realizeVelocity`` (lengths read in
    the same pass); ``"moment_arm"``: lengths, then ``−computeMomentArm × coordinate speed``.
    """
    from .opensim_model import (build_opensim_model, coordinate_values, model_moment_arms,
                                opensim_moment_arms, opensim_path_kinematics, opensim_path_lengths,
                                opensim_session)

    if velocity not in ("speed", "moment_arm"):
        raise ValueError(f"velocity must be 'speed' or 'moment_arm', got {velocity!r}")
    angles, rates, heights = gait_arrays(gait, rates, heights)
    S, T, _ = angles.shape
    L, V = np.empty((S, T, 6)), np.empty((S, T, 6))
    build = ev = 0.0
    for s in range(S):
        t0 = time.perf_counter()
        sess = opensim_session(build_opensim_model(design, float(heights[s]), knee=knee))
        t1 = time.perf_counter()
        q = coordinate_values(angles[s], knee)
        if velocity == "speed":
            L[s], V[s] = opensim_path_kinematics(sess, q, coordinate_values(rates[s], knee))
        else:
            L[s] = opensim_path_lengths(sess, q)
            V[s] = -model_moment_arms(opensim_moment_arms(sess, q), knee) * rates[s][:, MUSCLE_JOINT]
        t2 = time.perf_counter()
        build += t1 - t0
        ev += t2 - t1
    return _finish(f"opensim ({velocity})", angles, build, ev, L, V, keep,
                   f"opensim, knee={knee}, velocity from {velocity}")


def mujoco_loop_throughput(design: Design, gait, rates=None, heights=None, *, keep: bool = False) -> EngineRun:
    """Lengths, velocities (ten_J·qvel) and peaks with a Python loop over MuJoCo samples."""
    from .mujoco_model import build_mujoco_model, mujoco_path_kinematics

    angles, rates, heights = gait_arrays(gait, rates, heights)
    S, T, _ = angles.shape
    L, V = np.empty((S, T, 6)), np.empty((S, T, 6))
    build = ev = 0.0
    for s in range(S):
        t0 = time.perf_counter()
        model, data = build_mujoco_model(design, float(heights[s]))
        t1 = time.perf_counter()
        L[s], V[s] = mujoco_path_kinematics(model, data, angles[s], rates[s])
        t2 = time.perf_counter()
        build += t1 - t0
        ev += t2 - t1
    return _finish("mujoco (loop)", angles, build, ev, L, V, keep,
                   "mj_kinematics + mj_comPos + mj_tendon per sample, velocity = ten_J·qvel")


def mujoco_rollout_throughput(design: Design, gait, rates=None, heights=None, *, nthread: int = 2,
                              keep: bool = False) -> EngineRun:
    """Lengths, velocities and peaks with one ``mujoco.rollout`` call over all S·T samples.

    One model per subject, passed as a sequence of S·T models (one per batch row); one step
    each from (qpos, qvel) = (angles, rates); ``tendonpos``/``tendonvel`` sensors.
    """
    from .mujoco_model import RolloutRunner, build_mujoco_model

    angles, rates, heights = gait_arrays(gait, rates, heights)
    S, T, _ = angles.shape
    t0 = time.perf_counter()
    models = [build_mujoco_model(design, float(h))[0] for h in heights]
    with RolloutRunner(nthread=nthread) as runner:
        build = time.perf_counter() - t0
        t1 = time.perf_counter()
        batch = [m for m in models for _ in range(T)]
        Lf, Vf = runner.run(batch, angles.reshape(-1, 3), rates.reshape(-1, 3))
        L, V = Lf.reshape(S, T, 6), Vf.reshape(S, T, 6)
        ev = time.perf_counter() - t1
    return _finish(f"mujoco (rollout, {nthread} threads)", angles, build, ev, L, V, keep,
                   "mujoco.rollout, nstep=1, tendonpos/tendonvel sensors")


def exodesign_throughput(design: Design, gait, rates=None, heights=None, *, keep: bool = False) -> EngineRun:
    """exodesign's closed form (``kinematics.evaluate`` then peaks) for comparison."""
    from ..kinematics import evaluate

    angles, rates, heights = gait_arrays(gait, rates, heights)
    t0 = time.perf_counter()
    k = evaluate(design, angles, rates, heights)
    L, V = k.path_length[0], k.velocity[0]
    lmax, lmin, vmax = _peaks(L, V)
    ev = time.perf_counter() - t0
    S, T, _ = angles.shape
    return EngineRun("exodesign (kinematics.evaluate)", S, T, 0.0, ev, lmax, lmin, vmax,
                     L if keep else None, V if keep else None, "closed form, numpy, one design")


def run_all(design: Design, gait, rates=None, heights=None, *, repeat: int = 1,
            engines=("exodesign", "opensim", "mujoco_loop", "mujoco_rollout"), keep: bool = False):
    """Run the available engines; best of ``repeat`` runs each. Returns {name: EngineRun}.

    Engines whose package is missing are left out.
    """
    from . import available

    funcs = {
        "exodesign": exodesign_throughput,
        "opensim": opensim_throughput,
        "opensim_moment_arm": lambda *a, **k: opensim_throughput(*a, velocity="moment_arm", **k),
        "mujoco_loop": mujoco_loop_throughput,
        "mujoco_rollout": mujoco_rollout_throughput,
    }
    need = {"opensim": "opensim", "opensim_moment_arm": "opensim",
            "mujoco_loop": "mujoco", "mujoco_rollout": "mujoco"}
    out = {}
    for name in engines:
        if name in need and not available(need[name]):
            continue
        runs = [funcs[name](design, gait, rates, heights, keep=keep) for _ in range(max(1, repeat))]
        out[name] = min(runs, key=lambda r: r.eval_s)
    return out


def max_peak_difference(a: EngineRun, b: EngineRun) -> dict:
    """Largest absolute differences of the peaks of two runs (m, m, m/s)."""
    return {"path_length_max": float(np.abs(a.path_length_max - b.path_length_max).max()),
            "path_length_min": float(np.abs(a.path_length_min - b.path_length_min).max()),
            "velocity_max_abs": float(np.abs(a.velocity_max_abs - b.velocity_max_abs).max())}


__all__ = ["EngineRun", "gait_arrays", "opensim_throughput", "mujoco_loop_throughput",
           "mujoco_rollout_throughput", "exodesign_throughput", "run_all", "max_peak_difference"]
