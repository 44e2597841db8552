"""The optimization runner: optuna ask-and-tell, one vectorised evaluation per generation.

Loop (one session of :func:`run_study`)::

    ask population_size trials        (sampler works on an in-memory optuna study: the working copy)
    evaluate them in ONE problem.evaluate(X [B, n_var], size_index [B, n_size]) call
    set_constraint(name, g) for every named constraint, a few user attrs, tell all
    write the generation to the persistent storage (one append + fsync for the journal)
    then report it (log, progress bar, hypervolume)

Why a working copy. optuna's samplers and storages do per-operation bookkeeping (each
``suggest`` is a storage write; optuna's journal backend fsyncs every operation: ≈ 200 trials/s).
The sampler therefore runs on an ``InMemoryStorage`` study, and each finished generation is
copied into the persistent study with ``Study.add_trials`` inside one journal batch
(:mod:`exodesign.optimize.storage`): one log line per trial, one fsync per generation. The
persistent study is a normal optuna study (params, distributions, values, constraints, the
sampler's system attrs, our user attrs), trial numbers equal the working copy's.

Persistence guarantees. A trial reaches the persistent storage once, finished (COMPLETE, or
FAIL when its objectives were not finite); progress and logs report a generation only after it
is persisted. A kill loses at most the generation being evaluated (never reported) and can cut
the last batch write; resuming truncates the partial line and keeps every whole trial before it.

Resume (``resume=True``): the persistent study is loaded, trials left RUNNING/WAITING by someone
else are marked FAIL (logged, kept in ``run.json``), the finished trials are copied into a new
working copy (numbers aligned), NSGA-II/III's parent populations are recomputed generation by
generation from the trials' ``NSGAIISampler:generation`` system attrs (deterministic, as optuna
itself does when its cache is missing; iteratively so deep histories do not hit the recursion
limit), the sampler is seeded with ``seed + n_finished`` so a resumed seeded study does not
re-propose the first session's points, and the loop continues until the *total* budget.

Speed (optuna 5.1): three sampler costs grow with the study and are removed by small subclasses
that change no result (tested: identical trials to the stock samplers):

* ``infer_relative_search_space`` recomputes the intersection search space and deep-copies it on
  every ask — our space is fixed and known, so the subclass returns it (sorted by name, single-
  valued distributions dropped, exactly what optuna would infer);
* ``BaseGASampler.get_parent_population`` scans every trial of the study on every ask
  (quadratic) — the subclass caches the list per generation, in the order optuna's cached path
  returns it;
* ``Study.tell`` deep-copies the finished trial it returns — the runner calls optuna's internal
  ``_tell_with_warning`` through :func:`exodesign.optimize.storage.tell`, the one module that uses
  optuna's private names (falls back to ``Study.tell`` if that moves).

Parameters are suggested with ``trial.suggest_float(name, low, high, step)`` (variables, metres;
``step`` None unless the study asks for a grid) and
``trial.suggest_categorical(name, size_names)`` (sizes); the values are kept as suggested (never
``trial.params``, which deep-copies).
"""
from __future__ import annotations

import contextlib
import logging
import math
import time
import warnings
from dataclasses import dataclass, field
from datetime import datetime, timezone
from pathlib import Path

import numpy as np
import optuna
from optuna.distributions import CategoricalDistribution, FloatDistribution
from optuna.samplers import NSGAIIISampler, NSGAIISampler, RandomSampler, TPESampler
from optuna.trial import TrialState

from .pareto import study_reference_point
from .progress import make_progress
from .storage import (RunFolderLock, SharedStore, StorageError, is_journal_url, open_storage, read_run_json,
                      run_storage_url, shown_url, stored_url, study_id, study_names, study_storage, tell,
                      write_run_json)

logger = logging.getLogger("exodesign.optimize")

RUN_FORMAT = "exodesign-run/1"


# ---- samplers ----------------------------------------------------------------------------------
def _fixed_space(search_space: dict) -> dict:
    return {k: d for k, d in sorted(search_space.items()) if not d.single()}


