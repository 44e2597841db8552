"""The generation loop, shared by the single-process runner and the workers.

One generation::

    propose B designs                  (the proposer: native NSGA-II, or an optuna sampler on an
                                        in-memory working copy — exodesign.optimize.samplers)
    evaluate them in ONE problem.evaluate(X [B, n_var], size_index [B, n_size]) call
    tell the proposer every outcome    (values or FAIL, named constraints, user attrs)
    store the finished trials          (the store: LocalStore — one journal append, one RDB
                                        transaction; or the workers' SharedStore — atomically,
                                        never past the budget)
    take in the trials others stored   (workers; nothing for the local store)
    report it                          (GenerationRecord → log, progress bar, hypervolume)

:func:`run_generations` is that loop; :func:`runner.run_study` runs it on a :class:`LocalStore`,
:func:`workers.run_worker` on a :class:`SharedTrials` (several processes). The deterministic
mode of the workers (chunks of one generation claimed by several workers) uses the same
pieces — proposer, :func:`evaluate_outcomes`, the store — in its own schedule.
"""
from __future__ import annotations

import contextlib
import time
from dataclasses import dataclass
from datetime import datetime, timezone

import numpy as np
import optuna
from optuna.distributions import CategoricalDistribution, FloatDistribution
from optuna.trial import TrialState

from .optuna_private import study_id
from .storage import SharedStore, StorageError, is_evaluated_trial, shown_url

RUN_FORMAT = "exodesign-run/1"
#: User attr of a trial: each muscle's part of each objective [6][n_obj] (Problem.muscle_objectives).
MUSCLE_PARTS_ATTR = "muscle_objectives"


# ---- small pieces ----------------------------------------------------------------------------
@contextlib.contextmanager
def quiet_optuna():
    old = optuna.logging.get_verbosity()
    optuna.logging.set_verbosity(optuna.logging.WARNING)
    try:
        yield
    finally:
        optuna.logging.set_verbosity(old)


def now() -> str:
    return datetime.now(timezone.utc).isoformat(timespec="seconds")


def is_feasible(t) -> bool:
    return t.state == TrialState.COMPLETE and all(v <= 0.0 for v in t.constraints.values())


@dataclass(frozen=True)
class Space:
    """The optimisation problem as the proposers see it."""

    variables: list            # (name, low, high, step) [m]
    sizes: list                # (name, choices)
    dists: dict                # name → optuna distribution (variables, then sizes)
    constraint_names: list
    n_obj: int
    operators: str = "optuna"  # optimizer.operators: "exodesign" (DesignNSGAII) or "optuna" (NativeNSGAII)
    scales: dict | None = None # constraint name → its violation scale (Problem.violation_scales)
    blocks: tuple = ()         # (variable names, size names, constraint names, muscles) per muscle (Problem.muscle_blocks)
    base: dict | None = None   # the base design's params (variables and sizes)
    aggregates: tuple | None = None   # per objective "max" | "sum" of its muscles' parts (Problem.objective_aggregates)


def search_space(problem, operators: str = "exodesign") -> Space:
    """The problem as the proposers see it; ``operators`` is ``optimizer.operators``. A problem
    without ``violation_scales`` / ``muscle_blocks`` (a test problem) sums its violations plainly
    and varies every coordinate as one block."""
    space = problem.space
    bounds = np.asarray(space.bounds, dtype=float)
    steps = list(getattr(space, "steps", None) or [None] * len(space.names))
    variables = [(n, float(lo), float(hi), st) for n, (lo, hi), st in zip(space.names, bounds, steps)]
    sizes = [(n, tuple(c)) for n, (_, c) in zip(space.size_names, space.size_choices)]
    dists = {n: FloatDistribution(lo, hi, step=st) for n, lo, hi, st in variables}
    dists.update({n: CategoricalDistribution(c) for n, c in sizes})
    base = None
    if hasattr(space, "base_vector"):
        base = dict(zip(space.names, space.base_vector().tolist()))
        base.update({n: space.fixed_sizes[i] if space.fixed_sizes[i] in c else c[0]
                     for n, (i, c) in zip(space.size_names, space.size_choices)})
    return Space(variables, sizes, dists, list(problem.constraint_names), len(problem.objective_names),
                 operators=operators, scales=getattr(problem, "violation_scales", None),
                 blocks=problem.muscle_blocks() if hasattr(problem, "muscle_blocks") else (), base=base,
                 aggregates=getattr(problem, "objective_aggregates", None))


