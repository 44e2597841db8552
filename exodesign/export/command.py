"""``exodesign export``: one design of a run (or a design file) as yaml, osim, mjcf or mot.

:func:`export` does the work and returns every file written. Bad input raises
:class:`~exodesign.errors.InputError` (one line naming the file and the field) before anything
is written; each file is written to a temporary file in
its folder and moved into place with ``os.replace`` (all files of one export are staged first,
then moved), so an export appears whole or not at all.
"""
from __future__ import annotations

import os
from pathlib import Path

from ..errors import InputError
from ..files import StagedFiles
from ..files import refuse_link, require_file_path
from .formats import (KNEE_CONVENTIONS, build_export_osim, design_yaml_text, export_height, export_mjcf,
                      gait_angles, mot_table, muscle_table, pressure_limits, provenance)
from .source import load_run_study, resolve_design, source_gaitsets

FORMATS = ("yaml", "osim", "mjcf", "mot")
#: --out suffix → format (used when ``fmt`` is None, and to catch a mismatch).
SUFFIX_FORMATS = {".yaml": "yaml", ".yml": "yaml", ".osim": "osim", ".mjcf": "mjcf", ".xml": "mjcf", ".mot": "mot"}
GAIT_CHOICES = ("walking", "running", "both")
INSTALL_HINT = "pip install 'exodesign[engines]'"


# ---- validation of the options ----------------------------------------------------------------------
def _check_format(fmt, out: Path) -> str:
    suffix_fmt = SUFFIX_FORMATS.get(out.suffix.lower())
    if fmt is None:
        if suffix_fmt is None:
            raise InputError(str(out), "--format", f"not given, and the --out suffix {out.suffix or '(none)'!r} "
                                                   f"does not say which ({', '.join(FORMATS)})")
        return suffix_fmt
    f = str(fmt).strip().lower()
    if f not in FORMATS:
        raise InputError(str(out), "--format", f"unknown format {fmt!r} (choose {', '.join(FORMATS)})")
    if suffix_fmt is not None and suffix_fmt != f and out.suffix.lower() != ".xml":   # .osim files are XML too
        raise InputError(str(out), "--format", f"{f} export, but --out ends in {out.suffix!r} "
                                               f"(the {suffix_fmt} suffix); rename --out or change --format")
    return f


def _check_replace(path: Path, overwrite: bool) -> None:
    """An existing ``path`` is replaced only with ``overwrite``; a symbolic link never (the export
    would replace the link, or through it the file it points to)."""
    if path.is_symlink():
        refuse_link(path, "--out")
    if path.exists() and not path.is_dir() and not overwrite:
        raise InputError(str(path), "--out", "file exists; give --overwrite to replace it (or choose another name)")


def _check_out(out: Path) -> None:
    if out.exists() and out.is_dir():
        raise InputError(str(out), "--out", "is a folder; give a file name")
    require_file_path(out)
    for p in (out.parent, *out.parent.parents):
        if p.exists():
            if not os.access(p, os.W_OK | os.X_OK):
                raise InputError(str(out), "--out", f"cannot write in {p} (permission denied)")
            break


def _check_options(fmt: str, out: Path, source: str, height, gait, knee) -> tuple[str | None, str]:
    if height is not None and fmt in ("yaml", "mot"):
        what = "a design file is for every wearer" if fmt == "yaml" else "joint angles do not depend on height"
        raise InputError(source, "--height", f"applies to --format osim and mjcf only ({what})")
    if gait is not None:
        if fmt != "mot":
            raise InputError(source, "--gait", "applies to --format mot only")
        if str(gait) not in GAIT_CHOICES:
            raise InputError(source, "--gait", f"unknown gait {gait!r} (choose {', '.join(GAIT_CHOICES)})")
    if knee is not None:
        if fmt not in ("osim", "mot"):
            raise InputError(source, "--knee", "applies to --format osim and mot only (MuJoCo's knee hinge "
                                               "angle is always + in flexion)")
        if str(knee) not in KNEE_CONVENTIONS:
            raise InputError(source, "--knee", f"unknown knee convention {knee!r} "
                                               f"(choose {', '.join(KNEE_CONVENTIONS)})")
    return (None if gait in (None, "both") else str(gait)), (str(knee) if knee is not None else "flexion")