class _FixedSpaceGA:
    """Mixin for optuna's GA samplers: fixed relative search space, per-generation parent cache."""

    def _init_fast(self, search_space: dict) -> None:
        self._fixed = _fixed_space(search_space)
        self._parents: dict = {}

    def infer_relative_search_space(self, study, trial):
        return dict(self._fixed)

    def get_parent_population(self, study, generation):
        key = (id(study_storage(study)), study_id(study), generation)
        hit = self._parents.get(key)
        if hit is not None:
            return hit
        parents = super().get_parent_population(study, generation)
        # optuna returns the selection order the first time and the study order afterwards
        self._parents = {k: v for k, v in self._parents.items() if k[:2] == key[:2] and k[2] >= generation - 2}
        self._parents[key] = sorted(parents, key=lambda t: t.number)
        return parents


class FastNSGAIISampler(_FixedSpaceGA, NSGAIISampler):
    """``NSGAIISampler`` for a fixed, known search space (same trials, less bookkeeping)."""

    def __init__(self, search_space: dict, **kwargs):
        NSGAIISampler.__init__(self, **kwargs)
        self._init_fast(search_space)


class FastNSGAIIISampler(_FixedSpaceGA, NSGAIIISampler):
    """``NSGAIIISampler`` for a fixed, known search space (same trials, less bookkeeping)."""

    def __init__(self, search_space: dict, **kwargs):
        NSGAIIISampler.__init__(self, **kwargs)
        self._init_fast(search_space)


# BaseGASampler.__init_subclass__ names the system attrs after the subclass; keep optuna's names
# so the stored study stays readable (and continuable) by the stock samplers.
for _cls, _base in ((FastNSGAIISampler, NSGAIISampler), (FastNSGAIIISampler, NSGAIIISampler)):
    _cls._GENERATION_KEY = _base._GENERATION_KEY
    _cls._PARENT_CACHE_KEY_PREFIX = _base._PARENT_CACHE_KEY_PREFIX


class FastTPESampler(TPESampler):
    """Multivariate ``TPESampler`` for a fixed, known search space (same trials)."""

    def __init__(self, search_space: dict, **kwargs):
        super().__init__(**kwargs)
        self._fixed = _fixed_space(search_space)

    def infer_relative_search_space(self, study, trial):
        return dict(self._fixed) if self._is_multivariate(study) else {}


def make_sampler(algorithm: str, population_size: int, seed: int | None, search_space: dict):
    """The optuna sampler of ``Study.optimizer.algorithm``.

    nsga2 → NSGAIISampler(population_size, seed); nsga3 → NSGAIIISampler(population_size, seed);
    tpe → TPESampler(seed, multivariate=True); random → RandomSampler(seed). All of them read the
    constraints set with ``trial.set_constraint`` (optuna ≥ 5: NSGA-II/III by constrained
    domination, TPE as c-TPE; random ignores them).
    """
    seed = None if seed is None else int(seed) % (2 ** 32)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", optuna.exceptions.ExperimentalWarning)
        if algorithm == "nsga2":
            return FastNSGAIISampler(search_space, population_size=population_size, seed=seed)
        if algorithm == "nsga3":
            return FastNSGAIIISampler(search_space, population_size=population_size, seed=seed)
        if algorithm == "tpe":
            return FastTPESampler(search_space, seed=seed, multivariate=True)
        if algorithm == "random":
            return RandomSampler(seed=seed)
    raise ValueError(f"unknown algorithm {algorithm!r}")


# ---- results -----------------------------------------------------------------------------------
@dataclass(frozen=True)
class GenerationRecord:
    """One generation as the runner logged it."""

    generation: int              # 0-based over the whole study (continues after a resume)
    evaluations: int             # designs evaluated in this generation
    trials_total: int            # evaluated trials in the study after it (all sessions)
    feasible: int                # feasible designs of this generation
    feasible_total: int          # feasible trials in the study after it
    hypervolume: float | None    # of the feasible front so far (≥ 2 objectives), reference point below
    best: float | None           # single objective: best feasible value so far
    wall_s: float                # since the session started

    @property
    def feasible_share(self) -> float:
        return self.feasible / self.evaluations if self.evaluations else 0.0

    @property
    def feasible_share_total(self) -> float:
        return self.feasible_total / self.trials_total if self.trials_total else 0.0


