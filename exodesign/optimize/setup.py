"""From a validated study to a Problem: base design, population selection, resampling, durations."""
from __future__ import annotations

import fnmatch
from dataclasses import replace
from pathlib import Path

import numpy as np

from ..errors import InputError
from ..geometry import Design
from ..presets import PRESETS, get_preset
from ..study import Study
from .problem import Problem, with_duration
from .space import DesignSpaceMap


def base_design(study: Study, study_dir: Path, source: str = "<study>") -> Design:
    """The design the design space moves around: a preset name or a design YAML (relative path)."""
    base = study.design_space.base
    if base in PRESETS:
        return get_preset(base)
    path = Path(base)
    path = path if path.is_absolute() else Path(study_dir) / path
    if not path.exists():
        raise InputError(source, "design_space.base",
                         f"neither a preset ({', '.join(PRESETS)}) nor an existing design file: {base}")
    return Design.from_yaml(path)


def _resample(gs, n: int, mean: float, sd: float, seed: int, gait_index: int):
    """n subjects drawn with replacement from gs, each given a height from N(mean, sd) [m].

    Joint angles and cycle durations stay the subject's own; segment lengths and attachments
    follow the drawn height. Heights are clipped to 1.2–2.2 m.
    """
    rng = np.random.default_rng([seed, gait_index])
    pick = rng.integers(0, gs.n_subjects, n)
    heights = np.clip(rng.normal(mean, sd, n), 1.2, 2.2)
    sub = gs.subjects.iloc[pick].reset_index(drop=True).copy()
    sub["source_subject_id"] = sub["subject_id"]
    sub["subject_id"] = [f"{gs.gait}-resampled-{i:05d}" for i in range(n)]
    sub["height_m"] = heights
    take = lambda a: np.asarray(a)[pick]  # noqa: E731
    return replace(gs, subjects=sub, angles=take(gs.angles), angles_sd=take(gs.angles_sd), rates=take(gs.rates),
                   duration_s=take(gs.duration_s), duration_source=take(gs.duration_source),
                   n_cycles=take(gs.n_cycles))


def _user_gaitsets(spec, study_dir: Path, source: str) -> dict:
    """Concatenated GaitSets of the study's own gait files, per gait."""
    from ..gait import load_gait_files
    from ..gait.population import GaitSet

    per_gait: dict = {}
    for i, f in enumerate(spec.files):
        paths = [p if Path(p).is_absolute() else str(Path(study_dir) / p) for p in f.paths]
        missing = [p for p in paths if not Path(p).exists()]
        if missing:
            raise InputError(source, f"population.files.{i}.paths", f"file not found: {missing[0]}")
        kw = {k: v for k, v in f.model_dump().items() if k not in ("paths", "grf", "events_s") and v is not None}
        if f.grf is not None:
            grf = f.grf if Path(f.grf).is_absolute() else str(Path(study_dir) / f.grf)
            if not Path(grf).exists():
                raise InputError(source, f"population.files.{i}.grf", f"file not found: {grf}")
            kw["grf"] = grf
        if f.events_s is not None:
            kw["events"] = f.events_s
        per_gait.setdefault(f.gait, []).append(load_gait_files(paths, **kw))
    return {g: (v[0] if len(v) == 1 else GaitSet.concat(*v)) for g, v in per_gait.items()}


def select_gaits(study: Study, source: str = "<study>", study_dir=".") -> dict:
    """GaitSets of the study's population, per gait, after filters, resampling and durations."""
    from ..gait import load_population
    from ..gait.population import GaitSet

    spec = study.population
    pop = None if spec.name == "none" else load_population(spec.name)
    own = _user_gaitsets(spec, Path(study_dir), source) if spec.files else {}
    out = {}
    for gi, g in enumerate(study.gaits):
        parts = []
        if pop is not None and g in pop.gaits:   # the filters select from the shipped population
            gs = pop.gait(g)
            sub = gs.subjects
            keep = np.ones(len(sub), dtype=bool)
            if spec.adults_only and "adult" in sub:
                keep &= sub["adult"].to_numpy(dtype=bool)
            if spec.height_range_m is not None:
                h = sub["height_m"].to_numpy(float)
                keep &= (h >= spec.height_range_m[0]) & (h <= spec.height_range_m[1])
            if spec.subjects:
                ids = sub["subject_id"].astype(str)
                keep &= np.array([any(fnmatch.fnmatchcase(i, p) for p in spec.subjects) for i in ids])
            if keep.any():
                parts.append(gs.select(subject_ids=list(sub["subject_id"][keep])))
            elif g not in own:
                raise InputError(source, "population", f"no {g} subject is left after the filters")
        if g in own:                              # a study's own files are always in
            parts.append(own[g])
        if not parts:
            raise InputError(source, f"gaits.{g}", f"population {spec.name!r} has no {g} data")
        gs = parts[0] if len(parts) == 1 else GaitSet.concat(*parts)
        if spec.resample is not None:
            r = spec.resample
            gs = _resample(gs, r.n, r.height_mean_m, r.height_sd_m, r.seed, gi)
        if study.gaits[g].duration_s is not None:
            gs = with_duration(gs, study.gaits[g].duration_s)
        out[g] = gs
    return out


def build_problem(study: Study, study_dir=".", source: str = "<study>") -> Problem:
    """The Problem of a study (its design space over the base design, on its population)."""
    base = base_design(study, Path(study_dir), source)
    try:
        space = DesignSpaceMap(study.design_space, base)
    except ValueError as e:
        raise InputError(source, "design_space", str(e).removeprefix("design_space: ")) from None
    gaits = select_gaits(study, source, study_dir)
    for q, req in enumerate(study.requirements):
        pct = 100.0 * np.asarray(gaits[req.gait].phase)
        lo, hi = req.phase_percent
        if not np.any((pct >= lo) & (pct <= hi)):
            raise InputError(source, f"requirements.{q}.phase_percent",
                             f"{lo:g}–{hi:g} % holds no sample of the {req.gait} cycle (one every "
                             f"{100.0 / (len(pct) - 1):g} %); the window is in percent of the cycle, 0–100")
    return Problem(study, space, gaits)
