"""Read and write OpenSim .mot/.sto tables.

Header styles read (all met in the shipped data or its fixtures):

1. ``"ik-v1"``: OpenSim IK/GRF ``.mot``: a name line, ``version=1``, ``nRows=``, ``nColumns=``,
   ``inDegrees=yes|no``, free comment lines, ``endheader``.
2. ``"simm"``: old SIMM ``.mot``: ``name <file>``, ``datacolumns N``, ``datarows N``,
   ``range t0 t1``, comments, ``endheader``; columns may be separated by spaces. A SIMM file
   without a time column gets one from ``range`` (uniform steps; recorded in ``notes``).
3. ``"sto-v3"``: OpenSim 4 ``.sto`` (``version=3``, ``DataType=double``, ``inDegrees=no``,
   labels may be component paths such as ``/jointset/hip_r/hip_flexion_r/value``).
4. ``"quaternion"``: ``DataType=Quaternion``: every non-time cell is ``"w,x,y,z"``.

Choice for quaternion tables: ``labels``/``data`` keep the scalar columns only (the time
column, ``data`` [N, 1]); the quaternions go to ``quaternions`` [N, Q, 4] (w, x, y, z) with
their names in ``quaternion_labels``.

Header row/column counts are not trusted: the data rows decide, and a mismatch is reported
with a :class:`HeaderCountWarning` (also kept in ``notes``). Cells are tab separated when the
label line contains a tab, otherwise whitespace separated.
"""
from __future__ import annotations

import warnings
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..errors import GaitDataError
from ..files import write_text
from .validate import check_labels

_SIMM_KEYS = ("name", "datacolumns", "datarows", "range", "units", "wrtabs")


class HeaderCountWarning(UserWarning):
    """A header's nRows/nColumns (or datarows/datacolumns) disagrees with the data rows."""


@dataclass(frozen=True, eq=False)
class OpenSimTable:
    """One OpenSim table.

    Attributes
    ----------
    path : str
    name : str
        First header line (``name`` of SIMM files), "" if none.
    header : dict[str, str]
        ``key=value`` lines and SIMM ``key value`` lines.
    labels : list[str]
        Column labels of ``data`` (with ``time`` when present).
    data : ndarray [N, C] float64
    in_degrees : bool or None
        From ``inDegrees``; None when the header does not say.
    style : str
        "ik-v1", "simm", "sto-v3" or "quaternion".
    data_type : str
        "double" or "Quaternion".
    quaternion_labels : list[str]
    quaternions : ndarray [N, Q, 4] or None
        (w, x, y, z) per row and column, for DataType=Quaternion.
    comments : list[str]
        Header lines that are neither key=value nor SIMM keys.
    notes : list[str]
        Header count mismatches and other repairs made while reading.
    """

    path: str
    name: str
    header: dict
    labels: list
    data: np.ndarray
    in_degrees: bool | None
    style: str = "ik-v1"
    data_type: str = "double"
    quaternion_labels: list = field(default_factory=list)
    quaternions: np.ndarray | None = None
    comments: list = field(default_factory=list)
    notes: list = field(default_factory=list)

    @property
    def n_rows(self) -> int:
        """Number of data rows N."""
        return int(self.data.shape[0])

    @property
    def time(self) -> np.ndarray:
        """time [N] s (raises if the table has no time column)."""
        return self.column("time")

    def index(self, label: str) -> int:
        """Column index of ``label`` (GaitDataError if absent)."""
        try:
            return self.labels.index(label)
        except ValueError:
            raise GaitDataError(self.path, label, "missing column") from None

    def column(self, label: str) -> np.ndarray:
        """Values of one column [N]."""
        return self.data[:, self.index(label)]

    def __contains__(self, label) -> bool:
        return label in self.labels


def _split(line: str, tabbed: bool) -> list[str]:
    line = line.rstrip("\r\n")
    if tabbed:
        cells = [c.strip() for c in line.split("\t")]
        while cells and cells[-1] == "":
            cells.pop()
        return cells
    return line.split()


def _parse_in_degrees(path, value: str | None) -> bool | None:
    if value is None:
        return None
    v = value.strip().lower()
    if v in ("yes", "true", "1"):
        return True
    if v in ("no", "false", "0"):
        return False
    raise GaitDataError(path, "inDegrees", f"unreadable value {value!r} (expected yes/no)")


