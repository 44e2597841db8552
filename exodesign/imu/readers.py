"""Readers of IMU recordings: Xsens MT text exports, OpenSim quaternion .sto, plain CSV.

Every reader returns ``{sensor name: SensorData}`` (``exodesign.imu.records``) in SI units,
with gaps up to ``max_gap_s`` filled (warning) and longer gaps refused (InputError).

Xsens MT Manager text export (``*.txt``, or ``*.csv`` with Xsens column names)
    Optional ``//`` header lines (``// Update Rate: 100.0Hz`` gives the rate, else the mapping's
    ``rate_hz``), then a table separated by tabs, commas or semicolons (the most frequent of
    the three in the column-name line; semicolon tables may use decimal commas). Used columns:
    ``PacketCounter`` (sample numbers; 16-bit wrap handled; gaps are missing counters; time =
    counter / rate), ``SampleTimeFine`` (100 µs ticks; when filled, the rate they show must be
    the rate used), ``Acc_X..Z`` [m/s²], ``Gyr_X..Z`` [rad/s, or deg/s with
    ``units: {gyr: deg/s}``], ``Mag_X..Z``, orientation as ``Quat_q0..q3`` (w, x, y, z) or
    ``Mat[i][j]`` (element i, j of the sensor→global matrix). The sensor name is the device id
    at the end of the file name (``MT_..._00B421EF.txt`` → ``00B421EF``).
OpenSim quaternion table (``*.sto``, ``DataType=Quaternion``)
    Each non-time column is one sensor, cells ``"w,x,y,z"`` (sensor → global). The rate is
    the header's ``DataRate`` (checked against the time column).
Plain CSV (``*.csv``)
    Either one header row with columns ``[sensor_]acc_x`` … ``[sensor_]gyr_z``,
    ``[sensor_]mag_x``…, ``[sensor_]quat_w..z``, optionally ``time``/``time_s`` [s]; or two
    header rows (sensor name row, channel row: ``acc_x`` …), as the gaitmap example data. A
    column without a known channel name (an index) is ignored. Units: acceleration m/s² (or
    ``units: {acc: g}``), angular velocity **must be stated** (``units: {gyr: deg/s|rad/s}``).
    Without a time column the mapping's ``rate_hz`` gives the time base. Columns without a
    sensor prefix belong to a sensor named after the file stem.
"""
from __future__ import annotations

import csv
import io
import re
from pathlib import Path

import numpy as np
import pandas as pd

from ..errors import InputError
from .records import (G, MAX_GAP_S, SensorData, check_rate, rate_from_time, regularise)

GYR_UNITS = {"rad/s": 1.0, "rad_s": 1.0, "deg/s": np.pi / 180.0, "dps": np.pi / 180.0,
             "deg_s": np.pi / 180.0}
ACC_UNITS = {"m/s2": 1.0, "m/s^2": 1.0, "m/s²": 1.0, "ms2": 1.0, "g": G}
# a gyroscope declared in rad/s whose peak exceeds this is in deg/s (35 rad/s ≈ 2000 °/s, the
# largest common range); one declared in deg/s that never exceeds this while moving is in rad/s
GYR_RAD_MAX = 35.0
GYR_DEG_MIN_PEAK = 20.0


def _read_text(path) -> str:
    try:
        with open(path, encoding="utf-8-sig", newline="") as f:
            return f.read()
    except FileNotFoundError:
        raise InputError(str(path), None, "file not found") from None
    except UnicodeDecodeError:
        raise InputError(str(path), None, "not a text file (cannot decode as UTF-8)") from None
    except OSError as e:
        raise InputError(str(path), None, f"cannot read: {e.strerror or e}") from None


def _numeric(source, df: pd.DataFrame, columns) -> np.ndarray:
    """Columns of a string DataFrame as float [N, C]; empty cells → NaN (gaps), text → error."""
    out = np.empty((len(df), len(columns)))
    for j, c in enumerate(columns):
        cells = df[c].astype(str).str.strip()
        num = pd.to_numeric(cells, errors="coerce")
        bad = num.isna() & ~cells.str.lower().isin(["", "nan"])
        if bad.any():
            i = int(np.argmax(bad.to_numpy()))
            raise InputError(source, str(c), f"non-numeric cell {df[c].iloc[i]!r} at data row {i + 1}")
        out[:, j] = num.to_numpy(dtype=np.float64)
    return out


