"""From a validated study to a Problem: base design, population selection, resampling, durations."""
from __future__ import annotations

import fnmatch
import zlib
from pathlib import Path

import numpy as np

from ..errors import InputError
from ..gait.population import resample_gaitset, with_duration
from ..geometry import Design
from ..presets import PRESETS, get_preset
from ..study import Study
from .problem import Problem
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


def _user_gaitsets(spec, study_dir: Path, source: str) -> dict:
    """Concatenated GaitSets of the study's own gait files, per gait. The gait layer's warnings
    (and header-count ones) are logged once each as one line ``warning: …`` (logger ``exodesign.gait``)."""
    import logging
    import warnings

    from ..gait.intake import GaitWarning
    from ..gait.opensim_io import HeaderCountWarning

    with warnings.catch_warnings(record=True) as seen:
        warnings.simplefilter("always", GaitWarning)
        warnings.simplefilter("always", HeaderCountWarning)
        out = _load_user_files(spec, study_dir, source)
    said = set()
    for w in seen:
        if issubclass(w.category, (GaitWarning, HeaderCountWarning)):
            if str(w.message) not in said:
                said.add(str(w.message))
                logging.getLogger("exodesign.gait").warning("warning: %s", w.message)
        else:
            warnings.warn_explicit(w.message, w.category, w.filename, w.lineno)
    return out


def _load_user_files(spec, study_dir: Path, source: str) -> dict:
    from ..gait import load_gait_files
    from ..gait.population import GaitSet

    per_gait: dict = {}
    for i, f in enumerate(spec.files):
        paths = [p if Path(p).is_absolute() else str(Path(study_dir) / p) for p in f.paths]
        missing = [p for p in paths if not Path(p).exists()]
        if missing:
            raise InputError(source, f"population.files.{i}.paths", f"file not found: {missing[0]}")
        kw = {k: v for k, v in f.model_dump().items()
              if k not in ("paths", "grf", "events_s", "moments") and v is not None}
        if f.moments is not None:
            if len(f.moments) != len(f.paths):
                raise InputError(source, f"population.files.{i}.moments",
                                 f"{len(f.moments)} moment file(s) for {len(f.paths)} path(s): one per path (null: none)")
            mpaths = [None if m is None else (m if Path(m).is_absolute() else str(Path(study_dir) / m))
                      for m in f.moments]
            gone = [m for m in mpaths if m is not None and not Path(m).exists()]
            if gone:
                raise InputError(source, f"population.files.{i}.moments", f"file not found: {gone[0]}")
            kw["moments"] = mpaths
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
            gs = resample_gaitset(gs, r.n, r.height_mean_m, r.height_sd_m, r.seed, gi)
        duration_s = study.gaits[g].duration_s
        if duration_s is not None:
            gs = with_duration(gs, duration_s)
        out[g] = gs
    return out


def holdout_split(gaits: dict, share: float, seed: int) -> tuple[dict, dict, list]:
    """Hold out a seeded share of the wearers, stratified by dataset and height.

    Within each dataset the wearers (unique subject ids over all gaits) are sorted by height and
    cut into round(share·n) consecutive height bins; one wearer is drawn from each bin (numpy
    ``default_rng([seed, crc32(dataset)])``). A held-out subject is held out of every gait.

    Returns
    -------
    (search gaits, held-out gaits (None where a gait has none), held-out subject ids)
    """
    def person(sub):        # resampled wearers are copies of a source subject: hold the person out
        col = "source_subject_id" if "source_subject_id" in sub else "subject_id"
        return sub[col].astype(str).to_numpy()

    rows: dict[str, tuple[str, float]] = {}
    for g, gs in gaits.items():
        sub = gs.subjects
        ds = sub["dataset"].astype(str) if "dataset" in sub else np.full(len(sub), "own", dtype=object)
        for sid, d, h in zip(person(sub), ds, sub["height_m"].to_numpy(float)):
            rows.setdefault(sid, (str(d), float(h)))
    held: set = set()
    for dataset in sorted({d for d, _ in rows.values()}):
        ids = sorted((h, sid) for sid, (d, h) in rows.items() if d == dataset)
        n_hold = int(round(share * len(ids)))
        if n_hold == 0:
            continue
        rng = np.random.default_rng([int(seed) % 2**32, zlib.crc32(dataset.encode())])
        for part in np.array_split(np.arange(len(ids)), n_hold):
            held.add(ids[int(rng.choice(part))][1])
    train, out = {}, {}
    for g, gs in gaits.items():
        mask = np.array([i in held for i in person(gs.subjects)], dtype=bool)
        if mask.all():
            raise ValueError(f"every {g} wearer would be held out")
        train[g] = gs.select(mask=~mask) if mask.any() else gs
        out[g] = gs.select(mask=mask) if mask.any() else None
    return train, out, sorted(held)


