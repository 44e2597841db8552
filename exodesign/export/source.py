"""Which design an export is of: a run folder's design by id, or a design file given directly.

``RUN_DIR`` is either

* a run folder written by ``exodesign optimize`` (``designs/<set>_<trial>.yaml``,
  ``metadata.json``, ``study.resolved.yaml``; read through
  :class:`~exodesign.optimize.run_folder.RunFolder`), with ``--design ID``:

  - a trial number (``254``): the design file of that trial in ``designs/``, taken from the
    first set that holds it in the order ``both``, ``walking``, ``running``,
    ``least_infeasible`` (every copy of a trial is the same design; only name and description
    differ);
  - a design-file stem in ``designs/`` (``walking_54``; ``walking_54.yaml`` also accepted);
  - ``recommended``: ``designs/recommended.yaml``, the one design the run's report tells you to
    build (``metadata.json`` ``recommended``; the size chart's size for the reference height);
    an error when nothing is feasible (then give a trial number);

* or a design YAML file (``exodesign preset --out paper.yaml``, a run's ``designs/*.yaml``, a
  hand-written file), with no ``--design``.

Every error is an :class:`~exodesign.errors.InputError` naming the file and the field.
"""
from __future__ import annotations

import re
from dataclasses import dataclass
from pathlib import Path

from ..errors import InputError
from ..geometry import Design
from ..optimize.run_folder import RunFolder

#: Order in which the sets of a run are searched for a trial number.
SET_ORDER = ("both", "walking", "running", "least_infeasible")
RECOMMENDED = "recommended"


@dataclass(frozen=True)
class DesignSource:
    """The design to export and where it came from.

    Attributes
    ----------
    design : Design
    path : Path
        The design YAML it was read from.
    run_dir : Path or None
        The run folder (None when RUN_DIR was a design file).
    label : str
        How it was chosen, for messages and file headers (e.g. ``"run /tmp/r, trial 254
        (designs/both_254.yaml)"``).
    """

    design: Design
    path: Path
    run_dir: Path | None
    label: str

    @property
    def is_run(self) -> bool:
        return self.run_dir is not None


def _load_design_file(path: Path) -> Design:
    try:
        return Design.from_yaml(path)
    except UnicodeDecodeError:
        raise InputError(str(path), None, "not a text (UTF-8) YAML file") from None
    except IsADirectoryError:
        raise InputError(str(path), None, "is a folder, not a design file") from None
    except OSError as e:
        raise InputError(str(path), None, f"cannot read ({e.strerror or e})") from None


def _design_files(run_dir: Path) -> dict[str, Path]:
    """Stem → path of every design file in ``run_dir/designs``."""
    folder = RunFolder(run_dir).designs_dir
    if not folder.is_dir():
        raise InputError(str(run_dir), "RUN_DIR", "not a run folder of exodesign optimize (no designs/ folder) "
                                                  "and not a design file")
    return {p.stem: p for p in sorted(folder.glob("*.yaml")) if not p.name.startswith(".")}


def _available(files: dict[str, Path]) -> str:
    trials = sorted({int(m.group(2)) for s in files if (m := re.fullmatch(r"(.+)_(\d+)", s))})
    if not files:
        return "designs/ is empty"
    shown = ", ".join(map(str, trials[:12])) + (", …" if len(trials) > 12 else "")
    return f"trials in designs/: {shown}; or a stem such as {next(iter(files))!r}, or {RECOMMENDED!r}"