def _check_gyr_units(source, field, gyr_rad, declared: str) -> None:
    if gyr_rad is None or not np.isfinite(gyr_rad).any():
        return
    peak = float(np.nanmax(np.abs(gyr_rad)))
    if declared in ("rad/s", "rad_s") and peak > GYR_RAD_MAX:
        raise InputError(source, field, f"angular velocity declared in rad/s peaks at {peak:.0f}: "
                                        "deg/s? (set units: {gyr: deg/s} in the mapping)")
    if declared in ("deg/s", "dps", "deg_s") and np.degrees(peak) < GYR_DEG_MIN_PEAK and peak > 0:
        raise InputError(source, field, f"angular velocity declared in deg/s never exceeds "
                                        f"{np.degrees(peak):.2f} deg/s: rad/s? (units: {{gyr: rad/s}})")


def _check_acc_units(source, field, acc_ms2) -> None:
    if acc_ms2 is None or not np.isfinite(acc_ms2).any():
        return
    med = float(np.nanmedian(np.linalg.norm(acc_ms2, axis=1)))
    if not (0.5 * G < med < 2.0 * G):
        hint = " (in g? set units: {acc: g})" if 0.5 < med < 2.0 else ""
        raise InputError(source, field, f"median |acceleration| is {med:.3g} m/s², expected about "
                                        f"{G:.2f} (gravity){hint}")


# ------------------------------------------------------------------ Xsens

_XSENS_RATE = re.compile(r"update\s*rate\s*:\s*([0-9.]+)\s*hz", re.I)


_XSENS_COLUMNS = ("PacketCounter", "SampleTimeFine", "Acc_X", "Gyr_X", "Quat_q0", "Mat[1][1]",
                  "Mag_X", "FreeAcc_E", "Roll", "Euler_X")
XSENS_SEPARATORS = ("\t", ",", ";")


def _xsens_header_line(lines) -> str | None:
    """The column-name line of an Xsens export: the first non-empty line after the ``//`` lines."""
    for ln in lines:
        if ln.strip() and not ln.lstrip().startswith("//"):
            return ln
    return None


def xsens_separator(header_line: str) -> str:
    """The cell separator of an Xsens table (tab, comma or semicolon): the most frequent one."""
    counts = {sep: header_line.count(sep) for sep in XSENS_SEPARATORS}
    return max(XSENS_SEPARATORS, key=lambda sep: counts[sep])


def is_xsens_text(path) -> bool:
    """True for an Xsens MT export: ``//`` header lines, or Xsens column names (any separator)."""
    try:
        with open(path, encoding="utf-8-sig", errors="replace") as f:
            head = f.read(8192)
    except OSError:
        return False
    if not head.strip():
        return False
    if head.lstrip().startswith("//"):
        return True
    line = _xsens_header_line(head.splitlines()) or ""
    names = {c.strip().strip('"') for c in re.split(r"[\t,;]", line)}
    return any(c in names for c in _XSENS_COLUMNS)


def xsens_device_id(path) -> str:
    stem = Path(path).stem
    return stem.rsplit("_", 1)[-1] if "_" in stem else stem