@dataclass
class RunResult:
    """What :func:`run_study` did.

    ``study`` is the optuna Study opened on the persistent storage (all sessions' trials).
    ``n_trials`` counts evaluated trials (COMPLETE, or FAIL for non-finite objectives) of all
    sessions; trials that were marked FAIL because a killed process left them RUNNING are not
    counted.
    """

    study_name: str
    storage_url: str
    study: optuna.Study
    n_trials: int
    n_feasible: int
    wall_time_s: float
    generations: list
    status: str = "completed"
    stopped_by: str = "trials"         # "trials" | "time"
    seed: int = 0                      # the sampler seed of this session
    resumed_from: int = 0              # evaluated trials found when the session started
    run_dir: Path | None = None
    reference_point: np.ndarray | None = None
    notes: list = field(default_factory=list)

    @property
    def hypervolume(self) -> float | None:
        return self.generations[-1].hypervolume if self.generations else None

    @property
    def n_new(self) -> int:
        return self.n_trials - self.resumed_from


class _Front:
    """The feasible non-dominated set so far, its hypervolume (moocore) and best value."""

    def __init__(self, n_obj: int, ref: np.ndarray):
        self.n_obj = n_obj
        self.ref = ref
        self.points = np.empty((0, n_obj))

    def add(self, F: np.ndarray) -> None:
        F = np.asarray(F, dtype=float).reshape(-1, self.n_obj)
        if not len(F):
            return
        cand = np.vstack([self.points, F])
        if self.n_obj == 1:
            self.points = cand[[int(np.argmin(cand[:, 0]))]]
            return
        import moocore

        self.points = cand[moocore.is_nondominated(cand)]

    @property
    def hypervolume(self) -> float | None:
        if self.n_obj < 2:
            return None
        if not len(self.points):
            return 0.0
        import moocore

        return float(moocore.hypervolume(self.points, ref=self.ref))

    @property
    def best(self) -> float | None:
        if self.n_obj != 1 or not len(self.points):
            return None
        return float(self.points[0, 0])


# ---- helpers -----------------------------------------------------------------------------------
@contextlib.contextmanager
def _quiet_optuna():
    old = optuna.logging.get_verbosity()
    optuna.logging.set_verbosity(optuna.logging.WARNING)
    try:
        yield
    finally:
        optuna.logging.set_verbosity(old)


def _now() -> str:
    return datetime.now(timezone.utc).isoformat(timespec="seconds")


def _is_evaluated(t) -> bool:
    """A finished trial the runner evaluated (not one marked FAIL after a kill)."""
    return t.state.is_finished() and "generation" in t.user_attrs


def _is_feasible(t) -> bool:
    return t.state == TrialState.COMPLETE and all(v <= 0.0 for v in t.constraints.values())


def _space_signature(problem) -> dict:
    space = problem.space
    return {
        "format": RUN_FORMAT,
        "objectives": list(problem.objective_names),
        "constraints": list(problem.constraint_names),
        "variables": list(space.names),
        "bounds_m": np.asarray(space.bounds, float).tolist(),
        "sizes": {n: list(c) for n, (_, c) in zip(space.size_names, space.size_choices)},
    }


def _search_space(problem) -> tuple[list, list, dict]:
    space = problem.space
    bounds = np.asarray(space.bounds, dtype=float)
    steps = list(getattr(space, "steps", None) or [None] * len(space.names))
    variables = [(n, float(lo), float(hi), st) for n, (lo, hi), st in zip(space.names, bounds, steps)]
    sizes = [(n, tuple(c)) for n, (_, c) in zip(space.size_names, space.size_choices)]
    dists = {n: FloatDistribution(lo, hi, step=st) for n, lo, hi, st in variables}
    dists.update({n: CategoricalDistribution(c) for n, c in sizes})
    return variables, sizes, dists


