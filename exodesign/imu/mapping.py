"""The mapping file: which sensor sits on which segment and side, and how to read the files.

YAML layout (every key but ``sensors`` is optional)::

    sensors:                       # sensor name in the files → where it sits
      00B42279: {segment: pelvis}
      00B4227C: {segment: thigh, side: R}
      00B4227D: {segment: shank, side: R}
      00B421EF: {segment: foot,  side: R}
      # forward:/right: optional axis hints, e.g. {segment: pelvis, forward: +x}
    rate_hz: 100                   # expected sampling rate: files that disagree are refused
    units: {gyr: deg/s, acc: m/s2} # CSV files (gyr must be stated there); Xsens: rad/s, m/s²
    orientation_up: +z             # global vertical axis of given orientations (Xsens: +z)
    static_s: auto                 # standing calibration pose: auto (first still ≥ 0.5 s) or [t0, t1]
    max_gap_s: 0.1                 # gaps up to this are filled, longer ones refused
    acc_range_g: 16                # sensor ranges, for the saturation check (optional)
    gyr_range_dps: 2000
    standing_angles_deg: {hip: 0, knee: 5, ankle: 0}   # joint angles of the calibration pose

Sensor names are read as text (``00123456`` keeps its zeros). Segments: ``pelvis``, ``thigh``
(``femur``), ``shank`` (``tibia``), ``foot`` (``calcn``); sides ``R``/``L`` (``right``/``left``);
the pelvis has none. ``forward``/``right`` name the sensor axis (``+x`` … ``-z``) that points
roughly forward / to the subject's right in the standing pose: needed only for the pelvis when
orientations are fused without a magnetometer, and to settle the sign of a segment's
functional axis when the automatic rule is unsure.

``standing_angles_deg`` are the joint angles of the subject in the calibration pose (e.g. knees
flexed 5° by a brace or a habitual stance, from a goniometer or a motion-capture static trial);
they are added to every sample, so the angles are anatomical instead of relative to the pose
(default 0: the pose is the model's zero pose). Each within ±45°.

An OpenSense ``myIMUMappings.xml`` (``ExperimentalSensor name=... / name_in_model``) is read
too: each sensor is known both by its device id and by its ``name_in_model``, and the segment
and side come from the model frame name (``femur_r_imu`` → thigh R; ``torso_imu`` is ignored).
"""
from __future__ import annotations

import re
import xml.etree.ElementTree as ET
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from ..errors import InputError
from .readers import ACC_UNITS, GYR_UNITS
from .records import MAX_GAP_S

SEGMENTS = ("pelvis", "thigh", "shank", "foot")
SIDES = ("R", "L")
_SEGMENT_NAMES = {"pelvis": "pelvis", "thigh": "thigh", "femur": "thigh", "shank": "shank",
                  "tibia": "shank", "shin": "shank", "foot": "foot", "calcn": "foot",
                  "calcaneus": "foot"}
_SIDE_NAMES = {"r": "R", "right": "R", "l": "L", "left": "L"}
_AXIS = re.compile(r"^([+-]?)([xyz])$")
_KEYS = {"sensors", "rate_hz", "units", "orientation_up", "static_s", "max_gap_s", "acc_range_g",
         "gyr_range_dps", "format", "standing_angles_deg"}
STANDING_JOINTS = ("hip", "knee", "ankle")
STANDING_MAX_DEG = 45.0


def parse_axis(source, field_name, text) -> np.ndarray:
    """'+x', 'x', '-z' … → unit vector [3]."""
    m = _AXIS.match(str(text).strip().lower())
    if not m:
        raise InputError(source, field_name, f"axis must be one of +x, -x, +y, -y, +z, -z, not {text!r}")
    v = np.zeros(3)
    v["xyz".index(m.group(2))] = -1.0 if m.group(1) == "-" else 1.0
    return v


@dataclass(frozen=True)
class SensorPlacement:
    """Where one sensor sits. forward/right: optional axis hints (unit vectors in sensor axes)."""

    name: str
    segment: str
    side: str | None
    forward: tuple | None = None
    right: tuple | None = None

    @property
    def key(self) -> tuple:
        return (self.segment, self.side)