#: What may change between the sessions and workers of one stored study (refusals say it).
MAY_CHANGE = "budget, time limit and workers may change on resume; start a new run for another problem"


def problem_identity(problem) -> dict | None:
    """The problem's fingerprint as stored (``{"digest", "fields"}``,
    :func:`exodesign.optimize.fronts.problem_fingerprint` of the study and the searched wearers the
    problem was built from), or None for a problem without a study (a test problem)."""
    from .fronts import problem_fingerprint

    study, gaits = getattr(problem, "study", None), getattr(problem, "gaits", None)
    if study is None or gaits is None:
        return None
    space = getattr(problem, "space", None)
    return problem_fingerprint(study, {g: gd.gaitset for g, gd in gaits.items()}, base=getattr(space, "base", None),
                               tables=getattr(problem, "assist_tables", None)).to_json()


def space_signature(problem) -> dict:
    """The stored study's ``exodesign`` user attr (the runner and the workers add the search's
    settings): design space, objectives, constraints and, under ``problem``, the problem's
    fingerprint (:func:`problem_identity`)."""
    space = problem.space
    signature = {
        "format": RUN_FORMAT,
        "objectives": list(problem.objective_names),
        "constraints": list(problem.constraint_names),
        "variables": list(space.names),
        "bounds_m": np.asarray(space.bounds, float).tolist(),
        "sizes": {n: list(c) for n, (_, c) in zip(space.size_names, space.size_choices)},
    }
    identity = problem_identity(problem)
    if identity is not None:
        signature["problem"] = identity
    return signature


def check_signature(persistent, signature, n_obj, url) -> None:
    """Refuse to continue (resume, or join as a worker) a stored study whose problem, design space,
    objectives or search settings changed: one line naming the first differing field.

    The problem is compared by its fingerprint (``signature["problem"]``, :func:`problem_identity`);
    a study stored by an exodesign without one (before the fingerprint) is refused: its record
    cannot tell whether limits, margins, fit draws or wearers are the same."""
    if len(persistent.directions) != n_obj or any(d != optuna.study.StudyDirection.MINIMIZE
                                                  for d in persistent.directions):
        raise StorageError(f"storage {shown_url(url)}: study {persistent.study_name!r} has {len(persistent.directions)} "
                           f"objective(s), the study file {n_obj}")
    stored = persistent.user_attrs.get("exodesign")
    if stored is None:
        raise StorageError(f"storage {shown_url(url)}: study {persistent.study_name!r} was not written by exodesign")
    mine = signature.get("problem")
    if mine is not None and not isinstance(stored.get("problem"), dict):
        raise StorageError(f"cannot continue study {persistent.study_name!r} in {shown_url(url)}: it was stored by an "
                           "older exodesign, which did not record the problem's identity (limits, margins, fit draws, "
                           "wearers), so it cannot be continued; start a new run (another --out or study name)")
    if mine is not None:
        from .fronts import first_difference

        # before the space below: the study field that changed is the cause, a changed space its consequence.
        # Value by value (the digest would also tell a 1 from a 1.0)
        differs = first_difference(stored["problem"].get("fields") or {}, mine["fields"])
        if differs is not None:
            key, change = differs
            raise StorageError(f"cannot continue study {persistent.study_name!r} in {shown_url(url)}: this is another "
                               f"problem than the one stored, {key}: {change}; {MAY_CHANGE}")
    for key in ("objectives", "constraints", "variables", "sizes", "algorithm", "operators", "population_size"):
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


def run_info(info, name, url, embedded, algorithm, pop_size, seed, budget, time_budget) -> dict:
    from .storage import stored_url

    info = dict(info or {})
    info.setdefault("format", RUN_FORMAT)
    info.setdefault("sessions", [])
    info.setdefault("started_at", now())
    info.update(study_name=name, storage_url=stored_url(url), embedded=embedded, algorithm=algorithm,
                population_size=pop_size, seed=seed, budget={"trials": budget, "time_budget_s": time_budget})
    return info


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