#: Largest gait or IMU text file read [bytes] (a 10-minute 150 Hz record with 40 columns is ≈ 45 MB).
MAX_RECORD_BYTES = 512 * 1024 * 1024


def read_record_text(path) -> str:
    """A gait record's text: a regular UTF-8 file of at most :data:`MAX_RECORD_BYTES`
    (:func:`exodesign.files.read_user_text`); :class:`GaitDataError` naming the file otherwise."""
    from ..errors import InputError
    from ..files import read_user_text

    try:
        return read_user_text(path, "gait record", MAX_RECORD_BYTES)
    except GaitDataError:
        raise
    except InputError as e:
        raise GaitDataError(e.source, e.field, e.problem) from None


def _read_lines(path) -> list[str]:
    return read_record_text(path).splitlines()


def _to_float(path, rows, labels, line_numbers) -> np.ndarray:
    try:
        return np.array(rows, dtype=np.float64)
    except ValueError:
        for r, row in enumerate(rows):
            for c, cell in enumerate(row):
                try:
                    float(cell)
                except ValueError:
                    raise GaitDataError(path, labels[c], f"non-numeric cell {cell!r} at line "
                                                         f"{line_numbers[r]}") from None
        raise


def read_opensim_table(path) -> OpenSimTable:
    """Read an OpenSim .mot/.sto file (any of the four header styles, module docstring).

    Returns
    -------
    OpenSimTable
        ``data`` [N, C] float64 (quaternion files: ``quaternions`` [N, Q, 4]).
    """
    path = str(path)
    lines = _read_lines(path)
    if not any(line.strip() for line in lines):
        raise GaitDataError(path, None, "empty file")
    end = next((i for i, line in enumerate(lines) if line.strip().lower() == "endheader"), None)
    if end is None:
        raise GaitDataError(path, None, "no 'endheader' line: not an OpenSim .mot/.sto file")

    header: dict[str, str] = {}
    comments: list[str] = []
    name = ""
    for i, raw in enumerate(lines[:end]):
        s = raw.strip()
        if not s:
            continue
        first = s.split(None, 1)[0].lower()
        if "=" in s and " " not in s.split("=", 1)[0].strip():
            key, value = s.split("=", 1)
            header[key.strip()] = value.strip()
        elif first in _SIMM_KEYS:
            parts = s.split(None, 1)
            header[first] = parts[1].strip() if len(parts) > 1 else ""
            if first == "name":
                name = header[first]
        elif not name and not header and not comments:
            name = s
        else:
            comments.append(s)

    data_type = header.get("DataType", "double")
    if data_type.lower() == "quaternion":
        style = "quaternion"
    elif "datacolumns" in header or "datarows" in header or "range" in header:
        style = "simm"
    elif header.get("version", "1").strip() in ("2", "3"):
        style = "sto-v3"
    else:
        style = "ik-v1"
    in_degrees = _parse_in_degrees(path, header.get("inDegrees"))

    body = [(i + 1, line) for i, line in enumerate(lines[end + 1:], start=end + 1) if line.strip()]
    if not body:
        raise GaitDataError(path, None, "no column labels after 'endheader'")
    label_line = body[0][1]
    tabbed = "\t" in label_line
    labels = _split(label_line, tabbed)
    check_labels(path, labels)
    rows, numbers = [], []
    for ln, line in body[1:]:
        cells = _split(line, tabbed)
        if len(cells) != len(labels):
            if len(cells) < len(labels):
                raise GaitDataError(path, labels[len(cells)],
                                    f"line {ln}: missing cell ({len(cells)} of {len(labels)})")
            raise GaitDataError(path, None, f"line {ln}: {len(cells)} cells but "
                                            f"{len(labels)} column labels")
        rows.append(cells)
        numbers.append(ln)
    if not rows:
        raise GaitDataError(path, None, "empty file: no data rows after the labels")

    notes: list[str] = []
    quaternions = None
    quaternion_labels: list[str] = []
    if style == "quaternion":
        tcol = [i for i, lab in enumerate(labels) if lab.lower() == "time"]
        qcols = [i for i in range(len(labels)) if i not in tcol]
        quaternion_labels = [labels[i] for i in qcols]
        qrows = []
        for r, row in enumerate(rows):
            qrow = []
            for c in qcols:
                parts = row[c].split(",")
                if len(parts) != 4:
                    raise GaitDataError(path, labels[c], f"line {numbers[r]}: quaternion cell "
                                                         f"{row[c]!r} has {len(parts)} parts, not 4")
                qrow.append(parts)
            qrows.append(qrow)
        try:
            quaternions = np.array(qrows, dtype=np.float64).reshape(len(rows), len(qcols), 4)
        except ValueError:
            for r, qrow in enumerate(qrows):
                for k, parts in enumerate(qrow):
                    try:
                        [float(p) for p in parts]
                    except ValueError:
                        raise GaitDataError(path, quaternion_labels[k],
                                            f"non-numeric quaternion cell at line {numbers[r]}"
                                            ) from None
            raise
        labels_out = [labels[i] for i in tcol]
        data = _to_float(path, [[row[i] for i in tcol] for row in rows], labels_out, numbers)
        data = data.reshape(len(rows), len(tcol))
        n_cols_read = len(labels)
    else:
        data = _to_float(path, rows, labels, numbers)
        labels_out = list(labels)
        n_cols_read = len(labels)
        if style == "simm" and not any(lab.lower() == "time" for lab in labels) \
                and "range" in header:
            try:
                t0, t1 = (float(v) for v in header["range"].split()[:2])
            except ValueError:
                raise GaitDataError(path, "range", f"unreadable range {header['range']!r}") \
                    from None
            data = np.column_stack([np.linspace(t0, t1, data.shape[0]), data])
            labels_out = ["time"] + labels_out
            notes.append("no time column: time made from 'range' with uniform steps")

    for key, got in (("nRows", len(rows)), ("datarows", len(rows)),
                     ("nColumns", n_cols_read), ("datacolumns", n_cols_read)):
        if key in header:
            try:
                said = int(float(header[key]))
            except ValueError:
                said = None
            if said != got:
                msg = f"{path}: header {key}={header[key]} but the data have {got}; using the data"
                notes.append(msg)
                warnings.warn(msg, HeaderCountWarning, stacklevel=2)

    return OpenSimTable(path=path, name=name, header=header, labels=labels_out, data=data,
                        in_degrees=in_degrees, style=style, data_type=data_type,
                        quaternion_labels=quaternion_labels, quaternions=quaternions,
                        comments=comments, notes=notes)