@dataclass(frozen=True)
class ImuMapping:
    """A parsed mapping file (module docstring)."""

    source: str
    sensors: dict                      # name → SensorPlacement
    rate_hz: float | None = None
    gyr_units: str | None = None
    acc_units: str = "m/s2"
    orientation_up: tuple = (0.0, 0.0, 1.0)
    static_s: tuple | None = None      # None: automatic
    max_gap_s: float = MAX_GAP_S
    acc_range_g: float | None = None
    gyr_range_dps: float | None = None
    standing_angles: tuple = (0.0, 0.0, 0.0)   # hip, knee, ankle [rad] of the calibration pose
    aliases: dict = field(default_factory=dict)   # other name → canonical name (OpenSense XML)

    def placement(self, name: str) -> SensorPlacement | None:
        """Placement of a sensor by its name in a file (device id, label, alias)."""
        n = str(name).strip()
        for cand in (n, n.lstrip("_"), self.aliases.get(n), self.aliases.get(n.lstrip("_"))):
            if cand is not None and cand in self.sensors:
                return self.sensors[cand]
        return None

    def by_segment(self) -> dict:
        """(segment, side) → SensorPlacement (side None for the pelvis)."""
        return {p.key: p for p in self.sensors.values()}


def _number(source, field_name, value, lo=None, hi=None) -> float:
    try:
        x = float(value)
    except (TypeError, ValueError):
        raise InputError(source, field_name, f"not a number: {value!r}") from None
    if not np.isfinite(x) or (lo is not None and x <= lo) or (hi is not None and x >= hi):
        raise InputError(source, field_name, f"{x:g} out of range ({lo:g} < value < {hi:g})")
    return x


def _placement(source, name, spec) -> SensorPlacement:
    f = f"sensors.{name}"
    if isinstance(spec, str):          # short form "thigh R"
        parts = spec.split()
        spec = {"segment": parts[0], **({"side": parts[1]} if len(parts) > 1 else {})}
    if not isinstance(spec, dict):
        raise InputError(source, f, "expected {segment: ..., side: ...}")
    unknown = set(spec) - {"segment", "side", "forward", "right"}
    if unknown:
        raise InputError(source, f"{f}.{sorted(unknown)[0]}", "unknown key (segment, side, forward, right)")
    if "segment" not in spec:
        raise InputError(source, f"{f}.segment", "missing (pelvis, thigh, shank or foot)")
    seg = _SEGMENT_NAMES.get(str(spec["segment"]).strip().lower())
    if seg is None:
        raise InputError(source, f"{f}.segment", f"unknown segment {spec['segment']!r} "
                                                 "(pelvis, thigh, shank, foot)")
    side = None
    if seg != "pelvis":
        if "side" not in spec:
            raise InputError(source, f"{f}.side", f"missing for the {seg} (R or L)")
        side = _SIDE_NAMES.get(str(spec["side"]).strip().lower())
        if side is None:
            raise InputError(source, f"{f}.side", f"must be R or L, not {spec['side']!r}")
    fwd = tuple(parse_axis(source, f"{f}.forward", spec["forward"])) if "forward" in spec else None
    rgt = tuple(parse_axis(source, f"{f}.right", spec["right"])) if "right" in spec else None
    if fwd is not None and rgt is not None and abs(np.dot(fwd, rgt)) > 0:
        raise InputError(source, f"{f}.right", "forward and right must be different axes")
    return SensorPlacement(str(name).strip(), seg, side, fwd, rgt)


def _check_unique(source, sensors) -> None:
    seen: dict[tuple, str] = {}
    for p in sensors.values():
        if p.key in seen:
            where = p.segment + (f" {p.side}" if p.side else "")
            raise InputError(source, f"sensors.{p.name}", f"two sensors on the {where}: "
                                                          f"{seen[p.key]} and {p.name}")
        seen[p.key] = p.name