# ---- the run -----------------------------------------------------------------------------------
def run_study(study, problem, run_dir, *, storage_url=None, resume: bool = False, seed: int | None = None,
              trials: int | None = None, time_budget_s: float | None = None, progress=None) -> RunResult:
    """Optimise ``problem`` for ``study``, persisting every finished generation; see the module doc.

    Parameters
    ----------
    study : exodesign.study.Study
        Its ``optimizer`` gives algorithm, population_size, trials, time_budget_s, seed; its
        ``storage`` a storage URL (``None``: the embedded journal ``run_dir/study.journal``).
    problem : Problem-like
        ``.space`` (``names``, ``bounds``, ``size_choices``, ``size_names``), ``objective_names``,
        ``constraint_names`` and ``evaluate(X, size_index) -> Evaluation`` (F minimised, G ≤ 0).
    run_dir : path
        The run folder; the runner writes only the journal (embedded storage) and ``run.json``.
    storage_url : str, optional
        Overrides ``study.storage``: any optuna RDB URL or ``journal:<path>``.
    resume : bool
        Continue the study in the storage (it must exist). Without it, an existing run refuses.
    seed, trials, time_budget_s : optional
        Override ``study.optimizer``'s. ``trials`` is the total over all sessions; the time budget
        is this session's wall time, checked before each generation (a generation is never cut
        on time; the last one is shortened to hit ``trials`` exactly).
    progress : None | bool | object
        None: a bar on stderr when it is a terminal; False: none; True: always.

    Raises
    ------
    StorageError
        The folder/storage already holds a run (fresh) or holds none (resume), the folder is in
        use by another run, or the study's design space changed since the run started.
    """
    t0 = time.perf_counter()
    started_at = _now()
    opt = study.optimizer
    base_seed = int(opt.seed if seed is None else seed)
    budget = opt.trials if trials is None else int(trials)
    time_budget = opt.time_budget_s if time_budget_s is None else float(time_budget_s)
    if budget is None and time_budget is None:
        raise ValueError("give a trials budget, a time budget or both")
    pop_size = int(opt.population_size)
    name = study.name
    run_dir = Path(run_dir)
    n_obj = len(problem.objective_names)
    ref = study_reference_point(study)
    variables, sizes, dists = _search_space(problem)
    constraint_names = list(problem.constraint_names)
    signature = _space_signature(problem)
    signature.update(algorithm=opt.algorithm, population_size=pop_size, seed=base_seed)
    if opt.deterministic:
        raise ValueError("the deterministic mode runs through exodesign.optimize.workers.run_workers")

    lock = RunFolderLock(run_dir).acquire()
    info = None
    session = None
    try:
        info = read_run_json(run_dir)
        url, embedded = run_storage_url(run_dir, info, name, storage_url or study.storage, resume)
        handle = open_storage(url, prepare=resume and is_journal_url(url))
        notes = list(handle.notes)
        for n in notes:
            logger.warning("%s: %s", run_dir, n)
        storage = handle.storage
        exists = name in study_names(storage)
        if not resume and exists:
            raise StorageError(f"storage {shown_url(url)} already holds a study named {name!r}; resume it (--resume) "
                               "or rename the study")
        if resume and not exists:
            raise StorageError(f"nothing to resume: storage {shown_url(url)} holds no study named {name!r}")

        with _quiet_optuna():
            if exists:
                persistent = optuna.load_study(study_name=name, storage=storage)
            else:
                with handle.batch():     # journal: study + signature in one append (a kill leaves both or neither)
                    persistent = optuna.create_study(study_name=name, storage=storage,
                                                     directions=["minimize"] * n_obj)
                    persistent.set_user_attr("exodesign", signature)
        if resume:
            _check_signature(persistent, signature, n_obj, url)

        # ---- what is already there -------------------------------------------------------
        old = persistent.get_trials(deepcopy=False)
        abandoned = [t for t in old if not t.state.is_finished()]
        if abandoned:
            for t in abandoned:
                storage.set_trial_state_values(t._trial_id, TrialState.FAIL)
            msg = (f"marked {len(abandoned)} trial(s) left {abandoned[0].state.name} by an earlier process as FAIL "
                   f"(numbers {[t.number for t in abandoned][:20]}); they are not counted toward the budget")
            logger.warning("%s: %s", run_dir, msg)
            notes.append(msg)
            old = persistent.get_trials(deepcopy=False)
        evaluated = [t for t in old if _is_evaluated(t)]
        n_done = len(evaluated)
        n_feasible = sum(_is_feasible(t) for t in evaluated)
        generation = 1 + max((int(t.user_attrs["generation"]) for t in evaluated), default=-1)
        sampler_seed = base_seed + n_done if resume else base_seed

        front = _Front(n_obj, ref)
        front.add([t.values for t in evaluated if _is_feasible(t)])

        sampler = make_sampler(opt.algorithm, pop_size, sampler_seed, dists)
        with _quiet_optuna():
            work = optuna.create_study(directions=["minimize"] * n_obj, sampler=sampler)
        if old:
            work.add_trials(old)
            _warm_ga_sampler(sampler, work)

        session = {"started_at": started_at, "stopped_at": None, "resumed_from": n_done if resume else None,
                   "sampler_seed": sampler_seed, "trials_done": n_done, "status": "running", "notes": notes}
        info = _run_info(info, name, url, embedded, opt.algorithm, pop_size, base_seed, budget, time_budget)
        info["sessions"].append(session)
        info.update(status="running", trials_done=n_done, n_feasible=n_feasible, stopped_at=None)
        write_run_json(run_dir, info)
        logger.info("%s: %s study %r, %s, population %d, %d trial(s) so far, budget %s trials / %s s, storage %s",
                    run_dir, "resuming" if resume else "starting", name, opt.algorithm, pop_size, n_done,
                    budget, time_budget, url)

        # ---- the generation loop ---------------------------------------------------------
        records = []
        bar = make_progress(progress, budget, initial=min(n_done, budget) if budget else n_done, desc=name)
        stopped_by = "trials"
        n_persisted = len(old)
        try:
            while True:
                if budget is not None and n_done >= budget:
                    stopped_by = "trials"
                    break
                if time_budget is not None and time.perf_counter() - t0 >= time_budget:
                    stopped_by = "time"
                    break
                B = pop_size if budget is None else min(pop_size, budget - n_done)
                rec = _generation(work, problem, B, generation, variables, sizes, constraint_names, front,
                                  n_obj)
                new = work.get_trials(deepcopy=False)[n_persisted:]
                if handle.kind == "rdb":       # one transaction of bulk INSERTs (add_trials: ORM work per row)
                    SharedStore(handle, study_id(persistent)).commit(new, None)
                else:
                    with handle.batch():
                        persistent.add_trials(new)
                n_persisted += len(new)
                if handle.kind == "journal":
                    n_stored = len(storage.get_all_trials(study_id(persistent), deepcopy=False))
                    if n_stored != n_persisted:
                        raise StorageError(f"storage {shown_url(url)}: study {name!r} has {n_stored} trials, expected "
                                           f"{n_persisted} — is another process writing to it?")
                n_done += rec["evaluations"]
                n_feasible += rec["feasible"]
                record = GenerationRecord(generation=generation, evaluations=rec["evaluations"], trials_total=n_done,
                                          feasible=rec["feasible"], feasible_total=n_feasible,
                                          hypervolume=front.hypervolume, best=front.best,
                                          wall_s=time.perf_counter() - t0)
                records.append(record)
                bar.update(record)
                logger.debug("gen %d: %d designs, %.0f%% feasible, %d total, hv %s", generation,
                             record.evaluations, 100 * record.feasible_share, n_done, record.hypervolume)
                generation += 1
        finally:
            bar.close()

        wall = time.perf_counter() - t0
        session.update(stopped_at=_now(), trials_done=n_done, status="completed", stopped_by=stopped_by,
                       wall_s=round(wall, 3))
        info.update(status="completed", stopped_at=session["stopped_at"], trials_done=n_done,
                    n_feasible=n_feasible, stopped_by=stopped_by)
        write_run_json(run_dir, info)
        with _quiet_optuna():
            result_study = optuna.load_study(study_name=name, storage=storage)
        logger.info("%s: %d trial(s) (%d feasible) in %.1f s, stopped by %s", run_dir, n_done, n_feasible, wall,
                    stopped_by)
        return RunResult(study_name=name, storage_url=url, study=result_study, n_trials=n_done,
                         n_feasible=n_feasible, wall_time_s=wall, generations=records, status="completed",
                         stopped_by=stopped_by, seed=sampler_seed, resumed_from=len(evaluated), run_dir=run_dir,
                         reference_point=ref, notes=notes)
    except BaseException as e:
        if session is not None and info is not None:
            status = "interrupted" if isinstance(e, KeyboardInterrupt) else "failed"
            session.update(stopped_at=_now(), status=status, error=f"{type(e).__name__}: {e}"[:500])
            info.update(status=status, stopped_at=session["stopped_at"])
            try:
                write_run_json(run_dir, info)
            except (OSError, StorageError):  # pragma: no cover — the original error matters more
                pass
        raise
    finally:
        lock.release()


