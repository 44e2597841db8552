"""NSGA-II for the design problem (``optimizer.operators: exodesign``) and the choice of a run's proposer.

:class:`DesignNSGAII` keeps NSGA-II's generations, elite selection and crowding of
:class:`exodesign.optimize.samplers.NativeNSGAII` and changes what the problem's structure asks
to change:

* **Feasibility first on comparable violations** — a trial's total violation is Σ max(0, g)/scale
  (``Problem.violation_scales``), so no constraint family drowns the others in the constrained
  domination of the tournaments and of the elite selection.
* **A start at the base design** — the first trial of a run is the base design (``Space.base``,
  clipped into the bounds by ``search_space``); the rest of generation 0 is uniform over the box.
* **Variation by muscle** — the ``sizing.``, ``moment_arm.`` and ``torque.`` constraints of a
  muscle depend on its own coordinates only (``Problem.muscle_blocks``; with fit draws nearly,
  the draws left out being chosen for all muscles together). For each muscle, a child
  takes the coordinates of the parent that keeps that muscle's constraints when only one does (or
  of the less-violating parent when neither does) — the repair — and otherwise mixes the two
  parents' coordinates by simulated binary crossover (SBX, Deb & Agrawal 1995, η_c); then every
  coordinate is mutated with probability 1/n by the bounded polynomial mutation (Deb & Goyal
  1996, η_m). Sizes go with their muscle and are resampled with the same probability.
* **Recombination by muscle** — where every objective is a peak over the muscles (the peak
  velocities) but one that is their sum (the volume) (``Problem.objective_aggregates``), each
  trial stores its muscles' parts (``muscle_objectives``); half of the children are then made
  muscle by muscle from the archive of non-dominated muscles seen so far: bounds τ on the peak
  objectives (a feasible parent's values, or a point drawn in the box of theirs, reaching 10 % of
  its span below it) and, for each
  muscle, the archived one of least volume within them — the ε-constraint optimum over the
  archived muscles, since the parts add up exactly (up to the fit draws' coupling) — then, in half
  of them, one muscle's coordinates mutated (each with probability 1/its count: a new variant of
  one muscle among good ones), and every child mutated as above.

Every random number comes from the sampler's ``RandomState`` streams, in a fixed order, and the
powers go through the C library (:func:`exodesign.numerics.power`, not numpy's SIMD ones): the
same seed gives the same trials on any CPU (and the deterministic mode's per-generation reseeding
applies).
The SBX and polynomial mutation are pymoo's bounded forms (``pymoo.operators.crossover.sbx``,
``pymoo.operators.mutation.pm``), written here on those streams.
"""
from __future__ import annotations

from typing import Any

import numpy as np

from ..numerics import power
from . import samplers
from .loop import MUSCLE_PARTS_ATTR
from .samplers import NativeNSGAII, OptunaProposer, _Parents

__all__ = ["DesignNSGAII", "make_proposer", "sbx", "polynomial_mutation"]

#: SBX distribution index η_c and polynomial-mutation index η_m (pymoo's NSGA-II defaults).
ETA_CROSSOVER = 15.0
ETA_MUTATION = 20.0


def sbx(rng: np.random.RandomState, x0: np.ndarray, x1: np.ndarray, low: np.ndarray, high: np.ndarray,
        eta: float = ETA_CROSSOVER, prob_var: float = 0.5) -> np.ndarray:
    """One child of bounded simulated binary crossover of parents x0, x1 [n] within [low, high].

    Each coordinate crosses with probability ``prob_var`` (where the parents differ); of the two
    SBX offspring one is taken at random. Draws ``rng.rand(n)`` three times."""
    do, u, pick = rng.rand(len(x0)), rng.rand(len(x0)), rng.rand(len(x0))
    y1, y2 = np.minimum(x0, x1), np.maximum(x0, x1)
    span = y2 - y1
    cross = (do < prob_var) & (span > 1e-14)
    span = np.where(cross, span, 1.0)

    def betaq(beta):
        alpha = 2.0 - power(beta, -(eta + 1.0))
        return np.where(u <= 1.0 / alpha, power(u * alpha, 1.0 / (eta + 1.0)),
                        power(1.0 / np.maximum(2.0 - u * alpha, 1e-300), 1.0 / (eta + 1.0)))

    c1 = 0.5 * (y1 + y2 - betaq(1.0 + 2.0 * (y1 - low) / span) * span)
    c2 = 0.5 * (y1 + y2 + betaq(1.0 + 2.0 * (high - y2) / span) * span)
    child = np.clip(np.where(pick < 0.5, c1, c2), low, high)
    return np.where(cross, child, x0)


