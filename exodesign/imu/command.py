"""The ``exodesign imu`` command: IMU recordings → a gait file ``evaluate`` and studies accept.

The click wrapper lives in ``exodesign/cli.py``; everything it does is :func:`run_imu`.
"""
from __future__ import annotations

from pathlib import Path

from ..errors import InputError
from ..files import require_file_path
from .mapping import read_mapping
from .output import write_result
from .pipeline import process_imu


def run_imu(files, mapping, out, plot: bool = False, n_steps: int | None = 30, side: str = "both",
            *, n_samples: int = 101, static_s=None, events: str = "auto",
            overwrite: bool = False, orientation: str = "auto", use_mag: bool = True,
            echo=None, warn=None) -> Path:
    """Read IMU ``files`` with the ``mapping`` file, write the gait file ``out`` (.csv).

    Parameters
    ----------
    files : paths of Xsens .txt exports, OpenSim quaternion .sto files or CSV files.
    mapping : path of the mapping YAML (or an OpenSense XML), :mod:`exodesign.imu.mapping`.
    out : the gait CSV to write; companions ``<stem>_cycles.csv``, ``<stem>.json``
        (``<stem>_R.csv``/``_L.csv`` for both sides, ``<stem>.png`` with ``plot``) next to it.
    plot : write the figure of the cycles.
    n_steps : cycles averaged per side (the first accepted ones); 0 or None: all.
    side : "R", "L" or "both".
    n_samples : samples per cycle (101 = 0..100 %).
    static_s : (start, end) [s] of the standing calibration pose; None: the mapping's, else found.
    events : heel strikes from the "foot" (default, "auto") or the "shank" sensor.
    overwrite : replace an existing ``out``.
    orientation : "given" (the files' orientations), "fused" (Acc + Gyr [+ Mag] through
        imufusion) or "auto" (given when every sensor has one, else fused).
    use_mag : False: fuse without the magnetometer (the pelvis then needs a heading hint).
    echo : optional callable for a short report (e.g. ``click.echo``).
    warn : optional callable for each warning line (default: ``echo``); the warnings are also
        issued as :class:`~exodesign.imu.records.ImuWarning`.

    Returns the path of the gait file. Bad input raises :class:`~exodesign.errors.InputError`
    (one line naming file and field); nothing is written then.
    """
    out = Path(out)
    if out.suffix.lower() != ".csv":
        raise InputError(str(out), "--out", "the gait file must end in .csv")
    if out.exists() and out.is_dir():
        raise InputError(str(out), "--out", "is a folder; give a file name such as gait.csv")
    require_file_path(out)
    if out.exists() and not overwrite:
        raise InputError(str(out), "--out", "exists (use --overwrite to replace it)")
    if n_samples < 20:
        raise InputError("--n-samples", None, f"must be >= 20, not {n_samples}")
    files = [Path(f) for f in files]
    for f in files:
        if not f.exists():
            raise InputError(str(f), "FILES", "file not found")
    m = read_mapping(mapping)
    result = process_imu(files, m, side=side, n_samples=n_samples, n_steps=n_steps,
                         static_s=static_s, event_segment=events, orientation=orientation,
                         use_mag=use_mag)
    cmd = {"command": {"files": [str(f) for f in files], "mapping": str(mapping), "out": str(out),
                       "plot": bool(plot), "n_steps": n_steps, "side": side, "n_samples": n_samples,
                       "static_s": None if static_s is None else list(static_s), "events": events,
                       "orientation": orientation, "no_mag": not use_mag}}
    try:
        write_result(result, out, plot=plot, extra=cmd)
    except OSError as e:
        raise InputError(str(out), "--out", f"cannot write ({e.strerror or e})") from None
    if echo is not None:
        s = result.summary()
        for sd in result.sides:
            p = s["per_side"][sd]
            echo(f"side {sd}: {p['n_selected']} cycles averaged ({p['n_cycles']} cut, "
                 f"{p['n_cycles'] - p['n_accepted']} rejected), cycle {p['duration_s']:.2f} s, "
                 f"knee flexion peak {p['knee_flexion_peak_deg']:.1f} deg")
        for w in result.warnings:
            (warn or echo)(f"warning: {w}")
        echo(f"wrote {out} (cadence {result.cadence_steps_per_min:.1f} steps/min, "
             f"cycle {result.duration_s:.2f} s)")
    return out

