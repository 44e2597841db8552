"""Evaluator throughput: muscle-samples per second for length + velocity + peaks.

Run by hand: ``python bench/evaluator.py [--designs 2000] [--repeat 5]``. Prints details, then one
JSON object on its last line with keys exodesign_msps, naive_msps, pneumatic_msps,
pneumatic_numpy_msps, mujoco_msps, opensim_msps (null where an engine is not installed) and the
sizes measured.

* exodesign: ``kinematics.peaks`` (fused numba kernel) over designs × all default-population
  subjects × samples × 6 muscles, walking and running;
* naive: the same closed form as plain numpy broadcasting (``engine="numpy"``);
* pneumatic: the fused kernel ``pneumatics.pneumatic_summary`` — path lengths and moment arms,
  the six pressures (30 % ankle plantarflexion, 20 % hip flexion assistance), each muscle's volume,
  air per stride and the valve conductance its profile needs — over ``--designs`` designs × the
  walking population; pneumatic_numpy: the same chain with the numpy sub-models from the
  per-sample kinematics (``kinematics.evaluate``, not timed; ``pressures.design_pressures``,
  ``air``, ``valves.conductance_for_profile``) over ``--pneumatic-designs`` designs;
* mujoco / opensim: the paper preset on every subject of both gaits, one model per subject
  height (build time reported, not counted), joint angles set sample by sample, tendon / path
  lengths and velocities read from the engine, peaks reduced in numpy; mujoco_msps is the faster
  of a Python loop and ``mujoco.rollout``.
"""
from __future__ import annotations

import argparse
import json
import time
from dataclasses import replace

import numpy as np

from exodesign.gait import load_population
from exodesign.kinematics import DesignBatch, peaks, prepare_gait
from exodesign.presets import paper_design


def perturbed_batch(n: int, seed: int = 0) -> DesignBatch:
    """n designs: the paper preset with every attachment coordinate moved by up to ±2 cm."""
    base = DesignBatch.from_designs([paper_design()])
    rng = np.random.default_rng(seed)
    rep = lambda a: np.repeat(a, n, axis=0)  # noqa: E731
    return replace(base,
                   prox_scaled=rep(base.prox_scaled) + rng.uniform(-0.02, 0.02, (n,) + base.prox_scaled.shape[1:]),
                   prox_fixed=rep(base.prox_fixed), dist_fixed=rep(base.dist_fixed),
                   dist_scaled=rep(base.dist_scaled) + rng.uniform(-0.02, 0.02, (n,) + base.dist_scaled.shape[1:]),
                   pelvic_tilt=rep(base.pelvic_tilt), reference_height=rep(base.reference_height),
                   rest_length=rep(base.rest_length), tendon_length=rep(base.tendon_length))


def best_rate(fn, work: int, repeat: int) -> float:
    fn()  # warm-up (compilation, caches)
    best = np.inf
    for _ in range(repeat):
        t = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t)
    return work / best


def _windows():
    from exodesign.assistance import AssistWindow

    return [AssistWindow("ankle", "plantarflexion", 0.3, 0.40, 0.62), AssistWindow("hip", "flexion", 0.2, 0.50, 0.75)]


def fused_pneumatic_rate(gait, batch, repeat: int) -> tuple[float, int]:
    """(muscle-samples/s, work) of :func:`exodesign.pneumatics.pneumatic_summary` for ``batch``."""
    from exodesign.actuators import get_size
    from exodesign.assistance import asked_moments
    from exodesign.kinematics import path_coefficients, tendon_lengths
    from exodesign.pneumatics import pneumatic_summary

    prep = prepare_gait(gait)
    asked = asked_moments(gait.moments, gait.phase, _windows())
    size = get_size("20mm")
    tendon = tendon_lengths(batch, path_coefficients(batch, gait.height_m))
    dur = np.asarray(gait.duration_s)

    def run():
        pneumatic_summary(batch, prep, asked, dur, batch.rest_length, tendon, diameter=size.diameter,
                          braid_angle=size.braid_angle, k=size.k, max_pressure=size.max_pressure)

    work = batch.n_designs * prep.n_subjects * prep.n_samples * 6
    return best_rate(run, work, repeat), work


