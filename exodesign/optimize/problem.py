"""The design problem, evaluated a whole generation at a time (pure: arrays in, arrays out).

For B attachment geometries (design vectors X [B, n_var] and catalogue sizes [B, 6]):

1. path-length extremes and peak velocities of every muscle over every subject's cycle, per gait
   (fused kernel, :func:`exodesign.kinematics.peaks`);
2. rest and tendon lengths sized optimally over all subjects of all gaits together
   (:func:`exodesign.sizing.size_closed_form`; with fit draws every wearer's draws as scenarios,
   :func:`exodesign.sizing.size_robust`; the LP of ``docs/optimize.md``);
3. the torque each required action can give over its phase window with those lengths at the
   size's maximum pressure (:func:`exodesign.kinematics.torque_capacity`);
4. objectives F [B, n_obj] (minimised) and named constraints G [B, n_con] (≤ 0 feasible).

Objectives: ``<gait>_velocity`` — the largest |dl/dt| of any muscle of any subject [m/s];
``volume`` — Σ π D²/4 · l0 of the six muscles [m³]; ``torque_margin`` — minimised as its
negative, min over requirements and subjects of capacity/required − 1.
Constraints: ``sizing.<muscle>`` [m] (the LP's empty-interval width), ``moment_arm.<muscle>``
[m] (min_moment_arm − the smallest moment arm in the muscle's own sense),
``torque.<action>.<gait>`` [-] (1 − capacity/required, worst subject), and with a ``robustness``
block ``robust.fit`` [points] (by how much the least-served wearer misses the required share of
fit draws, :meth:`exodesign.robustness.FitShares.deficit_points`; the draws are sized for by
:func:`exodesign.sizing.size_robust`, so it holds wherever every ``sizing.`` does).

With an ``assistance`` block (the moments asked of the exoskeleton, :mod:`exodesign.assistance`)
the fused pneumatic pass (:func:`exodesign.pneumatics.pneumatic_summary`) runs on every assisted
gait with the sized lengths. Objectives: ``air_per_stride`` — the largest free air [m³ at ISO
8778, 1e-3 m³ = 1 NL] any wearer's six muscles draw per stride (isothermal bound), over the
assisted gaits; ``valve_conductance`` — the largest ISO 6358-1 sonic conductance [m³/(s·Pa)] any
muscle of any wearer needs to follow its pressure profile (fill or exhaust); ``assistance_error``
— 1 − the smallest share of the asked moment delivered to any wearer at any joint [-].
Constraints: ``assist.pressure`` [-] (largest pressure needed / the size's maximum − 1, plus the
share of asked samples no muscle can deliver; when ``max_pressure``), ``assist.reached`` [-]
(``min_reached`` − the smallest share delivered), ``assist.valve`` [-] (needed / the given
valve's conductance − 1).

Margins (``study.margins``): the LP sizes every muscle to its limit minus the margin, and every
torque requirement is multiplied by the safety factor; the fit draws are sized for and checked
against the McKibben limits themselves.
"""
from __future__ import annotations

from dataclasses import dataclass, replace
from typing import TYPE_CHECKING

import numpy as np

from ..actuators import get_size
from ..air import RHO_N
from ..assistance import asked_for_gait
from ..geometry import MUSCLE_NAMES
from ..kinematics import PreparedGait, peaks, prepare_gait, torque_capacity
from ..pneumatics import pneumatic_summary, table_options
from ..robustness import FitDraws, draw_fit_errors, draw_path_lengths, fit_shares, point_map
from ..sizing import DrawLengths, Sizing, SizingLimits, draws_left_out, size_closed_form, size_cvxpy, size_robust
from ..study import ACTION_MUSCLE, ASSIST_OBJECTIVES, Study

if TYPE_CHECKING:
    from ..gait.population import GaitSet