def build_problem(study: Study, study_dir=".", source: str = "<study>") -> Problem:
    """The Problem of a study (its design space over the base design, on its population)."""
    base = base_design(study, Path(study_dir), source)
    try:
        space = DesignSpaceMap(study.design_space, base)
    except ValueError as e:
        raise InputError(source, "design_space", str(e).removeprefix("design_space: ")) from None
    gaits = select_gaits(study, source, study_dir)
    for q, req in enumerate(study.requirements):
        if req.torque_nm_per_kg is not None:      # a per-kg requirement needs every wearer's mass
            gs = gaits[req.gait]
            missing = [sid for sid, m in zip(gs.subject_ids, np.asarray(gs.mass_kg, float)) if not np.isfinite(m)]
            if missing:
                own = {(f.subject_id or f"user-{Path(f.paths[0]).stem}"): i
                       for i, f in enumerate(study.population.files)}
                field = (f"population.files.{own[missing[0]]}.mass_kg" if missing[0] in own
                         else f"requirements.{q}.torque_nm_per_kg")
                raise InputError(source, field, f"{req.gait} wearer {missing[0]} has no body mass, which "
                                                f"requirements.{q} (torque_nm_per_kg) needs; give mass_kg"
                                                + (f" ({len(missing)} wearers lack one)" if len(missing) > 1 else ""))
        pct = 100.0 * np.asarray(gaits[req.gait].phase)
        lo, hi = req.phase_percent
        if not np.any((pct >= lo) & (pct <= hi)):
            raise InputError(source, f"requirements.{q}.phase_percent",
                             f"{lo:g}–{hi:g} % holds no sample of the {req.gait} cycle (one every "
                             f"{100.0 / (len(pct) - 1):g} %); the window is in percent of the cycle, 0–100")
    tables = assistance_tables(study.assistance, Path(study_dir), source, gaits, study.population.files)
    holdout = None
    if study.holdout is not None and study.holdout.share > 0:
        seed = study.optimizer.seed if study.holdout.seed is None else study.holdout.seed
        try:
            gaits, holdout, _ = holdout_split(gaits, study.holdout.share, seed)
        except ValueError as e:
            raise InputError(source, "holdout.share", f"{e}: no wearer is left to search on") from None
    sizes = {s for i in range(6) for s in ([space.fixed_sizes[i]] + [c for j, cs in space.size_choices if j == i
                                                                     for c in cs])}
    from ..actuators import get_size

    m = study.margins
    for name in sorted(sizes):
        cat = get_size(name)
        k = study.limits.max_contraction if study.limits.max_contraction is not None else cat.max_contraction
        st = study.limits.max_stretch if study.limits.max_stretch is not None else cat.max_stretch
        if m.contraction_points / 100.0 >= k:
            raise InputError(source, "margins.contraction_points",
                             f"{m.contraction_points:g} points leave no contraction of the {name} muscle's "
                             f"{100 * k:g} % limit")
        if m.stretch_points / 100.0 > st:
            raise InputError(source, "margins.stretch_points",
                             f"{m.stretch_points:g} points exceed the {name} muscle's {100 * st:g} % stretch limit")
    return Problem(study, space, gaits, holdout=holdout, assist_tables=tables)


def assistance_tables(a, study_dir: Path, source: str, gaits: dict, files=()) -> dict:
    """Check an ``assistance`` block ``a`` (of the file ``source`` in ``study_dir``) against the
    gait sets ``gaits`` and read its tables: gait → (phase [N] 0…1, N·m/kg [N, 3]). Every wearer of
    an assisted gait needs joint moments where a window asks (``files``: the study's own
    ``population.files``, to name the one lacking them); a window must hold samples of the cycle."""
    if a is None:
        return {}
    from ..assistance import table_on_phase, window_for_action, window_mask
    from ..errors import ExodesignError
    from ..gait.moments import read_moment_csv

    own = {(f.subject_id or f"user-{Path(f.paths[0]).stem}"): i for i, f in enumerate(files)}
    for i, w in enumerate(a.windows):
        if w.gait not in gaits:
            continue
        gs = gaits[w.gait]
        win = window_for_action(w.action, w.fraction, w.phase_percent)
        if not window_mask(gs.phase, win.start, win.end).any():
            raise InputError(source, f"assistance.windows.{i}.phase_percent",
                             f"{w.phase_percent[0]:g}–{w.phase_percent[1]:g} % holds no sample of the {w.gait} cycle")
        missing = [sid for sid, h in zip(gs.subject_ids, gs.has_moments) if not h]
        if missing:
            field = (f"population.files.{own[missing[0]]}.moments" if missing[0] in own
                     else f"assistance.windows.{i}")
            raise InputError(source, field, f"{w.gait} wearer {missing[0]} has no joint moments, which "
                                            f"assistance.windows.{i} needs"
                             + (f" ({len(missing)} wearers lack them)" if len(missing) > 1 else "")
                             + "; give inverse-dynamics files (population.files[].moments) or leave them out")
    tables = {}
    for g, rel in a.tables.items():
        if g not in gaits:
            continue
        path = Path(rel) if Path(rel).is_absolute() else study_dir / rel
        try:
            ser = read_moment_csv(path, units="N*m/kg")
        except ExodesignError as e:
            raise InputError(source, f"assistance.tables.{g}", str(e)) from None
        except OSError as e:
            raise InputError(source, f"assistance.tables.{g}", f"{path}: {e.strerror or e}") from None
        if ser.phase is None:
            raise InputError(source, f"assistance.tables.{g}", f"{path}: needs a phase column (percent of the "
                                                               "cycle from heel strike), not time")
        try:
            table_on_phase(ser.phase, ser.per_kg, gaits[g].phase)
        except ValueError as e:
            raise InputError(source, f"assistance.tables.{g}", f"{path}: {e}") from None
        tables[g] = (np.asarray(ser.phase), np.asarray(ser.per_kg))
    return tables
