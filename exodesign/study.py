"""Study files: what an optimization searches, under which limits, for which objectives.

A study is a YAML file (safe-loaded) validated by the pydantic models below; every error names the
file and the field path (``optimizer.population_size``) in one line. ``study_json_schema()``
exports the JSON Schema for editors (``exodesign validate --schema``).

Units are in the field names: ``_m`` metres, ``_s`` seconds, ``_pa`` pascal, ``_nm`` N·m,
``_nm_per_kg`` N·m per kg of body mass, ``_percent`` percent of the gait cycle.
"""
from __future__ import annotations

import json
from pathlib import Path
from typing import Annotated, Literal

from pydantic import AfterValidator, BaseModel, ConfigDict, Field, ValidationError, field_validator, model_validator

from .errors import InputError, field_and_message
from .gait.population import CYCLE_DURATION_S_RANGE, MASS_KG_RANGE, SPEED_MPS_RANGE
from .geometry import MUSCLE_NAMES

StudyError = InputError

ACTIONS = ("hip_extension", "hip_flexion", "knee_flexion", "knee_extension",
           "ankle_plantar_flexion", "ankle_dorsiflexion")
#: Muscle (0-based) that produces each action.
ACTION_MUSCLE = {a: i for i, a in enumerate(ACTIONS)}
#: Objectives that need an ``assistance`` block.
ASSIST_OBJECTIVES = ("air_per_stride", "valve_conductance", "assistance_error")


def _no_nul(value):
    """A path (or storage URL) holding a NUL byte names no file: refused, naming the field."""
    if isinstance(value, str) and "\x00" in value:
        raise ValueError("holds a NUL byte (\\0): no file name can hold one")
    return value


#: A file or folder path (or a storage URL) of a study file: text without NUL bytes.
PathText = Annotated[str, AfterValidator(_no_nul)]
#: A seed: numpy's generators take no negative seed.
Seed = Annotated[int, Field(ge=0)]


def _takes_bool(annotation) -> bool:
    import typing

    return annotation is bool or any(_takes_bool(a) for a in typing.get_args(annotation))


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)

    @model_validator(mode="before")
    @classmethod
    def _no_true_for_a_number(cls, data):
        """``trials: true`` is not 1 trial: a YAML boolean where a number belongs is an error."""
        if isinstance(data, dict):
            for name, f in cls.model_fields.items():
                v = data.get(name)
                items = v if isinstance(v, (list, tuple)) else [v]
                if any(isinstance(x, bool) for x in items) and not _takes_bool(f.annotation):
                    raise ValueError(f"{name}: expected a number or text, got {v!r} (a YAML boolean)")
        return data


class Resample(_Strict):
    """Resample the population over a normal height distribution (subjects drawn with replacement,
    each rescaled to a drawn height: angles kept, segment lengths and attachments scale)."""

    n: int = Field(gt=0, le=100_000)
    height_mean_m: float = Field(gt=0.5, lt=2.5)
    height_sd_m: float = Field(ge=0, lt=0.5)
    seed: Seed = 0


