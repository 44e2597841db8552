"""Reference fronts: the best known feasible front of a problem, and how converged a run is.

A reference front (``exodesign/data/fronts/<study name>.json``, written by ``bench/search.py
--reference``) holds the non-dominated feasible objective vectors of long runs of one problem. It
applies to a run only when the run's problem is the same: :func:`problem_digest` (SHA-256 of
the study's problem — everything but its name, description, optimizer budget and operators,
storage and output — with the seeds of its fit draws and held-out split resolved, and the
searched wearers by dataset and subject id).

:func:`convergence` says, for a run's final feasible front, its hypervolume as a share of the
reference front's (moocore, at the study's reference point) when a reference applies; else whether
the hypervolume still grew over the last ``window`` generations.
"""
from __future__ import annotations

import hashlib
import json
from dataclasses import dataclass
from importlib import resources

import numpy as np

__all__ = ["FRONT_FORMAT", "ReferenceFront", "problem_digest", "load_reference_front", "hypervolume",
           "convergence", "Convergence"]

FRONT_FORMAT = "exodesign-front/1"
#: Generations over which a run without a reference front must still improve to be "converging".
WINDOW = 10
#: Relative hypervolume growth over the window below which a run counts as settled.
SETTLED = 1e-3


def problem_digest(study, gaits: dict | None = None) -> str:
    """SHA-256 (hex) of what defines a study's problem (module docstring).

    Parameters
    ----------
    study : Study
    gaits : dict gait → GaitSet of the searched wearers (``Problem.gaits`` values' ``gaitset``), or None
    """
    d = study.model_dump(mode="json", exclude={"name", "description", "optimizer", "storage", "output"})
    seed = study.optimizer.seed
    if d.get("robustness") is not None:
        d["robustness"]["seed"] = seed if d["robustness"].get("seed") is None else d["robustness"]["seed"]
    if d.get("holdout") is not None:
        d["holdout"]["seed"] = seed if d["holdout"].get("seed") is None else d["holdout"]["seed"]
    if gaits:
        d["wearers"] = {g: [f"{r.dataset}/{r.subject_id}" for r in gs.subjects.itertuples()]
                        for g, gs in sorted(gaits.items())}
    text = json.dumps(d, sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(text.encode()).hexdigest()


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


def hypervolume(points, reference_point) -> float:
    """Hypervolume [product of the objectives' units] of points [N, n_obj] (minimised) up to
    ``reference_point`` [n_obj] (moocore); points beyond it count for nothing."""
    import moocore

    P = np.asarray(points, float).reshape(-1, len(reference_point))
    P = P[np.all(P < np.asarray(reference_point, float), axis=1)]
    return float(moocore.hypervolume(P, ref=np.asarray(reference_point, float))) if len(P) else 0.0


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
            verdict = "converged" if self.converged else "not converged: raise `optimizer.trials`"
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