def _run_info(info, name, url, embedded, algorithm, pop_size, seed, budget, time_budget) -> dict:
    info = dict(info or {})
    info.setdefault("format", RUN_FORMAT)
    info.setdefault("sessions", [])
    info.setdefault("started_at", _now())
    info.update(study_name=name, storage_url=stored_url(url), embedded=embedded, algorithm=algorithm,
                population_size=pop_size, seed=seed, budget={"trials": budget, "time_budget_s": time_budget})
    return info


def _check_signature(persistent, signature, n_obj, url) -> None:
    if len(persistent.directions) != n_obj or any(d != optuna.study.StudyDirection.MINIMIZE
                                                  for d in persistent.directions):
        raise StorageError(f"storage {shown_url(url)}: study {persistent.study_name!r} has {len(persistent.directions)} "
                           f"objective(s), the study file {n_obj}")
    stored = persistent.user_attrs.get("exodesign")
    if stored is None:
        raise StorageError(f"storage {shown_url(url)}: study {persistent.study_name!r} was not written by exodesign")
    for key in ("objectives", "constraints", "variables", "sizes", "algorithm", "population_size"):
        if stored.get(key) != signature.get(key):
            raise StorageError(f"cannot resume study {persistent.study_name!r}: its {key} changed since the run "
                               f"started ({stored.get(key)} → {signature.get(key)})")
    if bool(stored.get("deterministic", False)) != bool(signature.get("deterministic", False)):
        was = "deterministic" if stored.get("deterministic") else "free (not deterministic)"
        raise StorageError(f"cannot resume study {persistent.study_name!r}: it ran in the {was} mode; set "
                           f"optimizer.deterministic: {str(bool(stored.get('deterministic'))).lower()} in the study"
                           + (" (or give --deterministic)" if stored.get("deterministic") else ""))
    if not np.allclose(stored.get("bounds_m"), signature["bounds_m"], rtol=0, atol=1e-12):
        raise StorageError(f"cannot resume study {persistent.study_name!r}: variable bounds changed")


