"""Samplers of the runner: optuna's (with small speed-ups) and a native NSGA-II.

* :func:`make_sampler` — the optuna sampler of ``Study.optimizer.algorithm`` (nsga2 / nsga3 /
  tpe / random). The ``Fast*`` subclasses change no result (tested: identical trials to the
  stock samplers): ``infer_relative_search_space`` returns our fixed space (what optuna would
  infer, sorted by name, single-valued distributions dropped); ``get_parent_population`` caches
  the parent list per generation in the order optuna's cached path returns it.
* :class:`NativeNSGAII` — optuna 5.1's ``NSGAIISampler`` (default uniform crossover, no
  mutation operator → resampling with its ``RandomSampler``, constrained domination) re-written
  for our fixed float/categorical space without per-trial optuna objects. It makes exactly the
  RNG calls of optuna's sampler in the same order, so a seeded run gives the same trials
  (``tests/optimize/test_native_nsga2.py`` compares it with the stock sampler; the default study's
  reference run checks it end to end). What it mirrors, per generation of asked trials:

  - the sampler generation of a trial: the highest ``NSGAIISampler:generation`` among COMPLETE
    trials, plus one once ``population_size`` COMPLETE trials carry it (FAIL ones do not count);
  - the parent population of generation ``h``: NSGA-II elite selection (constrained
    non-domination rank, crowding-distance sort of the last rank) of generation ``h − 1``'s
    COMPLETE trials followed by ``h − 1``'s parents, cached; the first child after computing it
    sees the selection order, every later one the trial order (optuna's study-attr cache);
  - each child on its own stream (``RandomState(seed)``): ``rand() < 0.9`` → binary tournament
    selection of two parents (the second from the rest), uniform crossover (categorical mask
    first, then the numerical one), retried while outside the space; else one random parent's
    params; then ``rand() ≥ 1 / n_params`` per param keeps it;
  - every param not set by the child (all in generation 0) from the random sampler's stream
    (a second ``RandomState(seed)``): one ``uniform`` per float, one per choice of a categorical
    (argmax), in suggest order.

  Only ``algorithm: nsga2`` with float (optionally stepped, not log) and categorical params uses
  it; everything else (and ``NATIVE_NSGA2 = False``) goes through optuna (:class:`OptunaProposer`).

Both proposers have one interface (used by :mod:`exodesign.optimize.loop`): ``add(trials)``
(finished trials of the history, in order), ``warm()``, ``reseed(seed)``, ``propose(B) → Batch``
(``X`` [B, n_var] m, ``S`` [B, n_size] indices or None), ``tell(batch, j, outcome)`` and
``finished(batch, slots) → [FrozenTrial]``.
"""
from __future__ import annotations

import math
import warnings
from datetime import datetime
from typing import Any

import numpy as np
import optuna
from optuna.distributions import CategoricalDistribution, FloatDistribution
from optuna.samplers import BaseGASampler, NSGAIIISampler, NSGAIISampler, RandomSampler, TPESampler
from optuna.trial import FrozenTrial, TrialState

from .optuna_private import (ga_generation_key, keep_ga_attr_names, study_id, study_storage, tell as _tell,
                             tpe_is_multivariate)

#: Use :class:`NativeNSGAII` for ``algorithm: nsga2`` (False: optuna's sampler, the test oracle).
NATIVE_NSGA2 = True
#: optuna's system attr of the NSGA-II generation (kept: the stored study is continuable by optuna).
GENERATION_KEY = "NSGAIISampler:generation"
CONSTRAINTS_PREFIX = "constraints:"


# ---- optuna samplers ----------------------------------------------------------------------------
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
    keep_ga_attr_names(_cls, _base)


class FastTPESampler(TPESampler):
    """Multivariate ``TPESampler`` for a fixed, known search space (same trials)."""

    def __init__(self, search_space: dict, **kwargs):
        super().__init__(**kwargs)
        self._fixed = _fixed_space(search_space)

    def infer_relative_search_space(self, study, trial):
        return dict(self._fixed) if tpe_is_multivariate(self, study) else {}


def _seed32(seed):
    return None if seed is None else int(seed) % (2 ** 32)