def read_xsens_txt(path, *, rate_hz: float | None = None, gyr_units: str = "rad/s",
                   acc_units: str = "m/s2", max_gap_s: float = MAX_GAP_S) -> dict[str, SensorData]:
    """One Xsens MT text export → ``{device id: SensorData}`` (module docstring)."""
    src = str(path)
    text = _read_text(path)
    lines = text.splitlines()
    header = [ln for ln in lines if ln.lstrip().startswith("//")]
    body = [ln for ln in lines if ln.strip() and not ln.lstrip().startswith("//")]
    if not body:
        raise InputError(src, None, "empty file: no table after the // header")
    file_rate = None
    for ln in header:
        m = _XSENS_RATE.search(ln)
        if m:
            file_rate = float(m.group(1))
    sep = xsens_separator(body[0])
    rows = list(csv.reader(io.StringIO("\n".join(body)), delimiter=sep))
    names = [c.strip().strip('"') for c in rows[0]]
    width = len(names)
    for k, r in enumerate(rows[1:]):
        if len(r) > width and not any(c.strip() for c in r[width:]):
            rows[k + 1] = r = r[:width]           # trailing separators
        if len(r) != width:
            raise InputError(src, None, f"data row {k + 1}: {len(r)} cells, expected {width} "
                                        f"({_SEP_NAME[sep]}-separated header)")
    df = pd.DataFrame(rows[1:], columns=names, dtype=str)
    if sep == ";":
        df = _decimal_commas(df)
    cols = set(df.columns)
    found = ", ".join(c for c in names if c) or "none"
    name = xsens_device_id(path)
    if file_rate is not None:
        check_rate(src, "Update Rate", file_rate, rate_hz, "header 'Update Rate'")
    rate = file_rate if file_rate is not None else rate_hz
    if rate is None:
        raise InputError(src, "Update Rate", "no '// Update Rate: ...Hz' header line: give "
                                             "rate_hz in the mapping")
    if "PacketCounter" in cols:
        pc = _numeric(src, df, ["PacketCounter"])[:, 0]
        if not np.all(np.isfinite(pc)):
            i = int(np.argmax(~np.isfinite(pc)))
            raise InputError(src, "PacketCounter", f"empty counter at data row {i + 1}")
        pc = pc.astype(np.int64)
        step = np.diff(pc)
        wraps = step < -30000          # 16-bit counter wrapped around
        index = pc + 65536 * np.concatenate([[0], np.cumsum(wraps)])
        time_field = "PacketCounter"
    else:
        index = np.arange(len(df))
        time_field = "row"

    if "SampleTimeFine" in cols:
        _check_sample_time_fine(src, _numeric(src, df, ["SampleTimeFine"])[:, 0], index, rate,
                                "header 'Update Rate'" if file_rate is not None else "rate_hz")

    def vec(names):
        have = [c for c in names if c in cols]
        if not have:
            return None
        if len(have) != len(names):
            missing = [c for c in names if c not in cols][0]
            raise InputError(src, missing, f"missing column (columns found: {found})")
        return _numeric(src, df, names)

    fields = {}
    acc = vec(["Acc_X", "Acc_Y", "Acc_Z"])
    if acc is not None:
        acc = acc * ACC_UNITS[acc_units]
        fields["acc"] = "Acc_X"
    gyr = vec(["Gyr_X", "Gyr_Y", "Gyr_Z"])
    if gyr is not None:
        gyr = gyr * GYR_UNITS[gyr_units]
        fields["gyr"] = "Gyr_X"
    mag = vec(["Mag_X", "Mag_Y", "Mag_Z"])
    if mag is not None:
        fields["mag"] = "Mag_X"
    quat = vec(["Quat_q0", "Quat_q1", "Quat_q2", "Quat_q3"])
    if quat is not None:
        fields["quat"] = "Quat_q0"
    elif any(c.startswith("Mat[") for c in cols):
        names = [f"Mat[{i}][{j}]" for i in (1, 2, 3) for j in (1, 2, 3)]
        missing = [c for c in names if c not in cols]
        if missing:
            raise InputError(src, missing[0], f"missing rotation-matrix column (columns found: "
                                              f"{found})")
        mats = _numeric(src, df, names).reshape(-1, 3, 3)
        quat = _matrices_to_quat(src, "Mat[1][1]", mats)
        fields["quat"] = "Mat[1][1]"
    if acc is None and gyr is None and quat is None:
        raise InputError(src, "Acc_X", f"missing column: no Acc_*, Gyr_*, Quat_* or Mat[i][j] "
                                       f"columns (columns found: {found})")
    _check_gyr_units(src, "Gyr_X", gyr, gyr_units)
    _check_acc_units(src, "Acc_X", acc)
    t, sig, filled, notes = regularise(name, src, index, rate, {"acc": acc, "gyr": gyr, "mag": mag,
                                                                 "quat": quat}, time_field, max_gap_s)
    return {name: SensorData(name=name, source=src, time_s=t, rate_hz=float(rate), filled=filled,
                             fields=fields, notes=notes, **sig)}


