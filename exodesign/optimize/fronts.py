"""Reference fronts: the best known feasible front of a problem, and how converged a run is.

A reference front (``exodesign/data/fronts/<study name>.json``, written by ``bench/search.py
--reference``) holds the non-dominated feasible objective vectors of long runs of one problem. It
applies to a run only when the run's problem is the same: :func:`problem_digest`, the digest of
:func:`problem_fingerprint`.

:func:`problem_fingerprint` is the identity of a problem — everything that decides what a design
evaluates to and whether it is feasible: the study but its name, description, ``optimizer`` (how
the search runs and how long; the resume check compares algorithm, operators, population size and
mode on their own), storage and output, with the seeds of its fit draws and held-out split
resolved (null → ``optimizer.seed``), a design-file base and assistance tables by their content,
the searched wearers (dataset/subject id per gait), a SHA-256 of their processed data (angles,
durations, heights, masses, moments: float64 bytes, the same on every CPU —
``tests/unit/test_cpu_independence.py``) and :data:`~exodesign.optimize.problem.EVALUATION_VERSION`.
A run stores it (digest and per-field values) in its study's ``exodesign`` user attr and refuses
a resume or a joining worker whose problem differs, naming the first differing field
(:func:`exodesign.optimize.loop.check_signature`).

:func:`convergence` says, for a run's final feasible front, its hypervolume as a share of the
reference front's (moocore, at the study's reference point) when a reference applies; else whether
the hypervolume still grew over the last ``window`` generations.
"""
from __future__ import annotations

import hashlib
import json
from dataclasses import dataclass
from importlib import resources
from typing import Any

import numpy as np

from .pareto import hypervolume

__all__ = ["FRONT_FORMAT", "ReferenceFront", "Fingerprint", "problem_fingerprint", "problem_digest",
           "first_difference", "load_reference_front", "convergence", "Convergence"]

FRONT_FORMAT = "exodesign-front/1"
#: Generations over which a run without a reference front must still improve to be "converging".
WINDOW = 10
#: Relative hypervolume growth over the window below which a run counts as settled.
SETTLED = 1e-3


#: Study fields outside a problem's identity: the name (checked by the storage), what is said about
#: it, where it is stored and written, and the optimizer block (budget, time limit, polish, seed —
#: the sampler's; algorithm, operators, population size and mode are checked on their own).
NOT_THE_PROBLEM = ("name", "description", "optimizer", "storage", "output")
#: A wearer list longer than this is kept in the fingerprint as its count and SHA-256.
MAX_LISTED_WEARERS = 200


@dataclass(frozen=True)
class Fingerprint:
    """The identity of a problem (module docstring).

    Attributes
    ----------
    digest : SHA-256 (hex) of ``fields``
    fields : dict dotted field (``limits.max_contraction``, ``wearers.walking``, ``wearers_data``,
        ``evaluation_version``) → canonical JSON value, in the study's order
    """

    digest: str
    fields: dict

    def to_json(self) -> dict:
        return {"digest": self.digest, "fields": dict(self.fields)}


def _sha256(*parts) -> str:
    h = hashlib.sha256()
    for p in parts:
        h.update(p if isinstance(p, bytes) else str(p).encode())
    return h.hexdigest()


def _array_bytes(a) -> bytes:
    a = np.ascontiguousarray(np.asarray(a, dtype=np.float64))
    return repr(a.shape).encode() + a.tobytes()


def _flatten(value, key: str, out: dict) -> None:
    """Dicts and lists of dicts into dotted keys; anything else (scalars, lists of scalars, null) is a leaf."""
    if isinstance(value, dict) and value:
        for k, v in value.items():
            _flatten(v, f"{key}.{k}" if key else str(k), out)
    elif isinstance(value, list) and value and all(isinstance(v, dict) for v in value):
        for i, v in enumerate(value):
            _flatten(v, f"{key}.{i}", out)
    else:
        out[key] = value


