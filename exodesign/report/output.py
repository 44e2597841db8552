"""Writing result folders atomically: a run either leaves a complete folder or none."""
from __future__ import annotations

import json
import os
import platform
import shutil
import sys
from contextlib import contextmanager
from importlib import metadata
from pathlib import Path

from ..errors import InputError
from ..paths import remove_stale, require_folder_path, temp_path


def check_out_folder(out, overwrite: bool = False) -> Path:
    """``out`` as an absolute, normalised path if a result folder may be written there.

    Raises InputError (field ``--out``) if it is a file, a non-empty folder (unless
    ``overwrite``), or the current folder or one containing it.
    """
    shown = str(out)
    # absolute and normalised (".", "..", "a/../b"), without following symlinks
    out = Path(os.path.abspath(out))
    require_folder_path(out, shown=shown)
    if out.exists() and any(out.iterdir()) and not overwrite:
        raise InputError(shown, "--out", "folder exists and is not empty (use --overwrite)")
    cwd = Path(os.path.abspath(os.getcwd()))
    if out == cwd or out in cwd.parents:
        raise InputError(shown, "--out", "is the current folder or contains it; choose a new folder")
    return out


@contextmanager
def atomic_directory(out, overwrite: bool = False, ours=None):
    """Yield a temporary folder next to ``out``; on success it replaces ``out`` in one rename.

    An existing non-empty ``out`` is refused unless ``overwrite``; on any error (or Ctrl-C) the
    temporary folder is removed and ``out`` is left as it was. ``ours(name) -> bool`` names the
    files the toolkit writes into ``out``: every other entry of the old ``out`` that the new one does
    not have is copied into it before the swap (a user's own file is never lost: the original stays
    in the old folder until the new one is in place).
    """
    shown = str(out)
    out = check_out_folder(out, overwrite)
    remove_stale(out)                       # what a writer killed mid-swap left
    tmp = temp_path(out, "partial")
    try:
        out.parent.mkdir(parents=True, exist_ok=True)
        if tmp.exists():
            shutil.rmtree(tmp)
        tmp.mkdir()
    except OSError as e:
        raise InputError(shown, "--out", f"cannot create the folder ({e.strerror or e})") from None
    try:
        yield tmp
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    old = temp_path(out, "old")
    moved = False
    if ours is not None and out.is_dir():
        for p in list(out.iterdir()):
            if not ours(p.name) and not (tmp / p.name).exists():
                try:
                    if p.is_dir() and not p.is_symlink():
                        shutil.copytree(p, tmp / p.name, symlinks=True)
                    else:
                        shutil.copy2(p, tmp / p.name, follow_symlinks=False)
                except OSError as e:
                    shutil.rmtree(tmp, ignore_errors=True)
                    raise InputError(shown, "--out", f"cannot keep {p.name} ({e.strerror or e}); nothing was "
                                                     "replaced") from None
    try:
        if out.exists():
            out.rename(old)
            moved = True
        tmp.rename(out)
    except BaseException as e:
        # put the previous folder back and drop the new one: ``out`` is as it was
        if moved and not out.exists():
            old.rename(out)
        shutil.rmtree(tmp, ignore_errors=True)
        if isinstance(e, OSError):
            raise InputError(shown, "--out", f"cannot replace the folder ({e.strerror or e})") from None
        raise
    if moved:
        if old.is_symlink():   # --out was a symlink: drop the link, not what it pointed to
            old.unlink()
        else:
            shutil.rmtree(old, ignore_errors=True)


def package_versions(names=("exodesign", "numpy", "scipy", "pandas", "numba", "matplotlib", "optuna",
                            "cvxpy", "pydantic", "pyarrow")) -> dict:
    """Installed versions of the packages a result depends on."""
    out: dict[str, str | None] = {"python": sys.version.split()[0], "platform": platform.platform()}
    for n in names:
        try:
            out[n] = metadata.version(n)
        except metadata.PackageNotFoundError:
            out[n] = None
    return out


def write_json(path, obj) -> None:
    Path(path).write_text(json.dumps(obj, indent=2, default=str) + "\n")


def write_table(df, folder: Path, stem: str, formats=("parquet", "csv")) -> list[str]:
    """Write a DataFrame as ``stem.parquet`` and/or ``stem.csv``; returns the file names."""
    names = []
    if "parquet" in formats:
        df.to_parquet(folder / f"{stem}.parquet", index=False)
        names.append(f"{stem}.parquet")
    if "csv" in formats:
        df.to_csv(folder / f"{stem}.csv", index=False, float_format="%.17g")
        names.append(f"{stem}.csv")
    return names