class GaitFile(_Strict):
    """A subject's own gait file(s) (CSV from ``exodesign imu``, OpenSim .mot/.sto)."""

    paths: list[PathText] = Field(min_length=1, description="files of one subject (relative to the study file)")
    gait: Literal["walking", "running"]
    height_m: float = Field(gt=0.5, lt=2.5)
    mass_kg: float | None = Field(default=None, gt=MASS_KG_RANGE[0], lt=MASS_KG_RANGE[1])
    subject_id: str | None = None
    knee_sign: Literal["flexion_positive", "flexion_negative"] | None = None
    model: Literal["gait2392", "gait2354", "hamner", "rajagopal"] | None = None
    duration_s: float | None = Field(default=None, gt=CYCLE_DURATION_S_RANGE[0], lt=CYCLE_DURATION_S_RANGE[1],
                                     description="cycle duration [s] of phase-normalised files")
    speed_mps: float | None = Field(default=None, gt=SPEED_MPS_RANGE[0], lt=SPEED_MPS_RANGE[1])
    grf: PathText | None = Field(default=None, description="OpenSim .mot of ground reaction forces (relative to the "
                                                      "study file): time-based files are cut at its heel strikes")
    grf_column: str | None = Field(default=None, description="vertical-force column of the grf file; null: found by "
                                                             "side (R_/L_ground_force_vy, ground_force_r/l_vy, "
                                                             "ground_force_vy / 1_ground_force_vy)")
    side: Literal["R", "L", "both"] = Field(default="R", description="leg of the files; both: the cycles of both legs "
                                                                     "averaged per wearer (.mot/.sto)")
    events_s: Annotated[list[float], Field(min_length=2)] | Literal["kinematics"] | None = Field(
        default=None, description="heel-strike times [s] that cut time-based files into cycles, or kinematics: found "
                                  "from the knee's extension after each swing peak")
    lowpass_hz: Annotated[float, Field(ge=0, lt=1000)] | Literal["none"] | None = Field(
        default=None, description="low-pass cut-off [Hz] of time-based angles (zero-lag 4th-order "
                                  "Butterworth); null: 6 walking, 10 running; none or 0: off")
    shape_check: bool = Field(default=True, description="compare each joint's cycle with the shipped population's "
                                                        "(inverted signs, swapped columns); false for unusual gait")
    moments: list[PathText | None] | None = Field(
        default=None, description="inverse-dynamics file of each path (OpenSim .sto in N·m, or CSV; null where none), "
                                  "relative to the study file; N·m needs mass_kg")
    moment_units: Literal["N*m", "N*m/kg"] | None = Field(default=None, description="unit of CSV moment files whose "
                                                                                    "header does not say")

    @field_validator("events_s", mode="before")
    @classmethod
    def _events(cls, v):
        if isinstance(v, str) and v != "kinematics":
            raise ValueError(f"{v!r}: give heel-strike times [s] (a list) or kinematics")
        if isinstance(v, list) and len(v) < 2:
            raise ValueError(f"{len(v)} heel-strike time(s): give at least two [s]")
        return v

    @field_validator("lowpass_hz", mode="before")
    @classmethod
    def _lowpass(cls, v):
        if isinstance(v, str) and v != "none":
            raise ValueError(f"{v!r}: give a cut-off [Hz], none or 0 (off)")
        if isinstance(v, (int, float)) and not isinstance(v, bool) and not (0 <= v < 1000):
            raise ValueError(f"cut-off {v:g} Hz: give 0 (off) to 1000 Hz")
        return v

    @field_validator("mass_kg")
    @classmethod
    def _bmi(cls, v, info):
        from .gait.intake import BMI_RANGE

        h = info.data.get("height_m")
        if v is not None and h is not None:
            bmi = v / h ** 2
            if not (BMI_RANGE[0] < bmi < BMI_RANGE[1]):
                raise ValueError(f"{v:g} kg at {h:g} m is a body-mass index of {bmi:.1f} kg/m² "
                                 f"(plausible {BMI_RANGE[0]:g}-{BMI_RANGE[1]:g})")
        return v


class PopulationSpec(_Strict):
    name: Literal["default", "all", "wbds", "lencioni", "fukuchi", "none"] = Field(
        default="default", description="shipped population, or none (only `files`)")
    files: list[GaitFile] = Field(default=[], description="subjects of your own, added to the population")
    subjects: list[str] | None = Field(default=None, description="subject id patterns (fnmatch)")
    adults_only: bool = True
    height_range_m: tuple[float, float] | None = None
    resample: Resample | None = None

    @field_validator("height_range_m")
    @classmethod
    def _range(cls, v):
        if v is not None and not (0.5 < v[0] < v[1] < 2.5):
            raise ValueError("need 0.5 < low < high < 2.5 (metres)")
        return v


class GaitSpec(_Strict):
    duration_s: float | None = Field(default=None, gt=CYCLE_DURATION_S_RANGE[0], lt=CYCLE_DURATION_S_RANGE[1],
                                     description="override every cycle's duration [s]; null: from the data")