class Front:
    """The feasible non-dominated set so far, its hypervolume (moocore) and best value."""

    def __init__(self, n_obj: int, ref: np.ndarray):
        self.n_obj = n_obj
        self.ref = ref
        self.points = np.empty((0, n_obj))

    def add(self, F) -> None:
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


# ---- evaluating ------------------------------------------------------------------------------
def evaluate_outcomes(problem, X, S, generation, constraint_names, n_obj, extra_attrs=None) -> list[dict]:
    """Evaluate designs X [B, n_var] in one call: per design ``{"values": list | None (objectives
    not finite → FAIL), "constraints": [(name, g)], "attrs": user attrs, "feasible": bool}``.

    User attrs: ``generation`` (the runner's, 0-based over the study; it also marks a trial as
    evaluated by exodesign), ``extra_attrs`` (the workers' ``worker``), ``fail_reason`` on FAIL,
    ``muscle_objectives`` (:meth:`Problem.muscle_objectives`, [6][n_obj], where the objectives have
    per-muscle parts: what the search recombines muscles by).
    Feasibility and the total violation follow from the named constraints (the trials table
    derives them); rest lengths from the design (the report re-evaluates it)."""
    B = len(X)
    ev = problem.evaluate(X, S)
    parts = problem.muscle_objectives(ev) if hasattr(problem, "muscle_objectives") else None
    F = np.asarray(ev.F, dtype=float).reshape(B, n_obj)
    G = np.asarray(ev.G, dtype=float).reshape(B, len(constraint_names))
    G = np.where(np.isnan(G), np.inf, G)                 # an undefined constraint is violated
    finite = np.isfinite(F).all(axis=1)
    feasible = finite & np.all(G <= 0.0, axis=1)
    out = []
    Fl, Gl = F.tolist(), G.tolist()
    for i in range(B):
        attrs = {"generation": generation}
        attrs.update(extra_attrs or {})
        if not finite[i]:
            attrs["fail_reason"] = "objective not finite"
        elif parts is not None:
            attrs[MUSCLE_PARTS_ATTR] = parts[i].tolist()
        out.append({"values": Fl[i] if finite[i] else None, "constraints": list(zip(constraint_names, Gl[i])),
                    "attrs": attrs, "feasible": bool(feasible[i])})
    return out


def stored_outcome(t, constraint_names) -> dict:
    """The outcome (as :func:`evaluate_outcomes` gives it) of a finished trial read from a storage."""
    c = t.constraints
    return {"values": list(t.values) if t.state == TrialState.COMPLETE else None,
            "constraints": [(n, c[n]) for n in constraint_names], "attrs": dict(t.user_attrs),
            "feasible": is_feasible(t)}


# ---- stores ----------------------------------------------------------------------------------
class LocalStore:
    """The persistent study of a single-process run: every generation in one write.

    journal: one append of optuna create-trial records, no replay (:func:`journal_append_trials`);
    RDB: one transaction of bulk INSERTs; any other storage object: ``Study.add_trials``."""

    def __init__(self, handle, persistent, url, name, n_stored: int):
        self.handle = handle
        self.persistent = persistent
        self.url = url
        self.name = name
        self.sid = study_id(persistent)
        self.n_stored = n_stored

    def commit(self, trials: list, budget=None) -> list[int]:
        from .journal import WORKER_ID
        from .optuna_private import journal_append_trials

        h = self.handle
        if h.kind == "rdb":
            numbers = SharedStore(h, self.sid).commit(trials, None)
        elif h.kind == "journal":
            def other_writer(n):
                return StorageError(f"storage {shown_url(self.url)}: study {self.name!r} has {n} trials, expected "
                                    f"{self.n_stored} — is another process writing to it?")

            with h.backend.locked():
                numbers = journal_append_trials(h.storage, h.backend, self.sid, trials, WORKER_ID,
                                                expect=self.n_stored, on_mismatch=other_writer)
        else:
            n0 = len(self.persistent.get_trials(deepcopy=False))
            self.persistent.add_trials(trials)
            numbers = list(range(n0, n0 + len(trials)))
        self.n_stored += len(numbers)
        return numbers

    def take_in(self, own_numbers) -> tuple[int, list]:
        return len(own_numbers), []