#: The version of what a design evaluates to. Part of every problem's fingerprint
#: (:func:`exodesign.optimize.fronts.problem_fingerprint`): a stored run refuses to be resumed or
#: joined by code of another version, and a reference front stops applying. CHANGE IT when a code
#: change changes what a design evaluates to (objectives, constraints, sizing, the wearers'
#: processing, the fit draws) — then recompute the digests of ``exodesign/data/fronts/*.json``.
EVALUATION_VERSION = "2026.12-robust-sizing"

#: Objectives made of per-muscle parts: the largest part (a peak over the muscles) or their sum.
MUSCLE_AGGREGATE = {"walking_velocity": "max", "running_velocity": "max", "volume": "sum"}

#: The violation of each constraint family that counts as one unit in a total violation
#: (feasibility-first ranking): 1 cm of empty rest-length interval, 1 mm of moment arm, 10 % of a
#: torque requirement, 1 percentage point of the fit draws' limits, 10 % of an assistance bound.
VIOLATION_SCALES = {"sizing": 0.01, "moment_arm": 0.001, "torque": 0.1, "robust": 1.0, "assist": 0.1}


@dataclass(frozen=True)
class GaitData:
    """One gait of the population as the problem uses it."""

    name: str
    gaitset: GaitSet
    prepared: PreparedGait
    mass_kg: np.ndarray        # [S] kg
    phase: np.ndarray          # [T] fraction


@dataclass(frozen=True)
class Evaluation:
    """A generation's results.

    Attributes
    ----------
    F : ndarray [B, n_obj]
    G : ndarray [B, n_con]
    objective_names, constraint_names : tuple of str
    rest_length : ndarray [B, 6] m
    tendon_length : dict gait → ndarray [B, S_gait, 6] m
    velocity_max : dict gait → ndarray [B, 6] m/s (worst subject)
    max_contraction, max_stretch : ndarray [B, 6] (worst subject over all gaits, with the sized lengths)
    torque_ratio : ndarray [B, n_req] (worst subject's capacity/required)
    sizes : ndarray [B, 6] size names
    binding : ndarray [B, 6] what sets each rest length
    standing_length_change : ndarray [B, 6] or None
        ε0 of standing-set tendons (``design_space.tendon == "standing"``).
    shared_tendon : ndarray [B, 6] m or None
        The one tendon length of ``design_space.tendon == "shared"``.
    fit_share : ndarray [B] or None
        With fit draws: the share of the draws the least-served wearer fits in.
    fit_worst_contraction, fit_worst_stretch : ndarray [B, 6] or None
        With fit draws: the largest contraction / stretch of any wearer in any draw.
    pneumatic : dict gait → PneumaticSummary [B, S_gait, …] or None
        With an assistance block in use: each assisted gait's pneumatic pass.
    """

    F: np.ndarray
    G: np.ndarray
    objective_names: tuple
    constraint_names: tuple
    rest_length: np.ndarray
    tendon_length: dict
    velocity_max: dict
    max_contraction: np.ndarray
    max_stretch: np.ndarray
    torque_ratio: np.ndarray
    sizes: np.ndarray
    binding: np.ndarray
    standing_length_change: np.ndarray | None = None
    shared_tendon: np.ndarray | None = None
    fit_share: np.ndarray | None = None
    fit_worst_contraction: np.ndarray | None = None
    fit_worst_stretch: np.ndarray | None = None
    pneumatic: dict | None = None

    @property
    def feasible(self) -> np.ndarray:
        """[B] bool: every constraint ≤ 0."""
        return np.all(self.G <= 0.0, axis=1)

    @property
    def total_violation(self) -> np.ndarray:
        """[B] sum of positive constraint values (0 where feasible)."""
        return np.clip(self.G, 0.0, None).sum(axis=1)


