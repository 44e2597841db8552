"""Exceptions raised by exodesign.

Every error a user can cause carries enough context for a one-line message that names the file
and the field (column, key) at fault; the CLI prints ``str(error)`` and exits non-zero.
"""
from __future__ import annotations

import re


class ExodesignError(Exception):
    """Base class of all errors exodesign raises on bad input."""


class InputError(ExodesignError, ValueError):
    """Bad input in a named file and field.

    Parameters
    ----------
    source : str
        File path (or another name of where the data came from).
    field : str or None
        Column, key or field path at fault.
    problem : str
        What is wrong, in a few words.
    """

    def __init__(self, source: str, field: str | None, problem: str):
        self.source = str(source)
        self.field = field
        self.problem = problem
        where = f"{self.source}: {field}" if field else self.source
        super().__init__(f"{where}: {problem}")


class GaitDataError(InputError):
    """A gait file (or array) that cannot be used: NaN, bad time, wrong units, impossible angles."""


class DesignError(InputError):
    """A design file or object that is malformed or physically impossible."""


def field_and_message(err) -> tuple[str | None, str]:
    """(field path, message) of one pydantic error; a whole-model check names its field as
    ``"field.path: message"``."""
    loc = ".".join(str(p) for p in err["loc"])
    msg = err["msg"].replace("Value error, ", "")
    if not loc:
        m = re.match(r"^([A-Za-z_][\w.]*): (.*)$", msg)
        if m:
            loc, msg = m.group(1), m.group(2)
    if isinstance(err.get("input"), (str, int, float, bool)) and err["type"] != "value_error":
        msg += f" (got {err['input']!r})"
    return loc or None, msg