def resolve_design(run_dir, design_id=None) -> DesignSource:
    """The design of ``run_dir`` (a run folder or a design YAML) chosen by ``design_id``.

    Parameters
    ----------
    run_dir : path
        Run folder, or a design YAML file (then ``design_id`` must be None).
    design_id : str, int or None
        Trial number, design-file stem in ``designs/`` or ``"recommended"``.

    Raises
    ------
    InputError
        Missing RUN_DIR, not a run folder, unknown id, unreadable or invalid design file.
    """
    run_dir = Path(run_dir)
    did = None if design_id is None else str(design_id).strip()
    if not run_dir.exists():
        raise InputError(str(run_dir), "RUN_DIR", "no such run folder or design file")
    if run_dir.is_file():
        if did:
            raise InputError(str(run_dir), "--design", "RUN_DIR is a design file: leave out --design "
                                                       "(it chooses a design of a run folder)")
        design = _load_design_file(run_dir)
        return DesignSource(design, run_dir, None, f"design file {run_dir}")
    if not run_dir.is_dir():
        raise InputError(str(run_dir), "RUN_DIR", "neither a folder nor a file")
    files = _design_files(run_dir)
    if not did:
        raise InputError(str(run_dir), "--design", f"required with a run folder ({_available(files)})")

    if did.lower() == RECOMMENDED:
        # the one recommended design of the run, as its metadata.json records it (report and size chart agree)
        rec = RunFolder(run_dir).recommended()
        path = run_dir / str(rec.get("design_file") or "designs/recommended.yaml")
        if not path.is_file():
            raise InputError(str(path), "--design", "the recommended design's file is missing; write the run's "
                                                    f"results again with `exodesign report {run_dir}`")
        label = f"run {run_dir}, recommended design"
    elif re.fullmatch(r"\d+", did):
        n = int(did)
        path = next((files[f"{s}_{n}"] for s in SET_ORDER if f"{s}_{n}" in files), None)
        if path is None:
            path = next((p for s, p in files.items() if re.fullmatch(rf".+_{n}", s)), None)
        if path is None:
            raise InputError(str(run_dir), "--design", f"trial {n} has no design file: only Pareto and "
                                                       f"least-infeasible designs are exported ({_available(files)})")
        label = f"run {run_dir}, trial {n}"
    else:
        stem = did[:-5] if did.endswith(".yaml") else did
        if "/" in stem or "\\" in stem or stem not in files:
            raise InputError(str(run_dir), "--design", f"unknown design {did!r} ({_available(files)})")
        path = files[stem]
        label = f"run {run_dir}, design {stem}"
    design = _load_design_file(path)
    return DesignSource(design, path, run_dir, f"{label} ({path.relative_to(run_dir)})")


def load_run_study(source: DesignSource, *, required: bool, why: str = ""):
    """The validated study of the source's run folder (None for a design file, or when the
    run has no ``study.resolved.yaml`` and ``required`` is false)."""
    if not source.is_run:
        return None
    from ..study import load_study

    path = RunFolder(source.run_dir).resolved_study_file
    if not path.exists():
        if required:
            raise InputError(str(path), None, f"file not found{': ' + why if why else ''}")
        return None
    study, _ = load_study(path)
    return study


def source_gaitsets(source: DesignSource, study=None) -> tuple[dict, str]:
    """GaitSets per gait the export's cycles come from, and a one-line description.

    A run: its study's population after its filters, resampling and durations
    (``exodesign.optimize.setup.select_gaits`` on ``study.resolved.yaml``); a design file: the
    shipped ``default`` population (adults, both gaits).
    """
    if source.is_run:
        from ..optimize.setup import select_gaits

        if study is None:
            study = load_run_study(source, required=True, why="the .mot cycles are the run's population")
        gaitsets = select_gaits(study, source=str(RunFolder(source.run_dir).resolved_study_file))
        spec = study.population
        what = f"population {spec.name!r} of study {study.name!r}"
        if spec.resample is not None:
            what += f" (resampled, n = {spec.resample.n})"
        return gaitsets, what
    from ..gait import load_population

    pop = load_population("default")
    return {g: pop.gait(g) for g in pop.gaits}, "population 'default' (shipped adults)"


__all__ = ["DesignSource", "resolve_design", "load_run_study", "source_gaitsets",
           "SET_ORDER", "RECOMMENDED"]
