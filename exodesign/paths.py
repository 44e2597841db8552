"""Output paths: whether a folder or file can be made where the user asked."""
from __future__ import annotations

from pathlib import Path

from .errors import InputError


def file_in_the_way(path) -> Path | None:
    """``path`` or its nearest existing ancestor if that is a file (no folder can be made there)."""
    for p in (Path(path), *Path(path).parents):
        if p.exists():
            return None if p.is_dir() else p
    return None


def require_folder_path(path, field: str = "--out", shown=None) -> None:
    """Raise InputError (naming ``shown``, default ``path``) if a folder cannot be made at
    ``path`` because a file is in the way."""
    p = file_in_the_way(path)
    if p is not None:
        raise InputError(str(path if shown is None else shown), field,
                         "exists and is not a folder" if p == Path(path) else f"{p} is a file, not a folder")


def require_file_path(path, field: str = "--out") -> None:
    """Raise InputError if a file cannot be written at ``path`` because a file is where its
    folder should be."""
    p = file_in_the_way(Path(path).parent)
    if p is not None:
        raise InputError(str(path), field, f"{p} is a file, not a folder")