def read_mapping(path) -> ImuMapping:
    """Read a mapping YAML (or an OpenSense XML, module docstring)."""
    src = str(path)
    p = Path(path)
    if not p.exists():
        raise InputError(src, "--mapping", "file not found")
    if p.suffix.lower() == ".xml":
        return _read_opensense_xml(p)
    try:
        data = yaml.load(p.read_text(encoding="utf-8"), Loader=yaml.BaseLoader)
    except yaml.YAMLError as e:
        mark = getattr(e, "problem_mark", None)
        where = f"line {mark.line + 1}" if mark else None
        raise InputError(src, where, f"not valid YAML ({getattr(e, 'problem', e)})") from None
    except (OSError, UnicodeDecodeError) as e:
        raise InputError(src, None, f"cannot read: {e}") from None
    if not isinstance(data, dict):
        raise InputError(src, None, "expected a mapping with a 'sensors:' section")
    unknown = set(data) - _KEYS
    if unknown:
        raise InputError(src, sorted(unknown)[0], f"unknown key (known: {', '.join(sorted(_KEYS))})")
    if "sensors" not in data or not isinstance(data["sensors"], dict) or not data["sensors"]:
        raise InputError(src, "sensors", "missing or empty: list each sensor with its segment and side")
    sensors = {str(k).strip(): _placement(src, str(k).strip(), v) for k, v in data["sensors"].items()}
    _check_unique(src, sensors)
    kw: dict[str, Any] = {}
    if "rate_hz" in data:
        kw["rate_hz"] = _number(src, "rate_hz", data["rate_hz"], 0.0, 1e5)
    units = data.get("units", {})
    if not isinstance(units, dict):
        raise InputError(src, "units", "expected {gyr: deg/s|rad/s, acc: m/s2|g}")
    for k in units:
        if k not in ("gyr", "acc"):
            raise InputError(src, f"units.{k}", "unknown (gyr, acc)")
    if "gyr" in units:
        u = str(units["gyr"]).strip().lower()
        if u not in GYR_UNITS:
            raise InputError(src, "units.gyr", f"unknown unit {units['gyr']!r} (rad/s, deg/s)")
        kw["gyr_units"] = u
    if "acc" in units:
        u = str(units["acc"]).strip().lower()
        if u not in ACC_UNITS:
            raise InputError(src, "units.acc", f"unknown unit {units['acc']!r} (m/s2, g)")
        kw["acc_units"] = u
    if "orientation_up" in data:
        kw["orientation_up"] = tuple(parse_axis(src, "orientation_up", data["orientation_up"]))
    if "static_s" in data and str(data["static_s"]).strip().lower() != "auto":
        s = data["static_s"]
        if not isinstance(s, list) or len(s) != 2:
            raise InputError(src, "static_s", "expected auto or [start, end] in seconds")
        t0, t1 = (_number(src, "static_s", v, -1e9, 1e9) for v in s)
        if not t1 > t0:
            raise InputError(src, "static_s", f"end {t1:g} s must be after start {t0:g} s")
        kw["static_s"] = (t0, t1)
    if "max_gap_s" in data:
        kw["max_gap_s"] = _number(src, "max_gap_s", data["max_gap_s"], -1e-12, 10.0)
    if "acc_range_g" in data:
        kw["acc_range_g"] = _number(src, "acc_range_g", data["acc_range_g"], 0.5, 1000)
    if "gyr_range_dps" in data:
        kw["gyr_range_dps"] = _number(src, "gyr_range_dps", data["gyr_range_dps"], 10, 1e5)
    if "standing_angles_deg" in data:
        kw["standing_angles"] = _standing_angles(src, data["standing_angles_deg"])
    return ImuMapping(source=src, sensors=sensors, **kw)


def _standing_angles(src, spec) -> tuple:
    """``{hip: h, knee: k, ankle: a}`` [deg] (missing joints 0) → (h, k, a) [rad]."""
    f = "standing_angles_deg"
    if not isinstance(spec, dict):
        raise InputError(src, f, "expected {hip: deg, knee: deg, ankle: deg}")
    for k in spec:
        if k not in STANDING_JOINTS:
            raise InputError(src, f"{f}.{k}", "unknown joint (hip, knee, ankle)")
    lim = STANDING_MAX_DEG
    return tuple(float(np.radians(_number(src, f"{f}.{j}", spec.get(j, 0), -lim, lim)))
                 for j in STANDING_JOINTS)


def _read_opensense_xml(p: Path) -> ImuMapping:
    src = str(p)
    try:
        root = ET.parse(p).getroot()
    except ET.ParseError as e:
        raise InputError(src, None, f"not valid XML ({e})") from None
    sensors, aliases = {}, {}
    found = root.findall(".//ExperimentalSensor")
    if not found:
        raise InputError(src, "ExperimentalSensor", "no <ExperimentalSensor> entries")
    for el in found:
        dev = (el.get("name") or "").strip().lstrip("_")
        model = (el.findtext("name_in_model") or "").strip()
        m = re.match(r"^(pelvis|femur|tibia|calcn|torso)(?:_([rl]))?(?:_imu)?$", model.lower())
        if not dev or not m:
            raise InputError(src, f"ExperimentalSensor {el.get('name')}",
                             f"cannot tell the segment from name_in_model {model!r}")
        if m.group(1) == "torso":
            continue
        seg = _SEGMENT_NAMES[m.group(1)]
        side = None if seg == "pelvis" else _SIDE_NAMES.get(m.group(2) or "", None)
        if seg != "pelvis" and side is None:
            raise InputError(src, f"ExperimentalSensor {el.get('name')}",
                             f"no side (_r/_l) in name_in_model {model!r}")
        sensors[dev] = SensorPlacement(dev, seg, side)
        aliases[model] = dev
    _check_unique(src, sensors)
    return ImuMapping(source=src, sensors=sensors, aliases=aliases)