def make_sampler(algorithm: str, population_size: int, seed: int | None, search_space: dict):
    """The optuna sampler of ``Study.optimizer.algorithm``.

    nsga2 → NSGAIISampler(population_size, seed); nsga3 → NSGAIIISampler(population_size, seed);
    tpe → TPESampler(seed, multivariate=True); random → RandomSampler(seed). All of them read the
    constraints set with ``trial.set_constraint`` (optuna ≥ 5: NSGA-II/III by constrained
    domination, TPE as c-TPE; random ignores them).
    """
    seed = _seed32(seed)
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


def native_supported(algorithm: str, dists: dict) -> bool:
    return NATIVE_NSGA2 and algorithm == "nsga2" and all(
        isinstance(d, CategoricalDistribution) or (isinstance(d, FloatDistribution) and not d.log)
        for d in dists.values()) and bool(_fixed_space(dists))


class Batch:
    """Asked trials: X [B, n_var] (m), S [B, n_size] (indices) or None, the proposer's handles."""

    __slots__ = ("X", "S", "handles", "start", "told", "gen", "t_start")

    def __init__(self, X, S, handles, start):
        self.X, self.S, self.handles, self.start = X, S, handles, start
        self.told: dict[int, FrozenTrial | None] = {}   # None on the optuna path (its trials are in its working study)
        self.gen = None
        self.t_start = None


def _finished_trial(state, values, params, dists, outcome, sys_attrs, start, complete) -> FrozenTrial:
    return FrozenTrial(number=-1, state=state, value=None, values=values, datetime_start=start,
                       datetime_complete=complete, params=params, distributions=dists,
                       user_attrs=dict(outcome["attrs"]), system_attrs=sys_attrs, intermediate_values={},
                       trial_id=-1)


# ---- the optuna path ----------------------------------------------------------------------------
class OptunaProposer:
    """ask / suggest / tell on an in-memory optuna study (the working copy) with an optuna sampler."""

    def __init__(self, sampler, space, remake=None):
        self.space = space
        self.sampler = sampler
        self._remake = remake
        with _quiet():
            self.work = optuna.create_study(directions=["minimize"] * space.n_obj, sampler=sampler)

    def add(self, trials) -> None:
        if trials:
            self.work.add_trials(trials)

    def reseed(self, seed) -> None:
        self.sampler = self.work.sampler = self._remake(seed)

    def warm(self, generations=None, seed_of=None) -> None:
        """Recompute NSGA-II/III parent populations generation by generation (iteratively):
        1 … the last one (default), or the given ones, each with ``remake(seed_of(h))``."""
        warm_ga_sampler(self.sampler, self.work, generations,
                        None if seed_of is None else (lambda g: self._remake(seed_of(g))))

    def propose(self, B: int) -> Batch:
        space = self.space
        start = len(self.work.get_trials(deepcopy=False))
        trials = [self.work.ask() for _ in range(B)]
        X = np.empty((B, len(space.variables)))
        S = np.empty((B, len(space.sizes)), dtype=int) if space.sizes else None
        for i, trial in enumerate(trials):
            X[i] = [trial.suggest_float(n, lo, hi, step=st) for n, lo, hi, st in space.variables]
            if S is not None:                   # the space has sizes
                S[i] = [choices.index(trial.suggest_categorical(n, choices)) for n, choices in space.sizes]
        return Batch(X, S, trials, start)

    def tell(self, batch: Batch, j: int, outcome: dict, when=None) -> None:
        trial = batch.handles[j]
        for cname, g in outcome["constraints"]:
            trial.set_constraint(cname, g)
        for k, v in outcome["attrs"].items():
            trial.set_user_attr(k, v)
        if outcome["values"] is not None:
            _tell(self.work, trial, outcome["values"])
        else:
            _tell(self.work, trial, None, TrialState.FAIL)
        batch.told[j] = None

    def finished(self, batch: Batch, slots=None) -> list:
        trials = self.work.get_trials(deepcopy=False)
        return [trials[batch.start + j] for j in (range(len(batch.handles)) if slots is None else slots)]


def warm_ga_sampler(sampler, study, generations=None, sampler_of=None) -> None:
    """Recompute an optuna GA sampler's parent populations on ``study`` generation by generation
    (iteratively, so deep histories do not hit the recursion limit): 1 … the last generation of
    its COMPLETE trials (default) or the given ones, each with ``sampler_of(g)`` if given."""
    if not isinstance(sampler, BaseGASampler):
        return
    key = ga_generation_key(sampler)
    if generations is None:
        gens = [t.system_attrs.get(key) for t in study.get_trials(deepcopy=False, states=(TrialState.COMPLETE,))]
        generations = range(1, max((g for g in gens if g is not None), default=0) + 1)
    for g in generations:
        (sampler if sampler_of is None else sampler_of(g)).get_parent_population(study, g)