class Variable(_Strict):
    """Attachment coordinates that move: every combination of muscles × points × coordinates."""

    muscles: list[str] | Literal["all"] = "all"
    points: list[Literal["origin", "insertion", "via"]] = ["origin", "insertion"]
    coordinates: list[Literal["along", "offset"]] = ["along", "offset"]
    delta_m: tuple[float, float] = Field(description="range relative to the base design [m]")
    step_m: float | None = Field(default=None, gt=0, lt=0.5,
                                 description="search a grid of this spacing [m] instead of a continuum")

    @field_validator("muscles")
    @classmethod
    def _muscles(cls, v):
        if v != "all":
            bad = [m for m in v if m not in MUSCLE_NAMES]
            if bad:
                raise ValueError(f"unknown muscle {bad[0]!r}; known: {', '.join(MUSCLE_NAMES)}")
            if not v:
                raise ValueError("empty list")
        return v

    @field_validator("delta_m")
    @classmethod
    def _delta(cls, v):
        if not (-0.5 <= v[0] < v[1] <= 0.5):
            raise ValueError("need -0.5 <= low < high <= 0.5 (metres)")
        return v


def _sizes_default() -> dict[str, list[Literal["10mm", "20mm", "40mm"]]]:
    return {"all": ["20mm"]}


#: The shortest tendon l* [m] a build can have: the two end fittings between a McKibben muscle's
#: ends and its attachment points, 25 mm each (a press-fitted end cap with its connection thread;
#: public estimates 22–28 mm per end, 22.75 mm for a 20 mm muscle: docs/optimize.md, Tendons).
#: The default lower bound of ``design_space.tendon_length_m``; a muscle attached directly (no end
#: fittings between it and its attachment points) is ``[0.0, …]``.
MIN_TENDON_M = 0.05


class DesignSpace(_Strict):
    base: PathText = Field(default="paper", description="preset name or a design YAML path (relative to the study)")
    variables: list[Variable] = Field(min_length=1)
    symmetry: Literal["none", "antagonist"] = "none"
    min_abs_offset_m: float = Field(default=0.02, ge=0, lt=0.3,
                                    description="cuffs sit on the skin: |offset| of every moving pelvis, thigh "
                                                "and shank point ≥ this (thigh and shank points also stay below "
                                                "their proximal joint: along ≥ 0)")
    tendon: Literal["standing", "per_subject", "shared"] = Field(
        default="standing",
        description="standing: each wearer's tendons set in the standing pose, one standing length change per "
                    "muscle (exported designs reproduce it exactly); shared: one tendon length for every wearer; per_subject: the "
                    "LP's best tendon per wearer")
    sizing: Literal["closed_form", "cvxpy"] = Field(
        default="closed_form",
        description="how rest and tendon lengths are sized: the closed form (fast) or the same LP in cvxpy "
                    "(the general reference path; about 10 ms per muscle and design)")
    rest_length_m: tuple[float, float] = (0.05, 0.60)
    tendon_length_m: tuple[float, float] = Field(
        default=(MIN_TENDON_M, 0.40),
        description="bounds on every wearer's tendon l* [m] (all that lies between the muscle's ends and its "
                    "attachment points); the default lower bound is two McKibben end fittings, 0.05 m "
                    "(docs/optimize.md, Tendons); 0 allows a muscle attached directly")
    sizes: dict[str, list[Literal["10mm", "20mm", "40mm"]]] = Field(
        default_factory=_sizes_default,
        description="catalogue sizes each muscle may take ('all' or muscle names); more than one is searched")

    @field_validator("rest_length_m", "tendon_length_m")
    @classmethod
    def _bounds(cls, v):
        if not (0.0 <= v[0] < v[1] <= 2.0):
            raise ValueError("need 0 <= low < high <= 2 (metres)")
        return v

    @field_validator("sizes")
    @classmethod
    def _sizes(cls, v):
        for k, lst in v.items():
            if k != "all" and k not in MUSCLE_NAMES:
                raise ValueError(f"unknown muscle {k!r}")
            if not lst:
                raise ValueError(f"{k}: empty list")
        return v