def write_opensim_table(path, labels, data, *, in_degrees: bool, name: str = "exodesign",
                        comments=()) -> Path:
    """Write a version=1 .mot table (tab separated, ``inDegrees`` stated, 17 significant digits).

    labels : C str (no whitespace); data : ndarray [N, C] finite. Nothing is written when the
    input is invalid (GaitDataError), and the file appears whole or not at all.
    """
    path = Path(path)
    labels = [str(lab) for lab in labels]
    data = np.asarray(data, dtype=np.float64)
    if not isinstance(in_degrees, (bool, np.bool_)):
        raise GaitDataError(path, "inDegrees", f"in_degrees must be True or False, not {in_degrees!r}")
    check_labels(path, labels)
    for lab in labels:
        if any(ch.isspace() for ch in lab):
            raise GaitDataError(path, lab, "column label contains whitespace")
    if data.ndim != 2 or data.shape[1] != len(labels):
        raise GaitDataError(path, None, f"data shape {data.shape} does not match {len(labels)} labels")
    if data.shape[0] == 0:
        raise GaitDataError(path, None, "no data rows to write")
    bad = ~np.isfinite(data)
    if bad.any():
        r, c = np.argwhere(bad)[0]
        raise GaitDataError(path, labels[c], f"non-finite value at row {r + 1}; nothing written")
    out = [name, "version=1", f"nRows={data.shape[0]}", f"nColumns={data.shape[1]}",
           f"inDegrees={'yes' if in_degrees else 'no'}"]
    out += [str(c) for c in comments]
    out += ["endheader", "\t".join(labels)]
    out += ["\t".join(f"{v:.17g}" for v in row) for row in data]
    text = "\n".join(out) + "\n"
    path.parent.mkdir(parents=True, exist_ok=True)
    write_text(path, text)
    return path
