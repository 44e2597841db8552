"""Writing files and folders so that a reader sees the old or the new version, never half of one.

Every writer puts its output to a temporary name next to the target (``paths.temp_path``) and
renames it over the target; a failure removes the temporary file and names the target in the
``OSError``; what a killed writer left is cleared first (``paths.remove_stale``).
"""
from __future__ import annotations

import json
import os
import shutil
from contextlib import contextmanager
from pathlib import Path

import numpy as np

from .errors import InputError
from .paths import remove_stale, require_folder_path, temp_path

__all__ = ["atomic_write", "write_text", "write_json", "write_csv", "jsonable", "read_json", "StagedFiles",
           "atomic_directory", "check_out_folder", "write_table"]


def atomic_write(path, write, fsync: bool = False) -> str:
    """Call ``write(tmp_path)``, then rename the temporary file onto ``path``; returns its name.
    ``fsync``: flush the file to the disk before the rename (records a crash must not lose)."""
    path = Path(path)
    remove_stale(path)
    tmp = temp_path(path)
    try:
        write(tmp)
        if fsync:
            fd = os.open(tmp, os.O_RDONLY)
            try:
                os.fsync(fd)
            finally:
                os.close(fd)
        os.replace(tmp, path)
    except OSError as e:
        tmp.unlink(missing_ok=True)
        if e.errno:              # name the file (a writer library's message may name neither it nor the cause)
            raise OSError(e.errno, os.strerror(e.errno), str(path)) from None
        raise
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    return path.name


def write_text(path, text: str, fsync: bool = False) -> str:
    """``text`` (UTF-8) to ``path`` atomically; returns the file name."""
    return atomic_write(path, lambda p: Path(p).write_text(text, encoding="utf-8"), fsync=fsync)


def write_json(path, obj) -> str:
    """``obj`` as indented JSON (numpy values as Python ones, NaN/inf as null) atomically."""
    return write_text(path, json.dumps(jsonable(obj), indent=2, default=str) + "\n")


def write_csv(path, df) -> str:
    """A DataFrame as CSV (no index, floats to 17 significant digits: exact) atomically."""
    return atomic_write(path, lambda p: df.to_csv(p, index=False, float_format="%.17g"))


def jsonable(obj):
    """``obj`` with numpy scalars/arrays as Python values and non-finite floats as None."""
    if isinstance(obj, dict):
        return {str(k): jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [jsonable(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return jsonable(obj.tolist())
    if isinstance(obj, np.bool_):
        return bool(obj)
    if isinstance(obj, np.integer):
        return int(obj)
    if isinstance(obj, (float, np.floating)):
        v = float(obj)
        return v if np.isfinite(v) else None
    return obj


def read_json(path, *, missing_ok: bool = True, tolerant: bool = False) -> dict:
    """A JSON file's object: ``{}`` when the file is missing (``missing_ok``) or, with ``tolerant``,
    unreadable; otherwise an unreadable file is an ``InputError`` naming it."""
    path = Path(path)
    try:
        data = json.loads(path.read_text())
    except FileNotFoundError:
        if missing_ok:
            return {}
        raise InputError(str(path), None, "file not found") from None
    except (json.JSONDecodeError, UnicodeDecodeError):
        if tolerant:
            return {}
        raise InputError(str(path), None, "not valid JSON") from None
    if not isinstance(data, dict):
        if tolerant:
            return {}
        raise InputError(str(path), None, "not a JSON object")
    return data


class StagedFiles:
    """Several files that appear together: each is written to a temporary name next to its
    target (:meth:`add`); :meth:`commit` renames them all into place, :meth:`discard` (or an
    exception inside ``with``) removes the temporaries and leaves every target as it was."""

    def __init__(self):
        self.items: list[tuple[Path, Path]] = []

    def add(self, final, write, keep_suffix: bool = False) -> Path:
        """``write(tmp)`` for target ``final``; ``keep_suffix``: the temporary name ends in the
        target's suffix (writers that pick the format from it, e.g. matplotlib)."""
        final = Path(final)
        final.parent.mkdir(parents=True, exist_ok=True)
        remove_stale(final)
        tmp = (final.with_name(f".{final.stem}.tmp-{os.getpid()}{final.suffix}") if keep_suffix
               else temp_path(final))
        self.items.append((tmp, final))
        write(tmp)
        return tmp

    def commit(self) -> list[Path]:
        for tmp, final in self.items:
            os.replace(tmp, final)
        done = [final for _, final in self.items]
        self.items = []
        return done

    def discard(self) -> None:
        for tmp, _ in self.items:
            tmp.unlink(missing_ok=True)
        self.items = []

    def __enter__(self) -> "StagedFiles":
        return self

    def __exit__(self, kind, value, tb) -> None:
        if kind is not None:
            self.discard()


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