XSENS_TICK_HZ = 10000.0      # SampleTimeFine counts 100 µs ticks (32-bit)


def _check_sample_time_fine(src, stf, index, rate, what) -> None:
    """The rate [Hz] the ``SampleTimeFine`` ticks show must be ``rate`` (when the column is filled)."""
    ok = np.isfinite(stf)
    if ok.sum() < 3:
        return
    dt = np.mod(np.diff(stf[ok]), 2.0 ** 32)
    dn = np.diff(np.asarray(index)[ok]).astype(np.float64)
    good = (dn > 0) & (dt > 0)
    if not good.any():
        return
    found = XSENS_TICK_HZ / float(np.median(dt[good] / dn[good]))
    check_rate(src, "SampleTimeFine", found, rate, f"SampleTimeFine ticks; {rate:g} Hz from the {what}")


_SEP_NAME = {"\t": "tab", ",": "comma", ";": "semicolon"}


def _decimal_commas(df: pd.DataFrame) -> pd.DataFrame:
    """Semicolon tables written with decimal commas (``0,4927``) → decimal points."""
    sample = df.head(50).to_numpy().ravel().astype(str)
    if any("," in c for c in sample) and not any("." in c for c in sample):
        return df.apply(lambda col: col.str.replace(",", ".", regex=False))
    return df


def _matrices_to_quat(src, field, m) -> np.ndarray:
    """Rotation matrices [N, 3, 3] (rows may be NaN) → quaternions (w, x, y, z) [N, 4]."""
    from scipy.spatial.transform import Rotation
    q = np.full((m.shape[0], 4), np.nan)
    ok = np.all(np.isfinite(m), axis=(1, 2))
    if ok.any():
        mm = m[ok]
        # a rotation matrix: orthonormal, det +1 (Xsens prints 6 decimals: allow 1e-3)
        err = np.abs(np.einsum("nij,nkj->nik", mm, mm) - np.eye(3)).max(axis=(1, 2))
        det = np.linalg.det(mm)
        bad = (err > 1e-3) | (det < 0)
        if bad.any():
            i = int(np.flatnonzero(ok)[np.argmax(bad)])
            raise InputError(src, field, f"data row {i + 1}: not a rotation matrix "
                                         f"(|MᵀM − I| = {err[np.argmax(bad)]:.2g}, det {det[np.argmax(bad)]:.3g})")
        q[ok] = Rotation.from_matrix(mm).as_quat(scalar_first=True)
    return q


# ------------------------------------------------------------------ OpenSim quaternion .sto