class _quiet:
    def __enter__(self):
        self.old = optuna.logging.get_verbosity()
        optuna.logging.set_verbosity(optuna.logging.WARNING)

    def __exit__(self, *exc):
        optuna.logging.set_verbosity(self.old)


# ---- the native NSGA-II -------------------------------------------------------------------------
class _Rec:
    """A trial of the history as NSGA-II sees it."""

    __slots__ = ("number", "complete", "values", "cons", "feasible", "penalty", "gen", "params", "constraints")

    def __init__(self, number, complete, values, constraints: dict, gen, params, scales: dict | None = None):
        self.number = number
        self.complete = complete
        self.values = values
        self.cons = len(constraints) > 0
        self.feasible = all(v <= 0 for v in constraints.values())
        # the total violation (optuna's: the plain sum; with scales, each violation over its scale)
        self.penalty = (sum(v for v in constraints.values() if v > 0) if scales is None
                        else sum(v / scales.get(k, 1.0) for k, v in constraints.items() if v > 0))
        self.gen = gen
        self.params = params
        self.constraints = constraints


def _pareto_front_unique_sorted(u: np.ndarray) -> np.ndarray:
    n, k = u.shape
    if k == 1:
        on = np.zeros(n, dtype=bool)
        on[0] = True
        return on
    if k == 2:
        cm = np.minimum.accumulate(u[:, 1])
        on = np.ones(n, dtype=bool)
        on[1:] = cm[1:] < cm[:-1]
        return on
    lv = u[:, 1:]
    on = np.zeros(n, dtype=bool)
    rem = np.arange(n)
    while len(rem):
        on[(top := rem[0])] = True
        rem = rem[np.any(lv[rem] < lv[top], axis=1)]
    return on


def _nondomination_rank(loss: np.ndarray) -> np.ndarray:
    """optuna's ``_calculate_nondomination_rank`` (n_below: all)."""
    if len(loss) == 0:
        return np.zeros(0, dtype=int)
    if loss.shape[1] == 1:
        _, ranks = np.unique(loss[:, 0], return_inverse=True)
        return ranks.reshape(-1)
    u, inv = np.unique(loss, return_inverse=True, axis=0)
    n_unique = u.shape[0]
    ranks = np.zeros(n_unique, dtype=int)
    rank = 0
    idx = np.arange(n_unique)
    while n_unique - idx.size < n_unique:
        on = _pareto_front_unique_sorted(u)
        ranks[idx[on]] = rank
        idx = idx[~on]
        u = u[~on]
        rank += 1
    ranks[idx] = rank
    return ranks[inv.reshape(-1)]


def _rank_population(pop: list, constrained: bool) -> list:
    if not pop:
        return []
    loss = np.array([r.values for r in pop], dtype=np.float64)
    if constrained:
        penalty = np.array([r.penalty for r in pop], dtype=np.float64)
        ranks = np.full(len(pop), -1, dtype=int)
        feas = penalty <= 0
        inf = penalty > 0
        ranks[feas] = _nondomination_rank(loss[feas])
        top = np.max(ranks[feas], initial=-1) + 1
        ranks[inf] = top + _nondomination_rank(penalty[inf][:, None])
    else:
        ranks = _nondomination_rank(loss)
    per_rank: list[list[Any]] = [[] for _ in range(int(max(ranks)) + 1)]
    for r, k in zip(pop, ranks):
        if k != -1:
            per_rank[k].append(r)
    return per_rank


def _crowding_distance_sort(pop: list) -> None:
    dist: dict = {}
    if pop:
        for i in range(len(pop[0].values)):
            pop.sort(key=lambda x: x.values[i])
            if pop[0].values[i] == pop[-1].values[i]:
                continue
            vs = [-math.inf] + [r.values[i] for r in pop] + [math.inf]
            v_min = next(x for x in vs if x != -math.inf)
            v_max = next(x for x in reversed(vs) if x != math.inf)
            width = v_max - v_min
            if width <= 0:
                width = 1.0
            for j in range(len(pop)):
                gap = 0.0 if vs[j] == vs[j + 2] else vs[j + 2] - vs[j]
                dist[pop[j].number] = dist.get(pop[j].number, 0.0) + gap / width
    pop.sort(key=lambda x: dist.get(x.number, 0.0))
    pop.reverse()