def _write_text(text: str):
    def write(path: Path):
        with open(path, "w", encoding="utf-8") as f:
            f.write(text)
    return write


def _quiet_opensim(osim) -> None:
    """No ``opensim.log`` in the working directory, no ``[info]`` lines on the console (the
    level is left at Warn: restoring it would itself print an info line)."""
    osim.Logger.removeFileSink()
    if osim.Logger.getLevel() < osim.Logger.Level_Warn:
        osim.Logger.setLevel(osim.Logger.Level_Warn)


def _export_gait(src, study):
    """(joint angles [N, 3] rad of every wearer and gait, description) the model's joint ranges
    and actuator fits are taken over; (None, why) for a run without ``study.resolved.yaml``."""
    if src.is_run and study is None:
        return None, "no gait data (the run has no study.resolved.yaml): fixed joint ranges"
    gaitsets, what = source_gaitsets(src, study)
    n = sum(gs.n_subjects for gs in gaitsets.values())
    return gait_angles(gaitsets), f"gait data: {n} cycles ({', '.join(gaitsets)}) of the {what}"


def _no_equals(text: str) -> str:
    # header lines of a .mot with '=' may be read as key=value pairs: keep comments free of it
    return text.replace("=", ":")


# ---- the command -----------------------------------------------------------------------------------
def export(run_dir, design_id, fmt, out, height=None, *, gait=None, knee=None, overwrite: bool = True) -> list[Path]:
    """Export one design; returns every file written.

    Parameters
    ----------
    run_dir : path
        Run folder of ``exodesign optimize``, or a design YAML file (then ``design_id`` is None).
    design_id : str, int or None
        Trial number, design-file stem in ``designs/``, or ``"recommended"`` (the design the run's
        ``metadata.json`` recommends). See :mod:`exodesign.export.source`.
    fmt : {"yaml", "osim", "mjcf", "mot"} or None
        None: from the suffix of ``out`` (.yaml/.yml, .osim, .mjcf/.xml, .mot).
    out : path
        File to write. ``mot`` for every gait (``gait`` None or "both") writes one file per gait,
        ``<stem>_<gait><suffix>`` (``walk.mot`` → ``walk_walking.mot``, ``walk_running.mot``).
    height : float or None
        Wearer's body height [m] (osim, mjcf; default the design's reference height). Sets
        segment lengths, attachments and the tendon lengths l* =
        ``kinematics.design_tendon_lengths(design, height)``.
    gait : {"walking", "running", "both"} or None
        mot only: which mean cycle (default every gait of the run's population).
    knee : {"flexion", "gait2392"} or None
        osim and mot only: knee coordinate ``knee_flexion`` = +θk (default) or ``knee_angle`` = −θk.
    overwrite : bool
        Replace a file that exists (default here; ``exodesign export`` refuses one without
        ``--overwrite``). A ``out`` that is a symbolic link is always refused.

    Returns
    -------
    list of Path — the files written (one, or one per gait for mot).

    Raises
    ------
    InputError
        Unknown format, missing run folder, unknown design id, bad height, option that does not
        apply, missing engine (osim needs opensim), an existing file without ``overwrite``, a
        symbolic link as a file to write; nothing is written.
    """
    out = Path(out)
    fmt = _check_format(fmt, out)
    _check_out(out)
    if fmt != "mot":                  # mot: each gait's file is checked in _export_mot
        _check_replace(out, overwrite)
    src = resolve_design(run_dir, design_id)
    source = str(src.path)
    gait, knee = _check_options(fmt, out, source, height, gait, knee)
    design = src.design
    staged = StagedFiles()
    try:
        if fmt == "yaml":
            staged.add(out, _write_text(design_yaml_text(design)))
            return staged.commit()

        if fmt == "mot":
            return _export_mot(src, out, gait, knee, staged, overwrite)

        h = export_height(design, height, source)
        study = load_run_study(src, required=False)
        p_max = pressure_limits(design, study)
        rows = muscle_table(design, h, p_max)
        note = provenance(design, h, src.label, rows)
        angles, gait_note = _export_gait(src, study)
        note += "; " + gait_note
        if fmt == "osim":
            from ..engines import available, require

            if not available("opensim"):
                raise InputError(str(out), "--format", f"osim needs the opensim package ({INSTALL_HINT})")
            osim = require("opensim")
            _quiet_opensim(osim)
            from ..engines._common import JOINT_RANGE_MARGIN, gait_joint_range

            note += ("; McKibbenActuator: control = gauge pressure [Pa] in [0, p_max], cord_length = l* + "
                     "l0(1 - 1/k) (the rigid part of the Tondu-Lopez muscle), thread_length and number_of_turns "
                     "of the ideal muscle of rest length l0/k; coordinate ranges: "
                     + (f"the gait data's angle span +/- {JOINT_RANGE_MARGIN!r} rad (10 deg)" if angles is not None
                        else "fixed (hip -90..120 deg, knee -30..150 deg, ankle -90..90 deg)"))
            model = build_export_osim(design, h, knee=knee, max_pressure=p_max, credits=note,
                                      joint_range=None if angles is None else gait_joint_range(angles))

            def write(path: Path):
                if not model.printToXML(str(path)):
                    raise OSError(f"OpenSim could not write {path}")
                check = osim.Model(str(path))          # the file loads and initialises
                check.initSystem()
                if check.getForceSet().getSize() != 6 or check.getNumCoordinates() != 3:
                    raise RuntimeError(f"{path}: the written model lost actuators or coordinates")
            staged.add(out, write)
            return staged.commit()

        # mjcf
        text = export_mjcf(design, h, max_pressure=p_max, note=note, rows=rows, gait_angles=angles).text

        def write_mjcf(path: Path):
            _write_text(text)(path)
            from ..engines import available
            if available("mujoco"):
                import mujoco
                mujoco.MjModel.from_xml_path(str(path))     # compiles (raises on an invalid model)
        staged.add(out, write_mjcf)
        return staged.commit()
    finally:
        staged.discard()


