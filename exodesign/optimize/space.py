"""Design vectors ↔ designs: which attachment coordinates move, their bounds, symmetry, sizes."""
from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from ..geometry import MUSCLE_NAMES, Design, muscle_segments
from ..kinematics import DesignBatch
from ..study import DesignSpace as DesignSpaceSpec

#: Partner of each muscle in its antagonistic pair.
PARTNER = (1, 0, 3, 2, 5, 4)


@dataclass(frozen=True)
class Variable:
    """One continuous design variable: a coordinate of one path point [m at reference height].

    ``followers`` are (muscle, point, coordinate, factor) slots that move with it (antagonist
    symmetry: along +1, offset −1).
    """

    name: str
    muscle: int
    point: int          # index into Muscle.points (0 = origin, last = insertion)
    coordinate: str     # "along" | "offset"
    low: float
    high: float
    base: float
    followers: tuple = ()
    step: float | None = None


def _point_label(m, k):
    n = len(m.points)
    return "origin" if k == 0 else ("insertion" if k == n - 1 else f"via{k - 1}")


class DesignSpaceMap:
    """The study's design space over a base design.

    Attributes
    ----------
    base : Design
    variables : list of Variable (continuous, metres)
    size_choices : list of (muscle index, tuple of size names) for muscles with > 1 size
    fixed_sizes : list [6] of the size each muscle takes when not searched
    """

    def __init__(self, spec: DesignSpaceSpec, base: Design):
        self.spec = spec
        self.base = base
        slots = {}
        for var in spec.variables:
            muscles = range(6) if var.muscles == "all" else [MUSCLE_NAMES.index(n) for n in var.muscles]
            for i in muscles:
                m = base.muscles[i]
                n = len(m.points)
                kinds = {"origin": [0], "insertion": [n - 1], "via": list(range(1, n - 1))}
                for p in var.points:
                    for k in kinds[p]:
                        for c in var.coordinates:
                            slots[(i, k, c)] = (var.delta_m, var.step_m)
        variables = []
        taken = set()
        for (i, k, c), ((lo, hi), step) in slots.items():
            if (i, k, c) in taken:
                continue
            m = base.muscles[i]
            att = m.points[k]
            value = float(getattr(att, c))
            lo_abs, hi_abs = value + lo, value + hi
            if c == "offset" and att.segment != "foot":
                # cuffs sit on the skin: keep |offset| ≥ min_abs_offset on the point's side
                if value < 0:
                    hi_abs = min(hi_abs, -spec.min_abs_offset_m)
                else:
                    lo_abs = max(lo_abs, spec.min_abs_offset_m)
            if c == "along" and att.segment in ("thigh", "shank"):
                # a thigh or shank point lies below the segment's proximal joint
                lo_abs = max(lo_abs, 0.0)
            followers: tuple[tuple[int, int, str, float], ...] = ()
            j = PARTNER[i]
            if spec.symmetry == "antagonist" and (j, k, c) in slots and i < j and k < len(base.muscles[j].points):
                taken.add((j, k, c))
                followers = ((j, k, c, 1.0 if c == "along" else -1.0),)
            taken.add((i, k, c))
            if hi_abs <= lo_abs:
                raise ValueError(f"design_space: {MUSCLE_NAMES[i]}.{_point_label(m, k)}.{c} has an empty "
                                 f"range after min_abs_offset_m")
            if step is not None:  # a grid through the base value, inside the bounds
                # ends rounded to 1e-12 m, so that optuna (which checks (high − low) % step in decimal)
                # keeps the upper end instead of dropping it for a float rounding error
                lo_g = round(value + np.ceil((lo_abs - value) / step - 1e-9) * step, 12)
                hi_g = round(lo_g + np.floor((hi_abs - lo_g) / step + 1e-9) * step, 12)
                if hi_g <= lo_g:
                    raise ValueError(f"design_space: {MUSCLE_NAMES[i]}.{_point_label(m, k)}.{c}: step_m {step:g} m "
                                     f"leaves one value in its range {lo_abs:g}–{hi_abs:g} m (a step smaller than "
                                     "the range searches a grid)")
                lo_abs, hi_abs = lo_g, hi_g
            variables.append(Variable(f"{MUSCLE_NAMES[i]}.{_point_label(m, k)}.{c}", i, k, c,
                                      float(lo_abs), float(hi_abs), value, followers, step))
        self.variables = variables
        sizes = {n: spec.sizes.get(n, spec.sizes.get("all", None)) for n in MUSCLE_NAMES}
        self.fixed_sizes = [(s[0] if s else (base.muscles[i].size or "20mm")) for i, s in enumerate(sizes.values())]
        self.size_choices = [(i, tuple(s)) for i, s in enumerate(sizes.values()) if s and len(s) > 1]
        self._base_batch = DesignBatch.from_designs([base])
        self._slots = self._make_slots()

    # ---- names, bounds ---------------------------------------------------------------------
    @property
    def n_variables(self) -> int:
        return len(self.variables)

    @property
    def names(self) -> list[str]:
        return [v.name for v in self.variables]

    @property
    def bounds(self) -> np.ndarray:
        """[n_var, 2] m."""
        return np.array([[v.low, v.high] for v in self.variables])

    @property
    def steps(self) -> list:
        """Grid spacing of each variable [m] (None: continuous)."""
        return [v.step for v in self.variables]

    @property
    def size_names(self) -> list[str]:
        return [f"{MUSCLE_NAMES[i]}.size" for i, _ in self.size_choices]

    def base_vector(self) -> np.ndarray:
        """The base design's coordinates, clipped into the bounds [n_var]."""
        return np.clip([v.base for v in self.variables], self.bounds[:, 0], self.bounds[:, 1])

    # ---- vectors → arrays ------------------------------------------------------------------
    def _make_slots(self):
        """For each variable, the DesignBatch entries it writes: (array, muscle, chain idx, xz, sign)."""
        bb = self._base_batch
        n_p, n_d = bb.prox_scaled.shape[2], bb.dist_scaled.shape[2]
        out = []
        for v in self.variables:
            writes = []
            for (i, k, c, factor) in ((v.muscle, v.point, v.coordinate, 1.0), *v.followers):
                m = self.base.muscles[i]
                prox_seg, _ = muscle_segments(i)
                att = m.points[k]
                n_prox = sum(p.segment == prox_seg for p in m.points)
                if k < n_prox:
                    pad = n_p - n_prox
                    idx = list(range(0, pad + 1)) if k == 0 else [pad + k]
                    arr = "prox"
                else:
                    j = k - n_prox
                    n_dist = len(m.points) - n_prox
                    idx = list(range(j, n_d)) if j == n_dist - 1 else [j]
                    arr = "dist"
                seg = att.segment
                if seg == "pelvis":
                    xz, sign = (1, 1.0) if c == "along" else (0, 1.0)
                elif seg in ("thigh", "shank"):
                    xz, sign = (1, -1.0) if c == "along" else (0, 1.0)
                else:
                    xz, sign = (0, 1.0) if c == "along" else (1, 1.0)
                part = "scaled" if getattr(att, f"{c}_scaling") == "height" else "fixed"
                writes.append((f"{arr}_{part}", i, idx, xz, sign * factor))
            out.append(writes)
        return out

    def to_batch(self, X, sizes=None) -> DesignBatch:
        """DesignBatch of B designs from coordinates X [B, n_var] m (rest/tendon from the base)."""
        X = np.atleast_2d(np.asarray(X, dtype=np.float64))
        if X.ndim != 2 or X.shape[1] != self.n_variables:
            raise ValueError(f"X must be [B, {self.n_variables}] m (one column per variable), got shape {X.shape}")
        if not np.all(np.isfinite(X)):
            raise ValueError("X holds NaN or infinite coordinates")
        B = X.shape[0]
        bb = self._base_batch
        arrays = {n: np.repeat(getattr(bb, n), B, axis=0) for n in
                  ("prox_scaled", "prox_fixed", "dist_scaled", "dist_fixed")}
        base = np.array([v.base for v in self.variables])
        delta = X - base[None, :]
        for vi, writes in enumerate(self._slots):
            for name, i, idx, xz, sign in writes:
                arrays[name][:, i, idx, xz] += sign * delta[:, vi, None]
        rep = lambda a: np.repeat(a, B, axis=0)  # noqa: E731
        return replace(bb, **arrays, pelvic_tilt=rep(bb.pelvic_tilt), reference_height=rep(bb.reference_height),
                       rest_length=rep(bb.rest_length), tendon_length=rep(bb.tendon_length))

    def sizes_of(self, size_index=None, B: int = 1) -> np.ndarray:
        """Size names [B, 6] from searched choices ``size_index`` [B, n_size] (ints)."""
        out = np.array([self.fixed_sizes] * B, dtype=object)
        if size_index is not None and self.size_choices:
            size_index = np.atleast_2d(size_index)
            for c, (i, choices) in enumerate(self.size_choices):
                out[:, i] = np.asarray(choices, dtype=object)[np.asarray(size_index[:, c], int)]
        return out

    def to_design(self, x, sizes=None, rest_length=None, tendon_length=None, name: str = "design") -> Design:
        """The Design of one vector x [n_var] (sizes [6] names, rest [6] m, shared tendon [6] m)."""
        from ..actuators import get_size

        x = np.asarray(x, dtype=np.float64)
        if x.shape != (self.n_variables,):
            raise ValueError(f"x must be [{self.n_variables}] m (one value per variable), got shape {x.shape}")
        muscles = list(self.base.muscles)
        values = {}
        for v, xv in zip(self.variables, x):
            values[(v.muscle, v.point, v.coordinate)] = xv
            for (j, k, c, f) in v.followers:
                base_j = float(getattr(muscles[j].points[k], c))
                values[(j, k, c)] = base_j + f * (xv - v.base)
        for i, m in enumerate(muscles):
            pts = list(m.points)
            for k, p in enumerate(pts):
                upd: dict[str, Any] = {c: float(values[(i, k, c)]) for c in ("along", "offset") if (i, k, c) in values}
                if upd:
                    pts[k] = replace(p, **upd)
            kw: dict[str, Any] = {"origin": pts[0], "insertion": pts[-1], "via": tuple(pts[1:-1])}
            if sizes is not None:
                s = get_size(str(sizes[i]))
                kw.update(size=str(sizes[i]), diameter=float(s.diameter))
            if rest_length is not None:
                kw["rest_length"] = float(rest_length[i])
            if tendon_length is not None:
                kw["tendon_length"] = float(tendon_length[i])
            muscles[i] = replace(m, **kw)
        tendon = self.base.tendon if tendon_length is None else "fixed"
        return replace(self.base, muscles=tuple(muscles), name=name, tendon=tendon)