def polynomial_mutation(rng: np.random.RandomState, x: np.ndarray, low: np.ndarray, high: np.ndarray,
                        prob: float, eta: float = ETA_MUTATION) -> np.ndarray:
    """Bounded polynomial mutation of x [n] within [low, high], each coordinate with probability
    ``prob``. Draws ``rng.rand(n)`` twice."""
    do, r = rng.rand(len(x)), rng.rand(len(x))
    width = np.where(high > low, high - low, 1.0)
    d1, d2 = (x - low) / width, (high - x) / width
    p = 1.0 / (eta + 1.0)
    lo_side = 2.0 * r + (1.0 - 2.0 * r) * power(1.0 - d1, eta + 1.0)
    hi_side = 2.0 * (1.0 - r) + 2.0 * (r - 0.5) * power(1.0 - d2, eta + 1.0)
    dq = np.where(r < 0.5, power(lo_side, p) - 1.0, 1.0 - power(hi_side, p))
    return np.where(do < prob, np.clip(x + dq * width, low, high), x)


class DesignNSGAII(NativeNSGAII):
    """NSGA-II with the design problem's operators (module docstring).

    Parameters
    ----------
    population_size : int
    seed : int or None
    space : exodesign.optimize.loop.Space (with ``scales``, ``blocks`` and ``base``)
    crossover_prob : share of children made by crossover (the rest: a copy of one parent, mutated)
    """

    #: share of children made muscle by muscle from the archives of muscles (:meth:`_recombined`)
    recombine_share: float = 0.5
    #: how far below the feasible parents' values the drawn bounds reach (a share of their span)
    tau_below: float = 0.1
    #: share of recombined children in which one muscle's coordinates are mutated (each with 1/its count)
    block_mutation: float = 0.5

    def __init__(self, population_size: int, seed, space, crossover_prob: float = 0.9,
                 eta_crossover: float = ETA_CROSSOVER, eta_mutation: float = ETA_MUTATION):
        self.scales = dict(space.scales or {})
        super().__init__(population_size, seed, space, crossover_prob=crossover_prob)
        self.eta_c, self.eta_m = float(eta_crossover), float(eta_mutation)
        names = [t[0] for t in self.num]
        self.low = np.array([t[1] for t in self.num], dtype=np.float64)
        self.high = np.array([t[2] for t in self.num], dtype=np.float64)
        self.step = [t[3] for t in self.num]
        self.base = dict(space.base or {})
        self.blocks = []                      # (num indices, cat indices, constraint names)
        self.block_muscles: list[tuple] = []  # the muscles each block moves
        placed: set[str] = set()
        for var, sizes, cons, muscles in space.blocks:
            num = [names.index(v) for v in var if v in names]
            cat = [self.cat_names.index(c) for c in sizes if c in self.cat_names]
            self.blocks.append((np.array(num, dtype=int), cat, tuple(cons)))
            self.block_muscles.append(tuple(muscles))
            placed.update(var)
            placed.update(sizes)
        loose = [k for k, n in enumerate(names) if n not in placed]
        loose_cat = [k for k, n in enumerate(self.cat_names) if n not in placed]
        agg = space.aggregates
        # recombination needs every coordinate in a muscle's block and objectives that are peaks
        # over the muscles, but one that is a sum
        self.aggregates = agg if (agg is not None and not loose and not loose_cat and agg.count("sum") == 1
                                  and "max" in agg) else None
        if loose or loose_cat:
            self.blocks.append((np.array(loose, dtype=int), loose_cat, ()))
        self.n_params = max(1, len(names) + len(self.cat_names))
        # trial number → (does each block keep its constraints [n_blocks], each block's objective
        # parts [n_blocks, n_obj]), set once when the trial is finished (what the archives are made of)
        self.muscles: dict[int, tuple[np.ndarray, np.ndarray]] = {}

    # -- history: the muscles' objective parts ----------------------------------------------------
    def add(self, trials) -> None:
        start = len(self.history)
        super().add(trials)
        for k, t in enumerate(trials):
            self._keep_muscles(start + k, t.user_attrs.get(MUSCLE_PARTS_ATTR))

    def tell(self, batch, j: int, outcome: dict, when=None) -> None:
        super().tell(batch, j, outcome, when)
        self._keep_muscles(batch.handles[j].number, outcome["attrs"].get(MUSCLE_PARTS_ATTR))

    def _keep_muscles(self, number: int, parts) -> None:
        """Record a finished trial's muscles: per block, whether it keeps its own constraints and
        its part of each objective (the largest or the sum over the block's muscles)."""
        rec = self.history[number]
        if parts is None or not rec.complete or self.aggregates is None:
            return
        p = np.asarray(parts, dtype=np.float64)                                # [6, n_obj]
        is_max = np.array([a == "max" for a in self.aggregates])
        ok = np.array([self._violation(rec, cons) <= 0.0 for _, _, cons in self.blocks])
        m = np.stack([np.where(is_max, p[list(mu)].max(axis=0), p[list(mu)].sum(axis=0))
                      for mu in self.block_muscles])
        self.muscles[number] = (ok, m)

    def _archives(self) -> list | None:
        """Per block: (trial numbers [n], objective parts [n, n_obj]) of the non-dominated muscles
        seen so far that keep their own constraints; None when a block has none."""
        import moocore

        numbers = np.array(sorted(self.muscles), dtype=int)                    # trial order
        if not len(numbers):
            return None
        ok = np.stack([self.muscles[n][0] for n in numbers])                   # [n, n_blocks]
        m = np.stack([self.muscles[n][1] for n in numbers])                    # [n, n_blocks, n_obj]
        out = []
        for b in range(len(self.block_muscles)):
            keep = ok[:, b]
            if not keep.any():
                return None
            mb = m[keep, b, :]
            nd = moocore.is_nondominated(mb)                                   # one of equal points
            out.append((numbers[keep][nd], mb[nd]))
        return out

    def _recombined(self, P: _Parents, archives: list) -> dict[str, Any] | None:
        """A child made muscle by muscle from the archives: every peak objective bounded by τ (a
        feasible parent's values, or a point drawn in the box of the feasible parents' values), each
        muscle the archived one of least part in the sum objective within those bounds (the
        ε-constraint optimum over the archived muscles when the parts add up exactly), else the one
        nearest to them; then mutated. None without a feasible parent."""
        rng = self.rng
        F = np.array([r.values for r in P.recs if r.feasible], dtype=np.float64)
        if not len(F):
            return None
        agg = self.aggregates or ()
        is_max = np.array([a == "max" for a in agg])
        j_sum = agg.index("sum")
        if rng.rand() < 0.5:
            tau = F[rng.randint(0, len(F))]
        else:
            lo, hi = F.min(axis=0), F.max(axis=0)
            lo = lo - self.tau_below * (hi - lo)
            tau = lo + rng.rand(len(lo)) * (hi - lo)
        child: dict[str, Any] = {}
        for (num, cat, _), (numbers, m) in zip(self.blocks, archives):
            excess = (m[:, is_max] / np.maximum(tau[is_max], 1e-300)).max(axis=1)
            inside = excess <= 1.0
            pick = int(np.argmin(np.where(inside, m[:, j_sum], np.inf))) if inside.any() else int(np.argmin(excess))
            donor = self.history[int(numbers[pick])].params
            for k in num:
                child[P.num_names[k]] = donor[P.num_names[k]]
            for k in cat:
                child[self.cat_names[k]] = donor[self.cat_names[k]]
        x = np.array([float(child[n]) for n in P.num_names])
        if self.block_mutation and rng.rand() < self.block_mutation:     # explore one muscle among good ones
            num = self.blocks[rng.randint(0, len(self.blocks))][0]
            if len(num):
                x[num] = polynomial_mutation(rng, x[num], self.low[num], self.high[num], 1.0 / len(num), self.eta_m)
        return self._mutated(x, [child[n] for n in self.cat_names], P)

    def _violation(self, rec, names: tuple) -> float:
        c, scales = rec.constraints, self.scales or {}
        return sum(max(0.0, c[n]) / scales.get(n, 1.0) for n in names if n in c)

    def _tournament(self, P: _Parents) -> tuple[int, int]:
        rng, D, n = self.rng, P.dom, P.n
        a, b = rng.randint(0, n), rng.randint(0, n)
        i0 = a if D[a][b] else b
        a, b = rng.randint(0, n - 1), rng.randint(0, n - 1)      # the second among the others
        a += a >= i0
        b += b >= i0
        return i0, (a if D[a][b] else b)

    def _child(self, P: _Parents) -> dict[str, Any]:
        rng = self.rng
        i0, i1 = self._tournament(P)
        r0, r1 = P.recs[i0], P.recs[i1]
        x = P.num[i0].copy()
        cats = list(P.cats[i0])
        if rng.rand() < self.crossover_prob:
            x1 = P.num[i1]
            for num, cat, cons in self.blocks:
                v0, v1 = self._violation(r0, cons), self._violation(r1, cons)
                if v0 > 0.0 or v1 > 0.0:        # repair: the muscle of the parent that keeps (or best keeps) it
                    if v1 < v0:
                        x[num] = x1[num]
                        for k in cat:
                            cats[k] = P.cats[i1][k]
                    continue
                if len(num):
                    x[num] = sbx(rng, x[num], x1[num], self.low[num], self.high[num], self.eta_c)
                for k in cat:
                    if rng.rand() < 0.5:
                        cats[k] = P.cats[i1][k]
        return self._mutated(x, cats, P)

    def _mutated(self, x: np.ndarray, cats: list, P: _Parents) -> dict[str, Any]:
        """Polynomial mutation of the coordinates, resampling of the sizes (each with probability
        1/n), onto the grid where a coordinate has a step."""
        rng = self.rng
        x = polynomial_mutation(rng, x, self.low, self.high, 1.0 / self.n_params, self.eta_m)
        for k, name in enumerate(self.cat_names):
            if rng.rand() < 1.0 / self.n_params:
                choices = self.dists[name].choices
                cats[k] = choices[rng.randint(0, len(choices))]
        child = {name: self._on_grid(j, v) for j, (name, v) in enumerate(zip(P.num_names, x.tolist()))}
        child.update(zip(self.cat_names, cats))
        return child

    def _on_grid(self, j: int, v: float) -> float:
        st = self.step[j]
        if st is None:
            return float(v)
        lo, hi = self.low[j], self.high[j]
        return float(np.clip(np.round((v - lo) / st) * st + lo, lo, hi))

    def _proposals(self, B: int, gen: int) -> list[dict[str, Any]]:
        if gen == 0 or not self._parent_population(gen):
            rel = super()._proposals(B, 0)            # uniform over the box (the random sampler's stream)
            if B and not any(r.complete for r in self.history) and self.base:
                fixed = set(self.fixed_names)
                rel[0] = {k: v for k, v in self.base.items() if k in fixed}
            return rel
        first = self._parent_population(gen)
        rest = self._parents[gen]
        ctx_rest = _Parents(rest, self)
        ctx_first = ctx_rest.reordered(first)
        archives = self._archives() if self.aggregates is not None and self.recombine_share > 0 else None
        out = []
        for i in range(B):
            P = ctx_first if i == 0 else ctx_rest
            child = None
            if archives is not None and self.rng.rand() < self.recombine_share:
                child = self._recombined(P, archives)
            out.append(child if child is not None else self._child(P))
        return out


def make_proposer(algorithm: str, population_size: int, seed, space):
    """The proposer of a run: for ``nsga2``, :class:`DesignNSGAII` (``optimizer.operators:
    exodesign``) or :class:`NativeNSGAII` (``optuna``: optuna's NSGAIISampler trial for trial) where
    the space allows it, else :class:`OptunaProposer` on optuna's sampler."""
    if samplers.native_supported(algorithm, space.dists):
        if space.operators == "exodesign":
            return DesignNSGAII(population_size, seed, space)
        return NativeNSGAII(population_size, seed, space)
    make = samplers.make_sampler                 # looked up at call time (tests swap in optuna's stock samplers)
    return OptunaProposer(make(algorithm, population_size, seed, space.dists), space,
                          remake=lambda s: make(algorithm, population_size, s, space.dists))
