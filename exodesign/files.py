"""Writing files so that a reader sees the old or the new version, never half of one.

Every writer puts its output to a temporary name next to the target (``paths.temp_path``) and
renames it over the target; a failure removes the temporary file and names the target in the
``OSError``; what a killed writer left is cleared first (``paths.remove_stale``).
"""
from __future__ import annotations

import json
import os
from pathlib import Path

import numpy as np

from .paths import remove_stale, temp_path

__all__ = ["atomic_write", "write_text", "write_json", "write_csv", "jsonable", "read_json", "StagedFiles"]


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
    from .errors import InputError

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
