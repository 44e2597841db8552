"""Exoskeleton geometry: attachments, muscles, designs, presets and their YAML files.

Conventions (``docs/model.md``): sagittal plane of the right leg, x anterior, z superior, origin at
the hip joint centre. Each segment has a local frame with its origin at its proximal joint (the
pelvis frame at the hip centre, untilted), local x anterior and local z superior in the standing
pose. An attachment is given by two numbers measured at the design's reference height:

============  =====================================  ======================================
segment       ``along`` [m]                          ``offset`` [m]
============  =====================================  ======================================
pelvis        height above the hip centre            anterior (+) / posterior (−)
thigh         distance below the hip centre          anterior (+) / posterior (−)
shank         distance below the knee centre         anterior (+) / posterior (−)
foot          distance toward the toes from the      height above the ankle centre
              ankle centre (heel: negative)          (sole, heel: negative)
============  =====================================  ======================================

so the local coordinates are pelvis (offset, along), thigh and shank (offset, −along), foot
(along, offset). Each coordinate either scales with body height (``"height"``: value·H/H_ref) or
stays fixed (``"fixed"``: an absolute cuff offset).

This module holds the values and the design-file schema only; what a design gives a wearer (path
and tendon lengths, designs as arrays: ``DesignBatch``) is computed in :mod:`exodesign.kinematics`.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Literal

import numpy as np
import yaml
from pydantic import BaseModel, ConfigDict, Field, ValidationError, field_validator, model_validator

from .anthropometry import PAPER_MEAN_HEIGHT_M
from .errors import DesignError, field_and_message
from .files import write_text

SEGMENTS = ("pelvis", "thigh", "shank", "foot")
JOINTS = ("hip", "knee", "ankle")
#: The six muscles in the source paper's numbering (1..6).
MUSCLE_NAMES = (
    "gluteus_maximus",
    "iliopsoas",
    "hamstring",
    "quadriceps",
    "gastrocnemius",
    "tibialis_anterior",
)
#: Joint index (0 hip, 1 knee, 2 ankle) spanned by each muscle [6].
MUSCLE_JOINT = np.array([0, 0, 1, 1, 2, 2])
#: (proximal, distal) segment of each joint.
JOINT_SEGMENTS = {"hip": ("pelvis", "thigh"), "knee": ("thigh", "shank"), "ankle": ("shank", "foot")}
SCALINGS = ("height", "fixed")
TENDON_MODES = ("standing", "fixed")
#: Largest |along| or |offset| of an attachment [m]: the longest segment of a 2.5 m tall wearer
#: is ≈ 0.6 m, so a larger value is a unit mistake.
MAX_ATTACHMENT_COORDINATE_M = 1.0


def _coordinate_problem(v: float) -> str | None:
    """Why an attachment coordinate ``v`` [m] is not plausible, or None."""
    if abs(v) > MAX_ATTACHMENT_COORDINATE_M:
        return (f"{v:g} m is more than {MAX_ATTACHMENT_COORDINATE_M:g} m from the joint (metres expected: "
                "centimetres or millimetres given?)")
    return None


def _tilt_problem(v: float) -> str | None:
    """Why a pelvic tilt ``v`` [rad] is not plausible, or None."""
    if not (math.isfinite(v) and abs(v) <= math.pi / 2):
        return f"{v!r} rad is beyond ±π/2 (radians expected: degrees given?)"
    return None


def muscle_segments(i: int) -> tuple[str, str]:
    """(proximal, distal) segment names of muscle ``i`` (0-based)."""
    return JOINT_SEGMENTS[JOINTS[MUSCLE_JOINT[i]]]


@dataclass(frozen=True)
class Attachment:
    """A point fixed on a segment (see the module docstring for ``along``/``offset``).

    Attributes
    ----------
    segment : {"pelvis", "thigh", "shank", "foot"}
    along : float [m] at the reference height
    offset : float [m] at the reference height
    along_scaling, offset_scaling : {"height", "fixed"}
    """

    segment: str
    along: float
    offset: float
    along_scaling: str = "height"
    offset_scaling: str = "height"

    def __post_init__(self):
        if self.segment not in SEGMENTS:
            raise DesignError("<design>", "segment", f"unknown segment {self.segment!r} (one of {', '.join(SEGMENTS)})")
        for name in ("along_scaling", "offset_scaling"):
            if getattr(self, name) not in SCALINGS:
                raise DesignError("<design>", name, f"{getattr(self, name)!r} is not one of {', '.join(SCALINGS)}")
        for name in ("along", "offset"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float, np.floating, np.integer)) and math.isfinite(v)):
                raise DesignError("<design>", name, f"must be a finite number [m], got {v!r}")
            if (problem := _coordinate_problem(v)) is not None:
                raise DesignError("<design>", name, problem)

    def local_parts(self) -> tuple[np.ndarray, np.ndarray]:
        """Local (x, z) split into the part that scales with H/H_ref and the fixed part [m]."""
        if self.segment == "pelvis":
            xz = ((self.offset, self.offset_scaling), (self.along, self.along_scaling))
        elif self.segment in ("thigh", "shank"):
            xz = ((self.offset, self.offset_scaling), (-self.along, self.along_scaling))
        elif self.segment == "foot":
            xz = ((self.along, self.along_scaling), (self.offset, self.offset_scaling))
        else:  # pragma: no cover - refused on construction
            raise DesignError("<design>", "segment", f"unknown segment {self.segment!r}")
        scaled = np.array([v if s == "height" else 0.0 for v, s in xz])
        fixed = np.array([v if s == "fixed" else 0.0 for v, s in xz])
        return scaled, fixed

    def local(self, height_ratio: float = 1.0) -> np.ndarray:
        """Local (x, z) [m] for a body height H = height_ratio·H_ref."""
        s, f = self.local_parts()
        return height_ratio * s + f


@dataclass(frozen=True)
class Muscle:
    """One McKibben muscle in series with an inextensible tendon.

    Attributes
    ----------
    name : str
    origin, insertion : Attachment
        On the proximal and distal segment of the spanned joint.
    rest_length : float [m]
        Muscle rest (nominal) length l0.
    diameter : float [m]
        Nominal inner diameter D0.
    tendon_length : float or None [m]
        l* of a fixed-tendon design; None: from the standing pose at the reference height
        (l* = L(0) − l0·(1 + ε0)).
    via : tuple of Attachment
        Via points in path order (proximal-segment points first), e.g. a patella-like point.
    size : str or None
        Catalogue size ("10mm", "20mm", "40mm") this muscle is taken from.
    standing_length_change : float
        ε0, the muscle's length change in the standing pose when tendons are set standing
        (``Design.tendon == "standing"``): l(0) = l0·(1 + ε0), so l* = L(0) − l0·(1 + ε0).
        0 (the paper's rule): the muscle rests when standing; > 0 pre-stretched.
    """

    name: str
    origin: Attachment
    insertion: Attachment
    rest_length: float
    diameter: float
    tendon_length: float | None = None
    via: tuple[Attachment, ...] = ()
    size: str | None = None
    standing_length_change: float = 0.0

    def __post_init__(self):
        where = f"muscles.{self.name}"
        for name, lo, hi in (("rest_length", 0.0, 2.0), ("diameter", 0.0, 0.2)):
            v = getattr(self, name)
            if not (math.isfinite(v) and lo < v < hi):
                raise DesignError("<design>", f"{where}.{name}", f"must be in ({lo:g}, {hi:g}) m, got {v!r}")
        if self.tendon_length is not None and not math.isfinite(self.tendon_length):
            raise DesignError("<design>", f"{where}.tendon_length", f"must be finite [m], got {self.tendon_length!r}")
        if not (math.isfinite(self.standing_length_change) and abs(self.standing_length_change) < 0.5):
            raise DesignError("<design>", f"{where}.standing_length_change",
                              f"must be a fraction in (-0.5, 0.5), got {self.standing_length_change!r}")

    @property
    def points(self) -> tuple[Attachment, ...]:
        """All path points in order: origin, via points, insertion."""
        return (self.origin, *self.via, self.insertion)


@dataclass(frozen=True)
class Design:
    """An exoskeleton design: six muscles, the pelvic tilt and how tendons are set.

    Attributes
    ----------
    muscles : tuple of 6 Muscle, in the paper's order (``MUSCLE_NAMES``)
    pelvic_tilt : float [rad]
        Anterior pelvic inclination αp.
    reference_height : float [m]
        Body height at which attachment coordinates, rest and tendon lengths are given.
    tendon : {"standing", "fixed"}
        ``"standing"``: every wearer's tendons are set in the standing pose so that each muscle
        has its ``standing_length_change`` ε0 there (l* = L_subject(0) − l0·(1 + ε0); ε0 = 0 is
        the paper's rule, the muscle at rest); ``"fixed"``: one tendon length per muscle
        for every wearer (``Muscle.tendon_length`` or, if None, the value the standing rule
        gives at the reference height, ε0 included). The lengths a wearer gets:
        :func:`exodesign.kinematics.design_tendon_lengths`.
    """

    muscles: tuple[Muscle, ...]
    pelvic_tilt: float
    reference_height: float = PAPER_MEAN_HEIGHT_M
    tendon: str = "standing"
    name: str = "design"
    description: str = ""

    def __post_init__(self):
        if tuple(m.name for m in self.muscles) != MUSCLE_NAMES:
            raise DesignError("<design>", "muscles", f"need the six muscles {MUSCLE_NAMES} in this order")
        for i, m in enumerate(self.muscles):
            prox, dist = muscle_segments(i)
            if m.origin.segment != prox:
                raise DesignError("<design>", f"muscles.{m.name}.origin", f"must be on the {prox}, not the {m.origin.segment}")
            if m.insertion.segment != dist:
                raise DesignError("<design>", f"muscles.{m.name}.insertion",
                                  f"must be on the {dist}, not the {m.insertion.segment}")
            segs = [p.segment for p in m.via]
            if any(g not in (prox, dist) for g in segs) or segs != sorted(segs, key=lambda g: g != prox):
                raise DesignError("<design>", f"muscles.{m.name}.via",
                                  f"via points must lie on the {prox} (first) or the {dist} (after)")
        if (problem := _tilt_problem(self.pelvic_tilt)) is not None:
            raise DesignError("<design>", "pelvic_tilt", problem)
        if not (math.isfinite(self.reference_height) and 0.5 < self.reference_height < 2.5):
            raise DesignError("<design>", "reference_height", f"{self.reference_height!r} m: metres expected, 0.5–2.5 "
                                                              "(centimetres given?)")
        if self.tendon not in TENDON_MODES:
            raise DesignError("<design>", "tendon", f"{self.tendon!r} is not one of {', '.join(TENDON_MODES)}")

    @property
    def rest_lengths(self) -> np.ndarray:
        """Rest lengths l0 [6] m."""
        return np.array([m.rest_length for m in self.muscles])

    @property
    def standing_length_changes(self) -> np.ndarray:
        """ε0 [6] (fractions)."""
        return np.array([m.standing_length_change for m in self.muscles])

    @property
    def diameters(self) -> np.ndarray:
        """Diameters D0 [6] m."""
        return np.array([m.diameter for m in self.muscles])

    def muscle(self, name: str) -> Muscle:
        return self.muscles[MUSCLE_NAMES.index(name)]

    # ---- files -------------------------------------------------------------------------------
    def to_dict(self) -> dict:
        """Plain dict in the design-file layout (SI units, named keys)."""
        def att(a: Attachment) -> dict:
            return {"segment": a.segment, "along_m": float(a.along), "offset_m": float(a.offset),
                    "along_scaling": a.along_scaling, "offset_scaling": a.offset_scaling}

        muscles = {}
        for m in self.muscles:
            d: dict[str, object] = {"origin": att(m.origin)}
            if m.via:
                d["via"] = [att(v) for v in m.via]
            d["insertion"] = att(m.insertion)
            d["rest_length_m"] = float(m.rest_length)
            d["tendon_length_m"] = None if m.tendon_length is None else float(m.tendon_length)
            d["diameter_m"] = float(m.diameter)
            if m.size is not None:
                d["size"] = m.size
            d["standing_length_change"] = float(m.standing_length_change)
            muscles[m.name] = d
        return {
            "format": "exodesign-design/1",
            "name": self.name,
            "description": self.description,
            "reference_height_m": float(self.reference_height),
            "pelvic_tilt_rad": float(self.pelvic_tilt),
            "tendon": self.tendon,
            "muscles": muscles,
        }

    def to_yaml(self, path=None) -> str:
        """YAML text of the design; written atomically to ``path`` if given."""
        text = (f"# exodesign design file; lengths in metres, angles in radians "
                f"(pelvic tilt = {math.degrees(self.pelvic_tilt):.6g} deg)\n")
        text += yaml.safe_dump(self.to_dict(), sort_keys=False, default_flow_style=None, width=100)
        if path is not None:
            write_text(Path(path), text)
        return text

    @classmethod
    def from_dict(cls, data: dict, source: str = "<design>") -> "Design":
        """Build from a design-file dict; errors name ``source`` and the field path."""
        try:
            f = DesignFile.model_validate(data)
        except ValidationError as e:
            raise DesignError(source, *field_and_message(e.errors()[0])) from None
        try:
            return f.to_design()
        except DesignError as e:                 # the checks Design makes on every construction
            raise DesignError(source, e.field, e.problem) from None

    @classmethod
    def from_yaml(cls, path) -> "Design":
        """Load a design YAML file (safe loader)."""
        from .errors import InputError
        from .yamlio import load_yaml

        path = Path(path)
        try:
            data = load_yaml(path, "design file")
        except InputError as e:
            raise DesignError(e.source, e.field, e.problem) from None
        if not isinstance(data, dict):
            raise DesignError(str(path), None, "expected a mapping at the top level")
        return cls.from_dict(data, source=str(path))


# ---- file schema (pydantic): validation with field paths ---------------------------------------
class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)


class AttachmentFile(_Strict):
    segment: Literal["pelvis", "thigh", "shank", "foot"]
    along_m: float = Field(allow_inf_nan=False)
    offset_m: float = Field(allow_inf_nan=False)
    along_scaling: Literal["height", "fixed"] = "height"
    offset_scaling: Literal["height", "fixed"] = "height"

    @field_validator("along_m", "offset_m")
    @classmethod
    def _within_a_metre(cls, v):
        if (problem := _coordinate_problem(v)) is not None:
            raise ValueError(problem)
        return v

    def to_attachment(self) -> Attachment:
        return Attachment(self.segment, self.along_m, self.offset_m, self.along_scaling, self.offset_scaling)


class MuscleFile(_Strict):
    origin: AttachmentFile
    via: list[AttachmentFile] = []
    insertion: AttachmentFile
    rest_length_m: float = Field(gt=0, lt=2.0, allow_inf_nan=False)
    tendon_length_m: float | None = Field(default=None, ge=0, lt=2.0, allow_inf_nan=False)
    diameter_m: float = Field(gt=0, lt=0.2, allow_inf_nan=False)
    size: Literal["10mm", "20mm", "40mm"] | None = None
    standing_length_change: float = Field(default=0.0, gt=-0.5, lt=0.5, allow_inf_nan=False)


class DesignFile(_Strict):
    format: Literal["exodesign-design/1"] = "exodesign-design/1"
    name: str = "design"
    description: str = ""
    reference_height_m: float = Field(default=PAPER_MEAN_HEIGHT_M, gt=0.5, lt=2.5, allow_inf_nan=False)
    pelvic_tilt_rad: float | None = Field(default=None, allow_inf_nan=False)
    pelvic_tilt_deg: float | None = Field(default=None, ge=-90, le=90, allow_inf_nan=False)
    tendon: Literal["standing", "fixed"] = "standing"
    muscles: dict[str, MuscleFile]

    @field_validator("muscles")
    @classmethod
    def _six(cls, v):
        missing = [n for n in MUSCLE_NAMES if n not in v]
        extra = [n for n in v if n not in MUSCLE_NAMES]
        if missing or extra:
            raise ValueError(f"need exactly the muscles {', '.join(MUSCLE_NAMES)}"
                             + (f"; missing {', '.join(missing)}" if missing else "")
                             + (f"; unknown {', '.join(extra)}" if extra else ""))
        return v                # segments and via order: checked by Design itself

    @field_validator("pelvic_tilt_rad")
    @classmethod
    def _radians(cls, v):
        if v is not None and (problem := _tilt_problem(v)) is not None:
            raise ValueError(problem + "; use pelvic_tilt_deg for degrees")
        return v

    @model_validator(mode="after")
    def _tilt(self):
        if (self.pelvic_tilt_rad is None) == (self.pelvic_tilt_deg is None):
            raise ValueError("pelvic_tilt_rad: give exactly one of pelvic_tilt_rad, pelvic_tilt_deg")
        return self

    def to_design(self) -> Design:
        if self.pelvic_tilt_rad is not None:
            tilt = self.pelvic_tilt_rad
        else:
            assert self.pelvic_tilt_deg is not None     # _tilt: exactly one of the two is given
            tilt = math.radians(self.pelvic_tilt_deg)
        muscles = tuple(
            Muscle(
                name=n,
                origin=self.muscles[n].origin.to_attachment(),
                insertion=self.muscles[n].insertion.to_attachment(),
                rest_length=self.muscles[n].rest_length_m,
                diameter=self.muscles[n].diameter_m,
                tendon_length=self.muscles[n].tendon_length_m,
                via=tuple(v.to_attachment() for v in self.muscles[n].via),
                size=self.muscles[n].size,
                standing_length_change=self.muscles[n].standing_length_change,
            )
            for n in MUSCLE_NAMES
        )
        return Design(muscles=muscles, pelvic_tilt=tilt, reference_height=self.reference_height_m,
                      tendon=self.tendon, name=self.name, description=self.description)