class _Parents:
    """A parent list as arrays: constrained-domination matrix, numerical params, categorical ones."""

    def __init__(self, recs: list, ns: "NativeNSGAII"):
        self.recs = recs
        self.n = n = len(recs)
        V = np.array([r.values for r in recs], dtype=np.float64).reshape(n, -1)
        le = np.all(V[:, None, :] <= V[None, :, :], axis=2)
        ne = np.any(V[:, None, :] != V[None, :, :], axis=2)
        plain = le & ne                                   # _dominates: all ≤ and not equal
        if any(r.cons for r in recs):
            f = np.array([r.feasible for r in recs])
            pen = np.array([r.penalty for r in recs], dtype=np.float64)
            dom = np.where(f[:, None] & f[None, :], plain,
                           np.where(f[:, None], True, np.where(f[None, :], False, pen[:, None] < pen[None, :])))
        else:
            dom = plain
        self.dom = dom.tolist()                           # D[a][b]: a constrained-dominates b
        self.num_names = [t[0] for t in ns.num]
        self.num = np.array([[float(r.params[name]) for name in self.num_names] for r in recs], dtype=np.float64) \
            .reshape(n, len(self.num_names))
        self.cats = [[r.params[name] for name in ns.cat_names] for r in recs]
        self.low = np.array([t[1] for t in ns.num], dtype=np.float64)
        self.high = np.array([t[2] for t in ns.num], dtype=np.float64)
        self.stepped = np.array([t[3] is not None for t in ns.num], dtype=bool)
        self.any_step = bool(self.stepped.any())
        self.step1 = np.array([t[3] if t[3] is not None else 1.0 for t in ns.num], dtype=np.float64)
        self.below = np.array([t[4] for t in ns.num], dtype=np.float64)
        self._dom_array = dom

    def reordered(self, recs: list) -> "_Parents":
        """The same parents in another order (``recs``: a permutation of ``self.recs``)."""
        if all(a is b for a, b in zip(recs, self.recs)):
            return self
        pos = {id(r): i for i, r in enumerate(self.recs)}
        perm = np.array([pos[id(r)] for r in recs], dtype=int)
        out = object.__new__(_Parents)
        out.__dict__.update(self.__dict__)
        out.recs = recs
        out._dom_array = self._dom_array[np.ix_(perm, perm)]
        out.dom = out._dom_array.tolist()
        out.num = self.num[perm]
        out.cats = [self.cats[i] for i in perm]
        return out