def read_opensim_quaternions(path, *, rate_hz: float | None = None,
                             max_gap_s: float = MAX_GAP_S) -> dict[str, SensorData]:
    """An OpenSim ``DataType=Quaternion`` table → ``{column label: SensorData}``."""
    from ..gait.opensim_io import read_opensim_table

    src = str(path)
    tab = read_opensim_table(path)
    if tab.quaternions is None or not tab.quaternion_labels:
        raise InputError(src, "DataType", "not a quaternion table (DataType=Quaternion with "
                                          "'w,x,y,z' cells)")
    if "time" not in tab.labels:
        raise InputError(src, "time", "missing time column")
    t = tab.column("time")
    found = rate_from_time(src, "time", t)
    header_rate = tab.header.get("DataRate")
    if header_rate is not None:
        try:
            hr = float(header_rate)
        except ValueError:
            raise InputError(src, "DataRate", f"not a number: {header_rate!r}") from None
        check_rate(src, "DataRate", found, hr, "time column")
        check_rate(src, "DataRate", hr, rate_hz, "header DataRate")
    else:
        check_rate(src, "time", found, rate_hz, "time column")
    rate = float(header_rate) if header_rate is not None else (rate_hz or found)
    index = np.round(t * rate).astype(np.int64)
    out = {}
    for j, label in enumerate(tab.quaternion_labels):
        q = np.asarray(tab.quaternions[:, j, :], dtype=np.float64)
        norm = np.linalg.norm(q, axis=1)
        ok = np.isfinite(norm)
        if ok.any() and np.any(np.abs(norm[ok] - 1.0) > 1e-3):
            i = int(np.flatnonzero(ok)[np.argmax(np.abs(norm[ok] - 1.0) > 1e-3)])
            raise InputError(src, label, f"row {i + 1}: quaternion norm {norm[i]:.4g}, expected 1")
        ts, sig, filled, notes = regularise(label, src, index, rate, {"quat": q}, "time", max_gap_s)
        out[label] = SensorData(name=label, source=src, time_s=ts, rate_hz=rate, filled=filled,
                                fields={"quat": label}, notes=notes, **{"acc": None, "gyr": None,
                                                                         "mag": None, **sig})
    return out


# ------------------------------------------------------------------ CSV

_CHANNEL = re.compile(r"^(?:(?P<sensor>.+?)[_.:/ ])?(?P<kind>acc|gyr|gyro|mag|quat)[_.]?(?P<axis>[wxyz])$",
                      re.I)
_TIME = ("time", "time_s", "t")


def _csv_rows(text: str) -> tuple[list[list[str]], str]:
    first = text.splitlines()[0]
    sep = "\t" if "\t" in first else ("," if "," in first else ";")
    rows = list(csv.reader(io.StringIO(text), delimiter=sep))
    return [r for r in rows if any(c.strip() for c in r)], sep


def _is_number(s: str) -> bool:
    try:
        float(s)
        return True
    except ValueError:
        return False