def problem_fingerprint(study, gaits: dict | None = None, *, base=None, tables: dict | None = None) -> Fingerprint:
    """The identity of a study's problem (module docstring).

    Parameters
    ----------
    study : Study
    gaits : dict gait → GaitSet of the searched wearers (``Problem.gaits`` values' ``gaitset``), or
        None (then the user gait files count by their paths, and no wearer is listed)
    base : Design, optional
        The base design (``Problem.space.base``): a design-file base counts by its content.
    tables : dict, optional
        gait → (phase, N·m/kg) of the assistance tables (``Problem.assist_tables``): they count by
        their content.
    """
    from ..presets import PRESETS
    from .problem import EVALUATION_VERSION

    d = study.model_dump(mode="json", exclude=set(NOT_THE_PROBLEM))
    seed = study.optimizer.seed
    for block in ("robustness", "holdout"):
        if d.get(block) is not None and d[block].get("seed") is None:
            d[block]["seed"] = seed
    if base is not None and d["design_space"]["base"] not in PRESETS:
        geometry = {k: v for k, v in base.to_dict().items() if k not in ("name", "description")}
        d["design_space"]["base"] = "design file sha256:" + _sha256(json.dumps(geometry, sort_keys=True))
    if tables and d.get("assistance") is not None:
        d["assistance"]["tables"] = {g: ("table sha256:" + _sha256(*map(_array_bytes, tables[g])) if g in tables
                                         else p) for g, p in d["assistance"]["tables"].items()}
    if gaits:                                   # the files count by what was read from them (wearers_data)
        for f in (d.get("population") or {}).get("files") or []:
            for k in ("paths", "grf", "moments"):
                f.pop(k, None)
    fields: dict[str, Any] = {"evaluation_version": EVALUATION_VERSION}
    _flatten(d, "", fields)
    if gaits:
        data = []
        for g, gs in sorted(gaits.items()):
            sub = gs.subjects
            ids = [f"{ds}/{sid}" for ds, sid in zip(sub["dataset"] if "dataset" in sub else ["own"] * len(sub),
                                                    sub["subject_id"])]
            fields[f"wearers.{g}"] = (ids if len(ids) <= MAX_LISTED_WEARERS
                                      else f"{len(ids)} wearers, sha256:{_sha256(json.dumps(ids))}")
            arrays = [gs.phase, gs.angles, gs.duration_s, gs.height_m, gs.mass_kg]
            if gs.moments_per_kg is not None:
                arrays.append(gs.moments_per_kg)
            data += [g.encode()] + [_array_bytes(a) for a in arrays]
        fields["wearers_data"] = "sha256:" + _sha256(*data)
    text = json.dumps(fields, sort_keys=True, separators=(",", ":"))
    return Fingerprint(hashlib.sha256(text.encode()).hexdigest(), fields)


def problem_digest(study, gaits: dict | None = None, *, base=None, tables: dict | None = None) -> str:
    """SHA-256 (hex) of what defines a study's problem: :func:`problem_fingerprint`'s digest."""
    return problem_fingerprint(study, gaits, base=base, tables=tables).digest


_MISSING = object()


def _shown(v, limit: int = 60) -> str:
    text = "(not set)" if v is _MISSING else json.dumps(v, ensure_ascii=False)
    return text if len(text) <= limit else text[:limit - 1] + "…"


def first_difference(old: dict, new: dict) -> tuple[str, str] | None:
    """(field, "old → new") of the first field (in ``new``'s order, then ``old``'s) whose value differs
    between two :attr:`Fingerprint.fields`, or None when none does."""
    for key in list(new) + [k for k in old if k not in new]:
        a, b = old.get(key, _MISSING), new.get(key, _MISSING)
        if a == b:
            continue
        if isinstance(a, list) and isinstance(b, list) and key.startswith("wearers."):
            gone, added = [w for w in a if w not in b], [w for w in b if w not in a]
            said = [f"{len(a)} → {len(b)} wearers"]
            if gone:
                said.append(f"without {', '.join(gone[:3])}" + (f" and {len(gone) - 3} more" if len(gone) > 3 else ""))
            if added:
                said.append(f"with {', '.join(added[:3])}" + (f" and {len(added) - 3} more" if len(added) > 3 else ""))
            return key, ", ".join(said) if len(said) > 1 else "the same wearers in another order"
        return key, f"{_shown(a)} → {_shown(b)}"
    return None