class Limits(_Strict):
    """McKibben limits; null: the catalogue value of each muscle's size."""

    max_contraction: float | None = Field(default=None, gt=0, lt=0.5)
    max_stretch: float | None = Field(default=None, ge=0, lt=0.2)
    max_pressure_pa: float | None = Field(default=None, gt=0, le=1.0e6)
    min_moment_arm_m: float = Field(default=0.002, ge=0, lt=0.2,
                                    description="every muscle keeps at least this moment arm in its own sense")


class Margins(_Strict):
    """Safety margins a build needs beyond the McKibben limits and the assistance asked for.

    The sizing LP sizes every muscle to ``limit − margin`` (contraction and stretch, in percentage
    points of rest length), and every torque requirement is multiplied by ``torque_safety_factor``.
    Defaults (``docs/optimize.md``): 3 points of contraction (a 20 mm muscle sized to 22 % of its
    25 % stroke) and 2.5 points of stretch (1.5 % of 4 %): on a 0.3 m muscle that is 9 and 7.5 mm
    of length for attachment errors of ±10 mm, measured to keep the default study's limits in ≥ 95 %
    of its fit draws; 1.25 on torque covers the scatter of the fitted force law (Martens & Boblan
    report fit errors up to 4.4 %) and the pressure drop of a real valve and hose.
    """

    contraction_points: float = Field(default=3.0, ge=0, lt=50,
                                      description="contraction margin [percentage points of rest length]")
    stretch_points: float = Field(default=2.5, ge=0, lt=20,
                                  description="stretch margin [percentage points of rest length]")
    torque_safety_factor: float = Field(default=1.25, ge=1.0, le=10.0,
                                        description="every torque requirement is multiplied by this [-]")


class Robustness(_Strict):
    """Fit tolerance: every design is evaluated on the same scrambled Sobol draws of fitting errors.

    Each draw displaces attachment points (``along``/``offset``, uniform within ±attachment_mm,
    each point on its own or every point of a segment together), tilts the pelvis (uniform within
    ±pelvic_tilt_deg) and scales thigh and shank lengths around the height model (normal, SD
    ``segment_scale_sd``; default from the 42 WBDS adults' measured leg lengths,
    ``docs/optimize.md``). Constraint ``robust.fit``: every wearer keeps every McKibben limit (no
    margin) in at least ``share`` of the draws (``share: 1`` — the worst draw).
    """

    draws: int = Field(default=64, ge=1, le=4096, description="number of Sobol draws (a power of 2 is balanced)")
    attachment_mm: float = Field(default=10.0, ge=0, le=50, description="attachment error, uniform ±this [mm]")
    attachment_mode: Literal["per_point", "per_cuff"] = Field(
        default="per_point", description="per_point: each point moves on its own; per_cuff: every point of a "
                                         "segment moves together")
    pelvic_tilt_deg: float = Field(default=3.0, ge=0, le=30, description="pelvic tilt error, uniform ±this [deg]")
    segment_scale_sd: float = Field(default=0.03, ge=0, le=0.2,
                                    description="SD of thigh and shank length around the height model [fraction]")
    tendon: Literal["refit", "keep"] = Field(
        default="refit", description="refit: standing-set tendons are set again on the displaced fit (as at "
                                     "each donning); keep: tendons stay as set on the nominal geometry")
    share: float = Field(default=0.95, gt=0, le=1, description="share of draws each wearer must fit in [-]")
    seed: Seed | None = Field(default=None, description="seed of the draws; null: optimizer.seed")


class Holdout(_Strict):
    """Wearers the search never sees: a seeded share of the population, stratified by dataset and
    height, on which every Pareto design is checked afterwards."""

    share: float = Field(default=0.2, ge=0, lt=1, description="share of each dataset's wearers held out [-]")
    seed: Seed | None = Field(default=None, description="seed of the split; null: optimizer.seed")


