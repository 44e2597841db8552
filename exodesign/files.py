"""Writing files and folders so that a reader sees the old or the new version, never half of one.

Every writer puts its output to a temporary name next to the target (:func:`temp_path`) and
renames it over the target; a failure removes the temporary file and names the target in the
``OSError``; what a killed writer left is cleared first (:func:`remove_stale`). A target file
that is a symbolic link is refused (:func:`refuse_link`): no writer writes through a link.

Also here: where output may go (``require_folder_path``, ``require_file_path``, ``make_folder``),
reading a user's text file with a size cap (``read_user_text``), the temporary names of atomic
writes (``temp_path``) and clearing what a killed writer left (``remove_stale``).
"""
from __future__ import annotations

import json
import os
import shutil
import stat
from contextlib import contextmanager
from pathlib import Path

import numpy as np

from .errors import InputError

__all__ = ["atomic_write", "write_text", "write_json", "write_csv", "jsonable", "read_json", "StagedFiles",
           "atomic_directory", "check_out_folder", "write_table", "require_folder_path", "require_file_path",
           "make_folder", "read_user_text", "temp_path", "remove_stale", "file_in_the_way", "refuse_link"]


# ---- paths: where output may go, temporary names, what a killed writer left ---------------------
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


# ---- atomic writers ----------------------------------------------------------------------------

def refuse_link(path, field: str | None = None) -> None:
    """Raise InputError (naming ``path`` and ``field``) if ``path`` is a symbolic link (dangling or
    not): a writer neither writes through a link into its target nor silently replaces the link."""
    path = Path(path)
    if path.is_symlink():
        try:
            target = os.readlink(path)
        except OSError:
            target = "?"
        raise InputError(str(path), field, f"is a symbolic link (to {target}); exodesign neither writes through a "
                                           "link nor replaces one: remove the link or write elsewhere")


def atomic_write(path, write, fsync: bool = False) -> str:
    """Call ``write(tmp_path)``, then rename the temporary file onto ``path``; returns its name.
    ``fsync``: flush the file to the disk before the rename (records a crash must not lose).

    A ``path`` that is a symbolic link is refused (:func:`refuse_link`, one-line InputError):
    the link's target is never written and the link is not replaced by a file."""
    path = Path(path)
    refuse_link(path)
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
        target's suffix (writers that pick the format from it, e.g. matplotlib). A ``final`` that is a
        symbolic link is refused (:func:`refuse_link`), as by :func:`atomic_write`."""
        final = Path(final)
        refuse_link(final)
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