def read_imu_csv(path, *, rate_hz: float | None = None, gyr_units: str | None = None,
                 acc_units: str = "m/s2", max_gap_s: float = MAX_GAP_S) -> dict[str, SensorData]:
    """A plain CSV of one or more sensors → ``{sensor: SensorData}`` (module docstring)."""
    src = str(path)
    text = _read_text(path)
    if not text.strip():
        raise InputError(src, None, "empty file")
    rows, _ = _csv_rows(text)
    if len(rows) < 2:
        raise InputError(src, None, "no data rows")
    two_level = len(rows) > 2 and not all(_is_number(c) for c in rows[1][1:] if c.strip()) \
        and all(_is_number(c) or not c.strip() for c in rows[2])
    if two_level:
        top, sub = rows[0], rows[1]
        data_rows = rows[2:]
        labels = []
        for a, b in zip(top, sub):
            labels.append((a.strip(), b.strip()))
    else:
        labels = [("", c.strip()) for c in rows[0]]
        data_rows = rows[1:]
    width = len(labels)
    for k, r in enumerate(data_rows):
        if len(r) != width:
            raise InputError(src, None, f"data row {k + 1}: {len(r)} cells, expected {width}")
    df = pd.DataFrame(data_rows, dtype=str)
    default = Path(path).stem
    channels: dict[str, dict[str, int]] = {}
    time_col = None
    shown = {}
    for j, (sensor, name) in enumerate(labels):
        low = name.lower()
        if low in _TIME and not sensor or (sensor.lower() in _TIME and not name):
            time_col = j
            continue
        m = _CHANNEL.match(name)
        if not m:
            continue
        s = sensor or m.group("sensor") or default
        kind = m.group("kind").lower().replace("gyro", "gyr")
        key = f"{kind}_{m.group('axis').lower()}"
        if key in channels.setdefault(s, {}):
            raise InputError(src, name, f"sensor {s}: {key} given twice")
        channels[s][key] = j
        shown[(s, key)] = f"{sensor}/{name}" if sensor else name
    if not channels:
        raise InputError(src, None, "no IMU channel columns (acc_x … gyr_z, mag_x …, quat_w …)")
    values = _numeric(src, df, list(range(width)))
    if time_col is not None:
        t = values[:, time_col]
        found = rate_from_time(src, "time", t[np.isfinite(t)])
        check_rate(src, "time", found, rate_hz, "time column")
        rate = rate_hz or found
        index = np.round(t * rate)
        if not np.all(np.isfinite(index)):
            i = int(np.argmax(~np.isfinite(index)))
            raise InputError(src, "time", f"empty time at data row {i + 1}")
        index = index.astype(np.int64)
    else:
        if rate_hz is None:
            raise InputError(src, "time", "no time column: give rate_hz in the mapping")
        rate = float(rate_hz)
        index = np.arange(len(df))
    out = {}
    for s, ch in channels.items():
        sig: dict[str, np.ndarray | None] = {}
        fields = {}
        for kind, axes in (("acc", "xyz"), ("gyr", "xyz"), ("mag", "xyz"), ("quat", "wxyz")):
            keys = [f"{kind}_{a}" for a in axes]
            have = [k for k in keys if k in ch]
            if not have:
                sig[kind] = None
                continue
            if len(have) != len(keys):
                miss = [k for k in keys if k not in ch][0]
                raise InputError(src, f"{s}_{miss}" if s != default else miss,
                                 f"missing column (sensor {s} has {', '.join(have)})")
            sig[kind] = values[:, [ch[k] for k in keys]]
            fields[kind] = shown[(s, keys[0])]
        if sig["gyr"] is not None:
            if gyr_units is None:
                raise InputError(src, fields["gyr"], "unit of the angular velocity not stated: set "
                                                     "units: {gyr: deg/s} or {gyr: rad/s} in the mapping")
            sig["gyr"] = sig["gyr"] * GYR_UNITS[gyr_units]
            _check_gyr_units(src, fields["gyr"], sig["gyr"], gyr_units)
        if sig["acc"] is not None:
            sig["acc"] = sig["acc"] * ACC_UNITS[acc_units]
            _check_acc_units(src, fields["acc"], sig["acc"])
        if sig["quat"] is not None:
            n = np.linalg.norm(sig["quat"], axis=1)
            ok = np.isfinite(n)
            if np.any(np.abs(n[ok] - 1) > 1e-3):
                i = int(np.flatnonzero(ok)[np.argmax(np.abs(n[ok] - 1) > 1e-3)])
                raise InputError(src, fields["quat"], f"data row {i + 1}: quaternion norm {n[i]:.4g}")
        ts, sg, filled, notes = regularise(s, src, index, rate, sig,
                                           "time" if time_col is not None else "row", max_gap_s)
        out[s] = SensorData(name=s, source=src, time_s=ts, rate_hz=rate, filled=filled,
                            fields=fields, notes=notes, **sg)
    return out


# ------------------------------------------------------------------ dispatch

def read_imu_file(path, *, rate_hz=None, gyr_units=None, acc_units="m/s2",
                  max_gap_s: float = MAX_GAP_S) -> dict[str, SensorData]:
    """Read one file with the reader its name/content calls for (module docstring)."""
    p = Path(path)
    if not p.exists():
        raise InputError(str(p), None, "file not found")
    if p.is_dir():
        raise InputError(str(p), None, "is a folder, not a file")
    ext = p.suffix.lower()
    if ext in (".sto", ".mot"):
        return read_opensim_quaternions(p, rate_hz=rate_hz, max_gap_s=max_gap_s)
    if ext == ".csv" and not is_xsens_text(p):
        return read_imu_csv(p, rate_hz=rate_hz, gyr_units=gyr_units, acc_units=acc_units,
                            max_gap_s=max_gap_s)
    if is_xsens_text(p):
        return read_xsens_txt(p, rate_hz=rate_hz, gyr_units=gyr_units or "rad/s",
                              acc_units=acc_units, max_gap_s=max_gap_s)
    raise InputError(str(p), None, "unknown IMU file type (expected an Xsens .txt export, an "
                                   "OpenSim quaternion .sto or a .csv)")