def _warm_ga_sampler(sampler, work) -> None:
    """Recompute NSGA-II/III parent populations generation by generation (iteratively)."""
    if not isinstance(sampler, _FixedSpaceGA):
        return
    key = sampler._get_generation_key()
    gens = [t.system_attrs.get(key) for t in work.get_trials(deepcopy=False, states=(TrialState.COMPLETE,))]
    top = max((g for g in gens if g is not None), default=0)
    for g in range(1, top + 1):
        sampler.get_parent_population(work, g)


def _generation(work, problem, B, generation, variables, sizes, constraint_names, front, n_obj,
                extra_attrs: dict | None = None) -> dict:
    """Ask B trials, evaluate them in one call, set constraints and attrs, tell all.

    ``extra_attrs``: more user attrs for every trial (the multi-worker runner's ``worker``)."""
    trials, X, S = propose(work, B, variables, sizes)
    outcomes = evaluate_outcomes(problem, X, S, generation, constraint_names, n_obj, extra_attrs)
    for trial, outcome in zip(trials, outcomes):
        apply_outcome(work, trial, outcome)
    feasible = [o["attrs"]["feasible"] for o in outcomes]
    front.add(np.asarray([o["values"] for o, f in zip(outcomes, feasible) if f], dtype=float).reshape(-1, n_obj))
    return {"evaluations": B, "feasible": int(sum(feasible))}


