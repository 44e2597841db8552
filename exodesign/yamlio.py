"""Reading the YAML files users write (studies, designs): safe, bounded, and strict about keys.

* only regular files, at most :data:`MAX_BYTES` (a study or design is a few kB; ``/dev/zero``, a
  FIFO or a 1 GB file is refused before it is read);
* ``yaml.SafeLoader`` (no tags executed) with duplicate mapping keys refused — a second
  ``optimizer:`` block would otherwise silently win;
* nesting deeper than the parser's recursion limit and undecodable bytes give a one-line error.

Every error is an :class:`~exodesign.errors.InputError` naming the file and, where known, the line.
"""
from __future__ import annotations

import yaml

from .errors import InputError
from .files import read_user_text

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


def load_yaml(path, what: str = "file"):
    """Parse a user's YAML file (see the module docstring); returns the data."""
    text = read_user_text(path, what, MAX_BYTES)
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