class SharedTrials:
    """The workers' store: :class:`SharedStore` commits (atomic, never past the budget) and the
    trials the other workers stored since the last look."""

    def __init__(self, store: SharedStore):
        self.store = store
        self.own: set[int] = set()

    def commit(self, trials: list, budget=None) -> list[int]:
        numbers = self.store.commit(trials, budget)
        self.own.update(numbers)
        return numbers

    def take_in(self, own_numbers=()) -> tuple[int, list]:
        """(own trials seen stored, the others' evaluated trials)."""
        new, n_own = self.store.new_trials(self.own)
        return n_own, [t for t in new if is_evaluated_trial(t)]


# ---- the loop --------------------------------------------------------------------------------
@dataclass
class LoopState:
    n_eval: int = 0            # evaluated trials in the study (all writers)
    n_feasible: int = 0
    gen: int = 0               # the next generation's number (user attr "generation")


def absorb(proposer, front: Front, state: LoopState, trials: list, n_obj: int) -> None:
    """Take in evaluated trials stored by others (or by earlier sessions)."""
    feasible = []
    for t in trials:
        state.n_eval += 1
        state.gen = max(state.gen, 1 + int(t.user_attrs.get("generation", -1)))
        if is_feasible(t):
            feasible.append(t.values)
    state.n_feasible += len(feasible)
    front.add(np.asarray(feasible, dtype=float).reshape(-1, n_obj))
    if proposer is not None:
        proposer.add(trials)


def run_generations(proposer, problem, space: Space, store, state: LoopState, front: Front, *, pop_size: int,
                    budget, time_budget, t0: float, bar=None, extra_attrs=None, timings=None, logger=None):
    """Generations until the budget is stored (or the time budget is spent, checked before each
    generation; a generation is never cut on time, the last one is shortened to hit the budget).

    Returns (GenerationRecords, stopped_by "trials" | "time", trials stored, trials dropped)."""
    timings = timings if timings is not None else {"generate": 0.0, "commit": 0.0, "sync": 0.0}
    records: list[GenerationRecord] = []
    written, dropped = 0, 0
    while True:
        if budget is not None and state.n_eval >= budget:
            return records, "trials", written, dropped
        if time_budget is not None and time.perf_counter() - t0 >= time_budget:
            return records, "time", written, dropped
        B = pop_size if budget is None else min(pop_size, budget - state.n_eval)
        gen, before = state.gen, state.n_eval
        t_gen = time.perf_counter()
        batch = proposer.propose(B)
        outcomes = evaluate_outcomes(problem, batch.X, batch.S, gen, space.constraint_names, space.n_obj, extra_attrs)
        told = datetime.now()                   # the generation's designs finish together
        for j, o in enumerate(outcomes):
            proposer.tell(batch, j, o, told)
        mine = proposer.finished(batch)
        n_feas = sum(o["feasible"] for o in outcomes)
        front.add(np.asarray([o["values"] for o in outcomes if o["feasible"]], dtype=float).reshape(-1, space.n_obj))
        t_commit = time.perf_counter()
        timings["generate"] += t_commit - t_gen
        numbers = store.commit(mine, budget)
        t_sync = time.perf_counter()
        timings["commit"] += t_sync - t_commit
        written += len(numbers)
        dropped += len(mine) - len(numbers)
        if len(numbers) < len(mine) and logger is not None:
            logger.info("the budget filled while generation %d was evaluated; %d of its %d designs stored, %d dropped",
                        gen, len(numbers), len(mine), len(mine) - len(numbers))
        state.n_feasible += sum(outcomes[i]["feasible"] for i in range(len(numbers)))
        n_own, foreign = store.take_in(numbers)
        state.n_eval += n_own
        absorb(proposer, front, state, foreign, space.n_obj)
        timings["sync"] += time.perf_counter() - t_sync
        state.gen = max(state.gen, gen + 1)
        record = GenerationRecord(generation=gen, evaluations=state.n_eval - before, trials_total=state.n_eval,
                                  feasible=n_feas, feasible_total=state.n_feasible, hypervolume=front.hypervolume,
                                  best=front.best, wall_s=time.perf_counter() - t0)
        records.append(record)
        if bar is not None:
            bar.update(record)
        if logger is not None:
            logger.debug("gen %d: %d designs, %.0f%% feasible, %d total, hv %s", gen, record.evaluations,
                         100 * record.feasible_share, state.n_eval, record.hypervolume)
        if len(numbers) < len(mine):
            return records, "trials", written, dropped
