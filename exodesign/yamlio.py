"""Reading the YAML files users write (studies, designs): safe, bounded, and strict about keys.

* only regular files, at most :data:`MAX_BYTES` (a study or design is a few kB; ``/dev/zero``, a
  FIFO or a 1 GB file is refused before it is read);
* ``yaml.SafeLoader`` (no tags executed) with duplicate mapping keys refused — a second
  ``optimizer:`` block would otherwise silently win;
* nesting deeper than the parser's recursion limit and undecodable bytes give a one-line error.

Every error is an :class:`~exodesign.errors.InputError` naming the file and, where known, the line.
"""
from __future__ import annotations

import os
import stat
from pathlib import Path

import yaml

from .errors import InputError

#: Largest YAML file read [bytes].
MAX_BYTES = 4 * 1024 * 1024


class _UniqueKeyLoader(yaml.SafeLoader):
    """SafeLoader that refuses a mapping key given twice."""


def _construct_mapping(loader, node, deep=False):
    seen = {}
    for key_node, _ in node.value:
        key = loader.construct_object(key_node, deep=deep)
        try:
            hash(key)
        except TypeError:
            continue                      # the base constructor reports an unhashable key
        if key in seen:
            raise yaml.constructor.ConstructorError(
                None, None, f"duplicate key {key!r} (first on line {seen[key] + 1})", key_node.start_mark)
        seen[key] = key_node.start_mark.line
    return yaml.SafeLoader.construct_mapping(loader, node, deep=deep)


_UniqueKeyLoader.add_constructor(yaml.resolver.BaseResolver.DEFAULT_MAPPING_TAG, _construct_mapping)


def read_text(path, what: str = "file", max_bytes: int = MAX_BYTES) -> str:
    """The text of a regular file of at most ``max_bytes`` (UTF-8; CR, LF and CRLF line ends)."""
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
        raise InputError(str(path), None, f"holds NUL bytes: a binary file, not a {what}")
    try:
        return raw.decode("utf-8-sig")
    except UnicodeDecodeError as e:
        raise InputError(str(path), None, f"is not UTF-8 text (byte {e.start})") from None


def load_yaml(path, what: str = "file"):
    """Parse a user's YAML file (see the module docstring); returns the data."""
    text = read_text(path, what)
    return parse_yaml(text, str(path))


def parse_yaml(text: str, source: str):
    """Parse YAML text from ``source`` with the unique-key safe loader."""
    try:
        return yaml.load(text, Loader=_UniqueKeyLoader)        # noqa: S506 — a SafeLoader subclass
    except yaml.YAMLError as e:
        mark = getattr(e, "problem_mark", None)
        problem = getattr(e, "problem", None) or "syntax error"
        raise InputError(source, f"line {mark.line + 1}" if mark else None, f"not valid YAML ({problem})") from None
    except RecursionError:
        raise InputError(source, None, "not valid YAML (nested too deeply)") from None