def propose(work, B, variables, sizes) -> tuple[list, np.ndarray, np.ndarray | None]:
    """Ask B trials of the working copy: (trials, X [B, n_var] m, size indices [B, n_size] or None)."""
    trials = [work.ask() for _ in range(B)]
    X = np.empty((B, len(variables)))
    S = np.empty((B, len(sizes)), dtype=int) if sizes else None
    for i, trial in enumerate(trials):
        X[i] = [trial.suggest_float(n, lo, hi, step=st) for n, lo, hi, st in variables]
        if sizes:
            S[i] = [choices.index(trial.suggest_categorical(n, choices)) for n, choices in sizes]
    return trials, X, S


def evaluate_outcomes(problem, X, S, generation, constraint_names, n_obj, extra_attrs=None) -> list[dict]:
    """Evaluate designs X [B, n_var] in one call: per design ``{"values": list | None (objectives
    not finite → FAIL), "constraints": [(name, g)], "attrs": user attrs}``."""
    B = len(X)
    ev = problem.evaluate(X, S)
    F = np.asarray(ev.F, dtype=float).reshape(B, n_obj)
    G = np.asarray(ev.G, dtype=float).reshape(B, len(constraint_names))
    G = np.where(np.isnan(G), np.inf, G)                 # an undefined constraint is violated
    finite = np.isfinite(F).all(axis=1)
    feasible = finite & np.all(G <= 0.0, axis=1)
    violation = np.clip(G, 0.0, None).sum(axis=1)
    rest = np.asarray(ev.rest_length, dtype=float).reshape(B, -1) if getattr(ev, "rest_length", None) is not None \
        else None
    out = []
    for i in range(B):
        attrs = {"generation": generation, "feasible": bool(feasible[i]),
                 "total_violation": float(violation[i]) if math.isfinite(violation[i]) else None}
        if rest is not None:
            attrs["rest_length_m"] = [float(v) if math.isfinite(v) else None for v in rest[i]]
        attrs.update(extra_attrs or {})
        if not finite[i]:
            attrs["fail_reason"] = "objective not finite"
        out.append({"values": F[i].tolist() if finite[i] else None,
                    "constraints": list(zip(constraint_names, G[i].tolist())), "attrs": attrs})
    return out


def stored_outcome(t, constraint_names) -> dict:
    """The outcome (as :func:`evaluate_outcomes` gives it) of a finished trial read from a storage."""
    c = t.constraints
    return {"values": list(t.values) if t.state == TrialState.COMPLETE else None,
            "constraints": [(n, c[n]) for n in constraint_names], "attrs": dict(t.user_attrs)}


def apply_outcome(work, trial, outcome) -> None:
    """Set an asked trial's constraints and user attrs and tell it (COMPLETE, or FAIL without values)."""
    for cname, g in outcome["constraints"]:
        trial.set_constraint(cname, g)
    for k, v in outcome["attrs"].items():
        trial.set_user_attr(k, v)
    if outcome["values"] is not None:
        tell(work, trial, outcome["values"])
    else:
        tell(work, trial, None, TrialState.FAIL)