class TorqueRequirement(_Strict):
    action: Literal["hip_extension", "hip_flexion", "knee_flexion", "knee_extension",
                    "ankle_plantar_flexion", "ankle_dorsiflexion"]
    gait: Literal["walking", "running"]
    phase_percent: tuple[float, float] = (0.0, 100.0)
    torque_nm: float | None = Field(default=None, ge=0, le=2000.0, allow_inf_nan=False,
                                    description="[N·m]; a human joint moment stays far below 2000")
    torque_nm_per_kg: float | None = Field(default=None, ge=0, le=20.0, allow_inf_nan=False,
                                           description="[N·m/kg]; peak biological moments are 1–4 N·m/kg")

    @model_validator(mode="after")
    def _one(self):
        if (self.torque_nm is None) == (self.torque_nm_per_kg is None):
            raise ValueError("give exactly one of torque_nm, torque_nm_per_kg")
        lo, hi = self.phase_percent
        if not (0.0 <= lo < hi <= 100.0):
            raise ValueError("phase_percent needs 0 <= start < end <= 100")
        return self


class AssistanceWindow(_Strict):
    """``fraction`` of the wearer's biological moment of one action over a phase window."""

    action: Literal["hip_extension", "hip_flexion", "knee_flexion", "knee_extension",
                    "ankle_plantar_flexion", "ankle_dorsiflexion"]
    gait: Literal["walking", "running"]
    fraction: float = Field(gt=0, le=2.0, allow_inf_nan=False,
                            description="share of the biological moment in the action's sense [-]")
    phase_percent: tuple[float, float] = Field(
        default=(0.0, 100.0), description="window [% of the cycle from heel strike]; start > end wraps through "
                                          "heel strike")

    @model_validator(mode="after")
    def _window(self):
        lo, hi = self.phase_percent
        if not (0.0 <= lo <= 100.0 and 0.0 <= hi <= 100.0) or lo == hi:
            raise ValueError("phase_percent needs two different values in 0…100")
        return self


class Assistance(_Strict):
    """The joint moments the exoskeleton is asked to deliver, and how its air is supplied.

    Moments asked: every window's share of the biological (inverse-dynamics) moment, plus an
    optional table of N·m/kg over the cycle per gait (CSV: ``phase_percent`` and any of
    ``hip_nm_per_kg``, ``knee_nm_per_kg``, ``ankle_nm_per_kg``; internal moments, + flexor /
    dorsiflexor). Each pair's agonist takes the pressure that delivers them through the
    catalogue force law, the antagonist stays at ``min_pressure_bar`` (``docs/pneumatics.md``).
    Constraints: ``assist.pressure`` (every asked sample within the size's maximum pressure,
    when ``max_pressure``), ``assist.reached`` (each wearer's share of the asked moment delivered
    ≥ ``min_reached``), ``assist.valve`` (the profiles can be followed through a valve of
    ``valve_conductance``: fill and exhaust in the time the profile allows).
    """

    windows: list[AssistanceWindow] = Field(default=[], description="shares of the biological moment")
    tables: dict[Literal["walking", "running"], PathText] = Field(
        default={}, description="per gait: CSV of N·m/kg over the cycle (relative to the study file), added to "
                                "the windows")
    min_pressure_bar: float = Field(default=0.2, ge=0, lt=10, description="pre-pressure of the opposing muscle "
                                                                          "[bar gauge]")
    supply_pressure_bar: float = Field(default=7.0, gt=0, le=20, description="regulated supply [bar gauge]")
    valve_critical_ratio: float = Field(default=0.3, gt=0, lt=1, description="ISO 6358-1 b of the valves [-]")
    max_pressure: bool = Field(default=True, description="constraint assist.pressure: no asked sample needs more "
                                                         "than the size's maximum")
    min_reached: float | None = Field(default=None, gt=0, le=1, description="constraint assist.reached: share of "
                                                                              "the asked moment each wearer gets [-]")
    valve_conductance: float | None = Field(
        default=None, gt=0, le=1000, description="constraint assist.valve: sonic conductance C of the valve you "
                                                 "use [dm³/(s·bar)]")
    bottle_volume_l: float = Field(default=1.1, gt=0, le=100, description="report: bottle water volume [L]")
    bottle_pressure_bar: float = Field(default=200.0, gt=0, le=400, description="report: bottle fill [bar gauge]")
    compressor_efficiency: float = Field(default=0.5, gt=0, le=1,
                                         description="report: compressor shaft power = adiabatic power / this [-]")
    compressor_power_w: float | None = Field(default=None, gt=0, le=100_000,
                                             description="report: shaft power of your compressor [W]: the share of "
                                                         "each wearer's consumption it keeps up with")

    @model_validator(mode="after")
    def _something(self):
        if not self.windows and not self.tables:
            raise ValueError("give windows, tables or both")
        if self.min_pressure_bar >= self.supply_pressure_bar:
            raise ValueError("min_pressure_bar must be below supply_pressure_bar")
        if self.bottle_pressure_bar <= self.supply_pressure_bar:
            raise ValueError("bottle_pressure_bar must be above supply_pressure_bar")
        return self

    @property
    def gaits(self) -> tuple:
        """The gaits something is asked in, in ``("walking", "running")`` order."""
        asked = {w.gait for w in self.windows} | set(self.tables)
        return tuple(g for g in ("walking", "running") if g in asked)