def _export_mot(src, out: Path, gait, knee: str, staged: StagedFiles, overwrite: bool = True) -> list[Path]:
    from ..gait.opensim_io import write_opensim_table

    gaitsets, what = source_gaitsets(src)
    if gait is not None:
        if gait not in gaitsets:
            raise InputError(str(src.run_dir or src.path), "--gait",
                             f"the population has no {gait} data (has: {', '.join(gaitsets)})")
        targets = [(gait, out)]
    else:
        targets = [(g, out.with_name(f"{out.stem}_{g}{out.suffix}")) for g in gaitsets]
    for _, path in targets:
        _check_out(path)
        _check_replace(path, overwrite)
    for g, path in targets:
        gs = gaitsets[g]
        labels, data, duration = mot_table(gs, knee)
        comments = [_no_equals(c) for c in (
            f"exodesign export: mean {g} cycle over {gs.n_subjects} subjects of the {what}",
            f"design {src.design.name!r} ({src.label})",
            f"time: phase x mean cycle duration {duration!r} s; {data.shape[0]} samples over one cycle, "
            "the last equal to the first",
            f"coordinates of the exported .osim (knee convention {knee!r}), degrees: hip_flexion hip flexion +, "
            + ("knee_flexion knee flexion +" if knee == "flexion" else "knee_angle knee flexion -")
            + ", ankle_angle dorsiflexion +")]
        staged.add(path, lambda p, labels=labels, data=data, comments=comments: write_opensim_table(
            p, labels, data, in_degrees=True, name=f"exodesign_{g}_mean_cycle", comments=comments))
    return staged.commit()


__all__ = ["export", "FORMATS", "GAIT_CHOICES", "SUFFIX_FORMATS"]