@dataclass(frozen=True)
class ReferenceFront:
    """The best known feasible front of one problem.

    Attributes
    ----------
    study : name of the study it was built for
    digest : :func:`problem_digest` of that problem
    objectives : objective names (columns of ``points``)
    reference_point : ndarray [n_obj] — the hypervolume's reference point (SI units)
    points : ndarray [N, n_obj] — non-dominated feasible objective vectors (SI units)
    trials : trials of the runs it was built from
    command : how it was built
    """

    study: str
    digest: str
    objectives: tuple
    reference_point: np.ndarray
    points: np.ndarray
    trials: int
    command: str

    @property
    def hypervolume(self) -> float:
        return hypervolume(self.points, self.reference_point)

    def to_json(self) -> dict:
        return {"format": FRONT_FORMAT, "study": self.study, "problem_digest": self.digest,
                "objectives": list(self.objectives), "reference_point": self.reference_point.tolist(),
                "trials": int(self.trials), "command": self.command, "hypervolume": self.hypervolume,
                "points": self.points.tolist()}

    @classmethod
    def from_json(cls, d: dict) -> "ReferenceFront":
        if d.get("format") != FRONT_FORMAT:
            raise ValueError(f"not an {FRONT_FORMAT} file (format {d.get('format')!r})")
        return cls(study=d["study"], digest=d["problem_digest"], objectives=tuple(d["objectives"]),
                   reference_point=np.asarray(d["reference_point"], float),
                   points=np.asarray(d["points"], float).reshape(-1, len(d["objectives"])),
                   trials=int(d["trials"]), command=str(d["command"]))


def fronts_folder():
    """The shipped reference fronts (a folder of the package)."""
    return resources.files("exodesign.data") / "fronts"


def load_reference_front(study, gaits: dict | None = None) -> ReferenceFront | None:
    """The shipped reference front of ``study``'s problem, or None (none shipped for its name, or
    built for another problem: other digest, objectives or reference point)."""
    path = fronts_folder() / f"{study.name}.json"
    if not path.is_file():
        return None
    front = ReferenceFront.from_json(json.loads(path.read_text()))
    if front.digest != problem_digest(study, gaits) or front.objectives != tuple(study.objectives):
        return None
    return front


@dataclass(frozen=True)
class Convergence:
    """How converged a run is.

    Attributes
    ----------
    share : hypervolume / the reference front's [-], or None without a reference front
    growth : relative hypervolume growth over the last ``window`` generations [-], or None (too few)
    window : generations looked back
    converged : share ≥ 0.98, or (without a reference) growth < :data:`SETTLED`
    """

    share: float | None
    growth: float | None
    window: int
    converged: bool

    def sentence(self) -> str:
        """One line for the report."""
        if self.share is not None:
            if self.converged:
                verdict = "converged"
            elif self.growth is not None and self.growth < SETTLED:
                verdict = (f"not converged, and it grew {100 * self.growth:.2f} % over the last {self.window} "
                           "generations: a local front; try other seeds (`--seed N`) before more trials")
            else:
                verdict = "not converged: raise `optimizer.trials`"
            return (f"{100 * self.share:.1f} % of the reference front's hypervolume ({verdict})")
        if self.growth is None:
            return f"fewer than {self.window + 1} generations: convergence not judged (no reference front)"
        if self.converged:
            return (f"hypervolume grew {100 * self.growth:.2f} % over the last {self.window} generations: "
                    "settled (no reference front)")
        return (f"hypervolume grew {100 * self.growth:.2f} % over the last {self.window} generations: not converged, "
                "raise `optimizer.trials` (no reference front)")


def convergence(hypervolumes, reference: ReferenceFront | None = None, final_points=None,
                reference_point=None, window: int = WINDOW) -> Convergence:
    """Judge a run from its hypervolume per generation [n_gen] and, with a reference front, its
    final feasible front ``final_points`` [N, n_obj] at ``reference_point`` (the reference's)."""
    hv = [float(h) for h in hypervolumes if h is not None]
    growth = None
    if len(hv) > window:
        before, last = hv[-window - 1], hv[-1]
        growth = (last - before) / last if last > 0 else (0.0 if before == 0 else np.inf)
    if reference is not None and final_points is not None:
        ref_pt = reference.reference_point if reference_point is None else np.asarray(reference_point, float)
        share = hypervolume(final_points, ref_pt) / hypervolume(reference.points, ref_pt)
        return Convergence(share=share, growth=growth, window=window, converged=share >= 0.98)
    return Convergence(share=None, growth=growth, window=window, converged=growth is not None and growth < SETTLED)