class NativeNSGAII:
    """optuna 5.1's NSGAIISampler, same RNG calls, for a fixed float/categorical space (module doc)."""

    #: constraint name → the violation that counts as 1 in the total (None: optuna's plain sum)
    scales: dict | None = None

    def __init__(self, population_size: int, seed, space, crossover_prob: float = 0.9, swapping_prob: float = 0.5):
        self.space = space
        self.pop_size = int(population_size)
        self.crossover_prob = crossover_prob
        self.swapping_prob = swapping_prob
        self.reseed(seed)
        self.history: list[_Rec] = []
        self._parents: dict[int, list] = {}          # generation → parents in trial order (optuna's study attr)
        self._max_gen = 0
        self._n_at_max = 0
        self._by_gen: dict[int, list] = {}           # sampler generation → its COMPLETE trials
        self.dists = dict(space.dists)
        fixed = _fixed_space(self.dists)
        self.fixed_names = list(fixed)
        self.cat_names = [n for n, d in fixed.items() if isinstance(d, CategoricalDistribution)]
        self.num = [(n, d.low, d.high, d.step, float(np.nextafter(d.high, d.high - 1))) for n, d in fixed.items()
                    if not isinstance(d, CategoricalDistribution)]
        # suggest order: variables, then sizes
        self.order = [n for n, *_ in space.variables] + [n for n, _ in space.sizes]
        self.single = {n: (d.low if isinstance(d, FloatDistribution) else d.choices[0])
                       for n, d in self.dists.items() if d.single()}
        # the random sampler's draws per param (suggest order): (name, kind, lows, highs, decode data)
        self._free: list[tuple[str, str, list[float], list[float], Any]] = []
        for n in self.order:
            d = self.dists[n]
            if n in self.single:
                continue
            if isinstance(d, CategoricalDistribution):
                self._free.append((n, "cat", [0.0] * len(d.choices), [1.0] * len(d.choices), d))
            elif d.step is None:
                self._free.append((n, "float", [float(d.low)], [float(d.high)],
                                   (float(np.nextafter(d.high, d.high - 1)),)))
            else:
                half = 0.5 * d.step
                self._free.append((n, "step", [float(d.low) - half], [float(d.high) + half], (d.low, d.high, d.step)))

    def reseed(self, seed) -> None:
        seed = _seed32(seed)
        self.rng = np.random.RandomState(seed)        # the child generation strategy's
        self.rs = np.random.RandomState(seed)         # the RandomSampler's

    # -- history ---------------------------------------------------------------------------------
    def _count(self, rec: _Rec) -> None:
        if rec.complete and rec.gen is not None:
            self._by_gen.setdefault(rec.gen, []).append(rec)
            if rec.gen > self._max_gen:
                self._max_gen, self._n_at_max = rec.gen, 1
            elif rec.gen == self._max_gen:
                self._n_at_max += 1

    def add(self, trials) -> None:
        for t in trials:
            rec = _Rec(len(self.history), t.state == TrialState.COMPLETE, t.values, t.constraints,
                       t.system_attrs.get(GENERATION_KEY), t.params, self.scales)
            self.history.append(rec)
            self._count(rec)

    def _population(self, gen: int) -> list:
        """The COMPLETE trials of sampler generation ``gen``, in trial order."""
        return sorted(self._by_gen.get(gen, ()), key=lambda r: r.number)

    def _parent_population(self, gen: int) -> list:
        """optuna's ``get_parent_population``: cached → trial order; computed now → selection order."""
        if gen == 0:
            return []
        hit = self._parents.get(gen)
        if hit is not None:
            return hit
        pop = self._population(gen - 1) + self._parent_population(gen - 1)
        elite = self._select_elite(pop)
        self._parents[gen] = sorted(elite, key=lambda r: r.number)
        return elite

    def _select_elite(self, pop: list) -> list:
        per_rank = _rank_population(pop, any(r.cons for r in pop))
        elite: list = []
        for individuals in per_rank:
            if len(elite) + len(individuals) < self.pop_size:
                elite.extend(individuals)
            else:
                n = self.pop_size - len(elite)
                _crowding_distance_sort(individuals)
                elite.extend(individuals[:n])
                break
        return elite

    def warm(self, generations=None, seed_of=None) -> None:
        if generations is None:
            generations = range(1, max((r.gen for r in self.history if r.complete and r.gen is not None),
                                       default=0) + 1)
        for g in generations:              # NSGA-II's selection draws no random numbers: seeds do not matter
            self._parent_population(g)

    # -- proposing -------------------------------------------------------------------------------
    def _child_fast(self, P: "_Parents") -> dict:
        """One child as optuna's ``NSGAIIChildGenerationStrategy`` makes it (same RNG calls, same
        values): ``rand() < crossover_prob`` → two binary tournaments (``choice(n)`` ≡
        ``randint(0, n)`` twice; the winner is the first candidate iff it constrained-dominates the
        second; the second parent among the others, in order), uniform crossover of the
        categorical then the numerical params (masks ``rand(k) ≥ swapping_prob``, values through
        optuna's transform: clipped below ``high``, or rounded to the step), retried while outside
        the space; else a random parent's params. Then ``rand() ≥ 1/n_params`` per param keeps it."""
        rng = self.rng
        n = P.n
        if rng.rand() < self.crossover_prob:
            D = P.dom
            while True:
                a, b = rng.randint(0, n), rng.randint(0, n)
                i0 = a if D[a][b] else b
                a, b = rng.randint(0, n - 1), rng.randint(0, n - 1)     # among the others, in order
                a += a >= i0
                b += b >= i0
                i1 = a if D[a][b] else b
                child = {}
                if self.cat_names:
                    masks = rng.rand(len(self.cat_names)) >= self.swapping_prob
                    c0, c1 = P.cats[i0], P.cats[i1]
                    for k, (name, m) in enumerate(zip(self.cat_names, masks)):
                        child[name] = c1[k] if m else c0[k]
                if self.num:
                    m = rng.rand(len(self.num)) >= self.swapping_prob
                    x = np.where(m, P.num[i1], P.num[i0])
                    v = np.where(P.stepped, np.clip(np.round((x - P.low) / P.step1) * P.step1 + P.low, P.low, P.high),
                                 np.minimum(x, P.below))
                    ok = bool(np.all((P.low <= v) & (v <= P.high)))
                    if ok and P.any_step:
                        k = (v - P.low) / P.step1
                        ok = bool(np.all(~P.stepped | (np.abs(k - np.round(k)) < 1.0e-8)))
                    child.update(zip(P.num_names, v.tolist()))
                else:
                    ok = True
                if ok:
                    break
        else:
            parent = P.recs[rng.randint(0, n)]
            child = {name: parent.params[name] for name in self.fixed_names}
        p = 1.0 / max(1.0, len(child))
        keep = rng.rand(len(child)) >= p
        return {name: v for (name, v), k in zip(child.items(), keep) if k}

    def propose(self, B: int) -> Batch:
        gen = self._max_gen + (1 if self._n_at_max >= self.pop_size else 0)
        return self._batch(self._proposals(B, gen), gen)

    def _proposals(self, B: int, gen: int) -> list[dict[str, Any]]:
        """The params of B children of sampler generation ``gen`` (optuna's children, then its
        random sampler for every param a child leaves unset)."""
        rel: list[dict[str, Any]] = [{} for _ in range(B)]
        if gen > 0 and B:
            first = self._parent_population(gen)
            if first:
                rest = self._parents[gen]
                ctx_rest = _Parents(rest, self)
                ctx_first = ctx_rest.reordered(first)
                for i in range(B):
                    rel[i] = self._child_fast(ctx_first if i == 0 else ctx_rest)
        # the random sampler: every param not from the child, in suggest order
        lows, highs, slots = [], [], []
        for i in range(B):
            r = rel[i]
            for item in self._free:
                if item[0] in r:
                    continue
                lows += item[2]
                highs += item[3]
                slots.append((i, item))
        if slots:
            u = self.rs.uniform(np.asarray(lows), np.asarray(highs)).tolist()
            pos = 0
            for i, (name, kind, lo, _, d) in slots:
                if kind == "cat":
                    k = len(lo)
                    seg = u[pos:pos + k]
                    rel[i][name] = d.choices[seg.index(max(seg))]      # argmax: the first maximum
                    pos += k
                    continue
                x = u[pos]
                pos += 1
                if kind == "float":
                    rel[i][name] = float(min(x, d[0]))
                else:
                    low, high, step = d
                    rel[i][name] = float(np.clip(np.round((x - low) / step) * step + low, low, high))
        return rel

    def _batch(self, rel: list, gen: int) -> Batch:
        """Asked trials of sampler generation ``gen`` with params ``rel`` (RUNNING until told)."""
        B = len(rel)
        space = self.space
        X = np.empty((B, len(space.variables)))
        S = np.empty((B, len(space.sizes)), dtype=int) if space.sizes else None
        handles = []
        for i in range(B):
            r = rel[i]
            params = {name: (r[name] if name in r else self.single[name]) for name in self.order}
            X[i] = [params[n] for n, *_ in space.variables]
            if S is not None:                   # the space has sizes
                S[i] = [choices.index(params[n]) for n, choices in space.sizes]
            rec = _Rec(len(self.history), False, None, {}, gen, params)    # RUNNING until told
            self.history.append(rec)
            handles.append(rec)
        batch = Batch(X, S, handles, handles[0].number if handles else len(self.history))
        batch.gen = gen
        batch.t_start = datetime.now()
        return batch

    def tell(self, batch: Batch, j: int, outcome: dict, when=None) -> None:
        """Finish slot j with its outcome; ``when``: its completion time (default: now)."""
        rec = batch.handles[j]
        cons = {f"{CONSTRAINTS_PREFIX}{c}": float(g) for c, g in outcome["constraints"]}
        sys_attrs = {GENERATION_KEY: batch.gen, **cons}
        constraints = {c: float(g) for c, g in outcome["constraints"]}
        values = None if outcome["values"] is None else [float(v) for v in outcome["values"]]
        state = TrialState.COMPLETE if values is not None else TrialState.FAIL
        fresh = _Rec(rec.number, values is not None, values, constraints, batch.gen, rec.params, self.scales)
        self.history[rec.number] = fresh
        self._count(fresh)
        batch.told[j] = _finished_trial(state, values, rec.params, self.dists, outcome, sys_attrs, batch.t_start,
                                        when or datetime.now())

    def finished(self, batch: Batch, slots=None) -> list:
        return [batch.told[j] for j in (range(len(batch.handles)) if slots is None else slots)]