def pneumatic_rate(gait, batch, repeat: int) -> tuple[float, int]:
    """(muscle-samples/s, work) of pressures + volume + air + valve conductance for ``batch`` on
    ``gait`` (kinematics computed once, outside the timing)."""
    from exodesign.actuators import get_size
    from exodesign.air import air_per_stride, muscle_volume
    from exodesign.assistance import asked_moments
    from exodesign.kinematics import evaluate
    from exodesign.pressures import design_pressures
    from exodesign.valves import conductance_for_profile

    kin = evaluate(batch, gait)
    kap, arm, l0 = kin.contraction, kin.moment_arm, kin.rest_length[:, None, None, :]
    asked = asked_moments(gait.moments, gait.phase, _windows())
    size = get_size("20mm")
    dur = np.asarray(gait.duration_s)[None, :, None]

    def run():
        res = design_pressures(asked, kap, arm, size.diameter, size.braid_angle, size.k, 0.2e5, size.max_pressure)
        V = muscle_volume(kap, l0, size.diameter, size.braid_angle)
        air_per_stride(res.pressure, V, axis=2)
        conductance_for_profile(res.pressure, V, dur, 7e5, 0.3, axis=2)

    work = int(np.prod(kap.shape))
    return best_rate(run, work, repeat), work


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--designs", type=int, default=2000)
    ap.add_argument("--naive-designs", type=int, default=200)
    ap.add_argument("--pneumatic-designs", type=int, default=200)
    ap.add_argument("--repeat", type=int, default=5)
    args = ap.parse_args(argv)

    pop = load_population("default")
    gaits = [pop.gait(g) for g in ("walking", "running")]
    preps = [prepare_gait(g) for g in gaits]
    samples = sum(p.n_subjects * p.n_samples for p in preps)
    batch = perturbed_batch(args.designs)
    small = perturbed_batch(args.naive_designs)

    fast = best_rate(lambda: [peaks(batch, p) for p in preps], args.designs * samples * 6, args.repeat)
    naive = best_rate(lambda: [peaks(small, p, engine="numpy") for p in preps],
                      args.naive_designs * samples * 6, max(1, args.repeat // 2))
    print(f"exodesign: {args.designs} designs x {samples} subject-samples x 6 muscles: {fast:.3e} muscle-samples/s")
    print(f"naive numpy: {args.naive_designs} designs: {naive:.3e} muscle-samples/s")
    pneumatic, pn_work = fused_pneumatic_rate(gaits[0], batch, args.repeat)
    print(f"pneumatic (fused): {args.designs} designs x {pn_work // (6 * args.designs)} subject-samples "
          f"x 6 muscles (pressures, volume, air, valve C): {pneumatic:.3e} muscle-samples/s")
    pn_numpy, pn_work = pneumatic_rate(gaits[0], perturbed_batch(args.pneumatic_designs), args.repeat)
    print(f"pneumatic (numpy): {args.pneumatic_designs} designs x {pn_work // (6 * args.pneumatic_designs)} "
          f"subject-samples x 6 muscles: {pn_numpy:.3e} muscle-samples/s")

    engine_rates = {"mujoco": None, "opensim": None}
    from exodesign.engines import EngineUnavailable, throughput
    runs = {"opensim": [throughput.opensim_throughput],
            "mujoco": [throughput.mujoco_loop_throughput, throughput.mujoco_rollout_throughput]}
    for name, fns in runs.items():
        best = None
        for fn in fns:
            try:
                r = [fn(paper_design(), g) for g in gaits]
            except (EngineUnavailable, ImportError) as e:
                print(f"{name}: not available ({e})")
                break
            rate = sum(x.muscle_samples for x in r) / sum(x.eval_s for x in r)
            build = sum(x.build_s for x in r)
            print(f"{fn.__name__}: {rate:.3e} muscle-samples/s (models built in {build:.2f} s, not counted)")
            best = rate if best is None else max(best, rate)
        engine_rates[name] = best
    out = {
        "exodesign_msps": fast,
        "naive_msps": naive,
        "pneumatic_msps": pneumatic,
        "pneumatic_numpy_msps": pn_numpy,
        "mujoco_msps": engine_rates["mujoco"],
        "opensim_msps": engine_rates["opensim"],
        "designs": args.designs,
        "subject_samples": samples,
        "ratio_to_mujoco": fast / engine_rates["mujoco"] if engine_rates["mujoco"] else None,
    }
    print(json.dumps(out))


if __name__ == "__main__":
    main()
