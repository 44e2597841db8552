"""Paths a user gives: whether a folder or file can be made there, and reading a user's file."""
from __future__ import annotations

import os
import stat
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


def read_user_text(path, what: str = "file", max_bytes: int = 4 * 1024 * 1024) -> str:
    """The text of a user's file: a regular file (no device, FIFO or socket: they would hang or
    never end) of at most ``max_bytes``, UTF-8 without NUL bytes; :class:`InputError` otherwise."""
    path = Path(path)
    try:
        st = os.stat(path)
    except FileNotFoundError:
        raise InputError(str(path), None, "file not found") from None
    except OSError as e:                  # a symlink loop, a name too long, no permission
        raise InputError(str(path), None, f"cannot read ({e.strerror or type(e).__name__})") from None
    if stat.S_ISDIR(st.st_mode):
        raise InputError(str(path), None, f"is a folder, not a {what}")
    if not stat.S_ISREG(st.st_mode):
        raise InputError(str(path), None, f"is not a regular file (a device, FIFO or socket): not a {what}")
    if st.st_size > max_bytes:
        raise InputError(str(path), None, f"is {st.st_size / 1e6:.1f} MB; a {what} is at most "
                                          f"{max_bytes / 1e6:.0f} MB")
    try:
        with open(path, "rb") as f:
            raw = f.read(max_bytes + 1)
    except OSError as e:
        raise InputError(str(path), None, f"cannot read ({e.strerror or type(e).__name__})") from None
    if len(raw) > max_bytes:
        raise InputError(str(path), None, f"is larger than {max_bytes / 1e6:.0f} MB; a {what} is not")
    if b"\x00" in raw:
        raise InputError(str(path), None, f"holds NUL bytes: not UTF-8 text (binary, or UTF-16), not a {what}")
    try:
        return raw.decode("utf-8-sig")
    except UnicodeDecodeError as e:
        raise InputError(str(path), None, f"is not UTF-8 text (byte {e.start})") from None


def make_folder(path, field: str = "--out") -> None:
    """Create a result folder (and its parents), or raise one InputError naming it and ``field``
    (no such place, a read-only or pseudo file system such as ``/proc``, no permission, disk full)."""
    try:
        Path(path).mkdir(parents=True, exist_ok=True)
    except OSError as e:
        raise InputError(str(path), field, f"cannot create the folder ({e.strerror or type(e).__name__})") from None


# ---- temporary names of atomic writes, and what a killed writer left -----------------------------
def temp_path(path, kind: str = "tmp") -> Path:
    """``.<name>.<kind>-<pid>`` next to ``path``: the temporary name of an atomic write (``tmp``: a
    file, ``partial``: a folder being written, ``old``: the folder it replaces)."""
    path = Path(path)
    return path.with_name(f".{path.name}.{kind}-{os.getpid()}")


def _pid_alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except OSError:          # another user's process
        return True
    return True


def remove_stale(path) -> list[str]:
    """Clear what a writer of ``path`` that was killed mid-write left next to it (its process is
    gone): temporary files and folders are removed; an ``old`` folder is put back as ``path`` when
    the kill came between moving the old folder aside and moving the new one in, else removed.
    Returns the names it handled."""
    import re
    import shutil

    path = Path(path)
    parent = path.parent
    if not parent.is_dir():
        return []
    pattern = re.compile(rf"^\.{re.escape(path.name)}\.(tmp|partial|old)-(\d+)$")
    done = []
    for p in sorted(parent.iterdir()):
        m = pattern.match(p.name)
        if not m or int(m.group(2)) == os.getpid() or _pid_alive(int(m.group(2))):
            continue
        try:
            if m.group(1) == "old" and not path.exists() and not path.is_symlink():
                p.rename(path)
            elif p.is_dir() and not p.is_symlink():
                shutil.rmtree(p)
            else:
                p.unlink()
            done.append(p.name)
        except OSError:
            continue
    return done