class Optimizer(_Strict):
    algorithm: Literal["nsga2", "nsga3", "tpe", "random"] = "nsga2"
    population_size: int = Field(default=100, ge=4, le=100_000)
    trials: int | None = Field(default=2000, gt=0, le=10_000_000)
    time_budget_s: float | None = Field(default=None, gt=0)
    seed: Seed = 0
    deterministic: bool = Field(
        default=False, description="generation-synchronous search: the same seed gives the same trials for any "
                                   "number of workers (and after a resume); workers wait for each other once per "
                                   "generation")
    operators: Literal["exodesign", "optuna"] = Field(
        default="exodesign", description="nsga2's variation: exodesign — the base design in the first generation, "
                                         "SBX and polynomial mutation within each muscle's coordinates, a muscle taken "
                                         "whole from the parent that keeps its constraints, violations over their "
                                         "scales; optuna — optuna's NSGAIISampler, trial for trial")
    polish: Literal["none", "recommended", "front"] = Field(
        default="none", description="polish the recommended design, or every design of the 'both' Pareto set, "
                                    "with scipy (COBYLA, ε-constraint) after the search")
    polish_evaluations: int = Field(default=300, ge=10, le=100_000,
                                    description="COBYLA evaluations per objective and design")

    @model_validator(mode="after")
    def _budget(self):
        if self.trials is None and self.time_budget_s is None:
            raise ValueError("give trials, time_budget_s or both")
        return self


def _gaits_default() -> dict[Literal["walking", "running"], GaitSpec]:
    return {"walking": GaitSpec(), "running": GaitSpec()}