class Problem:
    """The optimization problem of a study over its population.

    Parameters
    ----------
    study : Study
    space : DesignSpaceMap
    gaits : dict gait name → GaitSet (already selected/resampled; durations applied)
    holdout : dict gait name → GaitSet of held-out wearers (never searched on), or None
    fit_draws : True draws the study's fit draws (``robustness``); a FitDraws reuses ones already
        drawn (the same study's, e.g. another problem's on other wearers); False or None leaves them out
    assist_tables : dict gait → (phase [N] 0…1, N·m/kg [N, 3]) of the study's ``assistance.tables``
        (read by the caller), or None
    """

    def __init__(self, study: Study, space, gaits: dict, holdout: dict | None = None, fit_draws=True,
                 assist_tables: dict | None = None, prepared: dict | None = None):
        self.study = study
        self.space = space
        prepared = prepared or {}          # gait → PreparedGait of ``gaits[gait]``, when the caller has it
        self.gaits = {g: GaitData(g, gs, prepared[g] if g in prepared else prepare_gait(gs),
                                  np.asarray(gs.mass_kg, float), np.asarray(gs.phase))
                      for g, gs in gaits.items()}
        self.holdout = {g: gs for g, gs in (holdout or {}).items() if gs is not None and gs.n_subjects}
        self.objective_names = tuple(study.objectives)
        self.requirements = list(study.requirements)
        self.torque_safety_factor = float(study.margins.torque_safety_factor)
        rob = study.robustness
        self.points = point_map(space.base)
        self.fit_draws = fit_draws if isinstance(fit_draws, FitDraws) else None
        if rob is not None and fit_draws is True:
            seed = study.optimizer.seed if rob.seed is None else rob.seed
            self.fit_draws = draw_fit_errors(self.points, rob.draws, attachment_m=rob.attachment_mm / 1000.0,
                                             pelvic_tilt_rad=np.radians(rob.pelvic_tilt_deg),
                                             segment_scale_sd=rob.segment_scale_sd, mode=rob.attachment_mode,
                                             seed=seed)
        names = [f"sizing.{m}" for m in MUSCLE_NAMES] + [f"moment_arm.{m}" for m in MUSCLE_NAMES]
        names += [f"torque.{r.action}.{r.gait}" for r in self.requirements]
        if self.fit_draws is not None:
            names.append("robust.fit")
        self.assist_tables = dict(assist_tables or {})
        self.asked = self._asked_moments()
        a = study.assistance
        if self.asked:
            assert a is not None  # moments are asked only by an assistance block
            names += (["assist.pressure"] if a.max_pressure else []) + (
                ["assist.reached"] if a.min_reached is not None else []) + (
                ["assist.valve"] if a.valve_conductance is not None else [])
        self.constraint_names = tuple(names)
        lim = study.limits
        self.min_moment_arm = lim.min_moment_arm_m

    @property
    def violation_scales(self) -> dict:
        """Constraint name → the violation that counts as one unit when violations are summed
        (:data:`VIOLATION_SCALES` by family, ``docs/optimize.md``)."""
        return {n: VIOLATION_SCALES[n.split(".")[0]] for n in self.constraint_names}

    def muscle_blocks(self) -> tuple:
        """Per muscle: (its variable names, its size names, the constraints only it sets, the
        muscles its variables move): every
        ``sizing.``, ``moment_arm.`` and ``torque.`` constraint depends on one muscle's geometry
        (and the followers that move with it), so a muscle's coordinates taken whole from a parent
        keep that parent's values of these constraints — exactly without fit draws; with them
        nearly, since which draws each wearer leaves out is chosen over all six muscles together
        (``tests/optimize/test_design_nsga2.py``)."""
        sp = self.space
        out = []
        for i, m in enumerate(MUSCLE_NAMES):
            var = [v for v in sp.variables if v.muscle == i]
            moved = {i} | {f[0] for v in var for f in v.followers}
            if not var and i not in {j for j, _ in sp.size_choices}:
                continue
            cons = [f"{c}.{MUSCLE_NAMES[j]}" for j in sorted(moved) for c in ("sizing", "moment_arm")]
            cons += [f"torque.{r.action}.{r.gait}" for r in self.requirements if ACTION_MUSCLE[r.action] in moved]
            sizes = [n for n, (j, _) in zip(sp.size_names, sp.size_choices) if j in moved]
            out.append((tuple(v.name for v in var), tuple(sizes), tuple(cons), tuple(sorted(moved))))
        return tuple(out)

    @property
    def objective_aggregates(self) -> tuple | None:
        """How each objective gathers its muscles' parts (:data:`MUSCLE_AGGREGATE`: the largest or
        the sum), or None when an objective has no per-muscle parts."""
        if any(o not in MUSCLE_AGGREGATE for o in self.objective_names):
            return None
        return tuple(MUSCLE_AGGREGATE[o] for o in self.objective_names)

    def muscle_objectives(self, ev: "Evaluation") -> np.ndarray | None:
        """Each muscle's part of each objective [B, 6, n_obj] (each objective is the largest or the
        sum of its parts, :attr:`objective_aggregates`): the peak |velocity| of that muscle over the
        gait's wearers [m/s], its volume π D²/4 · l0 [m³]; None when an objective has no parts."""
        if self.objective_aggregates is None:
            return None
        cols = []
        for name in self.objective_names:
            if name.endswith("_velocity"):
                cols.append(ev.velocity_max[name.split("_")[0]])
            else:                                                               # volume
                cols.append(np.pi * self.size_parameters(ev.sizes)["diameter"] ** 2 / 4.0 * ev.rest_length)
        return np.stack(cols, axis=2)

    def with_gaits(self, gaits: dict, fit_draws: bool = True) -> "Problem":
        """The same problem (design space, margins, assistance tables, the same fit draws unless
        ``fit_draws`` is False) on other wearers."""
        return Problem(self.study, self.space, gaits, fit_draws=self.fit_draws if fit_draws else None,
                       assist_tables=self.assist_tables)

    # ---- assistance -------------------------------------------------------------------------
    @property
    def uses_pneumatics(self) -> bool:
        """The assistance block is in an objective or a constraint."""
        a = self.study.assistance
        return a is not None and (any(o in ASSIST_OBJECTIVES for o in self.objective_names) or a.max_pressure
                                  or a.min_reached is not None or a.valve_conductance is not None)

    def asked_of(self, gait: str, gaitset) -> np.ndarray:
        """The moments [S, T, 3] N·m the study's assistance asks of ``gaitset``'s wearers in ``gait``
        (zeros where nothing is asked; NaN where a wearer without moments is asked something)."""
        return asked_for_gait(self.study.assistance, gait, gaitset.moments, gaitset.phase, gaitset.mass_kg,
                              self.assist_tables.get(gait))

    def _asked_moments(self) -> dict:
        a = self.study.assistance
        if a is None:
            return {}
        return {g: self.asked_of(g, self.gaits[g].gaitset) for g in a.gaits if g in self.gaits}

    def pneumatics(self, batch, l0, tendon: dict, par: dict) -> dict:
        """The pneumatic pass of every assisted gait: gait → PneumaticSummary [B, S, …]."""
        o = table_options(self.study.assistance)
        return {g: pneumatic_summary(batch, self.gaits[g].prepared, asked,
                                     np.asarray(self.gaits[g].gaitset.duration_s, float), l0, tendon[g],
                                     diameter=par["diameter"], braid_angle=par["braid_angle"], k=par["k"],
                                     max_pressure=par["max_pressure"], min_pressure=o["min_pressure"],
                                     supply_pressure=o["supply_pressure"], critical_ratio=o["critical_ratio"])
                for g, asked in self.asked.items()}

    @property
    def fit_tendon_mode(self) -> str:
        """How tendons are set in the fit draws: ``refit`` needs standing-set tendons."""
        rob = self.study.robustness
        if rob is None or self.study.design_space.tendon != "standing":
            return "keep"
        return rob.tendon

    def sizing_limits(self, par: dict):
        """Contraction and stretch limits the LP sizes to: the McKibben limits minus the margins [B, 6]."""
        m = self.study.margins
        return (par["max_contraction"] - m.contraction_points / 100.0,
                par["max_stretch"] - m.stretch_points / 100.0)

    def required_torque(self, req, mass_kg) -> np.ndarray:
        """The torque a requirement asks of each wearer, safety factor included [S] N·m."""
        need = (np.full(len(mass_kg), req.torque_nm) if req.torque_nm is not None
                else req.torque_nm_per_kg * np.asarray(mass_kg, float))
        return self.torque_safety_factor * need

    def torque_ratios(self, batch, rest_length, tendon: dict, par: dict, prepared: dict | None = None,
                      mass_kg: dict | None = None) -> np.ndarray:
        """The worst wearer's torque capacity / requirement of every torque requirement [B, n_req].

        Capacity: :func:`exodesign.kinematics.torque_capacity` of the requirement's muscle over its
        phase window at the size's maximum pressure; requirement: :meth:`required_torque`.

        Parameters
        ----------
        batch : DesignBatch (B)
        rest_length : ndarray [B, 6] m
        tendon : dict gait → ndarray [B, S_gait, 6] m
        par : dict of [B, 6] size parameters (:meth:`size_parameters`)
        prepared, mass_kg : dict gait → PreparedGait / body masses [S_gait] kg of other wearers
            than the problem's own (None: the problem's)
        """
        ratios = np.full((batch.n_designs, len(self.requirements)), np.inf)
        for q, req in enumerate(self.requirements):
            gd = self.gaits[req.gait]
            m = ACTION_MUSCLE[req.action]
            pct = 100.0 * gd.phase
            window = (pct >= req.phase_percent[0]) & (pct <= req.phase_percent[1])
            prep = gd.prepared if prepared is None else prepared[req.gait]
            cap = torque_capacity(batch, prep, m, rest_length[:, m], tendon[req.gait][:, :, m], window,
                                  pressure=par["max_pressure"][:, m], diameter=par["diameter"][:, m],
                                  braid_angle=par["braid_angle"][:, m], k=par["k"][:, m])
            need = self.required_torque(req, gd.mass_kg if mass_kg is None else mass_kg[req.gait])
            ratios[:, q] = (cap / need[None, :]).min(axis=1)
        return ratios

    # ---- per-size parameters -------------------------------------------------------------
    def size_parameters(self, sizes) -> dict:
        """Arrays [B, 6] of each muscle's limits and force parameters from its catalogue size."""
        sizes = np.asarray(sizes, dtype=object)
        lim = self.study.limits
        names, inverse = np.unique(sizes.astype(str), return_inverse=True)
        inverse = inverse.reshape(sizes.shape)
        table = {}
        for f in ("diameter", "braid_angle", "k", "max_contraction", "max_stretch", "max_pressure"):
            table[f] = np.array([float(getattr(get_size(n), f)) for n in names])[inverse]
        if lim.max_contraction is not None:
            table["max_contraction"] = np.full(sizes.shape, lim.max_contraction)
        if lim.max_stretch is not None:
            table["max_stretch"] = np.full(sizes.shape, lim.max_stretch)
        if lim.max_pressure_pa is not None:
            table["max_pressure"] = np.minimum(table["max_pressure"], lim.max_pressure_pa)
        return table

    # ---- the evaluation -------------------------------------------------------------------
    def evaluate(self, X, size_index=None) -> Evaluation:
        """Evaluate B designs: X [B, n_var] m, size_index [B, n_size] ints (or None)."""
        X = np.atleast_2d(np.asarray(X, dtype=np.float64))
        B = X.shape[0]
        batch = self.space.to_batch(X)
        sizes = self.space.sizes_of(size_index, B)
        par = self.size_parameters(sizes)
        ds = self.study.design_space
        pk = {g: peaks(batch, gd.prepared) for g, gd in self.gaits.items()}
        order = list(self.gaits)
        Lmax = np.concatenate([pk[g].path_length_max for g in order], axis=1)     # [B, ΣS, 6]
        Lmin = np.concatenate([pk[g].path_length_min for g in order], axis=1)
        L0 = np.concatenate([pk[g].path_length_standing for g in order], axis=1)
        k_size, s_size = self.sizing_limits(par)
        limits = SizingLimits.make(k_size, s_size, ds.rest_length_m[0],
                                   ds.rest_length_m[1], ds.tendon_length_m[0], ds.tendon_length_m[1])
        drawn = None
        sz: Sizing
        if self.fit_draws is not None:
            drawn = self.drawn_path_lengths(batch, [self.gaits[g].prepared for g in order])
            rob = self.study.robustness
            assert rob is not None  # the fit draws come from the robustness block
            sz = size_robust(Lmax, Lmin, limits, DrawLengths(
                *drawn, max_contraction=par["max_contraction"], max_stretch=par["max_stretch"],
                tendon_mode=self.fit_tendon_mode, n_drop=draws_left_out(rob.share, self.fit_draws.n_draws)),
                tendon=ds.tendon, path_length_standing=L0)
        elif ds.sizing == "cvxpy":
            sz = size_cvxpy(Lmax, Lmin, limits, tendon=ds.tendon, path_length_standing=L0)
            sz = replace(sz, violation=np.where(np.isfinite(sz.violation), sz.violation, 1.0),
                         rest_length=np.nan_to_num(sz.rest_length, nan=ds.rest_length_m[1]))
        else:
            sz = size_closed_form(Lmax, Lmin, limits, tendon=ds.tendon, path_length_standing=L0)
        l0 = sz.rest_length
        counts = np.cumsum([0] + [self.gaits[g].prepared.n_subjects for g in order])
        tendon = {g: sz.tendon_length[:, counts[i]:counts[i + 1]] for i, g in enumerate(order)}
        # realised extremes with the sized lengths (worst subject)
        muscle_min = Lmin - sz.tendon_length
        muscle_max = Lmax - sz.tendon_length
        max_contraction = ((l0[:, None, :] - muscle_min) / l0[:, None, :]).max(axis=1)
        max_stretch = ((muscle_max - l0[:, None, :]) / l0[:, None, :]).max(axis=1)
        # moment-arm direction: the smallest moment arm in each muscle's action sense
        marm = np.stack([pk[g].moment_arm_min.min(axis=1) for g in order]).min(axis=0)
        ratios = self.torque_ratios(batch, l0, tendon, par)
        pn = self.pneumatics(batch, l0, tendon, par) if self.asked and self.uses_pneumatics else None
        if pn:
            air = np.stack([v.air_isothermal.sum(axis=-1).max(axis=1) for v in pn.values()]).max(axis=0) / RHO_N
            valve = np.stack([v.conductance.max(axis=(1, 2)) for v in pn.values()]).max(axis=0)
            reached = np.stack([v.reached.min(axis=(1, 2)) for v in pn.values()]).min(axis=0)
        # objectives
        cols = []
        for name in self.objective_names:
            if name.endswith("_velocity"):
                cols.append(pk[name.split("_")[0]].velocity_max_abs.max(axis=(1, 2)))
            elif name == "volume":
                cols.append((np.pi * par["diameter"] ** 2 / 4.0 * l0).sum(axis=1))
            elif name == "torque_margin":
                cols.append(-(ratios.min(axis=1) - 1.0))
            elif name == "air_per_stride":
                cols.append(air)
            elif name == "valve_conductance":
                cols.append(valve)
            elif name == "assistance_error":
                cols.append(1.0 - reached)
        F = np.stack(cols, axis=1)
        G = np.concatenate([sz.violation, self.min_moment_arm - marm, 1.0 - ratios], axis=1)
        fit = None
        if self.fit_draws is not None:
            fit = fit_shares(batch, self.fit_draws, self.points, [self.gaits[g].prepared for g in order],
                             rest_length=l0, max_contraction=par["max_contraction"], max_stretch=par["max_stretch"],
                             tendon_mode=self.fit_tendon_mode, tendon_length=sz.tendon_length,
                             standing_length_change=sz.standing_length_change, lengths=drawn)
            rob = self.study.robustness
            assert rob is not None  # the fit draws come from the robustness block
            G = np.concatenate([G, fit.deficit_points(rob.share)[:, None]], axis=1)
        if pn:
            a = self.study.assistance
            assert a is not None  # pneumatics run only for an assistance block
            extra = []
            if a.max_pressure:
                extra.append(np.stack([v.pressure_violation.max(axis=1) for v in pn.values()]).max(axis=0))
            if a.min_reached is not None:
                extra.append(a.min_reached - reached)
            if a.valve_conductance is not None:
                extra.append(valve / table_options(a)["valve_conductance"] - 1.0)
            G = np.concatenate([G, np.stack(extra, axis=1)], axis=1) if extra else G
        return Evaluation(F=F, G=G, objective_names=self.objective_names, constraint_names=self.constraint_names,
                          rest_length=l0, tendon_length=tendon,
                          velocity_max={g: pk[g].velocity_max_abs.max(axis=1) for g in order},
                          max_contraction=max_contraction, max_stretch=max_stretch, torque_ratio=ratios,
                          sizes=sizes, binding=sz.binding, standing_length_change=sz.standing_length_change,
                          shared_tendon=sz.tendon_length[:, 0, :] if ds.tendon == "shared" else None,
                          fit_share=None if fit is None else fit.min_share,
                          fit_worst_contraction=None if fit is None else fit.worst_contraction,
                          fit_worst_stretch=None if fit is None else fit.worst_stretch, pneumatic=pn)

    def design(self, X, size_index=None, index: int = 0, name: str = "design", evaluation: Evaluation | None = None):
        """The Design of row ``index`` of a generation, with its sized rest and tendon lengths
        (``evaluation``: this problem's Evaluation of all of X's rows when the caller has it; else
        row ``index`` is evaluated)."""
        X = np.atleast_2d(X)
        if evaluation is None:
            si = None if size_index is None else np.atleast_2d(size_index)[index:index + 1]
            ev, r = self.evaluate(X[index:index + 1], si), 0
        else:
            ev, r = evaluation, index
        from dataclasses import replace as _replace
        # an infeasible sizing's lower bound can exceed every rest length the study allows: a least-
        # infeasible design file gets the longest allowed instead (its sizing.* constraint says by how much)
        rest = np.minimum(ev.rest_length[r], self.study.design_space.rest_length_m[1])
        d = self.space.to_design(X[index], sizes=ev.sizes[r], rest_length=rest,
                                 tendon_length=None if ev.shared_tendon is None else ev.shared_tendon[r], name=name)
        if ev.standing_length_change is not None:
            d = _replace(d, tendon="standing", muscles=tuple(
                _replace(m, standing_length_change=float(np.clip(e, -0.49, 0.49)))      # (clipped when infeasible)
                for m, e in zip(d.muscles, ev.standing_length_change[r])))
        return d

    def drawn_path_lengths(self, batch, prepared: list) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """:func:`exodesign.robustness.draw_path_lengths` of ``batch`` on the wearers ``prepared``
        (one PreparedGait per gait, in the problem's order): (longest, shortest, standing) [B, D, S, 6]
        m. A method of its own so that a problem on a union of wearer groups can assemble them from
        each group's (:func:`exodesign.sizes.problem_on`)."""
        assert self.fit_draws is not None  # called only for a problem with fit draws
        return draw_path_lengths(batch, self.fit_draws, self.points, prepared)