class Study(_Strict):
    format: Literal["exodesign-study/1"] = "exodesign-study/1"
    name: str = Field(pattern=r"^[A-Za-z0-9_.-]{1,64}$")
    description: str = ""
    population: PopulationSpec = PopulationSpec()
    gaits: dict[Literal["walking", "running"], GaitSpec] = Field(
        default_factory=_gaits_default, min_length=1)
    design_space: DesignSpace
    limits: Limits = Limits()
    margins: Margins = Margins()
    robustness: Robustness | None = Field(default=None, description="fit tolerance draws; null: none")
    holdout: Holdout | None = Field(default=None, description="held-out wearers; null: none")
    requirements: list[TorqueRequirement] = []
    assistance: Assistance | None = Field(default=None, description="moments asked of the exoskeleton, pressures "
                                                                    "and air; null: none")
    objectives: list[Literal["walking_velocity", "running_velocity", "volume", "torque_margin",
                             "air_per_stride", "valve_conductance", "assistance_error"]] = Field(
        default=["walking_velocity", "running_velocity"], min_length=1)
    optimizer: Optimizer = Optimizer()
    storage: PathText | None = Field(default=None, description="optuna storage URL; null: journal file in the run "
                                                               "folder")
    output: PathText | None = Field(default=None, description="run folder (relative to the study file); null: "
                                                              "runs/<name>")

    @model_validator(mode="after")
    def _consistent(self):
        for obj in self.objectives:
            if obj.endswith("_velocity") and obj.split("_")[0] not in self.gaits:
                raise ValueError(f"objectives: {obj} needs gaits.{obj.split('_')[0]}")
        if "torque_margin" in self.objectives and not self.requirements:
            raise ValueError("objectives: torque_margin needs at least one requirement")
        if len(set(self.objectives)) != len(self.objectives):
            raise ValueError("objectives: an objective repeats")
        for obj in self.objectives:
            if obj in ASSIST_OBJECTIVES and self.assistance is None:
                raise ValueError(f"objectives: {obj} needs an assistance block")
        if self.assistance is not None:
            for i, w in enumerate(self.assistance.windows):
                if w.gait not in self.gaits:
                    raise ValueError(f"assistance.windows.{i}: gait {w.gait} is not in gaits")
            for g in self.assistance.tables:
                if g not in self.gaits:
                    raise ValueError(f"assistance.tables.{g}: gait {g} is not in gaits")
        for i, r in enumerate(self.requirements):
            if r.gait not in self.gaits:
                raise ValueError(f"requirements.{i}: gait {r.gait} is not in gaits")
        if self.optimizer.algorithm == "nsga3" and len(self.objectives) < 2:
            raise ValueError("optimizer.algorithm: nsga3 needs at least two objectives")
        return self


def load_study(path) -> tuple[Study, Path]:
    """Read and validate a study file; returns (study, its folder for relative paths).

    Bounded, safe and strict reading (:mod:`exodesign.yamlio`: regular files only, a size limit,
    duplicate keys refused)."""
    from .yamlio import load_yaml

    path = Path(path)
    data = load_yaml(path, "study file")
    if not isinstance(data, dict):
        raise StudyError(str(path), None, "expected a mapping at the top level")
    return study_from_dict(data, str(path)), path.parent


def load_assistance(path) -> tuple[Assistance, Path]:
    """The ``assistance`` block of a study file, or of a YAML file holding only that mapping;
    returns (block, its folder for relative table paths). Errors name the file and field."""
    from .yamlio import load_yaml

    path = Path(path)
    data = load_yaml(path, "assistance file")
    if not isinstance(data, dict):
        raise StudyError(str(path), None, "expected a mapping at the top level")
    prefix = ""
    if "assistance" not in data and ("format" in data or "design_space" in data):
        raise StudyError(str(path), "assistance", "the study has no assistance block")
    if "assistance" in data:
        data, prefix = data["assistance"], "assistance."
        if data is None:
            raise StudyError(str(path), "assistance", "the study has no assistance block (null)")
        if not isinstance(data, dict):
            raise StudyError(str(path), "assistance", "expected a mapping")
    try:
        return Assistance.model_validate(data), path.parent
    except ValidationError as e:
        field, msg = field_and_message(e.errors()[0])
        raise StudyError(str(path), (prefix + field) if field else prefix.rstrip(".") or None, msg) from None


def study_from_dict(data: dict, source: str = "<study>") -> Study:
    """Validate a study dict; errors name ``source`` and the field path."""
    try:
        return Study.model_validate(data)
    except ValidationError as e:
        raise StudyError(source, *field_and_message(e.errors()[0])) from None


def study_json_schema() -> dict:
    """JSON Schema of the study file (for editors)."""
    schema = Study.model_json_schema()
    schema["$schema"] = "https://json-schema.org/draft/2020-12/schema"
    schema["title"] = "exodesign study"
    return schema


def write_json_schema(path) -> None:
    Path(path).write_text(json.dumps(study_json_schema(), indent=2) + "\n")
